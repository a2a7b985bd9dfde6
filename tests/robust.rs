//! A run that cannot succeed stops before any work, and one whose disk fills leaves whole
//! files: absurd values are refused naming the field and its bound, a run larger than the
//! machine's memory is refused with the figures (and runs with `--force`), output folders
//! that cannot be written are refused before the first step, and a write that fails as on a
//! full disk names the file, leaves no temporary and is made on the next run.
#![allow(clippy::unwrap_used)]

use serde_json::Value;
use std::path::Path;
use std::process::Output;

mod common;
use common::spt_vcc;

/// `run tiny` with `args`, results into `dir/out` and checkpoints into `dir/ck`.
fn run_tiny(dir: &Path, args: &[&str], env: &[(&str, &str)]) -> Output {
    let mut c = spt_vcc();
    c.args(["run", "tiny", "--quiet", "--threads", "1", "--out"])
        .arg(dir.join("out"))
        .arg("--checkpoints")
        .arg(dir.join("ck"))
        .args(args);
    for (k, v) in env {
        c.env(k, v);
    }
    c.output().unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Every file under `dir`, relative names, sorted.
fn files(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .map(|r| {
            r.map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
                .collect()
        })
        .unwrap_or_default();
    v.sort();
    v
}

/// A refusal before any work: non-zero exit, nothing created, no phase started.
fn assert_refused_before_work(dir: &Path, o: &Output, what: &str) {
    let err = stderr(o);
    assert!(!o.status.success(), "{what} was accepted: {err}");
    assert!(
        !dir.join("out").exists() && !dir.join("ck").exists(),
        "{what}: files were written"
    );
    assert!(!err.contains("started"), "{what}: a phase started: {err}");
}

/// The absurd values: each refused naming the field and its bound.
#[test]
fn absurd_values_are_refused_naming_the_field_and_the_bound() {
    let cases = [
        ("rod.length=1e9", "rod.length must lie in [1, 30] m"),
        (
            "chamber.diameter=100",
            "chamber.diameter must lie in [0.05, 2] m",
        ),
        (
            "specimen.confinement=1e12",
            "specimen.confinement must lie in [10000, 2000000] Pa",
        ),
        (
            "hammer.drop=1e6",
            "hammer.drop must lie in [0.0304, 3.04] m",
        ),
        ("hammer.mass=1e9", "hammer.mass must lie in [10, 127] kg"),
        (
            "install.speed=1e5",
            "install.speed must lie in [0.02, 2] m/s",
        ),
    ];
    for (set, expect) in cases {
        let tmp = tempfile::tempdir().unwrap();
        let o = run_tiny(tmp.path(), &["--set", set], &[]);
        assert_refused_before_work(tmp.path(), &o, set);
        let err = stderr(&o);
        // The bound, then its reason in brackets, then the value given.
        assert!(
            err.contains(&format!("{expect} (")),
            "{set}: '{expect} (' not in: {err}"
        );
        let value: f64 = set.split_once('=').unwrap().1.parse().unwrap();
        assert!(err.contains(&format!("got {value}\n")), "{err}");
    }
    // `--explain` refuses the same way, and prints nothing.
    let tmp = tempfile::tempdir().unwrap();
    let o = run_tiny(
        tmp.path(),
        &["--set", "chamber.diameter=100", "--explain"],
        &[],
    );
    assert_refused_before_work(tmp.path(), &o, "--explain");
    assert!(o.stdout.is_empty());
    assert!(stderr(&o).contains("chamber.diameter must lie in [0.05, 2] m"));
}

/// A scene within every bound whose grains are too small for this machine: refused with the
/// estimate, the machine's memory and the way past it, before anything is allocated.
/// `--explain` describes it from the estimate alone.
#[test]
fn a_run_larger_than_the_machine_is_refused_with_the_figures() {
    let set = [
        "--set",
        "chamber.diameter=2",
        "--set",
        "chamber.height=2",
        "--set",
        "sand.grading=[[0.001, 0.0], [0.002, 100.0]]",
    ];
    let tmp = tempfile::tempdir().unwrap();
    let o = run_tiny(tmp.path(), &set, &[]);
    assert_refused_before_work(tmp.path(), &o, "a huge scene");
    let err = stderr(&o);
    for part in ["particles", "more than this machine's", "--force", "TiB"] {
        assert!(err.contains(part), "'{part}' not in: {err}");
    }
    let mut explain = set.to_vec();
    explain.push("--explain");
    let o = run_tiny(tmp.path(), &explain, &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = String::from_utf8(o.stdout).unwrap();
    assert!(text.contains("too large"), "{text}");
    assert!(
        text.contains("spheres (seed 1)") && text.contains("≈ "),
        "{text}"
    );
    assert!(!tmp.path().join("out").exists());
}

#[test]
fn output_folders_that_cannot_be_written_are_refused_before_work() {
    let tmp = tempfile::tempdir().unwrap();
    // A missing parent of a folder given on the command line: a typo, not a folder to make.
    let missing = tmp.path().join("no-such-folder/out");
    let o = spt_vcc()
        .args(["run", "tiny", "--out"])
        .arg(&missing)
        .arg("--checkpoints")
        .arg(tmp.path().join("ck"))
        .output()
        .unwrap();
    assert_refused_before_work(tmp.path(), &o, "a missing parent");
    let err = stderr(&o);
    assert!(
        err.contains("does not exist") && err.contains("no-such-folder"),
        "{err}"
    );
    // A file where the folder should be.
    std::fs::write(tmp.path().join("file"), b"").unwrap();
    let o = spt_vcc()
        .args(["run", "tiny", "--out"])
        .arg(tmp.path().join("file/out"))
        .arg("--checkpoints")
        .arg(tmp.path().join("ck"))
        .output()
        .unwrap();
    assert_refused_before_work(tmp.path(), &o, "a file in the way");
    assert!(stderr(&o).contains("is not a folder"), "{}", stderr(&o));
    // A read-only folder: permission bits where they bind this user, else /sys, which no
    // user can create files in.
    let ro = tmp.path().join("ro");
    std::fs::create_dir(&ro).unwrap();
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(&ro, std::fs::Permissions::from_mode(0o555)).unwrap();
    let parent = if std::fs::write(ro.join("x"), b"").is_ok() {
        Path::new("/sys").to_path_buf()
    } else {
        ro.clone()
    };
    let o = spt_vcc()
        .args(["run", "tiny", "--out"])
        .arg(parent.join("spt-vcc-out"))
        .arg("--checkpoints")
        .arg(tmp.path().join("ck"))
        .output()
        .unwrap();
    std::fs::set_permissions(&ro, std::fs::Permissions::from_mode(0o755)).unwrap();
    assert_refused_before_work(tmp.path(), &o, "a read-only folder");
    let err = stderr(&o);
    assert!(
        err.contains("cannot write in") && err.contains(&parent.display().to_string()),
        "{err}"
    );
    // A study checks its folders the same way before its first case.
    for (out, ck, why) in [
        (missing.clone(), tmp.path().join("ck"), "does not exist"),
        (
            tmp.path().join("study"),
            tmp.path().join("file/ck"),
            "is not a folder",
        ),
    ] {
        let o = spt_vcc()
            .args(["study", "tiny", "--seeds", "1", "--out"])
            .arg(&out)
            .arg("--checkpoints")
            .arg(&ck)
            .output()
            .unwrap();
        assert!(!o.status.success(), "{why}: {}", stderr(&o));
        assert!(stderr(&o).contains(why), "{why}: {}", stderr(&o));
        assert!(!tmp.path().join("study").exists() && !tmp.path().join("ck").exists());
    }
}

fn summary(dir: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("out/summary.json")).unwrap()).unwrap()
}

