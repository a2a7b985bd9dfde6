//! What a study will cost before it runs: its phases, the states it reuses from the
//! checkpoint folder, the steps and particle-steps of each phase, and the wall time on this
//! machine (on `J` local jobs or `T` Slurm tasks).
//!
//! Steps come from each phase's simulated duration divided by its Δt (the estimate's
//! f·Δt_Rayleigh, [`crate::model::estimate::phase_dt`]). The durations come from the
//! checkpoint folder's history of earlier runs of the same chamber and sand
//! ([`HISTORY_FILE`], one JSON line per phase a study ran), those with the same rod, hammer,
//! driving model and blow rules ([`drive_key`]) when there are any, else from [`DEFAULTS`].
//! The rate
//! (particle-steps per second per job) comes from that history at the same thread count,
//! else from [`DEFAULT_RATE_PER_THREAD`].

use super::Case;
use crate::model::estimate::{expected_particles, phase_dt, push_steps, PhaseDt};
use crate::model::preset::Preset;
use crate::protocol::summary::Summary;
use crate::run::checkpoint::{Key, Kind};
use serde::{Deserialize, Serialize};
use std::collections::BTreeSet;
use std::fmt::Write as _;
use std::io::Write as _;
use std::path::{Path, PathBuf};

/// The history's file in a checkpoint folder.
pub const HISTORY_FILE: &str = "timing-history.jsonl";

/// Particle-steps per second of one job per worker thread when no history says otherwise:
/// the quiet full-scale study's per-job rates of docs/performance.md, rounded down.
pub const DEFAULT_RATE_PER_THREAD: f64 = 10e6;

/// A phase of a study's work, in the order a case meets them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Phase {
    Preparation,
    /// The installation beyond its push, whose length follows from `install.depth`,
    /// `install.pullback` and `install.speed`.
    Installation,
    Seating,
    /// A sequence's first blow until its switch to settling.
    FirstDynamic,
    FirstSettling,
    /// The blows after the first.
    LaterDynamic,
    LaterSettling,
}

impl Phase {
    pub const ALL: [Phase; 7] = [
        Phase::Preparation,
        Phase::Installation,
        Phase::Seating,
        Phase::FirstDynamic,
        Phase::FirstSettling,
        Phase::LaterDynamic,
        Phase::LaterSettling,
    ];

    /// Its name in the plan and in `timing.csv` (whose dynamic and settling rows sum the
    /// first and later blows).
    pub fn name(self) -> &'static str {
        match self {
            Phase::Preparation => "preparation",
            Phase::Installation => "installation",
            Phase::Seating => "seating",
            Phase::FirstDynamic => "dynamic, blow 1",
            Phase::FirstSettling => "settling, blow 1",
            Phase::LaterDynamic => "dynamic, later blows",
            Phase::LaterSettling => "settling, later blows",
        }
    }

    fn dt(self, d: &PhaseDt) -> f64 {
        match self {
            Phase::Preparation => d.preparation,
            Phase::Installation => d.installation,
            Phase::Seating => d.seating,
            Phase::FirstSettling | Phase::LaterSettling => d.settling,
            _ => d.blow,
        }
    }
}

/// Simulated seconds per run of each phase without history (the installation's beyond its
/// push): rounded from the runs at the three shipped scales (docs/performance.md, "What a
/// study will cost"). They scatter by about ±40 % between scales and seeds.
pub const DEFAULTS: [(Phase, f64); 7] = [
    (Phase::Preparation, 1.0),
    (Phase::Installation, 0.09),
    (Phase::Seating, 0.05),
    (Phase::FirstDynamic, 0.055),
    (Phase::FirstSettling, 0.04),
    (Phase::LaterDynamic, 0.055),
    (Phase::LaterSettling, 0.06),
];

