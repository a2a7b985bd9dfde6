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
    // One blow per case: the sequence itself is tested on `tiny`.
    spt(
        &[
            "study",
            "presets/quick-energy.toml",
            "--seeds",
            "1",
            "--set",
            "blow.count=1",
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
            "--set",
            "blow.count=1",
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
    let a = read(out.join("cases/eta1-l10-seed1.json"));
    let b = read(alone.join("cases/eta1-l10-seed1.json"));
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
            "--set",
            "blow.count=1",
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
/// specimen and installation), each case a sequence of three blows counted from the second.
/// `study` and the same cases run one by one with `--case` and merged with `--collect` give
/// the same `seeds.csv` and `cases.csv` to the byte; the counted N and the log-scale
/// intervals are those of the per-blow rows; `--collect` with a case missing names it and
/// writes nothing.
#[test]
fn tiny_sequence_study_is_the_same_split_or_whole_and_collect_names_what_is_missing() {
    let tmp = tempfile::tempdir().unwrap();
    let sweep = [
        "--set",
        "sweep.eta_d=[0.4, 0.5]",
        "--set",
        "blow.count=3",
        "--seeds",
        "1,2,3",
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
    assert_eq!(cases.lines().count(), 3, "{cases}");
    assert_eq!(column(&cases, "n_seeds"), vec![3.0, 3.0]);
    let results = std::fs::read_to_string(whole.join("results.csv")).unwrap();
    let seed_col = column(&results, "seed");
    assert_eq!(seed_col.len(), 18, "three blows per case: {results}");
    let seeds = std::fs::read_to_string(whole.join("seeds.csv")).unwrap();
    assert_eq!(column(&seeds, "seed"), vec![1.0, 2.0, 3.0, 1.0, 2.0, 3.0]);
    assert_eq!(column(&seeds, "blows_counted"), vec![2.0; 6]);
    // Each seed's N is 0.30 m · 2 over the sets of its blows 2 and 3.
    let pen = column(&results, "penetration");
    let n = column(&seeds, "N");
    for k in 0..6 {
        let s = pen[3 * k + 1] + pen[3 * k + 2];
        assert!(
            (n[k] - 0.6 / s).abs() <= 1e-12 * n[k],
            "{} vs {}",
            n[k],
            0.6 / s
        );
    }
    // N per point: the geometric mean with its interval on the log scale.
    let g = column(&cases, "N_gmean");
    let hi = column(&cases, "N_ci95_high");
    let lo = column(&cases, "N_ci95_low");
    for p in 0..2 {
        let ln: Vec<f64> = n[3 * p..3 * p + 3].iter().map(|x| x.ln()).collect();
        let m = ln.iter().sum::<f64>() / 3.0;
        let sd = (ln.iter().map(|v| (v - m).powi(2)).sum::<f64>() / 2.0).sqrt();
        // t(0.975, 2) = 2 / sqrt(2 · 0.05 · (1 − 0.05 / 4))... rather, the textbook 4.302653.
        let half = 4.302_652_729_749_464 * sd / 3f64.sqrt();
        assert!((g[p] - m.exp()).abs() <= 1e-9 * g[p]);
        assert!((hi[p] - (m + half).exp()).abs() <= 1e-9 * hi[p]);
        assert!((lo[p] - (m - half).exp()).abs() <= 1e-9 * lo[p] && lo[p] > 0.0);
    }
    let verdicts: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(whole.join("verdicts.json")).unwrap())
            .unwrap();
    assert_eq!(
        verdicts["energy"]["b_N60"]["per_seed"]
            .as_array()
            .unwrap()
            .len(),
        3,
        "{verdicts}"
    );
    assert!(whole.join("fig_sequence.svg").exists());
    // Two jobs side by side from an empty checkpoint folder: the same bytes, and each
    // specimen prepared and each rod seated once (timing.csv counts the runs that did work).
    let jobs = tmp.path().join("jobs");
    let mut args = vec!["study", "presets/tiny.toml", "--jobs", "2", "--out"];
    args.push(jobs.to_str().unwrap());
    args.extend(sweep);
    let o = spt_in(&args, &tmp.path().join("jobs-ck"));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for f in ["cases.csv", "seeds.csv"] {
        assert_eq!(
            std::fs::read_to_string(jobs.join(f)).unwrap(),
            std::fs::read_to_string(whole.join(f)).unwrap(),
            "{f}"
        );
    }
    let timing = std::fs::read_to_string(jobs.join("timing.csv")).unwrap();
    let runs = column(&timing[..timing.find("\ntotal").unwrap()], "runs");
    // Three preparations, installations and seatings; 18 blows, each a dynamic and a settling stage.
    assert_eq!(runs, vec![3.0, 3.0, 3.0, 18.0, 18.0], "{timing}");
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
    let seed2 = "cases/eta0.5-l10-seed2.json";
    std::fs::rename(split.join(seed2), tmp.path().join("moved.json")).unwrap();
    let mut a = vec!["study", "presets/tiny.toml", "--collect", split_s];
    a.extend(sweep);
    let o = spt_status(&a, tmp.path());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "collect with a case missing succeeded");
    assert!(
        err.contains("case 4 (η_d = 0.5, l = 10 m, seed 2)"),
        "{err}"
    );
    assert!(!split.join("cases.csv").exists());
    std::fs::rename(tmp.path().join("moved.json"), split.join(seed2)).unwrap();
    spt(&a, tmp.path());
    for f in ["cases.csv", "seeds.csv"] {
        assert_eq!(
            std::fs::read_to_string(split.join(f)).unwrap(),
            std::fs::read_to_string(whole.join(f)).unwrap(),
            "{f}"
        );
    }
    // A case file from another preset is refused by name.
    let mut b = vec!["study", "presets/tiny.toml", "--collect", split_s];
    b.extend(sweep);
    b.extend(["--set", "blow.count=2"]);
    let o = spt_status(&b, tmp.path());
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("different preset"));
    // More seeds keep every finished case: --resume with a fourth seed runs only its two.
    let mut c = vec!["study", "presets/tiny.toml", "--resume", "--out", split_s];
    c.extend(["--set", "sweep.eta_d=[0.4, 0.5]", "--set", "blow.count=3"]);
    c.extend(["--seeds", "1,2,3,4"]);
    let o = spt_status(&c, tmp.path());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(err.contains("6 of 8 cases done, 2 to run"), "{err}");
    assert_eq!(
        column(
            &std::fs::read_to_string(split.join("cases.csv")).unwrap(),
            "n_seeds"
        ),
        vec![4.0, 4.0]
    );
}

