//! The size of a run read from its preset alone, before anything is allocated: the expected
//! particle count (in closed form from the grading, not by sampling), the memory that many
//! particles take, and the step counts each phase needs at least or may take at most. A run
//! whose memory exceeds the machine's is refused with these figures ([`check_memory`]).

use crate::model::preset::Preset;
use std::f64::consts::PI;
use std::fmt;

/// Peak resident bytes per particle of a whole run (state, pair list, shear history, cell
/// grid, checkpoint buffers), rounded up from the measured peaks in docs/performance.md.
pub const BYTES_PER_PARTICLE: f64 = 1000.0;
/// Resident bytes of a run before its first particle (binary, thread pool, allocator).
pub const BASE_BYTES: f64 = 32.0 * 1024.0 * 1024.0;
/// Checkpoint bytes per particle, an upper bound: position, velocity, force, radius, mass and
/// id, and the shear history of a few pairs each (tests/checkpoints.rs holds `tiny`'s files
/// to it).
pub const CHECKPOINT_BYTES_PER_PARTICLE: f64 = 400.0;
/// Bytes of one `blows.csv` row at most (18 numbers in `{:e}`).
pub const SERIES_ROW_BYTES: f64 = 450.0;

/// What a run of a preset costs, from the preset alone.
#[derive(Debug, Clone, PartialEq)]
pub struct Estimate {
    /// Expected number of particles (the seeded sample scatters around it by a few ‰).
    pub particles: f64,
    /// Smallest radius of the grading, m (the sample's is within its scale factor of it).
    pub r_min: f64,
    /// Peak memory, bytes.
    pub memory_bytes: f64,
    /// Step counts per phase.
    pub steps: Steps,
}

/// Step counts. Each Δt is at most f·Δt_Rayleigh (the contact limit only shortens it), so the
/// `*_min` counts are lower bounds of the work; the budgets are the most a phase may take
/// before it is stopped as stalled.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Steps {
    /// Preparation: the most its stages may take (each stage's `numerics.max_stage_steps`
    /// budget, the expansion and ramp at their fixed lengths).
    pub preparation_max: f64,
    /// Installation: the push and pull-back at `install.speed` take at least this many,
    /// plus a hold of at most `numerics.max_stage_steps`.
    pub installation_min: f64,
    pub installation_max: f64,
    /// Seating and the blows, if each runs to `blow.max_duration`.
    pub blows_max: f64,
}

impl Steps {
    /// The most steps the run may take (the installation's push counted at its least).
    pub fn total_max(&self) -> f64 {
        self.preparation_max + self.installation_max + self.blows_max
    }
}

/// The expected particle count of `p`'s grading in its chamber. The grading is a mass
/// distribution, linear in d between rows; particles are drawn by number (density ∝ mass
/// density / d³), so the count per unit solid volume is ∫ f_m(d)·6/(π d³) dd.
pub fn expected_particles(p: &Preset) -> f64 {
    let g = &p.sand.grading;
    let per_volume: f64 = g
        .windows(2)
        .map(|w| {
            let ([d0, p0], [d1, p1]) = (w[0], w[1]);
            let share = (p1 - p0) / 100.0;
            if share <= 0.0 || d1 <= d0 {
                return 0.0;
            }
            share / (d1 - d0) * 3.0 / PI * (1.0 / (d0 * d0) - 1.0 / (d1 * d1))
        })
        .sum();
    let r_c = p.chamber.diameter / 2.0;
    let solid = (1.0 - p.specimen.porosity) * PI * r_c * r_c * p.chamber.height;
    solid * per_volume
}

/// The Δt of each kind of phase: f·Δt_Rayleigh of the grading's smallest radius at the
/// phase's density scale, s. The contact limit only shortens a step, so these are the
/// longest steps a phase takes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PhaseDt {
    /// Preparation (`numerics.dt_fraction`, `numerics.density_scale`).
    pub preparation: f64,
    /// Installation (its fraction and `numerics.install_density_scale`).
    pub installation: f64,
    /// The blows' dynamic stages (the blow fraction, physical masses).
    pub blow: f64,
    /// Seating.
    pub seating: f64,
    /// A blow's settling stage.
    pub settling: f64,
}

