//! The quiet stage made cheaper: `numerics.settle_dt_fraction` (a longer step in each blow's
//! settling stage), `numerics.settle_rod_inertia` (a lighter rod there, its weight kept) and
//! `numerics.settle_inertia_diameter` (the light grains made heavy there, their weight kept).
//! The dynamic stage is untouched, so everything up to the switch is the same bits; the
//! settling stage takes fewer steps.
#![allow(clippy::unwrap_used)]

mod common;
use common::spt_vcc;

fn run(ck: &std::path::Path, out: &std::path::Path, set: &[&str]) -> serde_json::Value {
    run_on(1, ck, out, set)
}

fn run_on(
    threads: u32,
    ck: &std::path::Path,
    out: &std::path::Path,
    set: &[&str],
) -> serde_json::Value {
    let mut c = spt_vcc();
    c.args([
        "run",
        "tiny",
        "--quiet",
        "--threads",
        &threads.to_string(),
        "--out",
    ])
    .arg(out)
    .arg("--checkpoints")
    .arg(ck);
    for s in set {
        c.args(["--set", s]);
    }
    let o = c.output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap()
}

/// Blow `b`'s dynamic stage, up to the switch and the hammer's work, is `a`'s to the bit.
fn assert_same_dynamic_stage(a: &serde_json::Value, b: &serde_json::Value) {
    for k in [
        "t_switch",
        "penetration_switch",
        "e_blow_switch",
        "penetration_peak",
        "w_h",
    ] {
        assert_eq!(a[k], b[k], "{k}");
    }
}

/// Blow `b`'s ledger residual, over its E_blow, is within twice `a`'s (or 10⁻⁴).
fn assert_ledger_closes_as_well(a: &serde_json::Value, b: &serde_json::Value) {
    let f = |x: &serde_json::Value, k: &str| x[k].as_f64().unwrap();
    let residual = |x: &serde_json::Value| (f(&x["ledger"], "residual") / f(x, "e_blow")).abs();
    assert!(
        residual(b) < 2.0 * residual(a).max(1e-4),
        "residual/E_blow {:e} against {:e}",
        residual(b),
        residual(a)
    );
}

#[test]
fn a_longer_settling_step_leaves_the_dynamic_stage_alone_and_settles_in_fewer_steps() {
    let tmp = tempfile::tempdir().unwrap();
    let ck = tmp.path().join("ck");
    let base = run(&ck, &tmp.path().join("a"), &[]);
    let fast = run(
        &ck,
        &tmp.path().join("b"),
        &["numerics.settle_dt_fraction=0.4"],
    );
    let (a, b) = (&base["blows"][0], &fast["blows"][0]);
    // The same states: the field is no part of the specimen, installation or seating.
    assert_eq!(
        fast["seating"]["from_checkpoint"],
        serde_json::Value::Bool(true)
    );
    for k in [
        "t_switch",
        "penetration_switch",
        "e_blow_switch",
        "penetration_peak",
    ] {
        assert_eq!(a[k], b[k], "{k}");
    }
    let settle = |x: &serde_json::Value| x["settling_steps"].as_u64().unwrap();
    let dynamic = |x: &serde_json::Value| x["steps"].as_u64().unwrap() - settle(x);
    assert_eq!(dynamic(a), dynamic(b));
    assert!(
        settle(b) < settle(a),
        "settling: {} steps at the blow's f, {} at 0.4",
        settle(a),
        settle(b)
    );
    assert_eq!(b["end"], serde_json::Value::String("rest".into()));
}

#[test]
fn a_lighter_rod_in_settling_keeps_the_dynamic_stage_and_the_ledger_and_settles_sooner() {
    let tmp = tempfile::tempdir().unwrap();
    let ck = tmp.path().join("ck");
    let base = run(&ck, &tmp.path().join("a"), &[]);
    let light = run(
        &ck,
        &tmp.path().join("b"),
        &["numerics.settle_rod_inertia=0.1"],
    );
    let (a, b) = (&base["blows"][0], &light["blows"][0]);
    assert_same_dynamic_stage(a, b);
    let f = |x: &serde_json::Value, k: &str| x[k].as_f64().unwrap();
    // The stage starts with the rod at rest, so the lighter rod changes no kinetic energy:
    // model.md §5 allows a quasi-static stage 0.5 % of E_blow.
    let moved = (f(b, "e_blow") / f(a, "e_blow") - 1.0).abs();
    assert!(moved < 5e-3, "E_blow moved by {moved:e}");
    // The rod's kinetic energy is booked with its inertial mass, so the ledger still closes
    // as well as the unscaled blow's does.
    assert_ledger_closes_as_well(a, b);
    let settle = |x: &serde_json::Value| x["settling_steps"].as_u64().unwrap();
    assert!(
        settle(b) < settle(a),
        "settling: {} steps with m_r, {} with 0.1·m_r",
        settle(a),
        settle(b)
    );
    assert_eq!(b["end"], serde_json::Value::String("rest".into()));
}

