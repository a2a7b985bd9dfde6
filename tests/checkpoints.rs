//! Broken checkpoints: a file truncated by one byte, one with a single flipped payload bit
//! and one of another format version are each refused with the file named, never loaded,
//! and made again from the state before it (the checkpoints ahead of it are still used); the
//! run's numbers and the rebuilt file's bytes equal a clean run's.
#![allow(clippy::unwrap_used)]

use serde_json::Value;
use std::path::{Path, PathBuf};

mod common;
use common::spt_vcc;

/// `run tiny` into `out` with checkpoints in `ck`: the summary and stderr.
fn run_tiny(out: &Path, ck: &Path) -> (Value, String) {
    let o = spt_vcc()
        .args(["run", "tiny", "--quiet", "--threads", "1", "--out"])
        .arg(out)
        .arg("--checkpoints")
        .arg(ck)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(o.status.success(), "{err}");
    let s = serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap());
    (s.unwrap(), err)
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

/// The checkpoint of `kind` (`specimen`, `installed`, `seated`) in `ck`.
fn file_of(ck: &Path, kind: &str) -> PathBuf {
    let mut v: Vec<PathBuf> = std::fs::read_dir(ck)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| {
            let n = p.file_name().unwrap().to_string_lossy();
            n.starts_with(&format!("{kind}-")) && n.ends_with(".ckpt")
        })
        .collect();
    assert_eq!(v.len(), 1, "{kind} in {}", ck.display());
    v.pop().unwrap()
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let p = e.unwrap().path();
        std::fs::copy(&p, to.join(p.file_name().unwrap())).unwrap();
    }
}

/// Where the payload starts: after the magic line and the JSON header line.
fn payload_start(bytes: &[u8]) -> usize {
    let mut lines = 0;
    for (k, b) in bytes.iter().enumerate() {
        if *b == b'\n' {
            lines += 1;
            if lines == 2 {
                return k + 1;
            }
        }
    }
    panic!("no header");
}

#[test]
fn broken_checkpoints_are_refused_by_name_and_rebuilt_to_the_same_bytes() {
    let tmp = tempfile::tempdir().unwrap();
    let clean_ck = tmp.path().join("clean-ck");
    let (clean, _) = run_tiny(&tmp.path().join("clean"), &clean_ck);
    assert_eq!(std::fs::read_dir(&clean_ck).unwrap().count(), 3);
    // Every checkpoint fits the size the output check plans for.
    let particles = clean["particles"].as_f64().unwrap();
    for e in std::fs::read_dir(&clean_ck).unwrap() {
        let len = e.unwrap().metadata().unwrap().len() as f64;
        assert!(
            len <= 4096.0 + spt_vcc::model::estimate::CHECKPOINT_BYTES_PER_PARTICLE * particles,
            "{len} bytes for {particles} particles"
        );
    }

    type Break = fn(&mut Vec<u8>);
    let truncate: Break = |b| {
        b.pop();
    };
    // One bit in the middle of the payload.
    let flip: Break = |b| {
        let k = payload_start(b) + (b.len() - payload_start(b)) / 2;
        b[k] ^= 0x08;
    };
    let other_version: Break = |b| {
        let head = String::from_utf8_lossy(&b[..payload_start(b)]).into_owned();
        let v = format!("\"version\":{}", spt_vcc::run::checkpoint::VERSION);
        assert!(head.contains(&v), "{head}");
        let head = head.replace(
            &v,
            &format!("\"version\":{}", spt_vcc::run::checkpoint::VERSION + 1),
        );
        let rest = b[payload_start(b)..].to_vec();
        *b = head.into_bytes();
        b.extend(rest);
    };
    // (checkpoint kind, how it breaks, the refusal, its part of summary.json)
    let cases: [(&str, Break, &str, &str); 3] = [
        (
            "specimen",
            truncate,
            "corrupt payload (checksum mismatch)",
            "specimen",
        ),
        (
            "installed",
            flip,
            "corrupt payload (checksum mismatch)",
            "install",
        ),
        ("seated", other_version, "format version", "seating"),
    ];
    for (k, (kind, breaks, reason, broken)) in cases.into_iter().enumerate() {
        let ck = tmp.path().join(format!("ck-{k}"));
        copy_dir(&clean_ck, &ck);
        let file = file_of(&ck, kind);
        let mut bytes = std::fs::read(&file).unwrap();
        breaks(&mut bytes);
        std::fs::write(&file, &bytes).unwrap();

        let (s, err) = run_tiny(&tmp.path().join(format!("run-{k}")), &ck);
        let refused = format!("checkpoint {} refused: {reason}", file.display());
        assert!(err.contains(&refused), "{kind}: '{refused}' not in: {err}");
        assert!(
            err.contains(&format!("making the {kind} state anew")),
            "{err}"
        );
        // The broken state was made anew (from the state before it, which came from its
        // checkpoint); every other state came from its own.
        for part in ["specimen", "install", "seating"] {
            assert_eq!(
                s[part]["from_checkpoint"],
                Value::Bool(part != broken),
                "{kind}: {part}"
            );
        }
        assert_eq!(blows(&s), blows(&clean), "{kind}: the numbers changed");
        // The rebuilt state is the clean one: the same bytes where the checkpoint's info
        // carries no clock (the seated state's holds its wall seconds), and every state of
        // the repaired folder is loaded by the next run, with the clean numbers.
        if kind != "seated" {
            assert_eq!(
                std::fs::read(&file).unwrap(),
                std::fs::read(clean_ck.join(file.file_name().unwrap())).unwrap(),
                "{kind}: the rebuilt checkpoint differs from the clean one"
            );
        }
        let (s, err) = run_tiny(&tmp.path().join(format!("again-{k}")), &ck);
        assert!(!err.contains("refused"), "{err}");
        for part in ["specimen", "install", "seating"] {
            assert_eq!(
                s[part]["from_checkpoint"],
                Value::Bool(true),
                "{kind}: {part}"
            );
        }
        assert_eq!(blows(&s), blows(&clean), "{kind}: the numbers changed");
    }
}