/// Δt_Rayleigh = π·r_min·√(ρ·scale/G)/(0.1631ν + 0.8766) of `p`'s sand.
fn rayleigh(p: &Preset, scale: f64) -> f64 {
    rayleigh_above(p, scale, 0.0)
}

/// The same with every grain under radius `floor` as heavy as a grain of it
/// (`numerics.settle_inertia_diameter`): the Rayleigh step of the larger radius.
fn rayleigh_above(p: &Preset, scale: f64, floor: f64) -> f64 {
    let r_min = p
        .sand
        .grading
        .first()
        .map_or(f64::NAN, |r| (r[0] / 2.0).max(floor));
    let s = &p.sand;
    crate::sim::rayleigh_step(r_min, s.density * scale, s.shear_modulus, s.poisson)
}

/// The steps of the installation's push and pull-back at `install.speed` at the longest
/// installation step (0 without a rod or an installation).
pub fn push_steps(p: &Preset, dt: &PhaseDt) -> f64 {
    match (&p.rod, &p.install) {
        (Some(_), Some(i)) => (i.depth + 2.0 * i.pullback) / (i.speed * dt.installation),
        _ => 0.0,
    }
}

/// `p`'s Δt per kind of phase.
pub fn phase_dt(p: &Preset) -> PhaseDt {
    let n = &p.numerics;
    PhaseDt {
        preparation: n.dt_fraction * rayleigh(p, n.density_scale),
        installation: n.install_fraction() * rayleigh(p, n.install_density_scale),
        blow: n.blow_fraction() * rayleigh(p, 1.0),
        seating: n.seat_fraction() * rayleigh(p, 1.0),
        settling: n.settle_fraction()
            * rayleigh_above(p, 1.0, n.settle_inertia_diameter.unwrap_or(0.0) / 2.0),
    }
}

/// The run's size from the preset alone. `p` is a validated preset.
pub fn estimate(p: &Preset) -> Estimate {
    let particles = expected_particles(p);
    let r_min = p.sand.grading.first().map_or(f64::NAN, |r| r[0] / 2.0);
    let dt = phase_dt(p);
    let n = &p.numerics;
    let budget = n.max_stage_steps as f64;
    // Expansion (and its settling) and the ramp: max_stage_steps/20, clamped as prepare.rs does.
    let fixed = (budget / 20.0).clamp(2000.0, 40_000.0);
    let mut steps = Steps {
        // Expansion up to the budget, its settling, compression, ramp, confinement.
        preparation_max: budget + fixed + budget + fixed + budget,
        ..Steps::default()
    };
    if p.rod.is_some() && p.install.is_some() {
        let push = push_steps(p, &dt);
        steps.installation_min = push;
        steps.installation_max = push + budget;
    }
    if let Some(b) = &p.blow {
        let seating = if b.seating { 1.0 } else { 0.0 };
        steps.blows_max = f64::from(b.count) * b.max_duration / dt.blow
            + seating * b.seating_max_duration() / dt.seating;
    }
    Estimate {
        particles,
        r_min,
        memory_bytes: BASE_BYTES + BYTES_PER_PARTICLE * particles,
        steps,
    }
}

