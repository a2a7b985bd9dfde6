//! Engine launchers. The UI starts runs through the [`Engine`] trait, so tests and the
//! `tui_fake` example can replace the physics with a scripted engine (`FakeEngine`, feature
//! `testing`).
//!
//! Each run has two threads: the engine thread (owns the sinks, calls the runner) and a
//! forwarder that turns the [`ChannelSink`]'s `SimEvent`s into UI [`Event`]s, then joins the
//! engine thread and reports [`Event::RunEnded`]. Because the forwarder drains the sink's
//! channel before joining, `RunEnded` is always the last event of a run.

use super::event::Event;
use crate::model::preset::Preset;
use crate::protocol::events::{ChannelSink, Command, EventSink, SimEvent, SnapshotRequest};
use crate::run::runner::RunOptions;
use std::path::PathBuf;
use std::sync::mpsc::{self, Receiver, Sender};
use std::sync::Arc;

/// Name of engine threads; the TUI's panic hook leaves their panics to `RunEnded`.
pub const ENGINE_THREAD: &str = "spt-engine";

/// What to record a run to (the recorder sink itself lives outside the TUI).
#[derive(Debug, Clone, PartialEq, Default)]
pub enum Recording {
    #[default]
    Off,
    /// Save an `.rrd` file.
    Save(PathBuf),
    /// Stream to a viewer at this address.
    Connect(String),
    /// Write ParaView files, each run into the next free `run-N` folder of this one.
    Vtk(PathBuf),
}

impl Recording {
    /// Default viewer address used when the user picks "connect" without one.
    pub const DEFAULT_ADDR: &'static str = "rerun+http://127.0.0.1:9876/proxy";

    /// Short text for the editor.
    pub fn label(&self) -> String {
        match self {
            Recording::Off => "off".into(),
            Recording::Save(p) => format!("save {}", p.display()),
            Recording::Connect(a) => format!("connect {a}"),
            Recording::Vtk(d) => format!("vtk {}", d.display()),
        }
    }
}

/// Builds the extra sinks of a run (e.g. the rerun recorder) on the engine thread.
pub type SinkFactory =
    Arc<dyn Fn(&Preset, &Recording) -> anyhow::Result<Vec<Box<dyn EventSink>>> + Send + Sync>;

/// One run to start.
#[derive(Debug, Clone)]
pub struct RunRequest {
    /// Run number, 1-based, for tables and logs.
    pub id: u64,
    pub preset: Preset,
    pub recording: Recording,
    /// Frames for the chamber view.
    pub frames: Option<SnapshotRequest>,
}

/// Starts runs in the background. Implementations must not block the caller.
pub trait Engine: Send {
    /// Start `request`; its events go to `events`, ending with [`Event::RunEnded`].
    /// Returns the sender for [`Command`]s to the run.
    fn start(
        &mut self,
        request: RunRequest,
        events: Sender<Event>,
    ) -> anyhow::Result<Sender<Command>>;
}

/// What an engine thread runs: the preset, the sinks (the UI's first), the command channel.
type Body = Box<
    dyn FnOnce(&Preset, &mut [Box<dyn EventSink>], Receiver<Command>) -> anyhow::Result<()> + Send,
>;

/// Spawn the engine and forwarder threads of one run.
pub(super) fn spawn_run(
    request: RunRequest,
    events: Sender<Event>,
    extra_sinks: Option<SinkFactory>,
    body: Body,
) -> anyhow::Result<Sender<Command>> {
    let (sim_tx, sim_rx) = mpsc::channel::<SimEvent>();
    let (cmd_tx, cmd_rx) = mpsc::channel::<Command>();
    let id = request.id;
    let engine = std::thread::Builder::new()
        .name(ENGINE_THREAD.into())
        .spawn(move || -> anyhow::Result<()> {
            let mut sinks: Vec<Box<dyn EventSink>> = vec![Box::new(ChannelSink {
                sender: sim_tx,
                frames: request.frames,
            })];
            if let Some(factory) = extra_sinks {
                sinks.extend(factory(&request.preset, &request.recording)?);
            }
            body(&request.preset, &mut sinks, cmd_rx)
        })?;
    std::thread::Builder::new()
        .name(format!("{ENGINE_THREAD}-fwd"))
        .spawn(move || {
            for ev in sim_rx {
                if events.send(Event::Sim(Box::new(ev))).is_err() {
                    break;
                }
            }
            let error = match engine.join() {
                Ok(Ok(())) => None,
                Ok(Err(e)) => Some(format!("{e:#}")),
                Err(payload) => Some(format!("engine panicked: {}", panic_text(&*payload))),
            };
            let _ = events.send(Event::RunEnded { id, error });
        })?;
    Ok(cmd_tx)
}

fn panic_text(payload: &(dyn std::any::Any + Send)) -> String {
    if let Some(s) = payload.downcast_ref::<&str>() {
        (*s).to_string()
    } else if let Some(s) = payload.downcast_ref::<String>() {
        s.clone()
    } else {
        "unknown payload".into()
    }
}

/// The real engine: `runner::run` with the given options and optional extra sinks.
pub struct RunnerEngine {
    pub options: RunOptions,
    pub sinks: Option<SinkFactory>,
}

impl Engine for RunnerEngine {
    fn start(
        &mut self,
        request: RunRequest,
        events: Sender<Event>,
    ) -> anyhow::Result<Sender<Command>> {
        let options = self.options.clone();
        spawn_run(
            request,
            events,
            self.sinks.clone(),
            Box::new(move |preset, sinks, commands| {
                crate::run::runner::run(preset, &options, sinks, Some(commands)).map(|_| ())
            }),
        )
    }
}

/// An engine from a closure that plays the runner's part (tests, scripted demos): it gets
/// the preset, the sinks (the UI's `ChannelSink` first) and the command receiver.
pub struct FnEngine<F>(pub Arc<F>);

impl<F> FnEngine<F>
where
    F: Fn(&Preset, &mut [Box<dyn EventSink>], &Receiver<Command>) -> anyhow::Result<()>
        + Send
        + Sync
        + 'static,
{
    pub fn new(f: F) -> Self {
        FnEngine(Arc::new(f))
    }
}

impl<F> Engine for FnEngine<F>
where
    F: Fn(&Preset, &mut [Box<dyn EventSink>], &Receiver<Command>) -> anyhow::Result<()>
        + Send
        + Sync
        + 'static,
{
    fn start(
        &mut self,
        request: RunRequest,
        events: Sender<Event>,
    ) -> anyhow::Result<Sender<Command>> {
        let f = self.0.clone();
        spawn_run(
            request,
            events,
            None,
            Box::new(move |preset, sinks, commands| f(preset, sinks, &commands)),
        )
    }
}
