//! The DEM world: particles (SoA, translation only: rotation is blocked, so no angular
//! state exists), walls, an optional rod, and the step.
//!
//! [`World::step`] runs, in this order:
//! 1. first half-kick and drift of particles, walls and rod (velocity Verlet);
//! 2. neighbour-list rebuild if anything moved more than the skin allows;
//! 3. contact forces, in parallel by particle chunk: each chunk's task adds its walls' and
//!    the rod's forces (one slot per candidate particle), then its pairs' forces as the
//!    kernel computes them, into its particles' sums, in a fixed order (see
//!    [`neighbors::PairList`](crate::sim::neighbors::PairList)); then the walls' and the
//!    rod's own sums from their slots;
//! 4. the pairs across chunks, local damping, second half-kick ([`World::step_deferred`]
//!    leaves it for the next step's drift, which then does both in one pass);
//! 5. rod and wall bookkeeping (soil force, wall stresses, servo velocities for the next
//!    step), energy ledger, stability checks, next Δt.
//!
//! Every reduction runs over fixed-size chunks combined in order, so the result is
//! bit-identical for any thread count.
//!
//! This file holds the [`World`] struct, its parameters, the constructor and small
//! accessors; the walls, the rod, the step, the kick, the rebuild, the near list, the energy
//! ledger, the checkpoint state and the rotation experiment each have a file of their own.

use super::contact::{ContactLaw, PairStats};
use super::neighbors::PairList;
use glam::DVec3;

mod kick;
mod ledger;
mod near;
mod rebuild;
mod rod;
mod spin;
mod state;
mod step;
mod walls;

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests;

pub use ledger::{det_sum, LedgerAcc};
pub use rod::{Rod, RodDrive, WaveRod};
pub use state::{StateMismatch, WorldState};
pub use walls::{Cylinder, Plane, Servo, Shape, Surface, Wall};

use kick::PendingKick;
use near::{Near, NEAR_SKIN};
use spin::Spin;
use walls::Slot;

/// A numerical failure the step detected.
#[derive(Debug, Clone, PartialEq)]
pub struct Divergence {
    pub step: u64,
    pub particle: usize,
    /// Magnitude of the resultant force on the particle at that step, N.
    pub force: f64,
    pub what: String,
}

/// Parameters of the world (default values in parentheses).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WorldParams {
    /// Δt = f·min(Δt_R, 2√(m_min/k_max)) (0.2).
    pub dt_fraction: f64,
    /// Skin of the neighbour list, m.
    pub skin: f64,
    /// Local damping α (0.7 preparing, 0.05 blows).
    pub damping: f64,
    /// Gravity on particles, m/s² along −z (0: off).
    pub particle_gravity: f64,
    /// Gravity on the rod, m/s².
    pub rod_gravity: f64,
    /// Overlap cap as a fraction of the smaller radius (0.1).
    pub overlap_cap: f64,
}

