//! The blow protocol of model.md §4–5: seating, a dynamic and a settling stage, walls held
//! by a lid. These tests keep the mechanisms on record: with every wall stress-controlled
//! nothing carries the rod's weight and the specimen slides down with it; with the lid the
//! soil carries it and a weight-only blow comes to rest; seating's sink is not in Δρ.
#![allow(clippy::unwrap_used)]

use serde_json::Value;
use std::path::Path;

mod common;
use common::spt_vcc;

fn run(preset: &str, out: &Path, ckpt: &Path, set: &[&str]) -> Value {
    let mut c = spt_vcc();
    c.args(["run", preset, "--quiet", "--threads", "2", "--out"])
        .arg(out)
        .arg("--checkpoints")
        .arg(ckpt);
    for s in set {
        c.args(["--set", s]);
    }
    let o = c.output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap()
}

/// (t, rod velocity downwards) of every row of `blows.csv`.
fn velocities(out: &Path) -> Vec<(f64, f64)> {
    let csv = std::fs::read_to_string(out.join("blows.csv")).unwrap();
    csv.lines()
        .skip(1)
        .map(|l| {
            let v: Vec<f64> = l.split(',').map(|x| x.parse().unwrap()).collect();
            (v[1], v[4])
        })
        .collect()
}

/// Weight only (η_d = 0.01) on `quick`: with the lid the rod comes to rest (ends `rest`,
/// |v| < 0.1 mm/s, Δρ < 0.5 mm); with every wall servo-controlled the specimen carries
/// nothing and the rod is still sinking faster than 10 mm/s at 100 ms.
#[test]
fn weight_only_blow_rests_under_the_lid_and_slides_with_servo_walls() {
    let tmp = tempfile::tempdir().unwrap();
    let ck = tmp.path().join("ck");
    let weight = ["blow.eta_d=0.01", "blow.max_duration=0.15"];
    let lid = run("presets/quick.toml", &tmp.path().join("lid"), &ck, &weight);
    let b = &lid["blows"][0];
    assert_eq!(b["walls"], "lid");
    assert_eq!(b["end"], "rest", "{b}");
    assert!(b["end_velocity"].as_f64().unwrap().abs() < 1e-4, "{b}");
    assert!(b["penetration"].as_f64().unwrap().abs() < 5e-4, "{b}");
    let mut set = weight.to_vec();
    set.push("blow.walls=servo");
    let out = tmp.path().join("servo");
    let servo = run("presets/quick.toml", &out, &ck, &set);
    assert_eq!(servo["install"]["from_checkpoint"], Value::Bool(true));
    assert_eq!(servo["blows"][0]["end"], "max_duration");
    let v = velocities(&out);
    let at_100ms = v.iter().find(|(t, _)| *t >= 0.1).unwrap().1;
    assert!(at_100ms > 0.01, "rod speed at 100 ms: {at_100ms} m/s");
}

/// Seating on `tiny`: the rod sinks under its weight before the blow, and that sink is not
/// part of Δρ. A weight-only blow after seating barely moves the tip (|Δρ| < 20 % of the
/// sink), while without seating the same blow's Δρ takes the sink in (> 80 % of it). The
/// ledger's servo-wall line is there, and the blow ends at rest. Settling starts at the
/// deepest point here: from the rebound's top a weight-only blow freezes the rod near the far
/// side of its oscillation, which would mix the switch into a test of seating.
#[test]
fn seating_sink_is_reported_and_kept_out_of_the_set() {
    let tmp = tempfile::tempdir().unwrap();
    let ck = tmp.path().join("ck");
    let seated = run(
        "presets/tiny.toml",
        &tmp.path().join("a"),
        &ck,
        &["blow.eta_d=0.01", "blow.switch_at=deepest"],
    );
    let sink = seated["seating"]["sink"].as_f64().unwrap();
    assert!(sink > 0.0, "{}", seated["seating"]);
    assert_eq!(seated["seating"]["end"], "rest");
    let b = &seated["blows"][0];
    assert_eq!(b["seating_sink"].as_f64(), Some(sink));
    assert_eq!(b["end"], "rest");
    let pen = b["penetration"].as_f64().unwrap();
    assert!(
        pen.abs() < 0.2 * sink,
        "Δρ {pen} m after a seating sink of {sink} m"
    );
    let unseated = run(
        "presets/tiny.toml",
        &tmp.path().join("b"),
        &ck,
        &[
            "blow.eta_d=0.01",
            "blow.switch_at=deepest",
            "blow.seating=false",
        ],
    );
    assert!(unseated.get("seating").is_none_or(Value::is_null));
    let pen = unseated["blows"][0]["penetration"].as_f64().unwrap();
    assert!(
        pen > 0.8 * sink,
        "unseated Δρ {pen} m, seating sink {sink} m"
    );
    assert_eq!(unseated["blows"][0]["seating_sink"].as_f64(), Some(0.0));
}