/// What a run of `p` writes at most, in bytes: `(results, checkpoints)`. The results are
/// `summary.json` and `blows.csv` with every blow at `blow.max_duration` (twice: the file is
/// rewritten whole beside the old one); the checkpoints are each state the preset saves,
/// plus the temporary of one being replaced.
pub fn planned_bytes(p: &Preset, e: &Estimate) -> (u64, u64) {
    let blows = p.blow.as_ref().map_or(0.0, |b| f64::from(b.count));
    let rows = p.blow.as_ref().map_or(0.0, |b| {
        (blows + 1.0) * (b.max_duration / crate::model::phases::SAMPLE_INTERVAL + 2.0)
    });
    let results = 64.0 * 1024.0 * (1.0 + blows) + 2.0 * rows * SERIES_ROW_BYTES;
    let states = 1.0
        + f64::from(u8::from(p.rod.is_some() && p.install.is_some()))
        + f64::from(u8::from(p.blow.as_ref().is_some_and(|b| b.seating)));
    let checkpoints = (states + 1.0) * (4096.0 + CHECKPOINT_BYTES_PER_PARTICLE * e.particles);
    (results as u64, checkpoints as u64)
}

/// The memory a run may use: the smaller of the machine's (`MemTotal` of /proc/meminfo) and
/// its cgroup's limit, with what is available now, in bytes. `None` where neither is readable.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MachineMemory {
    pub total: f64,
    pub available: Option<f64>,
}

impl MachineMemory {
    /// This machine's, read from /proc/meminfo and the cgroup (v2 or v1) limit.
    pub fn read() -> Option<MachineMemory> {
        if let Some(m) = injected_memory() {
            return Some(m);
        }
        let info = std::fs::read_to_string("/proc/meminfo").ok()?;
        let field = |name: &str| {
            info.lines()
                .find_map(|l| l.strip_prefix(name))
                .and_then(|rest| {
                    rest.trim()
                        .trim_end_matches("kB")
                        .trim()
                        .parse::<f64>()
                        .ok()
                })
                .map(|kb| kb * 1024.0)
        };
        let mut total = field("MemTotal:")?;
        for limit in [
            "/sys/fs/cgroup/memory.max",
            "/sys/fs/cgroup/memory/memory.limit_in_bytes",
        ] {
            if let Some(b) = std::fs::read_to_string(limit)
                .ok()
                .and_then(|t| t.trim().parse::<f64>().ok())
            {
                total = total.min(b);
            }
        }
        Some(MachineMemory {
            total,
            available: field("MemAvailable:").map(|a| a.min(total)),
        })
    }
}

/// Test builds only: `SPT_VCC_TEST_MEMORY_BYTES=B` stands for a machine of B bytes, so that
/// the refusal and `--force` can be tested on a scene this machine holds.
#[cfg(feature = "testing")]
fn injected_memory() -> Option<MachineMemory> {
    let total = std::env::var("SPT_VCC_TEST_MEMORY_BYTES")
        .ok()?
        .parse::<f64>()
        .ok()?;
    Some(MachineMemory {
        total,
        available: Some(total),
    })
}

#[cfg(not(feature = "testing"))]
fn injected_memory() -> Option<MachineMemory> {
    None
}

/// A run that would not fit in the machine's memory.
#[derive(Debug, Clone, PartialEq)]
pub struct TooBig {
    pub estimate: Estimate,
    pub machine: MachineMemory,
}

impl fmt::Display for TooBig {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "the run needs about {} for {:.3e} particles (chamber.diameter, chamber.height and sand.grading set the count; {} per particle), more than this machine's {}; give --force to run it anyway",
            bytes(self.estimate.memory_bytes),
            self.estimate.particles,
            bytes(BYTES_PER_PARTICLE),
            bytes(self.machine.total)
        )
    }
}

impl std::error::Error for TooBig {}

/// Refuse `e` if it needs more memory than `machine` has.
pub fn check_memory(e: &Estimate, machine: Option<MachineMemory>) -> Result<(), TooBig> {
    match machine {
        Some(m) if e.memory_bytes > m.total => Err(TooBig {
            estimate: e.clone(),
            machine: m,
        }),
        _ => Ok(()),
    }
}