/// Under `driving.model = "wave"` a study is the same whole or split: a two-length rod sweep
/// of `tiny` over two seeds, two blows a case, run by `study` and case by case with
/// `--case` then `--collect`, gives the same seeds.csv, cases.csv and verdicts.json to the
/// byte, and the rows carry the energy at the rod's top (er_top > 0, n60_top = N·er_top/0.6).
#[test]
fn a_wave_study_is_the_same_split_or_whole() {
    let tmp = tempfile::tempdir().unwrap();
    let sweep = [
        "--set",
        "driving.model=wave",
        "--set",
        "sweep.rod_length=[3.0, 10.0]",
        "--set",
        "blow.count=2",
        "--seeds",
        "1,2",
    ];
    let run = |dir: &Path, extra: &[&str]| {
        let mut a = vec!["study", "presets/tiny.toml", "--out", dir.to_str().unwrap()];
        a.extend(sweep);
        a.extend(extra);
        spt(&a, tmp.path());
    };
    let whole = tmp.path().join("whole");
    run(&whole, &[]);
    let split = tmp.path().join("split");
    for k in [3, 1, 0, 2] {
        run(&split, &["--case", &k.to_string()]);
    }
    let split_s = split.to_str().unwrap().to_string();
    run(&split, &["--collect", &split_s]);
    for f in ["seeds.csv", "cases.csv", "verdicts.json"] {
        assert_eq!(
            std::fs::read_to_string(split.join(f)).unwrap(),
            std::fs::read_to_string(whole.join(f)).unwrap(),
            "{f}"
        );
    }
    let seeds = std::fs::read_to_string(whole.join("seeds.csv")).unwrap();
    let (n, er_top, n60_top) = (
        column(&seeds, "N"),
        column(&seeds, "er_top"),
        column(&seeds, "n60_top"),
    );
    assert_eq!(n.len(), 4, "{seeds}");
    for k in 0..4 {
        assert!(er_top[k] > 0.0, "{seeds}");
        assert!((n60_top[k] - n[k] * er_top[k] / 0.6).abs() <= 1e-12 * n60_top[k]);
    }
}

