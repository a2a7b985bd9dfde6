//! Stage 4 of the step: the end of each particle's force sum, gravity, local damping and
//! the second half-kick, now or deferred into the next step's drift (one pass over the
//! particles); and the drift of the walls and the rod.

use super::rebuild::radii_unchanged_in;
use super::rod::{rod_half_kick, wave_drift, RodDrive};
use super::World;
use crate::sim::neighbors::CHUNK;
use glam::DVec3;
use rayon::prelude::*;

/// What a deferred second half-kick needs, as it was at the end of its step (parameters
/// may be edited between steps).
#[derive(Debug, Clone, Copy)]
pub(super) struct PendingKick {
    half: f64,
    alpha: f64,
    drag: f64,
    g: DVec3,
    gravity: bool,
    ledger: bool,
}

impl World {
    /// Complete each particle's force sum (its pairs across chunks, then gravity), apply
    /// local damping and the second half-kick. Given the contacts' Σ|F| and count, returns
    /// the unbalanced-force ratio.
    pub(super) fn finish_and_kick(
        &mut self,
        pk: PendingKick,
        measure: Option<(f64, usize)>,
    ) -> Option<f64> {
        self.kick_pass(pk, measure.is_some(), None);
        let (contact_force_sum, contacts) = measure?;
        let unbalanced: f64 = self.scratch.kick_parts.iter().sum();
        let n = self.len().max(1) as f64;
        Some(if contacts == 0 || contact_force_sum == 0.0 {
            0.0
        } else {
            (unbalanced / n) / (contact_force_sum / contacts as f64)
        })
    }

    /// The second half-kick's parameters as they are now.
    pub(super) fn kick_params(&self, dt: f64) -> PendingKick {
        PendingKick {
            half: 0.5 * dt,
            alpha: self.params.damping,
            drag: self.viscous_drag,
            g: DVec3::new(0.0, 0.0, -self.params.particle_gravity),
            gravity: self.params.particle_gravity > 0.0,
            ledger: self.ledger.enabled,
        }
    }

    /// Stage 4 of every chunk (its pairs across chunks, gravity, damping, the second
    /// half-kick; with `measure` each chunk's Σ|F| into `kick_parts`). With `drift` (this
    /// step's Δt), each particle then goes on to this step's first half-kick and drift in
    /// the same pass: the kick's operations and then the drift's, on the values the drift
    /// would have read back, so the same bits. Returns what the drift returns (largest
    /// squared displacement since the rebuild and squared speed, radii unchanged).
    pub(super) fn kick_pass(
        &mut self,
        pk: PendingKick,
        measure: bool,
        drift: Option<f64>,
    ) -> (f64, f64, bool) {
        let shared = KickShared {
            ext_start: &self.pairs.ext_start,
            ext: &self.pairs.ext,
            pair_force: &self.scratch.pair_force,
            inv_m: &self.scratch.inv_masses,
            base: &self.base_masses,
            scale: self.density_scale,
            g: pk.g,
            alpha: pk.alpha,
            drag: pk.drag,
            half: pk.half,
            measure,
        };
        let flags = (pk.gravity, pk.alpha > 0.0);
        let (radii, cached) = (&self.radii, &self.scratch.cache_radii);
        let chunk = |c: usize, k: KickChunk, x: &mut [DVec3], xb: &[DVec3], u: &mut f64| {
            let m = x.len();
            let dr = drift.map(|dt| DriftChunk {
                x,
                xb,
                half: 0.5 * dt,
                dt,
            });
            let (unb, d2, v2) = kick_chunk(&shared, k, dr, flags, pk.ledger);
            *u = unb;
            (
                d2,
                v2,
                drift.is_none() || radii_unchanged_in(radii, cached, c, m),
            )
        };
        let max3 =
            |a: (f64, f64, bool), b: (f64, f64, bool)| (a.0.max(b.0), a.1.max(b.1), a.2 && b.2);
        let (build, body, parts) = (
            &self.scratch.build_positions,
            &mut self.scratch.body_force,
            &mut self.scratch.kick_parts,
        );
        if pk.ledger {
            self.positions
                .par_chunks_mut(CHUNK)
                .zip(self.velocities.par_chunks_mut(CHUNK))
                .zip(self.forces.par_chunks_mut(CHUNK))
                .zip(body.par_chunks_mut(CHUNK))
                .zip(
                    self.ledger
                        .damping
                        .par_chunks_mut(CHUNK)
                        .zip(self.ledger.damping_force.par_chunks_mut(CHUNK)),
                )
                .zip(build.par_chunks(CHUNK).zip(parts.par_iter_mut()))
                .enumerate()
                .map(|(c, (((((x, v), f), b), (d, df)), (xb, u)))| {
                    let p0 = c * CHUNK;
                    let k = KickChunk { p0, v, f, b, d, df };
                    chunk(c, k, x, xb, u)
                })
                .reduce(|| (0.0, 0.0, true), max3)
        } else {
            self.positions
                .par_chunks_mut(CHUNK)
                .zip(self.velocities.par_chunks_mut(CHUNK))
                .zip(self.forces.par_chunks_mut(CHUNK))
                .zip(body.par_chunks_mut(CHUNK))
                .zip(build.par_chunks(CHUNK).zip(parts.par_iter_mut()))
                .enumerate()
                .map(|(c, ((((x, v), f), b), (xb, u)))| {
                    let p0 = c * CHUNK;
                    let (d, df) = (&mut [][..], &mut [][..]);
                    let k = KickChunk { p0, v, f, b, d, df };
                    chunk(c, k, x, xb, u)
                })
                .reduce(|| (0.0, 0.0, true), max3)
        }
    }

