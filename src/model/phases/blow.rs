//! Seating and blows (model.md §5–7): the rod freed under its weight, then each blow's
//! dynamic and settling stages with the energy ledger and the settled set.

use super::stage::{Stage as RunStage, StageRod, StageSettings};
use super::*;
use crate::model::preset::{
    Blow, DrivingModel, Hammer, Preset, Rest, RodSpec, SeatingInputs, SwitchAt,
};
use crate::protocol::events::{BlowEnd, BlowResult, Ledger};
use crate::protocol::measures::{HammerImpact, RestLastUnmet, WaveBlow, ER_REFERENCE, SPT_DEPTH};
use crate::protocol::summary::{EquilibriumCheck, SeatingSummary};
use crate::sim::driving::Fairhurst;
use crate::sim::wave::{BarParams, Bars, HammerStart};
use crate::sim::world::WaveRod;

/// Energies at the start of a blow, to measure changes against.
struct Baseline {
    kinetic: f64,
    strain: f64,
    moment_z: f64,
    /// The rod bar's kinetic and strain energy under `wave`.
    bars: (f64, f64),
}

/// The rod bar's kinetic and strain energy under `wave` (None for the rigid rod, whose
/// kinetic energy is the world's).
fn bar_energies(w: &World) -> Option<(f64, f64)> {
    let wr = w.rod.as_ref()?.wave.as_ref()?;
    let e = wr.bars.energies();
    Some((e.rod_kinetic, e.rod_strain))
}

fn ledger_now(w: &World, base: &Baseline, g: f64) -> Ledger {
    let mut kinetic = w.kinetic_energy() - base.kinetic;
    let mut strain = w.strain_energy() - base.strain;
    if let Some((k, s)) = bar_energies(w) {
        kinetic += k - base.bars.0;
        strain += s - base.bars.1;
    }
    let slip = w.slip_energy();
    let damping = w.damping_energy() + w.ledger.rod_damping;
    let gravity = if w.params.particle_gravity > 0.0 {
        g * (base.moment_z - w.mass_moment_z())
    } else {
        0.0
    };
    let l = &w.ledger;
    let input = l.w_h + l.u_r + l.wall_work + gravity + l.inertia_change;
    Ledger {
        input,
        kinetic,
        strain,
        slip,
        damping,
        wall_work: l.wall_work,
        confinement_work: l.confinement_work,
        inertia_change: l.inertia_change,
        residual: input - (kinetic + strain + slip + damping),
    }
}

/// Sim time between a blow's samples (`blows.csv` rows), s.
pub const SAMPLE_INTERVAL: f64 = 2e-5;

/// The settling criterion of model.md §5: the rod slower than `blow.rest_velocity`, the mean
/// unbalanced-force ratio below `blow.rest_unbalanced` and every servo wall slower than
/// `blow.rest_wall_speed`, all for `blow.rest_duration`.
struct RestWatch {
    since: Option<f64>,
    /// When each part of the criterion last failed (from the first step watched on, so a
    /// part that never failed reads the watch's start).
    last_unmet: Option<RestLastUnmet>,
    /// The rod was within REST_WATCH × rest_velocity after the last step: the next step
    /// measures the unbalanced-force ratio.
    slow: bool,
}

impl RestWatch {
    fn new() -> Self {
        RestWatch {
            since: None,
            last_unmet: None,
            slow: false,
        }
    }

    /// After a step at time `t` (which measured the unbalanced ratio if `measured`): whether
    /// rest has now held for the whole `rest_duration`.
    fn update(&mut self, w: &World, rest: &Rest, t: f64, measured: bool) -> bool {
        let mut v = w.rod.as_ref().map_or(0.0, |r| r.velocity.abs());
        // Under `wave` the rod and the hammer wait for every cell of both bars.
        if let Some(wr) = w.rod.as_ref().and_then(|r| r.wave.as_ref()) {
            let (vh, vr) = wr.bars.max_speeds();
            v = v.max(vh).max(vr);
        }
        self.slow = v < REST_WATCH * rest.velocity;
        let walls_still = w
            .walls
            .iter()
            .all(|wall| wall.servo.is_none() || wall.speed.abs() < rest.wall_speed);
        let rod_still = v < rest.velocity;
        let balanced = measured && w.unbalanced < rest.unbalanced;
        let last = self.last_unmet.get_or_insert(RestLastUnmet {
            rod: t,
            unbalanced: t,
            walls: t,
        });
        if !rod_still {
            last.rod = t;
        }
        if measured && !balanced {
            last.unbalanced = t;
        }
        if !walls_still {
            last.walls = t;
        }
        let ok = rod_still && balanced && walls_still;
        if !ok {
            self.since = None;
            return false;
        }
        let since = *self.since.get_or_insert(t);
        t - since >= rest.duration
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
        r.wave = None;
    }
}