#[test]
fn heavier_light_grains_in_settling_keep_the_dynamic_stage_and_the_ledger_and_take_a_longer_step() {
    let tmp = tempfile::tempdir().unwrap();
    let ck = tmp.path().join("ck");
    let base = run(&ck, &tmp.path().join("a"), &[]);
    // tiny's D50 against its smallest grain, 15.2 mm: Δt 1.75× longer in settling.
    let heavy = run(
        &ck,
        &tmp.path().join("b"),
        &["numerics.settle_inertia_diameter=0.0266"],
    );
    let (a, b) = (&base["blows"][0], &heavy["blows"][0]);
    assert_same_dynamic_stage(a, b);
    let f = |x: &serde_json::Value, k: &str| x[k].as_f64().unwrap();
    // The grains still move at the switch, so the heavier ones carry more kinetic energy:
    // the ledger books the change, and closes as well as the unscaled blow's does.
    let change = f(&b["ledger"], "inertia_change");
    assert!(change > 0.0, "inertia change {change} J");
    assert!(a["ledger"].get("inertia_change").is_none());
    assert_ledger_closes_as_well(a, b);
    // Settling is quasi-static: E_blow within model.md §5's 0.5 %.
    let moved = (f(b, "e_blow") / f(a, "e_blow") - 1.0).abs();
    assert!(moved < 5e-3, "E_blow moved by {moved:e}");
    // Rest at about the same sim time in steps 1.75× longer: well under 3/4 of the steps.
    let settle = |x: &serde_json::Value| x["settling_steps"].as_u64().unwrap() as f64;
    assert!(
        settle(b) < 0.75 * settle(a),
        "settling: {} steps with the grains' masses, {} with the floor",
        settle(a),
        settle(b)
    );
    assert_eq!(b["end"], serde_json::Value::String("rest".into()));
    // The floor is per grain, not per thread: two threads give the same bits.
    let two = run_on(
        2,
        &ck,
        &tmp.path().join("c"),
        &["numerics.settle_inertia_diameter=0.0266"],
    );
    for k in ["penetration", "e_blow", "settling_steps", "ledger"] {
        assert_eq!(two["blows"][0][k], b[k], "{k}");
    }
    // `--explain` names the field, as it does every quiet-stage candidate.
    let o = spt_vcc()
        .args(["run", "tiny", "--explain", "--set"])
        .arg("numerics.settle_inertia_diameter=0.0266")
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        text.contains("numerics.settle_inertia_diameter = 0.0266"),
        "{text}"
    );
}

#[test]
fn a_looser_rest_after_an_unread_blow_leaves_the_read_blows_criterion_whole() {
    let tmp = tempfile::tempdir().unwrap();
    let ck = tmp.path().join("ck");
    let three = ["blow.count=3", "blow.switch_at=rebound"];
    let base = run(&ck, &tmp.path().join("a"), &three);
    let mut set = three.to_vec();
    set.push("blow.unread_rest_factor=10");
    let loose = run(&ck, &tmp.path().join("b"), &set);
    let (a, b) = (&base["blows"], &loose["blows"]);
    // Blow 1 is read (counted_from = 2 reads the set after it): the same bits, wall clock
    // aside.
    let timeless = |x: &serde_json::Value| {
        let mut x = x.clone();
        x.as_object_mut()
            .unwrap()
            .retain(|k, _| !k.contains("wall_seconds"));
        x
    };
    assert_eq!(timeless(&a[0]), timeless(&b[0]));
    // Blow 2 is read by no count: it stops at the looser criterion, sooner, and says so.
    let settle = |x: &serde_json::Value| x["settling_steps"].as_u64().unwrap();
    assert_eq!(b[1]["loose_rest"], serde_json::json!(10.0));
    assert!(a[1].get("loose_rest").is_none());
    assert!(
        settle(&b[1]) < settle(&a[1]),
        "blow 2's settling: {} steps at the full criterion, {} at 10×",
        settle(&a[1]),
        settle(&b[1])
    );
    // The last blow is read: the full criterion, at rest.
    assert!(b[2].get("loose_rest").is_none());
    assert_eq!(b[2]["end"], serde_json::Value::String("rest".into()));
    assert_eq!(loose["sequence"]["complete"], serde_json::Value::Bool(true));
}
