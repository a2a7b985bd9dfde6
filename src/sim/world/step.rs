//! The step (stage order in the `world` module docs): the drift, the rebuild check, the
//! contact forces by particle chunk and the walls' and the rod's sums, then the servos,
//! the stability checks and the next Δt. The kick of stage 4 is in `kick`.

use super::near::SegSlices;
use super::rebuild::radii_unchanged_in;
use super::rod::rod_half_kick;
use super::walls::{wall_chunk, BodyStats};
use super::{Divergence, World};
use crate::sim::contact::{self, PairStats};
use crate::sim::neighbors::CHUNK;
use crate::sim::phase_timers::{self, StepPart};
use rayon::prelude::*;

impl World {
    /// One step; see the module docs for the stage order.
    pub fn step(&mut self) {
        self.advance(false);
        self.settle();
    }

    /// One step that may leave its particles' second half-kick (stage 4) for the next
    /// step's drift, which then does both in one pass over the particles. Until then the
    /// velocities are the half step's and the forces the last step's: call
    /// [`World::settle`] before reading them. Positions, walls, rod, energies of the rod
    /// and Δt are current. A step that measures the unbalanced-force ratio, or that
    /// overruns the overlap cap, kicks at once.
    pub fn step_deferred(&mut self) {
        self.advance(true);
    }

    /// Apply a deferred second half-kick, if any (see [`World::step_deferred`]).
    pub fn settle(&mut self) {
        if let Some(pk) = self.pending.take() {
            self.finish_and_kick(pk, None);
        }
    }

    /// No second half-kick is waiting: velocities and forces are the last step's.
    pub fn is_settled(&self) -> bool {
        self.pending.is_none()
    }

    fn advance(&mut self, defer: bool) {
        let mut clock = phase_timers::start();
        let dt = self.dt;
        // 1. First half-kick and drift (and the last step's second half-kick, if deferred).
        let radii_unchanged = self.kick_and_drift(dt);
        self.spin_kick(0.5 * dt, false);
        phase_timers::lap(&mut clock, StepPart::Drift);
        // 2. Rebuild if needed (radii may have been changed between steps).
        if !radii_unchanged {
            self.refresh_pair_cache();
        }
        if self.needs_rebuild() {
            self.rebuild();
        }
        self.update_near();
        phase_timers::lap(&mut clock, StepPart::Rebuild);
        // 3. Contact forces at the new positions: the rod's, then, chunk by chunk, the
        // walls' and the pairs' into the particles' sums; the bodies' own sums after.
        let measure = !self.unbalanced_on_request || std::mem::take(&mut self.unbalanced_request);
        let nseg = self.len().div_ceil(CHUNK);
        if self.scratch.wall_at.len() != nseg * self.walls.len() + 1
            || self
                .rod
                .as_ref()
                .is_some_and(|r| r.cand_chunk.len() != nseg + 1)
        {
            // A wall or rod put in without a rebuild (`add_wall` and `set_rod` rebuild): no
            // candidates until the next one.
            self.layout_body_slots();
        }
        self.rod_contacts(dt);
        phase_timers::lap(&mut clock, StepPart::BodySums);
        let mut stats = self.pair_forces(dt, measure);
        phase_timers::lap(&mut clock, StepPart::Contacts);
        let (body_k, body_sum, body_contacts) = self.body_sums(dt);
        phase_timers::lap(&mut clock, StepPart::BodySums);
        self.k_max = stats.k_max.max(body_k);
        self.pair_contacts = stats.contacts;
        if self.scratch.body_overlap.0 > stats.overlap_ratio {
            stats.overlap_ratio = self.scratch.body_overlap.0;
            stats.worst = self.scratch.body_overlap.1;
        }
        // 4. The pairs across chunks, gravity, damping, second half-kick: now, or in the
        // next drift. The divergence report below reads the forces.
        let pk = self.kick_params(dt);
        if defer
            && !measure
            && self.spin.is_none()
            && stats.overlap_ratio <= self.params.overlap_cap
        {
            self.pending = Some(pk);
        } else {
            let unbalanced = self.finish_and_kick(
                pk,
                measure.then_some((stats.sum_force + body_sum, stats.contacts + body_contacts)),
            );
            self.unbalanced = unbalanced.unwrap_or(self.unbalanced);
        }
        self.spin_kick(0.5 * dt, true);
        phase_timers::lap(&mut clock, StepPart::Kick);
        if let Some(rod) = &mut self.rod {
            let half = 0.5 * dt;
            let t = self.time - half;
            rod_half_kick(rod, &mut self.ledger, t, half, self.params.rod_gravity);
        }
        // 5. Servo, checks, next Δt.
        let dt_next = self.next_dt();
        self.servo_walls(dt_next);
        self.check_overlap(&stats);
        self.dt = dt_next;
        self.step_count += 1;
        phase_timers::lap(&mut clock, StepPart::Tail);
    }

