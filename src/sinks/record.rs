//! Rerun recording sink: the only module that imports `rerun`.
//!
//! [`RerunSink::event`] only clones the event into a channel; a recorder thread owns the
//! [`rerun::RecordingStream`] and does all logging, so the engine never waits on rerun and
//! nothing is logged while a lock is held. [`RerunSink::finish`] (or drop) closes the
//! channel, joins the thread and flushes, so an interrupted run still leaves a readable file.
//!
//! Content (timelines `sim_time`, seconds; `blow`, a sequence; `blow_time`, seconds since the
//! blow started, the default):
//! - `world` (static Z-up), `world/chamber` (line strips), `world/rod` (cylinder),
//!   `world/sand/particles` (points; radii only when they change, colour by scalar);
//! - `plots/{force,rod,energy,ledger}/…` scalars, series styles logged statically;
//! - `log`: phase changes, blows with N, ER, N60, and the run's own log lines.
//!
//! Usage: `RerunSink::save("run.rrd", &preset.record)?` or `RerunSink::connect(None, …)`,
//! hand it to the runner as an [`EventSink`], then call [`RerunSink::finish`].

use crate::model::preset::{ColorBy, Record};
use crate::protocol::events::{
    EventSink, Geometry, Phase, SimEvent, Snapshot, SnapshotRequest, WallOutline,
};
use crate::protocol::series::{SeriesQuantity, BLOW_SERIES};
use std::path::Path;
use std::sync::mpsc::{self, Receiver, Sender};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

/// Application id of every recording.
pub const APP_ID: &str = "spt_vcc";
/// Timeline of sim time, seconds.
pub const TIMELINE_SIM_TIME: &str = "sim_time";
/// Sequence timeline of the blow number.
pub const TIMELINE_BLOW: &str = "blow";
/// Timeline of the time since the current blow started, seconds (only inside blows): the
/// default view, so the plots span a blow rather than the whole run.
pub const TIMELINE_BLOW_TIME: &str = "blow_time";

pub const PATH_WORLD: &str = "world";
pub const PATH_CHAMBER: &str = "world/chamber";
pub const PATH_ROD: &str = "world/rod";
pub const PATH_PARTICLES: &str = "world/sand/particles";
pub const PATH_LOG: &str = "log";
/// The colour scale of the particles (the scalar mapped to the top of the colormap).
pub const PATH_COLOR_SCALE: &str = "plots/sand/color_scale";
pub use crate::protocol::series::{PATH_TOP_FORCE, PATH_TOP_VELOCITY};
/// Under `wave`: the axial force along the rod at each frame (a bar chart over depth; scrub the
/// timeline to watch the wave) and the hammer's gap above the anvil.
pub const PATH_AXIAL_FORCE: &str = "rod/axial_force";
pub const PATH_HAMMER_GAP: &str = "rod/hammer/gap";

/// The recorded series: those of [`BLOW_SERIES`] with an entity path.
fn recorded_series() -> impl Iterator<Item = (&'static str, &'static SeriesQuantity)> {
    BLOW_SERIES.iter().filter_map(|q| q.path.map(|p| (p, q)))
}

/// Every entity path a full recording holds (for checks).
pub fn entity_paths() -> Vec<&'static str> {
    let mut paths = vec![
        PATH_WORLD,
        PATH_CHAMBER,
        PATH_ROD,
        PATH_PARTICLES,
        PATH_LOG,
        PATH_COLOR_SCALE,
    ];
    paths.extend(recorded_series().map(|(p, _)| p));
    paths
}

/// The entity paths a recording under `driving.model = "wave"` adds.
pub fn wave_entity_paths() -> Vec<&'static str> {
    vec![PATH_AXIAL_FORCE, PATH_HAMMER_GAP]
}

/// The frames a recording asks for, from the preset's `[record]` section.
pub fn frame_request(record: &Record) -> SnapshotRequest {
    SnapshotRequest {
        every_steps: record.every_steps.max(1),
        every_sim_time: record.every_sim_time.max(0.0),
        subset: record.subset,
        subset_width: record.subset_width,
        color_by: record.color_by,
        vectors: false,
    }
}

/// A recording could not be opened or closed.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    #[error("cannot open the rerun recording '{target}': {message}")]
    Open { target: String, message: String },
    #[error("rerun recording: {0}")]
    Close(String),
}

