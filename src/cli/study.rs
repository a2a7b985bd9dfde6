//! `spt-vcc study`: a preset's sweep over its seeds, whole, split into stages, or on Slurm.

use super::args::{CheckpointArgs, OutArgs, PresetArgs, RecordArgs, ThreadArgs};
use anyhow::{bail, Context};
use clap::Args;
use spt_vcc::model::preset::Preset;
use spt_vcc::protocol::events::EventSink;
use spt_vcc::run::runner::{self, RunOptions};
use spt_vcc::run::study::jobs::{self, cancel_all, CaseRun, Eta, Outcome, Running};
use spt_vcc::run::study::Case;
use spt_vcc::sinks::output::StderrProgress;

/// `study`'s arguments.
#[derive(Args)]
pub struct StudyArgs {
    #[command(flatten)]
    preset: PresetArgs,
    /// Seeds, e.g. --seeds 1,2,3 (overrides the preset's [sweep] seeds).
    #[arg(long, value_delimiter = ',')]
    seeds: Option<Vec<u64>>,
    #[command(flatten)]
    out: OutArgs,
    #[command(flatten)]
    threads: ThreadArgs,
    /// Run the cases as J jobs side by side in this process, each with --threads threads
    /// (default: the cores shared out). A case that makes a specimen or a seated state runs
    /// before the cases that start from it. Results are identical for any J.
    #[arg(long, default_value_t = 1, value_name = "J",
          conflicts_with_all = ["case", "prepare", "collect", "connect", "slurm"],
          value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(1..))]
    jobs: usize,
    /// Run only case K (0-based; sweep points in order, each over the seeds) into
    /// DIR/cases/case-K.json.
    #[arg(long, conflicts_with_all = ["collect", "prepare"])]
    case: Option<usize>,
    /// Only prepare and install the K-th specimen (0-based: each confinement of the
    /// sweep over the seeds; without a confinement sweep, the K-th seed) into the
    /// checkpoint folder: the first stage of a study split over jobs.
    #[arg(long, value_name = "K", conflicts_with = "collect")]
    prepare: Option<usize>,
    /// Merge the finished cases of DIR into results.csv, cases.csv, summary.json and
    /// plots; refuses (naming them) if a case is missing or from another preset.
    #[arg(long, value_name = "DIR", conflicts_with_all = ["vtk", "rrd"])]
    collect: Option<std::path::PathBuf>,
    /// Skip the cases already finished in DIR/cases (recognised by their sweep point's
    /// values, seed and preset); with --slurm, submit only the others. Refuses case files
    /// made from another preset.
    #[arg(long, conflicts_with_all = ["case", "prepare", "collect"])]
    resume: bool,
    /// Go on with the other cases when one fails, list the failures at the end and exit
    /// non-zero (false: stop at the first failure).
    #[arg(long, default_value_t = true, action = clap::ArgAction::Set, value_name = "BOOL")]
    keep_going: bool,
    /// Add seeds (the next integers after the largest) until every sweep point's N60
    /// interval satisfies high/low ≤ (1 + R)/(1 − R), e.g. 0.15 for about ±15 %.
    #[arg(long, value_name = "R", conflicts_with_all = ["case", "prepare", "collect", "slurm"],
          value_parser = parse_target)]
    target_ci: Option<f64>,
    /// With --target-ci: stop adding seeds at this many.
    #[arg(long, value_name = "M", default_value_t = 10, requires = "target_ci",
          value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(1..))]
    max_seeds: usize,
    /// Print what the study will do and cost, and run nothing: its phases, the states it
    /// reuses from the checkpoint folder, steps and particle-steps per phase, and the wall
    /// time on this machine (durations and rates from the folder's history of earlier
    /// studies, else defaults; each line says which).
    #[arg(long, conflicts_with_all = ["case", "prepare", "collect", "slurm"])]
    plan: bool,
    /// With --plan: also the wall time on a Slurm cluster running T tasks at once.
    #[arg(long, value_name = "T", requires = "plan",
          value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(1..))]
    tasks: Option<usize>,
    /// Run even if a case's estimated memory exceeds this machine's.
    #[arg(long)]
    force: bool,
    #[command(flatten)]
    checkpoints: CheckpointArgs,
    #[command(flatten)]
    record: RecordArgs,
    #[command(flatten)]
    slurm: SlurmOpts,
}

