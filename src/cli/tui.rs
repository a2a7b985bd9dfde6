//! `spt-vcc tui`: the terminal UI with its sinks (every run's results, an optional recording).

use super::args::ThreadArgs;
use clap::Args;
use spt_vcc::model::preset::Preset;
use spt_vcc::protocol::events::EventSink;
use spt_vcc::run::runner::RunOptions;
use spt_vcc::sinks::output::ResultsWriter;
use std::path::PathBuf;

/// `tui`'s arguments.
#[derive(Args)]
pub struct TuiArgs {
    /// Preset to open in the parameter editor (a path or a name in the presets folder).
    pub preset: Option<PathBuf>,
    /// Folder of presets for the picker (default: presets/ here, or that of the checkout
    /// the current folder is in, else the presets built into the binary).
    #[arg(long, value_name = "DIR")]
    pub presets_dir: Option<PathBuf>,
    /// Worker threads (default: all cores; they run at nice 10 so the UI keeps drawing).
    #[command(flatten)]
    pub threads: ThreadArgs,
}

pub fn tui(a: TuiArgs) -> anyhow::Result<()> {
    use spt_vcc::tui::{Recording, TuiOptions};
    use std::sync::Arc;
    // Every core: the engine runs at nice 10, so the UI thread still gets a core when it
    // draws (one engine thread on this 2-core machine halved a full-scale blow's speed).
    let threads = match a.threads.threads {
        0 => std::thread::available_parallelism().map_or(1, |n| n.get()),
        n => n,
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
    let presets_dir = spt_vcc::model::embedded::presets_dir(a.presets_dir.as_deref())?;
    spt_vcc::tui::run(&presets_dir, a.preset, opts)
}
