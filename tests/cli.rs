//! The `run` command end to end on `tiny`: specimen quality, determinism across thread
//! counts, checkpoint reuse and refusal, bad presets refused before any work.
#![allow(clippy::unwrap_used)]

use serde_json::Value;
use std::path::Path;

mod common;
use common::{root, spt_vcc};

fn run_tiny(out: &Path, ckpt: &Path, threads: usize, extra: &[&str]) -> Value {
    let st = spt_vcc()
        .args(["run", "presets/tiny.toml", "--quiet", "--threads"])
        .arg(threads.to_string())
        .arg("--out")
        .arg(out)
        .arg("--checkpoints")
        .arg(ckpt)
        .args(extra)
        .current_dir(root())
        .output()
        .unwrap();
    assert!(
        st.status.success(),
        "{}",
        String::from_utf8_lossy(&st.stderr)
    );
    serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap()
}

/// `tiny` on 2 threads with its progress and log lines: they are returned (stderr).
fn run_tiny_stderr(out: &Path, ckpt: &Path) -> String {
    let st = spt_vcc()
        .args(["run", "presets/tiny.toml", "--threads", "2", "--out"])
        .arg(out)
        .arg("--checkpoints")
        .arg(ckpt)
        .current_dir(root())
        .output()
        .unwrap();
    assert!(st.status.success());
    String::from_utf8_lossy(&st.stderr).into_owned()
}

/// Drop wall-clock fields, which differ from run to run.
fn strip_timings(v: &mut Value) {
    match v {
        Value::Object(m) => {
            for k in [
                "wall_seconds",
                "settling_wall_seconds",
                "particle_steps_per_second",
                "threads",
                "from_checkpoint",
            ] {
                m.remove(k);
            }
            m.values_mut().for_each(strip_timings);
        }
        Value::Array(a) => a.iter_mut().for_each(strip_timings),
        _ => {}
    }
}

#[test]
fn tiny_specimen_meets_targets_and_threads_agree() {
    let tmp = tempfile::tempdir().unwrap();
    let one = run_tiny(&tmp.path().join("t1"), &tmp.path().join("c1"), 1, &[]);
    let two = run_tiny(&tmp.path().join("t2"), &tmp.path().join("c2"), 2, &[]);
    // Specimen quality (model.md §4 targets of presets/tiny.toml).
    let sp = &one["specimen"];
    let porosity = sp["porosity"].as_f64().unwrap();
    assert!((porosity - 0.44).abs() < 0.005, "porosity {porosity}");
    for k in ["stress_top", "stress_bottom", "stress_lateral"] {
        let s = sp[k].as_f64().unwrap();
        assert!((s / 100e3 - 1.0).abs() < 0.03, "{k} = {s} Pa");
    }
    assert!(sp["coordination"].as_f64().unwrap() > 2.0);
    // The blow on tiny: finite, penetrates, ledger closes within 1 % of E_blow.
    let b = &one["blows"][0];
    let e_blow = b["e_blow"].as_f64().unwrap();
    assert!(e_blow.is_finite() && e_blow > 0.0);
    assert!(b["penetration"].as_f64().unwrap() > 0.0);
    // The deepest point is at least the final one; the end velocity is reported.
    assert!(b["penetration_peak"].as_f64().unwrap() >= b["penetration"].as_f64().unwrap());
    assert!(b["end_velocity"].as_f64().unwrap().is_finite());
    let resid = b["ledger"]["residual"].as_f64().unwrap();
    assert!(
        resid.abs() < 0.01 * e_blow,
        "residual {resid} J of E_blow {e_blow} J"
    );
    // Same numbers on 1 and 2 threads, bit for bit (JSON prints shortest round-trip floats).
    let (mut a, mut b) = (one.clone(), two.clone());
    strip_timings(&mut a);
    strip_timings(&mut b);
    assert_eq!(a, b);
    assert_eq!(two["threads"].as_u64(), Some(2));
    // No recording sink: no particle frame was built and no recording written.
    assert_eq!(one["run"]["frames"].as_u64(), Some(0));
    for d in ["t1", "t2"] {
        let mut files: Vec<_> = std::fs::read_dir(tmp.path().join(d))
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        files.sort();
        assert_eq!(files, ["blows.csv", "summary.json"], "{d}");
    }
    // The blow's time series: same bytes on 1 and 2 threads, time increasing, and
    // E_blow = W_H + U_R on every row.
    let csv1 = std::fs::read_to_string(tmp.path().join("t1/blows.csv")).unwrap();
    let csv2 = std::fs::read_to_string(tmp.path().join("t2/blows.csv")).unwrap();
    assert_eq!(csv1, csv2);
    let mut lines = csv1.lines();
    assert_eq!(
        lines.next(),
        Some(spt_vcc::protocol::series::header().as_str())
    );
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|x| x.parse().unwrap()).collect())
        .collect();
    // One sample per 20 µs of a blow that lasts up to 50 ms.
    assert!(rows.len() > 100, "{} rows", rows.len());
    assert!(rows.windows(2).all(|w| w[1][1] > w[0][1]));
    for r in &rows {
        assert!(
            (r[8] - (r[6] + r[7])).abs() <= 1e-9 * r[8].abs().max(1.0),
            "{r:?}"
        );
    }
}

