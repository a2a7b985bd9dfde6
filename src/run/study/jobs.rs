//! Running a study's cases: one after another or on several jobs in one process (a job takes
//! the next case whose states are ready, [`Schedule`](crate::run::study::Schedule)), each case
//! into its case file, with Ctrl-C cancelling the running ones and an ETA against the plan.

use crate::model::preset::Preset;
use crate::protocol::events::{Command as SimCommand, EventSink};
use crate::run::runner::{self, RunOptions};
use crate::run::study::{Case, CaseKey};
use anyhow::bail;
use std::path::Path;
use std::sync::mpsc;

/// What a run of cases left: the failed ones with their reasons, and whether it was
/// cancelled.
#[derive(Default)]
pub struct Outcome {
    pub failed: Vec<(Case, String)>,
    pub cancelled: bool,
}

impl Outcome {
    /// An error naming every failed case, or that the run was cancelled.
    pub fn into_result(self) -> anyhow::Result<()> {
        if !self.failed.is_empty() {
            let list: Vec<String> = self
                .failed
                .iter()
                .map(|(c, why)| format!("  {}: {why}", c.label()))
                .collect();
            bail!("{} case(s) failed:\n{}", self.failed.len(), list.join("\n"));
        }
        if self.cancelled {
            bail!("cancelled");
        }
        Ok(())
    }
}

/// The `selected` cases one after another, each line naming the case and the ETA.
pub fn run_serial(
    ctx: &CaseRun,
    selected: &[usize],
    eta: &Eta,
    start: std::time::Instant,
) -> Outcome {
    let mut outcome = Outcome::default();
    let mut done = Vec::new();
    for (n, &k) in selected.iter().enumerate() {
        eprintln!(
            "{} ({}/{})   {}",
            ctx.cases[k].label(),
            n + 1,
            selected.len(),
            eta.line(start.elapsed().as_secs_f64(), &done)
        );
        let t = std::time::Instant::now();
        match ctx.run(k, (ctx.progress)(None)) {
            CaseEnd::Done => done.push((n, t.elapsed().as_secs_f64())),
            CaseEnd::Cancelled => {
                outcome.cancelled = true;
                break;
            }
            CaseEnd::Failed(why) => {
                eprintln!("{}: failed: {why}", ctx.cases[k].label());
                outcome.failed.push((ctx.cases[k].clone(), why));
                if !ctx.keep_going {
                    break;
                }
            }
        }
    }
    outcome
}

/// The cancel channels of the cases running, by case index.
pub type Running =
    std::sync::Arc<std::sync::Mutex<std::collections::HashMap<usize, mpsc::Sender<SimCommand>>>>;

/// Ask every running case to stop.
pub fn cancel_all(running: &Running) {
    if let Ok(guard) = running.lock() {
        for tx in guard.values() {
            let _ = tx.send(SimCommand::Cancel);
        }
    }
}

/// The study's time left against its plan.
pub struct Eta {
    /// Planned job seconds of each selected case.
    pub planned: Vec<f64>,
    pub jobs: usize,
}

impl Eta {
    /// "plan ≈ …, ETA …": the plan's remaining work at the pace the finished cases (their
    /// positions in `done`, each with the seconds it took) kept against it; the plan itself
    /// before any is finished.
    pub fn line(&self, elapsed: f64, done: &[(usize, f64)]) -> String {
        use crate::run::study::plan::duration;
        let total: f64 = self.planned.iter().sum();
        let finished: f64 = done.iter().map(|&(i, _)| self.planned[i]).sum();
        let took: f64 = done.iter().map(|&(_, t)| t).sum();
        let left = (total - finished).max(0.0) / self.jobs as f64;
        let pace = if finished > 0.0 && took > 0.0 {
            took / finished
        } else {
            1.0
        };
        format!(
            "study {} of plan ≈ {}, ETA {}",
            duration(elapsed),
            duration(total / self.jobs as f64),
            duration(left * pace)
        )
    }
}

