//! Stiff and extreme cases (`presets/extreme/`): each either runs stably or is refused
//! before work starts. A case runs preparation and installation through [`runner::run`]
//! (checkpointed), then the blow on the installed state with a monitor that checks every
//! step what the engine promises: finite state, a usable Δt that never exceeds
//! f·min(Δt_Rayleigh, 2√(m_min/k_max)) recomputed from the public state, and (from the
//! engine's own cap) no contact overlap beyond `numerics.overlap_cap`.

use crate::model::phases::{self, Monitor, Stop};
use crate::model::preset::Preset;
use crate::model::scene::{self, ChamberWalls};
use crate::protocol::events::{BlowResult, BlowSample, Phase};
use crate::run::checkpoint;
use crate::run::runner::{self, RunOptions};
use crate::sim::World;
use std::path::Path;
use std::time::Instant;

/// How a case ended.
#[derive(Debug, Clone, PartialEq)]
pub enum Outcome {
    /// Ran to the end of the blow with every check passing.
    Stable,
    /// Refused by validation: the bad fields.
    Refused(Vec<String>),
    /// Stopped by a check (a diagnostic) or failed a stability criterion.
    Failed(String),
}

/// The record of one case.
#[derive(Debug, Clone)]
pub struct CaseReport {
    pub outcome: Outcome,
    /// The refusal or failure text.
    pub message: String,
    /// Δt range of the blow, s.
    pub dt_min: f64,
    pub dt_max: f64,
    /// Share of blow steps whose Δt was set by the stiffest contact (not the Rayleigh step).
    pub contact_limited: f64,
    /// Ledger residual / E_blow.
    pub residual_rel: f64,
    /// Largest contact overlap of the blow over the smaller radius, and the case's cap.
    pub max_overlap: f64,
    pub overlap_cap: f64,
    pub blow: Option<BlowResult>,
    /// Where the installation met its push capacity (refusal), m.
    pub refusal_depth: Option<f64>,
    pub particles: usize,
    /// Wall seconds: preparation + installation (0 when from checkpoints) + blow.
    pub wall_seconds: f64,
}

impl CaseReport {
    fn empty(outcome: Outcome, message: String) -> Self {
        CaseReport {
            outcome,
            message,
            dt_min: f64::NAN,
            dt_max: f64::NAN,
            contact_limited: f64::NAN,
            residual_rel: f64::NAN,
            max_overlap: f64::NAN,
            overlap_cap: f64::NAN,
            blow: None,
            refusal_depth: None,
            particles: 0,
            wall_seconds: 0.0,
        }
    }
}

/// Checks every step of the blow.
struct Watch {
    fraction: f64,
    m_min: f64,
    dt_min: f64,
    dt_max: f64,
    steps: u64,
    contact_steps: u64,
    max_overlap: f64,
    problem: Option<String>,
}

impl Monitor for Watch {
    fn tick(&mut self, w: &World, _ch: &ChamberWalls, _phase: Phase, _f: f64) -> bool {
        let dt = w.dt;
        let rayleigh = w.rayleigh_dt();
        let contact = if w.k_max > 0.0 {
            2.0 * (self.m_min / w.k_max).sqrt()
        } else {
            f64::INFINITY
        };
        let limit = self.fraction * rayleigh.min(contact);
        if self.problem.is_none() {
            if !(dt.is_finite() && dt > 0.0) {
                self.problem = Some(format!("step {}: Δt = {dt} is not usable", w.step_count));
            } else if dt > limit * (1.0 + 1e-9) {
                self.problem = Some(format!(
                    "step {}: Δt {dt:.3e} s exceeds f·min(Δt_R, 2√(m_min/k_max)) = {limit:.3e} s",
                    w.step_count
                ));
            } else if let Some(i) = w.check_finite() {
                self.problem = Some(format!("step {}: particle {i} not finite", w.step_count));
            }
        }
        self.dt_min = self.dt_min.min(dt);
        self.dt_max = self.dt_max.max(dt);
        self.steps += 1;
        self.max_overlap = self.max_overlap.max(w.overlap_ratio);
        if contact < rayleigh {
            self.contact_steps += 1;
        }
        self.problem.is_none()
    }
    fn sample(&mut self, _w: &World, _ch: &ChamberWalls, _s: &BlowSample) {}
    fn log(&mut self, _line: String) {}
}

/// Run one extreme preset. `checkpoints` may be shared between cases (saves are atomic).
pub fn run_case(path: &Path, checkpoints: &Path, threads: usize) -> CaseReport {
    run_case_with(path, &[], checkpoints, threads)
}

/// As [`run_case`], with `--set`-style overrides (`field=value`).
pub fn run_case_with(
    path: &Path,
    overrides: &[String],
    checkpoints: &Path,
    threads: usize,
) -> CaseReport {
    let p = match Preset::load(path, overrides) {
        Ok(p) => p,
        Err(e) => {
            let fields = e.fields().iter().map(|s| s.to_string()).collect();
            return CaseReport::empty(Outcome::Refused(fields), e.to_string());
        }
    };
    match run_preset(&p, checkpoints, threads) {
        Ok(r) => r,
        Err(e) => CaseReport::empty(Outcome::Failed(e.to_string()), e.to_string()),
    }
}

