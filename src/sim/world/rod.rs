//! The rod: its drive, geometry and half-kick, and its contacts with its candidate
//! particles (computed before the pair pass adds them to the particles' sums).

use super::kick::sgn;
use super::ledger::LedgerAcc;
use super::walls::Slot;
use super::World;
use crate::sim::contact::{self, ContactLaw};
use crate::sim::driving::Fairhurst;
use crate::sim::wave::{BarWork, Bars, Bottom};
use glam::DVec3;

/// How the rod moves.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RodDrive {
    /// Velocity-controlled (installation), m/s along z (negative = down).
    Velocity(f64),
    /// Free body under gravity, soil and an optional driving force history starting at
    /// world time `t0`.
    Free { force: Option<Fairhurst>, t0: f64 },
    /// The bottom end of an elastic rod struck by an elastic hammer ([`WaveRod`], in
    /// [`Rod::wave`]): the body follows the bar's end and adds no mass of its own.
    Wave,
}

/// The bars behind a [`RodDrive::Wave`] rod, from world time `t0` on, with the tip at
/// `tip0` when the bottom end's displacement was 0.
#[derive(Debug, Clone)]
pub struct WaveRod {
    pub bars: Bars,
    pub t0: f64,
    pub tip0: f64,
    /// The bars' work terms already in the world's ledger.
    booked: BarWork,
    /// The soil force and Δt of the last DEM step, N and s.
    last: Option<(f64, f64)>,
}

impl WaveRod {
    pub fn new(bars: Bars, t0: f64, tip0: f64) -> Self {
        WaveRod {
            bars,
            t0,
            tip0,
            booked: BarWork::default(),
            last: None,
        }
    }
}

/// The rod: a rigid, closed-ended cylinder along the z axis with a flat tip, moving in z.
#[derive(Debug, Clone)]
pub struct Rod {
    /// Outside radius, m.
    pub radius: f64,
    /// Tip height, m.
    pub tip_z: f64,
    /// Velocity along z, m/s (negative = down).
    pub velocity: f64,
    /// m_r, kg.
    pub mass: f64,
    pub law: ContactLaw,
    pub drive: RodDrive,
    /// Soil force on the rod along z, N (upwards positive).
    pub soil_force: f64,
    /// Σ k_n of its contacts, N/m.
    pub stiffness: f64,
    pub contacts: usize,
    pub(super) candidates: Vec<u32>,
    /// The candidates in particle chunk c (as for walls), and their contacts of this step.
    pub(super) cand_chunk: Vec<u32>,
    pub(super) slots: Vec<Slot>,
    pub(super) shear: Vec<DVec3>,
    pub(super) moved: f64,
    /// Driving force of the last kick, N (downwards), for display.
    pub last_drive: f64,
    /// Local damping α on the rod's net force while it is free (0: none; settling stages
    /// damp the rod as they damp the particles).
    pub damping: f64,
    /// Factor on m_r in the rod's inertia, not in its weight: 1 but in a settling stage
    /// that scales it (a quasi-static stage may, as density scaling does for grains).
    pub inertia_scale: f64,
    /// The elastic bars of a [`RodDrive::Wave`] drive.
    pub wave: Option<Box<WaveRod>>,
}

impl Rod {
    pub fn new(radius: f64, tip_z: f64, mass: f64, law: ContactLaw) -> Self {
        Rod {
            radius,
            tip_z,
            velocity: 0.0,
            mass,
            law,
            drive: RodDrive::Velocity(0.0),
            soil_force: 0.0,
            stiffness: 0.0,
            contacts: 0,
            candidates: Vec::new(),
            cand_chunk: Vec::new(),
            slots: Vec::new(),
            shear: Vec::new(),
            moved: 0.0,
            last_drive: 0.0,
            damping: 0.0,
            inertia_scale: 1.0,
            wave: None,
        }
    }

    /// Gap from the particle centre to the rod's solid, and the unit normal from rod to
    /// particle (closest point on the semi-infinite solid cylinder z ≥ tip_z, ρ ≤ R).
    #[inline(always)]
    pub(super) fn probe(&self, x: DVec3) -> (f64, DVec3) {
        let rho = (x.x * x.x + x.y * x.y).sqrt();
        let radial = if rho > 0.0 {
            DVec3::new(x.x / rho, x.y / rho, 0.0)
        } else {
            DVec3::X
        };
        let above = x.z - self.tip_z;
        if rho <= self.radius {
            // Below the tip, or inside the solid nearer the tip face than the shaft: the tip.
            if above < self.radius - rho {
                (-above, -DVec3::Z)
            } else {
                (rho - self.radius, radial)
            }
        } else if above >= 0.0 {
            (rho - self.radius, radial)
        } else {
            let rim = DVec3::new(radial.x * self.radius, radial.y * self.radius, self.tip_z);
            let v = x - rim;
            let l = v.length();
            (l, v / l)
        }
    }
}

