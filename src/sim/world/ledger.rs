//! The energy ledger and what is read from the state for it and for diagnostics: kinetic,
//! strain, slip and damping energies, Σ m z, coordination, the finiteness check; and the
//! deterministic sum they share.

use super::World;
use crate::sim::contact::{self, ContactLaw};
use crate::sim::neighbors::CHUNK;
use glam::DVec3;
use rayon::prelude::*;

/// Energy ledger accumulators (only kept while enabled, e.g. during a blow), J.
#[derive(Debug, Clone, Default)]
pub struct LedgerAcc {
    pub enabled: bool,
    /// Work of the driving force, W_H.
    pub w_h: f64,
    /// Work of gravity on the rod, U_R.
    pub u_r: f64,
    /// Work of the soil on the rod.
    pub w_soil: f64,
    /// Work of the walls on the particles.
    pub wall_work: f64,
    /// The servo walls' work against their target stress, Σ −σ_target·A·Δx outward: what
    /// a pressure boundary at the target would do (compare with `wall_work`).
    pub confinement_work: f64,
    /// Dissipation of the local damping on the rod.
    pub rod_damping: f64,
    /// Work of gravity on particles.
    pub gravity_work: f64,
    /// Slip dissipation of pairs that have left the pair list.
    pub slip_retired: f64,
    /// Kinetic energy changed by setting an inertia floor ([`World::set_inertia_floor`]).
    pub inertia_change: f64,
    /// Per-particle damping dissipation.
    pub(super) damping: Vec<f64>,
    /// Per-particle slip at walls and rod.
    pub(super) body_slip: Vec<f64>,
    /// Per-particle damping force of the last kick.
    pub(super) damping_force: Vec<DVec3>,
}

impl World {
    /// Turn the energy ledger on (zeroing it) or off.
    pub fn set_ledger(&mut self, on: bool) {
        self.settle();
        let n = self.len();
        self.scratch.pair_slip.iter_mut().for_each(|s| *s = 0.0);
        self.ledger = LedgerAcc {
            enabled: on,
            damping: if on { vec![0.0; n] } else { Vec::new() },
            body_slip: if on { vec![0.0; n] } else { Vec::new() },
            damping_force: if on { vec![DVec3::ZERO; n] } else { Vec::new() },
            ..Default::default()
        };
    }
}

/// Energies of the current state, J.
impl World {
    /// Kinetic energy of particles (scaled masses) and rod.
    pub fn kinetic_energy(&self) -> f64 {
        assert!(
            self.is_settled(),
            "kinetic energy read before World::settle"
        );
        let parts: Vec<f64> = self
            .velocities
            .par_chunks(CHUNK)
            .zip(self.scratch.inv_masses.par_chunks(CHUNK))
            .map(|(v, im)| {
                v.iter()
                    .zip(im)
                    .map(|(v, im)| 0.5 * v.length_squared() / im)
                    .sum::<f64>()
            })
            .collect();
        let rod = self.rod.as_ref().map_or(0.0, |r| {
            0.5 * r.mass * r.inertia_scale * r.velocity * r.velocity
        });
        parts.iter().sum::<f64>() + rod
    }

    /// Elastic energy in all contacts (pairs, walls, rod).
    pub fn strain_energy(&self) -> f64 {
        let (pos, rad) = (&self.positions, &self.radii);
        let law = self.law;
        let mut total: f64 = match self.pair_strain {
            Some((step, e)) if step == self.step_count => e,
            _ => {
                // By segment, as the kernel sums it.
                let pl = &self.pairs;
                let parts: Vec<f64> = (0..pl.segments())
                    .into_par_iter()
                    .map(|c| {
                        let (a, b) = (pl.seg[c] as usize, pl.seg[c + 1] as usize);
                        let (pp, sh) = (&pl.pairs[a..b], &self.shear[a..b]);
                        let mut e = 0.0;
                        for k in 0..pp.len() {
                            let (i, j) = (pp[k].0 as usize, pp[k].1 as usize);
                            let dist = (pos[j] - pos[i]).length();
                            let delta = rad[i] + rad[j] - dist;
                            if delta > 0.0 {
                                let h = law.h_n(rad[i], rad[j]);
                                e += contact::contact_strain(&law, h, delta, sh[k]);
                            }
                        }
                        e
                    })
                    .collect();
                parts.iter().sum()
            }
        };
        for w in &self.walls {
            total += candidate_strain(&w.candidates, &w.law, &w.shear, pos, rad, |x| w.probe(x).0);
        }
        if let Some(rod) = &self.rod {
            total += candidate_strain(&rod.candidates, &rod.law, &rod.shear, pos, rad, |x| {
                rod.probe(x).0
            });
        }
        total
    }