    /// The first half-kick and the drift, or the last step's deferred second half-kick with
    /// this step's first; returns whether the radii are those of the pair cache.
    #[inline(always)]
    fn kick_and_drift(&mut self, dt: f64) -> bool {
        if let Some(pk) = self.pending.take() {
            let (disp2, speed2, unchanged) = self.kick_pass(pk, false, Some(dt));
            self.scratch.disp2 = disp2;
            self.scratch.near.speed = speed2.sqrt();
            self.scratch.near.moved += self.scratch.near.speed * dt;
            self.drift_bodies(dt);
            unchanged
        } else {
            let ledger_on = self.ledger.enabled;
            let df = &self.ledger.damping_force;
            let damp = &mut self.ledger.damping;
            let half = 0.5 * dt;
            let (positions, velocities, forces, inv_m) = (
                &mut self.positions,
                &mut self.velocities,
                &self.forces,
                &self.scratch.inv_masses,
            );
            let build = &self.scratch.build_positions;
            // Radii changed since the pair cache (radius expansion edits them between
            // steps)? Checked inside the drift's parallel pass rather than in one of its own.
            let (radii, cached) = (&self.radii, &self.scratch.cache_radii);
            let same = |c: usize, m: usize| radii_unchanged_in(radii, cached, c, m);
            // The largest displacement since the rebuild comes out of the drift (max is
            // exact, so any reduction order gives the same value).
            let (disp2, speed2, unchanged) = if ledger_on {
                positions
                    .par_chunks_mut(CHUNK)
                    .zip(velocities.par_chunks_mut(CHUNK))
                    .zip(forces.par_chunks(CHUNK))
                    .zip(inv_m.par_chunks(CHUNK))
                    .zip(damp.par_chunks_mut(CHUNK).zip(df.par_chunks(CHUNK)))
                    .zip(build.par_chunks(CHUNK))
                    .enumerate()
                    .map(|(c, (((((x, v), f), im), (dmp, fd)), xb))| {
                        let mut d2: f64 = 0.0;
                        for k in 0..x.len() {
                            let v0 = v[k];
                            v[k] += f[k] * (im[k] * half);
                            dmp[k] -= fd[k].dot(v0 + v[k]) * 0.5 * half;
                            x[k] += v[k] * dt;
                            d2 = d2.max((x[k] - xb[k]).length_squared());
                        }
                        // A pass of its own over the chunk's velocities (now in L1): in
                        // the loop above the second maximum doubled the drift's time.
                        let v2 = v.iter().fold(0.0, |m: f64, v| m.max(v.length_squared()));
                        (d2, v2, same(c, x.len()))
                    })
                    .reduce(
                        || (0.0, 0.0, true),
                        |a, b| (a.0.max(b.0), a.1.max(b.1), a.2 && b.2),
                    )
            } else {
                positions
                    .par_chunks_mut(CHUNK)
                    .zip(velocities.par_chunks_mut(CHUNK))
                    .zip(forces.par_chunks(CHUNK))
                    .zip(inv_m.par_chunks(CHUNK))
                    .zip(build.par_chunks(CHUNK))
                    .enumerate()
                    .map(|(c, ((((x, v), f), im), xb))| {
                        let mut d2: f64 = 0.0;
                        for k in 0..x.len() {
                            v[k] += f[k] * (im[k] * half);
                            x[k] += v[k] * dt;
                            d2 = d2.max((x[k] - xb[k]).length_squared());
                        }
                        // A pass of its own over the chunk's velocities (now in L1): in
                        // the loop above the second maximum doubled the drift's time.
                        let v2 = v.iter().fold(0.0, |m: f64, v| m.max(v.length_squared()));
                        (d2, v2, same(c, x.len()))
                    })
                    .reduce(
                        || (0.0, 0.0, true),
                        |a, b| (a.0.max(b.0), a.1.max(b.1), a.2 && b.2),
                    )
            };
            self.scratch.disp2 = disp2;
            self.scratch.near.speed = speed2.sqrt();
            self.scratch.near.moved += self.scratch.near.speed * dt;
            self.drift_bodies(dt);
            unchanged
        }
    }

    /// Each servo wall's speed for the next step, from its stress error.
    #[inline(always)]
    fn servo_walls(&mut self, dt_next: f64) {
        for w in &mut self.walls {
            if let Some(s) = w.servo {
                let err = (w.stress() - s.target) * w.area;
                let gain = s
                    .response_time
                    .map_or(s.relaxation, |tau| (dt_next / tau).min(0.5));
                let v = if w.stiffness > 0.0 {
                    gain * err / (w.stiffness * dt_next)
                } else {
                    s.max_speed * err.signum()
                };
                w.speed = w.outward() * v.clamp(-s.max_speed, s.max_speed);
            }
        }
    }