/// The installed state of `p` from its checkpoint in `checkpoints`, in the scene the runner
/// builds (rod in the opened top plate, calibrated friction), ready for a blow.
pub fn installed_world(p: &Preset, checkpoints: &Path) -> anyhow::Result<(World, ChamberWalls)> {
    let (mut w, mut ch, _) = scene::specimen_world(p)?;
    w.law.friction = p.sand.friction;
    let rod = p
        .rod
        .as_ref()
        .ok_or_else(|| anyhow::anyhow!("the preset has no [rod]"))?;
    ch.open_hole(&mut w, rod.diameter / 2.0);
    let tip = ch.z_top(&w);
    w.set_rod(scene::rod_part(p, tip));
    checkpoint::Key::new(checkpoint::Kind::Installed, p, checkpoints).restore_existing(&mut w)?;
    ch.update_areas(&mut w);
    Ok((w, ch))
}

fn run_preset(p: &Preset, checkpoints: &Path, threads: usize) -> anyhow::Result<CaseReport> {
    anyhow::ensure!(p.blow.is_some(), "an extreme case needs a blow");
    let start = Instant::now();
    // 1. Specimen and installation, checkpointed.
    let mut setup = p.clone();
    setup.blow = None;
    setup.sweep = None;
    let opts = RunOptions {
        threads,
        checkpoint_dir: Some(checkpoints.to_path_buf()),
        ..Default::default()
    };
    let s = runner::run(&setup, &opts, &mut [], None)?;
    if let Some(why) = s.run.failure {
        return Ok(CaseReport::empty(Outcome::Failed(why.clone()), why));
    }
    // 2. The installed state, rebuilt the way the runner builds it.
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()?;
    pool.install(|| -> anyhow::Result<CaseReport> {
        let (mut w, ch) = installed_world(p, checkpoints)?;
        // 3. The blow, watched step by step.
        let mut watch = Watch {
            fraction: p.numerics.blow_fraction(),
            m_min: w.base_masses.iter().cloned().fold(f64::INFINITY, f64::min),
            dt_min: f64::INFINITY,
            dt_max: 0.0,
            steps: 0,
            contact_steps: 0,
            max_overlap: 0.0,
            problem: None,
        };
        // Seating is part of the blow protocol, watched like the blow.
        let seated = match p.blow.as_ref().is_some_and(|b| b.seating) {
            true => phases::seat(&mut w, &ch, &p.seating_inputs(), &mut watch).map(|_| ()),
            false => Ok(()),
        };
        let result = match seated {
            Ok(()) => phases::blow(&mut w, &ch, p, 1, &mut watch),
            Err(stop) => Err(Box::new((stop, None))),
        };
        let mut report = CaseReport::empty(Outcome::Stable, String::new());
        report.refusal_depth = s.install.as_ref().and_then(|i| i.refusal_depth);
        report.particles = w.len();
        report.dt_min = watch.dt_min;
        report.dt_max = watch.dt_max;
        report.contact_limited = watch.contact_steps as f64 / watch.steps.max(1) as f64;
        report.max_overlap = watch.max_overlap;
        report.overlap_cap = p.numerics.overlap_cap;
        report.wall_seconds = start.elapsed().as_secs_f64();
        let blow = match result {
            Ok(b) => b,
            Err(e) => {
                let (stop, partial) = *e;
                report.blow = partial;
                let why = match (stop, watch.problem) {
                    (_, Some(p)) => p,
                    (Stop::Failed(f), None) => f,
                    (Stop::Cancelled, None) => "cancelled".into(),
                };
                report.outcome = Outcome::Failed(why.clone());
                report.message = why;
                return Ok(report);
            }
        };
        report.residual_rel = blow.ledger.residual / blow.e_blow;
        let finite = [
            blow.w_h,
            blow.u_r,
            blow.e_blow,
            blow.penetration,
            blow.ledger.residual,
        ]
        .iter()
        .all(|x| x.is_finite());
        if !finite {
            report.outcome = Outcome::Failed("a blow measure is not finite".into());
        } else if report.residual_rel.abs() >= 0.01 {
            report.outcome = Outcome::Failed(format!(
                "ledger residual {:.2e} of E_blow is not below 1 %",
                report.residual_rel
            ));
        }
        if let Outcome::Failed(m) = &report.outcome {
            report.message = m.clone();
        }
        report.blow = Some(blow);
        Ok(report)
    })
}

/// One Markdown table row: case, outcome, Δt used, residual, wall time.
pub fn row(name: &str, r: &CaseReport) -> String {
    let outcome = match &r.outcome {
        Outcome::Stable => match r.refusal_depth {
            Some(z) => format!("stable, refusal at {:.1} mm", z * 1e3),
            None => "stable".to_string(),
        },
        Outcome::Refused(f) => format!("refused: `{}`", f.join("`, `")),
        Outcome::Failed(m) => format!("FAILED: {m}"),
    };
    if r.outcome == Outcome::Stable {
        let b = r.blow.as_ref();
        format!(
            "| {name} | {outcome} | {} | {:.2e} – {:.2e} | {:.0} % | {:.3} / {} | {:.1e} | {} | {:.1} |",
            r.particles,
            r.dt_min,
            r.dt_max,
            100.0 * r.contact_limited,
            r.max_overlap,
            r.overlap_cap,
            r.residual_rel,
            b.map_or("–".into(), |b| format!(
                "{:.2} mm, {:?}",
                b.penetration * 1e3,
                b.end
            )),
            r.wall_seconds
        )
    } else {
        format!(
            "| {name} | {outcome} | – | – | – | – | – | – | {:.1} |",
            r.wall_seconds
        )
    }
}