/// Worker threads of each of `jobs` jobs given `--threads` (0: the cores shared out).
fn threads_per_job(threads: usize, jobs: usize) -> usize {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    match threads {
        0 => (cores / jobs.max(1)).max(1),
        t => t,
    }
}

/// Before any work: every case fits in this machine's memory (unless `--force`), and the
/// results and checkpoint folders can be written and have room for what the study plans
/// to write (each case's results and states, the collected files).
fn check_outputs(
    a: &StudyArgs,
    plan: &Plan,
    out: &std::path::Path,
    ckpt: &std::path::Path,
) -> anyhow::Result<()> {
    use spt_vcc::model::estimate::{self, MachineMemory};
    use spt_vcc::run::output_check::{self, Planned};
    let (mut results, mut checkpoints) = (1u64 << 20, 0u64);
    for p in &plan.presets {
        let est = estimate::estimate(p);
        if !a.force {
            estimate::check_memory(&est, MachineMemory::read())?;
        }
        let (r, c) = estimate::planned_bytes(p, &est);
        results += r;
        checkpoints += c;
    }
    output_check::check(&[
        Planned {
            dir: out.to_path_buf(),
            bytes: results,
            what: "results",
            create_parents: a.out.out.is_none(),
        },
        Planned {
            dir: ckpt.to_path_buf(),
            bytes: checkpoints,
            what: "checkpoints",
            create_parents: a.checkpoints.checkpoints.is_none(),
        },
    ])?;
    Ok(())
}

/// The cost plan of the `selected` cases of `plan` (states in `ckpt` reused), its
/// durations from the history in `ckpt` and from the study's own finished cases in `out`.
fn cost_plan(
    plan: &Plan,
    selected: &[usize],
    ckpt: &std::path::Path,
    out: &std::path::Path,
    threads: usize,
) -> spt_vcc::run::study::plan::StudyPlan {
    use spt_vcc::run::study::{self, plan};
    let cases: Vec<_> = selected
        .iter()
        .map(|&k| (plan.cases[k].clone(), plan.presets[k].clone()))
        .collect();
    let mut history = plan::read_history(ckpt);
    // A resumed study's finished cases are its best guide, and on a new machine the only
    // one; they replace their own older history lines, which may lack the drive key.
    if let Ok(inv) = study::inventory(out, &plan.expected) {
        for r in &inv.done {
            let Some(k) = plan.cases.iter().position(|c| c.same_as(&r.case)) else {
                continue;
            };
            let source = plan::case_source(&plan.expected[k].1.hash, &r.case);
            history.retain(|h| h.source != source);
            history.extend(plan::records(&plan.presets[k], &r.summary, &source));
        }
    }
    plan::plan(&plan.p.name, &cases, ckpt, &history, threads)
}

/// `--target-ci R`: a half-width in (0, 1).
fn parse_target(s: &str) -> Result<f64, String> {
    let r: f64 = s.parse().map_err(|e| format!("{e}"))?;
    if r > 0.0 && r < 1.0 {
        Ok(r)
    } else {
        Err(format!(
            "a relative half-width in (0, 1) (0.15: N60 within about ±15 %), got {r}"
        ))
    }
}