/// What the recorder thread did.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RecordStats {
    /// Events received.
    pub events: u64,
    /// Particle frames logged.
    pub frames: u64,
    /// Blow samples logged.
    pub samples: u64,
    /// Log calls that failed (the recording goes on without them).
    pub errors: u64,
    pub first_error: Option<String>,
}

/// An in-memory recording (from [`RerunSink::memory`]), for tests.
pub struct MemoryRecording(rerun::sink::MemorySinkStorage);

impl MemoryRecording {
    /// The recording as `.rrd` bytes (call after [`RerunSink::finish`]).
    pub fn rrd_bytes(&self) -> Result<Vec<u8>, RecordError> {
        self.0
            .drain_as_bytes()
            .map_err(|e| RecordError::Close(e.to_string()))
    }
}

/// The rerun sink. Create it only when a recording is asked for: no sink, no rerun cost.
pub struct RerunSink {
    sender: Option<Sender<SimEvent>>,
    thread: Option<JoinHandle<RecordStats>>,
    request: SnapshotRequest,
}

impl RerunSink {
    /// Save to an `.rrd` file (created or truncated).
    pub fn save(path: impl AsRef<Path>, record: &Record) -> Result<Self, RecordError> {
        let path = path.as_ref();
        let rec = builder().save(path).map_err(|e| RecordError::Open {
            target: path.display().to_string(),
            message: e.to_string(),
        })?;
        Ok(Self::start(rec, record, Flush::Blocking))
    }

    /// Stream to a running viewer over gRPC. `addr` is `host:port` or a full
    /// `rerun+http://host:port/proxy` URL; `None` means the default local viewer.
    pub fn connect(addr: Option<&str>, record: &Record) -> Result<Self, RecordError> {
        let url = grpc_url(addr);
        let rec = builder()
            .connect_grpc_opts(url.clone())
            .map_err(|e| RecordError::Open {
                target: url,
                message: e.to_string(),
            })?;
        // A viewer that went away must not hang the end of a run.
        Ok(Self::start(
            rec,
            record,
            Flush::Timeout(Duration::from_secs(10)),
        ))
    }

    /// Record into memory (tests).
    pub fn memory(record: &Record) -> Result<(Self, MemoryRecording), RecordError> {
        let (rec, storage) = builder().memory().map_err(|e| RecordError::Open {
            target: "memory".into(),
            message: e.to_string(),
        })?;
        Ok((
            Self::start(rec, record, Flush::Blocking),
            MemoryRecording(storage),
        ))
    }

    fn start(rec: rerun::RecordingStream, record: &Record, flush: Flush) -> Self {
        let request = frame_request(record);
        let (sender, receiver) = mpsc::channel();
        let thread = std::thread::Builder::new()
            .name("rerun-recorder".into())
            .spawn(move || record_loop(rec, receiver, request, flush));
        match thread {
            Ok(handle) => RerunSink {
                sender: Some(sender),
                thread: Some(handle),
                request,
            },
            // No thread, no recording: events are dropped rather than failing the run.
            Err(_) => RerunSink {
                sender: None,
                thread: None,
                request,
            },
        }
    }

    /// The frames this sink asks for.
    pub fn request(&self) -> SnapshotRequest {
        self.request
    }

    /// Close the channel, log what is queued, flush and close the recording.
    pub fn finish(mut self) -> Result<RecordStats, RecordError> {
        self.close()
    }

    fn close(&mut self) -> Result<RecordStats, RecordError> {
        self.sender = None;
        match self.thread.take() {
            Some(handle) => handle
                .join()
                .map_err(|_| RecordError::Close("the recorder thread panicked".into())),
            None => Err(RecordError::Close("no recorder thread".into())),
        }
    }
}

impl Drop for RerunSink {
    fn drop(&mut self) {
        if self.thread.is_some() {
            let _ = self.close();
        }
    }
}

impl EventSink for RerunSink {
    fn event(&mut self, event: &SimEvent) {
        if let Some(sender) = &self.sender {
            // A gone recorder only loses the recording, never the run.
            let _ = sender.send(event.clone());
        }
    }

    fn frames(&self) -> Option<SnapshotRequest> {
        Some(self.request)
    }
}

fn builder() -> rerun::RecordingStreamBuilder {
    rerun::RecordingStreamBuilder::new(APP_ID).with_blueprint(blueprint())
}

