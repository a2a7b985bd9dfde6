//! `spt-vcc`: command line. `run` is the non-interactive preset mode; `bench` times steps.

use anyhow::{bail, Context};
use clap::{Parser, Subcommand};
use spt_vcc::model::preset::Preset;
use spt_vcc::protocol::events::{Command as SimCommand, EventSink};
use spt_vcc::run::runner::{self, RunOptions};
use spt_vcc::sinks::output::{ResultsWriter, StderrProgress};
use std::path::PathBuf;
use std::sync::mpsc;

#[global_allocator]
static ALLOCATOR: spt_vcc::alloc::HugePageAlloc = spt_vcc::alloc::HugePageAlloc;

#[derive(Parser)]
#[command(
    name = "spt-vcc",
    version,
    about = "SPT in a DEM virtual calibration chamber"
)]
struct Cli {
    #[command(subcommand)]
    command: Option<Cmd>,
}

#[derive(Subcommand)]
enum Cmd {
    /// The interactive terminal UI (also what a bare `spt-vcc` opens).
    Tui {
        /// Preset to open in the parameter editor (a path or a name in the presets folder).
        preset: Option<PathBuf>,
        /// Folder of presets for the picker.
        #[arg(long, default_value = "presets")]
        presets_dir: PathBuf,
        /// Worker threads (default: all cores; they run at nice 10 so the UI keeps drawing).
        #[arg(long, default_value_t = 0)]
        threads: usize,
    },
    /// Run a preset non-interactively; progress on stderr, results in DIR/summary.json.
    Run {
        /// Preset file (TOML).
        preset: PathBuf,
        /// Override a preset field by its dotted name, e.g. --set blow.eta_d=0.9.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// Output folder (default: results/<preset-name>/).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Worker threads (default: all cores).
        #[arg(long, default_value_t = 0)]
        threads: usize,
        /// Seed (overrides the preset's).
        #[arg(long)]
        seed: Option<u64>,
        /// Checkpoint folder (default: results/checkpoints).
        #[arg(long)]
        checkpoints: Option<PathBuf>,
        /// Do not read or write checkpoints.
        #[arg(long)]
        no_checkpoints: bool,
        /// Only progress lines of phases and results, no periodic progress.
        #[arg(long)]
        quiet: bool,
        /// Save a rerun recording to this .rrd file.
        #[arg(long)]
        rrd: Option<PathBuf>,
        /// Stream to a running rerun viewer (default address if none given).
        #[arg(long, num_args = 0..=1, default_missing_value = "")]
        connect: Option<String>,
        /// Write ParaView files (run.pvd and .vtu frames) into this new or empty folder.
        #[arg(long, value_name = "DIR")]
        vtk: Option<PathBuf>,
        /// Print the parts of the scene that would run and those left out; run nothing.
        #[arg(long)]
        explain: bool,
        /// After seating, hold every wall and the rod on a copy of the state for this much
        /// sim time (default 0.02 s) at the blow's damping and report the wall stresses'
        /// largest change (summary.json: seating.equilibrium).
        #[arg(long, value_name = "SECONDS", num_args = 0..=1, default_missing_value = "0.02")]
        check_equilibrium: Option<f64>,
    },
    /// Run a preset's [sweep] over its seeds: each seed has its own specimen and installation,
    /// each sweep point runs on every seed; results.csv, cases.csv (mean and 95 % interval
    /// over the seeds), summary.json and the paper's plots in DIR.
    Study {
        /// Preset file with a [sweep] section.
        preset: PathBuf,
        /// Seeds, e.g. --seeds 1,2,3 (overrides the preset's [sweep] seeds).
        #[arg(long, value_delimiter = ',')]
        seeds: Option<Vec<u64>>,
        /// Override a preset field, e.g. --set numerics.dt_fraction=0.1.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// Output folder (default: results/<preset-name>/).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Worker threads (default: all cores).
        #[arg(long, default_value_t = 0)]
        threads: usize,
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
        #[arg(long, value_name = "DIR")]
        collect: Option<PathBuf>,
        /// Checkpoint folder (default: results/checkpoints).
        #[arg(long)]
        checkpoints: Option<PathBuf>,
        /// Save a rerun recording of each case to DIR/case-K.rrd.
        #[arg(long)]
        rrd: bool,
        /// Stream every case to a running rerun viewer (default address if none given).
        #[arg(long, num_args = 0..=1, default_missing_value = "")]
        connect: Option<String>,
        /// Write ParaView files of each case into DIR/case-K/ (new or empty folders).
        #[arg(long, value_name = "DIR", conflicts_with = "collect")]
        vtk: Option<PathBuf>,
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
    },
    /// Print a collected study's results as Markdown: each sweep point's mean ± 95 %
    /// interval over the seeds (from DIR/summary.json, written by `study`).
    Report {
        /// A study's output folder.
        dir: PathBuf,
        /// Add a table of every case's first blow: how it reached its set and where its
        /// energy went.
        #[arg(long)]
        cases: bool,
    },
    /// Error against run time: the preset's blow at a ladder of Δt fractions (from the
    /// shared installed checkpoint) and the finest repeated over seeds for the noise floor;
    /// DIR/convergence.csv and DIR/convergence.svg.
    Convergence {
        /// Preset file with a blow.
        preset: PathBuf,
        /// Override a preset field, e.g. --set blow.eta_d=0.9.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// Output folder (default: results/<preset-name>-convergence/).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Blow Δt fractions f of the ladder; the smallest is the reference.
        #[arg(long, value_delimiter = ',', default_value = "0.025,0.05,0.1,0.2,0.4")]
        fractions: Vec<f64>,
        /// Seeds in all at the reference f, for the noise floor (at least 3).
        #[arg(long, default_value_t = 3)]
        seeds: usize,
        /// Worker threads (default: all cores).
        #[arg(long, default_value_t = 0)]
        threads: usize,
        /// Checkpoint folder (default: results/checkpoints).
        #[arg(long)]
        checkpoints: Option<PathBuf>,
    },
    /// Time S steps of a settled packing; the last line is `particle_steps_per_second: X`.
    Bench {
        /// Prepare a specimen of about N particles (cached in results/checkpoints).
        #[arg(long, conflicts_with = "packing")]
        particles: Option<usize>,
        /// Read a settled packing from an `x y z r` text file (peer-bench scene).
        #[arg(long)]
        packing: Option<PathBuf>,
        /// Square box side for the packing (default: cylinder of --diameter).
        #[arg(long = "box")]
        box_side: Option<f64>,
        /// Cylinder diameter for the packing, m.
        #[arg(long, default_value_t = 0.76)]
        diameter: f64,
        /// Timed steps.
        #[arg(long, default_value_t = 2000)]
        steps: u64,
        /// Untimed relaxation steps before timing.
        #[arg(long, default_value_t = 1000)]
        relax: u64,
        /// Worker threads (default: all cores).
        #[arg(long, default_value_t = 0)]
        threads: usize,
        #[command(flatten)]
        layout: spt_vcc::run::bench::Layout,
    },
}

