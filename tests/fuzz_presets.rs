//! Presets made by a machine: proptest generates preset texts (the shipped presets with lines
//! dropped, values replaced and garbage added) and `--set` overrides (every known field, unknown
//! and malformed names, values of every TOML type and absurd sizes), and each must load as a
//! valid preset whose size can be estimated, or be refused naming a field and a reason (or,
//! for broken TOML, the line). Nothing may panic. Only validation runs, no physics: the whole
//! test takes seconds. Its counts print with `-- --nocapture`.
#![allow(clippy::unwrap_used)]

use proptest::prelude::*;
use proptest::test_runner::{
    Config, FileFailurePersistence, RngAlgorithm, TestCaseError, TestRng, TestRunner,
};
use spt_vcc::model::estimate;
use spt_vcc::model::preset::{Preset, PresetError};
use std::collections::BTreeMap;
use std::sync::Mutex;

mod common;
use common::root;

/// Cases generated.
const CASES: u32 = 12_000;

/// The shipped presets' texts.
fn shipped() -> Vec<String> {
    let mut v = Vec::new();
    for dir in ["presets", "presets/extreme"] {
        let mut files: Vec<_> = std::fs::read_dir(root().join(dir))
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| p.extension().is_some_and(|x| x == "toml"))
            .collect();
        files.sort();
        v.extend(files.iter().map(|p| std::fs::read_to_string(p).unwrap()));
    }
    v
}

