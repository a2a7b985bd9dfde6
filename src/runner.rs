//! Runs a preset: preparation, installation, blows; emits events to sinks.

use crate::events::{Command, EventSink};
use crate::preset::Preset;
use crate::summary::Summary;
use std::path::PathBuf;
use std::sync::mpsc::Receiver;

/// How to run (not part of the physics: results do not depend on it).
#[derive(Debug, Clone, Default)]
pub struct RunOptions {
    /// Worker threads (0: all cores).
    pub threads: usize,
    /// Where specimen/installed checkpoints live (None: no checkpoints).
    pub checkpoint_dir: Option<PathBuf>,
}

/// Run the preset to the end (or until cancelled). Every sink sees every event, and the
/// last event is always `SimEvent::Finished` with the complete summary.
pub fn run(
    preset: &Preset,
    opts: &RunOptions,
    sinks: &mut [Box<dyn EventSink>],
    commands: Option<&Receiver<Command>>,
) -> anyhow::Result<Summary> {
    let _ = (preset, opts, sinks, commands);
    anyhow::bail!("the runner is not written yet")
}
