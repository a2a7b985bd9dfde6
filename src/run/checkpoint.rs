//! Checkpoints of prepared specimens and installed rods: a versioned binary file with the
//! preset hash and seed in its header and a SHA-256 of its payload. A file whose header,
//! hash, seed or checksum does not match is refused with the reason (and the caller
//! regenerates it), never silently used.

use crate::model::preset::Preset;
use crate::protocol::summary::write_atomic;
use crate::sim::world::{StateMismatch, World, WorldState};
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use std::path::{Path, PathBuf};

const MAGIC: &[u8] = b"SPT-VCC checkpoint\n";
/// Where checkpoints go unless a command is given `--checkpoints DIR`.
pub const DEFAULT_DIR: &str = "results/checkpoints";

/// Bump when the payload layout or the physics that produced it changes.
pub const VERSION: u32 = 5;

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
struct Header {
    version: u32,
    kind: String,
    hash: String,
    seed: u64,
    payload_sha256: String,
    payload_len: u64,
}

/// What a checkpoint holds besides the world state.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Payload {
    pub state: WorldState,
    /// Chamber summary numbers measured when it was saved (JSON, free form).
    pub info: String,
}

/// The states a run checkpoints, each keyed by the hash of the preset fields that shape it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// The prepared specimen ([`Preset::specimen_hash`]).
    Specimen,
    /// The installed rod, with its push figures ([`Preset::install_hash`]).
    Installed,
    /// The rod seated under its weight ([`Preset::seating_hash`]).
    Seated,
}

impl Kind {
    /// The name in the file name and the header.
    pub fn name(self) -> &'static str {
        match self {
            Kind::Specimen => "specimen",
            Kind::Installed => "installed",
            Kind::Seated => "seated",
        }
    }

    fn hash(self, p: &Preset) -> String {
        match self {
            Kind::Specimen => p.specimen_hash(),
            Kind::Installed => p.install_hash(),
            Kind::Seated => p.seating_hash(),
        }
    }
}

/// One checkpoint of a preset: its kind, the hash and seed it must match, and its file.
#[derive(Debug, Clone, PartialEq)]
pub struct Key {
    pub kind: Kind,
    pub hash: String,
    pub seed: u64,
    /// Named by kind and hash alone, so presets that differ only in their blows or sweep
    /// (`quick`, `quick-energy`, `quick-rod-length`) share one specimen and one installed state.
    pub file: PathBuf,
}

impl Key {
    /// `p`'s checkpoint of `kind` in `dir`.
    pub fn new(kind: Kind, p: &Preset, dir: &Path) -> Key {
        let hash = kind.hash(p);
        Key {
            kind,
            file: dir.join(format!(
                "{}-{}.ckpt",
                kind.name(),
                &hash[..24.min(hash.len())]
            )),
            hash,
            seed: p.seed,
        }
    }

    /// Restore `w` from this checkpoint: `Ok(Some(info))` when loaded, `Ok(None)` when there
    /// is no file, `Err(reason)` when there is one that must not be used (corrupt, from
    /// another preset or seed, or a state of another scene).
    pub fn restore(&self, w: &mut World) -> Result<Option<String>, Refused> {
        match load(&self.file, self.kind, &self.hash, self.seed)? {
            Some(payload) => {
                w.import_state(payload.state)?;
                Ok(Some(payload.info))
            }
            None => Ok(None),
        }
    }

    /// Like [`Key::restore`], with a missing file an error too (for tools that start from a
    /// state a run has made).
    pub fn restore_existing(&self, w: &mut World) -> anyhow::Result<String> {
        self.restore(w)
            .map_err(|e| anyhow::anyhow!("checkpoint {}: {e}", self.file.display()))?
            .ok_or_else(|| {
                anyhow::anyhow!(
                    "no {} checkpoint at {}",
                    self.kind.name(),
                    self.file.display()
                )
            })
    }