/// `--target-ci`: seeds are added one at a time until every point's N60 interval is narrow
/// enough, and never beyond `--max-seeds`. A target no study of two seeds can meet (an
/// interval of high/low ≤ 1.0002) runs exactly the cap; a loose one (high/low ≤ 19) stops at
/// the first seed count whose interval meets it, which the printed widths show.
#[test]
fn target_ci_adds_seeds_until_the_interval_holds_and_never_past_max_seeds() {
    let tmp = tempfile::tempdir().unwrap();
    let base = ["study", "presets/tiny.toml", "--set", "sweep.eta_d=[]"];
    let run = |extra: &[&str], out: &Path| {
        let mut a = base.to_vec();
        a.extend(["--out", out.to_str().unwrap()]);
        a.extend(extra);
        let o = spt_in(&a, &tmp.path().join("ck"));
        let err = String::from_utf8_lossy(&o.stderr).into_owned();
        assert!(o.status.success(), "{err}");
        err
    };
    let tight = tmp.path().join("tight");
    let err = run(
        &["--seeds", "1", "--target-ci", "0.0001", "--max-seeds", "3"],
        &tight,
    );
    assert!(err.contains("not met at --max-seeds 3"), "{err}");
    let seeds = std::fs::read_to_string(tight.join("seeds.csv")).unwrap();
    assert_eq!(column(&seeds, "seed"), vec![1.0, 2.0, 3.0]);
    // The loose target: the widths printed after each round decide where it stops.
    let loose = tmp.path().join("loose");
    let err = run(
        &["--seeds", "1", "--target-ci", "0.9", "--max-seeds", "6"],
        &loose,
    );
    let cases = std::fs::read_to_string(loose.join("cases.csv")).unwrap();
    let n = column(&cases, "n_seeds")[0];
    let width = column(&cases, "N60_ci95_high")[0] / column(&cases, "N60_ci95_low")[0];
    assert!(
        width <= 19.0 + 1e-9,
        "stopped at {n} seeds with high/low {width}"
    );
    assert!(err.contains(&format!("met on {n} seeds")), "{err}");
    // Every round before the last missed the target: one seed gives no interval, and each
    // later round's printed width is above it.
    let widths: Vec<&str> = err
        .lines()
        .filter(|l| l.starts_with("  η_d = "))
        .map(|l| l.rsplit(": ").next().unwrap())
        .collect();
    assert_eq!(widths.len() as f64, n, "{err}");
    assert_eq!(widths[0], "no interval");
    for w in &widths[1..widths.len() - 1] {
        assert!(w.parse::<f64>().unwrap() > 19.0, "{err}");
    }
}

/// A case that fails at run time (injected by its key) does not end the study: the other
/// cases run, the failure is named, the exit status is non-zero, and cases.csv is written
/// from what finished.
#[test]
fn a_failed_case_leaves_the_others_and_is_named() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    let o = spt_vcc()
        .args([
            "study",
            "presets/tiny.toml",
            "--set",
            "sweep.eta_d=[0.8, 1.0]",
        ])
        .args(["--seeds", "1,2", "--out"])
        .arg(&out)
        .arg("--checkpoints")
        .arg(tmp.path().join("ck"))
        .env("SPT_VCC_TEST_FAIL_CASE", "eta1-l10-seed2")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{err}");
    assert!(
        err.contains("1 case(s) failed") && err.contains("case 3 (η_d = 1, l = 10 m, seed 2)"),
        "{err}"
    );
    let cases = std::fs::read_to_string(out.join("cases.csv")).unwrap();
    assert_eq!(column(&cases, "n_seeds"), vec![2.0, 1.0], "{cases}");
}

