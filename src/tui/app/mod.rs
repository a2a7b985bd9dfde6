//! UI state and its reactions to keys and engine events. Rendering is in `views`; nothing
//! here blocks: runs are started through the [`Engine`] and heard through [`Event`]s.

use super::engine::{Engine, Recording, RunRequest};
use super::event::Event;
use super::params::{self, Param};
use super::stats::FrameStats;
use crate::model::preset::{ColorBy, Preset, Subset};
use crate::protocol::events::{
    BlowResult, BlowSample, Command, Phase, Progress, SimEvent, Snapshot, SnapshotRequest,
};
use crossterm::event::{KeyCode, KeyEvent, KeyModifiers};
use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::sync::mpsc::Sender;
use std::sync::Arc;
use std::time::{Duration, Instant};

mod keys;

/// How long quitting waits for a cancelled run to send `Finished`.
pub const QUIT_WAIT: Duration = Duration::from_secs(10);
/// Samples kept per blow for the charts; beyond it every other one is dropped.
const MAX_SAMPLES: usize = 4096;
const MAX_LOG: usize = 1000;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Screen {
    Presets,
    Params,
    Run,
}

impl Screen {
    pub const ALL: [Screen; 3] = [Screen::Presets, Screen::Params, Screen::Run];
    pub fn title(self) -> &'static str {
        match self {
            Screen::Presets => "Presets",
            Screen::Params => "Parameters",
            Screen::Run => "Run",
        }
    }
    fn index(self) -> usize {
        Screen::ALL.iter().position(|s| *s == self).unwrap_or(0)
    }
}

/// Panes of the run screen (focus with ←/→, zoom with z or Enter).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pane {
    Charts,
    Chamber,
    Blows,
    Log,
}