/// Every dotted field of a preset with every section and optional field present.
fn known_fields() -> Vec<String> {
    let set: Vec<String> = [
        "numerics.blow_dt_fraction=0.2",
        "numerics.install_dt_fraction=0.2",
        "install.max_force=1e5",
        "install.overlap_cap=0.2",
        "install.servo_response=1e-5",
        "blow.servo_response=1e-5",
        "damping.settle=0.7",
        "damping.seat=0.7",
        "sweep.confinement=[100e3]",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let text = std::fs::read_to_string(root().join("presets/tiny.toml")).unwrap() + "[sweep]\n";
    let p = Preset::from_toml_str(&text, "tiny", &set).unwrap();
    let table: toml::Table = toml::from_str(&toml::to_string(&p).unwrap()).unwrap();
    fn walk(prefix: &str, t: &toml::Table, out: &mut Vec<String>) {
        for (k, v) in t {
            let name = if prefix.is_empty() {
                k.clone()
            } else {
                format!("{prefix}.{k}")
            };
            match v {
                toml::Value::Table(sub) => {
                    out.push(name.clone());
                    walk(&name, sub, out);
                }
                _ => out.push(name),
            }
        }
    }
    let mut out = Vec::new();
    walk("", &table, &mut out);
    out
}

/// A value as typed after `key=`.
fn value() -> impl Strategy<Value = String> {
    let number = prop_oneof![
        any::<f64>().prop_map(|x| format!("{x:e}")),
        (-1e3f64..1e3).prop_map(|x| format!("{x}")),
        (0.0f64..1.0).prop_map(|x| format!("{x}")),
        (-30i32..30, 1u32..10).prop_map(|(e, m)| format!("{m}e{e}")),
        any::<i64>().prop_map(|x| x.to_string()),
        Just("18446744073709551616".to_string()),
        prop::sample::select(vec![
            "0", "-0", "1", "-1", "nan", "inf", "-inf", "1e308", "1e-308", "5e-324", "1e999",
        ])
        .prop_map(str::to_string),
    ];
    prop_oneof![
        4 => number.clone(),
        1 => any::<bool>().prop_map(|b| b.to_string()),
        1 => "[a-z_]{0,8}".prop_map(|s| s),
        1 => "\"[ -~]{0,12}\"".prop_map(|s| s),
        1 => prop::collection::vec(number.clone(), 0..4).prop_map(|v| format!("[{}]", v.join(", "))),
        1 => prop::collection::vec((number.clone(), number), 0..4).prop_map(|v| {
            let rows: Vec<String> = v.iter().map(|(a, b)| format!("[{a}, {b}]")).collect();
            format!("[{}]", rows.join(", "))
        }),
        1 => Just("{ a = 1 }".to_string()),
        1 => "[ -~]{0,16}".prop_map(|s| s),
    ]
}

/// A `--set` item: a known field (mostly), an unknown or malformed name, or no `=` at all.
fn override_item(fields: Vec<String>) -> impl Strategy<Value = String> {
    let key = prop_oneof![
        8 => prop::sample::select(fields),
        1 => "[a-z]{1,8}(\\.[a-z_]{1,10}){0,2}".prop_map(|s| s),
        1 => prop::sample::select(vec!["", ".", "a..b", "rod.", ".rod", "rod.length.x", "name.x", "sand.grading.0"])
            .prop_map(str::to_string),
    ];
    prop_oneof![
        12 => (key, value()).prop_map(|(k, v)| format!("{k}={v}")),
        1 => "[ -~]{0,12}".prop_map(|s| s),
    ]
}

/// A preset text: a shipped one, with lines dropped, values replaced and lines added.
fn text(presets: Vec<String>) -> impl Strategy<Value = String> {
    let n = presets.len();
    (
        0..n,
        prop::collection::vec((any::<prop::sample::Index>(), 0u8..4, value()), 0..4),
    )
        .prop_map(move |(k, edits)| {
            let mut lines: Vec<String> = presets[k].lines().map(str::to_string).collect();
            for (at, what, v) in edits {
                if lines.is_empty() {
                    break;
                }
                let i = at.index(lines.len());
                match what {
                    0 => {
                        lines.remove(i);
                    }
                    1 => {
                        if let Some((key, _)) = lines[i].split_once('=') {
                            lines[i] = format!("{key}= {v}");
                        }
                    }
                    2 => lines.insert(i, format!("extra_{i} = {v}")),
                    _ => lines.insert(i, v),
                }
            }
            lines.join("\n")
        })
}

/// Whether `field` is a field of the preset schema, a key written in the text, or `--set`
/// (a malformed override, whose message quotes it).
fn names_a_field(field: &str, sections: &[String], text: &str, set: &[String]) -> bool {
    let head = field.split(['.', '[']).next().unwrap_or("");
    let last = field.rsplit('.').next().unwrap_or("");
    field == "--set"
        || sections.iter().any(|s| s == head)
        || set.iter().any(|s| {
            s.split_once('=').is_some_and(|(k, _)| {
                let k = k.trim();
                k == field || k.starts_with(&format!("{field}."))
            })
        })
        || text.lines().any(|l| {
            let l = l.trim_start();
            l.strip_prefix(last)
                .is_some_and(|r| r.trim_start().starts_with('='))
                || (l.starts_with('[') && l.contains(last))
        })
}

/// What a case came to.
#[derive(Default)]
struct Tally {
    valid: u64,
    syntax: u64,
    /// Refusals by the first named field's section (`sand`, `rod.length`'s `rod`, ...).
    by_field: BTreeMap<String, u64>,
}

#[test]
fn every_generated_preset_is_valid_or_refused_by_field() {
    let fields = known_fields();
    assert!(fields.len() > 80, "{fields:?}");
    let sections: Vec<String> = fields
        .iter()
        .map(|f| f.split('.').next().unwrap().to_string())
        .collect();
    let tally = Mutex::new(Tally::default());
    let strategy = (
        text(shipped()),
        prop::collection::vec(override_item(fields.clone()), 0..5),
    );
    let config = Config {
        cases: CASES,
        failure_persistence: Some(Box::new(FileFailurePersistence::WithSource(
            "proptest-regressions",
        ))),
        source_file: Some(file!()),
        ..Config::default()
    };
    // The same presets on every run, so a CI failure reproduces; SPT_VCC_FUZZ_RANDOM=1 draws
    // new ones (what it finds goes to the regressions file, which every run replays).
    let mut runner = if std::env::var_os("SPT_VCC_FUZZ_RANDOM").is_some() {
        TestRunner::new(config)
    } else {
        TestRunner::new_with_rng(config, TestRng::deterministic_rng(RngAlgorithm::ChaCha))
    };
    runner
        .run(&strategy, |(text, set)| {
            let r = Preset::from_toml_str(&text, "generated", &set);
            let mut t = tally.lock().unwrap();
            match r {
                Ok(p) => {
                    prop_assert!(p.validate().is_empty());
                    let e = estimate::estimate(&p);
                    prop_assert!(e.particles.is_finite() && e.particles > 0.0, "{e:?}");
                    prop_assert!(e.memory_bytes.is_finite() && e.steps.total_max().is_finite());
                    t.valid += 1;
                }
                Err(PresetError::Syntax { message, .. }) => {
                    prop_assert!(!message.is_empty());
                    t.syntax += 1;
                }
                Err(PresetError::Invalid { errors, .. }) => {
                    prop_assert!(!errors.is_empty());
                    for e in &errors {
                        prop_assert!(!e.field.is_empty() && !e.message.is_empty(), "{e:?}");
                        // The field is one the preset has, or the name given (an unknown
                        // field or a malformed --set).
                        prop_assert!(
                            names_a_field(&e.field, &sections, &text, &set),
                            "{e:?} names no field"
                        );
                    }
                    let head = errors[0]
                        .field
                        .split(['.', '['])
                        .next()
                        .unwrap()
                        .to_string();
                    let head = if sections.contains(&head) {
                        head
                    } else {
                        "(unknown field or malformed --set)".to_string()
                    };
                    *t.by_field.entry(head).or_default() += 1;
                }
                Err(PresetError::Io { .. }) => {
                    return Err(TestCaseError::fail("no file is read"));
                }
            }
            Ok(())
        })
        .unwrap();
    let t = tally.into_inner().unwrap();
    let refused: u64 = t.by_field.values().sum();
    eprintln!(
        "{} generated presets: {} valid, {} TOML syntax errors, {refused} refused by field, 0 panics",
        t.valid + t.syntax + refused,
        t.valid,
        t.syntax
    );
    for (field, n) in &t.by_field {
        eprintln!("  {field:<40} {n}");
    }
    // The persisted regressions run before the generated cases.
    assert!(t.valid + t.syntax + refused >= u64::from(CASES));
    // The generator reaches both sides: enough valid presets, and refusals in most sections.
    assert!(t.valid > u64::from(CASES) / 20, "{} valid", t.valid);
    assert!(t.by_field.len() >= 8, "{:?}", t.by_field);
}