/// A case stopped by a numerical failure (here a contact overlap cap of 0.03 R, which the
/// tiny scene's blows pass at η_d = 1) keeps its case file: the study names it and exits
/// non-zero, the report lists it as incomplete with the reason, and `--resume` counts it as
/// run (the failure is the preset's result, the same on every rerun), unless the blows' cap
/// is raised.
#[test]
fn a_numerical_failure_is_recorded_listed_and_not_rerun() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    let args = |resume: bool| {
        let mut a = vec![
            "study",
            "presets/tiny.toml",
            "--set",
            "sweep.eta_d=[0.2, 1.0]",
            "--set",
            "numerics.overlap_cap=0.03",
            "--set",
            "install.overlap_cap=0.1",
            "--seeds",
            "1",
        ];
        if resume {
            a.push("--resume");
        }
        a
    };
    let run = |resume: bool| {
        spt_vcc()
            .args(args(resume))
            .arg("--out")
            .arg(&out)
            .arg("--checkpoints")
            .arg(tmp.path().join("ck"))
            .output()
            .unwrap()
    };
    let o = run(false);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{err}");
    assert!(
        err.contains("1 case(s) failed") && err.contains("exceeds the cap 0.03"),
        "{err}"
    );
    let file = out.join("cases/eta1-l10-seed1.json");
    let case: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&file).unwrap()).unwrap();
    assert!(case["summary"]["run"]["failure"].is_string(), "{case}");
    assert_eq!(case["summary"]["sequence"]["complete"], false);
    let report = spt_vcc().arg("report").arg(&out).output().unwrap();
    let text = String::from_utf8_lossy(&report.stdout);
    assert!(
        text.contains("Sequences left out of the statistics")
            && text.contains("η_d = 1, l = 10 m, seed 1: numerical failure"),
        "{text}"
    );
    let before = std::fs::read(&file).unwrap();
    let o = run(true);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(err.contains("2 of 2 cases done"), "{err}");
    assert_eq!(std::fs::read(&file).unwrap(), before);
    // A higher cap for the blows alone runs the stopped case again and keeps the other,
    // whose contacts never reached the old cap, to the byte.
    let other = out.join("cases/eta0.2-l10-seed1.json");
    let kept = std::fs::read(&other).unwrap();
    let o = spt_vcc()
        .args(args(true))
        .args(["--set", "blow.overlap_cap=0.3", "--out"])
        .arg(&out)
        .arg("--checkpoints")
        .arg(tmp.path().join("ck"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(
        err.contains("1 of 2 cases done, 1 to run")
            && err.contains("eta1-l10-seed1.json: stopped under blow.overlap_cap 0.03"),
        "{err}"
    );
    assert_eq!(std::fs::read(&other).unwrap(), kept);
    let case: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&file).unwrap()).unwrap();
    assert!(case["summary"]["run"]["failure"].is_null(), "{case}");
    assert_eq!(case["summary"]["sequence"]["complete"], true);
    assert_eq!(case["blow_overlap_cap"], 0.3);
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
        "sweep.confinement=[100e3, 250e3]",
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
    assert_eq!(column(&cases, "confinement"), vec![100e3, 250e3], "{cases}");
    let results = std::fs::read_to_string(whole.join("results.csv")).unwrap();
    assert_eq!(
        column(&results, "confinement"),
        vec![100e3, 100e3, 250e3, 250e3]
    );
    let read = |p: PathBuf| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
    };
    let o = read(whole.join("overburden.json"));
    let n = o["n"].as_f64().unwrap();
    assert!(n.is_finite(), "{o}");
    // Two points: the exponent is the slope through the two means.
    let n60 = column(&cases, "N60_gmean");
    let want = (n60[1] / n60[0]).ln() / (250e3f64 / 100e3).ln();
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
    assert!(!ok && err.contains("σ' = 250 kPa, seed 2"), "{err}");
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

/// A sequence of three `tiny` blows gives the same bits on 1 and 2 threads, blow by blow and
/// in its counted sequence.
#[test]
fn a_tiny_sequence_is_the_same_on_one_and_two_threads() {
    let tmp = tempfile::tempdir().unwrap();
    let run = |threads: &str| -> serde_json::Value {
        let out = tmp.path().join(format!("t{threads}"));
        let o = spt_vcc()
            .args(["run", "presets/tiny.toml", "--quiet", "--threads", threads])
            .args(["--set", "blow.count=3", "--set", "blow.eta_d=0.5", "--out"])
            .arg(&out)
            .arg("--checkpoints")
            .arg(tmp.path().join(format!("ck{threads}")))
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap()
    };
    let (one, two) = (run("1"), run("2"));
    assert_eq!(one["sequence"], two["sequence"]);
    assert_eq!(one["sequence"]["complete"], true, "{}", one["sequence"]);
    assert_eq!(one["sequence"]["blows_counted"], 2);
    for k in 0..3 {
        for q in [
            "penetration",
            "penetration_peak",
            "e_blow",
            "w_h",
            "quake",
            "r_p",
        ] {
            assert_eq!(one["blows"][k][q], two["blows"][k][q], "blow {k} {q}");
        }
    }
}

