//! The phases of an SPT run on a [`World`]: specimen preparation (radius expansion,
//! compression to the initial stress, friction reset and confinement ramp), rod
//! installation, and blows with their measures (model.md §4–7).
//!
//! Phases report through a [`Monitor`]; they know nothing of sinks or files.

use crate::model::preset::Preset;
use crate::model::scene::ChamberWalls;
use crate::protocol::events::{BlowSample, Phase};
use crate::sim::{RodDrive, World};
use stage::{Stage, StageSettings};

mod blow;
mod install;
mod prepare;
pub mod stage;

pub use blow::{blow, equilibrium_check, seat, SAMPLE_INTERVAL};
pub use install::{install, PushForce};
pub use prepare::prepare;

/// What phases report to.
pub trait Monitor {
    /// Called every step (keep it cheap); return false to stop the run (cancel).
    fn tick(
        &mut self,
        world: &World,
        chamber: &ChamberWalls,
        phase: Phase,
        stage_fraction: f64,
    ) -> bool;
    /// A blow time-series sample.
    fn sample(&mut self, world: &World, chamber: &ChamberWalls, sample: &BlowSample);
    /// A line for the log.
    fn log(&mut self, line: String);
    /// Whether the coming tick in `phase` reads particle velocities or forces: the world
    /// is then settled first (see [`World::step_deferred`]).
    fn reads_particles(&self, _world: &World, _phase: Phase) -> bool {
        true
    }
}

/// The monitor's tick, on a settled world if it reads particles.
fn tick(
    mon: &mut dyn Monitor,
    w: &mut World,
    ch: &ChamberWalls,
    phase: Phase,
    fraction: f64,
) -> bool {
    if mon.reads_particles(w, phase) {
        w.settle();
    }
    mon.tick(w, ch, phase, fraction)
}

/// Run a phase's steps and settle the world whatever way they end, so that what follows
/// (a checkpoint, the next phase, the results) reads a complete state.
fn settled<T>(w: &mut World, run: impl FnOnce(&mut World) -> T) -> T {
    let r = run(w);
    w.settle();
    r
}

/// Why a phase stopped early.
#[derive(Debug, Clone, PartialEq)]
pub enum Stop {
    Cancelled,
    /// A numerical failure, with its diagnostic.
    Failed(String),
}

/// Checks after each step: divergence and finiteness.
fn check(w: &World) -> Result<(), Stop> {
    if let Some(d) = &w.divergence {
        return Err(Stop::Failed(format!(
            "step {}: particle {}: {}; resultant force {:.3e} N",
            d.step, d.particle, d.what, d.force
        )));
    }
    // Non-finite values spread within a step or two; checking every 64 steps is cheap.
    if w.step_count.is_multiple_of(64) {
        if let Some(i) = w.check_finite() {
            return Err(Stop::Failed(format!(
                "step {}: particle {i}: non-finite position or velocity (position {:?}, velocity {:?}, resultant force {:.3e} N)",
                w.step_count, w.positions[i], w.velocities[i], w.forces[i].length()
            )));
        }
        if !w.dt.is_finite() || w.dt <= 0.0 {
            return Err(Stop::Failed(format!(
                "step {}: time step {} is not usable",
                w.step_count, w.dt
            )));
        }
    }
    Ok(())
}

/// One step with the chamber's areas kept current. Its second half-kick is left for the
/// next step's drift (one pass fewer over the particles) unless the checks read velocities.
fn step(w: &mut World, ch: &ChamberWalls) -> Result<(), Stop> {
    ch.update_areas(w);
    w.step_deferred();
    if w.divergence.is_some() || w.step_count.is_multiple_of(64) {
        w.settle();
    }
    check(w)
}

/// Counts consecutive checks that pass, so one lucky instant does not end a stage.
struct Settled {
    streak: u32,
}

impl Settled {
    fn update(&mut self, ok: bool) -> bool {
        self.streak = if ok { self.streak + 1 } else { 0 };
        self.streak >= 5
    }
}

/// Steps between convergence checks of quasi-static stages.
const CHECK_EVERY: u64 = 50;

/// Below this many times `blow.rest_velocity`, a blow measures the unbalanced-force ratio
/// on the next step, for the rest test.
const REST_WATCH: f64 = 10.0;

#[allow(clippy::too_many_arguments)]
/// Servo the chamber to `target` until the stresses are within tolerance and the packing
/// is in equilibrium. Returns the steps used.
fn hold_stress(
    w: &mut World,
    ch: &ChamberWalls,
    p: &Preset,
    mon: &mut dyn Monitor,
    phase: Phase,
    target: f64,
    unbalanced_limit: f64,
    tol: f64,
) -> Result<u64, Stop> {
    ch.set_servo(w, Some(target));
    let mut settled = Settled { streak: 0 };
    let budget = p.numerics.max_stage_steps;
    for k in 0..budget {
        if k % CHECK_EVERY == 0 {
            w.measure_unbalanced_next_step();
        }
        step(w, ch)?;
        if !tick(mon, w, ch, phase, (k as f64 / budget as f64).min(0.99)) {
            return Err(Stop::Cancelled);
        }
        if k % CHECK_EVERY == 0 {
            let ok = ch.stress_error(w, target) < tol && w.unbalanced < unbalanced_limit;
            if settled.update(ok) {
                return Ok(k);
            }
        }
    }
    Err(Stop::Failed(format!(
        "{}: walls did not reach {target:.0} Pa within numerics.max_stage_steps = {budget} (stresses {:?} Pa, unbalanced {:.3})",
        phase.label(),
        ch.stresses(w).map(|s| s.round()),
        w.unbalanced
    )))
}

fn set_drive(w: &mut World, d: RodDrive) {
    if let Some(r) = &mut w.rod {
        r.drive = d;
    }
}