/// The DEM world: the state a step advances (particles, walls, rod, contact history,
/// clock, ledger) and the last step's outputs, beside the step's private scratch (the buffers
/// and caches it rebuilds).
#[derive(Debug, Clone)]
pub struct World {
    /// Moved by `step` only; after an edit by hand call [`World::rebuild`] (the near list
    /// tracks displacements from the drift's velocities, not from positions).
    pub positions: Vec<DVec3>,
    pub velocities: Vec<DVec3>,
    /// Total force of the last step (including damping), N.
    pub forces: Vec<DVec3>,
    pub radii: Vec<f64>,
    /// Mass without density scaling, kg.
    pub base_masses: Vec<f64>,
    /// Density scaling factor in use.
    pub density_scale: f64,
    /// The smallest inertial mass, kg, and the radius of the grain that has it, m (zero:
    /// none; see [`World::set_inertia_floor`]).
    pub inertia_floor: (f64, f64),
    /// Viscous drag on every particle, −c·v with c in N·s/m (0: none; see
    /// [`World::set_viscous_drag`]).
    pub viscous_drag: f64,
    pub law: ContactLaw,
    /// Shear modulus, Poisson ratio and density of the particles (for the Rayleigh step).
    pub particle_g: f64,
    pub particle_nu: f64,
    pub particle_density: f64,
    pub walls: Vec<Wall>,
    pub rod: Option<Rod>,
    pub params: WorldParams,
    pub time: f64,
    pub step_count: u64,
    pub dt: f64,
    pairs: PairList,
    shear: Vec<DVec3>,
    /// Sum the pair contacts' strain energy in the next step's kernel.
    strain_request: bool,
    /// Compute the unbalanced-force ratio only on steps that ask for it.
    unbalanced_on_request: bool,
    unbalanced_request: bool,
    /// (step count after that step, the pairs' strain energy then).
    pair_strain: Option<(u64, f64)>,
    pub rebuilds: u64,
    /// Near-list refreshes (the pairs within a thin skin of touching, which the kernel
    /// evaluates while particles are slow; see `World::refresh_near`).
    pub near_refreshes: u64,
    /// Renumber particles in Morton order at every rebuild (see [`World::set_spatial_sort`]).
    spatial_sort: bool,
    /// Index each particle had when the world was made (identity unless sorted).
    ids: Vec<u32>,
    spin: Option<Spin>,
    pub ledger: LedgerAcc,
    /// Largest k_n of the last step, N/m.
    pub k_max: f64,
    /// Pair contacts of the last step.
    pub pair_contacts: usize,
    /// Mean unbalanced-force ratio of the last step (with
    /// [`World::set_unbalanced_on_request`], of the last step that measured it).
    pub unbalanced: f64,
    /// Largest contact overlap of the last step over the smaller radius (walls and rod too).
    pub overlap_ratio: f64,
    pub divergence: Option<Divergence>,
    /// The last step's second half-kick, when [`World::step_deferred`] left it for the next
    /// drift (one pass over the particles instead of two).
    pending: Option<PendingKick>,
    /// Caches and buffers of the step, rebuilt from the state.
    scratch: StepScratch,
}

/// What the step derives from the world's state and works in: inverse masses, the pair
/// kernel's buffers, the walls' contact slots, the rebuild's reference positions and
/// radii, the near list and the per-chunk partial sums. None of it is state: a world
/// rebuilt from its state (a checkpoint) rebuilds it, and a step leaves it as the next
/// step needs it. Kept apart so the state reads as data (rapier's split of world and
/// pipeline).
#[derive(Debug, Clone, Default)]
struct StepScratch {
    inv_masses: Vec<f64>,
    pair_force: Vec<DVec3>,
    pair_slip: Vec<f64>,
    /// Each particle's force sum of the step: walls and rod, then pairs (see `PairList`);
    /// completed and cleared by the kick.
    body_force: Vec<DVec3>,
    body_overlap: (f64, usize),
    /// The walls' contact slots, by particle chunk and then wall: chunk c's are
    /// `wall_slots[wall_seg[c]..wall_seg[c + 1]]`, wall w's among them from
    /// `wall_at[c * walls + w]` (the walls' candidates in chunk c, in order).
    wall_slots: Vec<Slot>,
    wall_seg: Vec<u32>,
    wall_at: Vec<u32>,
    build_positions: Vec<DVec3>,
    build_radii: Vec<f64>,
    /// √(2R̄) of each pair (h_n = c_n·√(2R̄)), valid for the radii in `cache_radii`.
    pair_rs: Vec<f64>,
    /// Radii the pair cache was computed for; radii change outside the step (expansion).
    cache_radii: Vec<f64>,
    /// Smallest radius, as of `cache_radii`, and smallest base mass, as of the last
    /// `set_density_scale`: Δt needs both every step, and a fold over all particles on one
    /// thread is a serial pass the step should not make.
    min_radius: f64,
    min_base_mass: f64,
    /// Largest radius growth since the last rebuild, as of `cache_radii`.
    grow: f64,
    /// Largest squared displacement since the last rebuild, found by the drift.
    disp2: f64,
    /// The pairs the kernel evaluates (see [`World::refresh_near`]).
    near: Near,
    /// Per-chunk partial results, reused every step (no allocation in the step loop).
    pair_parts: Vec<PairStats>,
    kick_parts: Vec<f64>,
}