/// `study --slurm` and the options only it takes.
#[derive(Args)]
struct SlurmOpts {
    /// Submit the study to Slurm as three dependent jobs, their scripts in DIR/slurm/:
    /// an array task per specimen (--prepare), then an array task per case (--case), then
    /// --collect. Checkpoints default to DIR/checkpoints. See docs/cluster.md.
    #[arg(long, conflicts_with_all = ["case", "prepare", "collect", "connect", "threads"])]
    slurm: bool,
    /// Slurm partition of every job.
    #[arg(long, requires = "slurm")]
    partition: Option<String>,
    /// Time limit of each job (sbatch --time).
    #[arg(long, value_name = "HH:MM:SS", requires = "slurm")]
    time: Option<String>,
    /// CPUs, and so worker threads, of each prepare and case task.
    #[arg(long, default_value_t = 1, requires = "slurm",
          value_parser = clap::value_parser!(u32).range(1..))]
    cpus_per_task: u32,
    /// Run at most K tasks of each array at once (its %K).
    #[arg(long, value_name = "K", requires = "slurm",
          value_parser = clap::value_parser!(u32).range(1..))]
    max_parallel: Option<u32>,
    /// A further sbatch option for every job, e.g. --sbatch=--account=proj (repeatable).
    #[arg(
        long = "sbatch",
        value_name = "OPTION",
        requires = "slurm",
        allow_hyphen_values = true
    )]
    sbatch: Vec<String>,
    /// With --slurm: write the scripts and print the sbatch commands; submit nothing.
    #[arg(long, requires = "slurm")]
    dry_run: bool,
}

impl SlurmOpts {
    fn resources(&self) -> spt_vcc::run::slurm::Resources {
        spt_vcc::run::slurm::Resources {
            partition: self.partition.clone(),
            time: self.time.clone(),
            cpus_per_task: self.cpus_per_task,
            max_parallel: self.max_parallel,
            extra: self.sbatch.clone(),
        }
    }
}

/// A study's cases for one list of seeds, each validated.
struct Plan {
    p: Preset,
    cases: Vec<spt_vcc::run::study::Case>,
    presets: Vec<Preset>,
    /// Each case with its preset's case key.
    expected: Vec<(spt_vcc::run::study::Case, spt_vcc::run::study::CaseKey)>,
    hammer_energy: f64,
}

impl Plan {
    /// The cases of `a`'s preset on `seeds` (None: `--seeds`, else the preset's own).
    fn new(a: &StudyArgs, seeds: Option<&[u64]>) -> anyhow::Result<Plan> {
        use spt_vcc::run::study;
        let mut set = a.preset.set.clone();
        if let Some(seeds) = seeds.or(a.seeds.as_deref()) {
            anyhow::ensure!(!seeds.is_empty(), "--seeds: give at least one seed");
            let list: Vec<String> = seeds.iter().map(u64::to_string).collect();
            set.push(format!("sweep.seeds=[{}]", list.join(",")));
        }
        let p = spt_vcc::model::embedded::load(&a.preset.preset, &set)?;
        anyhow::ensure!(
            p.blow.is_some(),
            "{}: a study needs [blow], [rod] and [hammer]",
            a.preset.preset.display()
        );
        let hammer = p.hammer.clone().unwrap_or_default();
        let hammer_energy = hammer.mass * p.gravity.acceleration * hammer.drop;
        // Validate every case before any work.
        let cases = study::cases(&p);
        let presets: Vec<Preset> = cases
            .iter()
            .map(|c| {
                let mut o = set.clone();
                o.extend(c.overrides());
                spt_vcc::model::embedded::load(&a.preset.preset, &o)
            })
            .collect::<Result<_, _>>()?;
        let expected = cases
            .iter()
            .cloned()
            .zip(presets.iter().map(study::CaseKey::of))
            .collect();
        Ok(Plan {
            p,
            cases,
            presets,
            expected,
            hammer_energy,
        })
    }
}

