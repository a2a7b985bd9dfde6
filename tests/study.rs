//! `study` at the quick scale: the η_d sweep of the paper (Fig. 3) from one installed
//! state. Δρ and E_blow must grow with η_d; the cases are independent (a case run alone
//! reproduces the study's numbers exactly) and `--collect` rebuilds the outputs.
#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};
use std::process::Command;

fn spt(args: &[&str], dir: &Path) {
    let o = Command::new(env!("CARGO_BIN_EXE_spt-vcc"))
        .args(args)
        .arg("--checkpoints")
        .arg(dir.join("ck"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
}

fn column(csv: &str, name: &str) -> Vec<f64> {
    let mut lines = csv.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    let k = head.iter().position(|h| *h == name).unwrap();
    lines
        .map(|l| l.split(',').nth(k).unwrap().parse().unwrap())
        .collect()
}

#[test]
fn quick_energy_study_trends_and_independent_cases() {
    let tmp = tempfile::tempdir().unwrap();
    let out: PathBuf = tmp.path().join("study");
    let out_s = out.to_str().unwrap();
    spt(
        &["study", "presets/quick-energy.toml", "--out", out_s],
        tmp.path(),
    );
    let csv = std::fs::read_to_string(out.join("results.csv")).unwrap();
    let eta = column(&csv, "eta_d");
    assert_eq!(eta, vec![0.7, 0.9, 1.0, 1.2]);
    let pen = column(&csv, "penetration");
    let e_blow = column(&csv, "E_blow");
    for k in 1..eta.len() {
        assert!(pen[k] > pen[k - 1], "Δρ not increasing with η_d: {pen:?}");
        assert!(
            e_blow[k] > e_blow[k - 1],
            "E_blow not increasing with η_d: {e_blow:?}"
        );
    }
    let resid = column(&csv, "ledger_residual");
    for (r, e) in resid.iter().zip(&e_blow) {
        assert!(r.abs() < 0.01 * e, "ledger residual {r} J of {e} J");
    }
    let svg = std::fs::read_to_string(out.join("fig3_N_vs_ER.svg")).unwrap();
    assert!(svg.contains("<svg") && svg.contains("N60"));
    // Case 2 alone, from the same checkpoint, into another folder: the same numbers.
    let alone = tmp.path().join("alone");
    spt(
        &[
            "study",
            "presets/quick-energy.toml",
            "--case",
            "2",
            "--out",
            alone.to_str().unwrap(),
        ],
        tmp.path(),
    );
    let read = |p: PathBuf| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
    };
    let a = read(out.join("cases/case-2.json"));
    let b = read(alone.join("cases/case-2.json"));
    for k in ["penetration", "e_blow", "w_h", "u_r"] {
        assert_eq!(
            a["summary"]["blows"][0][k], b["summary"]["blows"][0][k],
            "{k}"
        );
    }
    // --collect merges what is there.
    spt(
        &[
            "study",
            "presets/quick-energy.toml",
            "--collect",
            alone.to_str().unwrap(),
        ],
        tmp.path(),
    );
    let csv = std::fs::read_to_string(alone.join("results.csv")).unwrap();
    assert_eq!(csv.lines().count(), 2);
}