/// What every case of a study runs with.
pub struct CaseRun<'a> {
    pub cases: &'a [Case],
    pub presets: &'a [Preset],
    /// Each case with its [`Preset::case_hash`], which its file records.
    pub expected: &'a [(Case, CaseKey)],
    /// The study's folder (case files in `cases/`) and the checkpoint folder.
    pub out: &'a Path,
    pub ckpt: &'a Path,
    pub running: &'a Running,
    /// Worker threads of each case (0: all cores).
    pub threads: usize,
    /// Go on with the other cases when one fails.
    pub keep_going: bool,
    /// The sinks a case records to besides its progress (recordings, ParaView frames).
    pub sinks: &'a CaseSinks<'a>,
    /// A case's progress sink: its whole progress when the cases run one at a time (None),
    /// else its phase and log lines after the given label.
    pub progress: &'a (dyn Fn(Option<String>) -> Box<dyn EventSink> + Sync + 'a),
}

/// Makes a case's extra sinks from the case and its preset.
pub type CaseSinks<'a> =
    dyn Fn(&Case, &Preset) -> anyhow::Result<Vec<Box<dyn EventSink>>> + Sync + 'a;

impl CaseRun<'_> {
    pub fn threads_label(&self) -> String {
        match self.threads {
            0 => std::thread::available_parallelism()
                .map_or(1, |n| n.get())
                .to_string(),
            t => t.to_string(),
        }
    }

    /// Run case `k` into its case file, reporting through `progress`. A panic in the case
    /// is its failure, not the study's.
    pub fn run(&self, k: usize, progress: Box<dyn EventSink>) -> CaseEnd {
        // A file of an earlier run of this case must not be collected in its place.
        let _ = std::fs::remove_file(crate::run::study::case_file(self.out, &self.cases[k]));
        let run = std::panic::AssertUnwindSafe(|| self.run_case(k, progress));
        let end = match std::panic::catch_unwind(run) {
            Ok(end) => end,
            Err(panic) => {
                if let Ok(mut guard) = self.running.lock() {
                    guard.remove(&k);
                }
                let msg = panic
                    .downcast_ref::<String>()
                    .cloned()
                    .or_else(|| panic.downcast_ref::<&str>().map(|s| s.to_string()))
                    .unwrap_or_else(|| "unknown".into());
                CaseEnd::Failed(format!("panicked: {msg}"))
            }
        };
        end
    }

    fn run_case(&self, k: usize, progress: Box<dyn EventSink>) -> CaseEnd {
        use crate::run::study;
        let (c, cp) = (&self.cases[k], &self.presets[k]);
        // Tests make one case fail at run time by naming its key.
        if std::env::var("SPT_VCC_TEST_FAIL_CASE").is_ok_and(|key| key == c.key()) {
            return CaseEnd::Failed("injected failure (SPT_VCC_TEST_FAIL_CASE)".into());
        }
        let mut sinks: Vec<Box<dyn EventSink>> = vec![progress];
        match (self.sinks)(c, cp) {
            Ok(more) => sinks.extend(more),
            Err(e) => return CaseEnd::Failed(format!("recording: {e:#}")),
        }
        let (tx, rx) = mpsc::channel();
        if let Ok(mut guard) = self.running.lock() {
            guard.insert(k, tx);
        }
        let opts = RunOptions {
            threads: self.threads,
            checkpoint_dir: Some(self.ckpt.to_path_buf()),
            ..Default::default()
        };
        let summary = runner::run(cp, &opts, &mut sinks, Some(rx));
        if let Ok(mut guard) = self.running.lock() {
            guard.remove(&k);
        }
        drop(sinks);
        let summary = match summary {
            Ok(s) => s,
            Err(e) => return CaseEnd::Failed(format!("{e:#}")),
        };
        if summary.run.cancelled {
            return CaseEnd::Cancelled;
        }
        // A numerical failure is the preset's result, the same on every rerun: its case file
        // keeps the blows that ran and the reason, and the collected study lists the case as
        // incomplete instead of leaving it out unseen.
        let failure = summary.run.failure.clone();
        if let Some(f) = &failure {
            let file = study::case_file(self.out, c);
            return match study::write_case(
                self.out,
                &study::CaseResult {
                    case: c.clone(),
                    preset_hash: self.expected[k].1.hash.clone(),
                    blow_overlap_cap: Some(self.expected[k].1.blow_cap),
                    summary,
                },
            ) {
                Ok(()) => CaseEnd::Failed(format!(
                    "numerical failure: {f} (the blows before it and the reason are in {})",
                    file.display()
                )),
                Err(e) => CaseEnd::Failed(format!(
                    "numerical failure: {f} (and cannot write {}: {e})",
                    file.display()
                )),
            };
        }
        let source = study::plan::case_source(&self.expected[k].1.hash, c);
        if let Err(e) = study::plan::add_to_history(self.ckpt, cp, &summary, &source) {
            eprintln!(
                "could not add to the timing history in {}: {e}",
                self.ckpt.display()
            );
        }
        let file = study::case_file(self.out, c);
        match study::write_case(
            self.out,
            &study::CaseResult {
                case: c.clone(),
                preset_hash: self.expected[k].1.hash.clone(),
                blow_overlap_cap: Some(self.expected[k].1.blow_cap),
                summary,
            },
        ) {
            Ok(()) => CaseEnd::Done,
            Err(e) => CaseEnd::Failed(format!("cannot write {}: {e}", file.display())),
        }
    }
}

