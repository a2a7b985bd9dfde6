//! `summary.json`: what a run measured. Written by the results writer; read by tests,
//! `study --collect` and scripts.

use crate::protocol::measures::BlowResult;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The prepared specimen.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, Default)]
pub struct SpecimenSummary {
    /// Bulk porosity inside the walls.
    pub porosity: f64,
    /// Wall stresses, Pa.
    pub stress_top: f64,
    pub stress_bottom: f64,
    pub stress_lateral: f64,
    /// Mean contacts per particle (particle–particle contacts counted at both ends).
    pub coordination: f64,
    /// Chamber as prepared, m.
    pub radius: f64,
    pub height: f64,
    /// Whether the specimen came from a checkpoint.
    pub from_checkpoint: bool,
    /// Wall seconds spent preparing (0 when loaded).
    pub wall_seconds: f64,
    /// Steps the preparation took in this run (0 when loaded).
    #[serde(default)]
    pub steps: u64,
}

/// The installed rod.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, Default)]
pub struct InstallSummary {
    /// Tip height above the bottom, m.
    pub tip_z: f64,
    /// Tip depth below the top wall, m.
    pub depth: f64,
    /// Soil force on the rod at equilibrium, N.
    pub soil_force: f64,
    /// Soil resistance while pushing: largest, and mean over the last quarter, N (0 when
    /// loaded from a checkpoint). Below the rod's weight m_r g, the rod sinks under it.
    pub push_force_max: f64,
    pub push_force_final: f64,
    /// Where the push met its capacity (`install.max_force`), if it did: the rod stopped
    /// short of `install.depth` (SPT refusal), m. Inferred from the depth when loaded from a
    /// checkpoint.
    #[serde(default)]
    pub refusal_depth: Option<f64>,
    /// Largest contact overlap / smaller radius met during the push (not known when loaded
    /// from a checkpoint): the installation's margin to `install.overlap_cap` (by default
    /// `numerics.overlap_cap`).
    #[serde(default)]
    pub max_overlap: Option<f64>,
    /// Density scaling used in this quasi-static phase.
    pub density_scale: f64,
    pub from_checkpoint: bool,
    pub wall_seconds: f64,
    /// Steps the installation took in this run (0 when loaded).
    #[serde(default)]
    pub steps: u64,
}

/// Seating: the rod, freed from the installation's hold, sinks under its own weight at the
/// settling damping until at rest, with the blows' walls.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, Default)]
pub struct SeatingSummary {
    /// Sink relative to the top plate, m.
    pub sink: f64,
    /// Sim time it took, s.
    pub duration: f64,
    /// `rest`, or `max_duration` when the hard stop ended it.
    pub end: Option<crate::protocol::measures::BlowEnd>,
    /// Wall stresses (top, bottom, lateral) at the end, Pa.
    pub stresses: [f64; 3],
    /// Unbalanced-force ratio at the end.
    pub unbalanced: f64,
    pub steps: u64,
    pub wall_seconds: f64,
    /// Whether the seated state came from a checkpoint.
    #[serde(default)]
    pub from_checkpoint: bool,
    /// The pre-blow equilibrium check (`run --check-equilibrium`), if asked for.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub equilibrium: Option<EquilibriumCheck>,
}

/// The seated state with every wall and the rod held, stepped at the blow's damping: an
/// equilibrium keeps its wall stresses.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, Default)]
pub struct EquilibriumCheck {
    /// Sim time held, s.
    pub duration: f64,
    /// Wall stresses (top, bottom, lateral) at the start and at the end, Pa.
    pub start: [f64; 3],
    pub end: [f64; 3],
    /// Largest |σ(t)/σ(0) − 1| over the walls and the duration.
    pub max_relative_change: f64,
}

/// Numbers of the whole run.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, Default)]
pub struct RunStats {
    pub steps: u64,
    pub wall_seconds: f64,
    pub particle_steps_per_second: f64,
    /// Time step of the last blow (or of the last phase), s.
    pub dt: f64,
    /// Particle frames handed to sinks (0 without a sink that wants them).
    pub frames: u64,
    /// Whether the user cancelled.
    pub cancelled: bool,
    /// A numerical failure (non-finite value, overlap beyond the cap), if any.
    pub failure: Option<String>,
}