/// `report` reads only the results format this build writes, and names the file it refuses.
#[test]
fn report_refuses_a_study_of_an_older_format_by_name() {
    let tmp = tempfile::tempdir().unwrap();
    let file = tmp.path().join("summary.json");
    std::fs::write(
        &file,
        r#"{"preset": "old", "cases": [], "blows": [], "points": []}"#,
    )
    .unwrap();
    let o = spt_vcc().arg("report").arg(tmp.path()).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(
        err.contains(&file.display().to_string()) && err.contains("results format 0"),
        "{err}"
    );
}

/// The sweep of the interrupted-study tests: η_d 0.8 and 1 on tiny, seeds 1–2 (four cases).
const INTERRUPTED_SWEEP: [&str; 4] = ["--set", "sweep.eta_d=[0.8, 1.0]", "--seeds", "1,2"];

/// The uninterrupted study of [`INTERRUPTED_SWEEP`] that the interrupted ones must reproduce,
/// run once for every test that compares against it (in the target's scratch folder).
fn whole_tiny_study() -> &'static Path {
    static WHOLE: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    WHOLE.get_or_init(|| {
        let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("whole-tiny-study");
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let whole = dir.join("whole");
        let mut args = vec![
            "study",
            "presets/tiny.toml",
            "--out",
            whole.to_str().unwrap(),
        ];
        args.extend(INTERRUPTED_SWEEP);
        spt(&args, &dir);
        whole
    })
}

/// results.csv without its last column (the wall time).
fn physics(dir: &Path) -> Vec<String> {
    std::fs::read_to_string(dir.join("results.csv"))
        .unwrap()
        .lines()
        .map(|l| l.rsplit_once(',').unwrap().0.to_string())
        .collect()
}

/// `dir`'s results.csv (wall time aside) and cases.csv equal the whole study's.
fn assert_same_as_whole(dir: &Path) {
    let whole = whole_tiny_study();
    assert_eq!(physics(dir), physics(whole));
    assert_eq!(
        std::fs::read_to_string(dir.join("cases.csv")).unwrap(),
        std::fs::read_to_string(whole.join("cases.csv")).unwrap()
    );
}

