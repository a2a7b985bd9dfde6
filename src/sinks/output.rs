//! Sinks for the non-interactive modes: progress with ETA on stderr, and the results
//! writer that keeps `summary.json` and `blows.csv` current and whole (so an interrupted run
//! leaves them readable).

use crate::protocol::events::{EventSink, SimEvent};
use crate::protocol::series::{self, BLOW_SERIES};
use crate::protocol::summary::{write_atomic, write_json, Summary};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::Instant;

/// Prints phases, log lines and a progress line (at most twice a second) to stderr.
pub struct StderrProgress {
    last: Option<Instant>,
    quiet: bool,
    /// Put before every line (which job of a parallel study wrote it).
    prefix: String,
}

impl StderrProgress {
    pub fn new(quiet: bool) -> Self {
        StderrProgress {
            last: None,
            quiet,
            prefix: String::new(),
        }
    }

    /// Phase and log lines only, each after `prefix`: one of several runs sharing stderr.
    pub fn labelled(prefix: String) -> Self {
        StderrProgress {
            prefix,
            ..Self::new(true)
        }
    }
}

fn fmt_eta(s: Option<f64>) -> String {
    match s {
        Some(s) if s.is_finite() && s < 360_000.0 => {
            let s = s.round() as u64;
            format!("{}:{:02}:{:02}", s / 3600, (s / 60) % 60, s % 60)
        }
        _ => "--:--:--".into(),
    }
}

impl EventSink for StderrProgress {
    fn event(&mut self, e: &SimEvent) {
        let mut err = std::io::stderr().lock();
        match e {
            SimEvent::PhaseStarted { phase, sim_time } => {
                let _ = writeln!(
                    err,
                    "{}[{:>9.4} s] {} started",
                    self.prefix,
                    sim_time,
                    phase.label()
                );
            }
            SimEvent::Log(line) => {
                let _ = writeln!(err, "{}  {line}", self.prefix);
            }
            SimEvent::BlowDone(b) => {
                let _ = writeln!(err, "{}  {}", self.prefix, b.describe());
            }
            SimEvent::Progress(p)
                if !self.quiet && self.last.is_none_or(|t| t.elapsed().as_secs_f64() >= 0.5) =>
            {
                self.last = Some(Instant::now());
                let _ = writeln!(
                        err,
                        "  {:>5.1}%  ETA {}  {:<16} step {:>9}  dt {:.2e} s  σ {:.1}/{:.1}/{:.1} kPa  unbal {:.3}  {:.2} M p-steps/s",
                        p.fraction * 100.0,
                        fmt_eta(p.eta_seconds),
                        p.phase.label(),
                        p.step,
                        p.dt,
                        p.wall_stress[0] / 1e3,
                        p.wall_stress[1] / 1e3,
                        p.wall_stress[2] / 1e3,
                        p.unbalanced,
                        p.particle_steps_per_second / 1e6
                    );
            }
            _ => {}
        }
    }
}

/// Writes `summary.json` after every blow and at the end, and every blow's time series to
/// `blows.csv` at each blow's end, both atomically (a temporary renamed into place): an
/// interrupted run, or one on a full disk, keeps the last whole files and no half-written
/// one. A blow's rows wait in memory until their file is written, so a write that failed is
/// made again at the next blow once there is room.
pub struct ResultsWriter {
    path: PathBuf,
    series_path: PathBuf,
    /// Rows not yet in `blows.csv`.
    pending: Vec<u8>,
    /// Whether this run has written `blows.csv` (a file left by an earlier run is replaced).
    series_written: bool,
    blows: Vec<crate::protocol::events::BlowResult>,
    preset: String,
    failure: WriteFailure,
}

/// The first write a [`ResultsWriter`] could not make (the message names the file),
/// readable by the caller after the run.
#[derive(Debug, Clone, Default)]
pub struct WriteFailure(Arc<Mutex<Option<String>>>);

impl WriteFailure {
    /// The first failure, if any.
    pub fn get(&self) -> Option<String> {
        self.0.lock().map_or(None, |f| f.clone())
    }

    fn set(&self, message: String) {
        if let Ok(mut f) = self.0.lock() {
            f.get_or_insert(message);
        }
    }
}

impl ResultsWriter {
    pub fn new(dir: &Path, preset: &str) -> std::io::Result<Self> {
        std::fs::create_dir_all(dir)?;
        Ok(ResultsWriter {
            path: dir.join("summary.json"),
            series_path: dir.join("blows.csv"),
            pending: Vec::new(),
            series_written: false,
            blows: Vec::new(),
            preset: preset.into(),
            failure: WriteFailure::default(),
        })
    }

    /// Where the first failed write is reported.
    pub fn failure(&self) -> WriteFailure {
        self.failure.clone()
    }

    fn sample(&mut self, s: &crate::protocol::events::BlowSample) {
        let f = &mut self.pending;
        let _ = write!(f, "{},{:e}", s.blow, s.t);
        for q in &BLOW_SERIES {
            let _ = write!(f, ",{:e}", (q.get)(s));
        }
        let _ = writeln!(f);
    }

    /// `blows.csv` with the pending rows added, written whole beside the old one.
    fn write_series(&mut self) -> std::io::Result<()> {
        if self.pending.is_empty() {
            return Ok(());
        }
        let mut text = match std::fs::read(&self.series_path) {
            Ok(t) if self.series_written => t,
            Ok(_) => format!("{}\n", series::header()).into_bytes(),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound && !self.series_written => {
                format!("{}\n", series::header()).into_bytes()
            }
            Err(e) => {
                return Err(std::io::Error::new(
                    e.kind(),
                    format!("{}: {e}", self.series_path.display()),
                ))
            }
        };
        text.extend_from_slice(&self.pending);
        write_atomic(&self.series_path, &text)?;
        self.pending.clear();
        self.series_written = true;
        Ok(())
    }

    fn report(&self, r: std::io::Result<()>) {
        if let Err(err) = r {
            let message = format!("could not write {err}");
            eprintln!("{message}");
            self.failure.set(message);
        }
    }
}

impl EventSink for ResultsWriter {
    fn event(&mut self, e: &SimEvent) {
        match e {
            SimEvent::Sample(s) => self.sample(s),
            SimEvent::BlowDone(b) => {
                self.blows.push(b.as_ref().clone());
                let r = self.write_series();
                self.report(r);
                let partial = Summary {
                    preset: self.preset.clone(),
                    blows: self.blows.clone(),
                    ..Default::default()
                };
                self.report(write_json(&self.path, &partial));
            }
            SimEvent::Finished(s) => {
                let r = self.write_series();
                self.report(r);
                self.report(write_json(&self.path, s.as_ref()));
            }
            _ => {}
        }
    }
}
