//! `study` at the quick scale: the η_d sweep of the paper (Fig. 3) from one installed
//! state. Δρ and E_blow must grow with η_d; the cases are independent (a case run alone
//! reproduces the study's numbers exactly) and `--collect` rebuilds the outputs.
#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};

mod common;
use common::spt_vcc;

/// `spt-vcc ARGS --checkpoints CK`.
fn spt_in(args: &[&str], ck: &Path) -> std::process::Output {
    spt_vcc()
        .args(args)
        .arg("--checkpoints")
        .arg(ck)
        .output()
        .unwrap()
}

/// `spt-vcc ARGS` with the checkpoints in DIR/ck; it must succeed.
fn spt(args: &[&str], dir: &Path) {
    let o = spt_in(args, &dir.join("ck"));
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
        &[
            "study",
            "presets/quick-energy.toml",
            "--seeds",
            "1",
            "--out",
            out_s,
        ],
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
            "--seeds",
            "1",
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
    // --collect rebuilds the outputs from the case files.
    std::fs::remove_file(out.join("results.csv")).unwrap();
    spt(
        &[
            "study",
            "presets/quick-energy.toml",
            "--seeds",
            "1",
            "--collect",
            out_s,
        ],
        tmp.path(),
    );
    let again = std::fs::read_to_string(out.join("results.csv")).unwrap();
    assert_eq!(again, csv);
}

fn spt_status(args: &[&str], dir: &Path) -> std::process::Output {
    spt_in(args, &dir.join("ck"))
}

/// Seeds: a two-point η_d sweep of `tiny` over seeds 1, 2, 3 (six cases, each seed its own
/// specimen and installation). `study` and the same cases run one by one with `--case` and
/// merged with `--collect` give the same `cases.csv` to the byte; `--collect` with a case
/// missing names it and writes nothing.
#[test]
fn tiny_seed_study_is_the_same_split_or_whole_and_collect_names_what_is_missing() {
    let tmp = tempfile::tempdir().unwrap();
    let sweep = ["--set", "sweep.eta_d=[0.8, 1.0]", "--seeds", "1,2,3"];
    let whole = tmp.path().join("whole");
    let mut args = vec![
        "study",
        "presets/tiny.toml",
        "--out",
        whole.to_str().unwrap(),
    ];
    args.extend(sweep);
    spt(&args, tmp.path());
    let cases = std::fs::read_to_string(whole.join("cases.csv")).unwrap();
    assert_eq!(cases.lines().count(), 3, "{cases}");
    assert_eq!(column(&cases, "n_seeds"), vec![3.0, 3.0]);
    let results = std::fs::read_to_string(whole.join("results.csv")).unwrap();
    assert_eq!(column(&results, "seed"), vec![1.0, 2.0, 3.0, 1.0, 2.0, 3.0]);
    // The means and intervals are those of the per-seed rows.
    let pen = column(&results, "penetration");
    let mean = column(&cases, "penetration_mean");
    for (p, m) in [(0, mean[0]), (1, mean[1])] {
        let x = &pen[3 * p..3 * p + 3];
        let want = x.iter().sum::<f64>() / 3.0;
        assert!((m - want).abs() <= 1e-12 * want.abs(), "{m} vs {want}");
        let sd = (x.iter().map(|v| (v - want).powi(2)).sum::<f64>() / 2.0).sqrt();
        let hi = column(&cases, "penetration_ci95_high")[p];
        assert!((hi - (want + 4.303 * sd / 3f64.sqrt())).abs() <= 1e-9 * want.abs());
    }
    // Two jobs side by side from an empty checkpoint folder: the same bytes, and each
    // specimen prepared and each rod seated once (timing.csv counts the runs that did work).
    let jobs = tmp.path().join("jobs");
    let mut args = vec!["study", "presets/tiny.toml", "--jobs", "2", "--out"];
    args.push(jobs.to_str().unwrap());
    args.extend(sweep);
    let o = spt_in(&args, &tmp.path().join("jobs-ck"));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(
        std::fs::read_to_string(jobs.join("cases.csv")).unwrap(),
        cases
    );
    let timing = std::fs::read_to_string(jobs.join("timing.csv")).unwrap();
    let runs = column(&timing[..timing.find("\ntotal").unwrap()], "runs");
    assert_eq!(runs, vec![3.0, 3.0, 3.0, 6.0, 6.0], "{timing}");
    // Split: stage 1 per seed, then every case alone, then the merge.
    let split = tmp.path().join("split");
    let split_s = split.to_str().unwrap();
    let ck2 = tmp.path().join("split-ck");
    let with = |extra: &[&str]| {
        let mut a = vec!["study", "presets/tiny.toml", "--out", split_s];
        a.extend(sweep);
        a.extend(extra);
        a.into_iter().map(String::from).collect::<Vec<_>>()
    };
    let run = |a: Vec<String>| {
        let a: Vec<&str> = a.iter().map(String::as_str).collect();
        let o = spt_in(&a, &ck2);
        assert!(
            o.status.success(),
            "{a:?}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
    };
    for k in 0..3 {
        run(with(&["--prepare", &k.to_string()]));
    }
    for k in [5, 0, 3, 1, 4, 2] {
        run(with(&["--case", &k.to_string()]));
    }
    // `--rrd DIR` gives a case its recording as DIR/case-K.rrd (the folder is made), and the
    // case file it writes again is the same case.
    let rrd = tmp.path().join("recordings");
    run(with(&["--case", "5", "--rrd", rrd.to_str().unwrap()]));
    let size = std::fs::metadata(rrd.join("case-5.rrd")).unwrap().len();
    assert!(size > 1000, "case-5.rrd has {size} bytes");
    std::fs::rename(
        split.join("cases/case-4.json"),
        tmp.path().join("case-4.json"),
    )
    .unwrap();
    let mut a = vec!["study", "presets/tiny.toml", "--collect", split_s];
    a.extend(sweep);
    let o = spt_status(&a, tmp.path());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "collect with a case missing succeeded");
    assert!(err.contains("case 4 (η_d = 1, l = 10 m, seed 2)"), "{err}");
    assert!(!split.join("cases.csv").exists());
    std::fs::rename(
        tmp.path().join("case-4.json"),
        split.join("cases/case-4.json"),
    )
    .unwrap();
    spt(&a, tmp.path());
    assert_eq!(
        std::fs::read_to_string(split.join("cases.csv")).unwrap(),
        cases
    );
    // A case file from another preset is refused by name.
    let mut b = vec![
        "study",
        "presets/tiny.toml",
        "--collect",
        split_s,
        "--set",
        "blow.count=2",
    ];
    b.extend(sweep);
    let o = spt_status(&b, tmp.path());
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("different preset"));
}