#[test]
fn checkpoint_is_reused_and_a_corrupt_one_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let ck = tmp.path().join("ck");
    let first = run_tiny(&tmp.path().join("a"), &ck, 2, &[]);
    assert_eq!(first["specimen"]["from_checkpoint"], Value::Bool(false));
    // Same preset and seed, a blow-only change: both checkpoints are reused.
    let second = run_tiny(&tmp.path().join("b"), &ck, 2, &["--set", "blow.eta_d=0.9"]);
    assert_eq!(second["specimen"]["from_checkpoint"], Value::Bool(true));
    assert_eq!(second["install"]["from_checkpoint"], Value::Bool(true));
    assert_eq!(
        first["specimen"]["porosity"],
        second["specimen"]["porosity"]
    );
    // Reusing must give exactly the numbers of a fresh run.
    let again = run_tiny(&tmp.path().join("c"), &ck, 2, &[]);
    assert_eq!(
        first["blows"][0]["penetration"],
        again["blows"][0]["penetration"]
    );
    // The progress rate after a checkpoint load counts the steps run, not the loaded step
    // count (it read 317 M p-steps/s here; 2 cores never beat 30 M in any of our benches).
    let err = run_tiny_stderr(&tmp.path().join("e"), &ck);
    let rates: Vec<f64> = err
        .lines()
        .filter_map(|l| l.strip_suffix(" M p-steps/s"))
        .map(|l| l.rsplit(' ').next().unwrap().parse().unwrap())
        .collect();
    assert!(!rates.is_empty(), "no progress line: {err}");
    assert!(rates.iter().all(|&r| r > 0.0 && r < 200.0), "{rates:?}");
    // Corrupt every checkpoint: refused with a reason, regenerated, same numbers.
    for e in std::fs::read_dir(&ck).unwrap() {
        let p = e.unwrap().path();
        let mut bytes = std::fs::read(&p).unwrap();
        let n = bytes.len();
        bytes[n - 10] ^= 0xff;
        std::fs::write(&p, bytes).unwrap();
    }
    let err = run_tiny_stderr(&tmp.path().join("d"), &ck);
    assert!(err.contains("refused: corrupt payload"), "{err}");
    let d: Value =
        serde_json::from_str(&std::fs::read_to_string(tmp.path().join("d/summary.json")).unwrap())
            .unwrap();
    assert_eq!(d["specimen"]["from_checkpoint"], Value::Bool(false));
    assert_eq!(
        first["blows"][0]["penetration"],
        d["blows"][0]["penetration"]
    );
}

#[test]
fn bad_presets_are_refused_by_field_before_any_work() {
    let dir = root().join("tests/invalid_presets");
    let mut n = 0;
    for e in std::fs::read_dir(&dir).unwrap() {
        let path = e.unwrap().path();
        let text = std::fs::read_to_string(&path).unwrap();
        let expect = text
            .lines()
            .find_map(|l| l.strip_prefix("# expect: "))
            .unwrap_or_else(|| panic!("{} has no '# expect:' line", path.display()));
        let tmp = tempfile::tempdir().unwrap();
        let out = tmp.path().join("out");
        let o = spt_vcc()
            .arg("run")
            .arg(&path)
            .arg("--out")
            .arg(&out)
            .arg("--checkpoints")
            .arg(tmp.path().join("ck"))
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{} was accepted", path.display());
        assert!(
            err.contains(expect),
            "{}: '{expect}' not in: {err}",
            path.display()
        );
        assert!(
            !out.exists() && !tmp.path().join("ck").exists(),
            "{} wrote files",
            path.display()
        );
        n += 1;
    }
    assert!(n >= 8);
}

