//! The rerun sink on a hand-made event stream, checked with the stock rerun tools
//! (`pip install rerun-sdk==0.36.3`; `tests/check_rrd.py`). Without them the checks are
//! skipped with a note, except under `CI`, where they fail.

#![allow(clippy::unwrap_used)]

mod common;
use common::spt_vcc;

use common::fake;
use spt_vcc::model::preset::{ColorBy, Record, Subset};
use spt_vcc::protocol::events::EventSink;
use spt_vcc::sinks::record::{entity_paths, frame_request, RerunSink};
use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn checker() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/check_rrd.py")
}

/// Whether the rerun CLI and Python package are here; panics under CI if not.
fn rerun_tools() -> bool {
    let ok = Command::new("python3")
        .args(["-c", "import rerun, rerun.experimental"])
        .status()
        .is_ok_and(|s| s.success())
        && Command::new("rerun")
            .arg("--version")
            .stdout(Stdio::null())
            .status()
            .is_ok_and(|s| s.success());
    if !ok {
        assert!(
            std::env::var_os("CI").is_none(),
            "rerun tools missing: pip install rerun-sdk==0.36.3"
        );
        eprintln!("note: rerun-sdk==0.36.3 not installed; skipping the rrd checks");
    }
    ok
}

fn check(path: &Path, expect: serde_json::Value) {
    let out = Command::new("python3")
        .arg(checker())
        .arg(path)
        .arg(expect.to_string())
        .env("RERUN_ANALYTICS", "false")
        .output()
        .unwrap();
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.status.success(), "check_rrd.py failed:\n{text}");
    eprintln!("{}", text.trim());
}

#[test]
fn saved_recording_verifies_with_stock_tools() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("fake.rrd");
    let sent = fake::scripted_run(50, 5, 8);

    let mut sink = RerunSink::save(&path, &Record::default()).unwrap();
    for e in &sent.events {
        sink.event(e);
    }
    let stats = sink.finish().unwrap();
    assert_eq!(stats.frames as usize, sent.frames);
    assert_eq!(stats.samples as usize, sent.samples);
    assert_eq!(stats.errors, 0, "{:?}", stats.first_error);
    assert!(path.metadata().unwrap().len() > 0);

    if rerun_tools() {
        check(
            &path,
            serde_json::json!({
                "entity_paths": entity_paths(),
                "particle_frames": sent.frames,
                "e_blow_last": sent.e_blow_last,
                "rel_tol": 1e-9,
                "blueprint": true,
            }),
        );
    }
}

#[test]
fn memory_recording_is_a_valid_rrd() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("memory.rrd");
    let sent = fake::scripted_run(50, 2, 3);

    let (mut sink, memory) = RerunSink::memory(&Record::default()).unwrap();
    for e in &sent.events {
        sink.event(e);
    }
    sink.finish().unwrap();
    std::fs::write(&path, memory.rrd_bytes().unwrap()).unwrap();

    if rerun_tools() {
        check(
            &path,
            serde_json::json!({
                "entity_paths": ["world/sand/particles", "plots/energy/E_blow", "log"],
                "particle_frames": sent.frames,
                "e_blow_last": sent.e_blow_last,
            }),
        );
    }
}

#[test]
fn a_garbage_file_fails_the_check() {
    if !rerun_tools() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("garbage.rrd");
    std::fs::write(&path, b"not a recording at all").unwrap();
    let out = Command::new("python3")
        .arg(checker())
        .arg(&path)
        .arg("{}")
        .output()
        .unwrap();
    assert!(!out.status.success(), "a garbage file passed the check");
}

#[test]
fn frames_follow_the_record_section() {
    let record = Record {
        every_steps: 50,
        every_sim_time: 1e-4,
        subset: Subset::NearRod,
        subset_width: 0.1,
        color_by: ColorBy::Displacement,
    };
    let (sink, _memory) = RerunSink::memory(&record).unwrap();
    let request = sink.frames().unwrap();
    assert_eq!(request, frame_request(&record));
    assert_eq!(request.every_steps, 50);
    assert_eq!(request.subset, Subset::NearRod);
    assert_eq!(request.color_by, ColorBy::Displacement);
}