fn grpc_url(addr: Option<&str>) -> String {
    match addr {
        None => format!(
            "rerun+http://127.0.0.1:{}/proxy",
            rerun::DEFAULT_SERVER_PORT
        ),
        Some(a) if a.contains("://") => a.to_string(),
        Some(a) => format!("rerun+http://{a}/proxy"),
    }
}

/// 3-D view of `world` beside stacked plots and the text log.
fn blueprint() -> rerun::blueprint::Blueprint {
    use rerun::blueprint::components::PanelState;
    use rerun::blueprint::{
        BarChartView, Blueprint, BlueprintPanel, Horizontal, SelectionPanel, Spatial3DView,
        TextLogView, TimePanel, TimeSeriesView, Vertical,
    };
    let plots = Vertical::new([
        // F_top beside the other forces and v_top beside the rod's velocity: one unit a view.
        TimeSeriesView::new("forces")
            .with_origin("/")
            .with_contents(["+ /plots/force/**", "+ /rod/top/force"])
            .into(),
        TimeSeriesView::new("rod")
            .with_origin("/")
            .with_contents(["+ /plots/rod/**", "+ /rod/top/velocity"])
            .into(),
        TimeSeriesView::new("hammer gap (m)")
            .with_origin("rod/hammer")
            .into(),
        BarChartView::new(
            "axial force along the rod (kN, compression up, against m below the top)",
        )
        .with_origin(PATH_AXIAL_FORCE)
        .into(),
        TimeSeriesView::new("energy")
            .with_origin("plots/energy")
            .into(),
        TimeSeriesView::new("ledger")
            .with_origin("plots/ledger")
            .into(),
        TextLogView::new("log").with_origin(PATH_LOG).into(),
    ])
    .with_row_shares([1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.5]);
    Blueprint::new(
        Horizontal::new([
            Spatial3DView::new("chamber").with_origin(PATH_WORLD).into(),
            plots.into(),
        ])
        .with_column_shares([3.0, 2.0]),
    )
    // The side panels start collapsed: the views get the room, one click brings them back.
    .with_blueprint_panel(BlueprintPanel::new().with_state(PanelState::Collapsed))
    .with_selection_panel(SelectionPanel::new().with_state(PanelState::Collapsed))
    .with_time_panel(TimePanel::new().with_timeline(TIMELINE_BLOW_TIME))
}

#[derive(Debug, Clone, Copy)]
enum Flush {
    Blocking,
    Timeout(Duration),
}

/// The recorder thread: log every event until the channel closes, then flush.
fn record_loop(
    rec: rerun::RecordingStream,
    receiver: Receiver<SimEvent>,
    request: SnapshotRequest,
    flush: Flush,
) -> RecordStats {
    let mut r = Recorder {
        rec,
        color_by: request.color_by,
        stats: RecordStats::default(),
        sim_time: 0.0,
        blow: None,
        blow_start: 0.0,
        radii: None,
        ids: None,
        geometry: None,
    };
    r.setup();
    while let Ok(event) = receiver.recv() {
        r.stats.events += 1;
        let result = r.event(&event);
        r.note(result);
    }
    let flushed = match flush {
        Flush::Blocking => r.rec.flush_blocking(),
        Flush::Timeout(t) => r.rec.flush_with_timeout(t),
    };
    if let Err(e) = flushed {
        r.note(Err(e));
    }
    // Dropping the last handle closes the sink (the file gets its footer).
    r.stats
}

struct Recorder {
    rec: rerun::RecordingStream,
    color_by: ColorBy,
    stats: RecordStats,
    /// Last sim time seen, s (for events that carry none).
    sim_time: f64,
    /// Blow in progress, if any.
    blow: Option<u32>,
    /// Sim time at which the blow in progress started, s.
    blow_start: f64,
    /// Last radii and ids logged (radii are re-logged only when either changes).
    radii: Option<Arc<Vec<f32>>>,
    ids: Option<Arc<Vec<u32>>>,
    /// Last geometry logged.
    geometry: Option<Geometry>,
}

type LogResult = Result<(), rerun::RecordingStreamError>;

impl Recorder {
    fn note<E: std::fmt::Display>(&mut self, result: Result<(), E>) {
        if let Err(e) = result {
            self.stats.errors += 1;
            self.stats.first_error.get_or_insert(e.to_string());
        }
    }