impl World {
    /// The rod's contacts into its candidates' slots (a few dozen to a few hundred: serial,
    /// before the pair pass adds them to the particles).
    pub(super) fn rod_contacts(&mut self, dt: f64) {
        let Some(rod) = &mut self.rod else { return };
        let (pos, vel, rad) = (&self.positions, &self.velocities, &self.radii);
        let rod_v = DVec3::new(0.0, 0.0, rod.velocity);
        let mut slots = std::mem::take(&mut rod.slots);
        slots.resize(rod.candidates.len(), Slot::default());
        for (&i, slot) in rod.candidates.iter().zip(&mut slots) {
            let i = i as usize;
            let (gap, n) = rod.probe(pos[i]);
            let delta = rad[i] - gap;
            let mut none = DVec3::ZERO;
            let shear = if rod.law.friction > 0.0 {
                &mut rod.shear[i]
            } else {
                &mut none
            };
            if delta <= 0.0 {
                *shear = DVec3::ZERO;
                *slot = Slot::default();
                continue;
            }
            let h = rod.law.h_n(rad[i], f64::INFINITY);
            let out = contact::evaluate(&rod.law, h, delta, n, vel[i] - rod_v, shear, dt);
            *slot = Slot {
                touch: true,
                force: out.force,
                shear: DVec3::ZERO,
                slip: out.slip,
                normal: 0.0,
                k_n: out.k_n,
                overlap: delta / rad[i],
                magnitude: out.force.length(),
            };
        }
        rod.slots = slots;
    }
}

/// Half-kick of the rod over [t, t + half] with the exact driving impulse. W_H is
/// accounted kick by kick, so W_H + (gravity and soil work) = ΔKE of the rod exactly;
/// U_R is integrated in the drift (= m_r g Δz), which differs from the kick form by O(Δt²).
pub(super) fn rod_half_kick(rod: &mut Rod, ledger: &mut LedgerAcc, t: f64, half: f64, g: f64) {
    match rod.drive {
        // The bars move the rod in the drift (`wave_drift`).
        RodDrive::Wave => {}
        RodDrive::Velocity(v) => {
            rod.velocity = v;
            rod.last_drive = 0.0;
        }
        RodDrive::Free { force, t0 } => {
            let f_drv = force.map_or(0.0, |f| f.mean(t - t0, t - t0 + half));
            rod.last_drive = f_drv;
            let weight = rod.mass * g;
            let v0 = rod.velocity;
            let fz = -f_drv - weight + rod.soil_force;
            // Local damping as on the particles: F(1 − α sgn(F v)).
            let f_damp = -rod.damping * fz.abs() * sgn(v0);
            rod.velocity += (fz + f_damp) / (rod.mass * rod.inertia_scale) * half;
            if ledger.enabled {
                let down = -0.5 * (v0 + rod.velocity) * half;
                ledger.w_h += f_drv * down;
                ledger.w_soil -= rod.soil_force * down;
                ledger.rod_damping += f_damp * down;
            }
        }
    }
}

/// The drift of a [`RodDrive::Wave`] rod over [t, t + dt]: the bars advance by whole
/// sub-steps past t + dt under the soil force of the last contact pass extrapolated to the
/// step's middle from the pass before (held at the last pass's force, the end would do
/// less work on the soil than the soil receives, by ½·ΔF·Δu a step), and the body takes
/// the bottom end's displacement at t + dt. The ledger books the bars' work:
/// W_H at the rod's top, U_R of the rod's weight, the soil's work at the bottom end.
/// Returns the tip's move, m.
pub(super) fn wave_drift(rod: &mut Rod, ledger: &mut LedgerAcc, t: f64, dt: f64) -> f64 {
    let Some(wr) = &mut rod.wave else {
        return 0.0;
    };
    let end = t + dt - wr.t0;
    let f = rod.soil_force;
    let mean = wr
        .last
        .map_or(f, |(f_prev, dt_prev)| f + 0.5 * dt / dt_prev * (f - f_prev));
    wr.last = Some((f, dt));
    wr.bars.advance_to(end, Bottom::Force(mean));
    let tip = wr.tip0 - wr.bars.bottom_displacement_at(end);
    let dz = tip - rod.tip_z;
    rod.tip_z = tip;
    // The step's mean velocity, as the rigid rod's drift moves it (the contacts' shear
    // increments read it).
    rod.velocity = dz / dt;
    rod.last_drive = wr.bars.top().0;
    let work = wr.bars.work();
    if ledger.enabled {
        ledger.w_h += work.top - wr.booked.top;
        ledger.u_r += work.rod_gravity - wr.booked.rod_gravity;
        ledger.w_soil += work.bottom - wr.booked.bottom;
        ledger.rod_damping += work.rod_damping - wr.booked.rod_damping;
    }
    wr.booked = work;
    dz
}