#[test]
fn set_override_is_validated_like_the_file() {
    let tmp = tempfile::tempdir().unwrap();
    let o = spt_vcc()
        .args([
            "run",
            "presets/tiny.toml",
            "--set",
            "sand.poisson=0.52",
            "--out",
        ])
        .arg(tmp.path().join("o"))
        .current_dir(root())
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(
        err.contains("sand.poisson must lie in (-1, 0.5)") && err.contains("got 0.52"),
        "{err}"
    );
    assert!(!tmp.path().join("o").exists());
}

/// With `blow.walls = "held"` the walls stand still through the blow, so they do no
/// work on the packing (exactly zero in the ledger) and the ledger still closes; with the
/// default lid (servo base and lateral wall) they do some. Both blows start from the same checkpointed installed state.
#[test]
fn held_walls_do_no_work_during_the_blow() {
    let tmp = tempfile::tempdir().unwrap();
    let ck = tmp.path().join("ck");
    let servo = run_tiny(&tmp.path().join("servo"), &ck, 2, &[]);
    let held = run_tiny(
        &tmp.path().join("held"),
        &ck,
        2,
        &["--set", "blow.walls=held"],
    );
    assert_eq!(held["install"]["from_checkpoint"], Value::Bool(true));
    let (bs, bh) = (&servo["blows"][0], &held["blows"][0]);
    assert!(bs["ledger"]["wall_work"].as_f64().unwrap().abs() > 0.0);
    assert_eq!(bh["ledger"]["wall_work"].as_f64(), Some(0.0));
    let e = bh["e_blow"].as_f64().unwrap();
    assert!(bh["ledger"]["residual"].as_f64().unwrap().abs() < 0.01 * e);
}

/// A blow measures the unbalanced-force ratio only where it is read (World::
/// set_unbalanced_on_request): every sample row still carries its own step's ratio, and
/// the rest test still sees it.
#[test]
fn blow_rows_and_rest_test_see_a_measured_unbalanced_ratio() {
    let tmp = tempfile::tempdir().unwrap();
    let ck = tmp.path().join("ck");
    let column = |out: &Path| -> Vec<f64> {
        let csv = std::fs::read_to_string(out.join("blows.csv")).unwrap();
        csv.lines()
            .skip(1)
            .map(|l| l.rsplit(',').next().unwrap().parse().unwrap())
            .collect()
    };
    // The rod stays far above 10 × rest_velocity, so only the samples measure: a row
    // left with a stale ratio would repeat the one before.
    let fast = tmp.path().join("fast");
    run_tiny(&fast, &ck, 2, &[]);
    let u = column(&fast);
    assert!(u.len() > 50, "{}", u.len());
    assert!(u.windows(2).all(|w| w[0] != w[1]), "{u:?}");
    // A rest criterion the rod meets: the blow ends at rest, on a measured ratio below it.
    let rest = tmp.path().join("rest");
    let v = run_tiny(
        &rest,
        &ck,
        2,
        &[
            "--set",
            "blow.rest_velocity=0.3",
            "--set",
            "blow.rest_unbalanced=0.5",
            "--set",
            "blow.rest_duration=0.0005",
        ],
    );
    assert_eq!(v["blows"][0]["end"], Value::String("rest".into()));
    assert!(*column(&rest).last().unwrap() < 0.5);
}

