//! Sinks for the non-interactive modes: progress with ETA on stderr, and the results
//! writer that keeps `summary.json` current (so an interrupted run leaves it readable).

use crate::protocol::events::{EventSink, SimEvent};
use crate::protocol::summary::{write_json, Summary};
use std::io::Write;
use std::path::{Path, PathBuf};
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

/// Writes `summary.json` (atomically) after every blow and at the end, and every blow's
/// time series to `blows.csv` (flushed at each blow's end, so an interrupted run keeps the
/// finished blows whole).
pub struct ResultsWriter {
    path: PathBuf,
    series_path: PathBuf,
    series: Option<std::io::BufWriter<std::fs::File>>,
    blows: Vec<crate::protocol::events::BlowResult>,
    preset: String,
}

/// Header of `blows.csv`: SI units, downwards positive for force, velocity and penetration.
/// Between `t_s` and `unbalanced` the columns are [`BlowSample::quantities`](crate::protocol::events::BlowSample::quantities);
/// the force and velocity at the rod's top follow.
pub const SERIES_HEADER: &str = "blow,t_s,f_drv_N,f_soil_N,velocity_m_s,penetration_m,w_h_J,u_r_J,e_blow_J,input_J,kinetic_J,strain_J,slip_J,damping_J,wall_work_J,residual_J,unbalanced,f_top_N,v_top_m_s";

impl ResultsWriter {
    pub fn new(dir: &Path, preset: &str) -> std::io::Result<Self> {
        std::fs::create_dir_all(dir)?;
        Ok(ResultsWriter {
            path: dir.join("summary.json"),
            series_path: dir.join("blows.csv"),
            series: None,
            blows: Vec::new(),
            preset: preset.into(),
        })
    }

    fn sample(&mut self, s: &crate::protocol::events::BlowSample) -> std::io::Result<()> {
        let f = match &mut self.series {
            Some(f) => f,
            None => {
                let mut f = std::io::BufWriter::new(std::fs::File::create(&self.series_path)?);
                writeln!(f, "{SERIES_HEADER}")?;
                self.series.insert(f)
            }
        };
        write!(f, "{},{:e}", s.blow, s.t)?;
        for v in s.quantities() {
            write!(f, ",{v:e}")?;
        }
        writeln!(f, ",{:e},{:e},{:e}", s.unbalanced, s.f_top, s.v_top)
    }

    fn flush_series(&mut self) -> std::io::Result<()> {
        self.series.as_mut().map_or(Ok(()), |f| f.flush())
    }
}

impl EventSink for ResultsWriter {
    fn event(&mut self, e: &SimEvent) {
        let r = match e {
            SimEvent::Sample(s) => self.sample(s),
            SimEvent::BlowDone(b) => {
                self.blows.push(b.as_ref().clone());
                let _ = self.flush_series();
                let partial = Summary {
                    preset: self.preset.clone(),
                    blows: self.blows.clone(),
                    ..Default::default()
                };
                write_json(&self.path, &partial)
            }
            SimEvent::Finished(s) => {
                let _ = self.flush_series();
                write_json(&self.path, s.as_ref())
            }
            _ => Ok(()),
        };
        if let Err(err) = r {
            eprintln!("could not write {}: {err}", self.path.display());
        }
    }
}
