//! `spt-vcc study`: a preset's sweep over its seeds, whole, split into stages, or on Slurm.

use super::args::{CheckpointArgs, OutArgs, PresetArgs, RecordArgs, ThreadArgs};
use anyhow::{bail, Context};
use clap::Args;
use spt_vcc::model::preset::Preset;
use spt_vcc::protocol::events::{Command as SimCommand, EventSink};
use spt_vcc::run::runner::{self, RunOptions};
use spt_vcc::sinks::output::StderrProgress;
use std::sync::mpsc;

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
    #[command(flatten)]
    checkpoints: CheckpointArgs,
    #[command(flatten)]
    record: RecordArgs,
    #[command(flatten)]
    slurm: SlurmOpts,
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
    /// With --slurm: submit only the cases with no case file in DIR/cases (and the
    /// seeds they need); refuses case files made from another preset.
    #[arg(long, requires = "slurm")]
    resume: bool,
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

pub fn study(a: StudyArgs) -> anyhow::Result<()> {
    use spt_vcc::run::study;
    let mut set = a.preset.set.clone();
    if let Some(seeds) = &a.seeds {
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
    let out = a.out.dir(&p.name);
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
    let expected: Vec<(study::Case, String)> = cases
        .iter()
        .cloned()
        .zip(presets.iter().map(Preset::hash))
        .collect();
    if let Some(dir) = &a.collect {
        return collect_study(dir, &p.name, &expected, hammer_energy);
    }
    if a.slurm.slurm {
        return slurm_study(&a, &p, &out, &expected);
    }
    let ckpt = a.checkpoints.dir();
    if let Some(k) = a.prepare {
        let specimens = study::specimens(&p);
        let sp = *specimens.get(k).ok_or_else(|| {
            let list: Vec<String> = specimens.iter().map(study::Specimen::label).collect();
            anyhow::anyhow!(
                "--prepare {k}: the study prepares {} specimen(s) (0..{}): {}",
                specimens.len(),
                specimens.len(),
                list.join("; ")
            )
        })?;
        let at = cases.iter().position(|c| c.specimen() == sp).unwrap_or(0);
        let mut setup = presets[at].clone();
        setup.blow = None;
        setup.sweep = None;
        eprintln!(
            "{}: specimen and installation into {}",
            sp.label(),
            ckpt.display()
        );
        let opts = RunOptions {
            threads: a.threads.threads,
            checkpoint_dir: Some(ckpt),
            ..Default::default()
        };
        let mut sinks: Vec<Box<dyn EventSink>> = vec![Box::new(StderrProgress::new(false))];
        let s = runner::run(&setup, &opts, &mut sinks, None)?;
        if let Some(f) = &s.run.failure {
            bail!("{}: numerical failure: {f}", sp.label());
        }
        // What the preparation cost, for the study's timing table at --collect.
        let file = study::specimen_file(&out, k);
        if let Some(dir) = file.parent() {
            std::fs::create_dir_all(dir)?;
        }
        spt_vcc::protocol::summary::write_json(&file, &s)?;
        return Ok(());
    }
    let selected: Vec<usize> = match a.case {
        Some(k) => {
            anyhow::ensure!(
                k < cases.len(),
                "--case {k}: the study has cases 0..{}",
                cases.len()
            );
            vec![k]
        }
        None => (0..cases.len()).collect(),
    };
    if let Some(d) = &a.record.rrd {
        std::fs::create_dir_all(d)
            .with_context(|| format!("--rrd: cannot create {}", d.display()))?;
    }
    for dir in selected
        .iter()
        .filter_map(|&k| a.record.paths(Some(cases[k].index)).1)
    {
        spt_vcc::sinks::vtk::check_dir(&dir)?;
    }
    // Ctrl-C cancels the cases that are running.
    let running: Running = Default::default();
    let handler_running = running.clone();
    let _ = ctrlc::set_handler(move || cancel_all(&handler_running));
    let jobs = a.jobs.clamp(1, selected.len().max(1));
    let ctx = CaseRun {
        a: &a,
        cases: &cases,
        presets: &presets,
        expected: &expected,
        out: &out,
        ckpt: &ckpt,
        running: &running,
        threads: if jobs > 1 && a.threads.threads == 0 {
            (std::thread::available_parallelism().map_or(1, |n| n.get()) / jobs).max(1)
        } else {
            a.threads.threads
        },
    };
    let start = std::time::Instant::now();
    if jobs == 1 {
        for (n, &k) in selected.iter().enumerate() {
            let elapsed = start.elapsed().as_secs_f64();
            let eta = if n > 0 {
                format!("{:.0} s", eta_seconds(elapsed, n, selected.len()))
            } else {
                "--".into()
            };
            eprintln!(
                "{} ({}/{})   study ETA {eta}",
                cases[k].label(),
                n + 1,
                selected.len()
            );
            ctx.run(k, Box::new(StderrProgress::new(false)))?;
        }
    } else {
        run_parallel(&ctx, &selected, jobs, start)?;
    }
    match a.case {
        None => {
            collect_study(&out, &p.name, &expected, hammer_energy)?;
            eprintln!(
                "study wall time {:.0} s ({jobs} job{} × {} thread{})",
                start.elapsed().as_secs_f64(),
                if jobs > 1 { "s" } else { "" },
                ctx.threads_label(),
                if ctx.threads == 1 { "" } else { "s" }
            );
            Ok(())
        }
        Some(k) => {
            eprintln!("case written to {}", study::case_file(&out, k).display());
            Ok(())
        }
    }
}

/// The cancel channels of the cases running, by case index.
type Running =
    std::sync::Arc<std::sync::Mutex<std::collections::HashMap<usize, mpsc::Sender<SimCommand>>>>;

/// Ask every running case to stop.
fn cancel_all(running: &Running) {
    if let Ok(guard) = running.lock() {
        for tx in guard.values() {
            let _ = tx.send(SimCommand::Cancel);
        }
    }
}

/// Seconds left if the remaining cases take as long as the `done` ones did on average.
fn eta_seconds(elapsed: f64, done: usize, total: usize) -> f64 {
    elapsed / done as f64 * (total - done) as f64
}

/// What every case of a plain study runs with.
struct CaseRun<'a> {
    a: &'a StudyArgs,
    cases: &'a [spt_vcc::run::study::Case],
    presets: &'a [Preset],
    expected: &'a [(spt_vcc::run::study::Case, String)],
    out: &'a std::path::Path,
    ckpt: &'a std::path::Path,
    running: &'a Running,
    /// Worker threads of each case (0: all cores).
    threads: usize,
}