#[test]
fn installation_has_its_own_overlap_cap() {
    let tmp = tempfile::tempdir().unwrap();
    let ck = tmp.path().join("ck");
    let base = run_tiny(&tmp.path().join("a"), &ck, 2, &[]);
    let reached = base["install"]["max_overlap"].as_f64().unwrap();
    assert!(reached > 0.0 && reached < 0.1, "push overlap {reached}");
    // A generous installation cap that is never reached changes nothing: same bits.
    let loose = run_tiny(
        &tmp.path().join("b"),
        &ck,
        2,
        &["--set", "install.overlap_cap=0.3"],
    );
    assert_eq!(loose["specimen"]["from_checkpoint"], Value::Bool(true));
    assert_eq!(
        base["blows"][0]["penetration"],
        loose["blows"][0]["penetration"]
    );
    // Half the overlap the push reaches: the installation stops and names the field.
    let out = spt_vcc()
        .args(["run", "presets/tiny.toml", "--quiet", "--out"])
        .arg(tmp.path().join("c"))
        .arg("--checkpoints")
        .arg(&ck)
        .arg("--set")
        .arg(format!("install.overlap_cap={}", 0.5 * reached))
        .current_dir(root())
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "a push past its cap was accepted");
    assert!(err.contains("install.overlap_cap"), "{err}");
    assert!(err.contains("exceeds the cap"), "{err}");
}

/// `completions SHELL` writes a script the shell accepts, and sourcing the bash one registers
/// completion for `spt-vcc` with its commands.
#[test]
fn completions_are_valid_shell() {
    let out = spt_vcc().args(["completions", "bash"]).output().unwrap();
    assert!(out.status.success());
    let script = String::from_utf8(out.stdout).unwrap();
    for cmd in ["run", "study", "tui", "completions", "man"] {
        assert!(script.contains(cmd), "bash completion lacks {cmd}");
    }
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("spt-vcc.bash");
    std::fs::write(&file, &script).unwrap();
    let syntax = std::process::Command::new("bash")
        .arg("-n")
        .arg(&file)
        .output()
        .unwrap();
    assert!(
        syntax.status.success(),
        "bash -n: {}",
        String::from_utf8_lossy(&syntax.stderr)
    );
    let sourced = std::process::Command::new("bash")
        .arg("-c")
        .arg(format!("source {} && complete -p spt-vcc", file.display()))
        .output()
        .unwrap();
    assert!(
        String::from_utf8_lossy(&sourced.stdout).contains("spt-vcc"),
        "{}",
        String::from_utf8_lossy(&sourced.stderr)
    );
    for shell in ["zsh", "fish", "elvish", "powershell"] {
        let out = spt_vcc().args(["completions", shell]).output().unwrap();
        assert!(out.status.success() && out.stdout.len() > 1000, "{shell}");
    }
    let bad = spt_vcc().args(["completions", "cmd"]).output().unwrap();
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("possible values"));
}

/// `man` prints a roff page naming every command; `man --out DIR` writes one per command.
#[test]
fn man_pages_cover_every_command() {
    let commands = [
        "tui",
        "run",
        "study",
        "report",
        "convergence",
        "bench",
        "completions",
        "man",
    ];
    let out = spt_vcc().arg("man").output().unwrap();
    assert!(out.status.success());
    let page = String::from_utf8(out.stdout).unwrap();
    assert!(page.contains(".TH spt-vcc 1"), "{page}");
    for cmd in commands {
        assert!(
            page.contains(&format!("spt\\-vcc\\-{cmd}(1)")),
            "{cmd} not in the page"
        );
    }
    let dir = tempfile::tempdir().unwrap();
    let out = spt_vcc()
        .args(["man", "--out"])
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(out.status.success());
    for cmd in commands {
        let text = std::fs::read_to_string(dir.path().join(format!("spt-vcc-{cmd}.1"))).unwrap();
        assert!(
            text.starts_with(".ie") && text.contains(".SH NAME"),
            "{cmd}"
        );
    }
}

/// `--version` names the commit that built the binary (the checkout's HEAD, which cargo
/// rebuilds on), or says it is unknown outside a git checkout.
#[test]
fn version_names_the_commit() {
    let out = spt_vcc().arg("--version").output().unwrap();
    assert!(out.status.success());
    let version = String::from_utf8(out.stdout).unwrap();
    let head = std::process::Command::new("git")
        .args(["rev-parse", "--short", "HEAD"])
        .current_dir(root())
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map_or("unknown".to_string(), |o| {
            String::from_utf8_lossy(&o.stdout).trim().to_string()
        });
    assert_eq!(
        version.trim(),
        format!("spt-vcc {} (commit {head})", env!("CARGO_PKG_VERSION"))
    );
}

