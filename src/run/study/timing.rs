//! Where a study's time went: wall time, steps and particle-steps per second per phase
//! (preparation, installation, seating, the blows' dynamic and settling stages), summed over
//! the work the study's runs did themselves (states loaded from checkpoints cost nothing).

use super::CaseResult;
use crate::protocol::summary::Summary;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// One phase's share of a study.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct PhaseTime {
    pub phase: String,
    /// Runs of the phase that did work (not loaded from a checkpoint).
    pub runs: usize,
    pub wall_seconds: f64,
    pub steps: u64,
    /// Σ particles × steps.
    pub particle_steps: f64,
}

impl PhaseTime {
    /// This phase's fraction of `total` wall seconds (0 when nothing ran).
    pub fn share(&self, total: f64) -> f64 {
        if total > 0.0 {
            self.wall_seconds / total
        } else {
            0.0
        }
    }

    pub fn rate(&self) -> f64 {
        if self.wall_seconds > 0.0 {
            self.particle_steps / self.wall_seconds
        } else {
            0.0
        }
    }
}

const PHASES: [&str; 5] = [
    "preparation",
    "installation",
    "seating",
    "dynamic",
    "settling",
];

/// Sum the phases over run summaries (case runs and `--prepare` runs alike).
pub fn phase_times<'a>(summaries: impl IntoIterator<Item = &'a Summary>) -> Vec<PhaseTime> {
    let mut out: Vec<PhaseTime> = PHASES
        .iter()
        .map(|&p| PhaseTime {
            phase: p.into(),
            ..Default::default()
        })
        .collect();
    for s in summaries {
        let n = s.particles as f64;
        let mut add = |k: usize, wall: f64, steps: u64| {
            let t = &mut out[k];
            t.runs += 1;
            t.wall_seconds += wall;
            t.steps += steps;
            t.particle_steps += n * steps as f64;
        };
        if !s.specimen.from_checkpoint {
            add(0, s.specimen.wall_seconds, s.specimen.steps);
        }
        if let Some(i) = s.install.as_ref().filter(|i| !i.from_checkpoint) {
            add(1, i.wall_seconds, i.steps);
        }
        if let Some(seat) = s.seating.as_ref().filter(|x| !x.from_checkpoint) {
            add(2, seat.wall_seconds, seat.steps);
        }
        for b in &s.blows {
            add(
                3,
                b.wall_seconds - b.settling_wall_seconds,
                b.steps - b.settling_steps,
            );
            if b.settling_steps > 0 {
                add(4, b.settling_wall_seconds, b.settling_steps);
            }
        }
    }
    out
}

/// `timing.csv`: a row per phase, then the total.
pub fn timing_csv(times: &[PhaseTime]) -> String {
    let total: f64 = times.iter().map(|t| t.wall_seconds).sum();
    let mut s = String::from("phase,runs,wall_seconds,share,steps,particle_steps_per_second\n");
    for t in times {
        s += &format!(
            "{},{},{:.1},{:.3},{},{:.0}\n",
            t.phase,
            t.runs,
            t.wall_seconds,
            t.share(total),
            t.steps,
            t.rate()
        );
    }
    let steps: u64 = times.iter().map(|t| t.steps).sum();
    let ps: f64 = times.iter().map(|t| t.particle_steps).sum();
    s += &format!(
        "total,,{total:.1},1.000,{steps},{:.0}\n",
        if total > 0.0 { ps / total } else { 0.0 }
    );
    s
}

/// The same as an aligned table for the terminal.
pub fn timing_table(times: &[PhaseTime]) -> String {
    let total: f64 = times.iter().map(|t| t.wall_seconds).sum();
    let mut s = format!(
        "{:<13} {:>5} {:>10} {:>6} {:>10} {:>14}\n",
        "phase", "runs", "wall s", "share", "steps", "M p-steps/s"
    );
    for t in times.iter().filter(|t| t.runs > 0) {
        s += &format!(
            "{:<13} {:>5} {:>10.1} {:>5.1}% {:>10} {:>14.2}\n",
            t.phase,
            t.runs,
            t.wall_seconds,
            100.0 * t.share(total),
            t.steps,
            t.rate() / 1e6
        );
    }
    s
}