impl World {
    /// A world of particles, no walls, no rod. Velocities zero.
    pub fn new(
        positions: Vec<DVec3>,
        radii: Vec<f64>,
        density: f64,
        g: f64,
        nu: f64,
        law: ContactLaw,
        params: WorldParams,
    ) -> Self {
        let n = positions.len();
        let base_masses: Vec<f64> = radii
            .iter()
            .map(|r| density * 4.0 / 3.0 * std::f64::consts::PI * r * r * r)
            .collect();
        let inv_masses = base_masses.iter().map(|m| 1.0 / m).collect();
        let min_base_mass = fold_min(&base_masses);
        let mut w = World {
            velocities: vec![DVec3::ZERO; n],
            forces: vec![DVec3::ZERO; n],
            strain_request: false,
            unbalanced_on_request: false,
            unbalanced_request: false,
            pair_strain: None,
            base_masses,
            density_scale: 1.0,
            inertia_floor: (0.0, 0.0),
            viscous_drag: 0.0,
            law,
            particle_g: g,
            particle_nu: nu,
            particle_density: density,
            walls: Vec::new(),
            rod: None,
            params,
            time: 0.0,
            step_count: 0,
            dt: 0.0,
            pairs: PairList::empty(n),
            shear: Vec::new(),
            rebuilds: 0,
            near_refreshes: 0,
            spatial_sort: false,
            ids: (0..n as u32).collect(),
            spin: None,
            ledger: LedgerAcc::default(),
            k_max: 0.0,
            pair_contacts: 0,
            unbalanced: 0.0,
            overlap_ratio: 0.0,
            divergence: None,
            pending: None,
            scratch: StepScratch {
                inv_masses,
                body_force: vec![DVec3::ZERO; n],
                build_positions: positions.clone(),
                build_radii: radii.clone(),
                min_radius: fold_min(&radii),
                min_base_mass,
                near: Near {
                    skin_fraction: NEAR_SKIN,
                    ..Near::default()
                },
                ..StepScratch::default()
            },
            positions,
            radii,
        };
        w.rebuild();
        w.dt = w.next_dt();
        w
    }

    pub fn len(&self) -> usize {
        self.positions.len()
    }

    pub fn is_empty(&self) -> bool {
        self.positions.is_empty()
    }

    /// Viscous drag −c·v on every particle (N·s/m), from the half-step velocity as
    /// LAMMPS' and LIGGGHTS' `fix viscous` takes it in velocity Verlet; counted with the
    /// damping in the ledger. The model does not use it: it is the damping the
    /// LIGGGHTS cross-check can state the same in both codes (docs/crosscheck.md).
    pub fn set_viscous_drag(&mut self, c: f64) {
        self.settle();
        self.viscous_drag = c;
    }

    /// Set the density scaling (quasi-static phases only; a blow uses 1).
    pub fn set_density_scale(&mut self, s: f64) {
        self.settle();
        self.density_scale = s;
        self.scratch.min_base_mass = fold_min(&self.base_masses);
        // A zero floor leaves every (positive) mass as it is, to the bit.
        let floor = self.inertia_floor.0;
        self.scratch.inv_masses = self
            .base_masses
            .iter()
            .map(|m| 1.0 / (m * s).max(floor))
            .collect();
        // Radii may have been edited since the pair cache (expansion): fold them afresh.
        let r_min = fold_min(&self.radii);
        self.dt = self.params.dt_fraction * self.critical_dt_for(r_min, self.scratch.min_base_mass);
    }

    /// Give every grain smaller than `radius` the inertial mass of a grain of that radius
    /// (at the density in use; 0: every grain its own), its weight kept: PFC's density
    /// scaling of the light grains, so that Δt is set by the grain of that size, not the
    /// smallest. Velocities are kept, so the kinetic energy changes; returns the change, J,
    /// for the ledger.
    pub fn set_inertia_floor(&mut self, radius: f64) -> f64 {
        self.settle();
        let before = self.kinetic_energy();
        let mass = self.particle_density * self.density_scale * 4.0 / 3.0
            * std::f64::consts::PI
            * radius.powi(3);
        self.inertia_floor = if radius > 0.0 {
            (mass, radius)
        } else {
            (0.0, 0.0)
        };
        self.set_density_scale(self.density_scale);
        self.kinetic_energy() - before
    }

    /// Recompute masses after a radius change (radius expansion keeps final masses).
    pub fn set_base_masses(&mut self, masses: Vec<f64>) {
        self.base_masses = masses;
        self.set_density_scale(self.density_scale);
    }

    /// Add a wall; returns its index.
    pub fn add_wall(&mut self, wall: Wall) -> usize {
        self.walls.push(wall);
        self.rebuild();
        self.walls.len() - 1
    }

    pub fn set_rod(&mut self, rod: Option<Rod>) {
        self.rod = rod;
        self.rebuild();
    }

