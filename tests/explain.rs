//! `run --explain`: lists the scene's parts from the preset alone, runs no physics and
//! writes nothing.
#![allow(clippy::unwrap_used)]

use spt_vcc::model::preset::Preset;
use spt_vcc::run::explain::{explain, Sinks};

mod common;
use common::{root, spt_vcc};

/// `tiny` without its rod, installation, hammer and blow sections.
fn specimen_only() -> String {
    let text = std::fs::read_to_string(root().join("presets/tiny.toml")).unwrap();
    let mut out = String::new();
    let mut keep = true;
    for line in text.lines() {
        if let Some(h) = line.trim().strip_prefix('[') {
            keep = !["rod]", "install]", "hammer]", "blow]"]
                .iter()
                .any(|s| h.starts_with(s));
        }
        if keep {
            out += line;
            out.push('\n');
        }
    }
    out.replace("name = \"tiny\"", "name = \"tiny-specimen\"")
}

#[test]
fn explain_writes_nothing_and_names_the_parts() {
    let tmp = tempfile::tempdir().unwrap();
    let spec = tmp.path().join("specimen-only.toml");
    std::fs::write(&spec, specimen_only()).unwrap();
    let mut outputs = Vec::new();
    for preset in [root().join("presets/tiny.toml"), spec] {
        let out = tmp.path().join("out");
        let ck = tmp.path().join("ck");
        let o = spt_vcc()
            .arg("run")
            .arg("--explain")
            .arg(&preset)
            .arg("--out")
            .arg(&out)
            .arg("--checkpoints")
            .arg(&ck)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        // A run would have created the output folder and saved a specimen checkpoint.
        assert!(!out.exists() && !ck.exists(), "--explain wrote files");
        let text = String::from_utf8(o.stdout).unwrap();
        let (runs, left) = text.split_once("left out:").unwrap();
        outputs.push((runs.to_string(), left.to_string()));
    }
    let (tiny_runs, tiny_left) = &outputs[0];
    let (spec_runs, spec_left) = &outputs[1];
    for part in [
        "+ rod",
        "+ installation",
        "+ blows",
        "+ energy ledger",
        "+ servo walls",
    ] {
        assert!(tiny_runs.contains(part), "tiny lacks {part}:\n{tiny_runs}");
    }
    for part in ["- rotation", "- recording", "- gravity on particles"] {
        assert!(
            tiny_left.contains(part),
            "tiny does not leave out {part}:\n{tiny_left}"
        );
    }
    assert!(spec_runs.contains("+ specimen preparation") && spec_runs.contains("+ servo walls"));
    for part in [
        "- rod",
        "- installation",
        "- blows",
        "- energy ledger",
        "- hammer",
    ] {
        assert!(
            spec_left.contains(part),
            "specimen-only keeps {part}:\n{spec_left}"
        );
    }
    assert!(!spec_runs.contains("+ rod"));
}

#[test]
fn explain_follows_the_sinks_and_the_preset() {
    let p = Preset::load(&root().join("presets/tiny.toml"), &[]).unwrap();
    let off = explain(&p, Sinks::default(), None);
    assert!(off.leaves_out("recording (particle frames)"));
    let on = explain(
        &p,
        Sinks {
            rrd: true,
            connect: false,
            vtk: false,
        },
        None,
    );
    assert!(on.runs("recording (particle frames)"));
    let g = Preset::load(
        &root().join("presets/tiny.toml"),
        &["gravity.on_particles=true".into(), "sand.friction=0".into()],
    )
    .unwrap();
    let e = explain(&g, Sinks::default(), None);
    assert!(e.runs("gravity on particles") && !e.leaves_out("gravity on particles"));
    assert!(e.leaves_out("particle shear history"));
    // Without a checkpoint folder the specimen is prepared.
    assert!(e.runs("specimen preparation"));
}

/// The stage table is the phases' own settings: a settling fraction set in the preset shows
/// in the settling row only, and a preset without seating has no seating row.
#[test]
fn explain_prints_the_stages_the_phases_apply() {
    use spt_vcc::model::phases::stage::{Stage, StageSettings};
    let tiny = root().join("presets/tiny.toml");
    let p = Preset::load(
        &tiny,
        &[
            "numerics.settle_dt_fraction=0.35".into(),
            "blow.seating=false".into(),
        ],
    )
    .unwrap();
    let e = explain(&p, Sinks::default(), None);
    let rows: Vec<_> = e.stages.iter().map(|s| s.stage).collect();
    assert_eq!(
        rows,
        [
            Stage::Preparation,
            Stage::Installation,
            Stage::Dynamic,
            Stage::Settling
        ]
    );
    assert_eq!(e.stages[3], StageSettings::of(&p, Stage::Settling).unwrap());
    assert_eq!(e.stages[3].dt_fraction, 0.35);
    assert_eq!(e.stages[2].dt_fraction, p.numerics.blow_fraction());
    let text = spt_vcc::run::explain::render(&p, &e);
    let settling = text
        .lines()
        .find(|l| l.trim_start().starts_with("blow, settling"))
        .unwrap();
    assert!(settling.contains(" 0.35 "), "{settling}");
    assert!(!text.lines().any(|l| l.trim_start().starts_with("seating ")));
}