    /// The drift of walls and rod (the rod's first half-kick too), and the clock.
    pub(super) fn drift_bodies(&mut self, dt: f64) {
        let half = 0.5 * dt;
        for w in &mut self.walls {
            let dx = w.speed * dt;
            w.position += dx;
            w.moved += dx.abs();
        }
        let time = self.time;
        if let Some(rod) = &mut self.rod {
            if rod.drive == RodDrive::Wave {
                let dz = wave_drift(rod, &mut self.ledger, time, dt);
                rod.moved += dz.abs();
                self.time += dt;
                return;
            }
            rod_half_kick(rod, &mut self.ledger, time, half, self.params.rod_gravity);
            let dz = rod.velocity * dt;
            rod.tip_z += dz;
            // U_R = m_r g ∫v dt, integrated exactly as the drift moves the rod: m_r g Δz.
            if self.ledger.enabled && matches!(rod.drive, RodDrive::Free { .. }) {
                self.ledger.u_r -= rod.mass * self.params.rod_gravity * dz;
            }
            rod.moved += dz.abs();
        }
        self.time += dt;
    }
}

/// What every chunk of the kick reads.
struct KickShared<'a> {
    /// Particle p's pairs with j in a later chunk (the last terms of its force sum):
    /// slots `ext[ext_start[p]..ext_start[p + 1]]`.
    ext_start: &'a [u32],
    ext: &'a [u32],
    pair_force: &'a [DVec3],
    inv_m: &'a [f64],
    base: &'a [f64],
    scale: f64,
    g: DVec3,
    alpha: f64,
    drag: f64,
    half: f64,
    /// Sum |F| per particle (the unbalanced-force ratio).
    measure: bool,
}

/// The next step's drift of one chunk, done with its kick (see `World::kick_pass`):
/// positions, positions at the last rebuild, the next step's half Δt and Δt.
struct DriftChunk<'a> {
    x: &'a mut [DVec3],
    xb: &'a [DVec3],
    half: f64,
    dt: f64,
}

impl DriftChunk<'_> {
    fn none() -> Self {
        DriftChunk {
            x: &mut [],
            xb: &[],
            half: 0.0,
            dt: 0.0,
        }
    }
}

/// One chunk's particles p0.. (velocities, forces, body forces; the damping ledger's
/// energy and force when it is on, else empty).
struct KickChunk<'a> {
    p0: usize,
    v: &'a mut [DVec3],
    f: &'a mut [DVec3],
    b: &'a mut [DVec3],
    d: &'a mut [f64],
    df: &'a mut [DVec3],
}

/// The end of the force sums and the second half-kick of one chunk, and with `drift` the
/// next step's first half-kick and drift too; returns its Σ|F| (unbalanced force) and,
/// with `drift`, the largest squared displacement since the rebuild and squared speed.
/// Monomorphised on (gravity, damping, ledger, drift) so the loop carries no flag tests,
/// and on x86-64 compiled a second time with AVX2 (three-operand forms and blends, fewer
/// instructions; no FMA, so the same bits).
fn kick_chunk(
    s: &KickShared,
    k: KickChunk,
    drift: Option<DriftChunk>,
    (gravity, damp): (bool, bool),
    ledger: bool,
) -> (f64, f64, f64) {
    macro_rules! go {
        ($g:literal, $d:literal, $l:literal, $r:literal, $dr:expr) => {{
            #[cfg(target_arch = "x86_64")]
            {
                if std::arch::is_x86_feature_detected!("avx2") {
                    // SAFETY: the CPU supports AVX2 (checked just above).
                    return unsafe { kick_avx2::<$g, $d, $l, $r>(s, k, $dr) };
                }
            }
            kick_generic::<$g, $d, $l, $r>(s, k, $dr)
        }};
    }
    macro_rules! by_drift {
        ($g:literal, $d:literal, $l:literal) => {
            match drift {
                Some(dr) => go!($g, $d, $l, true, dr),
                None => go!($g, $d, $l, false, DriftChunk::none()),
            }
        };
    }
    match (gravity, damp, ledger) {
        (true, true, true) => by_drift!(true, true, true),
        (true, true, false) => by_drift!(true, true, false),
        (true, false, true) => by_drift!(true, false, true),
        (true, false, false) => by_drift!(true, false, false),
        (false, true, true) => by_drift!(false, true, true),
        (false, true, false) => by_drift!(false, true, false),
        (false, false, true) => by_drift!(false, false, true),
        (false, false, false) => by_drift!(false, false, false),
    }
}