/// How one case ended.
pub enum CaseEnd {
    Done,
    Cancelled,
    Failed(String),
}

/// Each case's (installed state, seated state) as dense numbers in order of first use: cases
/// share a number when their presets give that state the same checkpoint key (a case that
/// does not seat has a seated number of its own). This is what [`Schedule`] waits on.
///
/// [`Schedule`]: crate::run::study::Schedule
pub fn state_groups(presets: &[&Preset]) -> Vec<(usize, usize)> {
    fn number(seen: &mut Vec<String>, key: String) -> usize {
        seen.iter().position(|k| *k == key).unwrap_or_else(|| {
            seen.push(key);
            seen.len() - 1
        })
    }
    let (mut installed, mut seated) = (Vec::new(), Vec::new());
    presets
        .iter()
        .enumerate()
        .map(|(k, p)| {
            let seats = p.blow.as_ref().is_some_and(|b| b.seating);
            let seat_key = if seats {
                p.seating_hash()
            } else {
                format!("case {k}")
            };
            (
                number(&mut installed, p.install_hash()),
                number(&mut seated, seat_key),
            )
        })
        .collect()
}

/// How often a job with nothing to start looks for the states it waits on in the
/// checkpoint folder.
const STATE_POLL: std::time::Duration = std::time::Duration::from_secs(2);

