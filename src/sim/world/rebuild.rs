//! The neighbour-list rebuild: when it is due, the Morton renumbering of the particles, the
//! walls' and the rod's candidate slots by particle chunk, and the per-pair radius cache.

use super::ledger::det_sum;
use super::near::max_growth;
use super::walls::Slot;
use super::{fold_min, World};
use crate::sim::contact::{self, PairStats};
use crate::sim::neighbors::{self, CHUNK};
use glam::DVec3;
use rayon::prelude::*;

impl World {
    /// Neighbour-list rebuild: pairs, wall and rod candidates; shear history carried over.
    pub fn rebuild(&mut self) {
        // The deferred kick reads this list's forces across chunks.
        self.settle();
        let skin = self.params.skin;
        // The old pair list stays in the old numbering: the carry maps each new pair back.
        let mut order = None;
        if self.spatial_sort {
            let r_max = self.radii.iter().cloned().fold(0.0, f64::max);
            let o = neighbors::morton_order(&self.positions, 2.0 * r_max + skin);
            order = self.permute_particles(&o).then_some(o);
        }
        let new = neighbors::build(&self.positions, &self.radii, skin);
        self.shear = neighbors::carry(&self.pairs, &self.shear, &new.pairs, order.as_deref());
        if self.ledger.enabled {
            self.ledger.slip_retired += det_sum(&self.scratch.pair_slip);
        }
        self.scratch.pair_slip = vec![0.0; new.pairs.len()];
        self.scratch.pair_force = vec![DVec3::ZERO; new.pairs.len()];
        self.pairs = new;
        let n = self.len();
        if let Some(sp) = &mut self.spin {
            sp.pair.resize(self.pairs.pairs.len(), DVec3::ZERO);
        }
        for w in &mut self.walls {
            w.candidates = (0..n as u32)
                .filter(|&i| w.probe(self.positions[i as usize]).0 < self.radii[i as usize] + skin)
                .collect();
            if w.law.friction > 0.0 && w.shear.len() != n {
                w.shear = vec![DVec3::ZERO; n];
            }
            w.moved = 0.0;
        }
        if let Some(rod) = &mut self.rod {
            rod.candidates = (0..n as u32)
                .filter(|&i| {
                    rod.probe(self.positions[i as usize]).0 < self.radii[i as usize] + skin
                })
                .collect();
            if rod.law.friction > 0.0 && rod.shear.len() != n {
                rod.shear = vec![DVec3::ZERO; n];
            }
            rod.moved = 0.0;
        }
        self.layout_body_slots();
        self.scratch.build_positions.clone_from(&self.positions);
        self.scratch.build_radii.clone_from(&self.radii);
        self.scratch.disp2 = 0.0;
        // The near list follows at the next pair pass (a restore sets the shear first).
        self.scratch.near.stale = true;
        self.refresh_pair_cache();
        self.scratch
            .pair_parts
            .resize(self.pairs.segments(), PairStats::default());
        self.scratch.kick_parts.resize(n.div_ceil(CHUNK), 0.0);
        self.rebuilds += 1;
    }

    /// Renumber particles in Morton order at every rebuild, for memory locality at large N
    /// (the order depends on positions only, so it is the same for any thread count).
    /// Off by default: code that keeps its own per-particle arrays across steps (radius
    /// expansion targets, frame subsets) must then map them through [`World::ids`].
    pub fn set_spatial_sort(&mut self, on: bool) {
        self.spatial_sort = on;
        if on {
            self.rebuild();
        }
    }

