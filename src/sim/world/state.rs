//! The dynamic state a checkpoint saves, and its export from and import into a world built
//! from the same preset.

use super::World;
use crate::sim::neighbors::PairList;
use glam::DVec3;

/// The dynamic state of a world, for checkpoints. Everything else is rebuilt from the
/// preset, so a restored world steps exactly as the saved one would have.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize, PartialEq)]
pub struct WorldState {
    pub positions: Vec<DVec3>,
    pub velocities: Vec<DVec3>,
    pub forces: Vec<DVec3>,
    pub radii: Vec<f64>,
    pub base_masses: Vec<f64>,
    pub time: f64,
    pub step_count: u64,
    pub dt: f64,
    pub pairs: Vec<(u32, u32)>,
    pub shear: Vec<DVec3>,
    /// Per wall: position, speed, force, stiffness, shear history.
    pub walls: Vec<(f64, f64, f64, f64, Vec<DVec3>)>,
    /// Rod: tip z, velocity, soil force, stiffness, shear history.
    pub rod: Option<(f64, f64, f64, f64, Vec<DVec3>)>,
    pub k_max: f64,
    /// Particle id of each slot (the spatial sort renumbers slots).
    pub ids: Vec<u32>,
}

impl World {
    /// Rebuild the lists (so that a restore reproduces them) and export the state, with the
    /// particle ids of the slots.
    pub fn export_state(&mut self) -> WorldState {
        self.rebuild();
        WorldState {
            positions: self.positions.clone(),
            velocities: self.velocities.clone(),
            forces: self.forces.clone(),
            radii: self.radii.clone(),
            base_masses: self.base_masses.clone(),
            time: self.time,
            step_count: self.step_count,
            dt: self.dt,
            // In sorted order: the file does not depend on the kernel's slot order.
            pairs: self.pairs.sorted(),
            shear: self
                .pairs
                .by_i
                .iter()
                .map(|&k| self.shear[k as usize])
                .collect(),
            walls: self
                .walls
                .iter()
                .map(|w| (w.position, w.speed, w.force, w.stiffness, w.shear.clone()))
                .collect(),
            rod: self.rod.as_ref().map(|r| {
                (
                    r.tip_z,
                    r.velocity,
                    r.soil_force,
                    r.stiffness,
                    r.shear.clone(),
                )
            }),
            k_max: self.k_max,
            ids: self.ids.clone(),
        }
    }

    /// Restore a state saved from a world built the same way (same walls, rod or not).
    pub fn import_state(&mut self, s: WorldState) -> Result<(), StateMismatch> {
        if s.positions.len() != s.radii.len() || s.walls.len() != self.walls.len() {
            return Err(StateMismatch::Bodies);
        }
        if s.rod.is_some() != self.rod.is_some() {
            return Err(StateMismatch::Rod);
        }
        if s.ids.len() != s.positions.len() {
            return Err(StateMismatch::Ids);
        }
        self.pending = None;
        self.ids = s.ids;
        self.positions = s.positions;
        self.velocities = s.velocities;
        self.forces = s.forces;
        self.radii = s.radii;
        self.base_masses = s.base_masses;
        self.scratch.body_force = vec![DVec3::ZERO; self.positions.len()];
        self.pair_strain = None;
        self.set_density_scale(self.density_scale);
        self.time = s.time;
        self.step_count = s.step_count;
        for (w, (p, v, f, k, sh)) in self.walls.iter_mut().zip(s.walls) {
            w.position = p;
            w.speed = v;
            w.force = f;
            w.stiffness = k;
            w.shear = sh;
        }
        if let (Some(r), Some((z, v, f, k, sh))) = (&mut self.rod, s.rod) {
            r.tip_z = z;
            r.velocity = v;
            r.soil_force = f;
            r.stiffness = k;
            r.shear = sh;
        }
        // States are saved right after a rebuild (see `export_state`), so rebuilding here
        // gives the same lists and stepping continues bit for bit.
        self.pairs = PairList::empty(self.positions.len());
        self.shear = Vec::new();
        self.rebuild();
        if self.pairs.sorted() != s.pairs || s.shear.len() != s.pairs.len() {
            return Err(StateMismatch::Pairs);
        }
        for (&k, sh) in self.pairs.by_i.iter().zip(s.shear) {
            self.shear[k as usize] = sh;
        }
        self.k_max = s.k_max;
        self.dt = s.dt;
        Ok(())
    }
}

/// Why a saved state cannot be restored into a world.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum StateMismatch {
    #[error("state does not match the scene (particles or walls)")]
    Bodies,
    #[error("state does not match the scene (rod)")]
    Rod,
    #[error("state does not match the scene (particle ids)")]
    Ids,
    #[error("pair list differs from the saved one")]
    Pairs,
}
