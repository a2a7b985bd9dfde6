//! `spt-vcc run --explain`: which parts of the scene a preset will run and which it leaves
//! out, read from the preset alone, with the run's size (particles, memory, steps)
//! estimated before anything is allocated. No world is built and nothing is written; the
//! only look at the disk is whether the checkpoints exist.

use crate::model::estimate::{self, Estimate, MachineMemory};
use crate::model::phases::stage::{Stage, StageRod, StageSettings, StageWalls, BLOW_WALL_STEP};
use crate::model::preset::BlowWalls;
use crate::model::preset::Preset;
use crate::model::scene;
use crate::run::checkpoint::{Key, Kind};
use crate::sim::driving::Fairhurst;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::fmt::Write as _;
use std::path::Path;

/// One part of the scene and why it runs or is left out.
#[derive(Debug, Clone, PartialEq)]
pub struct ScenePart {
    pub name: &'static str,
    pub why: String,
}

/// The scene's parts, split, and the run's size.
#[derive(Debug, Clone)]
pub struct Explanation {
    pub runs: Vec<ScenePart>,
    pub left_out: Vec<ScenePart>,
    /// The settings of each stage the run has, as the phases apply them.
    pub stages: Vec<StageSettings>,
    /// Δt_R of the sampled (or estimated) smallest radius at the sand's density, s.
    pub rayleigh: f64,
    pub estimate: Estimate,
    /// The particle count of this seed's sample, where the estimate is small enough to sample
    /// it (up to [`SAMPLE_UP_TO`] particles).
    pub sampled: Option<usize>,
}

/// Above this many expected particles `--explain` does not sample the radii (which would
/// allocate them all) and reports the estimate alone.
pub const SAMPLE_UP_TO: f64 = 2e6;

/// Sinks the run would have (they decide whether frames are built).
#[derive(Debug, Clone, Copy, Default)]
pub struct Sinks {
    pub rrd: bool,
    pub connect: bool,
    pub vtk: bool,
}

impl Explanation {
    fn on(&mut self, name: &'static str, why: String) {
        self.runs.push(ScenePart { name, why });
    }
    fn off(&mut self, name: &'static str, why: String) {
        self.left_out.push(ScenePart { name, why });
    }
    /// Whether a part of this name runs.
    pub fn runs(&self, name: &str) -> bool {
        self.runs.iter().any(|p| p.name == name)
    }
    /// Whether a part of this name is left out.
    pub fn leaves_out(&self, name: &str) -> bool {
        self.left_out.iter().any(|p| p.name == name)
    }
}

/// What a run of `p` would do. `checkpoints`: the checkpoint folder, if used.
pub fn explain(p: &Preset, sinks: Sinks, checkpoints: Option<&Path>) -> Explanation {
    let est = estimate::estimate(p);
    // Sampling the radii names this seed's count and r_min exactly; a huge scene is
    // described by its estimate instead of being allocated.
    let radii = (est.particles <= SAMPLE_UP_TO)
        .then(|| scene::sample_radii(p, &mut ChaCha8Rng::seed_from_u64(p.seed)));
    let r_min = radii.as_ref().map_or(est.r_min, |r| {
        r.iter().cloned().fold(f64::INFINITY, f64::min)
    });
    let s = &p.sand;
    let rayleigh = crate::sim::rayleigh_step(r_min, s.density, s.shear_modulus, s.poisson);
    let mut e = Explanation {
        runs: Vec::new(),
        left_out: Vec::new(),
        stages: Stage::ALL
            .iter()
            .filter_map(|&stage| StageSettings::of(p, stage))
            .collect(),
        rayleigh,
        sampled: radii.as_ref().map(Vec::len),
        estimate: est,
    };
    specimen_parts(&mut e, p, checkpoints);
    rod_parts(&mut e, p, checkpoints);
    blow_parts(&mut e, p);
    if p.damping.prepare == 0.0 {
        e.off("preparation damping", "damping.prepare = 0".into());
    }
    sink_parts(&mut e, p, sinks);
    e
}