impl CaseRun<'_> {
    fn threads_label(&self) -> String {
        match self.threads {
            0 => std::thread::available_parallelism()
                .map_or(1, |n| n.get())
                .to_string(),
            t => t.to_string(),
        }
    }

    /// Run case `k` into its case file, reporting through `progress`.
    fn run(&self, k: usize, progress: Box<dyn EventSink>) -> anyhow::Result<()> {
        use spt_vcc::run::study;
        let (c, cp) = (&self.cases[k], &self.presets[k]);
        let mut sinks: Vec<Box<dyn EventSink>> = vec![progress];
        sinks.extend(self.a.record.sinks(Some(c.index), &cp.record)?);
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
        let summary = summary?;
        drop(sinks);
        if summary.run.cancelled {
            bail!("study cancelled during {}", c.label());
        }
        if let Some(f) = &summary.run.failure {
            bail!("{}: numerical failure: {f}", c.label());
        }
        study::write_case(
            self.out,
            &study::CaseResult {
                case: c.clone(),
                preset_hash: self.expected[k].1.clone(),
                summary,
            },
        )?;
        Ok(())
    }
}

/// `study --jobs J`: the cases on J jobs in this process, each job a case at a time. A case
/// that must make a specimen or a seated state runs before the cases that start from it
/// ([`spt_vcc::run::study::Schedule`]).
fn run_parallel(
    ctx: &CaseRun,
    selected: &[usize],
    jobs: usize,
    start: std::time::Instant,
) -> anyhow::Result<()> {
    use spt_vcc::run::study;
    let p0 = &ctx.presets[selected[0]];
    let specimens = study::specimens(p0);
    let mut groups: Vec<(usize, u64)> = Vec::new();
    let keys: Vec<(usize, usize)> = selected
        .iter()
        .map(|&k| {
            let c = &ctx.cases[k];
            let sp = specimens
                .iter()
                .position(|s| *s == c.specimen())
                .unwrap_or(0);
            // Cases share a seated state when they share the specimen and the rod.
            let seated = ctx.presets[k].blow.as_ref().is_some_and(|b| b.seating);
            let key = (
                sp,
                if seated {
                    c.rod_length.to_bits()
                } else {
                    k as u64
                },
            );
            let g = groups.iter().position(|x| *x == key).unwrap_or_else(|| {
                groups.push(key);
                groups.len() - 1
            });
            (sp, g)
        })
        .collect();
    let schedule =
        std::sync::Mutex::new((study::Schedule::new(keys), None::<anyhow::Error>, 0usize));
    let wake = std::sync::Condvar::new();
    eprintln!(
        "{} cases on {jobs} jobs of {} thread(s); each line names its case",
        selected.len(),
        ctx.threads_label()
    );
    std::thread::scope(|scope| {
        for _ in 0..jobs {
            scope.spawn(|| loop {
                let next = {
                    let Ok(mut s) = schedule.lock() else { return };
                    loop {
                        if s.1.is_some() || s.0.all_taken() {
                            break None;
                        }
                        if let Some(i) = s.0.start_next() {
                            break Some(i);
                        }
                        s = match wake.wait(s) {
                            Ok(s) => s,
                            Err(_) => return,
                        };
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
                let r = ctx.run(k, Box::new(StderrProgress::labelled(label)));
                let Ok(mut s) = schedule.lock() else { return };
                match r {
                    Ok(()) => {
                        s.0.finish(i);
                        s.2 += 1;
                        let done = s.2;
                        let elapsed = start.elapsed().as_secs_f64();
                        eprintln!(
                            "{} done in {:.0} s ({done}/{}; study {:.0} s, ETA {:.0} s)",
                            ctx.cases[k].label(),
                            t.elapsed().as_secs_f64(),
                            selected.len(),
                            elapsed,
                            eta_seconds(elapsed, done, selected.len())
                        );
                    }
                    Err(e) => {
                        s.1.get_or_insert(e);
                        // The others stop too: the study cannot be completed.
                        cancel_all(ctx.running);
                    }
                }
                drop(s);
                wake.notify_all();
            });
        }
    });
    let (_, err, _) = schedule
        .into_inner()
        .map_err(|_| anyhow::anyhow!("a study job panicked"))?;
    match err {
        Some(e) => Err(e),
        None => Ok(()),
    }
}

/// `study --slurm`: the scripts of the stages with work left, submitted one after another.
fn slurm_study(
    a: &StudyArgs,
    p: &Preset,
    out: &std::path::Path,
    expected: &[(spt_vcc::run::study::Case, String)],
) -> anyhow::Result<()> {
    use spt_vcc::run::{slurm, study};
    let s = &a.slurm;
    let res = s.resources();
    res.check()?;
    if !s.dry_run {
        slurm::check_sbatch()?;
    }
    let abs = |p: &std::path::Path| -> anyhow::Result<String> {
        slurm::path_word(&std::path::absolute(p)?)
    };
    let out = std::path::absolute(out)?;
    let ckpt = a.checkpoints.dir_or(|| out.join("checkpoints"));
    // What is done: without --resume nothing may be; with it, done cases are skipped and a
    // case file of another preset stops everything.
    let inv = study::inventory(&out, expected)?;
    if !inv.foreign.is_empty() {
        bail!(
            "{} case file(s) in {} do not belong to this study (move them away or choose \
             another --out):\n{}",
            inv.foreign.len(),
            out.join("cases").display(),
            inv.foreign_list()
        );
    }
    if !s.resume && !inv.done.is_empty() {
        bail!(
            "{} already holds {} of the study's {} cases: --resume submits only the missing \
             ones (or choose another --out)",
            out.join("cases").display(),
            inv.done.len(),
            expected.len()
        );
    }
    if s.resume && !s.dry_run {
        let left = slurm::still_queued(&out)?;
        anyhow::ensure!(
            left.is_empty(),
            "--resume: job(s) {} of the earlier submission are still in the queue; wait for \
             them or `scancel {}` first",
            left.join(", "),
            left.join(" ")
        );
    }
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
    let plan = slurm::Plan {
        name: p.name.clone(),
        study: words,
        out: out.clone(),
        task,
        specimens: specimen_tasks,
        cases,
        total_cases: expected.len(),
        res,
    };
    let scripts = plan.scripts()?;
    slurm::write(&scripts)?;
    if s.resume {
        eprintln!(
            "--resume: {} of {} cases done, {} to run",
            inv.done.len(),
            expected.len(),
            inv.missing.len()
        );
    }
    let describe = |sc: &slurm::Script| match sc.stage {
        slurm::Stage::Prepare => format!(
            "{} specimen(s), array {}",
            plan.specimens.len(),
            sc.array.as_deref().unwrap_or("")
        ),
        slurm::Stage::Cases => format!(
            "{} case(s), array {}",
            plan.cases.len(),
            sc.array.as_deref().unwrap_or("")
        ),
        slurm::Stage::Collect => format!("into {}", out.display()),
    };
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
                describe(sc),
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
        println!("{}: job {id} ({}{after})", sc.stage.name(), describe(sc));
    }
    let all: Vec<&str> = ids.iter().map(|(_, id)| id.as_str()).collect();
    println!("watch: squeue -j {}", all.join(","));
    println!(
        "states: sacct -j {} (or scontrol show job ID while Slurm keeps it)",
        all.join(",")
    );
    Ok(())
}

/// `study --collect`: every expected case must be there and from this preset; then the
/// merged outputs. Nothing is written when a case is missing or foreign.
pub fn collect_study(
    dir: &std::path::Path,
    name: &str,
    expected: &[(spt_vcc::run::study::Case, String)],
    hammer_energy: f64,
) -> anyhow::Result<()> {
    use spt_vcc::run::study;
    let inv = study::inventory(dir, expected)?;
    if !inv.foreign.is_empty() {
        bail!(
            "{} case file(s) do not belong to this study:\n{}",
            inv.foreign.len(),
            inv.foreign_list()
        );
    }
    if !inv.missing.is_empty() {
        let list: Vec<String> = inv
            .missing
            .iter()
            .map(|c| format!("  {}", c.label()))
            .collect();
        bail!(
            "{} of {} cases are missing in {} (nothing written):\n{}",
            inv.missing.len(),
            expected.len(),
            dir.join("cases").display(),
            list.join("\n")
        );
    }
    let (written, times) = study::collect(dir, name, inv.done, hammer_energy)?;
    for f in written {
        eprintln!("wrote {}", f.display());
    }
    eprint!(
        "time per phase, summed over the jobs:\n{}",
        study::timing_table(&times)
    );
    Ok(())
}