#[test]
fn dropping_the_sink_closes_the_recording() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("dropped.rrd");
    let sent = fake::scripted_run(50, 2, 2);
    {
        let mut sink = RerunSink::save(&path, &Record::default()).unwrap();
        for e in &sent.events {
            sink.event(e);
        }
        // No finish(): a panic unwinding through the runner drops its sinks.
    }
    if rerun_tools() {
        check(
            &path,
            serde_json::json!({
                "particle_frames": sent.frames,
                "e_blow_last": sent.e_blow_last,
            }),
        );
    }
}

/// The example binary, built by `cargo test` next to this test's binary.
fn example(name: &str) -> std::path::PathBuf {
    let exe = std::env::current_exe().unwrap();
    let dir = exe.parent().unwrap().parent().unwrap().join("examples");
    let path = dir.join(format!("{name}{}", std::env::consts::EXE_SUFFIX));
    assert!(
        path.exists(),
        "{} missing: cargo test builds examples (cargo build --release --examples)",
        path.display()
    );
    path
}

#[cfg(unix)]
#[test]
fn sigint_midway_leaves_a_readable_recording() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("sigint.rrd");
    let mut child = Command::new(example("record_sigint"))
        .arg(&path)
        .arg("200")
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let mut out = BufReader::new(child.stdout.take().unwrap());
    let mut line = String::new();
    out.read_line(&mut line).unwrap();
    assert_eq!(line.trim(), "recording");
    std::thread::sleep(Duration::from_secs(1));
    let kill = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(kill.success());

    let start = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if start.elapsed() > Duration::from_secs(60) {
            child.kill().unwrap();
            panic!("record_sigint did not exit after SIGINT");
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    line.clear();
    out.read_line(&mut line).unwrap();
    assert_eq!(
        status.code(),
        Some(130),
        "exit status {status}; said {line:?}"
    );

    // "frames F samples S e_blow_last E"
    let words: Vec<&str> = line.split_whitespace().collect();
    assert_eq!(words.len(), 6, "{line:?}");
    let frames: usize = words[1].parse().unwrap();
    let e_blow_last: f64 = words[5].parse().unwrap();
    assert!(frames > 10, "only {frames} frames in ~1 s");
    eprintln!(
        "SIGINT after {frames} frames, file {} bytes",
        path.metadata().unwrap().len()
    );

    if rerun_tools() {
        check(
            &path,
            serde_json::json!({
                "entity_paths": ["world/sand/particles", "world/chamber", "world/rod",
                                 "plots/energy/E_blow"],
                "particle_frames": frames,
                "e_blow_last": e_blow_last,
            }),
        );
    }
}

/// `spt-vcc run tiny` with a frame every 500 steps and `--set` each of `set`, its output,
/// checkpoints and recording (returned) in `dir`; it must succeed.
fn record_tiny(dir: &Path, set: &[&str]) -> std::path::PathBuf {
    let rrd = dir.join("tiny.rrd");
    let mut c = spt_vcc();
    c.args([
        "run",
        "presets/tiny.toml",
        "--quiet",
        "--set",
        "record.every_steps=500",
    ]);
    for s in set {
        c.args(["--set", s]);
    }
    let out = c
        .arg("--out")
        .arg(dir.join("out"))
        .arg("--checkpoints")
        .arg(dir.join("ck"))
        .arg("--rrd")
        .arg(&rrd)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    rrd
}