/// Where `study --prepare K` leaves the summary of the specimen and installation it made.
pub fn specimen_file(dir: &Path, k: usize) -> PathBuf {
    dir.join("specimens").join(format!("specimen-{k}.json"))
}

/// The summaries `--prepare` runs left in `dir/specimens/` (none is fine).
pub fn read_specimens(dir: &Path) -> anyhow::Result<Vec<Summary>> {
    let folder = dir.join("specimens");
    let Ok(entries) = std::fs::read_dir(&folder) else {
        return Ok(Vec::new());
    };
    let mut out = Vec::new();
    for e in entries {
        let path = e?.path();
        if path.extension().is_some_and(|x| x == "json") {
            let text = std::fs::read_to_string(&path)?;
            out.push(
                serde_json::from_str(&text)
                    .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?,
            );
        }
    }
    Ok(out)
}

/// The phases of a study's case runs and `--prepare` runs.
pub fn study_times(dir: &Path, cases: &[CaseResult]) -> anyhow::Result<Vec<PhaseTime>> {
    let specimens = read_specimens(dir)?;
    Ok(phase_times(
        specimens.iter().chain(cases.iter().map(|c| &c.summary)),
    ))
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::protocol::summary::{InstallSummary, SeatingSummary, SpecimenSummary};

    #[test]
    fn phases_sum_only_the_work_done_and_split_the_blow() {
        let made = Summary {
            particles: 1000,
            specimen: SpecimenSummary {
                wall_seconds: 10.0,
                steps: 2000,
                ..Default::default()
            },
            install: Some(InstallSummary {
                wall_seconds: 4.0,
                steps: 1000,
                ..Default::default()
            }),
            seating: Some(SeatingSummary {
                wall_seconds: 1.0,
                steps: 100,
                ..Default::default()
            }),
            ..Default::default()
        };
        let mut loaded = Summary {
            particles: 1000,
            specimen: SpecimenSummary {
                from_checkpoint: true,
                wall_seconds: 0.5,
                ..Default::default()
            },
            install: Some(InstallSummary {
                from_checkpoint: true,
                ..Default::default()
            }),
            seating: Some(SeatingSummary {
                from_checkpoint: true,
                ..Default::default()
            }),
            ..Default::default()
        };
        let mut blow = crate::protocol::measures::BlowResult {
            steps: 300,
            wall_seconds: 3.0,
            settling_steps: 100,
            settling_wall_seconds: 1.0,
            ..crate::protocol::measures::BlowResult::blank()
        };
        loaded.blows.push(blow.clone());
        blow.settling_steps = 0;
        blow.settling_wall_seconds = 0.0;
        loaded.blows.push(blow);
        let t = phase_times([&made, &loaded]);
        let get = |p: &str| t.iter().find(|x| x.phase == p).unwrap().clone();
        assert_eq!(get("preparation").runs, 1);
        assert_eq!(get("preparation").steps, 2000);
        assert_eq!(get("installation").wall_seconds, 4.0);
        assert_eq!(get("seating").runs, 1);
        // Two blows: 200 + 300 dynamic steps, one settling stage of 100.
        assert_eq!(get("dynamic").steps, 500);
        assert_eq!(get("dynamic").wall_seconds, 5.0);
        assert_eq!(get("settling").runs, 1);
        assert_eq!(get("settling").rate(), 1000.0 * 100.0 / 1.0);
        let csv = timing_csv(&t);
        assert!(csv
            .lines()
            .last()
            .unwrap()
            .starts_with("total,,21.0,1.000,3700,"));
    }
}
