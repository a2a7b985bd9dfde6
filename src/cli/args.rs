//! Argument groups several commands share (`#[command(flatten)]`), each with the default it
//! resolves to, so a default is written once.

use clap::Args;
use std::path::PathBuf;

/// A preset and its overrides.
#[derive(Args)]
pub struct PresetArgs {
    /// Preset: a TOML file, or the name of an embedded preset (e.g. quick).
    pub preset: PathBuf,
    /// Override a preset field by its dotted name, e.g. --set blow.eta_d=0.9 (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
}

/// Where results go.
#[derive(Args)]
pub struct OutArgs {
    /// Output folder (default: results/<preset-name>/, a convergence ladder's
    /// results/<preset-name>-convergence/).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

impl OutArgs {
    /// The folder, `results/<name>` when none was given.
    pub fn dir(&self, name: &str) -> PathBuf {
        self.out
            .clone()
            .unwrap_or_else(|| PathBuf::from("results").join(name))
    }
}

/// How many worker threads.
#[derive(Args, Default)]
pub struct ThreadArgs {
    /// Worker threads (default 0: all cores). Results are identical for any count.
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
}

/// Where checkpoints are read and written.
#[derive(Args)]
pub struct CheckpointArgs {
    /// Checkpoint folder (default: results/checkpoints).
    #[arg(long)]
    pub checkpoints: Option<PathBuf>,
}

impl CheckpointArgs {
    /// The folder, or `default` when none was given.
    pub fn dir_or(&self, default: impl FnOnce() -> PathBuf) -> PathBuf {
        self.checkpoints.clone().unwrap_or_else(default)
    }

    /// The folder, or the shared default.
    pub fn dir(&self) -> PathBuf {
        self.dir_or(|| PathBuf::from(spt_vcc::run::checkpoint::DEFAULT_DIR))
    }
}

/// The recording sinks: each is built only when asked for (no sink, no frames).
#[derive(Args)]
pub struct RecordArgs {
    /// Save rerun recordings: `run` to this .rrd file, `study` into this folder as
    /// case-K.rrd.
    #[arg(long, value_name = "PATH")]
    pub rrd: Option<PathBuf>,
    /// Stream to a running rerun viewer (default address if none given).
    #[arg(long, num_args = 0..=1, default_missing_value = "", value_name = "ADDR")]
    pub connect: Option<String>,
    /// Write ParaView files (a .pvd and .vtu frames): `run` into this new or empty folder,
    /// `study` into DIR/case-K/ for each case.
    #[arg(long, value_name = "DIR")]
    pub vtk: Option<PathBuf>,
}

impl RecordArgs {
    /// The viewer address, `None` for the default one.
    pub fn address(&self) -> Option<&str> {
        self.connect.as_deref().filter(|a| !a.is_empty())
    }

    /// Where a run writes its recording and its ParaView frames: `run` (no case) at the paths
    /// given, a study's case K at `RRD/case-K.rrd` and `VTK/case-K/`.
    pub fn paths(&self, case: Option<usize>) -> (Option<PathBuf>, Option<PathBuf>) {
        let rrd = self.rrd.as_ref().map(|p| match case {
            None => p.clone(),
            Some(k) => p.join(format!("case-{k}.rrd")),
        });
        let vtk = self.vtk.as_ref().map(|p| match case {
            None => p.clone(),
            Some(k) => p.join(format!("case-{k}")),
        });
        (rrd, vtk)
    }

    /// The sinks for one run (see [`RecordArgs::paths`]).
    pub fn sinks(
        &self,
        case: Option<usize>,
        record: &spt_vcc::model::preset::Record,
    ) -> anyhow::Result<Vec<Box<dyn spt_vcc::protocol::events::EventSink>>> {
        use spt_vcc::sinks::{record::RerunSink, vtk::VtkSink};
        let (rrd, vtk) = self.paths(case);
        let mut v: Vec<Box<dyn spt_vcc::protocol::events::EventSink>> = Vec::new();
        if let Some(path) = rrd {
            v.push(Box::new(RerunSink::save(path, record)?));
        }
        if self.connect.is_some() {
            v.push(Box::new(RerunSink::connect(self.address(), record)?));
        }
        if let Some(dir) = vtk {
            v.push(Box::new(VtkSink::create(dir, record)?));
        }
        Ok(v)
    }
}