/// The particles, walls, specimen, gravity and density scaling.
fn specimen_parts(e: &mut Explanation, p: &Preset, checkpoints: Option<&Path>) {
    let s = &p.sand;
    let g = p.gravity.acceleration;
    e.on(
        "particles",
        format!(
            "{} spheres (seed {}), translation only; Hertz–Mindlin contacts, μ = {}",
            match e.sampled {
                Some(n) => n.to_string(),
                None => format!("≈ {:.3e}", e.estimate.particles),
            },
            p.seed,
            s.friction
        ),
    );
    e.off(
        "rotation",
        "blocked: no angular velocity, torque or rolling state exists in the engine".into(),
    );
    if s.friction == 0.0 && p.specimen.prep_friction == 0.0 {
        e.off(
            "particle shear history",
            "μ = 0: the tangential (shear) update is skipped".into(),
        );
    }
    if p.chamber.wall_friction == 0.0 {
        e.off(
            "wall shear history",
            "walls frictionless (chamber.wall_friction = 0)".into(),
        );
    }
    e.on(
        "servo walls",
        format!(
            "bottom, top and lateral wall servo-controlled (BC1) to {} Pa{}",
            p.specimen.confinement,
            match p.blow.as_ref().map(|b| b.walls) {
                Some(BlowWalls::Lid) =>
                    "; from seating on the top plate is held (blow.walls = \"lid\"), bottom and lateral keep their servo",
                Some(BlowWalls::Held) => "; every wall held still from seating on (blow.walls = \"held\")",
                Some(BlowWalls::Servo) =>
                    "; every wall keeps its servo from seating on (blow.walls = \"servo\": nothing carries the rod's weight)",
                None => "",
            }
        ),
    );
    let specimen = checkpoints.map(|d| Key::new(Kind::Specimen, p, d).file);
    match &specimen {
        Some(f) if f.exists() => e.on(
            "specimen from checkpoint",
            format!(
                "{} exists: preparation is skipped if it verifies",
                f.display()
            ),
        ),
        _ => e.on(
            "specimen preparation",
            format!(
                "radius expansion, compression to {} Pa, ramp to {} Pa; damping α = {}, density scale {}",
                p.specimen.initial_stress,
                p.specimen.confinement,
                p.damping.prepare,
                p.numerics.density_scale
            ),
        ),
    }
    if p.gravity.on_particles {
        e.on("gravity on particles", format!("g = {g} m/s²"));
    } else {
        e.off(
            "gravity on particles",
            "gravity.on_particles = false (ρgH ≪ confinement)".into(),
        );
    }
    if p.numerics.density_scale > 1.0 {
        e.on(
            "density scaling",
            match (&p.install, p.numerics.install_density_scale) {
                (Some(_), k) if k != p.numerics.density_scale => format!(
                    "×{} in preparation, ×{k} in installation, none in blows",
                    p.numerics.density_scale
                ),
                _ => format!(
                    "×{} in preparation and installation only",
                    p.numerics.density_scale
                ),
            },
        );
    } else {
        e.off("density scaling", "numerics.density_scale = 1".into());
    }
}

/// The rod and its installation.
fn rod_parts(e: &mut Explanation, p: &Preset, checkpoints: Option<&Path>) {
    let g = p.gravity.acceleration;
    match (&p.rod, &p.install) {
        (Some(r), Some(i)) => {
            e.on(
                "rod",
                format!(
                    "rigid, z only: l = {} m, m_r = {:.1} kg, d = {} m; gravity on the rod g = {g} m/s²",
                    r.length,
                    r.mass(),
                    r.diameter
                ),
            );
            let installed = checkpoints.map(|d| Key::new(Kind::Installed, p, d).file);
            match &installed {
                Some(f) if f.exists() => e.on(
                    "installed state from checkpoint",
                    format!("{} exists: installation is skipped if it verifies", f.display()),
                ),
                _ => e.on(
                    "installation",
                    format!(
                        "push at {} m/s to {} m below the top (refusal if the resistance reaches {:.1} kN; overlap cap {} R, the blows' {} R), pull back {} m, equilibrate; damping α = {}",
                        i.speed,
                        i.depth,
                        p.push_limit() / 1e3,
                        p.install_overlap_cap(),
                        p.blow
                            .as_ref()
                            .map_or(p.numerics.overlap_cap, |b| b.overlap_cap(&p.numerics)),
                        i.pullback,
                        p.damping.prepare
                    ),
                ),
            }
        }
        _ => {
            e.off("rod", "no [rod] section".into());
            e.off("installation", "no rod".into());
        }
    }
}