/// Bytes for people: B, KiB, MiB, GiB, TiB.
pub fn bytes(b: f64) -> String {
    const UNITS: [&str; 6] = ["B", "KiB", "MiB", "GiB", "TiB", "PiB"];
    let mut x = b;
    let mut k = 0;
    while x >= 1024.0 && k + 1 < UNITS.len() {
        x /= 1024.0;
        k += 1;
    }
    if k == 0 {
        format!("{x:.0} B")
    } else {
        format!("{x:.1} {}", UNITS[k])
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::model::scene;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn preset(set: &[&str]) -> Preset {
        let set: Vec<String> = set.iter().map(|s| s.to_string()).collect();
        crate::model::embedded::load(std::path::Path::new("tiny"), &set).unwrap()
    }

    /// The closed form against the sampler it stands for: over 20 seeds the sampled counts'
    /// mean lies within 3 standard errors of it (the sampler scales its radii to the exact
    /// solid volume, so only the count scatters).
    #[test]
    fn the_expected_count_is_the_samplers_mean() {
        for set in [&[][..], &["chamber.diameter=0.4", "chamber.height=0.3"][..]] {
            let p = preset(set);
            let counts: Vec<f64> = (1..=20)
                .map(|seed| {
                    scene::sample_radii(&p, &mut ChaCha8Rng::seed_from_u64(seed)).len() as f64
                })
                .collect();
            let n = counts.len() as f64;
            let mean = counts.iter().sum::<f64>() / n;
            let sd = (counts.iter().map(|c| (c - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
            let expected = expected_particles(&p);
            assert!(
                (mean - expected).abs() <= 3.0 * sd / n.sqrt() + 1.0,
                "{set:?}: sampled {mean} ± {sd}, expected {expected}"
            );
        }
    }

    /// Counts scale with the chamber's solid volume: twice the diameter, four times the count.
    #[test]
    fn the_count_scales_with_the_volume() {
        let a = expected_particles(&preset(&[]));
        let b = expected_particles(&preset(&["chamber.diameter=0.4"]));
        assert!((b / a - 4.0).abs() < 1e-12, "{a} {b}");
    }

    #[test]
    fn a_run_larger_than_the_machine_is_refused_with_its_figures() {
        let e = estimate(&preset(&["chamber.diameter=2", "chamber.height=2"]));
        let small = MachineMemory {
            total: 64.0 * 1024.0 * 1024.0,
            available: None,
        };
        let err = check_memory(&e, Some(small)).unwrap_err().to_string();
        assert!(err.contains("64.0 MiB") && err.contains("--force"), "{err}");
        assert!(check_memory(&estimate(&preset(&[])), Some(small)).is_ok());
        assert!(check_memory(&e, None).is_ok());
    }

    /// Under an inertia floor the settling step is the floor grain's Rayleigh step.
    #[test]
    fn an_inertia_floor_lengthens_the_settling_step_by_its_diameter_over_the_smallest() {
        let plain = phase_dt(&preset(&[]));
        let floored = phase_dt(&preset(&["numerics.settle_inertia_diameter=0.0166"]));
        let d_min = preset(&[]).sand.grading[0][0];
        // The Rayleigh step is linear in the radius; the other phases keep theirs.
        assert!((floored.settling / plain.settling - 0.0166 / d_min).abs() < 1e-12);
        assert_eq!(floored.blow, plain.blow);
        assert_eq!(floored.seating, plain.seating);
        // Under the smallest grain the floor changes nothing.
        let below = phase_dt(&preset(&[&format!(
            "numerics.settle_inertia_diameter={}",
            d_min / 2.0
        )]));
        assert_eq!(below.settling, plain.settling);
    }

    /// The blow budget is (count + seating)·max_duration/Δt: doubling the blows doubles it
    /// less the seating's share.
    #[test]
    fn blow_steps_follow_the_count_and_the_step() {
        let one = estimate(&preset(&[])).steps.blows_max;
        let three = estimate(&preset(&["blow.count=3"])).steps.blows_max;
        assert!((three / one - 2.0).abs() < 1e-12, "{one} {three}");
        let fine = estimate(&preset(&["numerics.blow_dt_fraction=0.1"]))
            .steps
            .blows_max;
        assert!((fine / one - 2.0).abs() < 1e-12);
    }
}