    /// Static parts: coordinates and series styles.
    fn setup(&mut self) {
        let result = (|| {
            self.rec
                .log_static(PATH_WORLD, &rerun::ViewCoordinates::RIGHT_HAND_Z_UP())?;
            let gap = (PATH_HAMMER_GAP, "hammer gap (m)", [140, 86, 75]);
            let series = recorded_series().map(|(p, q)| (p, q.label, q.color));
            for (path, name, color) in series.chain([gap]) {
                self.rec.log_static(
                    path,
                    &rerun::SeriesLines::new()
                        .with_names([name])
                        .with_colors([color])
                        .with_widths([1.5]),
                )?;
            }
            let scale_name = match self.color_by {
                ColorBy::Speed => "colour scale: speed (m/s)",
                ColorBy::Displacement => "colour scale: displacement (m)",
            };
            self.rec.log_static(
                PATH_COLOR_SCALE,
                &rerun::SeriesLines::new().with_names([scale_name]),
            )
        })();
        self.note(result);
    }

    /// Set the timelines; the blow timelines only inside a blow.
    fn set_time(&mut self, sim_time: f64, blow: Option<u32>) {
        self.sim_time = sim_time;
        self.rec.set_duration_secs(TIMELINE_SIM_TIME, sim_time);
        match blow {
            Some(k) => {
                self.rec.set_time_sequence(TIMELINE_BLOW, i64::from(k));
                self.rec
                    .set_duration_secs(TIMELINE_BLOW_TIME, (sim_time - self.blow_start).max(0.0));
            }
            None => {
                self.rec.disable_timeline(TIMELINE_BLOW);
                self.rec.disable_timeline(TIMELINE_BLOW_TIME);
            }
        }
    }

    fn text(&self, level: &str, text: String) -> LogResult {
        self.rec.log(
            PATH_LOG,
            &rerun::TextLog::new(text).with_level(rerun::TextLogLevel::from(level)),
        )
    }

    fn event(&mut self, event: &SimEvent) -> LogResult {
        match event {
            SimEvent::PhaseStarted { phase, sim_time } => {
                if let Phase::Blow(k) = phase {
                    self.blow = Some(*k);
                    self.blow_start = *sim_time;
                    // Data logged before the blow is not on its timeline: the blow's first
                    // frame logs radii, ids and walls again.
                    self.radii = None;
                    self.ids = None;
                    self.geometry = None;
                }
                self.set_time(*sim_time, self.blow);
                self.text(
                    rerun::TextLogLevel::INFO,
                    format!("{} started", phase.label()),
                )
            }
            SimEvent::PhaseEnded {
                phase,
                sim_time,
                note,
            } => {
                self.set_time(*sim_time, self.blow);
                let line = if note.is_empty() {
                    format!("{} ended", phase.label())
                } else {
                    format!("{} ended: {note}", phase.label())
                };
                let result = self.text(rerun::TextLogLevel::INFO, line);
                if matches!(phase, Phase::Blow(_)) {
                    self.blow = None;
                }
                result
            }
            SimEvent::Progress(_) => Ok(()),
            SimEvent::Sample(s) => {
                self.stats.samples += 1;
                // The sample knows its blow's start even if it arrives before the phase's
                // start event.
                self.blow_start = s.sim_time - s.t;
                self.set_time(s.sim_time, Some(s.blow));
                for (path, q) in recorded_series() {
                    self.rec.log(path, &rerun::Scalars::single((q.get)(s)))?;
                }
                Ok(())
            }
            SimEvent::Snapshot(frame) => {
                self.stats.frames += 1;
                self.set_time(frame.sim_time, frame.blow);
                self.frame(frame)
            }
            SimEvent::BlowDone(b) => {
                self.set_time(self.sim_time, Some(b.blow));
                let opt = |v: Option<f64>| v.map_or("–".to_string(), |v| format!("{v:.2}"));
                self.text(
                    rerun::TextLogLevel::INFO,
                    format!(
                        "blow {}: N = {}, ER = {:.3}, N60 = {}, Δρ = {:.2} mm, E_blow = {:.1} J, F_max = {:.0} N",
                        b.blow,
                        opt(b.n),
                        b.er,
                        opt(b.n60),
                        b.penetration * 1e3,
                        b.e_blow,
                        b.f_max
                    ),
                )
            }
            SimEvent::Log(line) => {
                self.set_time(self.sim_time, self.blow);
                self.text(rerun::TextLogLevel::INFO, line.clone())
            }
            SimEvent::Finished(summary) => {
                self.set_time(self.sim_time, self.blow);
                let run = &summary.run;
                let (level, line) = if let Some(f) = &run.failure {
                    (rerun::TextLogLevel::ERROR, format!("run failed: {f}"))
                } else if run.cancelled {
                    (rerun::TextLogLevel::WARN, "run cancelled".to_string())
                } else {
                    (
                        rerun::TextLogLevel::INFO,
                        format!(
                            "run finished: {} blows, {} steps, {:.1} s wall",
                            summary.blows.len(),
                            run.steps,
                            run.wall_seconds
                        ),
                    )
                };
                self.text(level, line)
            }
        }
    }

