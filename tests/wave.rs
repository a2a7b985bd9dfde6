//! `driving.model = "wave"` end to end (model.md §6b): the hammer and the rod as elastic bars
//! with the DEM sampler on the rod's bottom end. On `tiny`: the same bits on 1 and 2
//! threads, the ledger closed with the bars in it, the hammer's work measured at the rod's
//! top, and a hammer wave speed that disagrees with the steel's refused before any work.
#![allow(clippy::unwrap_used)]

use serde_json::Value;
use std::path::Path;

mod common;
use common::{root, spt_vcc};

fn run_tiny(out: &Path, ckpt: &Path, threads: usize, set: &[&str]) -> Value {
    let mut c = spt_vcc();
    c.args(["run", "presets/tiny.toml", "--quiet", "--threads"])
        .arg(threads.to_string())
        .arg("--out")
        .arg(out)
        .arg("--checkpoints")
        .arg(ckpt)
        .current_dir(root());
    for s in set {
        c.args(["--set", s]);
    }
    let o = c.output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap()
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

fn num(b: &Value, k: &str) -> f64 {
    b[k].as_f64().unwrap_or_else(|| panic!("{k} in {b}"))
}

#[test]
fn tiny_under_wave_agrees_on_threads_and_closes_its_ledger() {
    let tmp = tempfile::tempdir().unwrap();
    let wave = ["driving.model=wave"];
    let mut one = run_tiny(&tmp.path().join("t1"), &tmp.path().join("c1"), 1, &wave);
    let mut two = run_tiny(&tmp.path().join("t2"), &tmp.path().join("c2"), 2, &wave);
    let b = one["blows"][0].clone();
    assert_eq!(b["driving"], "wave", "{b}");
    let e_blow = num(&b, "e_blow");
    assert!(e_blow > 0.0 && num(&b, "penetration").is_finite(), "{b}");
    // The work at the rod's top is W_H, and E_blow = W_H + U_R.
    assert_eq!(num(&b, "e_top"), num(&b, "w_h"));
    assert!((num(&b, "w_h") + num(&b, "u_r") - e_blow).abs() <= 1e-9 * e_blow);
    // The hammer bar cannot give more than its impact energy plus its weight's work.
    let wv = &b["wave"];
    let bound = num(wv, "hammer_energy") + num(wv, "hammer_gravity_work");
    assert!(num(&b, "w_h") <= bound * (1.0 + 1e-9), "{b}");
    // The bars' own balance closes to round-off; the whole ledger within 0.5 % of E_blow.
    assert!(num(wv, "hammer_residual").abs() < 1e-6 * bound, "{wv}");
    let resid = num(&b["ledger"], "residual");
    assert!(
        resid.abs() < 5e-3 * e_blow,
        "residual {resid} J of {e_blow} J"
    );
    // At least the first impact, and the blow ended at rest with the hammer on the anvil.
    assert!(!wv["impacts"].as_array().unwrap().is_empty());
    if b["end"] == "rest" {
        assert_eq!(wv["hammer_on_anvil"], Value::Bool(true), "{wv}");
    }
    // The energy into the soil is at most what the hammer and the rod's weight brought.
    assert!(num(&b, "e_soil") <= e_blow + bound, "{b}");
    strip_timings(&mut one);
    strip_timings(&mut two);
    assert_eq!(one, two, "1 and 2 threads disagree");
    let csv = |d: &str| std::fs::read_to_string(tmp.path().join(d).join("blows.csv")).unwrap();
    assert_eq!(csv("t1"), csv("t2"));
}

/// `blow.switch_wave_energy` holds the switch until the rod bar's waves are below that share
/// of the hammer's work: the first blow (the same seated state) switches later than without
/// it, with the rod's energy at its switch under the bound where it was above it before (tiny's
/// 10 m rod still carries 1.5 % of W_H at its default switch, and not 0.5 % within 0.3 s); the
/// rigid rod, which has no waves, refuses the field by name.
#[test]
fn the_switch_can_wait_for_the_rod_waves() {
    let tmp = tempfile::tempdir().unwrap();
    let ck = tmp.path().join("c");
    let one = ["driving.model=wave", "blow.count=1"];
    let base = run_tiny(&tmp.path().join("a"), &ck, 1, &one);
    let held = run_tiny(
        &tmp.path().join("b"),
        &ck,
        1,
        &[one[0], one[1], "blow.switch_wave_energy=0.012"],
    );
    let (a, b) = (&base["blows"][0], &held["blows"][0]);
    let bound = |r: &Value| 0.012 * num(r, "w_h");
    let at_switch = |r: &Value| num(&r["wave"], "rod_energy_switch");
    assert!(
        at_switch(a) > bound(a),
        "the default switch already waited: {a}"
    );
    assert!(at_switch(b) <= bound(b), "{b}");
    assert!(num(b, "t_switch") > num(a, "t_switch"), "{a}\n{b}");
    let o = spt_vcc()
        .args(["run", "presets/tiny.toml", "--explain"])
        .args(["--set", "blow.switch_wave_energy=0.01"])
        .current_dir(root())
        .output()
        .unwrap();
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("blow.switch_wave_energy") && err.contains("wave"),
        "{err}"
    );
}

#[test]
fn a_hammer_wave_speed_off_the_steels_is_refused_under_wave() {
    let o = spt_vcc()
        .args(["run", "presets/tiny.toml", "--quiet"])
        .args([
            "--set",
            "driving.model=wave",
            "--set",
            "hammer.wave_speed=5100",
        ])
        .arg("--out")
        .arg(tempfile::tempdir().unwrap().path())
        .current_dir(root())
        .output()
        .unwrap();
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("hammer.wave_speed"), "{err}");
    // The paper's model takes the table's c as given.
    let p = spt_vcc()
        .args(["run", "presets/tiny.toml", "--explain"])
        .args(["--set", "hammer.wave_speed=5100"])
        .current_dir(root())
        .output()
        .unwrap();
    assert!(p.status.success(), "{}", String::from_utf8_lossy(&p.stderr));
}

#[test]
fn explain_names_the_driving_model() {
    let text = |set: &[&str]| {
        let mut c = spt_vcc();
        c.args(["run", "presets/tiny.toml", "--explain"])
            .current_dir(root());
        for s in set {
            c.args(["--set", s]);
        }
        let o = c.output().unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        String::from_utf8_lossy(&o.stdout).into_owned()
    };
    assert!(text(&[]).contains("\"fairhurst\" (driving.model)"));
    let w = text(&["driving.model=wave"]);
    assert!(w.contains("\"wave\" (driving.model)"), "{w}");
    assert!(w.contains("62.47 kg"), "{w}");
}