/// One phase of one run, as the history keeps it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Record {
    /// What decides the durations: the chamber and the sand ([`scale_key`]).
    pub scale: String,
    pub preset: String,
    pub phase: Phase,
    pub particles: usize,
    pub steps: u64,
    /// Steps × the estimate's Δt of the phase (the installation's less its push).
    pub sim_seconds: f64,
    pub wall_seconds: f64,
    pub threads: usize,
    /// The run it came from (a case: its preset hash and key), so a run enters once.
    #[serde(default)]
    pub source: String,
    /// The rest of what decides the durations ([`drive_key`]; empty in older histories).
    #[serde(default)]
    pub drive: String,
}

/// The chamber and sand of `p`, which (with the numerics) decide how long each phase lasts
/// in simulated time.
pub fn scale_key(p: &Preset) -> String {
    serde_json::json!({"chamber": p.chamber, "sand": p.sand}).to_string()
}

/// The rod, hammer, installation, damping, driving model and blow rules of `p` (the blow's
/// count aside), which with the scale decide how long a phase lasts: a 12 m rod under
/// `wave` switches to settling later than a 3 m one, and `blow.switch_wave_energy` later
/// still.
pub fn drive_key(p: &Preset) -> String {
    let blow = p.blow.as_ref().map(|b| {
        let mut v = serde_json::to_value(b).unwrap_or_default();
        if let Some(o) = v.as_object_mut() {
            o.remove("count");
            o.remove("counted_from");
        }
        v
    });
    serde_json::json!({
        "rod": p.rod,
        "hammer": p.hammer,
        "install": p.install,
        "damping": p.damping,
        "driving": p.driving,
        "blow": blow,
    })
    .to_string()
}

/// The history records of what a run did itself (states loaded from checkpoints cost
/// nothing and are left out).
pub fn records(p: &Preset, s: &Summary, source: &str) -> Vec<Record> {
    let d = phase_dt(p);
    let scale = scale_key(p);
    let drive = drive_key(p);
    let mut out = Vec::new();
    let mut add = |phase: Phase, steps: u64, wall: f64| {
        let mut sim = steps as f64 * phase.dt(&d);
        if phase == Phase::Installation {
            sim = (sim - push_steps(p, &d) * d.installation).max(0.0);
        }
        out.push(Record {
            scale: scale.clone(),
            preset: p.name.clone(),
            phase,
            particles: s.particles,
            steps,
            sim_seconds: sim,
            wall_seconds: wall,
            threads: s.threads,
            source: source.into(),
            drive: drive.clone(),
        });
    };
    if !s.specimen.from_checkpoint && s.specimen.steps > 0 {
        add(
            Phase::Preparation,
            s.specimen.steps,
            s.specimen.wall_seconds,
        );
    }
    if let Some(i) = s.install.as_ref().filter(|i| !i.from_checkpoint) {
        add(Phase::Installation, i.steps, i.wall_seconds);
    }
    if let Some(x) = s.seating.as_ref().filter(|x| !x.from_checkpoint) {
        add(Phase::Seating, x.steps, x.wall_seconds);
    }
    for (i, b) in s.blows.iter().enumerate() {
        let (dy, se) = if i == 0 {
            (Phase::FirstDynamic, Phase::FirstSettling)
        } else {
            (Phase::LaterDynamic, Phase::LaterSettling)
        };
        add(
            dy,
            b.steps - b.settling_steps,
            b.wall_seconds - b.settling_wall_seconds,
        );
        if b.settling_steps > 0 {
            add(se, b.settling_steps, b.settling_wall_seconds);
        }
    }
    out
}

/// Add `p`'s run `s`, named `source`, to the history in `ckpt` unless a run of that name is
/// there already (one line per phase; a torn last line is skipped when read).
pub fn add_to_history(ckpt: &Path, p: &Preset, s: &Summary, source: &str) -> std::io::Result<()> {
    if read_history(ckpt).iter().any(|r| r.source == source) {
        return Ok(());
    }
    let recs = records(p, s, source);
    if recs.is_empty() {
        return Ok(());
    }
    std::fs::create_dir_all(ckpt)?;
    let mut text = String::new();
    for r in &recs {
        text += &serde_json::to_string(r).map_err(std::io::Error::other)?;
        text.push('\n');
    }
    let mut f = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(ckpt.join(HISTORY_FILE))?;
    f.write_all(text.as_bytes())
}