/// The bars of a `wave` blow (model.md §6b): the hammer struck at v0 = η_d·√(2gh) in
/// contact with the anvil, the rod in its static state under its weight; the rod body
/// follows the bar's bottom end with no mass of its own.
fn wave_rod(w: &mut World, h: &Hammer, rod_p: &RodSpec, p: &Preset, eta_d: f64) {
    let g = p.gravity.acceleration;
    let params = BarParams {
        modulus: h.modulus,
        density: rod_p.density,
        hammer_length: h.length,
        hammer_area: h.area,
        rod_length: rod_p.length,
        rod_area: rod_p.area,
        gravity: g,
        max_cell: p.driving.cell,
    };
    let v0 = eta_d * (2.0 * g * h.drop).sqrt();
    let bars = Bars::new(&params, HammerStart::Struck(v0), true);
    let t0 = w.time;
    if let Some(r) = &mut w.rod {
        r.mass = 0.0;
        r.damping = 0.0;
        r.velocity = 0.0;
        r.drive = RodDrive::Wave;
        r.wave = Some(Box::new(WaveRod::new(bars, t0, r.tip_z)));
    }
}

/// The mean velocity of the rod bar, m/s (upwards positive, as the body's), if `wave`.
fn wave_mean_velocity(w: &World) -> Option<f64> {
    let wr = w.rod.as_ref()?.wave.as_ref()?;
    Some(-wr.bars.mean_velocities().1)
}

/// Whether the rod bar's kinetic and strain energy is below `blow.switch_wave_energy` of the
/// hammer's work so far (true without the field or the bars).
fn waves_quiet(w: &World, b: &Blow) -> bool {
    // The bars' energies are summed only when asked for: every step of the dynamic stage.
    let Some(f) = b.switch_wave_energy else {
        return true;
    };
    bar_energies(w).is_none_or(|(kinetic, strain)| kinetic + strain <= f * w.ledger.w_h)
}

/// What the bars did in the blow, for its result.
fn wave_result(w: &World) -> Option<Box<WaveBlow>> {
    let wr = w.rod.as_ref()?.wave.as_ref()?;
    let b = &wr.bars;
    let e = b.energies();
    let work = b.work();
    let (m_h, _) = b.masses();
    let e0 = b.initial_energies();
    let hammer_energy = e0.hammer_kinetic + e0.hammer_strain;
    let end = e.hammer_kinetic + e.hammer_strain;
    Some(Box::new(WaveBlow {
        impacts: b
            .impacts()
            .iter()
            .map(|i| HammerImpact {
                start: i.start,
                end: i.end,
                peak_force: i.peak_force,
                speed: i.speed,
                work: i.work,
                body_speed: i.body_speed,
            })
            .collect(),
        hammer_on_anvil: b.in_contact(),
        hammer_mass: m_h,
        hammer_energy,
        hammer_gravity_work: work.hammer_gravity,
        hammer_energy_end: end,
        hammer_residual: hammer_energy + work.hammer_gravity - work.top - work.hammer_damping - end,
        rod_energy_switch: None,
        rod_kinetic_end: e.rod_kinetic,
        rod_strain_end: e.rod_strain,
        cell: b.dx(),
        sub_step: b.dt(),
        cells: b.cells(),
    }))
}

/// Seating (model.md §5.1): the rod, freed from the installation's hold, sinks under its
/// own weight (no driving force) at the settling damping, with the blows' walls, until at
/// rest by the settling criterion or `blow.max_duration`. It reads only `inputs`, the
/// seated state's key.
pub fn seat(
    w: &mut World,
    ch: &ChamberWalls,
    inputs: &SeatingInputs,
    mon: &mut dyn Monitor,
) -> Result<SeatingSummary, Stop> {
    settled(w, |w| seat_steps(w, ch, inputs, mon))
}