/// `study --jobs J`: the cases on J jobs in this process, each job a case at a time. A case
/// that must make a specimen or a seated state runs before the cases that start from it
/// ([`Schedule`](crate::run::study::Schedule)). A failed case leaves the others running unless
/// `keep_going` is false.
pub fn run_parallel(
    ctx: &CaseRun,
    selected: &[usize],
    eta: &Eta,
    start: std::time::Instant,
) -> anyhow::Result<Outcome> {
    let jobs = eta.jobs;
    use crate::run::study;
    let presets: Vec<&Preset> = selected.iter().map(|&k| &ctx.presets[k]).collect();
    let keys = state_groups(&presets);
    let mut order = study::Schedule::new(keys);
    use crate::run::checkpoint::{Key, Kind};
    let files: Vec<_> = presets
        .iter()
        .map(|p| {
            let file = |kind| Key::new(kind, p, ctx.ckpt).file;
            (file(Kind::Installed), file(Kind::Seated))
        })
        .collect();
    // A state on disk is made, whoever made it: the checkpoints are written whole (a rename),
    // so the cases it serves start as soon as it is saved, not when its maker's case ends.
    let look = |order: &mut study::Schedule| {
        for (i, (installed, seated)) in files.iter().enumerate() {
            order.found(i, installed.exists(), seated.exists());
        }
    };
    look(&mut order);
    let schedule = std::sync::Mutex::new((order, Outcome::default(), Vec::<(usize, f64)>::new()));
    let wake = std::sync::Condvar::new();
    eprintln!(
        "{} cases on {jobs} jobs of {} thread(s); each line names its case",
        selected.len(),
        ctx.threads_label()
    );
    let stop = |o: &Outcome| o.cancelled || (!ctx.keep_going && !o.failed.is_empty());
    std::thread::scope(|scope| {
        for _ in 0..jobs {
            scope.spawn(|| loop {
                let next = {
                    let Ok(mut s) = schedule.lock() else { return };
                    loop {
                        if stop(&s.1) || s.0.all_taken() {
                            break None;
                        }
                        if let Some(i) = s.0.start_next() {
                            break Some(i);
                        }
                        s = match wake.wait_timeout(s, STATE_POLL) {
                            Ok((s, _)) => s,
                            Err(_) => return,
                        };
                        look(&mut s.0);
                    }
                };
                let Some(i) = next else {
                    wake.notify_all();
                    return;
                };
                let k = selected[i];
                let label = format!("case {k}: ");
                eprintln!("{} started", ctx.cases[k].label());
                let t = std::time::Instant::now();
                let end = ctx.run(k, (ctx.progress)(Some(label)));
                let Ok(mut s) = schedule.lock() else { return };
                // A failed case frees the cases after it too: they make their own states.
                s.0.finish(i);
                match end {
                    CaseEnd::Done => {
                        s.2.push((i, t.elapsed().as_secs_f64()));
                        eprintln!(
                            "{} done in {:.0} s ({}/{}; {})",
                            ctx.cases[k].label(),
                            t.elapsed().as_secs_f64(),
                            s.2.len(),
                            selected.len(),
                            eta.line(start.elapsed().as_secs_f64(), &s.2)
                        );
                    }
                    CaseEnd::Cancelled => s.1.cancelled = true,
                    CaseEnd::Failed(why) => {
                        eprintln!("{}: failed: {why}", ctx.cases[k].label());
                        s.1.failed.push((ctx.cases[k].clone(), why));
                        if !ctx.keep_going {
                            cancel_all(ctx.running);
                        }
                    }
                }
                drop(s);
                wake.notify_all();
            });
        }
    });
    let (_, outcome, _) = schedule
        .into_inner()
        .map_err(|_| anyhow::anyhow!("a study job panicked"))?;
    Ok(outcome)
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    /// A rod-length sweep over two seeds shares one installed state per seed and one seated
    /// state per (seed, length); an η_d sweep seats once per seed; without seating every
    /// case is its own group.
    #[test]
    fn cases_share_the_states_their_keys_share() {
        let text = crate::model::embedded::PRESETS[0].1;
        let at = |sets: &[&str]| {
            let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
            Preset::from_toml_str(text, "tiny", &sets).unwrap()
        };
        let rods = [
            at(&["seed=1", "rod.length=3"]),
            at(&["seed=2", "rod.length=3"]),
            at(&["seed=1", "rod.length=10"]),
            at(&["seed=2", "rod.length=10"]),
        ];
        let refs: Vec<&Preset> = rods.iter().collect();
        assert_eq!(state_groups(&refs), vec![(0, 0), (1, 1), (0, 2), (1, 3)]);
        let etas = [
            at(&["blow.eta_d=0.5"]),
            at(&["blow.eta_d=1.0"]),
            at(&["seed=2", "blow.eta_d=0.5"]),
        ];
        let refs: Vec<&Preset> = etas.iter().collect();
        assert_eq!(state_groups(&refs), vec![(0, 0), (0, 0), (1, 1)]);
        let unseated = [at(&["blow.seating=false"]), at(&["blow.seating=false"])];
        let refs: Vec<&Preset> = unseated.iter().collect();
        assert_eq!(state_groups(&refs), vec![(0, 0), (0, 1)]);
    }
}