    /// Record the first contact past the overlap cap (the phases stop on it).
    #[inline(always)]
    fn check_overlap(&mut self, stats: &PairStats) {
        self.overlap_ratio = stats.overlap_ratio;
        if stats.overlap_ratio > self.params.overlap_cap && self.divergence.is_none() {
            self.divergence = Some(Divergence {
            step: self.step_count,
            particle: self.ids[stats.worst] as usize,
            force: self.forces.get(stats.worst).map_or(f64::NAN, |f| f.length()),
            what: format!(
                "contact overlap {:.3} of the smaller radius exceeds the cap {} (at {:.4?} m, radius {:.4} m, force {:.3e} N, k_max {:.3e} N/m{})",
                stats.overlap_ratio,
                self.params.overlap_cap,
                self.positions[stats.worst].to_array(),
                self.radii[stats.worst],
                self.forces[stats.worst].length(),
                self.k_max,
                self.rod.as_ref().map_or(String::new(), |r| format!(", rod tip at z = {:.4} m", r.tip_z))
            ),
        });
        }
    }

    fn pair_forces(&mut self, dt: f64, force_sum: bool) -> PairStats {
        let ledger_on = self.ledger.enabled;
        let law = self.law;
        let (omega, spin_pair) = match &mut self.spin {
            Some(sp) => (&sp.omega[..], Some(&mut sp.pair)),
            None => (&[][..], None),
        };
        let bodies = contact::Bodies {
            pos: &self.positions,
            vel: &self.velocities,
            rad: &self.radii,
            omega,
        };
        let pl = &self.pairs;
        let np = pl.pairs.len();
        if self.scratch.pair_slip.len() != np {
            self.scratch.pair_slip = vec![0.0; np];
        }
        let strain = std::mem::take(&mut self.strain_request);
        let bounds = &pl.seg[..];
        let shear = SegSlices::new(&mut self.shear, bounds);
        let force = SegSlices::new(&mut self.scratch.pair_force, bounds);
        let slip = SegSlices::new(&mut self.scratch.pair_slip, bounds);
        let torque = SegSlices::new(spin_pair.map_or(&mut [][..], |t| &mut t[..]), bounds);
        let (near, rs) = (&self.scratch.near, &self.scratch.pair_rs);
        let (walls, rod) = (&self.walls[..], self.rod.as_ref());
        let (wall_seg, wall_at) = (&self.scratch.wall_seg[..], &self.scratch.wall_at[..]);
        let wall_slots = SegSlices::new(&mut self.scratch.wall_slots, wall_seg);
        // Segment c's task owns particle chunk c's force sums (see `PairList`). A sum
        // starts with the walls' forces (in wall order), then the rod's, as a serial pass
        // over the bodies would add them; the walls' contacts are computed here, among the
        // pairs' tasks (on their own they were too little work to wake a second thread).
        (0..pl.segments())
            .into_par_iter()
            .zip(self.scratch.pair_parts.par_iter_mut())
            .zip(self.scratch.body_force.par_chunks_mut(CHUNK))
            .for_each(|((c, out_st), acc)| {
                let p0 = c * CHUNK;
                // SAFETY: `(0..segments).into_par_iter()` gives each c to one task only, and
                // the task takes its own c once.
                let ws = unsafe { wall_slots.take(c) };
                for (k, w) in walls.iter().enumerate() {
                    let (q0, q1) = (w.cand_chunk[c] as usize, w.cand_chunk[c + 1] as usize);
                    let at = (wall_at[c * walls.len() + k] - wall_seg[c]) as usize;
                    let slots = &mut ws[at..at + (q1 - q0)];
                    wall_chunk(w, &w.candidates[q0..q1], slots, bodies, dt, acc, p0);
                }
                if let Some(rod) = rod {
                    let q = rod.cand_chunk[c] as usize..rod.cand_chunk[c + 1] as usize;
                    for (&i, slot) in rod.candidates[q.clone()].iter().zip(&rod.slots[q]) {
                        if slot.touch {
                            acc[i as usize - p0] += slot.force;
                        }
                    }
                }
                let (a, b) = (bounds[c] as usize, bounds[c + 1] as usize);
                // SAFETY: as for `wall_slots`: segment c of each array is taken once, by c's
                // task.
                let (sh, pf, sl, tq) =
                    unsafe { (shear.take(c), force.take(c), slip.take(c), torque.take(c)) };
                let slots = contact::PairSlots {
                    pairs: &pl.pairs[a..b],
                    rs: &rs[a..b],
                    shear: sh,
                    force: pf,
                    slip: sl,
                    torque: tq,
                    strain,
                    force_sum,
                    sums: Some(contact::Sums {
                        acc,
                        p0,
                        ext_in: (pl.inner[c] - bounds[c]) as usize,
                    }),
                };
                let list = near.active.then(|| near.segment(bounds, c));
                *out_st = match list {
                    Some(l) => contact::pair_chunk_listed(&law, dt, bodies, slots, l, ledger_on),
                    None => contact::pair_chunk(&law, dt, bodies, slots, ledger_on),
                };
            });
        // strain_energy's chunk partials, summed the same way.
        self.pair_strain = strain.then(|| {
            (
                self.step_count + 1,
                self.scratch.pair_parts.iter().map(|p| p.strain).sum(),
            )
        });
        let mut total = PairStats::default();
        for p in &self.scratch.pair_parts {
            total.k_max = total.k_max.max(p.k_max);
            total.contacts += p.contacts;
            total.sum_force += p.sum_force;
            if p.overlap_ratio > total.overlap_ratio {
                total.overlap_ratio = p.overlap_ratio;
                total.worst = p.worst;
            }
        }
        total
    }