pub fn study(a: StudyArgs) -> anyhow::Result<()> {
    use spt_vcc::run::study;
    let plan = Plan::new(&a, None)?;
    let out = a.out.dir(&plan.p.name);
    if let Some(dir) = &a.collect {
        return collect_study(dir, &plan, &[], &a.checkpoints.dir()).map(drop);
    }
    if a.slurm.slurm {
        return slurm_study(&a, &plan.p, &out, &plan.expected);
    }
    let ckpt = a.checkpoints.dir();
    if a.plan {
        let todo = if a.resume {
            let inv = study::inventory(&out, &plan.expected)?;
            inv.missing.iter().map(|c| c.index).collect()
        } else {
            (0..plan.cases.len()).collect::<Vec<_>>()
        };
        let cost = cost_plan(
            &plan,
            &todo,
            &ckpt,
            &out,
            threads_per_job(a.threads.threads, a.jobs),
        );
        print!("{}", cost.render(a.jobs, a.tasks));
        return Ok(());
    }
    check_outputs(&a, &plan, &out, &ckpt)?;
    // Case files are written atomically too: a study killed mid-write leaves a temporary.
    use spt_vcc::protocol::summary::{remove_stale_temporaries, STALE_TEMPORARY_AGE};
    for f in remove_stale_temporaries(&out.join("cases"), STALE_TEMPORARY_AGE) {
        eprintln!("removed {}, left by a killed write", f.display());
    }
    if let Some(k) = a.prepare {
        return prepare(&a, &plan, k, &out, ckpt);
    }
    if let Some(k) = a.case {
        anyhow::ensure!(
            k < plan.cases.len(),
            "--case {k}: the study has cases 0..{}",
            plan.cases.len()
        );
        run_cases(&a, &plan, &[k], &out, &ckpt)?.into_result()?;
        eprintln!(
            "case written to {}",
            study::case_file(&out, &plan.cases[k]).display()
        );
        return Ok(());
    }
    let Some(target) = a.target_ci else {
        whole_study(&a, &plan, &out, &ckpt, a.resume)?;
        return Ok(());
    };
    // Seeds added one at a time until every point's N60 interval is narrow enough.
    let width = (1.0 + target) / (1.0 - target);
    let mut seeds = study::seeds(&plan.p);
    let mut plan = plan;
    let mut resume = a.resume;
    loop {
        let summary = whole_study(&a, &plan, &out, &ckpt, resume)?;
        // Later rounds reuse every case finished before.
        resume = true;
        let widths: Vec<(String, Option<f64>)> = summary
            .points
            .iter()
            .map(|p| {
                (
                    format!(
                        "η_d = {}, l = {} m{}",
                        p.eta_d,
                        p.rod_length,
                        sigma_label(p)
                    ),
                    p.get("N60").and_then(|s| s.ratio_width()),
                )
            })
            .collect();
        let widest = widths.iter().max_by(|x, y| {
            x.1.unwrap_or(f64::INFINITY)
                .total_cmp(&y.1.unwrap_or(f64::INFINITY))
        });
        let met = widths.iter().all(|w| w.1.is_some_and(|x| x <= width));
        eprintln!(
            "--target-ci {target}: N60 high/low per point on {} seed(s) (target ≤ {width:.3}):",
            seeds.len()
        );
        for (label, w) in &widths {
            eprintln!(
                "  {label}: {}",
                w.map_or("no interval".into(), |w| format!("{w:.3}"))
            );
        }
        if met {
            eprintln!("--target-ci {target}: met on {} seeds", seeds.len());
            return Ok(());
        }
        if seeds.len() >= a.max_seeds {
            eprintln!(
                "--target-ci {target}: not met at --max-seeds {} (widest: {}, {})",
                a.max_seeds,
                widest.map_or("–".into(), |w| w.0.clone()),
                widest
                    .and_then(|w| w.1)
                    .map_or("no interval".into(), |w| format!("high/low {w:.3}"))
            );
            return Ok(());
        }
        let next = seeds.iter().max().map_or(1, |s| s + 1);
        seeds.push(next);
        eprintln!(
            "--target-ci {target}: adding seed {next} (bound by {})",
            widest.map_or("–".into(), |w| w.0.clone())
        );
        plan = Plan::new(&a, Some(&seeds))?;
    }
}

/// ", σ' = 200 kPa" when the study sweeps σ'.
fn sigma_label(p: &spt_vcc::run::study::PointStats) -> String {
    if p.confinement > 0.0 {
        format!(", σ' = {} kPa", p.confinement / 1e3)
    } else {
        String::new()
    }
}