fn main() {
    if std::env::var_os("SPT_VCC_NO_HUGEPAGES").is_some() {
        spt_vcc::alloc::HUGE_PAGES.store(false, std::sync::atomic::Ordering::Relaxed);
    }
    let result = real_main();
    spt_vcc::sim::phase_timers::report();
    if let Err(e) = result {
        eprintln!("error: {e:#}");
        std::process::exit(2);
    }
}

fn real_main() -> anyhow::Result<()> {
    let cli = Cli::parse();
    match cli.command {
        None => tui(None, PathBuf::from("presets"), 0),
        Some(Cmd::Tui {
            preset,
            presets_dir,
            threads,
        }) => tui(preset, presets_dir, threads),
        Some(Cmd::Run {
            preset,
            mut set,
            out,
            threads,
            seed,
            checkpoints,
            no_checkpoints,
            quiet,
            rrd,
            connect,
            vtk,
            explain,
            check_equilibrium,
        }) => {
            if let Some(s) = seed {
                set.push(format!("seed={s}"));
            }
            // Validate everything before any work or any file is written.
            let p = spt_vcc::model::embedded::load(&preset, &set)?;
            if explain {
                let ckpt = (!no_checkpoints).then(|| {
                    checkpoints
                        .clone()
                        .unwrap_or_else(|| PathBuf::from(spt_vcc::run::checkpoint::DEFAULT_DIR))
                });
                let sinks = spt_vcc::run::explain::Sinks {
                    rrd: rrd.is_some(),
                    connect: connect.is_some(),
                    vtk: vtk.is_some(),
                };
                return explain_run(&p, sinks, ckpt);
            }
            if let Some(dir) = &vtk {
                spt_vcc::sinks::vtk::check_dir(dir)?;
            }
            let out = out.unwrap_or_else(|| PathBuf::from("results").join(&p.name));
            let ckpt = (!no_checkpoints).then(|| {
                checkpoints.unwrap_or_else(|| PathBuf::from(spt_vcc::run::checkpoint::DEFAULT_DIR))
            });
            let writer = ResultsWriter::new(&out, &p.name)
                .with_context(|| format!("cannot create {}", out.display()))?;
            let mut sinks: Vec<Box<dyn EventSink>> =
                vec![Box::new(StderrProgress::new(quiet)), Box::new(writer)];
            // Recording sinks exist only when asked for: no sink, no rerun cost.
            if let Some(path) = &rrd {
                sinks.push(Box::new(spt_vcc::sinks::record::RerunSink::save(
                    path, &p.record,
                )?));
            }
            if let Some(addr) = &connect {
                let addr = (!addr.is_empty()).then_some(addr.as_str());
                sinks.push(Box::new(spt_vcc::sinks::record::RerunSink::connect(
                    addr, &p.record,
                )?));
            }
            if let Some(dir) = &vtk {
                sinks.push(Box::new(spt_vcc::sinks::vtk::VtkSink::create(
                    dir, &p.record,
                )?));
            }
            let (tx, rx) = mpsc::channel();
            // Ctrl-C cancels cleanly: the run ends its phase, writes its summary and returns.
            let _ = ctrlc::set_handler(move || {
                let _ = tx.send(SimCommand::Cancel);
            });
            let opts = RunOptions {
                threads,
                checkpoint_dir: ckpt,
                equilibrium_check: check_equilibrium,
                ..Default::default()
            };
            let summary = runner::run(&p, &opts, &mut sinks, Some(rx))?;
            // Dropping the sinks flushes and closes any recording.
            drop(sinks);
            eprintln!("summary written to {}", out.join("summary.json").display());
            if let Some(f) = &summary.run.failure {
                bail!("run stopped by a numerical failure: {f}");
            }
            Ok(())
        }
        Some(Cmd::Study {
            preset,
            seeds,
            set,
            out,
            threads,
            case,
            prepare,
            collect,
            checkpoints,
            rrd,
            connect,
            vtk,
            slurm,
            partition,
            time,
            cpus_per_task,
            max_parallel,
            sbatch,
            dry_run,
            resume,
        }) => study(StudyArgs {
            preset,
            seeds,
            set,
            out,
            threads,
            case,
            prepare,
            collect,
            checkpoints,
            rrd,
            connect,
            vtk,
            slurm: slurm.then_some(SlurmArgs {
                res: spt_vcc::run::slurm::Resources {
                    partition,
                    time,
                    cpus_per_task,
                    max_parallel,
                    extra: sbatch,
                },
                dry_run,
                resume,
            }),
        }),
        Some(Cmd::Report { dir, cases }) => {
            let path = dir.join("summary.json");
            let text = std::fs::read_to_string(&path)
                .with_context(|| format!("cannot read {}", path.display()))?;
            let s: spt_vcc::run::study::StudySummary = serde_json::from_str(&text)
                .with_context(|| format!("{} is not a study summary", path.display()))?;
            print!("{}", spt_vcc::run::study::markdown(&s));
            if cases {
                print!("{}", spt_vcc::run::study::case_table(&s));
            }
            Ok(())
        }
        Some(Cmd::Convergence {
            preset,
            set,
            out,
            fractions,
            seeds,
            threads,
            checkpoints,
        }) => convergence(preset, set, out, fractions, seeds, threads, checkpoints),
        Some(Cmd::Bench {
            particles,
            packing,
            box_side,
            diameter,
            steps,
            relax,
            threads,
            layout,
        }) => bench(
            particles, packing, box_side, diameter, steps, relax, threads, layout,
        ),
    }
}