    /// Move particle `order[s]` to slot s, carrying every per-particle array and the wall
    /// and rod shear histories; false if `order` is the identity (nothing moved). The pair
    /// list and its shear stay in the old numbering for the rebuild's carry.
    fn permute_particles(&mut self, order: &[u32]) -> bool {
        let n = self.len();
        assert_eq!(order.len(), n);
        if order.iter().enumerate().all(|(s, &o)| s as u32 == o) {
            return false;
        }
        fn apply<T: Copy + Send + Sync>(v: &mut Vec<T>, order: &[u32]) {
            if v.len() == order.len() {
                *v = order.par_iter().map(|&o| v[o as usize]).collect();
            }
        }
        apply(&mut self.positions, order);
        apply(&mut self.velocities, order);
        apply(&mut self.forces, order);
        apply(&mut self.radii, order);
        apply(&mut self.base_masses, order);
        apply(&mut self.scratch.inv_masses, order);
        apply(&mut self.scratch.body_force, order);
        apply(&mut self.ids, order);
        apply(&mut self.ledger.damping, order);
        apply(&mut self.ledger.body_slip, order);
        apply(&mut self.ledger.damping_force, order);
        for w in &mut self.walls {
            apply(&mut w.shear, order);
        }
        if let Some(sp) = &mut self.spin {
            apply(&mut sp.omega, order);
            apply(&mut sp.torque, order);
            apply(&mut sp.inv_inertia, order);
        }
        if let Some(rod) = &mut self.rod {
            apply(&mut rod.shear, order);
        }
        true
    }

    /// Split the walls' and the rod's candidates (sorted) by particle chunk, for the pair
    /// pass's tasks (see [`World::pair_forces`]).
    pub(super) fn layout_body_slots(&mut self) {
        let nseg = self.len().div_ceil(CHUNK);
        let split = |cands: &[u32]| -> Vec<u32> {
            let mut at = vec![0u32; nseg + 1];
            for &i in cands {
                at[i as usize / CHUNK + 1] += 1;
            }
            for c in 0..nseg {
                at[c + 1] += at[c];
            }
            at
        };
        for w in &mut self.walls {
            w.cand_chunk = split(&w.candidates);
        }
        if let Some(rod) = &mut self.rod {
            rod.cand_chunk = split(&rod.candidates);
            rod.slots.resize(rod.candidates.len(), Slot::default());
        }
        let nw = self.walls.len();
        self.scratch.wall_at = vec![0; nseg * nw + 1];
        self.scratch.wall_seg = vec![0; nseg + 1];
        let mut at = 0;
        for c in 0..nseg {
            self.scratch.wall_seg[c] = at;
            for (k, w) in self.walls.iter().enumerate() {
                self.scratch.wall_at[c * nw + k] = at;
                at += w.cand_chunk[c + 1] - w.cand_chunk[c];
            }
        }
        self.scratch.wall_seg[nseg] = at;
        self.scratch.wall_at[nseg * nw] = at;
        self.scratch.wall_slots.resize(at as usize, Slot::default());
    }

    /// Recompute the per-pair radius terms and the radius growth for the current radii.
    pub(super) fn refresh_pair_cache(&mut self) {
        let rad = &self.radii;
        self.scratch.pair_rs.resize(self.pairs.pairs.len(), 0.0);
        self.pairs
            .pairs
            .par_chunks(CHUNK)
            .zip(self.scratch.pair_rs.par_chunks_mut(CHUNK))
            .for_each(|(pp, rs)| {
                for (r, &(i, j)) in rs.iter_mut().zip(pp) {
                    *r = (2.0 * contact::r_bar(rad[i as usize], rad[j as usize])).sqrt();
                }
            });
        self.scratch.grow = max_growth(rad, &self.scratch.build_radii);
        self.scratch.near.grow = if rad.len() == self.scratch.near.radii.len() {
            max_growth(rad, &self.scratch.near.radii)
        } else {
            self.scratch.near.stale = true;
            0.0
        };
        self.scratch.cache_radii.clone_from(&self.radii);
        self.scratch.min_radius = fold_min(&self.radii);
    }

    /// Whether the pair list may have missed a contact (displacements from the drift).
    pub(super) fn needs_rebuild(&self) -> bool {
        let skin = self.params.skin;
        let (disp2, grow) = (self.scratch.disp2, self.scratch.grow);
        let particle = disp2.sqrt() + grow;
        let body = self
            .walls
            .iter()
            .map(|w| w.moved)
            .chain(self.rod.iter().map(|r| r.moved))
            .fold(0.0, f64::max);
        2.0 * particle >= skin || particle + body >= skin
    }
}

/// Chunk c (m particles) has the radii the pair cache was computed for.
pub(super) fn radii_unchanged_in(radii: &[f64], cached: &[f64], c: usize, m: usize) -> bool {
    let r = c * CHUNK..c * CHUNK + m;
    radii.len() == cached.len() && radii[r.clone()] == cached[r]
}