fn seat_steps(
    w: &mut World,
    ch: &ChamberWalls,
    s: &SeatingInputs,
    mon: &mut dyn Monitor,
) -> Result<SeatingSummary, Stop> {
    let Some(rod_p) = &s.rod else {
        return Err(Stop::Failed("seating needs [rod]".into()));
    };
    let wall_clock = std::time::Instant::now();
    let stage = StageSettings::seating(s, w.params.overlap_cap);
    stage.enter(w, ch);
    w.set_unbalanced_on_request(true);
    free_rod(w, rod_p.mass(), None, stage.rod_damping());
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
        if !tick(mon, w, ch, Phase::Seating, (t / s.max_duration).min(0.99)) {
            return Err(Stop::Cancelled);
        }
        if watch.update(w, &s.rest, t, measured) {
            end = BlowEnd::Rest;
            break;
        }
        if t >= s.max_duration {
            end = BlowEnd::MaxDuration;
            break;
        }
    }
    let summary = SeatingSummary {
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
        summary.sink * 1e3,
        summary.duration * 1e3,
        match end {
            BlowEnd::Rest => "at rest".to_string(),
            _ => format!(
                "stopped by seating's hard stop (blow.seating_max_duration, default blow.max_duration) = {} s before rest",
                s.max_duration
            ),
        },
        summary.stresses[0] / 1e3,
        summary.stresses[1] / 1e3,
        summary.stresses[2] / 1e3,
        summary.unbalanced
    ));
    Ok(summary)
}

