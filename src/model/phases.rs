//! The phases of an SPT run on a [`World`]: specimen preparation (radius expansion,
//! compression to the initial stress, friction reset and confinement ramp), rod
//! installation, and blows with their measures (model.md §4–7).
//!
//! Phases report through a [`Monitor`]; they know nothing of sinks or files.

use crate::model::preset::{Blow, BlowWalls, Preset};
use crate::model::scene::Chamber;
use crate::protocol::events::{BlowEnd, BlowResult, BlowSample, Ledger, Phase};
use crate::protocol::summary::{EquilibriumCheck, SeatingSummary};
use crate::sim::driving::Fairhurst;
use crate::sim::{RodDrive, World};

/// What phases report to.
pub trait Monitor {
    /// Called every step (keep it cheap); return false to stop the run (cancel).
    fn tick(&mut self, world: &World, chamber: &Chamber, phase: Phase, stage_fraction: f64)
        -> bool;
    /// A blow time-series sample.
    fn sample(&mut self, world: &World, chamber: &Chamber, sample: &BlowSample);
    /// A line for the log.
    fn log(&mut self, line: String);
    /// Whether the coming tick in `phase` reads particle velocities or forces: the world
    /// is then settled first (see [`World::step_deferred`]).
    fn reads_particles(&self, _world: &World, _phase: Phase) -> bool {
        true
    }
}