/// The version of `summary.json`'s layout. Readers of collected results (`report`,
/// `study --collect`) refuse another: a case's N comes from its counted sequence since
/// version 2, from its first blow before.
pub const FORMAT: u32 = 2;

/// `summary.json`.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, Default)]
pub struct Summary {
    /// [`FORMAT`] when written (0: a file from before the field existed).
    #[serde(default)]
    pub format: u32,
    pub preset: String,
    pub seed: u64,
    pub threads: usize,
    pub particles: usize,
    pub specimen: SpecimenSummary,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub install: Option<InstallSummary>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seating: Option<SeatingSummary>,
    pub run: RunStats,
    pub blows: Vec<BlowResult>,
    /// The counted sequence over the blows (None without blows).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sequence: Option<crate::protocol::measures::Sequence>,
}

/// Write JSON atomically: a reader never sees half a file.
pub fn write_json(path: &Path, value: &impl serde::Serialize) -> std::io::Result<()> {
    let text = serde_json::to_string_pretty(value).map_err(std::io::Error::other)?;
    write_atomic(path, (text + "\n").as_bytes())
}

/// How old a temporary of [`write_atomic`] must be to count as left by a killed writer: a
/// writer renames its temporary within seconds of creating it, also on a shared filesystem.
pub const STALE_TEMPORARY_AGE: std::time::Duration = std::time::Duration::from_secs(3600);

/// Remove the temporaries [`write_atomic`] left in `dir` (a writer killed before its rename)
/// that are older than `age`; returns the files removed. Other files are never touched.
pub fn remove_stale_temporaries(dir: &Path, age: std::time::Duration) -> Vec<PathBuf> {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    let now = std::time::SystemTime::now();
    entries
        .filter_map(Result::ok)
        .filter(|e| is_temporary_name(&e.file_name().to_string_lossy()))
        .filter(|e| {
            e.metadata()
                .and_then(|m| m.modified())
                .is_ok_and(|t| now.duration_since(t).is_ok_and(|d| d > age))
        })
        .map(|e| e.path())
        .filter(|p| std::fs::remove_file(p).is_ok())
        .collect()
}

/// Whether `name` is one [`write_atomic`] gives a temporary: `NAME.PID-NANOS.tmp`.
fn is_temporary_name(name: &str) -> bool {
    let Some(stem) = name.strip_suffix(".tmp") else {
        return false;
    };
    let Some((_, tail)) = stem.rsplit_once('.') else {
        return false;
    };
    let Some((pid, stamp)) = tail.split_once('-') else {
        return false;
    };
    !pid.is_empty()
        && !stamp.is_empty()
        && pid.bytes().all(|b| b.is_ascii_digit())
        && stamp.bytes().all(|b| b.is_ascii_digit())
}

/// Write `bytes` to `path` atomically: into a temporary file beside it, named by this
/// writer's process and clock (so writers of one file on one machine or a shared filesystem
/// never share a temporary), synced, then renamed over `path`. A reader sees the old file or
/// the whole new one; a failed write (a full disk) removes its temporary and leaves `path` as
/// it was. The error names `path`.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    use std::io::Write;
    let named =
        |e: std::io::Error| std::io::Error::new(e.kind(), format!("{}: {e}", path.display()));
    let stamp = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos());
    let mut name = path.file_name().unwrap_or_default().to_os_string();
    name.push(format!(".{}-{stamp}.tmp", std::process::id()));
    let tmp = path.with_file_name(name);
    let written = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        if let Some(e) = injected_failure(path) {
            // Half the bytes reach the disk before it is full: the temporary must go.
            f.write_all(&bytes[..bytes.len() / 2])?;
            return Err(e);
        }
        if injected_kill(path) {
            // The process dies with half a temporary written, as under `kill -9` (the exit
            // status a shell gives a SIGKILL; no core file).
            f.write_all(&bytes[..bytes.len() / 2])?;
            let _ = f.sync_all();
            std::process::exit(137);
        }
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if written.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    written.map_err(named)?;
    injected_pause(path);
    // The rename is durable once the folder is synced (best effort: not every filesystem
    // lets a folder be opened for it).
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        if let Ok(d) = std::fs::File::open(dir) {
            let _ = d.sync_all();
        }
    }
    Ok(())
}