/// `study`'s arguments.
struct StudyArgs {
    preset: PathBuf,
    seeds: Option<Vec<u64>>,
    set: Vec<String>,
    out: Option<PathBuf>,
    threads: usize,
    case: Option<usize>,
    prepare: Option<usize>,
    collect: Option<PathBuf>,
    checkpoints: Option<PathBuf>,
    rrd: bool,
    connect: Option<String>,
    vtk: Option<PathBuf>,
    slurm: Option<SlurmArgs>,
}

/// `study --slurm`'s own arguments.
struct SlurmArgs {
    res: spt_vcc::run::slurm::Resources,
    dry_run: bool,
    resume: bool,
}

fn study(a: StudyArgs) -> anyhow::Result<()> {
    use spt_vcc::run::study;
    let mut set = a.set.clone();
    if let Some(seeds) = &a.seeds {
        anyhow::ensure!(!seeds.is_empty(), "--seeds: give at least one seed");
        let list: Vec<String> = seeds.iter().map(u64::to_string).collect();
        set.push(format!("sweep.seeds=[{}]", list.join(",")));
    }
    let p = spt_vcc::model::embedded::load(&a.preset, &set)?;
    anyhow::ensure!(
        p.blow.is_some(),
        "{}: a study needs [blow], [rod] and [hammer]",
        a.preset.display()
    );
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("results").join(&p.name));
    let hammer = p.hammer.clone().unwrap_or_default();
    let hammer_energy = hammer.mass * p.gravity.acceleration * hammer.drop;
    // Validate every case before any work.
    let cases = study::cases(&p);
    let presets: Vec<Preset> = cases
        .iter()
        .map(|c| {
            let mut o = set.clone();
            o.extend(c.overrides());
            spt_vcc::model::embedded::load(&a.preset, &o)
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
    if let Some(s) = &a.slurm {
        return slurm_study(&a, s, &p, &out, &expected);
    }
    let ckpt = a
        .checkpoints
        .clone()
        .unwrap_or_else(|| PathBuf::from(spt_vcc::run::checkpoint::DEFAULT_DIR));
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
            threads: a.threads,
            checkpoint_dir: Some(ckpt),
            ..Default::default()
        };
        let mut sinks: Vec<Box<dyn EventSink>> = vec![Box::new(StderrProgress::new(false))];
        let s = runner::run(&setup, &opts, &mut sinks, None)?;
        if let Some(f) = &s.run.failure {
            bail!("{}: numerical failure: {f}", sp.label());
        }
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
    let vtk_dir = |c: &study::Case| a.vtk.as_ref().map(|d| d.join(format!("case-{}", c.index)));
    for dir in selected.iter().filter_map(|&k| vtk_dir(&cases[k])) {
        spt_vcc::sinks::vtk::check_dir(&dir)?;
    }
    // Ctrl-C cancels the case that is running.
    let current: std::sync::Arc<std::sync::Mutex<Option<mpsc::Sender<SimCommand>>>> =
        Default::default();
    let handler_current = current.clone();
    let _ = ctrlc::set_handler(move || {
        if let Ok(guard) = handler_current.lock() {
            if let Some(tx) = guard.as_ref() {
                let _ = tx.send(SimCommand::Cancel);
            }
        }
    });
    let start = std::time::Instant::now();
    for (n, &k) in selected.iter().enumerate() {
        let (c, cp) = (&cases[k], &presets[k]);
        let elapsed = start.elapsed().as_secs_f64();
        let eta = if n > 0 {
            format!("{:.0} s", elapsed / n as f64 * (selected.len() - n) as f64)
        } else {
            "--".into()
        };
        eprintln!(
            "{} ({}/{})   study ETA {eta}",
            c.label(),
            n + 1,
            selected.len()
        );
        let mut sinks: Vec<Box<dyn EventSink>> = vec![Box::new(StderrProgress::new(false))];
        if a.rrd {
            std::fs::create_dir_all(&out)?;
            let path = out.join(format!("case-{}.rrd", c.index));
            sinks.push(Box::new(spt_vcc::sinks::record::RerunSink::save(
                path, &cp.record,
            )?));
        }
        if let Some(addr) = &a.connect {
            let addr = (!addr.is_empty()).then_some(addr.as_str());
            sinks.push(Box::new(spt_vcc::sinks::record::RerunSink::connect(
                addr, &cp.record,
            )?));
        }
        if let Some(dir) = vtk_dir(c) {
            sinks.push(Box::new(spt_vcc::sinks::vtk::VtkSink::create(
                dir, &cp.record,
            )?));
        }
        let (ctx, crx) = mpsc::channel();
        if let Ok(mut guard) = current.lock() {
            *guard = Some(ctx);
        }
        let opts = RunOptions {
            threads: a.threads,
            checkpoint_dir: Some(ckpt.clone()),
            ..Default::default()
        };
        let summary = runner::run(cp, &opts, &mut sinks, Some(crx))?;
        drop(sinks);
        if summary.run.cancelled {
            bail!("study cancelled during {}", c.label());
        }
        if let Some(f) = &summary.run.failure {
            bail!("{}: numerical failure: {f}", c.label());
        }
        study::write_case(
            &out,
            &study::CaseResult {
                case: c.clone(),
                preset_hash: expected[k].1.clone(),
                summary,
            },
        )?;
    }
    match a.case {
        None => collect_study(&out, &p.name, &expected, hammer_energy),
        Some(k) => {
            eprintln!("case written to {}", study::case_file(&out, k).display());
            Ok(())
        }
    }
}