/// The history's name of a study's case: its preset's case hash and its key.
pub fn case_source(case_hash: &str, c: &Case) -> String {
    format!("{}/{}", &case_hash[..16.min(case_hash.len())], c.key())
}

/// The history in `ckpt` (empty when there is none; unreadable lines are skipped).
pub fn read_history(ckpt: &Path) -> Vec<Record> {
    std::fs::read_to_string(ckpt.join(HISTORY_FILE))
        .map(|t| {
            t.lines()
                .filter_map(|l| serde_json::from_str(l).ok())
                .collect()
        })
        .unwrap_or_default()
}

/// A drive key without its rod's length, and that length (None for a key without a rod).
fn without_length(drive: &str) -> Option<(String, f64)> {
    let mut v: serde_json::Value = serde_json::from_str(drive).ok()?;
    let length = v
        .get_mut("rod")?
        .as_object_mut()?
        .remove("length")?
        .as_f64()?;
    Some((v.to_string(), length))
}

/// The simulated duration of runs alike to `drive` but for the rod's length, interpolated
/// linearly in that length between the nearest lengths run on either side (the nearest one
/// beyond them), and how many runs it rests on: the blows of a 5 m rod lie between those of
/// a 3 m and a 10 m one, not at the mean of every rod and driving model.
fn other_lengths(drive: &str, same: &[&Record]) -> Option<(f64, usize)> {
    let (key, length) = without_length(drive)?;
    let mut by_length: Vec<(f64, f64, usize)> = Vec::new();
    for r in same {
        let Some((k, l)) = without_length(&r.drive) else {
            continue;
        };
        if k != key {
            continue;
        }
        match by_length.iter_mut().find(|x| x.0 == l) {
            Some(x) => (x.1, x.2) = (x.1 + r.sim_seconds, x.2 + 1),
            None => by_length.push((l, r.sim_seconds, 1)),
        }
    }
    let mean = |x: &(f64, f64, usize)| x.1 / x.2 as f64;
    let below = by_length
        .iter()
        .filter(|x| x.0 <= length)
        .max_by(|a, b| a.0.total_cmp(&b.0));
    let above = by_length
        .iter()
        .filter(|x| x.0 >= length)
        .min_by(|a, b| a.0.total_cmp(&b.0));
    match (below, above) {
        (Some(a), Some(b)) if b.0 > a.0 => {
            let w = (length - a.0) / (b.0 - a.0);
            Some((mean(a) + w * (mean(b) - mean(a)), a.2 + b.2))
        }
        (Some(x), _) | (None, Some(x)) => Some((mean(x), x.2)),
        (None, None) => None,
    }
}

/// Where a phase's figure came from.
#[derive(Debug, Clone, PartialEq)]
pub enum Source {
    /// Runs of the same chamber and sand in the history: how many.
    History(usize),
    /// Runs of the same chamber and sand with the same rod and blow ([`drive_key`]).
    Alike(usize),
    /// Runs alike but for the rod's length, interpolated in it: how many.
    OtherLengths(usize),
    /// Runs of this scale at other thread counts, their rate per thread: how many.
    OtherThreads(usize),
    Default,
}

impl std::fmt::Display for Source {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Source::History(n) => write!(f, "history ({n} run{})", if *n == 1 { "" } else { "s" }),
            Source::Alike(n) => write!(
                f,
                "history ({n} run{} with this rod and blow)",
                if *n == 1 { "" } else { "s" }
            ),
            Source::OtherLengths(n) => write!(
                f,
                "history ({n} run{} with this blow, other rod lengths)",
                if *n == 1 { "" } else { "s" }
            ),
            Source::OtherThreads(n) => write!(
                f,
                "history ({n} run{} at other thread counts, per thread)",
                if *n == 1 { "" } else { "s" }
            ),
            Source::Default => write!(f, "default"),
        }
    }
}