/// Test builds only: `SPT_VCC_TEST_ENOSPC=NAME` makes every atomic write of a file whose name
/// contains NAME fail as on a full disk.
#[cfg(feature = "testing")]
fn injected_failure(path: &Path) -> Option<std::io::Error> {
    let pattern = std::env::var("SPT_VCC_TEST_ENOSPC").ok()?;
    name_matches(path, &pattern).then(|| std::io::Error::from_raw_os_error(libc::ENOSPC))
}

/// Test builds only: whether a test hook's NAME pattern (non-empty) is in the file's name.
#[cfg(feature = "testing")]
fn name_matches(path: &Path, pattern: &str) -> bool {
    !pattern.is_empty()
        && path
            .file_name()
            .is_some_and(|n| n.to_string_lossy().contains(pattern))
}

#[cfg(not(feature = "testing"))]
fn injected_failure(_: &Path) -> Option<std::io::Error> {
    None
}

/// Test builds only: `SPT_VCC_TEST_KILL_IN_WRITE=NAME` kills the process halfway through the
/// first atomic write of a file whose name contains NAME.
#[cfg(feature = "testing")]
fn injected_kill(path: &Path) -> bool {
    std::env::var("SPT_VCC_TEST_KILL_IN_WRITE").is_ok_and(|pattern| name_matches(path, &pattern))
}

#[cfg(not(feature = "testing"))]
fn injected_kill(_: &Path) -> bool {
    false
}

/// Test builds only: `SPT_VCC_TEST_PAUSE_AFTER_WRITE=NAME:SECONDS` holds the writer for that
/// long after each atomic write of a file whose name contains NAME (a slow case after the
/// state it saved, to show who waits on it).
#[cfg(feature = "testing")]
fn injected_pause(path: &Path) {
    let Ok(spec) = std::env::var("SPT_VCC_TEST_PAUSE_AFTER_WRITE") else {
        return;
    };
    let Some((pattern, seconds)) = spec.split_once(':') else {
        return;
    };
    if name_matches(path, pattern) {
        if let Ok(s) = seconds.parse::<f64>() {
            std::thread::sleep(std::time::Duration::from_secs_f64(s));
        }
    }
}

#[cfg(not(feature = "testing"))]
fn injected_pause(_: &Path) {}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn only_old_temporaries_of_write_atomic_are_removed() {
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path();
        let old = std::time::SystemTime::now() - 2 * STALE_TEMPORARY_AGE;
        let make = |name: &str, aged: bool| {
            let f = std::fs::File::create(d.join(name)).unwrap();
            if aged {
                f.set_modified(old).unwrap();
            }
        };
        make("seated-abc.ckpt.4242-1766540000123456789.tmp", true);
        make("seated-abd.ckpt.4243-1766540000123456790.tmp", false);
        // Old, but not a temporary of ours: a user's file and a checkpoint.
        make("notes.tmp", true);
        make("seated-abc.ckpt", true);
        write_atomic(&d.join("summary.json"), b"{}").unwrap();
        let removed = remove_stale_temporaries(d, STALE_TEMPORARY_AGE);
        assert_eq!(
            removed,
            vec![d.join("seated-abc.ckpt.4242-1766540000123456789.tmp")]
        );
        let mut left: Vec<String> = std::fs::read_dir(d)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        left.sort();
        assert_eq!(
            left,
            [
                "notes.tmp",
                "seated-abc.ckpt",
                "seated-abd.ckpt.4243-1766540000123456790.tmp",
                "summary.json"
            ]
        );
    }
}