/// The full blow on `tiny`: the dynamic stage runs through the rod's elastic rebound to its
/// top (after the deepest point, after t_max), the settling stage ends at rest, the set at
/// the switch lies above the deepest point; the seated state loaded from its checkpoint
/// gives the same blow to the bit as the one seated in the run. With `switch_at = deepest`
/// the switch is the deepest point itself.
#[test]
fn a_blow_switches_at_the_top_of_its_rebound_and_settles() {
    let tmp = tempfile::tempdir().unwrap();
    let ck = tmp.path().join("ck");
    let a = run("presets/tiny.toml", &tmp.path().join("a"), &ck, &[]);
    let b = &a["blows"][0];
    let t_top = b["t_switch"].as_f64().unwrap();
    assert!(t_top > b["t_max"].as_f64().unwrap());
    assert!(b["t_eq"].as_f64().unwrap() > t_top);
    assert_eq!(b["end"], "rest");
    let peak = b["penetration_peak"].as_f64().unwrap();
    assert!(b["penetration_switch"].as_f64().unwrap() < peak);
    assert!(b["penetration"].as_f64().unwrap() <= peak);
    let r_eff = b["r_eff"].as_f64().unwrap();
    let want = b["e_blow"].as_f64().unwrap() / b["penetration"].as_f64().unwrap();
    assert!((r_eff - want).abs() < 1e-9 * want);
    assert!(b["push_resistance"].as_f64().unwrap() > 0.0);
    assert!(b["ledger"]["confinement_work"].as_f64().is_some());
    // Rest came one rest duration (2 ms) after the part of the criterion that failed last,
    // give or take the step or two that starts and ends the watch.
    let unmet = &b["rest_last_unmet"];
    let last = ["rod", "unbalanced", "walls"]
        .map(|k| unmet[k].as_f64().unwrap())
        .into_iter()
        .fold(0.0, f64::max);
    assert!(last >= t_top, "{unmet}");
    let after = b["t_eq"].as_f64().unwrap() - last - 2e-3;
    assert!(after > 0.0 && after < 1e-4, "{after} s, {unmet}");
    let again = run("presets/tiny.toml", &tmp.path().join("b"), &ck, &[]);
    assert_eq!(again["seating"]["from_checkpoint"], Value::Bool(true));
    // The installation's figures travel with its checkpoint.
    for k in ["push_force_max", "push_force_final", "max_overlap"] {
        assert_eq!(a["install"][k], again["install"][k], "{k}");
    }
    assert_eq!(
        a["blows"][0]["penetration"],
        again["blows"][0]["penetration"]
    );
    let csv = |d: &str| std::fs::read_to_string(tmp.path().join(d).join("blows.csv")).unwrap();
    assert_eq!(csv("a"), csv("b"));

    // `switch_at = deepest` from the same seated state: the same dynamic stage up to the
    // deepest point, where it switches; with the default the rod rose (upward velocity
    // beyond the rest velocity) between that point and the switch.
    let d = run(
        "presets/tiny.toml",
        &tmp.path().join("deepest"),
        &ck,
        &["blow.switch_at=deepest"],
    );
    let db = &d["blows"][0];
    assert_eq!(db["penetration_peak"], b["penetration_peak"]);
    let t_deep = db["t_switch"].as_f64().unwrap();
    assert!(t_top > t_deep, "{t_top} after {t_deep}");
    assert!((db["penetration_switch"].as_f64().unwrap() - peak).abs() < 1e-6 * peak);
    assert_eq!(db["end"], "rest");
    let rising = velocities(&tmp.path().join("a"))
        .into_iter()
        .filter(|(t, _)| *t > t_deep && *t < t_top)
        .any(|(_, v)| v < -1e-4);
    assert!(
        rising,
        "the rod rose between the deepest point and the switch"
    );
}
