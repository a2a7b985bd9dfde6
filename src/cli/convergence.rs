//! `spt-vcc convergence` (error against run time) and `spt-vcc report` (a study as Markdown).

use super::args::{CheckpointArgs, OutArgs, PresetArgs, ThreadArgs};
use clap::Args;
use std::path::PathBuf;

/// `convergence`'s arguments.
#[derive(Args)]
pub struct ConvergenceArgs {
    #[command(flatten)]
    preset: PresetArgs,
    #[command(flatten)]
    out: OutArgs,
    /// Blow Δt fractions f of the ladder; the smallest is the reference.
    #[arg(long, value_delimiter = ',', default_value = "0.025,0.05,0.1,0.2,0.4")]
    fractions: Vec<f64>,
    /// Seeds in all at the reference f, for the noise floor (at least 3).
    #[arg(long, default_value_t = 3)]
    seeds: usize,
    /// Run the preset's whole blow sequence (`blow.count`) at every rung and compare the
    /// counted set, the counted blows' means and the sequence's N; without it, the first
    /// blow alone.
    #[arg(long)]
    sequence: bool,
    /// Runs per rung at the preset's seed: f, then f·(1 ± 0.001), f·(1 ± 0.002), …; a rung
    /// is judged by their mean, and their scatter is the trajectory's at that Δt.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u16).range(1..))]
    draws: u16,
    #[command(flatten)]
    threads: ThreadArgs,
    #[command(flatten)]
    checkpoints: CheckpointArgs,
}

/// `report`'s arguments.
#[derive(Args)]
pub struct ReportArgs {
    /// A study's output folder.
    dir: PathBuf,
    /// Add a table of every case's first blow: how it reached its set and where its
    /// energy went.
    #[arg(long)]
    cases: bool,
}

pub fn report(a: ReportArgs) -> anyhow::Result<()> {
    let s = spt_vcc::run::study::StudySummary::read(&a.dir)?;
    print!("{}", spt_vcc::run::study::markdown(&s));
    if a.cases {
        print!("{}", spt_vcc::run::study::case_table(&s));
    }
    Ok(())
}

pub fn convergence(a: ConvergenceArgs) -> anyhow::Result<()> {
    use spt_vcc::run::convergence as cv;
    let p = spt_vcc::model::embedded::load(&a.preset.preset, &a.preset.set)?;
    let out = a.out.dir(&format!("{}-convergence", p.name));
    let o = cv::Options {
        fractions: a.fractions,
        seeds: a.seeds,
        threads: a.threads.threads,
        checkpoint_dir: a.checkpoints.dir(),
        sequence: a.sequence,
        draws: a.draws.into(),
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
    if r.trend.iter().all(Option::is_some) {
        match r.trend_recommended {
            Some(f) => println!(
                "largest f whose bias the trend with f bounds under the seed noise floor: {f}"
            ),
            None => {
                println!("the trend with f bounds no coarser f's bias under the seed noise floor")
            }
        }
    }
    Ok(())
}