    fn frame(&mut self, frame: &Snapshot) -> LogResult {
        let changed = |a: &Option<Geometry>, b: &Geometry| match a {
            None => true,
            Some(a) => geometry_moved(a, b),
        };
        if changed(&self.geometry, &frame.geometry) {
            self.geometry_log(&frame.geometry)?;
            self.geometry = Some(frame.geometry.clone());
        }

        let scale = color_scale(&frame.scalars);
        let colors: Vec<rerun::Color> = frame
            .scalars
            .iter()
            .map(|&s| {
                let [r, g, b] = colormap(if scale > 0.0 { s / scale } else { 0.0 });
                rerun::Color::from_rgb(r, g, b)
            })
            .collect();
        let mut points = rerun::Points3D::update_fields()
            .with_positions(frame.positions.iter())
            .with_colors(colors);
        let same =
            |a: &Option<Arc<Vec<f32>>>| a.as_ref().is_some_and(|a| Arc::ptr_eq(a, &frame.radii));
        let same_ids = self
            .ids
            .as_ref()
            .is_some_and(|a| Arc::ptr_eq(a, &frame.ids));
        if !same(&self.radii) || !same_ids {
            points = points.with_radii(frame.radii.iter().copied());
            self.radii = Some(frame.radii.clone());
            self.ids = Some(frame.ids.clone());
        }
        self.rec.log(PATH_PARTICLES, &points)?;
        if let Some(b) = &frame.bars {
            // A bar per rod cell: its axial force (compression positive, kN) at its depth.
            let force: Vec<f32> = b.rod_force.iter().map(|f| f / 1e3).collect();
            let depth: Vec<f32> = (0..force.len())
                .map(|k| ((k as f64 + 0.5) * b.dx) as f32)
                .collect();
            self.rec.log(
                PATH_AXIAL_FORCE,
                &rerun::BarChart::new(force.as_slice())
                    .with_abscissa(depth.as_slice())
                    .with_color([0, 200, 200]),
            )?;
            self.rec
                .log(PATH_HAMMER_GAP, &rerun::Scalars::single(b.hammer_gap))?;
        }
        self.rec
            .log(PATH_COLOR_SCALE, &rerun::Scalars::single(f64::from(scale)))
    }

    /// Chamber outline and rod.
    fn geometry_log(&self, g: &Geometry) -> LogResult {
        let circle = |r: f64, z: f64| -> Vec<[f32; 3]> {
            let (r, z) = (r as f32, z as f32);
            (0..=CIRCLE_SEGMENTS)
                .map(|i| {
                    let a = i as f32 / CIRCLE_SEGMENTS as f32 * std::f32::consts::TAU;
                    [r * a.cos(), r * a.sin(), z]
                })
                .collect()
        };
        let mut strips = Vec::new();
        for wall in &g.walls {
            match *wall {
                // Its rims are drawn by the plates that close it.
                WallOutline::Tube {
                    radius,
                    z_bottom,
                    z_top,
                } => {
                    let (r, zb, zt) = (radius as f32, z_bottom as f32, z_top as f32);
                    for i in 0..VERTICALS {
                        let a = i as f32 / VERTICALS as f32 * std::f32::consts::TAU;
                        let (x, y) = (r * a.cos(), r * a.sin());
                        strips.push(vec![[x, y, zb], [x, y, zt]]);
                    }
                }
                WallOutline::Plate { z, radius, hole } => {
                    strips.push(circle(radius, z));
                    if hole > 0.0 {
                        strips.push(circle(hole, z));
                    }
                }
            }
        }
        self.rec.log(
            PATH_CHAMBER,
            &rerun::LineStrips3D::new(strips)
                .with_colors([[150, 150, 150]])
                .with_radii([rerun::Radius::new_ui_points(1.0)]),
        )?;

        match g.rod {
            Some((tip, rod_radius)) => {
                // Show the rod from the tip to some way above the top wall (it is ~10 m long).
                let top = g.z_top() + 0.4 * (g.z_top() - g.z_bottom());
                let length = (top - tip).max(0.0) as f32;
                let center = [0.0, 0.0, tip as f32 + 0.5 * length];
                self.rec.log(
                    PATH_ROD,
                    &rerun::Cylinders3D::from_lengths_and_radii([length], [rod_radius as f32])
                        .with_centers([center])
                        .with_colors([[200, 60, 60]])
                        .with_fill_mode(rerun::components::FillMode::Solid),
                )
            }
            None => self.rec.log(PATH_ROD, &rerun::Clear::flat()),
        }
    }
}