/// One phase of the plan, summed over its runs.
#[derive(Debug, Clone, PartialEq)]
pub struct PhasePlan {
    pub phase: Phase,
    /// Runs to do.
    pub runs: usize,
    /// States of this phase found in the checkpoint folder (preparation, installation,
    /// seating only).
    pub reused: usize,
    pub steps: f64,
    pub particle_steps: f64,
    /// Seconds of one job.
    pub seconds: f64,
    pub duration_from: Source,
    pub rate_from: Source,
}

/// What one case will do, for the schedule's wall time.
#[derive(Debug, Clone, PartialEq)]
pub struct CasePlan {
    pub case: Case,
    /// Seconds of its preparation and installation when it makes them (0 when reused or
    /// made by an earlier case).
    pub setup_seconds: f64,
    /// Seconds of its seating (when it makes the state) and its blows.
    pub seconds: f64,
    pub blows: usize,
}

/// A study's plan.
#[derive(Debug, Clone, PartialEq)]
pub struct StudyPlan {
    pub preset: String,
    pub particles: f64,
    pub threads: usize,
    pub phases: Vec<PhasePlan>,
    pub cases: Vec<CasePlan>,
}

/// Figures of one phase for one preset: (steps per run, duration source, rate per job,
/// rate source).
struct PhaseFigures {
    steps: f64,
    duration_from: Source,
    rate: f64,
    rate_from: Source,
}

fn figures(p: &Preset, phase: Phase, history: &[Record], threads: usize) -> PhaseFigures {
    let d = phase_dt(p);
    let scale = scale_key(p);
    let same: Vec<&Record> = history
        .iter()
        .filter(|r| r.phase == phase && r.scale == scale)
        .collect();
    let drive = drive_key(p);
    let alike: Vec<&Record> = same.iter().copied().filter(|r| r.drive == drive).collect();
    let mean = |rs: &[&Record]| rs.iter().map(|r| r.sim_seconds).sum::<f64>() / rs.len() as f64;
    let (sim, duration_from) = if !alike.is_empty() {
        (mean(&alike), Source::Alike(alike.len()))
    } else if let Some((sim, n)) = other_lengths(&drive, &same) {
        (sim, Source::OtherLengths(n))
    } else if !same.is_empty() {
        (mean(&same), Source::History(same.len()))
    } else {
        let sim = DEFAULTS
            .iter()
            .find(|(q, _)| *q == phase)
            .map_or(0.0, |x| x.1);
        (sim, Source::Default)
    };
    let mut steps = sim / phase.dt(&d);
    if phase == Phase::Installation {
        steps += push_steps(p, &d);
    }
    // The rate at this thread count: of this scale's runs when there are any, else of any.
    let at = |rs: Vec<&Record>| -> Option<(f64, usize)> {
        let (ps, wall) = rs.iter().fold((0.0, 0.0), |(ps, w), r| {
            (ps + r.particles as f64 * r.steps as f64, w + r.wall_seconds)
        });
        (wall > 0.0).then(|| (ps / wall, rs.len()))
    };
    let by_threads: Vec<&Record> = history.iter().filter(|r| r.threads == threads).collect();
    let this_scale = by_threads
        .iter()
        .copied()
        .filter(|r| r.scale == scale && r.phase == phase)
        .collect();
    // Else this scale's runs at other thread counts, per thread (which leans fast: two
    // threads give 1.8–1.9× one, docs/performance.md).
    let per_thread = || -> Option<(f64, usize)> {
        let rs: Vec<&Record> = history
            .iter()
            .filter(|r| r.scale == scale && r.phase == phase && r.threads > 0)
            .collect();
        let (ps, wall) = rs.iter().fold((0.0, 0.0), |(ps, w), r| {
            (
                ps + r.particles as f64 * r.steps as f64,
                w + r.wall_seconds * r.threads as f64,
            )
        });
        (wall > 0.0).then(|| (ps / wall * threads as f64, rs.len()))
    };
    let (rate, rate_from) = match at(this_scale) {
        Some((r, n)) => (r, Source::History(n)),
        None => match per_thread() {
            Some((r, n)) => (r, Source::OtherThreads(n)),
            None => at(by_threads.clone()).map_or(
                (DEFAULT_RATE_PER_THREAD * threads as f64, Source::Default),
                |(r, n)| (r, Source::History(n)),
            ),
        },
    };
    PhaseFigures {
        steps,
        duration_from,
        rate,
        rate_from,
    }
}