    /// The walls' and the rod's sums from their slots, in candidate order (wall by wall, a
    /// wall's in fixed chunks of candidates combined in order), their shear histories and
    /// slip. Returns the largest k_n, Σ|F| and the contact count.
    fn body_sums(&mut self, dt: f64) -> (f64, f64, usize) {
        let ledger_on = self.ledger.enabled;
        let body_slip = &mut self.ledger.body_slip;
        let mut k_max: f64 = 0.0;
        let mut sum_force = 0.0;
        let mut contacts = 0;
        let mut overlap: (f64, usize) = (0.0, 0);
        let mut wall_work = 0.0;
        let mut confinement_work = 0.0;
        let (nw, nseg) = (
            self.walls.len(),
            self.scratch.wall_seg.len().saturating_sub(1),
        );
        for (k, w) in self.walls.iter_mut().enumerate() {
            let old_force = w.force;
            let fric = w.law.friction > 0.0;
            w.parts.clear();
            w.parts
                .resize(w.candidates.len().div_ceil(CHUNK), BodyStats::default());
            let mut q = 0;
            for c in 0..nseg {
                let at = self.scratch.wall_at[c * nw + k] as usize;
                let cands = &w.candidates[w.cand_chunk[c] as usize..w.cand_chunk[c + 1] as usize];
                for (&i, slot) in cands
                    .iter()
                    .zip(&self.scratch.wall_slots[at..at + cands.len()])
                {
                    let i = i as usize;
                    if fric {
                        w.shear[i] = slot.shear;
                    }
                    if slot.touch {
                        if ledger_on {
                            body_slip[i] += slot.slip;
                        }
                        let b = &mut w.parts[q / CHUNK];
                        b.force += slot.normal;
                        b.stiff += slot.k_n;
                        b.count += 1;
                        b.k_max = b.k_max.max(slot.k_n);
                        b.sum_force += slot.magnitude;
                        if slot.overlap > b.overlap {
                            b.overlap = slot.overlap;
                            b.worst = i;
                        }
                    }
                    q += 1;
                }
            }
            let (mut force, mut stiff, mut count) = (0.0, 0.0, 0);
            for b in &w.parts {
                force += b.force;
                stiff += b.stiff;
                count += b.count;
                contacts += b.count;
                k_max = k_max.max(b.k_max);
                sum_force += b.sum_force;
                if b.overlap > overlap.0 {
                    overlap = (b.overlap, b.worst);
                }
            }
            if ledger_on {
                // Work of the moving wall on the particles: mean force times the wall's move.
                let dx = w.speed * dt;
                // Positive when the wall moves into the specimen.
                let sign = -w.outward();
                wall_work += 0.5 * (old_force + force) * dx * sign;
                if let Some(servo) = w.servo {
                    confinement_work += servo.target * w.area * dx * sign;
                }
            }
            w.force = force;
            w.stiffness = stiff;
            w.contacts = count;
        }
        if let Some(rod) = &mut self.rod {
            let mut fz = 0.0;
            let mut stiff = 0.0;
            let mut count = 0;
            for (&i, slot) in rod.candidates.iter().zip(&rod.slots) {
                if !slot.touch {
                    continue;
                }
                let i = i as usize;
                fz -= slot.force.z;
                stiff += slot.k_n;
                count += 1;
                contacts += 1;
                k_max = k_max.max(slot.k_n);
                sum_force += slot.magnitude;
                if slot.overlap > overlap.0 {
                    overlap = (slot.overlap, i);
                }
                if ledger_on {
                    body_slip[i] += slot.slip;
                }
            }
            rod.soil_force = fz;
            rod.stiffness = stiff;
            rod.contacts = count;
        }
        self.scratch.body_overlap = overlap;
        self.ledger.wall_work += wall_work;
        self.ledger.confinement_work += confinement_work;
        (k_max, sum_force, contacts)
    }
}