const CIRCLE_SEGMENTS: usize = 64;
const VERTICALS: usize = 8;

/// Walls or rod moved by more than 10 µm (or the rod appeared or went).
fn geometry_moved(a: &Geometry, b: &Geometry) -> bool {
    a.moved(b, 1e-5)
}

/// Top of the colour scale: the 99th percentile of the frame's scalars, so one outlier
/// does not wash out the rest. Per frame, so each frame shows its own spatial pattern;
/// the scale itself is plotted.
fn color_scale(scalars: &[f32]) -> f32 {
    let mut v: Vec<f32> = scalars
        .iter()
        .copied()
        .filter(|s| s.is_finite())
        .map(f32::abs)
        .collect();
    if v.is_empty() {
        return 0.0;
    }
    let k = ((v.len() - 1) as f64 * 0.99).round() as usize;
    let (_, p, _) = v.select_nth_unstable_by(k, f32::total_cmp);
    *p
}

/// A viridis-like ramp over [0, 1] (clamped).
pub fn colormap(t: f32) -> [u8; 3] {
    const STOPS: [[f32; 3]; 6] = [
        [68.0, 1.0, 84.0],
        [65.0, 68.0, 135.0],
        [42.0, 120.0, 142.0],
        [34.0, 168.0, 132.0],
        [122.0, 209.0, 81.0],
        [253.0, 231.0, 37.0],
    ];
    let t = if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let x = t * (STOPS.len() - 1) as f32;
    let i = (x.floor() as usize).min(STOPS.len() - 2);
    let f = x - i as f32;
    let (a, b) = (STOPS[i], STOPS[i + 1]);
    let mix = |k: usize| (a[k] + f * (b[k] - a[k])).round() as u8;
    [mix(0), mix(1), mix(2)]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn colormap_ends_and_clamps() {
        assert_eq!(colormap(0.0), [68, 1, 84]);
        assert_eq!(colormap(1.0), [253, 231, 37]);
        assert_eq!(colormap(-3.0), colormap(0.0));
        assert_eq!(colormap(7.0), colormap(1.0));
        assert_eq!(colormap(f32::NAN), colormap(0.0));
    }

    #[test]
    fn color_scale_ignores_outliers_and_nan() {
        let mut v: Vec<f32> = (0..=100).map(|i| i as f32).collect();
        v.push(1e9);
        v.push(f32::NAN);
        assert!(color_scale(&v) <= 100.0);
        assert_eq!(color_scale(&[]), 0.0);
    }

    #[test]
    fn grpc_urls() {
        assert_eq!(
            grpc_url(Some("1.2.3.4:9000")),
            "rerun+http://1.2.3.4:9000/proxy"
        );
        assert_eq!(
            grpc_url(Some("rerun+http://h:1/proxy")),
            "rerun+http://h:1/proxy"
        );
        assert!(grpc_url(None).starts_with("rerun+http://127.0.0.1:"));
    }

    #[test]
    fn request_from_record() {
        let r = Record {
            every_steps: 0,
            ..Record::default()
        };
        let q = frame_request(&r);
        assert_eq!(q.every_steps, 1);
        assert_eq!(q.subset, r.subset);
        assert_eq!(q.color_by, r.color_by);
    }
}
