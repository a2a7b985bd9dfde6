//! The presets shipped inside the binary, so `spt-vcc` works from any folder: a preset
//! argument that is not a file is looked up here by name, and the TUI falls back to these
//! when `presets/` is missing.

use crate::model::preset::{Preset, PresetError};
use std::path::{Path, PathBuf};

/// (name, TOML text) of every shipped preset, in the order a newcomer should meet them: the
/// small ones first, the studies at the quick scale, then the full-scale presets.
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
    (
        "quick-rod-length-wave",
        include_str!("../../presets/quick-rod-length-wave.toml"),
    ),
    (
        "quick-confinement",
        include_str!("../../presets/quick-confinement.toml"),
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
        "paper-rod-length-wave",
        include_str!("../../presets/paper-rod-length-wave.toml"),
    ),
    (
        "paper-confinement",
        include_str!("../../presets/paper-confinement.toml"),
    ),
];

/// (name, expected wall time on 2 cores from nothing) of the full-scale shipped presets, the
/// study presets run as `spt-vcc study --jobs 2` runs them: `study --plan` from an empty
/// checkpoint folder, rounded, except the wave study's, from its committed runs (the README's
/// Set-up section).
pub const FULL_SCALE: &[(&str, &str)] = &[
    ("paper", "≈ 12 min"),
    ("paper-energy", "≈ 2.5 h"),
    ("paper-rod-length", "≈ 3.5 h"),
    ("paper-rod-length-wave", "≈ 5 h"),
    ("paper-confinement", "≈ 4 h"),
];

/// Where a shipped preset's name comes in [`PRESETS`], `None` for any other name.
pub fn rank(name: &str) -> Option<usize> {
    PRESETS.iter().position(|(n, _)| *n == name)
}

/// The expected wall time of a full-scale shipped preset, `None` for any other.
pub fn full_scale_time(name: &str) -> Option<&'static str> {
    FULL_SCALE.iter().find(|(n, _)| *n == name).map(|(_, t)| *t)
}

/// The `presets/` folder of the spt-vcc checkout `from` is in: `from` or its nearest
/// ancestor holding this package's Cargo.toml beside a `presets/` folder.
pub fn checkout_presets(from: &Path) -> Option<PathBuf> {
    from.ancestors().find_map(|d| {
        let presets = d.join("presets");
        let manifest = std::fs::read_to_string(d.join("Cargo.toml")).ok()?;
        let ours = manifest
            .lines()
            .any(|l| l.replace(' ', "") == "name=\"spt-vcc\"");
        (ours && presets.is_dir()).then_some(presets)
    })
}

/// Load a preset from a file; a name that is no file (`tiny`) is looked up in the presets
/// folder of the checkout the current folder is in (edited presets win), then among the
/// shipped presets (`tiny`, `presets/tiny.toml` and `tiny.toml` all find those).
pub fn load(path: &Path, overrides: &[String]) -> Result<Preset, PresetError> {
    if path.exists() {
        return Preset::load(path, overrides);
    }
    let stem = path.file_stem().and_then(|s| s.to_str()).unwrap_or("");
    let bare = path.parent() == Some(Path::new("")) && !stem.is_empty();
    if bare {
        let in_checkout = std::env::current_dir()
            .ok()
            .and_then(|cwd| checkout_presets(&cwd))
            .map(|d| d.join(format!("{stem}.toml")))
            .filter(|f| f.is_file());
        if let Some(file) = in_checkout {
            return Preset::load(&file, overrides);
        }
    }
    match PRESETS.iter().find(|(name, _)| *name == stem) {
        Some((name, text)) => Preset::from_toml_str(text, &format!("<embedded {name}>"), overrides),
        None => Preset::load(path, overrides),
    }
}

/// The picker's folder: `dir` if given; else `presets/` here, or that of the checkout the
/// current folder is in; else the shipped presets written to a cache folder.
pub fn presets_dir(dir: Option<&Path>) -> std::io::Result<PathBuf> {
    if let Some(d) = dir {
        return Ok(d.to_path_buf());
    }
    let here = PathBuf::from("presets");
    if here.is_dir() {
        return Ok(here);
    }
    if let Some(d) = std::env::current_dir()
        .ok()
        .and_then(|cwd| checkout_presets(&cwd))
    {
        return Ok(d);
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

    /// Every full-scale preset is the paper's chamber and every other shipped one smaller,
    /// so the picker's mark follows the scene rather than the name alone.
    #[test]
    fn full_scale_marks_exactly_the_papers_chamber() {
        for (name, text) in PRESETS {
            let p = Preset::from_toml_str(text, name, &[]).unwrap();
            let full = (p.chamber.diameter - 0.76).abs() < 1e-9;
            assert_eq!(full_scale_time(name).is_some(), full, "{name}");
        }
        assert!(FULL_SCALE.iter().all(|(n, _)| rank(n).is_some()));
    }

    #[test]
    fn the_checkout_is_found_from_any_of_its_folders() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR"));
        for from in [root, &root.join("src/model"), &root.join("presets/extreme")] {
            assert_eq!(
                checkout_presets(from),
                Some(root.join("presets")),
                "{from:?}"
            );
        }
        // A folder with a presets/ but another package's Cargo.toml is no checkout.
        let tmp = tempfile::tempdir().unwrap();
        std::fs::create_dir(tmp.path().join("presets")).unwrap();
        std::fs::write(
            tmp.path().join("Cargo.toml"),
            "[package]\nname = \"other\"\n",
        )
        .unwrap();
        assert_eq!(checkout_presets(tmp.path()), None);
        std::fs::write(
            tmp.path().join("Cargo.toml"),
            "[package]\nname = \"spt-vcc\"\n",
        )
        .unwrap();
        assert_eq!(
            checkout_presets(tmp.path()),
            Some(tmp.path().join("presets"))
        );
    }

    #[test]
    fn a_name_finds_the_shipped_preset() {
        let p = load(Path::new("no/such/dir/quick.toml"), &[]).unwrap();
        assert_eq!(p.name, "quick");
    }
}
