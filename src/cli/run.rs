//! `spt-vcc run`: one preset, non-interactively; `--explain` shows the scene instead.

use super::args::{CheckpointArgs, OutArgs, PresetArgs, RecordArgs, ThreadArgs};
use anyhow::{bail, Context};
use clap::Args;
use spt_vcc::model::estimate::{self, MachineMemory};
use spt_vcc::protocol::events::{Command as SimCommand, EventSink};
use spt_vcc::run::output_check::{self, Planned};
use spt_vcc::run::runner::{self, RunOptions};
use spt_vcc::sinks::output::{ResultsWriter, StderrProgress};
use std::sync::mpsc;

/// `run`'s arguments.
#[derive(Args)]
pub struct RunArgs {
    #[command(flatten)]
    preset: PresetArgs,
    #[command(flatten)]
    out: OutArgs,
    #[command(flatten)]
    threads: ThreadArgs,
    /// Seed (overrides the preset's).
    #[arg(long)]
    seed: Option<u64>,
    #[command(flatten)]
    checkpoints: CheckpointArgs,
    /// Do not read or write checkpoints.
    #[arg(long, conflicts_with = "checkpoints")]
    no_checkpoints: bool,
    /// Only progress lines of phases and results, no periodic progress.
    #[arg(long)]
    quiet: bool,
    #[command(flatten)]
    record: RecordArgs,
    /// Print the parts of the scene that would run and those left out; run nothing.
    #[arg(long)]
    explain: bool,
    /// After seating, hold every wall and the rod on a copy of the state for this much
    /// sim time (default 0.02 s) at the blow's damping and report the wall stresses'
    /// largest change (summary.json: seating.equilibrium).
    #[arg(long, value_name = "SECONDS", num_args = 0..=1, default_missing_value = "0.02")]
    check_equilibrium: Option<f64>,
    /// Run even if the estimated memory exceeds the machine's.
    #[arg(long)]
    force: bool,
}

pub fn run(a: RunArgs) -> anyhow::Result<()> {
    let mut set = a.preset.set.clone();
    if let Some(s) = a.seed {
        set.push(format!("seed={s}"));
    }
    // Validate everything before any work or any file is written.
    let p = spt_vcc::model::embedded::load(&a.preset.preset, &set)?;
    let ckpt = (!a.no_checkpoints).then(|| a.checkpoints.dir());
    if a.explain {
        use spt_vcc::run::explain;
        let sinks = explain::Sinks {
            rrd: a.record.rrd.is_some(),
            connect: a.record.connect.is_some(),
            vtk: a.record.vtk.is_some(),
        };
        let e = explain::explain(&p, sinks, ckpt.as_deref());
        print!("{}", explain::render(&p, &e));
        return Ok(());
    }
    // The run's size, memory and output folders, before anything is allocated or written.
    let est = estimate::estimate(&p);
    if !a.force {
        estimate::check_memory(&est, MachineMemory::read())?;
    }
    let out = a.out.dir(&p.name);
    let (results, checkpoints) = estimate::planned_bytes(&p, &est);
    let mut planned = vec![Planned {
        dir: out.clone(),
        bytes: results,
        what: "results",
        create_parents: a.out.out.is_none(),
    }];
    if let Some(dir) = &ckpt {
        planned.push(Planned {
            dir: dir.clone(),
            bytes: checkpoints,
            what: "checkpoints",
            create_parents: a.checkpoints.checkpoints.is_none(),
        });
    }
    output_check::check(&planned)?;
    if let Some(dir) = &a.record.vtk {
        spt_vcc::sinks::vtk::check_dir(dir)?;
    }
    let writer = ResultsWriter::new(&out, &p.name)
        .with_context(|| format!("cannot create {}", out.display()))?;
    let write_failure = writer.failure();
    let mut sinks: Vec<Box<dyn EventSink>> =
        vec![Box::new(StderrProgress::new(a.quiet)), Box::new(writer)];
    sinks.extend(a.record.sinks(None, &p.record)?);
    let (tx, rx) = mpsc::channel();
    // Ctrl-C cancels cleanly: the run ends its phase, writes its summary and returns.
    let _ = ctrlc::set_handler(move || {
        let _ = tx.send(SimCommand::Cancel);
    });
    let ckpt_used = ckpt.is_some();
    let opts = RunOptions {
        threads: a.threads.threads,
        checkpoint_dir: ckpt,
        equilibrium_check: a.check_equilibrium,
        ..Default::default()
    };
    let summary = runner::run(&p, &opts, &mut sinks, Some(rx))?;
    // Dropping the sinks flushes and closes any recording.
    drop(sinks);
    if let Some(f) = write_failure.get() {
        bail!(
            "the run's results are incomplete: {f}; run it again once there is room{}",
            if ckpt_used {
                " (the checkpoints it saved are reused)"
            } else {
                ""
            }
        );
    }
    eprintln!("summary written to {}", out.join("summary.json").display());
    let quote = |p: &std::path::Path| {
        let text = p.to_string_lossy().into_owned();
        shlex::try_quote(&text).map_or(text.clone(), |q| q.into_owned())
    };
    if let Some(rrd) = &a.record.rrd {
        eprintln!(
            "recording {}: open it with `rerun {}`",
            rrd.display(),
            quote(rrd)
        );
    }
    if let Some(dir) = &a.record.vtk {
        let pvd = dir.join(spt_vcc::sinks::vtk::COLLECTION);
        eprintln!(
            "ParaView frames in {}: open them with `paraview {}`",
            dir.display(),
            quote(&pvd)
        );
    }
    if let Some(f) = &summary.run.failure {
        bail!("run stopped by a numerical failure: {f}");
    }
    Ok(())
}