/// The hammer, the driving model, seating, the blows and the ledger.
fn blow_parts(e: &mut Explanation, p: &Preset) {
    let g = p.gravity.acceleration;
    match (&p.blow, &p.hammer, &p.rod) {
        (Some(b), Some(h), Some(r)) => {
            let f = Fairhurst::new(&h.params(), b.eta_d, r.area, r.density, r.length, g);
            e.on(
                "hammer (Fairhurst force)",
                format!(
                    "η_d = {}: F_max = {:.1} kN, t_max = {:.3} ms",
                    b.eta_d,
                    f.f_max / 1e3,
                    f.t_max * 1e3
                ),
            );
            e.on("driving model", driving_line(p, h, r, g));
            if b.seating {
                e.on(
                    "seating",
                    "before the first blow the rod sinks under its weight until at rest; not part of Δρ".into(),
                );
            } else {
                e.off("seating", "blow.seating = false".into());
            }
            e.on(
                "blows",
                format!(
                    "{} blow(s), walls \"{}\": a dynamic stage to {} (blow.switch_at = \"{}\"){}, then settling until at rest (|v| < {:e} m/s for {:e} s, unbalanced < {:e}, servo walls < {:e} m/s) or blow.max_duration = {} s; no density scaling; the stages' f, α and walls in the table below",
                    b.count,
                    b.walls.name(),
                    match b.switch_at {
                        crate::model::preset::SwitchAt::Deepest =>
                            "the rod's first stop after t_max",
                        crate::model::preset::SwitchAt::Rebound =>
                            "the top of the rod's rebound after its deepest point",
                    },
                    b.switch_at.name(),
                    if b.switch_delay > 0.0 {
                        format!(" + {} s", b.switch_delay)
                    } else {
                        String::new()
                    },
                    b.rest_velocity,
                    b.rest_duration,
                    b.rest_unbalanced,
                    b.rest_wall_speed,
                    b.max_duration,
                ),
            );
            if let Some(f) = b.switch_wave_energy {
                e.on(
                    "switch waits for the rod's waves",
                    format!(
                        "blow.switch_wave_energy = {f}: settling starts only once the rod bar's kinetic and strain energy is below {f} of the hammer's work so far (else the settling damping takes waves a long rod still carries: docs/results.md)"
                    ),
                );
            }
            if let Some(f) = b.unread_rest_factor {
                let blows = |read: bool| {
                    let list: Vec<String> = (1..=b.count)
                        .filter(|&k| b.is_read(k) == read)
                        .map(|k| k.to_string())
                        .collect();
                    if list.is_empty() {
                        "none".to_string()
                    } else {
                        list.join(", ")
                    }
                };
                e.on(
                    "looser rest of the unread blows",
                    format!(
                        "blow.unread_rest_factor = {f}: after blow(s) {} (no count reads their settled position) the rest criterion's speeds and unbalanced ratio are {f}× the above; blow(s) {} keep it whole, and each next blow starts from the motion left",
                        blows(false),
                        blows(true)
                    ),
                );
            }
            if let Some(f) = p.numerics.settle_dt_fraction {
                e.on(
                    "settling Δt",
                    format!(
                        "numerics.settle_dt_fraction = {f}: each blow's settling stage at Δt = {f}·min(Δt_R, …) instead of the blow's {} (the first blow's set moves by under 0.1 % at twice the blows' f: docs/numerics.md)",
                        p.numerics.blow_fraction()
                    ),
                );
            }
            if let Some(f) = p.numerics.seat_dt_fraction {
                e.on(
                    "seating Δt",
                    format!(
                        "numerics.seat_dt_fraction = {f}: seating at Δt = {f}·min(Δt_R, …) instead of the blow's {} (docs/numerics.md)",
                        p.numerics.blow_fraction()
                    ),
                );
            }
            if let Some(s) = p.numerics.settle_rod_inertia.filter(|&s| s != 1.0) {
                e.on(
                    "settling rod inertia",
                    format!(
                        "numerics.settle_rod_inertia = {s}: in each blow's settling stage the rod moves as {s}·m_r under its full weight m_r·g (a candidate that lowers the full-scale set by up to 3 %: docs/numerics.md)"
                    ),
                );
            }
            if let Some(d) = p.numerics.settle_inertia_diameter {
                e.on(
                    "settling grain inertia",
                    format!(
                        "numerics.settle_inertia_diameter = {d} m: in each blow's settling stage every grain smaller moves with a {d} m grain's mass under its own weight, and Δt follows that grain (blow 1's set moves by under 0.2 %: docs/numerics.md)"
                    ),
                );
            }
            e.on(
                "energy ledger",
                "during blows only (W_H, U_R, wall work, kinetic, strain, slip, damping)".into(),
            );
            if p.damping.blow == 0.0 {
                e.off("blow damping", "damping.blow = 0".into());
            }
        }
        _ => {
            e.off(
                "hammer (Fairhurst force)",
                "no [blow] with [hammer] and [rod]".into(),
            );
            e.off("blows", "no [blow] section".into());
            e.off(
                "energy ledger",
                "kept only during blows; there are none".into(),
            );
        }
    }
}