/// `study --prepare K`: the K-th specimen and its installation into the checkpoint folder.
fn prepare(
    a: &StudyArgs,
    plan: &Plan,
    k: usize,
    out: &std::path::Path,
    ckpt: std::path::PathBuf,
) -> anyhow::Result<()> {
    use spt_vcc::run::study;
    let specimens = study::specimens(&plan.p);
    let sp = *specimens.get(k).ok_or_else(|| {
        let list: Vec<String> = specimens.iter().map(study::Specimen::label).collect();
        anyhow::anyhow!(
            "--prepare {k}: the study prepares {} specimen(s) (0..{}): {}",
            specimens.len(),
            specimens.len(),
            list.join("; ")
        )
    })?;
    let at = plan
        .cases
        .iter()
        .position(|c| c.specimen() == sp)
        .unwrap_or(0);
    let mut setup = plan.presets[at].clone();
    setup.blow = None;
    setup.sweep = None;
    eprintln!(
        "{}: specimen and installation into {}",
        sp.label(),
        ckpt.display()
    );
    let opts = RunOptions {
        threads: a.threads.threads,
        checkpoint_dir: Some(ckpt.clone()),
        ..Default::default()
    };
    let mut sinks: Vec<Box<dyn EventSink>> = vec![Box::new(StderrProgress::new(false))];
    let s = runner::run(&setup, &opts, &mut sinks, None)?;
    if let Some(f) = &s.run.failure {
        bail!("{}: numerical failure: {f}", sp.label());
    }
    let source = format!(
        "prepare/{}-seed{}",
        &setup.specimen_hash()[..16],
        setup.seed
    );
    if let Err(e) = spt_vcc::run::study::plan::add_to_history(&ckpt, &setup, &s, &source) {
        eprintln!(
            "could not add to the timing history in {}: {e}",
            ckpt.display()
        );
    }
    // What the preparation cost, for the study's timing table at --collect.
    let file = study::specimen_file(out, k);
    if let Some(dir) = file.parent() {
        std::fs::create_dir_all(dir)?;
    }
    spt_vcc::protocol::summary::write_json(&file, &s)?;
    Ok(())
}

/// The whole study (the cases not finished yet, with `resume`), then the collection from
/// what finished. Failed cases are named at the end, after the collection, and make it an
/// error.
fn whole_study(
    a: &StudyArgs,
    plan: &Plan,
    out: &std::path::Path,
    ckpt: &std::path::Path,
    resume: bool,
) -> anyhow::Result<spt_vcc::run::study::StudySummary> {
    use spt_vcc::run::study;
    let inv = study::inventory(out, &plan.expected)?;
    if resume && !inv.foreign.is_empty() {
        bail!(
            "--resume: {} case file(s) in {} do not belong to this study (move them away or \
             choose another --out):\n{}",
            inv.foreign.len(),
            out.join("cases").display(),
            inv.foreign_list()
        );
    }
    let selected: Vec<usize> = if resume {
        let todo: Vec<usize> = inv.missing.iter().map(|c| c.index).collect();
        eprintln!(
            "--resume: {} of {} cases done, {} to run",
            inv.done.len(),
            plan.cases.len(),
            todo.len()
        );
        if !inv.outgrown.is_empty() {
            eprintln!("{}", inv.outgrown_list());
        }
        todo
    } else {
        (0..plan.cases.len()).collect()
    };
    let start = std::time::Instant::now();
    let outcome = run_cases(a, plan, &selected, out, ckpt)?;
    if outcome.cancelled {
        let mut words: Vec<String> = std::env::args().collect();
        if !words.iter().any(|w| w == "--resume") {
            words.push("--resume".into());
        }
        bail!(
            "study cancelled: finished cases are kept in {}; resume with:\n  {}",
            out.join("cases").display(),
            shlex::try_join(words.iter().map(String::as_str)).unwrap_or_default()
        );
    }
    if selected.is_empty() {
        eprintln!("every case is finished");
    }
    let summary = collect_study(out, plan, &outcome.failed, ckpt)?;
    eprintln!("study wall time {:.0} s", start.elapsed().as_secs_f64());
    outcome.into_result()?;
    Ok(summary)
}

