//! Output folders checked before any work: each must be a folder this process can write
//! (or one it can create), and the filesystems must have room for what the run plans to
//! write there. Nothing is created: the check writes a probe file and removes it.

use std::collections::BTreeMap;
use std::os::unix::fs::MetadataExt;
use std::path::{Path, PathBuf};

/// A folder a run will write into and how much it plans to write there.
#[derive(Debug, Clone, PartialEq)]
pub struct Planned {
    pub dir: PathBuf,
    /// Bytes the run may write into it at most.
    pub bytes: u64,
    /// What goes there, for the message (`results`, `checkpoints`).
    pub what: &'static str,
    /// Whether missing parent folders are made (a default folder such as `results/tiny`);
    /// otherwise the folder's parent must exist (a folder given on the command line).
    pub create_parents: bool,
}

/// Why an output folder cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    #[error("{what} folder {dir}: its parent folder {parent} does not exist")]
    MissingParent {
        what: &'static str,
        dir: PathBuf,
        parent: PathBuf,
    },
    #[error("{what} folder {dir}: {path} is not a folder")]
    NotAFolder {
        what: &'static str,
        dir: PathBuf,
        path: PathBuf,
    },
    #[error("{what} folder {dir}: cannot write in {path}: {source}")]
    Unwritable {
        what: &'static str,
        dir: PathBuf,
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{dirs}: the run plans to write {needed} there, but its filesystem has {free} free")]
    NoSpace {
        dirs: String,
        needed: String,
        free: String,
    },
}

/// The folder or, if it does not exist yet, the nearest existing folder above it (the one
/// that will hold it), with whether it is the folder itself.
fn existing(p: &Planned) -> Result<PathBuf, OutputError> {
    let dir = if p.dir.as_os_str().is_empty() {
        Path::new(".")
    } else {
        &p.dir
    };
    let mut at = dir.to_path_buf();
    loop {
        match std::fs::metadata(&at) {
            Ok(m) if m.is_dir() => return Ok(at),
            Ok(_) => {
                return Err(OutputError::NotAFolder {
                    what: p.what,
                    dir: p.dir.clone(),
                    path: at,
                })
            }
            Err(_) => {}
        }
        let parent = match at.parent() {
            Some(q) if q.as_os_str().is_empty() => PathBuf::from("."),
            Some(q) => q.to_path_buf(),
            None => return Ok(at),
        };
        if at.as_path() == dir && !p.create_parents && std::fs::metadata(&parent).is_err() {
            return Err(OutputError::MissingParent {
                what: p.what,
                dir: p.dir.clone(),
                parent,
            });
        }
        at = parent;
    }
}

/// Write and remove a probe file in `dir`: permission bits alone do not say whether a
/// write succeeds (a read-only mount, a superuser, ACLs).
fn probe(p: &Planned, dir: &Path) -> Result<(), OutputError> {
    let file = dir.join(format!(".spt-vcc-probe-{}", std::process::id()));
    let r = std::fs::write(&file, b"probe");
    let _ = std::fs::remove_file(&file);
    r.map_err(|source| OutputError::Unwritable {
        what: p.what,
        dir: p.dir.clone(),
        path: dir.to_path_buf(),
        source,
    })
}

/// Free bytes for this user on the filesystem holding `dir`.
fn free_bytes(dir: &Path) -> Option<u64> {
    use std::os::unix::ffi::OsStrExt;
    let c = std::ffi::CString::new(dir.as_os_str().as_bytes()).ok()?;
    // SAFETY: statvfs is plain old data, for which all zeroes is a valid value.
    let mut s: libc::statvfs = unsafe { std::mem::zeroed() };
    // SAFETY: `c` is a valid NUL-terminated path and `s` a writable statvfs.
    if unsafe { libc::statvfs(c.as_ptr(), &mut s) } != 0 {
        return None;
    }
    // The field types differ between platforms (u32 on some, u64 on others).
    #[allow(clippy::unnecessary_cast)]
    let (blocks, size) = (s.f_bavail as u64, s.f_frsize as u64);
    Some(blocks.saturating_mul(size))
}

/// Check every planned folder: writable (or creatable under a writable folder), and room on
/// each filesystem for everything planned on it. Creates nothing.
pub fn check(planned: &[Planned]) -> Result<(), OutputError> {
    // Per filesystem: the folders on it, the bytes planned and the free bytes.
    let mut by_fs: BTreeMap<u64, (Vec<String>, u64, Option<u64>)> = BTreeMap::new();
    for p in planned {
        let at = existing(p)?;
        probe(p, &at)?;
        let dev = std::fs::metadata(&at).map(|m| m.dev()).unwrap_or(0);
        let e = by_fs
            .entry(dev)
            .or_insert_with(|| (Vec::new(), 0, free_bytes(&at)));
        e.0.push(format!("{} folder {}", p.what, p.dir.display()));
        e.1 = e.1.saturating_add(p.bytes);
    }
    for (dirs, needed, free) in by_fs.into_values() {
        if let Some(free) = free {
            if needed > free {
                return Err(OutputError::NoSpace {
                    dirs: dirs.join(" and "),
                    needed: crate::model::estimate::bytes(needed as f64),
                    free: crate::model::estimate::bytes(free as f64),
                });
            }
        }
    }
    Ok(())
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn plan(dir: PathBuf, bytes: u64, create_parents: bool) -> Planned {
        Planned {
            dir,
            bytes,
            what: "results",
            create_parents,
        }
    }

    #[test]
    fn a_new_folder_under_a_writable_one_passes_and_nothing_is_created() {
        let t = tempfile::tempdir().unwrap();
        check(&[plan(t.path().join("out"), 1000, false)]).unwrap();
        check(&[plan(t.path().join("a/b/c"), 1000, true)]).unwrap();
        assert_eq!(std::fs::read_dir(t.path()).unwrap().count(), 0);
    }

    #[test]
    fn a_missing_parent_is_refused_unless_parents_are_made() {
        let t = tempfile::tempdir().unwrap();
        let dir = t.path().join("missing/out");
        let e = check(&[plan(dir.clone(), 1, false)]).unwrap_err();
        assert!(matches!(e, OutputError::MissingParent { .. }), "{e}");
        assert!(e
            .to_string()
            .contains(&t.path().join("missing").display().to_string()));
    }

    #[test]
    fn a_file_in_the_way_is_refused() {
        let t = tempfile::tempdir().unwrap();
        std::fs::write(t.path().join("f"), b"").unwrap();
        let e = check(&[plan(t.path().join("f/out"), 1, true)]).unwrap_err();
        assert!(matches!(e, OutputError::NotAFolder { .. }), "{e}");
    }

    #[test]
    fn more_than_the_free_space_is_refused_with_both_figures() {
        let t = tempfile::tempdir().unwrap();
        let free = free_bytes(t.path()).unwrap();
        // Two folders on one filesystem, each within the free space, together above it (by
        // a margin other writers on the machine do not move).
        let half = free / 100 * 51;
        let e = check(&[
            plan(t.path().join("a"), half, false),
            plan(t.path().join("b"), half, false),
        ])
        .unwrap_err();
        assert!(matches!(e, OutputError::NoSpace { .. }), "{e}");
        assert!(e.to_string().contains("free"), "{e}");
        check(&[plan(t.path().join("a"), half, false)]).unwrap();
    }
}