    /// Rayleigh step πR_min√(ρ/G)/(0.1631ν + 0.8766) (with the scaled density).
    pub fn rayleigh_dt(&self) -> f64 {
        self.rayleigh_dt_for(fold_min(&self.radii))
    }

    fn rayleigh_dt_for(&self, r_min: f64) -> f64 {
        rayleigh_step(
            r_min,
            self.particle_density * self.density_scale,
            self.particle_g,
            self.particle_nu,
        )
    }

    /// Critical step: min(Rayleigh, 2√(m_min/k_max)).
    pub fn critical_dt(&self) -> f64 {
        self.critical_dt_for(fold_min(&self.radii), fold_min(&self.base_masses))
    }

    fn critical_dt_for(&self, r_min: f64, base_mass_min: f64) -> f64 {
        // Under an inertia floor the lightest grain, and the Rayleigh step's, is the floor's.
        let (floor_m, floor_r) = self.inertia_floor;
        let (r_min, m_min) = (
            r_min.max(floor_r),
            (base_mass_min * self.density_scale).max(floor_m),
        );
        let contact = if self.k_max > 0.0 {
            2.0 * (m_min / self.k_max).sqrt()
        } else {
            f64::INFINITY
        };
        self.rayleigh_dt_for(r_min).min(contact)
    }

    /// Δt for the next step, from the cached minima (the same bits as `critical_dt`).
    pub(super) fn next_dt(&self) -> f64 {
        self.params.dt_fraction
            * self.critical_dt_for(self.scratch.min_radius, self.scratch.min_base_mass)
    }

    /// For each particle slot, the index the particle had when the world was made.
    pub fn ids(&self) -> &[u32] {
        &self.ids
    }

    /// The radii to edit, beside the id of each slot (radius expansion targets are by id).
    pub fn radii_and_ids_mut(&mut self) -> (&mut [f64], &[u32]) {
        self.settle();
        self.pair_strain = None;
        (&mut self.radii, &self.ids)
    }

    /// Have the next step's pair kernel sum the contacts' strain energy, so that
    /// [`World::strain_energy`] right after that step costs next to nothing (a blow's
    /// ledger samples it every few steps; otherwise it is a pass over every pair). The
    /// value is the same: the same operations on the same contacts in the same order.
    pub fn measure_strain_next_step(&mut self) {
        self.strain_request = true;
    }

    /// Measure the unbalanced-force ratio only on the steps after
    /// [`World::measure_unbalanced_next_step`] (off: every step). Its two sums, Σ|F| over
    /// contacts and over particles, cost a square root per contact block and per particle; a
    /// scene that never reads the ratio, or reads it every few steps, need not pay them.
    /// The dynamics do not depend on it: every other bit is the same.
    pub fn set_unbalanced_on_request(&mut self, on: bool) {
        self.unbalanced_on_request = on;
    }

    /// Have the next step measure the unbalanced-force ratio (see
    /// [`World::set_unbalanced_on_request`]).
    pub fn measure_unbalanced_next_step(&mut self) {
        self.unbalanced_request = true;
    }

    /// The inverse of [`World::ids`]: for each particle id, its current slot.
    pub fn slots_by_id(&self) -> Vec<u32> {
        let mut slot_of = vec![0u32; self.ids.len()];
        for (slot, &id) in self.ids.iter().enumerate() {
            slot_of[id as usize] = slot as u32;
        }
        slot_of
    }

    /// Pairs in the neighbour list (touching or within the skin).
    pub fn listed_pairs(&self) -> usize {
        self.pairs.pairs.len()
    }
}

/// The smallest value (the fold `next_dt` has always used, so Δt keeps its bits).
fn fold_min(x: &[f64]) -> f64 {
    x.iter().cloned().fold(f64::INFINITY, f64::min)
}

/// The Rayleigh step π·r_min·√(ρ/G)/(0.1631ν + 0.8766) of the smallest particle, s: the time
/// a Rayleigh wave takes across it. `density` includes any density scaling. The world's Δt,
/// the size estimate and `--explain` all take it from here.
pub fn rayleigh_step(r_min: f64, density: f64, shear_modulus: f64, poisson: f64) -> f64 {
    std::f64::consts::PI * r_min * (density / shear_modulus).sqrt() / (0.1631 * poisson + 0.8766)
}