/// The plan of the `selected` cases (each with its own preset) on jobs of `threads` worker
/// threads, with the states already in `ckpt` reused.
pub fn plan(
    name: &str,
    cases: &[(Case, Preset)],
    ckpt: &Path,
    history: &[Record],
    threads: usize,
) -> StudyPlan {
    let threads = threads.max(1);
    let mut phases: Vec<PhasePlan> = Phase::ALL
        .iter()
        .map(|&phase| PhasePlan {
            phase,
            runs: 0,
            reused: 0,
            steps: 0.0,
            particle_steps: 0.0,
            seconds: 0.0,
            duration_from: Source::Default,
            rate_from: Source::Default,
        })
        .collect();
    let mut made: BTreeSet<PathBuf> = BTreeSet::new();
    let mut reused: BTreeSet<PathBuf> = BTreeSet::new();
    let mut out = Vec::new();
    let mut particles = 0.0;
    for (case, p) in cases {
        let n = expected_particles(p);
        particles = n;
        let mut setup = 0.0;
        let mut seconds = 0.0;
        // A state is made by the first case that needs it, unless the folder has it.
        let mut state = |kind: Kind, phase: Phase, phases: &mut Vec<PhasePlan>| -> bool {
            let file = Key::new(kind, p, ckpt).file;
            if made.contains(&file) || reused.contains(&file) {
                return false;
            }
            if file.exists() {
                reused.insert(file);
                phases[phase as usize].reused += 1;
                return false;
            }
            made.insert(file);
            true
        };
        let has_rod = p.rod.is_some() && p.install.is_some();
        let blow = p.blow.clone().unwrap_or_default();
        // The installed state stands for both: a case that finds it needs no specimen.
        let install_new = has_rod && state(Kind::Installed, Phase::Installation, &mut phases);
        let specimen_new = if has_rod && !install_new {
            false
        } else {
            state(Kind::Specimen, Phase::Preparation, &mut phases)
        };
        let seat_new = blow.seating && state(Kind::Seated, Phase::Seating, &mut phases);
        let mut add = |phase: Phase, runs: f64| -> f64 {
            let f = figures(p, phase, history, threads);
            let slot = &mut phases[phase as usize];
            slot.runs += runs as usize;
            slot.steps += f.steps * runs;
            slot.particle_steps += f.steps * runs * n;
            let s = f.steps * runs * n / f.rate;
            slot.seconds += s;
            slot.duration_from = f.duration_from;
            slot.rate_from = f.rate_from;
            s
        };
        if specimen_new {
            setup += add(Phase::Preparation, 1.0);
        }
        if install_new {
            setup += add(Phase::Installation, 1.0);
        }
        if seat_new {
            seconds += add(Phase::Seating, 1.0);
        }
        let count = p.blow.as_ref().map_or(0, |b| b.count) as f64;
        if count > 0.0 {
            seconds += add(Phase::FirstDynamic, 1.0);
            seconds += add(Phase::FirstSettling, 1.0);
        }
        if count > 1.0 {
            seconds += add(Phase::LaterDynamic, count - 1.0);
            seconds += add(Phase::LaterSettling, count - 1.0);
        }
        out.push(CasePlan {
            case: case.clone(),
            setup_seconds: setup,
            seconds,
            blows: count as usize,
        });
    }
    StudyPlan {
        preset: name.into(),
        particles,
        threads,
        phases,
        cases: out,
    }
}