/// Run the `selected` cases (sequentially or on `--jobs`), each into its case file.
fn run_cases(
    a: &StudyArgs,
    plan: &Plan,
    selected: &[usize],
    out: &std::path::Path,
    ckpt: &std::path::Path,
) -> anyhow::Result<Outcome> {
    if let Some(d) = &a.record.rrd {
        std::fs::create_dir_all(d)
            .with_context(|| format!("--rrd: cannot create {}", d.display()))?;
    }
    for dir in selected
        .iter()
        .filter_map(|&k| a.record.paths(Some(plan.cases[k].index)).1)
    {
        spt_vcc::sinks::vtk::check_dir(&dir)?;
    }
    // Ctrl-C cancels the cases that are running; a second one stops at once (finished
    // case files are whole: each is written to a temporary name and renamed).
    let running: Running = Default::default();
    let handler_running = running.clone();
    let presses = std::sync::atomic::AtomicUsize::new(0);
    let _ = ctrlc::set_handler(move || {
        if presses.fetch_add(1, std::sync::atomic::Ordering::SeqCst) > 0 {
            eprintln!("\nstopped; finished cases are kept");
            std::process::exit(130);
        }
        eprintln!("\ncancelling the running cases (Ctrl-C again stops at once)");
        cancel_all(&handler_running);
    });
    let jobs = a.jobs.clamp(1, selected.len().max(1));
    let sinks = |c: &Case, p: &Preset| a.record.sinks(Some(c.index), &p.record);
    let ctx = CaseRun {
        cases: &plan.cases,
        presets: &plan.presets,
        expected: &plan.expected,
        out,
        ckpt,
        running: &running,
        threads: if jobs > 1 && a.threads.threads == 0 {
            (std::thread::available_parallelism().map_or(1, |n| n.get()) / jobs).max(1)
        } else {
            a.threads.threads
        },
        keep_going: a.keep_going,
        sinks: &sinks,
        progress: &|label: Option<String>| -> Box<dyn EventSink> {
            match label {
                None => Box::new(StderrProgress::new(false)),
                Some(l) => Box::new(StderrProgress::labelled(l)),
            }
        },
    };
    let cost = cost_plan(
        plan,
        selected,
        ckpt,
        out,
        threads_per_job(a.threads.threads, jobs),
    );
    if !selected.is_empty() {
        eprint!("{}", cost.render(jobs, None));
    }
    let eta = Eta {
        planned: cost
            .cases
            .iter()
            .map(|c| c.setup_seconds + c.seconds)
            .collect(),
        jobs,
    };
    let start = std::time::Instant::now();
    Ok(if jobs > 1 {
        jobs::run_parallel(&ctx, selected, &eta, start)?
    } else {
        jobs::run_serial(&ctx, selected, &eta, start)
    })
}

/// `study --slurm`: the scripts of the stages with work left, submitted one after another.
fn slurm_study(
    a: &StudyArgs,
    p: &Preset,
    out: &std::path::Path,
    expected: &[(spt_vcc::run::study::Case, spt_vcc::run::study::CaseKey)],
) -> anyhow::Result<()> {
    use spt_vcc::run::slurm;
    let s = &a.slurm;
    let res = s.resources();
    res.check()?;
    if !s.dry_run {
        slurm::check_sbatch()?;
    }
    let out = std::path::absolute(out)?;
    let inv = slurm_inventory(a, &out, expected)?;
    let plan = slurm_plan(a, p, &out, &inv, expected.len(), res)?;
    let scripts = plan.scripts()?;
    slurm::write(&scripts)?;
    if a.resume {
        eprintln!(
            "--resume: {} of {} cases done, {} to run",
            inv.done.len(),
            expected.len(),
            inv.missing.len()
        );
        if !inv.outgrown.is_empty() {
            eprintln!("{}", inv.outgrown_list());
        }
    }
    if s.dry_run {
        for (n, sc) in scripts.iter().enumerate() {
            let dep = if n > 0 {
                format!(
                    " --dependency=afterok:<{} job>",
                    scripts[n - 1].stage.name()
                )
            } else {
                String::new()
            };
            println!(
                "{} ({}): sbatch --parsable{dep} {}",
                sc.stage.name(),
                describe_script(&plan, sc),
                sc.path.display()
            );
        }
        println!("--dry-run: scripts written, nothing submitted");
        return Ok(());
    }
    let ids = slurm::submit(&out, &scripts)?;
    for (n, (sc, (_, id))) in scripts.iter().zip(&ids).enumerate() {
        let after = if n > 0 {
            format!(", after job {}", ids[n - 1].1)
        } else {
            String::new()
        };
        println!(
            "{}: job {id} ({}{after})",
            sc.stage.name(),
            describe_script(&plan, sc)
        );
    }
    let all: Vec<&str> = ids.iter().map(|(_, id)| id.as_str()).collect();
    println!("watch: squeue -j {}", all.join(","));
    println!(
        "states: sacct -j {} (or scontrol show job ID while Slurm keeps it)",
        all.join(",")
    );
    Ok(())
}