/// [`kick_generic`] compiled with AVX2.
///
/// # Safety
///
/// The CPU has AVX2 (a caller compiled without it must check).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn kick_avx2<const GRAVITY: bool, const DAMP: bool, const LEDGER: bool, const DRIFT: bool>(
    s: &KickShared,
    k: KickChunk,
    dr: DriftChunk,
) -> (f64, f64, f64) {
    kick_generic::<GRAVITY, DAMP, LEDGER, DRIFT>(s, k, dr)
}

#[inline(always)]
fn kick_generic<const GRAVITY: bool, const DAMP: bool, const LEDGER: bool, const DRIFT: bool>(
    s: &KickShared,
    k: KickChunk,
    dr: DriftChunk,
) -> (f64, f64, f64) {
    let KickChunk { p0, v, f, b, d, df } = k;
    let m = v.len();
    let (x, xb) = if DRIFT {
        (&mut dr.x[..m], &dr.xb[..m])
    } else {
        (dr.x, dr.xb)
    };
    let (dh, dt) = (dr.half, dr.dt);
    let mut d2: f64 = 0.0;
    // Slice everything to the chunk first, so the loop indexes without checks.
    let es = &s.ext_start[p0..p0 + m + 1];
    let (inv_m, base) = (&s.inv_m[p0..p0 + m], &s.base[p0..p0 + m]);
    let (f, b) = (&mut f[..m], &mut b[..m]);
    let (d, df) = if LEDGER {
        (&mut d[..m], &mut df[..m])
    } else {
        (d, df)
    };
    let (pf, ext, alpha, drag, half) = (s.pair_force, s.ext, s.alpha, s.drag, s.half);
    let mut unb = 0.0;
    for k in 0..m {
        // Walls, rod and the pairs in the chunk (added by the pair pass), then the pairs
        // whose j is in a later chunk: pair order.
        let mut fc = b[k];
        b[k] = DVec3::ZERO;
        for &e in &ext[es[k] as usize..es[k + 1] as usize] {
            fc += pf[e as usize];
        }
        if GRAVITY {
            fc += s.g * (base[k] * s.scale);
        }
        if s.measure {
            unb += fc.length();
        }
        let vh = v[k];
        let mut fd = if DAMP {
            DVec3::new(
                -alpha * fc.x.abs() * sgn(vh.x),
                -alpha * fc.y.abs() * sgn(vh.y),
                -alpha * fc.z.abs() * sgn(vh.z),
            )
        } else {
            DVec3::ZERO
        };
        if drag > 0.0 {
            fd -= vh * drag;
        }
        let ft = fc + fd;
        let v1 = vh + ft * (inv_m[k] * half);
        if LEDGER {
            d[k] -= fd.dot(vh + v1) * 0.5 * half;
        }
        if DRIFT {
            // The drift's operations, on the values it would have read back.
            let v2 = v1 + ft * (inv_m[k] * dh);
            if LEDGER {
                d[k] -= fd.dot(v1 + v2) * 0.5 * dh;
            }
            v[k] = v2;
            x[k] += v2 * dt;
            d2 = d2.max((x[k] - xb[k]).length_squared());
        } else {
            v[k] = v1;
            // The forces are kept for the next drift's first half-kick. A pass with the
            // drift does that half-kick itself, and a kick rewrites them before anything
            // else reads them (a step that reads them kicks at once), so only this branch
            // stores them (and pays their cache traffic).
            f[k] = ft;
            if LEDGER {
                df[k] = fd;
            }
        }
    }
    // The speed in a pass of its own over the chunk's velocities (now in L1), as the
    // drift does.
    let v2 = if DRIFT {
        v.iter().fold(0.0, |m: f64, v| m.max(v.length_squared()))
    } else {
        0.0
    };
    (unb, d2, v2)
}

/// Sign with sgn(0) = sgn(NaN) = 0, without branches (velocity signs are unpredictable).
#[inline(always)]
pub(super) fn sgn(x: f64) -> f64 {
    ((x > 0.0) as i32 - (x < 0.0) as i32) as f64
}