/// The blows of a summary without their wall-clock fields.
fn blows(s: &Value) -> Value {
    let mut b = s["blows"].clone();
    for blow in b.as_array_mut().unwrap() {
        blow.as_object_mut()
            .unwrap()
            .retain(|k, _| !k.ends_with("wall_seconds"));
    }
    b
}

/// The disk fills while the results are written: the error names the file, no temporary
/// and no half file is left, the checkpoints are whole, and the same command completes once
/// there is room, with a clean run's numbers.
#[test]
fn a_full_disk_names_the_file_leaves_no_half_file_and_the_rerun_completes() {
    let clean = tempfile::tempdir().unwrap();
    let o = run_tiny(clean.path(), &[], &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    let clean_summary = summary(clean.path());

    for file in ["summary.json", "blows.csv"] {
        let tmp = tempfile::tempdir().unwrap();
        let o = run_tiny(tmp.path(), &[], &[("SPT_VCC_TEST_ENOSPC", file)]);
        let err = stderr(&o);
        assert!(!o.status.success(), "{file}: a full disk went unnoticed");
        let path = tmp.path().join("out").join(file);
        assert!(
            err.contains(&path.display().to_string()) && err.contains("No space left on device"),
            "{file}: {err}"
        );
        let out = files(&tmp.path().join("out"));
        assert!(!out.contains(&file.to_string()), "{file}: {out:?}");
        assert!(out.iter().all(|f| !f.ends_with(".tmp")), "{out:?}");
        // The checkpoints were written whole and are reused.
        assert_eq!(files(&tmp.path().join("ck")).len(), 3);
        let o = run_tiny(tmp.path(), &[], &[]);
        assert!(o.status.success(), "{}", stderr(&o));
        let again = summary(tmp.path());
        assert_eq!(again["specimen"]["from_checkpoint"], Value::Bool(true));
        assert_eq!(blows(&again), blows(&clean_summary), "{file}");
        assert_eq!(
            std::fs::read(tmp.path().join("out/blows.csv")).unwrap(),
            std::fs::read(clean.path().join("out/blows.csv")).unwrap()
        );
    }

    // A checkpoint that cannot be saved costs its reuse only: the run completes, the log
    // names the file, and no temporary is left.
    let tmp = tempfile::tempdir().unwrap();
    let o = run_tiny(tmp.path(), &[], &[("SPT_VCC_TEST_ENOSPC", ".ckpt")]);
    let err = stderr(&o);
    assert!(o.status.success(), "{err}");
    assert!(
        err.contains("could not save checkpoint") && err.contains("No space left on device"),
        "{err}"
    );
    assert_eq!(files(&tmp.path().join("ck")), Vec::<String>::new());
    assert_eq!(blows(&summary(tmp.path())), blows(&clean_summary));
}

/// A process killed halfway through writing a checkpoint (the specimen's, then the seated
/// state's) leaves at most a stray temporary, never a checkpoint file that is half written;
/// the rerun makes the state again and gives the clean run's blow to the bit.
#[test]
fn a_kill_while_a_checkpoint_is_written_loses_only_that_state() {
    let clean = tempfile::tempdir().unwrap();
    let o = run_tiny(clean.path(), &[], &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    let clean_summary = summary(clean.path());
    for (kind, before) in [("specimen-", 0), ("seated-", 2)] {
        let tmp = tempfile::tempdir().unwrap();
        let o = run_tiny(tmp.path(), &[], &[("SPT_VCC_TEST_KILL_IN_WRITE", kind)]);
        assert!(!o.status.success(), "{kind}: the process was not killed");
        let ck = files(&tmp.path().join("ck"));
        let whole: Vec<&String> = ck.iter().filter(|f| f.ends_with(".ckpt")).collect();
        assert_eq!(whole.len(), before, "{kind}: {ck:?}");
        assert!(whole.iter().all(|f| !f.starts_with(kind)), "{kind}: {ck:?}");
        assert!(
            ck.iter()
                .any(|f| f.starts_with(kind) && f.ends_with(".tmp")),
            "{ck:?}"
        );
        // The stray temporary, aged past the age a live writer could have, is removed by
        // the rerun, which names it in its log.
        let stray = tmp
            .path()
            .join("ck")
            .join(ck.iter().find(|f| f.ends_with(".tmp")).unwrap());
        let aged =
            std::time::SystemTime::now() - 2 * spt_vcc::protocol::summary::STALE_TEMPORARY_AGE;
        std::fs::File::options()
            .write(true)
            .open(&stray)
            .unwrap()
            .set_modified(aged)
            .unwrap();
        let o = run_tiny(tmp.path(), &[], &[]);
        assert!(o.status.success(), "{kind}: {}", stderr(&o));
        assert!(
            !stray.exists() && stderr(&o).contains("temporary file(s) that killed writes left"),
            "{kind}: {}",
            stderr(&o)
        );
        let again = summary(tmp.path());
        assert_eq!(blows(&again), blows(&clean_summary), "{kind}");
    }
}

/// On a machine too small for the run (a test hook stands for one of 1 MiB), `run` and
/// `study` refuse before any work, with the figures and the way past it; `--force` runs them,
/// and the forced run's blows are the unforced run's on this machine.
#[test]
fn force_runs_past_the_memory_refusal() {
    let small = [("SPT_VCC_TEST_MEMORY_BYTES", "1048576")];
    let clean = tempfile::tempdir().unwrap();
    let o = run_tiny(clean.path(), &[], &[]);
    assert!(o.status.success(), "{}", stderr(&o));

    let tmp = tempfile::tempdir().unwrap();
    let o = run_tiny(tmp.path(), &[], &small);
    assert_refused_before_work(tmp.path(), &o, "a run larger than the machine");
    let err = stderr(&o);
    for part in ["more than this machine's 1.0 MiB", "--force"] {
        assert!(err.contains(part), "'{part}' not in: {err}");
    }
    let o = run_tiny(tmp.path(), &["--force"], &small);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(blows(&summary(tmp.path())), blows(&summary(clean.path())));

    let study = |extra: &[&str]| {
        let mut c = spt_vcc();
        c.args(["study", "tiny", "--threads", "1", "--out"])
            .arg(tmp.path().join("study"))
            .arg("--checkpoints")
            .arg(tmp.path().join("study-ck"))
            .args(extra)
            .envs(small);
        c.output().unwrap()
    };
    let o = study(&[]);
    let err = stderr(&o);
    assert!(!o.status.success(), "the study was not refused: {err}");
    assert!(err.contains("--force") && !err.contains("started"), "{err}");
    assert!(!tmp.path().join("study").exists() && !tmp.path().join("study-ck").exists());
    let o = study(&["--force"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(tmp.path().join("study/cases.csv").exists());
}