/// A real `tiny` run: the recording verifies, holds every entity path, one particle frame
/// per frame the run reports, and its last E_blow equals the summary's (relative 1e-9).
#[test]
fn tiny_run_recording_matches_summary() {
    if !rerun_tools() {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let rrd = record_tiny(tmp.path(), &[]);
    let summary: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(tmp.path().join("out/summary.json")).unwrap(),
    )
    .unwrap();
    let frames = summary["run"]["frames"].as_u64().unwrap();
    assert!(frames > 10, "{frames} frames");
    let e_blow = summary["blows"][0]["e_blow"].as_f64().unwrap();
    check(
        &rrd,
        serde_json::json!({
            "entity_paths": entity_paths(),
            "particle_frames": frames,
            "e_blow_last": e_blow,
            "rel_tol": 1e-9,
        }),
    );
}

#[test]
fn connect_without_a_viewer_does_not_hang() {
    // Port 9 (discard) on localhost: nobody listens, the flush times out or fails.
    let sent = fake::scripted_run(50, 1, 1);
    let start = Instant::now();
    let mut sink = RerunSink::connect(Some("127.0.0.1:9"), &Record::default()).unwrap();
    for e in &sent.events {
        sink.event(e);
    }
    let stats = sink.finish().unwrap();
    assert_eq!(stats.frames as usize, sent.frames);
    assert!(
        start.elapsed() < Duration::from_secs(30),
        "{:?}",
        start.elapsed()
    );
    eprintln!("no viewer: {stats:?} after {:?}", start.elapsed());
}

/// Needs a viewer: `rerun --headless --bind 127.0.0.1 --port 9877 --renderer vulkan`.
#[test]
#[ignore]
fn connect_to_a_running_viewer() {
    let sent = fake::scripted_run(500, 5, 10);
    let addr = std::env::var("SPT_VCC_VIEWER").unwrap_or("127.0.0.1:9877".into());
    let mut sink = RerunSink::connect(Some(&addr), &Record::default()).unwrap();
    for e in &sent.events {
        sink.event(e);
    }
    let stats = sink.finish().unwrap();
    assert_eq!(stats.errors, 0, "{:?}", stats.first_error);
}

/// `spt-vcc run` cut by SIGINT midway: the run cancels, the summary says so, and the
/// recording is closed and readable by the stock tools.
#[test]
fn sigint_during_a_real_run_leaves_recording_and_summary_readable() {
    if !rerun_tools() {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let rrd = tmp.path().join("cut.rrd");
    let mut child = spt_vcc()
        .args([
            "run",
            "presets/quick.toml",
            "--quiet",
            "--set",
            "record.every_steps=100",
            "--out",
        ])
        .arg(tmp.path().join("out"))
        .arg("--checkpoints")
        .arg(tmp.path().join("ck"))
        .arg("--rrd")
        .arg(&rrd)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Wait until the run is under way (the first phase has started), then interrupt it.
    let stderr = child.stderr.take().unwrap();
    let mut lines = BufReader::new(stderr).lines();
    let start = Instant::now();
    for line in lines.by_ref() {
        if line.unwrap().contains("radius expansion started") {
            break;
        }
        assert!(start.elapsed() < Duration::from_secs(60));
    }
    std::thread::sleep(Duration::from_secs(2));
    let pid = child.id().to_string();
    assert!(Command::new("kill")
        .args(["-INT", &pid])
        .status()
        .unwrap()
        .success());
    for _ in lines {}
    let status = child.wait().unwrap();
    assert!(status.success(), "{status:?}");
    let summary: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(tmp.path().join("out/summary.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(summary["run"]["cancelled"], serde_json::Value::Bool(true));
    let frames = summary["run"]["frames"].as_u64().unwrap();
    assert!(frames > 0);
    check(&rrd, serde_json::json!({ "particle_frames": frames }));
}

/// A `tiny` blow under `driving.model = "wave"`: the recording holds the axial force along
/// the rod and the hammer's gap at every frame, beside every path of a rigid-rod recording.
#[test]
fn wave_run_recording_holds_the_bars() {
    if !rerun_tools() {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let rrd = record_tiny(tmp.path(), &["driving.model=wave"]);
    let mut paths = entity_paths();
    paths.extend(spt_vcc::sinks::record::wave_entity_paths());
    check(&rrd, serde_json::json!({ "entity_paths": paths }));
}