impl StudyPlan {
    pub fn steps(&self) -> f64 {
        self.phases.iter().map(|p| p.steps).sum()
    }

    pub fn particle_steps(&self) -> f64 {
        self.phases.iter().map(|p| p.particle_steps).sum()
    }

    /// Seconds of one job doing everything.
    pub fn job_seconds(&self) -> f64 {
        self.phases.iter().map(|p| p.seconds).sum()
    }

    /// Wall seconds on `jobs` jobs side by side: the work shared out, but no less than the
    /// longest case with the set-up it waits for.
    pub fn local_seconds(&self, jobs: usize) -> f64 {
        let chain = self
            .cases
            .iter()
            .map(|c| c.setup_seconds + c.seconds)
            .fold(0.0, f64::max);
        (self.job_seconds() / jobs.max(1) as f64).max(chain)
    }

    /// Wall seconds on a Slurm cluster running `tasks` tasks at once: the prepare array
    /// (each specimen's preparation and installation), then the case array (each case's
    /// seating and blows), then the collection (seconds, left out).
    pub fn slurm_seconds(&self, tasks: usize) -> f64 {
        let stage = |xs: Vec<f64>| {
            let total: f64 = xs.iter().sum();
            let longest = xs.iter().copied().fold(0.0, f64::max);
            (total / tasks.max(1) as f64).max(longest)
        };
        stage(self.cases.iter().map(|c| c.setup_seconds).collect())
            + stage(self.cases.iter().map(|c| c.seconds).collect())
    }

    /// The plan as a table for the terminal.
    pub fn render(&self, jobs: usize, tasks: Option<usize>) -> String {
        let mut s = String::new();
        let blows: usize = self.cases.iter().map(|c| c.blows).sum();
        let _ = writeln!(
            s,
            "plan of {}: {} case(s), {blows} blow(s), ≈ {:.0} particles, jobs of {} thread(s)",
            self.preset,
            self.cases.len(),
            self.particles,
            self.threads
        );
        let _ = writeln!(
            s,
            "  {:<22} {:>5} {:>7} {:>11} {:>13} {:>10}  from",
            "phase", "runs", "reused", "steps", "p-steps", "job time"
        );
        for p in self.phases.iter().filter(|p| p.runs > 0 || p.reused > 0) {
            let from = if p.runs > 0 {
                format!("steps: {}, rate: {}", p.duration_from, p.rate_from)
            } else {
                "the checkpoint folder's".into()
            };
            let _ = writeln!(
                s,
                "  {:<22} {:>5} {:>7} {:>11.0} {:>13.3e} {:>10}  {from}",
                p.phase.name(),
                p.runs,
                p.reused,
                p.steps,
                p.particle_steps,
                duration(p.seconds),
            );
        }
        let _ = writeln!(
            s,
            "  {:<22} {:>5} {:>7} {:>11.0} {:>13.3e} {:>10}",
            "total",
            "",
            "",
            self.steps(),
            self.particle_steps(),
            duration(self.job_seconds())
        );
        let _ = writeln!(
            s,
            "  wall time on this machine: ≈ {} on {jobs} job(s)",
            duration(self.local_seconds(jobs))
        );
        if let Some(t) = tasks {
            let _ = writeln!(
                s,
                "  wall time on Slurm, {t} task(s) of {} CPU(s) at once: ≈ {} (rates of this machine)",
                self.threads,
                duration(self.slurm_seconds(t))
            );
        }
        if self
            .phases
            .iter()
            .any(|p| p.runs > 0 && (p.duration_from == Source::Default))
        {
            s += "  (\"default\" durations scatter about ±40 % between scales and seeds; a study \
                  of the same chamber and sand in this checkpoint folder makes them its own)\n";
        }
        s
    }
}

