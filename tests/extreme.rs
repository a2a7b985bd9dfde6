//! Every preset of `presets/extreme/` at tiny scale: it either runs stably (no non-finite
//! value, no overlap beyond the cap, Δt within f·min(Δt_R, 2√(m_min/k_max)) at every step,
//! ledger residual below 1 % of E_blow) or is refused before any work with the expected
//! field named. The expectation is the file's `# expect:` line; `stable refusal` is stable
//! with the installation stopped by its push capacity; `diagnostic` marks an open case that
//! still stops on the overlap cap, checked to stop with a full diagnostic. Each test prints its table
//! row (`cargo test --release --test extreme -- --nocapture`).
#![allow(clippy::unwrap_used)]

use spt_vcc::run::extreme::{row, run_case, run_case_with, Outcome};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

mod common;
use common::root;

/// One checkpoint folder for the whole file: blow-only cases share tiny's specimen. A
/// static is never dropped, so a `TempDir` here would leak one folder per run; instead one
/// folder per process under Cargo's test scratch space, and earlier runs' are removed.
fn checkpoints() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let scratch = Path::new(env!("CARGO_TARGET_TMPDIR"));
        let mine = format!("extreme-ck-{}", std::process::id());
        for e in std::fs::read_dir(scratch).into_iter().flatten().flatten() {
            let name = e.file_name().to_string_lossy().into_owned();
            if name.starts_with("extreme-ck-") && name != mine {
                let _ = std::fs::remove_dir_all(e.path());
            }
        }
        let dir = scratch.join(mine);
        std::fs::create_dir_all(&dir).unwrap();
        dir
    })
}

fn expectation(path: &Path) -> String {
    let text = std::fs::read_to_string(path).unwrap();
    text.lines()
        .find_map(|l| l.strip_prefix("# expect: "))
        .unwrap_or_else(|| panic!("{} has no '# expect:' line", path.display()))
        .to_string()
}

fn case(name: &str) {
    let path = root().join("presets/extreme").join(format!("{name}.toml"));
    let expect = expectation(&path);
    let r = run_case(&path, checkpoints(), 1);
    eprintln!("{}", row(name, &r));
    match expect.split_once(' ') {
        Some(("refused", field)) => {
            assert_eq!(
                r.outcome,
                Outcome::Refused(vec![field.to_string()]),
                "{}",
                r.message
            );
            assert!(r.message.contains(field), "{}", r.message);
        }
        // `stable refusal`: stable, and the push met its capacity short of install.depth.
        _ if expect == "stable" || expect == "stable refusal" => {
            assert_eq!(r.outcome, Outcome::Stable, "{name}: {}", r.message);
            assert_eq!(
                r.refusal_depth.is_some(),
                expect == "stable refusal",
                "{name}: refusal depth {:?}",
                r.refusal_depth
            );
            let b = r.blow.as_ref().unwrap();
            assert!(r.residual_rel.abs() < 0.01, "residual {}", r.residual_rel);
            assert!(r.dt_min > 0.0 && r.dt_max.is_finite());
            assert!(
                r.max_overlap <= r.overlap_cap,
                "overlap {} over cap {}",
                r.max_overlap,
                r.overlap_cap
            );
            // The hammer did work on the rod (at 2 MPa the soil may push it back up).
            assert!(b.e_blow > 0.0 && b.penetration.is_finite(), "{b:?}");
        }
        // Refused during preparation: the target is unreachable; the stop names the field
        // and where the packing jammed.
        Some(("unreachable", rest)) => match &r.outcome {
            Outcome::Failed(m) => {
                let field = rest.split_whitespace().next().unwrap_or(rest);
                assert!(
                    m.contains(field)
                        && m.contains("not reachable")
                        && m.contains("jammed at porosity"),
                    "{name}: {m}"
                );
            }
            o => panic!(
                "{name}: expected an unreachable-target stop, got {o:?}; update its # expect"
            ),
        },
        // Open cases: not stable yet, but never silent; the stop names where and why.
        Some(("diagnostic", _)) => match &r.outcome {
            Outcome::Failed(m) => {
                for part in ["step ", "particle ", "overlap", "resultant force"] {
                    assert!(m.contains(part), "{name}: '{part}' missing in: {m}");
                }
            }
            o => {
                panic!("{name}: expected a stop with a diagnostic, got {o:?}; update its # expect")
            }
        },
        _ => panic!("{}: bad expectation '{expect}'", path.display()),
    }
}

macro_rules! cases {
    ($($test:ident => $name:literal),* $(,)?) => {
        $( #[test] fn $test() { case($name); } )*
        const NAMES: &[&str] = &[$($name),*];
    };
}

cases! {
    particle_g_x10 => "particle-g-x10",
    particle_g_x100 => "particle-g-x100",
    rod_stiff => "rod-stiff",
    rod_soft => "rod-soft",
    eta_2 => "eta-2",
    eta_0_2 => "eta-0.2",
    rod_1m => "rod-1m",
    rod_30m => "rod-30m",
    confinement_0 => "confinement-0",
    confinement_10k => "confinement-10k",
    confinement_2m => "confinement-2M",
    loose_0_47 => "loose-0.47",
    mu_0 => "mu-0",
    mu_1 => "mu-1",
    dt_small => "dt-small",
    dt_large => "dt-large",
    dt_critical => "dt-critical",
    cell_few => "cell-few",
    cell_many => "cell-many",
}

/// A porosity below where the packing jams is reported as unreachable during preparation,
/// naming the field and where it jammed (`cell-few` jams near 0.459; ask for tiny's 0.44).
#[test]
fn porosity_below_jamming_is_reported_unreachable() {
    let path = root().join("presets/extreme/cell-few.toml");
    let r = run_case_with(&path, &["specimen.porosity=0.44".into()], checkpoints(), 1);
    match &r.outcome {
        Outcome::Failed(m) => assert!(
            m.contains("specimen.porosity")
                && m.contains("not reachable")
                && m.contains("jammed at porosity"),
            "{m}"
        ),
        o => panic!("expected an unreachable-target stop, got {o:?}"),
    }
}

#[test]
fn every_extreme_preset_has_a_test() {
    let mut files: Vec<String> = std::fs::read_dir(root().join("presets/extreme"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .map(|p| p.file_stem().unwrap().to_string_lossy().into_owned())
        .collect();
    files.sort();
    let mut names: Vec<String> = NAMES.iter().map(|s| s.to_string()).collect();
    names.sort();
    assert_eq!(files, names);
}
