//! The interactive terminal UI: pick a preset, edit its main parameters, run it and watch
//! the blow live (charts, chamber slice, blow table, log).
//!
//! Threads: the UI thread owns the [`App`] and draws; an input thread polls crossterm and
//! sends [`Event::Input`]/[`Event::Tick`]; each run has an engine thread (the runner, fed
//! [`Command`](crate::protocol::events::Command)s) whose `SimEvent`s arrive as [`Event::Sim`] on the
//! same channel. The UI never waits on the engine.
//!
//! `tui::run(presets_dir, initial, opts)` opens it; `examples/tui_fake.rs` runs it with a
//! scripted engine. Set `SPT_VCC_UI_STATS=path` to write frame-interval statistics on exit.
//!
//! Wiring from `main.rs` (the recorder stays outside this module):
//! ```ignore
//! let opts = TuiOptions {
//!     run: RunOptions { threads, checkpoint_dir: Some("checkpoints".into()) },
//!     sinks: Some(Arc::new(|preset, recording| match recording {
//!         Recording::Off => Ok(vec![]),
//!         Recording::Save(path) => Ok(vec![record::save_sink(preset, path)?]),
//!         Recording::Connect(addr) => Ok(vec![record::connect_sink(preset, addr)?]),
//!         Recording::Vtk(dir) => Ok(vec![vtk::sink(preset, &vtk::next_run_dir(dir))?]),
//!     })),
//!     recording: Recording::Off,
//! };
//! spt_vcc::tui::run(Path::new("presets"), preset_arg, opts)?;
//! ```

pub mod app;
pub mod engine;
pub mod event;
#[cfg(any(test, feature = "testing"))]
pub mod fake;
pub mod params;
pub mod stats;
pub mod views;

pub use app::App;
pub use engine::{Engine, FnEngine, Recording, RunRequest, RunnerEngine, SinkFactory};
pub use event::Event;
#[cfg(any(test, feature = "testing"))]
pub use fake::FakeEngine;

use crate::run::runner::RunOptions;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{self, Receiver, RecvTimeoutError};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Shortest time between two draws caused by engine events (caps redraws at ~30/s).
const MIN_FRAME: Duration = Duration::from_millis(33);
/// Longest time between two draws even when nothing happens.
const MAX_FRAME: Duration = Duration::from_millis(50);
/// Event-handling budget before a draw is forced (a burst of samples cannot starve drawing).
const EVENT_BUDGET: Duration = Duration::from_millis(20);

/// How the TUI runs the engine.
#[derive(Clone, Default)]
pub struct TuiOptions {
    /// Threads and checkpoint folder passed to `runner::run`.
    pub run: RunOptions,
    /// Extra sinks per run, built from the preset and the recording choice (the main binary
    /// plugs the rerun recorder in here; the TUI itself has no rerun code).
    pub sinks: Option<SinkFactory>,
    /// Initial recording choice in the editor.
    pub recording: Recording,
}

impl std::fmt::Debug for TuiOptions {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TuiOptions")
            .field("run", &self.run)
            .field("sinks", &self.sinks.as_ref().map(|_| "<factory>"))
            .field("recording", &self.recording)
            .finish()
    }
}

impl TuiOptions {
    /// Options with `threads` worker threads and nothing else set.
    pub fn with_threads(threads: usize) -> Self {
        TuiOptions {
            run: RunOptions {
                threads,
                ..RunOptions::default()
            },
            ..TuiOptions::default()
        }
    }
}

/// Open the TUI on the presets in `presets_dir` (and `initial`, a path or a preset name),
/// running the real engine. Returns when the user quits; the terminal is restored.
pub fn run(presets_dir: &Path, initial: Option<PathBuf>, opts: TuiOptions) -> anyhow::Result<()> {
    let engine = RunnerEngine {
        options: opts.run.clone(),
        sinks: opts.sinks.clone(),
    };
    run_with_engine(presets_dir, initial, opts, Box::new(engine))
}