impl Pane {
    pub const ALL: [Pane; 4] = [Pane::Charts, Pane::Chamber, Pane::Blows, Pane::Log];
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Overlay {
    Help,
    ConfirmQuit,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RunState {
    Running,
    Paused,
    /// Cancel sent, waiting for the engine to finish.
    Cancelling,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Level {
    Info,
    Warn,
    Error,
}

/// The `*.toml` files and the subfolders of `dir`, each sorted by name.
fn toml_listing(dir: &Path) -> std::io::Result<(Vec<PathBuf>, Vec<PathBuf>)> {
    let mut paths: Vec<PathBuf> = std::fs::read_dir(dir)?
        .filter_map(Result::ok)
        .map(|e| e.path())
        .collect();
    paths.sort();
    let (dirs, files): (Vec<PathBuf>, Vec<PathBuf>) = paths.into_iter().partition(|p| p.is_dir());
    let tomls = files
        .into_iter()
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    Ok((tomls, dirs))
}

/// A `*.toml` in the presets folder, loaded or with its error.
#[derive(Debug, Clone)]
pub struct PresetEntry {
    pub path: PathBuf,
    pub preset: Result<Preset, String>,
    /// The file's path inside the presets folder (`tiny.toml`, `extreme/mu-1.toml`).
    shown: String,
}

impl PresetEntry {
    /// Load `path`, shown by its path relative to the presets folder `dir`.
    pub fn load(path: PathBuf, dir: &Path) -> Self {
        let shown = path
            .strip_prefix(dir)
            .unwrap_or(&path)
            .to_string_lossy()
            .into_owned();
        let preset = Preset::load(&path, &[]).map_err(|e| e.to_string());
        PresetEntry {
            path,
            preset,
            shown,
        }
    }
    pub fn file_name(&self) -> String {
        self.shown.clone()
    }
    /// Name shown in the picker: the preset's name, or the file stem if it did not load.
    pub fn name(&self) -> String {
        match &self.preset {
            Ok(p) => p.name.clone(),
            Err(_) => self
                .path
                .file_stem()
                .map_or_else(String::new, |n| n.to_string_lossy().into_owned()),
        }
    }
}

/// A finished blow with the run it came from.
#[derive(Debug, Clone)]
pub struct BlowRow {
    pub run: u64,
    /// The run's seed (one realisation of the packing).
    pub seed: u64,
    pub result: BlowResult,
    /// The run's counted sequence so far, up to this blow.
    pub sequence: crate::protocol::measures::Sequence,
}

/// The active run.
#[derive(Debug, Clone)]
pub struct ActiveRun {
    pub id: u64,
    pub label: String,
    pub state: RunState,
    pub commands: Sender<Command>,
    /// The first counted blow and the blows of the run's sequence.
    pub counted_from: u32,
    pub count: u32,
    pub started: Instant,
    pub finished: bool,
    pub seed: u64,
}

/// A text field being edited in the parameter editor.
#[derive(Debug, Clone)]
pub struct EditField {
    pub param: Param,
    pub buffer: String,
}

/// Live data of the latest run, kept after it ends.
#[derive(Debug, Clone, Default)]
pub struct Live {
    pub phase: Option<Phase>,
    pub progress: Option<Progress>,
    /// Samples of the current (or last) blow, decimated by `stride`.
    pub samples: Vec<BlowSample>,
    stride: usize,
    seen: usize,
    pub frame: Option<Arc<Snapshot>>,
    /// The run's settled sets before the blow the samples are of, m: the penetration chart
    /// draws the cumulative set.
    pub set_before: f64,
    /// The run's finished blows' sets, m.
    sets_done: f64,
}

impl Live {
    fn push_sample(&mut self, s: BlowSample) {
        if self.samples.last().is_some_and(|l| l.blow != s.blow) {
            self.samples.clear();
            self.stride = 1;
            self.seen = 0;
        }
        if self.samples.is_empty() {
            self.set_before = self.sets_done;
        }
        self.stride = self.stride.max(1);
        if self.seen.is_multiple_of(self.stride) {
            self.samples.push(s);
            if self.samples.len() >= MAX_SAMPLES {
                let mut k = 0;
                self.samples.retain(|_| {
                    k += 1;
                    k % 2 == 1
                });
                self.stride *= 2;
            }
        }
        self.seen += 1;
    }
}

pub struct App {
    pub screen: Screen,
    pub overlay: Option<Overlay>,
    pub presets_dir: PathBuf,
    pub presets: Vec<PresetEntry>,
    pub picker_index: usize,
    /// `/` search prompt in the picker.
    pub search: Option<String>,
    /// The preset being edited and run, and where it came from.
    pub current: Option<(Preset, PathBuf)>,
    pub recording: Recording,
    /// Where the latest run records (a ParaView folder as its `run-N`), kept after it ends
    /// so the run view can say how to open it.
    pub run_recording: Recording,
    pub param_index: usize,
    pub editing: Option<EditField>,
    /// Last editor outcome: Ok(note) or Err(message).
    pub param_message: Option<Result<String, String>>,
    pub focus: Pane,
    pub zoomed: bool,
    pub log: VecDeque<(Level, String)>,
    pub log_scroll: usize,
    pub blows: Vec<BlowRow>,
    pub blow_scroll: usize,
    pub live: Live,
    pub run: Option<ActiveRun>,
    pub queue: VecDeque<(String, Preset)>,
    pub runs_started: u64,
    pub stats: FrameStats,
    quit_at: Option<Instant>,
    engine: Box<dyn Engine>,
    tx: Sender<Event>,
}

impl App {
    /// Scan `presets_dir`, optionally open `initial` (a path, or a name in the folder).
    pub fn new(
        presets_dir: &Path,
        initial: Option<PathBuf>,
        engine: Box<dyn Engine>,
        tx: Sender<Event>,
    ) -> App {
        let mut app = App {
            screen: Screen::Presets,
            overlay: None,
            presets_dir: presets_dir.to_path_buf(),
            presets: Vec::new(),
            picker_index: 0,
            search: None,
            current: None,
            recording: Recording::Off,
            run_recording: Recording::Off,
            param_index: 0,
            editing: None,
            param_message: None,
            focus: Pane::Charts,
            zoomed: false,
            log: VecDeque::new(),
            log_scroll: 0,
            blows: Vec::new(),
            blow_scroll: 0,
            live: Live::default(),
            run: None,
            queue: VecDeque::new(),
            runs_started: 0,
            stats: FrameStats::default(),
            quit_at: None,
            engine,
            tx,
        };
        app.scan_presets();
        if let Some(initial) = initial {
            app.open_initial(&initial);
        }
        app
    }

    /// (Re)read every `*.toml` in the presets folder, then those of its subfolders (the
    /// extreme suite), so every shipped preset can be picked. The shipped presets of the
    /// folder come first, in [`embedded::PRESETS`]' order (`tiny`, `quick`, the studies, the
    /// full-scale ones), then its other files by name, then the subfolders'.
    ///
    /// [`embedded::PRESETS`]: crate::model::embedded::PRESETS
    pub fn scan_presets(&mut self) {
        // The folder's own presets, then each subfolder's.
        let top = toml_listing(&self.presets_dir).map(|(mut v, subdirs)| {
            for d in subdirs {
                v.extend(toml_listing(&d).map(|(f, _)| f).unwrap_or_default());
            }
            v
        });
        let paths: Vec<PathBuf> = match top {
            Ok(v) => v,
            Err(e) => {
                self.push_log(
                    Level::Error,
                    format!(
                        "cannot read presets folder {}: {e}",
                        self.presets_dir.display()
                    ),
                );
                Vec::new()
            }
        };
        self.presets = paths
            .into_iter()
            .map(|p| PresetEntry::load(p, &self.presets_dir))
            .collect();
        // Stable: each group keeps the listing's order by path.
        let dir = self.presets_dir.clone();
        self.presets.sort_by_cached_key(|e| {
            let top = e.path.parent() == Some(dir.as_path());
            let rank = top
                .then(|| crate::model::embedded::rank(&e.name()))
                .flatten();
            (!top, rank.unwrap_or(usize::MAX))
        });
        self.picker_index = self.picker_index.min(self.presets.len().saturating_sub(1));
        let bad = self.presets.iter().filter(|e| e.preset.is_err()).count();
        self.push_log(
            Level::Info,
            format!(
                "{} preset(s) in {}{}",
                self.presets.len(),
                self.presets_dir.display(),
                if bad > 0 {
                    format!(", {bad} with errors")
                } else {
                    String::new()
                }
            ),
        );
    }

    fn open_initial(&mut self, initial: &Path) {
        let candidates = [
            initial.to_path_buf(),
            self.presets_dir.join(initial),
            self.presets_dir.join(initial).with_extension("toml"),
        ];
        let Some(path) = candidates.iter().find(|p| p.is_file()).cloned() else {
            self.push_log(
                Level::Error,
                format!(
                    "preset '{}' not found (nor in {})",
                    initial.display(),
                    self.presets_dir.display()
                ),
            );
            return;
        };
        if let Some(k) = self.presets.iter().position(|e| same_file(&e.path, &path)) {
            self.picker_index = k;
        }
        match Preset::load(&path, &[]) {
            Ok(p) => self.open(p, path),
            Err(e) => self.push_log(Level::Error, e.to_string()),
        }
    }

    fn open(&mut self, preset: Preset, path: PathBuf) {
        self.push_log(
            Level::Info,
            format!("opened {} ({})", preset.name, path.display()),
        );
        self.current = Some((preset, path));
        self.param_message = None;
        self.editing = None;
        self.screen = Screen::Params;
    }

    pub fn push_log(&mut self, level: Level, text: impl Into<String>) {
        for line in text.into().lines() {
            self.log.push_back((level, line.to_string()));
        }
        while self.log.len() > MAX_LOG {
            self.log.pop_front();
        }
    }

    pub fn is_running(&self) -> bool {
        self.run.is_some()
    }

    /// True once the app should leave: quit asked and the run (if any) ended or timed out.
    pub fn should_exit(&self) -> bool {
        match self.quit_at {
            Some(t) => self.run.is_none() || t.elapsed() > QUIT_WAIT,
            None => false,
        }
    }

    pub fn quitting(&self) -> bool {
        self.quit_at.is_some()
    }

    /// Start leaving: cancel a run and wait for it (bounded).
    pub fn request_quit(&mut self) {
        if self.quit_at.is_none() {
            self.quit_at = Some(Instant::now());
            self.overlay = None;
            if self.run.is_some() {
                self.push_log(Level::Info, "quitting: cancelling the run…");
                self.cancel_run(true);
            }
        }
    }

    /// The preset `r` would run: the edited one, else the highlighted one in the picker.
    fn preset_to_run(&mut self) -> Option<Preset> {
        if let Some((p, _)) = &self.current {
            return Some(p.clone());
        }
        self.open_selected();
        self.current.as_ref().map(|(p, _)| p.clone())
    }

    /// `r`: run now, or (while a run goes) cancel it and run next.
    pub fn run_current(&mut self) {
        let Some(preset) = self.preset_to_run() else {
            self.push_log(Level::Warn, "no preset to run: pick one first");
            return;
        };
        self.screen = Screen::Run;
        let label = preset.name.clone();
        if self.is_running() {
            self.push_log(
                Level::Info,
                "cancelling the current run to start the edited preset",
            );
            self.queue.push_front((label, preset));
            self.cancel_run(false);
        } else {
            self.start(label, preset);
        }
    }

    /// `s`: queue the preset's study cases (confinements × rod lengths × η_d values, each
    /// over the seeds, as `spt-vcc study` runs them), one run per case.
    pub fn queue_sweep(&mut self) {
        let Some(preset) = self.preset_to_run() else {
            return;
        };
        if preset.sweep.as_ref().is_none_or(|s| {
            s.eta_d.is_empty()
                && s.rod_length.is_empty()
                && s.confinement.is_empty()
                && s.seeds.len() < 2
        }) {
            self.push_log(
                Level::Warn,
                format!("{} has no [sweep] values to queue", preset.name),
            );
            return;
        }
        let mut added = 0;
        for case in crate::run::study::cases(&preset) {
            let mut p = Ok(preset.clone());
            for o in case.overrides() {
                let (k, v) = o.split_once('=').unwrap_or((&o, ""));
                p = p.and_then(|p| p.with_override(k, v));
            }
            match p {
                Ok(p) => {
                    let sigma = case
                        .confinement
                        .map_or(String::new(), |c| format!(" σ'={}kPa", c / 1e3));
                    let label = format!(
                        "{} η_d={} l={}{sigma} seed={}",
                        preset.name, case.eta_d, case.rod_length, case.seed
                    );
                    self.queue.push_back((label, p));
                    added += 1;
                }
                Err(e) => self.push_log(Level::Error, params::describe(&e)),
            }
        }
        self.push_log(Level::Info, format!("queued {added} sweep case(s)"));
        self.screen = Screen::Run;
        if !self.is_running() {
            self.start_next();
        }
    }

    fn start_next(&mut self) {
        if let Some((label, preset)) = self.queue.pop_front() {
            self.start(label, preset);
        }
    }

    fn start(&mut self, label: String, preset: Preset) {
        let seed = preset.seed;
        let (counted_from, count) = preset
            .blow
            .as_ref()
            .map_or((1, 1), |b| (b.counted_from(), b.count));
        self.runs_started += 1;
        let id = self.runs_started;
        let frames = Some(SnapshotRequest {
            every_steps: preset.record.every_steps.max(50),
            every_sim_time: 0.0,
            subset: Subset::Slice,
            subset_width: preset.record.subset_width,
            color_by: ColorBy::Speed,
            vectors: false,
        });
        let request = RunRequest {
            id,
            preset,
            recording: self.recording.clone(),
            frames,
        };
        // Before the engine makes the folder, so the same run-N as its sink picks.
        let run_recording = match &self.recording {
            Recording::Vtk(base) => Recording::Vtk(crate::sinks::vtk::next_run_dir(base)),
            r => r.clone(),
        };
        match self.engine.start(request, self.tx.clone()) {
            Ok(commands) => {
                self.live = Live::default();
                self.run_recording = run_recording;
                self.push_log(Level::Info, format!("run {id} started: {label}"));
                self.run = Some(ActiveRun {
                    id,
                    label,
                    state: RunState::Running,
                    commands,
                    counted_from,
                    count,
                    started: Instant::now(),
                    finished: false,
                    seed,
                });
            }
            Err(e) => self.push_log(Level::Error, format!("cannot start run {id}: {e:#}")),
        }
    }

    pub fn toggle_pause(&mut self) {
        let Some(run) = self.run.as_mut() else {
            return;
        };
        let (cmd, state) = match run.state {
            RunState::Running => (Command::Pause, RunState::Paused),
            RunState::Paused => (Command::Resume, RunState::Running),
            RunState::Cancelling => return,
        };
        if run.commands.send(cmd).is_ok() {
            run.state = state;
        }
    }

    /// Send Cancel; `clear_queue` also drops the queued runs.
    pub fn cancel_run(&mut self, clear_queue: bool) {
        if clear_queue && !self.queue.is_empty() {
            let n = self.queue.len();
            self.queue.clear();
            self.push_log(Level::Info, format!("queue cleared ({n} run(s))"));
        }
        let Some(run) = self.run.as_mut() else {
            return;
        };
        if run.state != RunState::Cancelling {
            let _ = run.commands.send(Command::Cancel);
            run.state = RunState::Cancelling;
            let id = run.id;
            self.push_log(Level::Info, format!("run {id}: cancel sent"));
        }
    }

    fn handle_sim(&mut self, ev: SimEvent) {
        let run_id = self.run.as_ref().map_or(0, |r| r.id);
        let seed = self.run.as_ref().map_or(0, |r| r.seed);
        match ev {
            SimEvent::PhaseStarted { phase, .. } => {
                self.live.phase = Some(phase);
                self.push_log(Level::Info, format!("{} started", phase.label()));
            }
            SimEvent::PhaseEnded { phase, note, .. } => {
                let line = if note.is_empty() {
                    format!("{} ended", phase.label())
                } else {
                    format!("{} ended: {note}", phase.label())
                };
                self.push_log(Level::Info, line);
            }
            SimEvent::Progress(p) => {
                self.live.phase = Some(p.phase);
                self.live.progress = Some(p);
            }
            SimEvent::Sample(s) => self.live.push_sample(s),
            SimEvent::Snapshot(f) => self.live.frame = Some(f),
            SimEvent::BlowDone(b) => {
                self.push_log(Level::Info, b.describe());
                self.live.sets_done += b.penetration;
                let (j, k) = self
                    .run
                    .as_ref()
                    .map_or((1, 1), |r| (r.counted_from, r.count));
                let mut so_far: Vec<BlowResult> = self
                    .blows
                    .iter()
                    .filter(|r| r.run == run_id)
                    .map(|r| r.result.clone())
                    .collect();
                so_far.push(b.as_ref().clone());
                // The sequence as if it ended here: counted up to this blow.
                let upto = b.blow.max(j);
                let sequence =
                    crate::protocol::measures::Sequence::of(&so_far, j, upto.min(k), None);
                self.blows.push(BlowRow {
                    run: run_id,
                    seed,
                    result: *b,
                    sequence,
                });
                // Follow the newest row.
                self.blow_scroll = self.blows.len().saturating_sub(1);
            }
            SimEvent::Log(line) => {
                let lvl = if line.to_lowercase().contains("error") {
                    Level::Error
                } else {
                    Level::Info
                };
                self.push_log(lvl, line);
            }
            SimEvent::Finished(summary) => {
                if let Some(run) = self.run.as_mut() {
                    run.finished = true;
                }
                // Progress comes at most ~10/s, so the last one may be short of the end.
                if !summary.run.cancelled && summary.run.failure.is_none() {
                    if let Some(p) = self.live.progress.as_mut() {
                        p.fraction = 1.0;
                        p.eta_seconds = Some(0.0);
                    }
                }
                let how = if let Some(f) = &summary.run.failure {
                    format!("failed: {f}")
                } else if summary.run.cancelled {
                    "cancelled".into()
                } else {
                    "finished".into()
                };
                let lvl = if summary.run.failure.is_some() {
                    Level::Error
                } else {
                    Level::Info
                };
                self.push_log(
                    lvl,
                    format!(
                        "run {run_id} {how}: {} blow(s), {} steps, {:.1} s wall",
                        summary.blows.len(),
                        summary.run.steps,
                        summary.run.wall_seconds
                    ),
                );
            }
        }
    }

    fn run_ended(&mut self, id: u64, error: Option<String>) {
        if let Some(e) = error {
            self.push_log(Level::Error, format!("run {id} error: {e}"));
        }
        if self.run.as_ref().is_some_and(|r| r.id == id) {
            self.run = None;
        }
        if !self.quitting() && self.run.is_none() {
            self.start_next();
        }
    }

    /// Record a drawn frame (for the interval statistics).
    pub fn note_draw(&mut self, now: Instant) {
        let during = self.run.is_some();
        self.stats.record(now, during);
    }

    /// The parameter the editor highlights.
    pub fn selected_param(&self) -> Param {
        Param::ALL[self.param_index]
    }
}

fn same_file(a: &Path, b: &Path) -> bool {
    match (a.canonicalize(), b.canonicalize()) {
        (Ok(x), Ok(y)) => x == y,
        _ => a == b,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn samples_are_decimated_and_reset_per_blow() {
        let mut live = Live::default();
        for i in 0..10_000 {
            live.push_sample(BlowSample {
                blow: 1,
                t: f64::from(i),
                ..BlowSample::default()
            });
        }
        assert!(live.samples.len() < MAX_SAMPLES && live.samples.len() > MAX_SAMPLES / 4);
        // Evenly spread over the whole blow, in order.
        assert_eq!(live.samples[0].t, 0.0);
        assert!(live.samples.last().is_some_and(|s| s.t > 9000.0));
        assert!(live.samples.windows(2).all(|w| w[0].t < w[1].t));
        live.push_sample(BlowSample {
            blow: 2,
            ..BlowSample::default()
        });
        assert_eq!(live.samples.len(), 1);
    }
}
