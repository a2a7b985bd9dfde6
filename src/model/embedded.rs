//! The presets shipped inside the binary, so `spt-vcc` works from any folder: a preset
//! argument that is not a file is looked up here by name, and the TUI falls back to these
//! when `presets/` is missing.

use crate::model::preset::{Preset, PresetError};
use std::path::{Path, PathBuf};

/// (name, TOML text) of every shipped preset.
pub const PRESETS: &[(&str, &str)] = &[
    ("tiny", include_str!("../../presets/tiny.toml")),
    ("quick", include_str!("../../presets/quick.toml")),
    (
        "quick-energy",
        include_str!("../../presets/quick-energy.toml"),
    ),
    (
        "quick-rod-length",
        include_str!("../../presets/quick-rod-length.toml"),
    ),
    ("paper", include_str!("../../presets/paper.toml")),
    (
        "paper-energy",
        include_str!("../../presets/paper-energy.toml"),
    ),
    (
        "paper-rod-length",
        include_str!("../../presets/paper-rod-length.toml"),
    ),
    (
        "quick-rod-length-wave",
        include_str!("../../presets/quick-rod-length-wave.toml"),
    ),
    (
        "paper-rod-length-wave",
        include_str!("../../presets/paper-rod-length-wave.toml"),
    ),
    (
        "quick-confinement",
        include_str!("../../presets/quick-confinement.toml"),
    ),
    (
        "paper-confinement",
        include_str!("../../presets/paper-confinement.toml"),
    ),
];

/// Load a preset from a file, or, if no such file exists, the shipped preset of that name
/// (`tiny`, `presets/tiny.toml` and `tiny.toml` all find it).
pub fn load(path: &Path, overrides: &[String]) -> Result<Preset, PresetError> {
    if path.exists() {
        return Preset::load(path, overrides);
    }
    let stem = path.file_stem().and_then(|s| s.to_str()).unwrap_or("");
    match PRESETS.iter().find(|(name, _)| *name == stem) {
        Some((name, text)) => Preset::from_toml_str(text, &format!("<embedded {name}>"), overrides),
        None => Preset::load(path, overrides),
    }
}

/// A folder holding the presets: `dir` if it exists, else the shipped ones written to a
/// cache folder.
pub fn presets_dir(dir: &Path) -> std::io::Result<PathBuf> {
    if dir.is_dir() {
        return Ok(dir.to_path_buf());
    }
    let base = std::env::var_os("XDG_CACHE_HOME")
        .map(PathBuf::from)
        .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".cache")))
        .unwrap_or_else(std::env::temp_dir);
    let out = base.join("spt-vcc").join("presets");
    std::fs::create_dir_all(&out)?;
    for (name, text) in PRESETS {
        std::fs::write(out.join(format!("{name}.toml")), text)?;
    }
    Ok(out)
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn every_shipped_preset_validates() {
        for (name, text) in PRESETS {
            let p = Preset::from_toml_str(text, name, &[]).unwrap();
            assert_eq!(&p.name, name);
            assert!(!p.description.is_empty(), "{name} has no description");
        }
    }

    #[test]
    fn a_name_finds_the_shipped_preset() {
        let p = load(Path::new("no/such/dir/quick.toml"), &[]).unwrap();
        assert_eq!(p.name, "quick");
    }
}