/// A study killed (SIGKILL) once its first case file exists, then run again with `--resume`,
/// gives the same results.csv and cases.csv as a study never interrupted (wall-clock columns
/// aside): finished cases are whole files and are skipped, the others run.
#[test]
fn a_killed_study_resumes_to_the_same_results() {
    let tmp = tempfile::tempdir().unwrap();
    let sweep = INTERRUPTED_SWEEP;
    whole_tiny_study();
    let killed = tmp.path().join("killed");
    let mut child = spt_vcc()
        .args(["study", "presets/tiny.toml", "--out"])
        .arg(&killed)
        .args(sweep)
        .arg("--checkpoints")
        .arg(tmp.path().join("ck-killed"))
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let cases = killed.join("cases");
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(600);
    while std::fs::read_dir(&cases).map_or(0, |d| {
        d.filter(|e| {
            e.as_ref()
                .is_ok_and(|e| e.path().extension().is_some_and(|x| x == "json"))
        })
        .count()
    }) == 0
    {
        assert!(
            std::time::Instant::now() < deadline,
            "no case file appeared"
        );
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(!killed.join("cases.csv").exists());
    let mut again = vec!["study", "presets/tiny.toml", "--resume", "--out"];
    again.push(killed.to_str().unwrap());
    again.extend(sweep);
    let o = spt_in(&again, &tmp.path().join("ck-killed"));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(err.contains("cases done"), "{err}");
    assert_same_as_whole(&killed);

    // Killed halfway through writing the first installed state (a test hook at that point,
    // so not a race): the resumed study makes it again and ends as the whole one.
    let hooked = tmp.path().join("hooked");
    let ck = tmp.path().join("ck-hooked");
    let mut first = vec!["study", "presets/tiny.toml", "--out"];
    first.push(hooked.to_str().unwrap());
    first.extend(sweep);
    let o = spt_vcc()
        .args(&first)
        .arg("--checkpoints")
        .arg(&ck)
        .env("SPT_VCC_TEST_KILL_IN_WRITE", "installed-")
        .output()
        .unwrap();
    assert!(!o.status.success(), "the hook did not stop the study");
    let mut again = first.clone();
    again.push("--resume");
    let o = spt_in(&again, &ck);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_same_as_whole(&hooked);
}

/// The disk fills as case files are written (a test hook makes every write of seed 2's case
/// files fail with ENOSPC): those cases fail naming the file and the full disk, seed 1's
/// finish, no half file is left; once there is room `--resume` runs only the failed cases
/// and ends as the whole study. A case file broken afterwards is named, with its case, by
/// `--collect` and by `--resume`, and nothing is merged from it.
#[test]
fn a_full_disk_fails_only_its_cases_and_resume_completes() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    let ck = tmp.path().join("ck");
    let mut first = vec!["study", "presets/tiny.toml", "--out", out.to_str().unwrap()];
    first.extend(INTERRUPTED_SWEEP);
    let o = spt_vcc()
        .args(&first)
        .arg("--checkpoints")
        .arg(&ck)
        .env("SPT_VCC_TEST_ENOSPC", "seed2.json")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{err}");
    assert!(
        err.contains("2 case(s) failed") && err.contains("No space left on device"),
        "{err}"
    );
    let seed2 = out.join("cases").join("eta1-l10-seed2.json");
    assert!(err.contains(&seed2.display().to_string()), "{err}");
    let mut left: Vec<String> = std::fs::read_dir(out.join("cases"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    left.sort();
    assert_eq!(left, ["eta0.8-l10-seed1.json", "eta1-l10-seed1.json"]);

    let mut again = first.clone();
    again.push("--resume");
    let o = spt_in(&again, &ck);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(err.contains("2 of 4 cases done, 2 to run"), "{err}");
    assert_same_as_whole(&out);

    // A broken case file: named with its case, never merged.
    let text = std::fs::read(&seed2).unwrap();
    std::fs::write(&seed2, &text[..text.len() / 2]).unwrap();
    let cases_before = std::fs::read(out.join("cases.csv")).unwrap();
    let mut collect = vec![
        "study",
        "presets/tiny.toml",
        "--collect",
        out.to_str().unwrap(),
    ];
    collect.extend(INTERRUPTED_SWEEP);
    for args in [collect, again] {
        let o = spt_in(&args, &ck);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{args:?}: {err}");
        assert!(
            err.contains(&seed2.display().to_string())
                && err.contains("unreadable as case 3 (η_d = 1, l = 10 m, seed 2)"),
            "{args:?}: {err}"
        );
        assert_eq!(std::fs::read(out.join("cases.csv")).unwrap(), cases_before);
    }
}

/// Starts the interrupted-study sweep into `out` (checkpoints in `ck`), its stderr collected
/// by a thread, and waits until its first case file exists.
fn study_with_a_finished_case(
    out: &Path,
    ck: &Path,
) -> (std::process::Child, std::thread::JoinHandle<String>) {
    use std::io::Read;
    let mut child = spt_vcc()
        .args(["study", "presets/tiny.toml", "--out"])
        .arg(out)
        .args(INTERRUPTED_SWEEP)
        .arg("--checkpoints")
        .arg(ck)
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let mut pipe = child.stderr.take().unwrap();
    let log = std::thread::spawn(move || {
        let mut s = String::new();
        pipe.read_to_string(&mut s).unwrap();
        s
    });
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(600);
    while case_files(out).is_empty() {
        assert!(
            std::time::Instant::now() < deadline,
            "no case file appeared"
        );
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    (child, log)
}

/// The finished case files in `out/cases`, each of which must read as JSON.
fn case_files(out: &Path) -> Vec<PathBuf> {
    let Ok(dir) = std::fs::read_dir(out.join("cases")) else {
        return Vec::new();
    };
    let mut v: Vec<PathBuf> = dir
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "json"))
        .collect();
    v.sort();
    v
}

/// Ctrl-C, as the terminal sends it.
fn sigint(child: &std::process::Child) {
    let status = std::process::Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(status.success());
}

/// Ctrl-C during a study cancels the running case, keeps every finished case file whole,
/// exits non-zero and prints the command that resumes; that command ends as the whole study.
/// A second Ctrl-C stops at once, and the finished cases it leaves are still whole and taken
/// by `--resume`.
#[test]
fn ctrl_c_keeps_the_finished_cases_and_prints_the_resume_command() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    let ck = tmp.path().join("ck");
    whole_tiny_study();
    let (mut child, log) = study_with_a_finished_case(&out, &ck);
    sigint(&child);
    let status = child.wait().unwrap();
    let err = log.join().unwrap();
    assert!(!status.success(), "{err}");
    assert!(
        err.contains("cancelling the running cases") && err.contains("study cancelled"),
        "{err}"
    );
    let done = case_files(&out);
    assert!((1..4).contains(&done.len()), "{done:?}");
    for f in &done {
        let _: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(f).unwrap()).unwrap();
    }
    assert!(!out.join("cases.csv").exists());
    let command = err
        .lines()
        .skip_while(|l| !l.contains("resume with:"))
        .nth(1)
        .expect("no resume command printed");
    let words = shlex::split(command.trim()).unwrap();
    assert!(words.iter().any(|w| w == "--resume"), "{command}");
    let o = std::process::Command::new(&words[0])
        .args(&words[1..])
        .current_dir(common::root())
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(
        err.contains(&format!("{} of 4 cases done", done.len())),
        "{err}"
    );
    assert_same_as_whole(&out);

    // Twice: the process stops at once (exit 130 when the second press comes before the
    // cancelled case has wound down), and what it leaves resumes to the same results.
    let out = tmp.path().join("twice");
    let (mut child, log) = study_with_a_finished_case(&out, &ck);
    sigint(&child);
    sigint(&child);
    let start = std::time::Instant::now();
    let status = child.wait().unwrap();
    let err = log.join().unwrap();
    assert!(
        start.elapsed() < std::time::Duration::from_secs(10),
        "{err}"
    );
    assert!(!status.success(), "{err}");
    if status.code() == Some(130) {
        assert!(err.contains("stopped; finished cases are kept"), "{err}");
    }
    for f in case_files(&out) {
        let _: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&f).unwrap()).unwrap();
    }
    let mut again = vec!["study", "presets/tiny.toml", "--resume", "--out"];
    again.push(out.to_str().unwrap());
    again.extend(INTERRUPTED_SWEEP);
    let o = spt_in(&again, &ck);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_same_as_whole(&out);
}

