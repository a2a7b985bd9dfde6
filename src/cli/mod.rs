//! The command line: one file per command, shared argument groups in [`args`].

mod args;
mod bench;
mod convergence;
mod run;
mod shell;
mod study;
mod tui;

use clap::{Parser, Subcommand};

/// The version and the commit that built it (`build.rs`; "unknown" outside a git checkout).
const VERSION: &str = concat!(
    env!("CARGO_PKG_VERSION"),
    " (commit ",
    env!("SPT_VCC_COMMIT"),
    ")"
);

#[derive(Parser)]
#[command(
    name = "spt-vcc",
    version = VERSION,
    about = "SPT in a DEM virtual calibration chamber"
)]
pub struct Cli {
    #[command(subcommand)]
    command: Option<Cmd>,
}

#[derive(Subcommand)]
enum Cmd {
    /// The interactive terminal UI (also what a bare `spt-vcc` opens).
    Tui(tui::TuiArgs),
    /// Run a preset non-interactively; progress on stderr, results in DIR/summary.json.
    Run(run::RunArgs),
    /// Run a preset's [sweep] over its seeds: each seed has its own specimen and installation,
    /// each sweep point runs on every seed; results.csv, cases.csv (mean and 95 % interval
    /// over the seeds), summary.json and the paper's plots in DIR.
    Study(study::StudyArgs),
    /// Print a collected study's results as Markdown: each sweep point's mean ± 95 %
    /// interval over the seeds (from DIR/summary.json, written by `study`).
    Report(convergence::ReportArgs),
    /// Error against run time: the preset's blow at a ladder of Δt fractions (from the
    /// shared installed checkpoint) and the finest repeated over seeds for the noise floor;
    /// DIR/convergence.csv and DIR/convergence.svg.
    Convergence(convergence::ConvergenceArgs),
    /// Time S steps of a settled packing; the last line is `particle_steps_per_second: X`.
    Bench(bench::BenchArgs),
    /// Print a shell completion script (bash, zsh, fish, elvish, powershell) on stdout.
    Completions(shell::CompletionsArgs),
    /// Print the manual page (roff) on stdout, or write a page per command with --out DIR.
    Man(shell::ManArgs),
}

/// Parses the command line and runs the command.
pub fn main() -> anyhow::Result<()> {
    match Cli::parse().command {
        None => tui::tui(tui::TuiArgs {
            preset: None,
            presets_dir: None,
            threads: Default::default(),
        }),
        Some(Cmd::Tui(a)) => tui::tui(a),
        Some(Cmd::Run(a)) => run::run(a),
        Some(Cmd::Study(a)) => study::study(a),
        Some(Cmd::Report(a)) => convergence::report(a),
        Some(Cmd::Convergence(a)) => convergence::convergence(a),
        Some(Cmd::Bench(a)) => bench::bench(a),
        Some(Cmd::Completions(a)) => shell::completions(a),
        Some(Cmd::Man(a)) => shell::man(a),
    }
}