/// The monitor's tick, on a settled world if it reads particles.
fn tick(mon: &mut dyn Monitor, w: &mut World, ch: &Chamber, phase: Phase, fraction: f64) -> bool {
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
fn step(w: &mut World, ch: &Chamber) -> Result<(), Stop> {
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
    ch: &Chamber,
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

/// Prepare the specimen: expansion at fixed walls and reduced friction, compression to
/// the initial stress, friction reset, ramp to the confinement and equilibrium.
pub fn prepare(
    w: &mut World,
    ch: &Chamber,
    final_radii: &[f64],
    p: &Preset,
    mon: &mut dyn Monitor,
) -> Result<(), Stop> {
    settled(w, |w| prepare_steps(w, ch, final_radii, p, mon))
}

fn prepare_steps(
    w: &mut World,
    ch: &Chamber,
    final_radii: &[f64],
    p: &Preset,
    mon: &mut dyn Monitor,
) -> Result<(), Stop> {
    let sp = &p.specimen;
    // The stages read the unbalanced-force ratio every CHECK_EVERY steps only.
    w.set_unbalanced_on_request(true);
    w.set_density_scale(p.numerics.density_scale);
    w.params.damping = p.damping.prepare;
    w.law.friction = sp.prep_friction;
    ch.set_servo(w, None);
    // 1. Radius expansion at fixed walls. Growth slows as the wall stress approaches a
    // limit (the confinement, at least 4× the initial stress) and pauses above it, so the packing rearranges instead
    // of being crushed; a target the packing cannot reach at this friction jams it, and is
    // reported rather than forced.
    let mut expand_steps = (p.numerics.max_stage_steps / 20).clamp(2000, 40_000);
    let limit = (4.0 * sp.initial_stress).max(sp.confinement).max(1e3);
    // Keep the largest radius growing no faster than EXPAND_SPEED: a stiffer material or a
    // smaller r_min shrinks Δt, and a fixed step count would then expand faster in sim time
    // than the packing can relax (contacts overrun the overlap cap).
    const EXPAND_SPEED: f64 = 0.1;
    // `final_radii` and `start` are by particle id; the world's slots are renumbered at
    // every rebuild (spatial sort), so every use maps a slot through `World::ids`.
    let mut start = vec![0.0; w.len()];
    for (slot, &id) in w.ids().iter().enumerate() {
        start[id as usize] = w.radii[slot];
    }
    let growth = final_radii
        .iter()
        .zip(&start)
        .map(|(r1, r0)| r1 - r0)
        .fold(0.0, f64::max);
    if w.dt > 0.0 && growth > 0.0 {
        let by_rate = (growth / (EXPAND_SPEED * w.dt)).ceil() as u64;
        expand_steps = expand_steps.max(by_rate.min(p.numerics.max_stage_steps));
    }
    let mut s = 0.0f64;
    let mut k = 0u64;
    while s < 1.0 {
        let mean = ch.stresses(w).iter().sum::<f64>() / 3.0;
        let rate = (1.0 - mean / limit).clamp(0.0, 1.0);
        s = (s + rate / expand_steps as f64).min(1.0);
        let (radii, ids) = w.radii_and_ids_mut();
        for (r, &id) in radii.iter_mut().zip(ids) {
            let (r0, r1) = (start[id as usize], final_radii[id as usize]);
            *r = r0 + (r1 - r0) * s;
        }
        step(w, ch)?;
        if !tick(mon, w, ch, Phase::Expand, s * 0.5) {
            return Err(Stop::Cancelled);
        }
        k += 1;
        if k > p.numerics.max_stage_steps {
            let solid: f64 = w
                .radii
                .iter()
                .map(|r| 4.0 / 3.0 * std::f64::consts::PI * r.powi(3))
                .sum();
            return Err(Stop::Failed(format!(
                "specimen.porosity {} is not reachable at specimen.prep_friction {}: the packing jammed at porosity {:.4} (radius factor {:.4}, wall stress {:.0} Pa) within numerics.max_stage_steps = {}; raise specimen.porosity",
                sp.porosity,
                sp.prep_friction,
                1.0 - solid / ch.volume(w),
                start[0] / final_radii[0] + (1.0 - start[0] / final_radii[0]) * s,
                mean,
                p.numerics.max_stage_steps
            )));
        }
    }
    let (radii, ids) = w.radii_and_ids_mut();
    for (r, &id) in radii.iter_mut().zip(ids) {
        *r = final_radii[id as usize];
    }
    // Let the expanded packing settle a little; a loose (unjammed) one has nothing to
    // settle and goes on to the compression.
    let mut settled = Settled { streak: 0 };
    let budget = expand_steps;
    for k in 0..budget {
        if k % CHECK_EVERY == 0 {
            w.measure_unbalanced_next_step();
        }
        step(w, ch)?;
        if !tick(
            mon,
            w,
            ch,
            Phase::Expand,
            0.5 + 0.5 * (k as f64 / budget as f64),
        ) {
            return Err(Stop::Cancelled);
        }
        if k % CHECK_EVERY == 0 && settled.update(w.unbalanced < sp.unbalanced_ratio) {
            break;
        }
    }
    mon.log(format!(
        "expanded over {expand_steps} steps to porosity {:.4}, stresses {:?} Pa",
        ch.porosity(w),
        ch.stresses(w).map(|s| s.round())
    ));
    // 2. Isotropic compression to the initial stress at the reduced friction.
    // A frictionless packing at a few kPa keeps creeping; its balance is checked at the end
    // of the confinement stage, with the calibrated friction.
    hold_stress(
        w,
        ch,
        p,
        mon,
        Phase::Compress,
        sp.initial_stress,
        f64::INFINITY,
        0.1,
    )?;
    mon.log(format!(
        "compressed to {:.0} Pa, porosity {:.4}",
        sp.initial_stress,
        ch.porosity(w)
    ));
    // 3. Friction reset, stress ramp, equilibrium.
    w.law.friction = p.sand.friction;
    let ramp = (p.numerics.max_stage_steps / 20).clamp(2000, 40_000);
    ch.set_servo(w, Some(sp.initial_stress));
    for k in 0..ramp {
        let s = (k + 1) as f64 / ramp as f64;
        let target = sp.initial_stress + (sp.confinement - sp.initial_stress) * s;
        for i in [ch.bottom, ch.top, ch.lateral] {
            if let Some(servo) = &mut w.walls[i].servo {
                servo.target = target;
            }
        }
        step(w, ch)?;
        if !tick(mon, w, ch, Phase::Confine, 0.5 * s) {
            return Err(Stop::Cancelled);
        }
    }
    hold_stress(
        w,
        ch,
        p,
        mon,
        Phase::Confine,
        sp.confinement,
        sp.unbalanced_ratio,
        sp.stress_tolerance,
    )?;
    Ok(())
}

/// Install the rod: push at `install.speed` until the tip is `install.depth` below the top
/// wall, pull back `install.pullback`, hold and let the packing equilibrate. The world
/// must already have the rod, tip just above the top wall.
/// Soil resistance met while pushing, N.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PushForce {
    pub max: f64,
    /// Mean over the last quarter of the push.
    pub final_mean: f64,
    /// Tip depth where the resistance reached the push capacity, if it did (refusal), m.
    pub refusal_depth: Option<f64>,
    /// Largest contact overlap / smaller radius during the push and pull-back: how close
    /// the installation came to its cap (`install.overlap_cap`, else `numerics.overlap_cap`).
    pub max_overlap: f64,
}

pub fn install(
    w: &mut World,
    ch: &Chamber,
    p: &Preset,
    mon: &mut dyn Monitor,
) -> Result<PushForce, Stop> {
    settled(w, |w| install_steps(w, ch, p, mon))
}

fn install_steps(
    w: &mut World,
    ch: &Chamber,
    p: &Preset,
    mon: &mut dyn Monitor,
) -> Result<PushForce, Stop> {
    let Some(inst) = &p.install else {
        return Ok(PushForce::default());
    };
    w.set_unbalanced_on_request(true);
    // A push that met the overlap cap (the world's state says so): name the field that
    // sets it here.
    let in_install = |w: &World, e: Stop| match e {
        Stop::Failed(m) if w.overlap_ratio > w.params.overlap_cap => Stop::Failed(format!(
            "{m} (installing: the cap is install.overlap_cap, else numerics.overlap_cap)"
        )),
        other => other,
    };
    let mut push = PushForce::default();
    let (mut sum, mut count) = (0.0, 0u64);
    w.set_density_scale(p.numerics.install_density_scale);
    w.params.damping = p.damping.prepare;
    ch.set_servo(w, Some(p.specimen.confinement));
    let total = inst.depth + inst.pullback;
    let rod_tip = |w: &World| w.rod.as_ref().map_or(0.0, |r| r.tip_z);
    let start = rod_tip(w);
    let limit = p.push_limit();
    let blow_cap = w.params.overlap_cap;
    w.params.overlap_cap = inst.overlap_cap.unwrap_or(blow_cap);
    set_drive(w, RodDrive::Velocity(-inst.speed));
    // A log line per centimetre of depth: where the tip load builds up.
    let (mut next_cm, mut cm_overlap, mut cm_force) = (1u32, 0.0f64, 0.0f64);
    loop {
        step(w, ch).map_err(|e| in_install(w, e))?;
        let depth = ch.z_top(w) - rod_tip(w);
        let soil = w.rod.as_ref().map_or(0.0, |r| r.soil_force);
        cm_overlap = cm_overlap.max(w.overlap_ratio);
        cm_force = cm_force.max(soil);
        if depth >= 0.01 * f64::from(next_cm) {
            mon.log(format!(
                "push: tip {next_cm} cm deep, resistance up to {:.1} kN, largest overlap {:.3} R",
                cm_force / 1e3,
                cm_overlap
            ));
            (next_cm, cm_overlap, cm_force) = (next_cm + 1, 0.0, 0.0);
        }
        let frac = ((start - rod_tip(w)) / (start - ch.z_top(w) + total)).clamp(0.0, 1.0);
        if !tick(mon, w, ch, Phase::Install, 0.8 * frac) {
            return Err(Stop::Cancelled);
        }
        push.max = push.max.max(soil);
        push.max_overlap = push.max_overlap.max(w.overlap_ratio);
        if depth >= 0.75 * inst.depth {
            sum += soil;
            count += 1;
        }
        // Refusal: the resistance reached the push capacity. (A refusal on a contact's
        // overlap nearing the cap was tried: the full-scale μ = 0.28 push reaches 0.09 R at
        // the rim transiently, so it stopped normal installations at 7 cm.)
        if soil >= limit {
            push.refusal_depth = Some(depth);
            break;
        }
        if depth >= inst.depth {
            break;
        }
    }
    let bottom = rod_tip(w);
    set_drive(w, RodDrive::Velocity(inst.speed));
    while rod_tip(w) - bottom < inst.pullback {
        step(w, ch).map_err(|e| in_install(w, e))?;
        push.max_overlap = push.max_overlap.max(w.overlap_ratio);
        if !tick(mon, w, ch, Phase::Install, 0.8) {
            return Err(Stop::Cancelled);
        }
    }
    push.final_mean = sum / count.max(1) as f64;
    set_drive(w, RodDrive::Velocity(0.0));
    hold_stress(
        w,
        ch,
        p,
        mon,
        Phase::Install,
        p.specimen.confinement,
        p.specimen.unbalanced_ratio,
        p.specimen.stress_tolerance,
    )
    .map_err(|e| in_install(w, e))?;
    // The blows run under the general cap: a contact the pull-back and hold did not relax
    // below it would stop the first blow, so say so here, where it was made.
    w.params.overlap_cap = blow_cap;
    if w.overlap_ratio > blow_cap {
        return Err(Stop::Failed(format!(
            "after the pull-back and hold a contact still overlaps {:.3} of the smaller radius, above numerics.overlap_cap {blow_cap} that the blows run under (install.overlap_cap {} allowed it while pushing)",
            w.overlap_ratio,
            inst.overlap_cap.unwrap_or(blow_cap)
        )));
    }
    Ok(push)
}

fn set_drive(w: &mut World, d: RodDrive) {
    if let Some(r) = &mut w.rod {
        r.drive = d;
    }
}

/// Energies at the start of a blow, to measure changes against.
struct Baseline {
    kinetic: f64,
    strain: f64,
    moment_z: f64,
}

fn ledger_now(w: &World, base: &Baseline, g: f64) -> Ledger {
    let kinetic = w.kinetic_energy() - base.kinetic;
    let strain = w.strain_energy() - base.strain;
    let slip = w.slip_energy();
    let damping = w.damping_energy() + w.ledger.rod_damping;
    let gravity = if w.params.particle_gravity > 0.0 {
        g * (base.moment_z - w.mass_moment_z())
    } else {
        0.0
    };
    let l = &w.ledger;
    let input = l.w_h + l.u_r + l.wall_work + gravity;
    Ledger {
        input,
        kinetic,
        strain,
        slip,
        damping,
        wall_work: l.wall_work,
        confinement_work: l.confinement_work,
        residual: input - (kinetic + strain + slip + damping),
    }
}

/// Walls from seating on, as `blow.walls` says, with the servo's response fixed in sim time
/// (so that Δρ does not depend on Δt). Call after Δt is set: the servo's speed cap follows it.
fn blow_walls(w: &mut World, ch: &Chamber, p: &Preset, b: &Blow) {
    let target = p.specimen.confinement;
    match b.walls {
        BlowWalls::Servo => ch.set_servo(w, Some(target)),
        BlowWalls::Held => ch.set_servo(w, None),
        BlowWalls::Lid => {
            ch.set_servo(w, Some(target));
            ch.hold(w, ch.top);
        }
    }
    let tau = b.servo_response.unwrap_or_else(|| w.rayleigh_dt());
    ch.set_servo_response(w, tau);
    // A servo wall in a blow follows a packing whose grains move at up to the rod's speed:
    // the quasi-static cap would hold it back and let its stress run above the target.
    let r_min = w.radii.iter().cloned().fold(f64::INFINITY, f64::min);
    let cap = BLOW_WALL_STEP * r_min / w.dt;
    for wall in &mut w.walls {
        if let Some(s) = &mut wall.servo {
            s.max_speed = cap;
        }
    }
}

/// How far a servo wall may move in one step of seating or a blow, as a fraction of the
/// smallest radius (ten times the quasi-static phases' cap, and no cap in m/s).
const BLOW_WALL_STEP: f64 = 2e-3;

/// The settling criterion of model.md §5: the rod slower than `blow.rest_velocity`, the mean
/// unbalanced-force ratio below `blow.rest_unbalanced` and every servo wall slower than
/// `blow.rest_wall_speed`, all for `blow.rest_duration`.
struct RestWatch {
    since: Option<f64>,
    /// The rod was within REST_WATCH × rest_velocity after the last step: the next step
    /// measures the unbalanced-force ratio.
    slow: bool,
}

impl RestWatch {
    fn new() -> Self {
        RestWatch {
            since: None,
            slow: false,
        }
    }

    /// After a step at time `t` (which measured the unbalanced ratio if `measured`): whether
    /// rest has now held for the whole `rest_duration`.
    fn update(&mut self, w: &World, b: &Blow, t: f64, measured: bool) -> bool {
        let v = w.rod.as_ref().map_or(0.0, |r| r.velocity.abs());
        self.slow = v < REST_WATCH * b.rest_velocity;
        let walls_still = w
            .walls
            .iter()
            .all(|wall| wall.servo.is_none() || wall.speed.abs() < b.rest_wall_speed);
        let ok = measured && v < b.rest_velocity && w.unbalanced < b.rest_unbalanced && walls_still;
        if !ok {
            self.since = None;
            return false;
        }
        let since = *self.since.get_or_insert(t);
        t - since >= b.rest_duration
    }
}

/// Free the rod (mass from the preset) under gravity and an optional driving force, with
/// local damping `alpha` on its net force.
fn free_rod(w: &mut World, mass: f64, force: Option<Fairhurst>, alpha: f64) {
    let t0 = w.time;
    if let Some(r) = &mut w.rod {
        r.mass = mass;
        r.drive = RodDrive::Free { force, t0 };
        r.damping = alpha;
    }
}

/// Seating (model.md §5.1): the rod, freed from the installation's hold, sinks under its
/// own weight (no driving force) at the settling damping, with the blows' walls, until at
/// rest by the settling criterion or `blow.max_duration`.
pub fn seat(
    w: &mut World,
    ch: &Chamber,
    p: &Preset,
    mon: &mut dyn Monitor,
) -> Result<SeatingSummary, Stop> {
    settled(w, |w| seat_steps(w, ch, p, mon))
}

fn seat_steps(
    w: &mut World,
    ch: &Chamber,
    p: &Preset,
    mon: &mut dyn Monitor,
) -> Result<SeatingSummary, Stop> {
    let (Some(b), Some(rod_p)) = (&p.blow, &p.rod) else {
        return Err(Stop::Failed("seating needs [blow] and [rod]".into()));
    };
    let wall_clock = std::time::Instant::now();
    w.params.dt_fraction = p.numerics.blow_fraction();
    w.set_density_scale(1.0);
    w.set_unbalanced_on_request(true);
    w.params.damping = p.damping.settle();
    blow_walls(w, ch, p, b);
    free_rod(w, rod_p.mass(), None, p.damping.settle());
    // As the blow does: the lists rebuilt here, so seating starts from the same lists
    // whether the installed state came from a checkpoint (whose save rebuilds) or not.
    w.set_spatial_sort(true);
    let depth = |w: &World| ch.z_top(w) - w.rod.as_ref().map_or(0.0, |r| r.tip_z);
    let depth0 = depth(w);
    let (t0, steps0) = (w.time, w.step_count);
    let mut watch = RestWatch::new();
    let end;
    loop {
        let measured = watch.slow;
        if measured {
            w.measure_unbalanced_next_step();
        }
        step(w, ch)?;
        let t = w.time - t0;
        if !tick(mon, w, ch, Phase::Seating, (t / b.max_duration).min(0.99)) {
            return Err(Stop::Cancelled);
        }
        if watch.update(w, b, t, measured) {
            end = BlowEnd::Rest;
            break;
        }
        if t >= b.max_duration {
            end = BlowEnd::MaxDuration;
            break;
        }
    }
    let s = SeatingSummary {
        sink: depth(w) - depth0,
        duration: w.time - t0,
        end: Some(end),
        stresses: ch.stresses(w),
        unbalanced: w.unbalanced,
        steps: w.step_count - steps0,
        wall_seconds: wall_clock.elapsed().as_secs_f64(),
        from_checkpoint: false,
        equilibrium: None,
    };
    mon.log(format!(
        "seating: the rod sank {:.3} mm under its weight in {:.1} ms ({}), stresses {:.1} / {:.1} / {:.1} kPa, unbalanced {:.1e}",
        s.sink * 1e3,
        s.duration * 1e3,
        match end {
            BlowEnd::Rest => "at rest".to_string(),
            _ => format!("stopped by blow.max_duration = {} s before rest", b.max_duration),
        },
        s.stresses[0] / 1e3,
        s.stresses[1] / 1e3,
        s.stresses[2] / 1e3,
        s.unbalanced
    ));
    Ok(s)
}

/// The pre-blow equilibrium check: a copy of the state with every wall and the rod held,
/// stepped at the blow's damping for `duration`. A state in equilibrium keeps its wall
/// stresses; one still contracting loses them.
pub fn equilibrium_check(
    w: &World,
    ch: &Chamber,
    p: &Preset,
    duration: f64,
) -> Result<EquilibriumCheck, Stop> {
    let mut w = w.clone();
    w.settle();
    ch.update_areas(&mut w);
    ch.set_servo(&mut w, None);
    set_drive(&mut w, RodDrive::Velocity(0.0));
    w.params.damping = p.damping.blow;
    w.params.dt_fraction = p.numerics.blow_fraction();
    w.set_density_scale(1.0);
    let start = ch.stresses(&w);
    let t0 = w.time;
    let mut max_rel: f64 = 0.0;
    while w.time - t0 < duration {
        step(&mut w, ch)?;
        for (s, s0) in ch.stresses(&w).iter().zip(&start) {
            max_rel = max_rel.max((s / s0 - 1.0).abs());
        }
    }
    Ok(EquilibriumCheck {
        duration: w.time - t0,
        start,
        end: ch.stresses(&w),
        max_relative_change: max_rel,
    })
}

/// Run one blow from the current state and measure it (model.md §5–7): the dynamic stage
/// at `damping.blow` until the rod's velocity first falls to zero after t_max (t_switch),
/// then the settling stage at the settling damping (on the rod too) until at rest. Δρ is
/// the set relative to the top plate.
pub fn blow(
    w: &mut World,
    ch: &Chamber,
    p: &Preset,
    number: u32,
    mon: &mut dyn Monitor,
) -> Result<BlowResult, Box<(Stop, Option<BlowResult>)>> {
    let (Some(b), Some(h), Some(rod_p)) = (&p.blow, &p.hammer, &p.rod) else {
        return Err(Box::new((
            Stop::Failed("a blow needs [blow], [hammer] and [rod]".into()),
            None,
        )));
    };
    let g = p.gravity.acceleration;
    let wall_clock = std::time::Instant::now();
    // The blow's own Δt fraction; `set_density_scale` recomputes Δt with it.
    w.params.dt_fraction = p.numerics.blow_fraction();
    w.set_density_scale(1.0);
    // The unbalanced-force ratio is measured for the samples, the last step and, while
    // the rod is slow in the settling, the rest test (see the loop).
    w.set_unbalanced_on_request(true);
    w.params.damping = p.damping.blow;
    blow_walls(w, ch, p, b);
    let force = Fairhurst::new(
        &h.params(),
        b.eta_d,
        rod_p.area,
        rod_p.density,
        rod_p.length,
        g,
    );
    let t0 = w.time;
    let steps0 = w.step_count;
    let rebuilds0 = w.rebuilds;
    free_rod(w, rod_p.mass(), Some(force), 0.0);
    // The scene renumbers particles along a Morton curve from the start; turning it on again
    // rebuilds the lists here, so a blow starts from the same lists whether the state came
    // from a checkpoint or not.
    w.set_spatial_sort(true);
    w.set_ledger(true);
    let base = Baseline {
        kinetic: w.kinetic_energy(),
        strain: w.strain_energy(),
        moment_z: w.mass_moment_z(),
    };
    let tip0 = w.rod.as_ref().map_or(0.0, |r| r.tip_z);
    let top0 = ch.z_top(w);
    // The set relative to the top plate (held with `lid`; with `servo` it moves too).
    let set = |w: &World| {
        let tip = w.rod.as_ref().map_or(0.0, |r| r.tip_z);
        (tip0 - tip) - (top0 - ch.z_top(w))
    };
    let mut peak = 0.0f64;
    let sample_dt = 2e-5;
    let mut next_sample = 0.0;
    let mut sampled_last = false;
    let mut settling = false;
    let mut switch: Option<(f64, f64, f64)> = None;
    let sample_now = |w: &World, settling: bool| {
        let rod = w
            .rod
            .as_ref()
            .map(|r| (r.velocity, r.soil_force, r.last_drive));
        let (vz, soil, drv) = rod.unwrap_or_default();
        BlowSample {
            blow: number,
            t: w.time - t0,
            sim_time: w.time,
            f_drv: drv,
            f_soil: soil,
            velocity: -vz,
            penetration: set(w),
            w_h: w.ledger.w_h,
            u_r: w.ledger.u_r,
            e_blow: w.ledger.w_h + w.ledger.u_r,
            ledger: ledger_now(w, &base, g),
            unbalanced: w.unbalanced,
            settling,
        }
    };
    let end;
    let mut stop: Option<Stop> = None;
    let mut watch = RestWatch::new();
    loop {
        // The step that reaches the next sample time sums the strain energy and the
        // unbalanced force on the way (the same test as `sampled_last` below, in the same
        // floating-point operations), and so does the last one.
        let ahead = w.time + w.dt - t0;
        if ahead >= next_sample {
            w.measure_strain_next_step();
        }
        // The rest test needs the ratio only on steps that end with the rod slower than
        // rest_velocity: measured after every settling step that ended below REST_WATCH
        // times it.
        let measured = ahead >= next_sample || ahead >= b.max_duration || (settling && watch.slow);
        if measured {
            w.measure_unbalanced_next_step();
        }
        if let Err(s) = step(w, ch) {
            stop = Some(s);
            end = BlowEnd::Cancelled;
            break;
        }
        let t = w.time - t0;
        let vz = w.rod.as_ref().map_or(0.0, |r| r.velocity);
        let now = set(w);
        peak = peak.max(now);
        sampled_last = t >= next_sample;
        if sampled_last {
            next_sample = t + sample_dt;
            w.settle();
            mon.sample(w, ch, &sample_now(w, settling));
        }
        if !tick(
            mon,
            w,
            ch,
            Phase::Blow(number),
            // Against the hard stop: the ETA is then an upper bound.
            (t / b.max_duration).min(0.99),
        ) {
            stop = Some(Stop::Cancelled);
            end = BlowEnd::Cancelled;
            break;
        }
        if settling {
            if watch.update(w, b, t, measured) {
                end = BlowEnd::Rest;
                break;
            }
        } else {
            // The deepest point: the rod's velocity first falls to zero after t_max.
            if switch.is_none() && t > force.t_max && vz >= 0.0 {
                switch = Some((t, now, w.ledger.w_h + w.ledger.u_r));
                mon.log(format!(
                    "blow {number}: deepest at {:.2} ms, {:.3} mm; settling{}",
                    t * 1e3,
                    now * 1e3,
                    if b.switch_delay > 0.0 {
                        format!(" from {:.2} ms", (t + b.switch_delay) * 1e3)
                    } else {
                        String::new()
                    }
                ));
            }
            if let Some((t_switch, _, _)) = switch {
                if t >= t_switch + b.switch_delay {
                    settling = true;
                    w.params.damping = p.damping.settle();
                    if let Some(r) = &mut w.rod {
                        r.damping = p.damping.settle();
                    }
                }
            }
        }
        if t >= b.max_duration {
            end = BlowEnd::MaxDuration;
            break;
        }
    }
    w.settle();
    // The series ends on the blow's final state, so its last row is the summary's.
    if !sampled_last && !matches!(end, BlowEnd::Cancelled) {
        mon.sample(w, ch, &sample_now(w, settling));
    }
    if let Some(r) = &mut w.rod {
        r.damping = 0.0;
    }
    let t_eq = w.time - t0;
    let ledger = ledger_now(w, &base, g);
    let (w_h, u_r) = (w.ledger.w_h, w.ledger.u_r);
    let e_blow = w_h + u_r;
    let er = e_blow / (h.mass * g * h.drop);
    let penetration = set(w);
    let n = (penetration > 0.0).then(|| 0.30 / penetration);
    let result = BlowResult {
        blow: number,
        eta_d: b.eta_d,
        rod_length: rod_p.length,
        rod_mass: rod_p.mass(),
        f_max: force.f_max,
        t_max: force.t_max,
        t_eq,
        end,
        t_switch: switch.map(|s| s.0),
        w_h,
        u_r,
        e_blow,
        er,
        penetration,
        penetration_peak: peak,
        penetration_switch: switch.map_or(0.0, |s| s.1),
        seating_sink: 0.0,
        e_blow_switch: switch.map_or(e_blow, |s| s.2),
        r_eff: (penetration > 0.0).then(|| e_blow / penetration),
        push_resistance: 0.0,
        walls: b.walls,
        end_velocity: -w.rod.as_ref().map_or(0.0, |r| r.velocity),
        n,
        n60: n.map(|n| n * er / 0.6),
        ledger,
        confinement: p.specimen.confinement,
        steps: w.step_count - steps0,
        rebuilds: w.rebuilds - rebuilds0,
        wall_seconds: wall_clock.elapsed().as_secs_f64(),
    };
    w.set_ledger(false);
    match stop {
        Some(s) => Err(Box::new((s, Some(result)))),
        None => Ok(result),
    }
}