/// The overburden study: a `tiny` confinement sweep of two values over two seeds (four
/// specimens). `cases.csv` carries each point's σ', `overburden.json` a finite exponent from
/// the two means and an interval from the two seeds' own fits, both figures are drawn, and
/// the study split into `--prepare` (one task per specimen), `--case` and `--collect` gives
/// the same files to the byte.
#[test]
fn tiny_confinement_study_fits_the_overburden_exponent_split_or_whole() {
    let tmp = tempfile::tempdir().unwrap();
    let sweep = [
        "--set",
        "sweep.confinement=[60e3, 150e3]",
        "--set",
        "sweep.eta_d=[]",
        "--seeds",
        "1,2",
    ];
    let whole = tmp.path().join("whole");
    let mut args = vec![
        "study",
        "presets/tiny.toml",
        "--out",
        whole.to_str().unwrap(),
    ];
    args.extend(sweep);
    spt(&args, tmp.path());
    let cases = std::fs::read_to_string(whole.join("cases.csv")).unwrap();
    assert_eq!(column(&cases, "confinement"), vec![60e3, 150e3], "{cases}");
    let results = std::fs::read_to_string(whole.join("results.csv")).unwrap();
    assert_eq!(
        column(&results, "confinement"),
        vec![60e3, 60e3, 150e3, 150e3]
    );
    let read = |p: PathBuf| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
    };
    let o = read(whole.join("overburden.json"));
    let n = o["n"].as_f64().unwrap();
    assert!(n.is_finite(), "{o}");
    // Two points: the exponent is the slope through the two means.
    let n60 = column(&cases, "N60_mean");
    let want = (n60[1] / n60[0]).ln() / (150e3f64 / 60e3).ln();
    assert!(
        (n - want).abs() < 1e-9 * want.abs().max(1.0),
        "{n} vs {want}"
    );
    let ci = o["n_ci95"].as_array().unwrap();
    assert!(ci[0].as_f64().unwrap() <= n && n <= ci[1].as_f64().unwrap());
    assert_eq!(o["n_per_seed"].as_array().unwrap().len(), 2);
    assert_eq!(o["forms"].as_array().unwrap().len(), 3);
    for f in ["fig5_N60_vs_confinement.svg", "fig5b_N1_60.svg"] {
        let svg = std::fs::read_to_string(whole.join(f)).unwrap();
        assert!(svg.contains("<svg") && svg.contains("kPa"), "{f}");
    }
    // Split: four specimens, then every case alone, then the merge.
    let split = tmp.path().join("split");
    let split_s = split.to_str().unwrap();
    let ck2 = tmp.path().join("split-ck");
    let run = |extra: &[&str]| {
        let mut a = vec!["study", "presets/tiny.toml", "--out", split_s];
        a.extend(sweep);
        a.extend(extra);
        let o = spt_in(&a, &ck2);
        (
            o.status.success(),
            String::from_utf8_lossy(&o.stderr).into_owned(),
        )
    };
    for k in 0..4 {
        let (ok, err) = run(&["--prepare", &k.to_string()]);
        assert!(ok, "--prepare {k}: {err}");
    }
    let (ok, err) = run(&["--prepare", "4"]);
    assert!(!ok && err.contains("σ' = 150 kPa, seed 2"), "{err}");
    for k in [3, 0, 2, 1] {
        let (ok, err) = run(&["--case", &k.to_string()]);
        assert!(ok, "--case {k}: {err}");
        // Each case loads its specimen: nothing is prepared twice.
        assert!(!err.contains("specimen state saved"), "--case {k}: {err}");
    }
    let (ok, err) = run(&["--collect", split_s]);
    assert!(ok, "{err}");
    for f in ["cases.csv", "overburden.json"] {
        assert_eq!(
            std::fs::read_to_string(split.join(f)).unwrap(),
            std::fs::read_to_string(whole.join(f)).unwrap(),
            "{f}"
        );
    }
    // results.csv too, but for the wall time of each case (its last column).
    let physics = |dir: &Path| -> Vec<String> {
        std::fs::read_to_string(dir.join("results.csv"))
            .unwrap()
            .lines()
            .map(|l| l.rsplit_once(',').unwrap().0.to_string())
            .collect()
    };
    assert_eq!(physics(&split), physics(&whole));
}