/// The pre-blow equilibrium check: a copy of the state with every wall and the rod held,
/// stepped at the blow's damping for `duration`. A state in equilibrium keeps its wall
/// stresses; one still contracting loses them.
pub fn equilibrium_check(
    w: &World,
    ch: &ChamberWalls,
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

/// What a blow measures against: its start in sim time, steps and wall clock, the energies
/// then, and the tip and top plate's heights.
struct BlowStart {
    t0: f64,
    steps0: u64,
    rebuilds0: u64,
    clock: std::time::Instant,
    base: Baseline,
    tip0: f64,
    top0: f64,
}

impl BlowStart {
    /// The set relative to the top plate (held with `lid`; with `servo` it moves too).
    fn set(&self, w: &World, ch: &ChamberWalls) -> f64 {
        let tip = w.rod.as_ref().map_or(0.0, |r| r.tip_z);
        (self.tip0 - tip) - (self.top0 - ch.z_top(w))
    }
}

/// The end of a blow's dynamic stage: its time since the blow's start, the set and E_blow.
#[derive(Debug, Clone, Copy)]
struct Switch {
    t: f64,
    set: f64,
    e_blow: f64,
    /// Under `wave`: the rod bar's kinetic and strain energy at the switch, J.
    rod_energy: Option<f64>,
}

/// A blow's stages (model.md §5).
enum Stage {
    /// At `damping.blow`, searching for the switch.
    Dynamic,
    /// The switch found; the settling starts `blow.switch_delay` after it.
    Switched(Switch),
    /// At the settling damping until at rest, since this step count and wall clock.
    Settling {
        switch: Switch,
        steps0: u64,
        clock: std::time::Instant,
    },
}

impl Stage {
    fn settling(&self) -> bool {
        matches!(self, Stage::Settling { .. })
    }

    fn switch(&self) -> Option<Switch> {
        match self {
            Stage::Dynamic => None,
            Stage::Switched(s) | Stage::Settling { switch: s, .. } => Some(*s),
        }
    }

    /// After a step outside the settling: the switch when the search reaches it (returned
    /// on the step it is found), then the settling stage `blow.switch_delay` after it (its
    /// damping and Δt set on `w`).
    fn advance(
        &mut self,
        search: &mut SwitchSearch,
        after: &StepEnd,
        w: &mut World,
        ch: &ChamberWalls,
        p: &Preset,
        b: &Blow,
    ) -> Option<Switch> {
        let mut found = None;
        if matches!(self, Stage::Dynamic)
            && search.reached(b, after.t, after.vz, after.hammer_down && after.waves_quiet)
        {
            let switch = Switch {
                t: after.t,
                set: after.set,
                e_blow: w.ledger.w_h + w.ledger.u_r,
                rod_energy: bar_energies(w).map(|(k, s)| k + s),
            };
            found = Some(switch);
            *self = Stage::Switched(switch);
        }
        if let Stage::Switched(switch) = *self {
            if after.t >= switch.t + b.switch_delay {
                *self = Stage::Settling {
                    switch,
                    steps0: w.step_count,
                    clock: std::time::Instant::now(),
                };
                start_settling(w, ch, p);
            }
        }
        found
    }
}

/// What a blow's step ended with: its time since the blow's start, the rod's velocity
/// (upwards positive), whether the hammer is down and the set.
struct StepEnd {
    t: f64,
    vz: f64,
    hammer_down: bool,
    /// The rod bar's waves are below `blow.switch_wave_energy` (always, without it).
    waves_quiet: bool,
    set: f64,
}

/// Under `wave`, a later impact of the hammer as a body on the rod at this fraction of the
/// first impact's speed or more is a new strike: the search for the deepest point restarts.
/// Slower ones are the hammer riding the rod while its waves open and close the contact.
const RESTRIKE_SPEED_FRACTION: f64 = 0.1;

/// The dynamic stage's search for the switch: the deepest point (the rod's velocity first
/// at zero after t_max), then with `rebound` the top of the rise.
struct SwitchSearch {
    /// The end of the driving force's history, s: the deepest point comes after it.
    t_max: f64,
    deepest: Option<f64>,
    rose: bool,
    /// Under `wave`: impacts seen so far.
    impacts_seen: usize,
    /// The rod has moved down since the last restrike (the deepest point is where a descent
    /// stops, not the impact's own instant).
    descended: bool,
}

impl SwitchSearch {
    fn new(t_max: f64) -> Self {
        SwitchSearch {
            t_max,
            deepest: None,
            rose: false,
            impacts_seen: 1,
            descended: true,
        }
    }

    /// After a step with the rod's velocity `vz` (upwards positive): restart on a restrike
    /// and return whether the hammer is down. Under `wave` the switch waits for the hammer
    /// on the anvil (resting or riding the rod), so that it cannot strike again from a height.
    fn observe(&mut self, w: &World, vz: f64) -> bool {
        let hammer_down = match w.rod.as_ref().and_then(|r| r.wave.as_ref()) {
            None => true,
            Some(wr) => {
                let imp = wr.bars.impacts();
                if imp.len() > self.impacts_seen {
                    let v0 = imp[0].speed;
                    if imp[self.impacts_seen..]
                        .iter()
                        .any(|i| i.body_speed >= RESTRIKE_SPEED_FRACTION * v0)
                    {
                        self.deepest = None;
                        self.rose = false;
                        self.descended = false;
                    }
                    self.impacts_seen = imp.len();
                }
                wr.bars.in_contact()
            }
        };
        self.descended |= vz < 0.0;
        hammer_down
    }

    /// Whether the switch comes at time `t` (since the blow's start).
    fn reached(&mut self, b: &Blow, t: f64, vz: f64, hammer_down: bool) -> bool {
        if self.deepest.is_none() && self.descended && t > self.t_max && vz >= 0.0 {
            self.deepest = Some(t);
        }
        // With `rebound`, the switch waits for the top of the rod's rise (vz is upwards
        // positive), unless it does not rise within the rest duration.
        match (self.deepest, b.switch_at) {
            (None, _) => false,
            (Some(_), SwitchAt::Deepest) => hammer_down,
            (Some(t_deep), SwitchAt::Rebound) => {
                self.rose |= vz > b.rest_velocity;
                hammer_down
                    && if self.rose {
                        vz <= 0.0
                    } else {
                        t >= t_deep + b.rest_duration
                    }
            }
        }
    }
}

/// The blow's driving: the bars under `wave`, else the rigid rod freed under the Fairhurst
/// force with local damping `rod_damping` (the dynamic stage's). Returns the force history
/// (its t_max and F_max are reported under both models).
fn start_driving(
    w: &mut World,
    p: &Preset,
    (b, h, rod_p): (&Blow, &Hammer, &RodSpec),
    rod_damping: f64,
) -> Fairhurst {
    let g = p.gravity.acceleration;
    let force = Fairhurst::new(
        &h.params(),
        b.eta_d,
        rod_p.area,
        rod_p.density,
        rod_p.length,
        g,
    );
    if p.driving.model == DrivingModel::Wave {
        wave_rod(w, h, rod_p, p, b.eta_d);
    } else {
        free_rod(w, rod_p.mass(), Some(force), rod_damping);
    }
    force
}

/// One row of the blow's series at the current state.
fn sample_now(
    w: &World,
    ch: &ChamberWalls,
    start: &BlowStart,
    number: u32,
    g: f64,
    settling: bool,
) -> BlowSample {
    let rod = w
        .rod
        .as_ref()
        .map(|r| (r.velocity, r.soil_force, r.last_drive));
    let (vz, soil, drv) = rod.unwrap_or_default();
    let (f_top, v_top) = w
        .rod
        .as_ref()
        .and_then(|r| r.wave.as_ref())
        .map_or((drv, -vz), |wr| wr.bars.top());
    BlowSample {
        blow: number,
        t: w.time - start.t0,
        sim_time: w.time,
        f_drv: drv,
        f_soil: soil,
        velocity: -vz,
        penetration: start.set(w, ch),
        w_h: w.ledger.w_h,
        u_r: w.ledger.u_r,
        e_blow: w.ledger.w_h + w.ledger.u_r,
        ledger: ledger_now(w, &start.base, g),
        unbalanced: w.unbalanced,
        settling,
        f_top,
        v_top,
    }
}

/// Enter the settling stage: the settling damping on the packing, the rod and the bars, and
/// the settling Δt fraction.
fn start_settling(w: &mut World, ch: &ChamberWalls, p: &Preset) {
    let Some(stage) = StageSettings::of(p, RunStage::Settling) else {
        return;
    };
    stage.enter(w, ch);
    if let Some(d) = p.numerics.settle_inertia_diameter {
        w.ledger.inertia_change += w.set_inertia_floor(0.5 * d);
    }
    if let Some(r) = &mut w.rod {
        r.damping = stage.rod_damping();
        match (&mut r.wave, stage.rod) {
            (None, StageRod::Rigid { inertia, .. }) => r.inertia_scale = inertia,
            (Some(wr), _) => wr.bars.set_damping(stage.rod_damping()),
            (None, _) => {}
        }
    }
}

/// Set a blow up from the current state: its Δt, damping and walls, the driving started, the
/// lists rebuilt and the ledger on; returns what it is measured against and the force history.
fn begin(
    w: &mut World,
    ch: &ChamberWalls,
    p: &Preset,
    b: &Blow,
    h: &Hammer,
    rod_p: &RodSpec,
) -> (BlowStart, Fairhurst) {
    let clock = std::time::Instant::now();
    let stage = StageSettings::of(p, RunStage::Dynamic);
    if let Some(stage) = &stage {
        stage.enter(w, ch);
    }
    // The unbalanced-force ratio is measured for the samples, the last step and, while
    // the rod is slow in the settling, the rest test (see the loop).
    w.set_unbalanced_on_request(true);
    let (t0, steps0, rebuilds0) = (w.time, w.step_count, w.rebuilds);
    let rod_damping = stage.map_or(0.0, |s| s.rod_damping());
    let force = start_driving(w, p, (b, h, rod_p), rod_damping);
    // The scene renumbers particles along a Morton curve from the start; turning it on again
    // rebuilds the lists here, so a blow starts from the same lists whether the state came
    // from a checkpoint or not.
    w.set_spatial_sort(true);
    w.set_ledger(true);
    let start = BlowStart {
        t0,
        steps0,
        rebuilds0,
        clock,
        base: Baseline {
            kinetic: w.kinetic_energy(),
            strain: w.strain_energy(),
            moment_z: w.mass_moment_z(),
            bars: bar_energies(w).unwrap_or_default(),
        },
        tip0: w.rod.as_ref().map_or(0.0, |r| r.tip_z),
        top0: ch.z_top(w),
    };
    (start, force)
}

/// Run one blow from the current state and measure it (model.md §5–7): the dynamic stage
/// at `damping.blow` until the rod's velocity first falls to zero after t_max (t_switch),
/// then the settling stage at the settling damping (on the rod too) until at rest. Δρ is
/// the set relative to the top plate.
pub fn blow(
    w: &mut World,
    ch: &ChamberWalls,
    p: &Preset,
    number: u32,
    mon: &mut dyn Monitor,
) -> Result<BlowResult, Box<(Stop, Option<BlowResult>)>> {
    let (Some(b), Some(h), Some(rod_p)) = (&p.blow, &p.hammer, &p.rod) else {
        let why = Stop::Failed("a blow needs [blow], [hammer] and [rod]".into());
        return Err(Box::new((why, None)));
    };
    let (start, force) = begin(w, ch, p, b, h, rod_p);
    let t0 = start.t0;
    let mut sampler = Sampler {
        number,
        g: p.gravity.acceleration,
        next: 0.0,
        last: false,
    };
    let (mut peak, mut max_overlap) = (0.0f64, 0.0f64);
    let mut stage = Stage::Dynamic;
    let mut search = SwitchSearch::new(force.t_max);
    let end;
    let mut stop: Option<Stop> = None;
    let mut watch = RestWatch::new();
    let (rest, _) = b.rest_after(number);
    loop {
        // The step that reaches the next sample time sums the strain energy and the
        // unbalanced force on the way (the same test as `sampled_last` below, in the same
        // floating-point operations), and so does the last one.
        let ahead = w.time + w.dt - t0;
        if ahead >= sampler.next {
            w.measure_strain_next_step();
        }
        // The rest test needs the ratio only on steps that end with the rod slower than
        // rest_velocity: measured after every settling step that ended below REST_WATCH
        // times it.
        let measured =
            ahead >= sampler.next || ahead >= b.max_duration || (stage.settling() && watch.slow);
        if measured {
            w.measure_unbalanced_next_step();
        }
        if let Err(s) = step(w, ch) {
            stop = Some(s);
            end = BlowEnd::Cancelled;
            break;
        }
        let t = w.time - t0;
        // Under `wave` the switch follows the rod bar's mean velocity: its bottom end's
        // rings with every reflection.
        let vz =
            wave_mean_velocity(w).unwrap_or_else(|| w.rod.as_ref().map_or(0.0, |r| r.velocity));
        let hammer_down = matches!(stage, Stage::Dynamic) && search.observe(w, vz);
        let now = start.set(w, ch);
        peak = peak.max(now);
        max_overlap = max_overlap.max(w.overlap_ratio);
        sampler.after_step(w, ch, mon, &start, t, stage.settling());
        // Against the hard stop: the ETA is then an upper bound.
        if !tick(
            mon,
            w,
            ch,
            Phase::Blow(number),
            (t / b.max_duration).min(0.99),
        ) {
            stop = Some(Stop::Cancelled);
            end = BlowEnd::Cancelled;
            break;
        }
        if stage.settling() {
            if watch.update(w, &rest, t, measured) {
                end = BlowEnd::Rest;
                break;
            }
        } else {
            let after = StepEnd {
                t,
                vz,
                hammer_down,
                waves_quiet: waves_quiet(w, b),
                set: now,
            };
            if let Some(switch) = stage.advance(&mut search, &after, w, ch, p, b) {
                log_switch(mon, b, number, &switch);
            }
        }
        if t >= b.max_duration {
            end = BlowEnd::MaxDuration;
            break;
        }
    }
    w.settle();
    // The series ends on the blow's final state, so its last row is the summary's.
    if !sampler.last && !matches!(end, BlowEnd::Cancelled) {
        sampler.sample(w, ch, mon, &start, stage.settling());
    }
    if let Some(r) = &mut w.rod {
        r.damping = 0.0;
        r.inertia_scale = 1.0;
    }
    let mut result = measure(
        w,
        ch,
        p,
        number,
        &start,
        &force,
        peak,
        end,
        &stage,
        &watch,
        (b, h, rod_p),
    );
    result.max_overlap = max_overlap;
    w.set_ledger(false);
    // The next blow's dynamic stage, and anything after, has the grains' own masses.
    if w.inertia_floor.0 > 0.0 {
        w.set_inertia_floor(0.0);
    }
    match stop {
        Some(s) => Err(Box::new((s, Some(result)))),
        None => Ok(result),
    }
}

/// The blow's series: a sample every `SAMPLE_INTERVAL` of sim time, and the final state.
struct Sampler {
    number: u32,
    g: f64,
    /// Sim time since the blow's start of the next sample, s.
    next: f64,
    /// Whether the last step was sampled.
    last: bool,
}

impl Sampler {
    fn sample(
        &self,
        w: &mut World,
        ch: &ChamberWalls,
        mon: &mut dyn Monitor,
        start: &BlowStart,
        settling: bool,
    ) {
        w.settle();
        let s = sample_now(w, ch, start, self.number, self.g, settling);
        mon.sample(w, ch, &s);
    }

    /// After the step that ended `t` into the blow.
    fn after_step(
        &mut self,
        w: &mut World,
        ch: &ChamberWalls,
        mon: &mut dyn Monitor,
        start: &BlowStart,
        t: f64,
        settling: bool,
    ) {
        self.last = t >= self.next;
        if self.last {
            self.next = t + SAMPLE_INTERVAL;
            self.sample(w, ch, mon, start, settling);
        }
    }
}

fn log_switch(mon: &mut dyn Monitor, b: &Blow, number: u32, switch: &Switch) {
    mon.log(format!(
        "blow {number}: {} at {:.2} ms, {:.3} mm; settling{}",
        match b.switch_at {
            SwitchAt::Deepest => "deepest",
            SwitchAt::Rebound => "rebound's top",
        },
        switch.t * 1e3,
        switch.set * 1e3,
        if b.switch_delay > 0.0 {
            format!(" from {:.2} ms", (switch.t + b.switch_delay) * 1e3)
        } else {
            String::new()
        }
    ));
}

/// The blow's measures (model.md §7) at its end.
#[allow(clippy::too_many_arguments)]
fn measure(
    w: &World,
    ch: &ChamberWalls,
    p: &Preset,
    number: u32,
    start: &BlowStart,
    force: &Fairhurst,
    peak: f64,
    end: BlowEnd,
    stage: &Stage,
    watch: &RestWatch,
    (b, h, rod_p): (&Blow, &Hammer, &RodSpec),
) -> BlowResult {
    let g = p.gravity.acceleration;
    let t_eq = w.time - start.t0;
    let ledger = ledger_now(w, &start.base, g);
    let (w_h, u_r) = (w.ledger.w_h, w.ledger.u_r);
    let e_blow = w_h + u_r;
    let potential = h.mass * g * h.drop;
    let er = e_blow / potential;
    let penetration = start.set(w, ch);
    let n = (penetration > 0.0).then(|| SPT_DEPTH / penetration);
    let switch = stage.switch();
    let settle_from = match stage {
        Stage::Settling { steps0, clock, .. } => Some((*steps0, *clock)),
        _ => None,
    };
    BlowResult {
        blow: number,
        eta_d: b.eta_d,
        rod_length: rod_p.length,
        rod_mass: rod_p.mass(),
        f_max: force.f_max,
        t_max: force.t_max,
        t_eq,
        end,
        loose_rest: b.rest_after(number).1,
        t_switch: switch.map(|s| s.t),
        w_h,
        u_r,
        e_blow,
        er,
        penetration,
        penetration_peak: peak,
        penetration_switch: switch.map_or(0.0, |s| s.set),
        seating_sink: 0.0,
        e_blow_switch: switch.map_or(e_blow, |s| s.e_blow),
        r_eff: (penetration > 0.0).then(|| e_blow / penetration),
        quake: peak - penetration,
        r_p: (peak + penetration > 0.0).then(|| 2.0 * e_blow / (peak + penetration)),
        clearance: w.rod.as_ref().map_or(0.0, |r| r.tip_z) - ch.z_bottom(w),
        push_resistance: 0.0,
        walls: b.walls,
        end_velocity: -w.rod.as_ref().map_or(0.0, |r| r.velocity),
        // Tracked step by step in the loop and set by the caller.
        max_overlap: 0.0,
        n,
        n60: n.map(|n| n * er / ER_REFERENCE),
        ledger,
        confinement: p.specimen.confinement,
        steps: w.step_count - start.steps0,
        rebuilds: w.rebuilds - start.rebuilds0,
        wall_seconds: start.clock.elapsed().as_secs_f64(),
        settling_steps: settle_from.map_or(0, |(s, _)| w.step_count - s),
        settling_wall_seconds: settle_from.map_or(0.0, |(_, t)| t.elapsed().as_secs_f64()),
        rest_last_unmet: watch.last_unmet,
        driving: p.driving.model,
        e_top: w_h,
        er_top: w_h / potential,
        e_soil: -w.ledger.w_soil,
        n60_top: n.map(|n| n * w_h / potential / ER_REFERENCE),
        wave: wave_result(w).map(|mut wave| {
            wave.rod_energy_switch = switch.and_then(|s| s.rod_energy);
            wave
        }),
    }
}