/// With two jobs, a case waiting for a seated state another case is making starts as soon
/// as that state is saved, not when its maker's case ends: the maker is held 10 s after
/// writing the seated checkpoint, and the other case starts (from it) in that time.
#[test]
fn a_case_starts_once_the_state_it_waits_on_is_saved() {
    let tmp = tempfile::tempdir().unwrap();
    let o = spt_vcc()
        .args([
            "study",
            "presets/tiny.toml",
            "--set",
            "sweep.eta_d=[0.5, 1.0]",
            "--seeds",
            "1",
            "--jobs",
            "2",
            "--threads",
            "1",
            "--out",
        ])
        .arg(tmp.path().join("out"))
        .arg("--checkpoints")
        .arg(tmp.path().join("ck"))
        .env("SPT_VCC_TEST_PAUSE_AFTER_WRITE", "seated-:10")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    let at = |what: &str| {
        err.lines()
            .position(|l| l.starts_with(what))
            .unwrap_or_else(|| panic!("no line starting {what:?}:\n{err}"))
    };
    let waiter = at("case 1 (η_d = 1, l = 10 m, seed 1) started");
    let maker_done = at("case 0 (η_d = 0.5, l = 10 m, seed 1) done");
    assert!(waiter < maker_done, "{err}");
    assert!(
        err.lines().any(|l| l.starts_with("case 1: ")
            && l.contains("seating")
            && l.contains("from the checkpoint")),
        "{err}"
    );
}