/// `study --slurm`: the scripts of the stages with work left, submitted one after another.
fn slurm_study(
    a: &StudyArgs,
    s: &SlurmArgs,
    p: &Preset,
    out: &std::path::Path,
    expected: &[(spt_vcc::run::study::Case, String)],
) -> anyhow::Result<()> {
    use spt_vcc::run::{slurm, study};
    s.res.check()?;
    if !s.dry_run {
        slurm::check_sbatch()?;
    }
    let abs = |p: &std::path::Path| -> anyhow::Result<String> {
        slurm::path_word(&std::path::absolute(p)?)
    };
    let out = std::path::absolute(out)?;
    let ckpt = a
        .checkpoints
        .clone()
        .unwrap_or_else(|| out.join("checkpoints"));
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
    let preset = if a.preset.exists() {
        abs(&a.preset)?
    } else {
        slurm::path_word(&a.preset)?
    };
    let mut words = vec![slurm::path_word(&exe)?, "study".into(), preset];
    if let Some(list) = &a.seeds {
        let list: Vec<String> = list.iter().map(u64::to_string).collect();
        words.extend(["--seeds".into(), list.join(",")]);
    }
    for kv in &a.set {
        words.extend(["--set".into(), kv.clone()]);
    }
    let mut task = vec!["--checkpoints".to_string(), abs(&ckpt)?];
    if a.rrd {
        task.push("--rrd".into());
    }
    if let Some(d) = &a.vtk {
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
        res: s.res.clone(),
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
fn collect_study(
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
    for f in study::collect(dir, name, inv.done, hammer_energy)? {
        eprintln!("wrote {}", f.display());
    }
    Ok(())
}

/// `run --explain`: the scene's parts, without building a world or writing a file.
fn explain_run(
    p: &Preset,
    sinks: spt_vcc::run::explain::Sinks,
    ckpt: Option<PathBuf>,
) -> anyhow::Result<()> {
    use spt_vcc::run::explain;
    let e = explain::explain(p, sinks, ckpt.as_deref());
    print!("{}", explain::render(p, &e));
    Ok(())
}

fn convergence(
    preset: PathBuf,
    set: Vec<String>,
    out: Option<PathBuf>,
    fractions: Vec<f64>,
    seeds: usize,
    threads: usize,
    checkpoints: Option<PathBuf>,
) -> anyhow::Result<()> {
    use spt_vcc::run::convergence as cv;
    let p = spt_vcc::model::embedded::load(&preset, &set)?;
    let out =
        out.unwrap_or_else(|| PathBuf::from("results").join(format!("{}-convergence", p.name)));
    let o = cv::Options {
        fractions,
        seeds,
        threads,
        checkpoint_dir: checkpoints
            .unwrap_or_else(|| PathBuf::from(spt_vcc::run::checkpoint::DEFAULT_DIR)),
    };
    let r = cv::run(&p, &o, &mut |line| eprintln!("{line}"))?;
    for f in cv::write(&out, &r)? {
        eprintln!("wrote {}", f.display());
    }
    let reference = &r.rows[r.reference];
    println!(
        "reference: f = {} at seed {} (the finest of the ladder)",
        reference.fraction, reference.seed
    );
    print!("{}", cv::markdown(&r));
    match r.recommended {
        Some(f) => println!("cheapest f with every error under the seed noise floor: {f}"),
        None => println!("no f of the ladder has every error under the seed noise floor"),
    }
    Ok(())
}

fn tui(preset: Option<PathBuf>, presets_dir: PathBuf, threads: usize) -> anyhow::Result<()> {
    use spt_vcc::tui::{Recording, TuiOptions};
    use std::sync::Arc;
    // Every core: the engine runs at nice 10, so the UI thread still gets a core when it
    // draws (one engine thread on this 2-core machine halved a full-scale blow's speed).
    let threads = if threads == 0 {
        std::thread::available_parallelism().map_or(1, |n| n.get())
    } else {
        threads
    };
    let opts = TuiOptions {
        run: RunOptions {
            threads,
            checkpoint_dir: Some(PathBuf::from(spt_vcc::run::checkpoint::DEFAULT_DIR)),
            low_priority: true,
            equilibrium_check: None,
        },
        // Every run keeps its summary in results/<name>/, so quitting loses nothing finished.
        sinks: Some(Arc::new(|p: &Preset, rec: &Recording| {
            let dir = PathBuf::from("results").join(&p.name);
            let mut v: Vec<Box<dyn EventSink>> = vec![Box::new(ResultsWriter::new(&dir, &p.name)?)];
            match rec {
                Recording::Off => {}
                Recording::Save(path) => v.push(Box::new(spt_vcc::sinks::record::RerunSink::save(
                    path, &p.record,
                )?)),
                Recording::Connect(addr) => {
                    let addr = (!addr.is_empty()).then_some(addr.as_str());
                    v.push(Box::new(spt_vcc::sinks::record::RerunSink::connect(
                        addr, &p.record,
                    )?))
                }
                // One folder choice serves many runs: each gets the next run-N in it.
                Recording::Vtk(base) => v.push(Box::new(spt_vcc::sinks::vtk::VtkSink::create(
                    spt_vcc::sinks::vtk::next_run_dir(base),
                    &p.record,
                )?)),
            }
            Ok(v)
        })),
        recording: Recording::Off,
    };
    let presets_dir = spt_vcc::model::embedded::presets_dir(&presets_dir)?;
    spt_vcc::tui::run(&presets_dir, preset, opts)
}

#[allow(clippy::too_many_arguments)]
fn bench(
    particles: Option<usize>,
    packing: Option<PathBuf>,
    box_side: Option<f64>,
    diameter: f64,
    steps: u64,
    relax: u64,
    threads: usize,
    layout: spt_vcc::run::bench::Layout,
) -> anyhow::Result<()> {
    use spt_vcc::run::bench::{self, Container};
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()?;
    let threads = pool.current_num_threads();
    let (mut world, dt, what) = if let Some(file) = packing {
        let (mut pos, mut rad) = bench::read_xyzr(&file)?;
        let c = box_side.map_or(Container::Cylinder(diameter), Container::Box);
        let c = bench::lay_out(&mut pos, &mut rad, c, &layout)?;
        let w = pool.install(|| {
            let mut w = bench::peer_world(pos, rad, c);
            w.set_spatial_sort(!layout.no_sort);
            w.set_rotation_experiment(layout.rotation);
            if let Some(f) = layout.near_skin {
                w.set_near_skin(f);
            }
            w
        });
        (
            w,
            Some(1e-6),
            format!("packing {} ({c:?}, dt 1e-6 s)", file.display()),
        )
    } else {
        let n = particles.unwrap_or(5000);
        let p = bench::preset_for_particles(n);
        eprintln!("preparing (or loading) a specimen of ≈{n} particles");
        let opts = RunOptions {
            threads,
            checkpoint_dir: Some(PathBuf::from(spt_vcc::run::checkpoint::DEFAULT_DIR)),
            ..Default::default()
        };
        let mut sinks: Vec<Box<dyn EventSink>> = vec![Box::new(StderrProgress::new(false))];
        runner::run(&p, &opts, &mut sinks, None)?;
        let w = pool.install(|| -> anyhow::Result<_> {
            let (mut w, ch, _) =
                spt_vcc::model::scene::specimen_world(&p).map_err(anyhow::Error::msg)?;
            use spt_vcc::run::checkpoint::{Key, Kind};
            Key::new(
                Kind::Specimen,
                &p,
                std::path::Path::new(spt_vcc::run::checkpoint::DEFAULT_DIR),
            )
            .restore_existing(&mut w)?;
            w.set_density_scale(1.0);
            w.params.damping = p.damping.blow;
            w.law.friction = p.sand.friction;
            ch.set_servo(&mut w, Some(p.specimen.confinement));
            Ok(w)
        })?;
        let what = format!(
            "prepared specimen, servo walls at 100 kPa, dt {:.2e} s",
            w.dt
        );
        (w, None, what)
    };
    world.set_unbalanced_on_request(!layout.unbalanced);
    let t = pool.install(|| bench::time_steps(&mut world, dt, relax, steps));
    let rate = t.particle_steps_per_second();
    println!("scene: {what}");
    println!("particles: {}", t.particles);
    println!("threads: {threads}");
    println!(
        "steps: {} ({} neighbour rebuilds, {} near-list refreshes)",
        t.steps, t.rebuilds, t.near_refreshes
    );
    println!(
        "pair contacts / listed pairs: {} / {} (last step)",
        world.pair_contacts,
        world.listed_pairs()
    );
    println!("seconds: {:.3}", t.seconds);
    println!("ns_per_particle_step: {:.2}", 1e9 / rate);
    if let Some(b) = bench::peak_rss_bytes() {
        println!("peak_rss_mib: {:.0}", b as f64 / (1 << 20) as f64);
    }
    println!("particle_steps_per_second: {rate:.0}");
    Ok(())
}