/// What a Slurm submission finds in `out`: without --resume nothing may be done; with it,
/// done cases are skipped, and a case file of another preset or a job of the earlier
/// submission still queued stops everything.
fn slurm_inventory(
    a: &StudyArgs,
    out: &std::path::Path,
    expected: &[(spt_vcc::run::study::Case, spt_vcc::run::study::CaseKey)],
) -> anyhow::Result<spt_vcc::run::study::Inventory> {
    use spt_vcc::run::{slurm, study};
    let inv = study::inventory(out, expected)?;
    if !inv.foreign.is_empty() {
        bail!(
            "{} case file(s) in {} do not belong to this study (move them away or choose \
             another --out):\n{}",
            inv.foreign.len(),
            out.join("cases").display(),
            inv.foreign_list()
        );
    }
    if !a.resume && !inv.done.is_empty() {
        bail!(
            "{} already holds {} of the study's {} cases: --resume submits only the missing \
             ones (or choose another --out)",
            out.join("cases").display(),
            inv.done.len(),
            expected.len()
        );
    }
    if a.resume && !a.slurm.dry_run {
        let left = slurm::still_queued(out)?;
        anyhow::ensure!(
            left.is_empty(),
            "--resume: job(s) {} of the earlier submission are still in the queue; wait for \
             them or `scancel {}` first",
            left.join(", "),
            left.join(" ")
        );
    }
    Ok(inv)
}

/// The submission's tasks: the specimens and cases still missing, and the command lines
/// that run them (absolute paths, the same seeds and `--set`s).
fn slurm_plan(
    a: &StudyArgs,
    p: &Preset,
    out: &std::path::Path,
    inv: &spt_vcc::run::study::Inventory,
    total_cases: usize,
    res: spt_vcc::run::slurm::Resources,
) -> anyhow::Result<spt_vcc::run::slurm::Plan> {
    use spt_vcc::run::{slurm, study};
    let abs = |p: &std::path::Path| -> anyhow::Result<String> {
        slurm::path_word(&std::path::absolute(p)?)
    };
    let ckpt = a.checkpoints.dir_or(|| out.join("checkpoints"));
    let specimens = study::specimens(p);
    let cases: Vec<usize> = inv.missing.iter().map(|c| c.index).collect();
    let mut specimen_tasks: Vec<usize> = inv
        .missing
        .iter()
        .filter_map(|c| specimens.iter().position(|&x| x == c.specimen()))
        .collect();
    specimen_tasks.sort_unstable();
    specimen_tasks.dedup();
    let specimen_tasks: Vec<(usize, String)> = specimen_tasks
        .into_iter()
        .map(|k| (k, specimens[k].label()))
        .collect();
    let exe = std::env::current_exe().context("cannot tell where this spt-vcc is")?;
    // An embedded preset's name stays a name; a file becomes an absolute path.
    let preset = if a.preset.preset.exists() {
        abs(&a.preset.preset)?
    } else {
        slurm::path_word(&a.preset.preset)?
    };
    let mut words = vec![slurm::path_word(&exe)?, "study".into(), preset];
    if let Some(list) = &a.seeds {
        let list: Vec<String> = list.iter().map(u64::to_string).collect();
        words.extend(["--seeds".into(), list.join(",")]);
    }
    for kv in &a.preset.set {
        words.extend(["--set".into(), kv.clone()]);
    }
    let mut task = vec!["--checkpoints".to_string(), abs(&ckpt)?];
    if let Some(d) = &a.record.rrd {
        task.extend(["--rrd".into(), abs(d)?]);
    }
    if let Some(d) = &a.record.vtk {
        task.extend(["--vtk".into(), abs(d)?]);
    }
    Ok(slurm::Plan {
        name: p.name.clone(),
        study: words,
        out: out.to_path_buf(),
        task,
        specimens: specimen_tasks,
        cases,
        total_cases,
        res,
    })
}