/// The particle frames the sinks ask for.
fn sink_parts(e: &mut Explanation, p: &Preset, sinks: Sinks) {
    if sinks.rrd || sinks.connect || sinks.vtk {
        let rc = &p.record;
        let every = if rc.every_sim_time > 0.0 {
            format!("every {} s of sim time", rc.every_sim_time)
        } else {
            format!("every {} steps", rc.every_steps)
        };
        let vectors = if sinks.vtk {
            ", with velocity and displacement vectors (--vtk)"
        } else {
            ""
        };
        e.on(
            "recording (particle frames)",
            format!(
                "{every}, subset {:?}, colour by {:?}{vectors}",
                rc.subset, rc.color_by
            ),
        );
    } else {
        e.off(
            "recording (particle frames)",
            "no recording sink (--rrd/--connect/--vtk): no frames are built".into(),
        );
    }
}

/// The explanation as text for the terminal.
pub fn render(p: &Preset, e: &Explanation) -> String {
    let mut s = format!(
        "{}: {}\n\nsize (from the preset, before anything is allocated):\n",
        p.name, p.description
    );
    s += &render_size(&e.estimate, e.sampled, MachineMemory::read());
    s += "\nwill run:\n";
    for part in &e.runs {
        let _ = writeln!(s, "  + {:<32} {}", part.name, part.why);
    }
    s += "\nleft out:\n";
    for part in &e.left_out {
        let _ = writeln!(s, "  - {:<32} {}", part.name, part.why);
    }
    s += &render_stages(&e.stages, e.rayleigh);
    s
}

/// The stages' settings as a table, one row a stage; `rayleigh` is Δt_R of the blows.
pub fn render_stages(stages: &[StageSettings], rayleigh: f64) -> String {
    let mut s = String::from(
        "\nstages (Δt = f·min(Δt_R, 2√(m_min/k_max)), recomputed as the state changes):\n",
    );
    let _ = writeln!(
        s,
        "  {:<16} {:>5} {:>8} {:>6} {:>8}  {:<26} walls",
        "stage", "f", "density", "α", "overlap", "rod"
    );
    for st in stages {
        let _ = writeln!(
            s,
            "  {:<16} {:>5} {:>8} {:>6} {:>6} R  {:<26} {}",
            st.stage.name(),
            st.dt_fraction,
            format!("×{}", st.density_scale),
            st.damping,
            st.overlap_cap,
            rod_cell(&st.rod),
            walls_cell(&st.walls, rayleigh)
        );
    }
    if stages
        .iter()
        .any(|st| matches!(st.walls, StageWalls::Blow { .. }))
    {
        let _ = writeln!(
            s,
            "  (from seating on a servo wall moves at most {BLOW_WALL_STEP} of the smallest radius a step)"
        );
    }
    s
}