/// Seconds for people: 42 s, 7 min, 2.3 h.
pub fn duration(s: f64) -> String {
    if s < 90.0 {
        format!("{s:.0} s")
    } else if s < 5400.0 {
        format!("{:.0} min", s / 60.0)
    } else {
        format!("{:.1} h", s / 3600.0)
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn tiny(set: &[&str]) -> Preset {
        let set: Vec<String> = set.iter().map(|s| s.to_string()).collect();
        crate::model::embedded::load(Path::new("tiny"), &set).unwrap()
    }

    fn case(p: &Preset, seed: u64) -> (Case, Preset) {
        let mut q = p.clone();
        q.seed = seed;
        let c = Case {
            index: seed as usize,
            point: 0,
            eta_d: 1.0,
            rod_length: 10.0,
            confinement: None,
            seed,
        };
        (c, q)
    }

    /// Without history each phase's steps are its default duration over its Δt, the
    /// installation's push added; two seeds make two of each state, three blows two later
    /// blows per case.
    #[test]
    fn defaults_divided_by_the_step() {
        let p = tiny(&["blow.count=3"]);
        let dir = tempfile::tempdir().unwrap();
        let plan = plan("tiny", &[case(&p, 1), case(&p, 2)], dir.path(), &[], 1);
        let d = phase_dt(&p);
        let prep = &plan.phases[Phase::Preparation as usize];
        assert_eq!(prep.runs, 2);
        assert!((prep.steps - 2.0 * 1.0 / d.preparation).abs() < 1e-6);
        let inst = &plan.phases[Phase::Installation as usize];
        let push = 0.054 / (0.4 * d.installation);
        assert!((inst.steps - 2.0 * (0.09 / d.installation + push)).abs() < 1e-6);
        let later = &plan.phases[Phase::LaterDynamic as usize];
        assert_eq!(later.runs, 4);
        assert!((later.steps - 4.0 * 0.055 / d.blow).abs() < 1e-6);
        assert_eq!(plan.cases.iter().map(|c| c.blows).sum::<usize>(), 6);
    }

    /// A history line of `p`'s scale: `sim` seconds of `phase` in 2 s of wall time on one
    /// thread, 500 particles, with the given drive key.
    fn record(p: &Preset, phase: Phase, sim: f64, drive: String) -> Record {
        Record {
            scale: scale_key(p),
            preset: "tiny".into(),
            phase,
            particles: 500,
            steps: (sim / phase_dt(p).blow) as u64,
            sim_seconds: sim,
            wall_seconds: 2.0,
            threads: 1,
            source: String::new(),
            drive,
        }
    }

    /// History of the same chamber and sand replaces a default by its mean duration and
    /// its rate; a history of another chamber changes only the rate.
    #[test]
    fn history_of_the_same_scale_is_used() {
        let p = tiny(&[]);
        let d = phase_dt(&p);
        let dir = tempfile::tempdir().unwrap();
        let rec = |sim| record(&p, Phase::Seating, sim, String::new());
        let h = [rec(0.02), rec(0.04)];
        let pl = plan("tiny", &[case(&p, 1)], dir.path(), &h, 1);
        let seat = &pl.phases[Phase::Seating as usize];
        assert!((seat.steps - 0.03 / d.blow).abs() < 1e-6);
        assert_eq!(seat.duration_from, Source::History(2));
        let rate = 500.0 * (h[0].steps + h[1].steps) as f64 / 4.0;
        assert!((seat.seconds - seat.particle_steps / rate).abs() < 1e-9 * seat.seconds);
        let other = tiny(&["chamber.diameter=0.3"]);
        let pl = plan("tiny", &[case(&other, 1)], dir.path(), &h, 1);
        assert_eq!(
            pl.phases[Phase::Seating as usize].duration_from,
            Source::Default
        );
        assert_eq!(
            pl.phases[Phase::Seating as usize].rate_from,
            Source::History(2)
        );
        // Planned on two threads, the scale's one-thread runs give their rate per thread.
        let pl = plan("tiny", &[case(&p, 1)], dir.path(), &h, 2);
        let seat = &pl.phases[Phase::Seating as usize];
        assert_eq!(seat.rate_from, Source::OtherThreads(2));
        assert!((seat.seconds - seat.particle_steps / (2.0 * rate)).abs() < 1e-9 * seat.seconds);
    }

    /// Runs with the same rod and blow rules are preferred to the rest of the scale's
    /// history: a case of another rod length falls back to the whole scale's mean.
    #[test]
    fn history_with_the_same_rod_and_blow_is_preferred() {
        let p = tiny(&[]);
        let d = phase_dt(&p);
        let rec = |sim, drive| record(&p, Phase::FirstDynamic, sim, drive);
        let h = [
            rec(0.02, String::new()),
            rec(0.04, String::new()),
            rec(0.12, drive_key(&p)),
        ];
        let dir = tempfile::tempdir().unwrap();
        let first = |q: &Preset| {
            let pl = plan("tiny", &[case(q, 1)], dir.path(), &h, 1);
            pl.phases[Phase::FirstDynamic as usize].clone()
        };
        let same = first(&p);
        assert_eq!(same.duration_from, Source::Alike(1));
        assert!((same.steps - 0.12 / d.blow).abs() < 1e-6);
        // The blow count is not part of what decides a blow's length.
        assert_eq!(
            first(&tiny(&["blow.count=3"])).duration_from,
            Source::Alike(1)
        );
        // Another rod length takes the nearest length's runs of this blow; another blow the
        // mean of the scale's.
        let longer = tiny(&["rod.length=12.0"]);
        let other = first(&longer);
        assert_eq!(other.duration_from, Source::OtherLengths(1));
        assert!((other.steps - 0.12 / phase_dt(&longer).blow).abs() < 1e-6);
        let gentler = tiny(&["blow.eta_d=0.5"]);
        let other = first(&gentler);
        assert_eq!(other.duration_from, Source::History(3));
        let mean = (0.02 + 0.04 + 0.12) / 3.0;
        assert!((other.steps - mean / phase_dt(&gentler).blow).abs() < 1e-6);
    }

    #[test]
    fn a_rod_length_between_two_run_ones_is_interpolated() {
        let at = |l: f64| tiny(&[&format!("rod.length={l}"), "blow.count=3"]);
        let rec = |l: f64, sim| record(&at(l), Phase::LaterDynamic, sim, drive_key(&at(l)));
        let h = [rec(3.0, 0.1), rec(3.0, 0.12), rec(10.0, 0.3)];
        let dir = tempfile::tempdir().unwrap();
        let mid = at(5.0);
        let pl = plan("tiny", &[case(&mid, 1)], dir.path(), &h, 1);
        let ph = &pl.phases[Phase::LaterDynamic as usize];
        assert_eq!(ph.duration_from, Source::OtherLengths(3));
        let want = 0.11 + (5.0 - 3.0) / 7.0 * (0.3 - 0.11);
        // Two later blows, each planned at the interpolated duration.
        assert!((ph.steps / 2.0 - want / phase_dt(&mid).blow).abs() < 1e-6);
    }

    /// The wall time: one job does all the work; many jobs no less than the longest case;
    /// Slurm stages add.
    #[test]
    fn wall_times_share_the_work() {
        let p = tiny(&["blow.count=2"]);
        let dir = tempfile::tempdir().unwrap();
        let cases: Vec<_> = (1..=4).map(|s| case(&p, s)).collect();
        let pl = plan("tiny", &cases, dir.path(), &[], 1);
        let all = pl.job_seconds();
        assert!((pl.local_seconds(1) - all).abs() < 1e-9 * all);
        assert!((pl.local_seconds(4) - all / 4.0).abs() < 1e-9 * all);
        let one = pl.cases[0].setup_seconds + pl.cases[0].seconds;
        assert!((pl.local_seconds(100) - one).abs() < 1e-9 * all);
        assert!((pl.slurm_seconds(4) - one).abs() < 1e-9 * all);
    }
}