/// One line on what a stage's script runs.
fn describe_script(plan: &spt_vcc::run::slurm::Plan, sc: &spt_vcc::run::slurm::Script) -> String {
    use spt_vcc::run::slurm::Stage;
    match sc.stage {
        Stage::Prepare => format!(
            "{} specimen(s), array {}",
            plan.specimens.len(),
            sc.array.as_deref().unwrap_or("")
        ),
        Stage::Cases => format!(
            "{} case(s), array {}",
            plan.cases.len(),
            sc.array.as_deref().unwrap_or("")
        ),
        Stage::Collect => format!("into {}", plan.out.display()),
    }
}

/// `study --collect`: every expected case must be there and from this preset, but for the
/// `failed` ones of the run that calls it; then the merged outputs. Nothing is written when
/// a case is missing or foreign.
/// The collection also adds each case's phases to the checkpoint folder's timing history
/// (once per case), so a study collected elsewhere informs the plans made here.
fn collect_study(
    dir: &std::path::Path,
    plan: &Plan,
    failed: &[(spt_vcc::run::study::Case, String)],
    ckpt: &std::path::Path,
) -> anyhow::Result<spt_vcc::run::study::StudySummary> {
    use spt_vcc::run::study;
    let inv = study::inventory(dir, &plan.expected)?;
    if !inv.foreign.is_empty() {
        bail!(
            "{} case file(s) do not belong to this study:\n{}",
            inv.foreign.len(),
            inv.foreign_list()
        );
    }
    let missing: Vec<&study::Case> = inv
        .missing
        .iter()
        .filter(|c| !failed.iter().any(|f| f.0.same_as(c)))
        .collect();
    if !missing.is_empty() {
        let list: Vec<String> = missing.iter().map(|c| format!("  {}", c.label())).collect();
        let outgrown = if inv.outgrown.is_empty() {
            String::new()
        } else {
            format!(
                "\nof them, these files ran under another blows' cap (--resume runs them again):\n{}",
                inv.outgrown_list()
            )
        };
        bail!(
            "{} of {} cases are missing in {} (nothing written):\n{}{outgrown}",
            missing.len(),
            plan.expected.len(),
            dir.join("cases").display(),
            list.join("\n")
        );
    }
    if !failed.is_empty() {
        eprintln!(
            "collecting the {} of {} cases that finished (n_seeds in cases.csv counts them)",
            inv.done.len(),
            plan.expected.len()
        );
    }
    for r in &inv.done {
        let Some((_, hash)) = plan.expected.iter().find(|(c, _)| c.same_as(&r.case)) else {
            continue;
        };
        let Some(k) = plan.cases.iter().position(|c| c.same_as(&r.case)) else {
            continue;
        };
        let source = study::plan::case_source(&hash.hash, &r.case);
        if let Err(e) = study::plan::add_to_history(ckpt, &plan.presets[k], &r.summary, &source) {
            eprintln!(
                "could not add to the timing history in {}: {e}",
                ckpt.display()
            );
        }
    }
    let (written, times, summary) =
        study::collect(dir, &plan.p.name, inv.done, plan.hammer_energy)?;
    for f in written {
        eprintln!("wrote {}", f.display());
    }
    eprint!(
        "time per phase, summed over the jobs:\n{}",
        study::timing_table(&times)
    );
    eprint!("{}", study::markdown(&summary));
    Ok(summary)
}