/// As [`run`], with any engine (the fake one in `examples/tui_fake.rs`).
pub fn run_with_engine(
    presets_dir: &Path,
    initial: Option<PathBuf>,
    opts: TuiOptions,
    engine: Box<dyn Engine>,
) -> anyhow::Result<()> {
    let (tx, rx) = mpsc::channel();
    let mut app = App::new(presets_dir, initial, engine, tx.clone());
    app.recording = opts.recording.clone();

    // In raw mode Ctrl-C is a key; this catches SIGTERM/SIGHUP (and SIGINT from `kill`).
    let sig_tx = tx.clone();
    if let Err(e) = ctrlc::set_handler(move || {
        let _ = sig_tx.send(Event::Terminate);
    }) {
        app.push_log(app::Level::Warn, format!("no signal handler: {e}"));
    }

    let original_hook: Arc<dyn Fn(&std::panic::PanicHookInfo<'_>) + Send + Sync> =
        Arc::from(std::panic::take_hook());
    let chained = original_hook.clone();
    // Engine threads report panics through `RunEnded`; printing them would garble the screen.
    std::panic::set_hook(Box::new(move |info| {
        if std::thread::current().name() == Some(engine::ENGINE_THREAD) {
            return;
        }
        chained(info);
    }));
    // `init` adds its own hook on top of ours that restores the terminal first.
    let mut terminal = ratatui::try_init()?;
    let stop = Arc::new(AtomicBool::new(false));
    let input = event::spawn_input_thread(tx, stop.clone());
    let result = match &input {
        Ok(_) => main_loop(&mut terminal, &mut app, &rx),
        Err(e) => Err(anyhow::anyhow!("cannot start the input thread: {e}")),
    };
    stop.store(true, Ordering::Relaxed);
    ratatui::restore();
    std::panic::set_hook(Box::new(move |info| original_hook(info)));
    if let Ok(handle) = input {
        let _ = handle.join();
    }

    if let Some(path) = std::env::var_os("SPT_VCC_UI_STATS") {
        let text = serde_json::to_string_pretty(&app.stats.report())?;
        std::fs::write(&path, text + "\n")?;
    }
    if !app.blows.is_empty() {
        println!("finished blows (run #, blow, η_d, Δρ mm, N, ER):");
        for r in &app.blows {
            let b = &r.result;
            println!(
                "  {} {} {:.3} {:.2} {} {:.3}",
                r.run,
                b.blow,
                b.eta_d,
                b.penetration * 1e3,
                b.n.map_or("—".into(), |n| format!("{n:.1}")),
                b.er
            );
        }
    }
    if app.is_running() {
        eprintln!(
            "warning: the run did not finish within {:?} of quitting",
            app::QUIT_WAIT
        );
    }
    result
}

/// Draw at least every [`MAX_FRAME`] (at once after a key), handle events in between.
fn main_loop(
    terminal: &mut ratatui::DefaultTerminal,
    app: &mut App,
    rx: &Receiver<Event>,
) -> anyhow::Result<()> {
    let mut dirty = true;
    let mut key = false;
    loop {
        let since = app.stats.since_last(Instant::now());
        if key || since >= MAX_FRAME || (dirty && since >= MIN_FRAME) {
            let t0 = Instant::now();
            terminal.draw(|f| app.render(f))?;
            app.stats.record_draw_cost(t0.elapsed());
            app.note_draw(Instant::now());
            dirty = false;
            key = false;
        }
        if app.should_exit() {
            return Ok(());
        }
        let wait = MAX_FRAME.saturating_sub(app.stats.since_last(Instant::now()));
        match rx.recv_timeout(wait) {
            Ok(ev) => {
                key = matches!(ev, Event::Input(_) | Event::Resize);
                app.handle_event(ev);
                // Drain a burst, but never past the next frame's deadline.
                let start = Instant::now();
                while start.elapsed() < EVENT_BUDGET
                    && app.stats.since_last(Instant::now()) < MAX_FRAME
                {
                    match rx.try_recv() {
                        Ok(ev) => {
                            key |= matches!(ev, Event::Input(_) | Event::Resize);
                            app.handle_event(ev);
                        }
                        Err(_) => break,
                    }
                }
                dirty = true;
            }
            Err(RecvTimeoutError::Timeout) => {}
            Err(RecvTimeoutError::Disconnected) => return Ok(()),
        }
    }
}