/// From a folder outside any checkout every shipped preset is found by name (the binary
/// carries them); inside a checkout, from any of its folders, a name reads the checkout's
/// presets/ first, so an edited preset wins over the built-in copy.
#[test]
fn presets_by_name_from_any_folder() {
    let away = tempfile::tempdir().unwrap();
    for (name, _) in spt_vcc::model::embedded::PRESETS {
        let out = spt_vcc()
            .args(["run", name, "--explain"])
            .current_dir(away.path())
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{name}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        assert!(String::from_utf8_lossy(&out.stdout).starts_with(&format!("{name}: ")));
    }
    assert!(
        std::fs::read_dir(away.path()).unwrap().next().is_none(),
        "--explain wrote files"
    );

    // A checkout whose tiny.toml is broken: run from a subfolder, the name finds that file.
    let checkout = tempfile::tempdir().unwrap();
    std::fs::write(
        checkout.path().join("Cargo.toml"),
        "[package]\nname = \"spt-vcc\"\n",
    )
    .unwrap();
    std::fs::create_dir_all(checkout.path().join("presets")).unwrap();
    std::fs::create_dir_all(checkout.path().join("scripts")).unwrap();
    let tiny = std::fs::read_to_string(root().join("presets/tiny.toml")).unwrap();
    std::fs::write(
        checkout.path().join("presets/tiny.toml"),
        tiny.replace("seed = 1", "seed = -1"),
    )
    .unwrap();
    let out = spt_vcc()
        .args(["run", "tiny", "--explain"])
        .current_dir(checkout.path().join("scripts"))
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("presets/tiny.toml") && err.contains("seed"),
        "{err}"
    );
    // `quick` is not in that checkout: the built-in one runs.
    let out = spt_vcc()
        .args(["run", "quick", "--explain"])
        .current_dir(checkout.path().join("scripts"))
        .output()
        .unwrap();
    assert!(out.status.success());
}

/// `convergence --sequence` ladders the whole counted sequence: a rung's row is the same
/// sequence `run` gives at that f (its counted set, N and the steps of every blow), and the
/// CSV names the counted set.
#[test]
fn a_sequence_ladder_rung_is_the_run_at_its_fraction() {
    let dir = tempfile::tempdir().unwrap();
    let (ladder, ckpt) = (dir.path().join("ladder"), dir.path().join("ckpt"));
    let out = spt_vcc()
        .args([
            "convergence",
            "presets/tiny.toml",
            "--set",
            "blow.count=2",
            "--sequence",
            "--fractions",
            "0.2,0.4",
            "--seeds",
            "3",
            "--threads",
            "2",
            "--out",
        ])
        .arg(&ladder)
        .arg("--checkpoints")
        .arg(&ckpt)
        .current_dir(root())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let csv = std::fs::read_to_string(ladder.join("convergence.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let rung: Vec<&str> = lines
        .find(|l| l.starts_with("ladder,0.4,0.4,1,"))
        .unwrap()
        .split(',')
        .collect();
    let run = run_tiny(
        &dir.path().join("run"),
        &ckpt,
        1,
        &[
            "--set",
            "blow.count=2",
            "--set",
            "numerics.blow_dt_fraction=0.4",
        ],
    );
    let seq = &run["sequence"];
    assert_eq!(seq["counted_from"], 2);
    let counted_set: f64 = rung[col("counted_set")].parse().unwrap();
    let n: f64 = rung[col("N")].parse().unwrap();
    let rel = |a: f64, b: f64| ((a - b) / b).abs();
    // The CSV carries 10 significant digits of the same deterministic run.
    assert!(rel(counted_set, seq["counted_set"].as_f64().unwrap()) < 1e-8);
    assert!(rel(n, seq["N"].as_f64().unwrap()) < 1e-8);
    let steps: u64 = run["blows"]
        .as_array()
        .unwrap()
        .iter()
        .map(|b| b["steps"].as_u64().unwrap())
        .sum();
    assert_eq!(rung[col("steps")].parse::<u64>().unwrap(), steps);
}
