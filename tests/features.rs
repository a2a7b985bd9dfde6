//! One build for both README commands: every crate that `cargo build` and `cargo test` both
//! compile gets the same features in each, so after `cargo build --release` the tests compile
//! only this crate's targets and the dev-only crates. A dev-dependency that turns a feature on
//! in a shared crate (and so rebuilds it and everything above it, rerun included) fails here;
//! pin that feature in `[dependencies]` (Cargo.toml says which are pinned and why).
#![allow(clippy::unwrap_used)]

use std::collections::{BTreeMap, BTreeSet};
use std::process::Command;

/// Each registry crate of the dependency graph with `edges` → its feature sets (a crate built
/// both for build scripts and for the target may have two).
fn features(edges: &str) -> BTreeMap<String, BTreeSet<String>> {
    let out = Command::new(env!("CARGO"))
        .args(["tree", "--frozen", "--prefix", "none"])
        .args(["-e", edges, "-f", "{p}|{f}"])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "cargo tree -e {edges}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let mut map: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for line in String::from_utf8(out.stdout).unwrap().lines() {
        let line = line.trim_end_matches(" (*)");
        let Some((package, features)) = line.rsplit_once('|') else {
            continue;
        };
        // This crate itself (a path package) is built with `testing` for the tests, by design.
        if package.contains(" (/") {
            continue;
        }
        let name = package.trim_end_matches(" (proc-macro)").to_string();
        map.entry(name).or_default().insert(features.to_string());
    }
    map
}

#[test]
fn run_and_test_builds_share_every_common_crates_features() {
    let run = features("normal,build");
    let test = features("normal,build,dev");
    assert!(
        run.len() > 100,
        "{} crates: cargo tree output not parsed",
        run.len()
    );
    assert!(test.len() > run.len(), "no dev-only crate seen");
    let differ: Vec<String> = run
        .iter()
        .filter_map(|(name, f)| {
            let g = test.get(name)?;
            (f != g).then(|| format!("{name}: build {f:?}, test {g:?}"))
        })
        .collect();
    assert!(
        differ.is_empty(),
        "features differ between `cargo build` and `cargo test`:\n{}",
        differ.join("\n")
    );
    // Every crate of the run build is in the test build too.
    let missing: Vec<&String> = run.keys().filter(|n| !test.contains_key(*n)).collect();
    assert!(missing.is_empty(), "{missing:?}");
}
