//! `spt-vcc`: command line. `run` is the non-interactive preset mode; `bench` times steps.

use anyhow::{bail, Context};
use clap::{Parser, Subcommand};
use spt_vcc::events::{Command as SimCommand, EventSink};
use spt_vcc::output::{ResultsWriter, StderrProgress};
use spt_vcc::preset::Preset;
use spt_vcc::runner::{self, RunOptions};
use std::path::PathBuf;
use std::sync::mpsc;

#[derive(Parser)]
#[command(name = "spt-vcc", version, about = "SPT in a DEM virtual calibration chamber")]
struct Cli {
    #[command(subcommand)]
    command: Option<Cmd>,
}

#[derive(Subcommand)]
enum Cmd {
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
    },
}

fn main() {
    if let Err(e) = real_main() {
        eprintln!("error: {e:#}");
        std::process::exit(2);
    }
}

fn real_main() -> anyhow::Result<()> {
    let cli = Cli::parse();
    match cli.command {
        None => bail!("no command given: try `spt-vcc run presets/quick.toml`"),
        Some(Cmd::Run {
            preset,
            mut set,
            out,
            threads,
            seed,
            checkpoints,
            no_checkpoints,
            quiet,
        }) => {
            if let Some(s) = seed {
                set.push(format!("seed={s}"));
            }
            // Validate everything before any work or any file is written.
            let p = Preset::load(&preset, &set)?;
            let out = out.unwrap_or_else(|| PathBuf::from("results").join(&p.name));
            let ckpt = (!no_checkpoints)
                .then(|| checkpoints.unwrap_or_else(|| PathBuf::from("results/checkpoints")));
            let writer = ResultsWriter::new(&out, &p.name)
                .with_context(|| format!("cannot create {}", out.display()))?;
            let mut sinks: Vec<Box<dyn EventSink>> =
                vec![Box::new(StderrProgress::new(quiet)), Box::new(writer)];
            let (tx, rx) = mpsc::channel();
            // Ctrl-C cancels cleanly: the run ends its phase, writes its summary and returns.
            let _ = ctrlc::set_handler(move || {
                let _ = tx.send(SimCommand::Cancel);
            });
            let opts = RunOptions {
                threads,
                checkpoint_dir: ckpt,
            };
            let summary = runner::run(&p, &opts, &mut sinks, Some(rx))?;
            eprintln!("summary written to {}", out.join("summary.json").display());
            if let Some(f) = &summary.run.failure {
                bail!("run stopped by a numerical failure: {f}");
            }
            Ok(())
        }
    }
}
