//! The rotation-cost experiment (bench only, not the model): angular velocities and the
//! torques of the pair shear forces, to measure what blocking rotation saves.

use super::World;
use crate::sim::neighbors::{CHUNK, NEGATE};
use glam::DVec3;
use rayon::prelude::*;

/// The rotation-cost experiment (bench only, see [`World::set_rotation_experiment`]).
#[derive(Debug, Clone, Default)]
pub(super) struct Spin {
    pub(super) omega: Vec<DVec3>,
    pub(super) torque: Vec<DVec3>,
    pub(super) inv_inertia: Vec<f64>,
    /// n × F_s per pair.
    pub(super) pair: Vec<DVec3>,
}

impl World {
    /// Cost experiment, not the model: give the spheres angular velocity and integrate the
    /// torques of the pair shear forces, as a rotating-sphere code (LIGGGHTS' nve/sphere)
    /// does, to measure what blocking rotation saves. Pair contacts only (walls give no
    /// torque here); needs friction and the ledger off. The bench's `--rotation` uses it.
    pub fn set_rotation_experiment(&mut self, on: bool) {
        self.settle();
        self.scratch.near.stale = true;
        self.spin = on.then(|| {
            let inv_inertia = self
                .base_masses
                .iter()
                .zip(&self.radii)
                .map(|(m, r)| 1.0 / (0.4 * m * self.density_scale * r * r))
                .collect();
            Spin {
                omega: vec![DVec3::ZERO; self.len()],
                torque: vec![DVec3::ZERO; self.len()],
                inv_inertia,
                pair: vec![DVec3::ZERO; self.pairs.pairs.len()],
            }
        });
    }

    /// Half-kick of the angular velocities with the torques of the last step; with
    /// `gather`, first sum the torques from the pair terms (−r·Σ n × F_s).
    pub(super) fn spin_kick(&mut self, half: f64, gather: bool) {
        if self.spin.is_none() {
            return;
        }
        if gather {
            self.pairs.build_torque_terms();
        }
        let Some(sp) = &mut self.spin else { return };
        let (is, js, terms) = (&self.pairs.i_start, &self.pairs.j_start, &self.pairs.terms);
        let (pair, rad) = (&sp.pair, &self.radii);
        sp.omega
            .par_chunks_mut(CHUNK)
            .zip(sp.torque.par_chunks_mut(CHUNK))
            .zip(sp.inv_inertia.par_chunks(CHUNK))
            .enumerate()
            .for_each(|(c, ((om, tq), ii))| {
                let p0 = c * CHUNK;
                for k in 0..om.len() {
                    let p = p0 + k;
                    if gather {
                        // Both ends get the same torque term: the tags are dropped.
                        let mut t = DVec3::ZERO;
                        let r = (is[p] + js[p]) as usize..(is[p + 1] + js[p + 1]) as usize;
                        for &e in &terms[r] {
                            t += pair[(e & !NEGATE) as usize];
                        }
                        tq[k] = -rad[p] * t;
                    }
                    om[k] += tq[k] * (ii[k] * half);
                }
            });
    }
}