fn walls_cell(w: &StageWalls, rayleigh: f64) -> String {
    let kpa = |t: f64| format!("{} kPa", t / 1e3);
    match *w {
        StageWalls::Preparation => "fixed while the radii grow, then servo".into(),
        StageWalls::Servo { target, response } => format!(
            "servo to {}, {}",
            kpa(target),
            response.map_or_else(|| "relaxed per step".into(), |t| format!("τ = {t:e} s"))
        ),
        StageWalls::Blow {
            walls,
            target,
            response,
        } => {
            let servo = format!(
                "servo to {}, τ = {}",
                kpa(target),
                response.map_or_else(
                    || format!("Δt_R ≈ {rayleigh:.2e} s"),
                    |t| format!("{t:e} s")
                )
            );
            match walls {
                BlowWalls::Held => "\"held\": every wall still".into(),
                BlowWalls::Lid => format!("\"lid\": top held, base and lateral {servo}"),
                BlowWalls::Servo => format!("\"servo\": every wall {servo}"),
            }
        }
        StageWalls::AsBefore => "as the dynamic stage left them".into(),
    }
}

fn rod_cell(r: &StageRod) -> String {
    match *r {
        StageRod::Absent => "—".into(),
        StageRod::Velocity => "driven at a set velocity".into(),
        StageRod::Rigid { damping, inertia } if inertia != 1.0 => {
            format!("rigid, free, α = {damping}, inertia ×{inertia}")
        }
        StageRod::Rigid { damping, .. } => format!("rigid, free, α = {damping}"),
        StageRod::Bars { damping } => format!("elastic bars, α = {damping}"),
    }
}

/// What `driving.model` does to the blow, with the hammer bar's mass under `wave`.
fn driving_line(
    p: &Preset,
    h: &crate::model::preset::Hammer,
    r: &crate::model::preset::RodSpec,
    g: f64,
) -> String {
    use crate::model::preset::DrivingModel;
    match p.driving.model {
        DrivingModel::Fairhurst => "\"fairhurst\" (driving.model): the force history on the rigid rod until t_max, then free".into(),
        DrivingModel::Wave => {
            let bars = crate::sim::wave::BarParams {
                modulus: h.modulus,
                density: r.density,
                hammer_length: h.length,
                hammer_area: h.area,
                rod_length: r.length,
                rod_area: r.area,
                gravity: g,
                max_cell: p.driving.cell,
            };
            let (nh, nr, dx) = bars.grid();
            format!(
                "\"wave\" (driving.model): hammer and rod as elastic bars (c = {:.1} m/s, Δx = {:.2} mm, {nh} + {nr} cells, sub-step {:.3e} s), the sampler on the rod's bottom end; hammer bar ρ_r·A_h·L = {:.2} kg struck at η_d·√(2gh), not hammer.mass = {} kg, which stays the normaliser m_h·g·h",
                bars.wave_speed(),
                dx * 1e3,
                dx / bars.wave_speed(),
                r.density * h.area * h.length,
                h.mass
            )
        }
    }
}

/// The estimate's lines: particles, memory against the machine's, steps per phase.
pub fn render_size(e: &Estimate, sampled: Option<usize>, machine: Option<MachineMemory>) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "  particles      ≈ {:.0} expected{}",
        e.particles,
        sampled.map_or_else(String::new, |n| format!(" ({n} in this seed's sample)"))
    );
    let _ = writeln!(
        s,
        "  memory         ≈ {} (machine: {}){}",
        estimate::bytes(e.memory_bytes),
        machine.map_or_else(|| "unknown".to_string(), |m| estimate::bytes(m.total)),
        match estimate::check_memory(e, machine) {
            Ok(()) => "",
            Err(_) => ": too large, a run is refused without --force",
        }
    );
    let st = &e.steps;
    let _ = writeln!(
        s,
        "  steps          preparation ≤ {:.3e}, installation ≥ {:.3e} (≤ {:.3e} with its hold), blows ≤ {:.3e}; ≤ {:.3e} particle-steps in all",
        st.preparation_max,
        st.installation_min,
        st.installation_max,
        st.blows_max,
        st.total_max() * e.particles
    );
    s
}