    /// Save `w`'s state with `info`, atomically: a reader sees a whole checkpoint or none.
    pub fn store(&self, w: &mut World, info: String) -> std::io::Result<()> {
        let payload = Payload {
            state: w.export_state(),
            info,
        };
        save(&self.file, self.kind, &self.hash, self.seed, &payload)
    }
}

fn sha(bytes: &[u8]) -> String {
    Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// Write atomically ([`write_atomic`]: a temporary of the writer's own, then a rename), so
/// that tasks of a study saving the same state at once never write into one file, and a
/// reader, or a run after a full disk, sees a whole checkpoint or none.
fn save(file: &Path, kind: Kind, hash: &str, seed: u64, payload: &Payload) -> std::io::Result<()> {
    let body = bincode::serialize(payload).map_err(std::io::Error::other)?;
    let header = Header {
        version: VERSION,
        kind: kind.name().into(),
        hash: hash.into(),
        seed,
        payload_sha256: sha(&body),
        payload_len: body.len() as u64,
    };
    let head = serde_json::to_string(&header).map_err(std::io::Error::other)?;
    if let Some(d) = file.parent() {
        std::fs::create_dir_all(d)?;
    }
    let mut bytes = Vec::with_capacity(MAGIC.len() + head.len() + 1 + body.len());
    bytes.extend_from_slice(MAGIC);
    bytes.extend_from_slice(head.as_bytes());
    bytes.push(b'\n');
    bytes.extend_from_slice(&body);
    write_atomic(file, &bytes)
}

/// Why a checkpoint file is not used (the caller makes the state anew).
#[derive(Debug, thiserror::Error)]
pub enum Refused {
    #[error("cannot read: {0}")]
    Unreadable(std::io::Error),
    #[error("not a spt-vcc checkpoint (bad magic)")]
    BadMagic,
    #[error("truncated header")]
    TruncatedHeader,
    #[error("corrupt header: {0}")]
    CorruptHeader(serde_json::Error),
    #[error("format version {0} (this build reads {VERSION})")]
    Version(u32),
    #[error("holds a '{found}' state, expected '{expected}'")]
    Kind { found: String, expected: String },
    #[error("made from a different preset (hash mismatch)")]
    Hash,
    #[error("made with seed {found}, expected {expected}")]
    Seed { found: u64, expected: u64 },
    #[error("corrupt payload (checksum mismatch)")]
    Checksum,
    #[error("corrupt payload: {0}")]
    Payload(bincode::Error),
    #[error(transparent)]
    Scene(#[from] StateMismatch),
}

/// Load a checkpoint, checking everything. `Ok(None)` when there is no file; `Err(reason)`
/// when there is one that must not be used.
fn load(file: &Path, kind: Kind, hash: &str, seed: u64) -> Result<Option<Payload>, Refused> {
    let bytes = match std::fs::read(file) {
        Ok(b) => b,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(Refused::Unreadable(e)),
    };
    let rest = bytes.strip_prefix(MAGIC).ok_or(Refused::BadMagic)?;
    let nl = rest
        .iter()
        .position(|&b| b == b'\n')
        .ok_or(Refused::TruncatedHeader)?;
    let header: Header = serde_json::from_slice(&rest[..nl]).map_err(Refused::CorruptHeader)?;
    if header.version != VERSION {
        return Err(Refused::Version(header.version));
    }
    if header.kind != kind.name() {
        return Err(Refused::Kind {
            found: header.kind,
            expected: kind.name().into(),
        });
    }
    if header.hash != hash {
        return Err(Refused::Hash);
    }
    if header.seed != seed {
        return Err(Refused::Seed {
            found: header.seed,
            expected: seed,
        });
    }
    let body = &rest[nl + 1..];
    if body.len() as u64 != header.payload_len || sha(body) != header.payload_sha256 {
        return Err(Refused::Checksum);
    }
    bincode::deserialize(body)
        .map(Some)
        .map_err(Refused::Payload)
}