    /// Slip dissipation since the ledger was enabled.
    pub fn slip_energy(&self) -> f64 {
        self.ledger.slip_retired
            + det_sum(&self.scratch.pair_slip)
            + det_sum(&self.ledger.body_slip)
    }

    /// Local-damping dissipation since the ledger was enabled.
    pub fn damping_energy(&self) -> f64 {
        assert!(
            self.is_settled(),
            "damping energy read before World::settle"
        );
        det_sum(&self.ledger.damping)
    }

    /// Σ m z (scaled masses, as gravity weighs them), for the work of gravity on particles.
    pub fn mass_moment_z(&self) -> f64 {
        if self.inertia_floor.0 > 0.0 {
            // The floor raises inertial masses only: weigh by the density-scaled ones.
            let s = self.density_scale;
            let parts: Vec<f64> = self
                .positions
                .par_chunks(CHUNK)
                .zip(self.base_masses.par_chunks(CHUNK))
                .map(|(x, m)| x.iter().zip(m).map(|(x, m)| x.z * (m * s)).sum::<f64>())
                .collect();
            return parts.iter().sum();
        }
        let parts: Vec<f64> = self
            .positions
            .par_chunks(CHUNK)
            .zip(self.scratch.inv_masses.par_chunks(CHUNK))
            .map(|(x, im)| x.iter().zip(im).map(|(x, im)| x.z / im).sum::<f64>())
            .collect();
        parts.iter().sum()
    }

    /// Contacts of each particle with other particles (for coordination).
    pub fn coordination(&self) -> f64 {
        if self.is_empty() {
            return 0.0;
        }
        let (pos, rad) = (&self.positions, &self.radii);
        let touching = self
            .pairs
            .pairs
            .iter()
            .filter(|&&(i, j)| {
                let (i, j) = (i as usize, j as usize);
                (pos[j] - pos[i]).length_squared() < (rad[i] + rad[j]).powi(2)
            })
            .count();
        2.0 * touching as f64 / self.len() as f64
    }

    /// Non-finite position or velocity, if any: (particle, description).
    pub fn check_finite(&self) -> Option<usize> {
        assert!(self.is_settled(), "velocities read before World::settle");
        self.positions
            .iter()
            .zip(&self.velocities)
            .position(|(x, v)| !(x.is_finite() && v.is_finite()))
    }
}

/// Strain energy of a wall's or the rod's contacts, summed in candidate order. `shear` is
/// empty for a frictionless body.
fn candidate_strain(
    candidates: &[u32],
    law: &ContactLaw,
    shear: &[DVec3],
    pos: &[DVec3],
    rad: &[f64],
    gap: impl Fn(DVec3) -> f64,
) -> f64 {
    let mut total = 0.0;
    for &i in candidates {
        let i = i as usize;
        let delta = rad[i] - gap(pos[i]);
        if delta > 0.0 {
            let sh = if law.friction > 0.0 {
                shear[i]
            } else {
                DVec3::ZERO
            };
            total += contact::contact_strain(law, law.h_n(rad[i], f64::INFINITY), delta, sh);
        }
    }
    total
}

/// Sum in fixed chunks combined in order: the same bits for any thread count.
pub fn det_sum(x: &[f64]) -> f64 {
    let parts: Vec<f64> = x.par_chunks(CHUNK).map(|c| c.iter().sum::<f64>()).collect();
    parts.iter().sum()
}
