//! `study --plan`: every phase printed, its step estimate against the steps the study then
//! counts, the checkpoint folder's states shown as reused, and the history of a finished
//! study taken up by the next plan.
#![allow(clippy::unwrap_used)]

use std::path::Path;

mod common;
use common::spt_vcc;

fn spt(args: &[&str], ck: &Path) -> String {
    let o = spt_vcc()
        .args(args)
        .arg("--checkpoints")
        .arg(ck)
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8(o.stdout).unwrap()
}

/// The plan's row of `phase`: (runs, reused, steps, the rest of the line).
fn row(plan: &str, phase: &str) -> Option<(usize, usize, f64, String)> {
    let line = plan.lines().find(|l| l.trim_start().starts_with(phase))?;
    let rest = line.trim_start()[phase.len()..].to_string();
    let mut w = rest.split_whitespace();
    let runs = w.next()?.parse().ok()?;
    let reused = w.next()?.parse().ok()?;
    let steps = w.next()?.parse().ok()?;
    Some((runs, reused, steps, rest))
}

/// The plan's total steps.
fn total(plan: &str) -> f64 {
    let line = plan
        .lines()
        .find(|l| l.trim_start().starts_with("total "))
        .unwrap();
    line.split_whitespace().nth(1).unwrap().parse().unwrap()
}

/// The total steps of a collected study's `timing.csv`.
fn counted_steps(out: &Path) -> f64 {
    let csv = std::fs::read_to_string(out.join("timing.csv")).unwrap();
    let total = csv.lines().find(|l| l.starts_with("total,")).unwrap();
    total.split(',').nth(4).unwrap().parse().unwrap()
}

#[test]
fn the_plan_names_every_phase_and_its_steps_hold_within_a_quarter() {
    let tmp = tempfile::tempdir().unwrap();
    let ck = tmp.path().join("ck");
    let out = tmp.path().join("study");
    let out_s = out.to_str().unwrap();
    let study = [
        "study",
        "tiny",
        "--seeds",
        "1",
        "--threads",
        "1",
        "--out",
        out_s,
    ];
    let with_plan = [&study[..], &["--plan"]].concat();
    let plan = spt(&with_plan, &ck);
    for phase in [
        "preparation",
        "installation",
        "seating",
        "dynamic, blow 1",
        "settling, blow 1",
    ] {
        let (runs, reused, steps, rest) =
            row(&plan, phase).unwrap_or_else(|| panic!("no {phase} row in\n{plan}"));
        assert_eq!((runs, reused), (1, 0), "{phase}: {plan}");
        assert!(
            steps > 0.0 && rest.contains("steps: default"),
            "{phase}: {plan}"
        );
    }
    assert!(!out.exists(), "--plan ran something");
    let planned = total(&plan);

    spt(&study, &ck);
    let counted = counted_steps(&out);
    assert!(
        (planned / counted - 1.0).abs() <= 0.25,
        "planned {planned} steps, the study counted {counted}"
    );
    let history = std::fs::read_to_string(ck.join("timing-history.jsonl")).unwrap();
    assert_eq!(history.lines().count(), 5, "{history}");

    // The folder now holds seed 1's states and the history of their phases. A plan of the
    // same case reuses the states and, from its own history, plans the steps its blow took;
    // with a second blow the later blows' rows appear, on the defaults.
    let again = spt(&[&with_plan[..], &["--set", "blow.count=2"]].concat(), &ck);
    for phase in ["installation", "seating"] {
        let (runs, reused, _, _) = row(&again, phase).unwrap();
        assert_eq!((runs, reused), (0, 1), "{phase}: {again}");
    }
    let (_, _, _, rest) = row(&again, "dynamic, blow 1").unwrap();
    assert!(
        rest.contains("steps: history (1 run with this rod and blow)"),
        "{again}"
    );
    let (runs, _, _, rest) = row(&again, "settling, later blows").unwrap();
    assert!(runs == 1 && rest.contains("steps: default"), "{again}");
    let first: f64 = ["dynamic, blow 1", "settling, blow 1"]
        .iter()
        .map(|p| row(&again, p).unwrap().2)
        .sum();
    let csv = std::fs::read_to_string(out.join("timing.csv")).unwrap();
    let took: f64 = csv
        .lines()
        .filter(|l| l.starts_with("dynamic,") || l.starts_with("settling,"))
        .map(|l| l.split(',').nth(4).unwrap().parse::<f64>().unwrap())
        .sum();
    assert!((first - took).abs() <= 2.0, "planned {first}, took {took}");

    // Another seed makes its own states; its durations come from seed 1's history.
    let seed2 = spt(
        &["study", "tiny", "--seeds", "2", "--threads", "1", "--plan"],
        &ck,
    );
    let (runs, reused, _, rest) = row(&seed2, "preparation").unwrap();
    assert_eq!((runs, reused), (1, 0), "{seed2}");
    assert!(
        rest.contains("steps: history (1 run with this rod and blow)"),
        "{seed2}"
    );

    // Resumed with another seed on a machine without that history, the study's own finished
    // case plans the rest.
    let fresh = tmp.path().join("fresh");
    let resumed = spt(
        &[
            "study",
            "tiny",
            "--seeds",
            "1,2",
            "--threads",
            "1",
            "--out",
            out_s,
            "--resume",
            "--plan",
        ],
        &fresh,
    );
    for phase in ["preparation", "dynamic, blow 1", "settling, blow 1"] {
        let (runs, _, _, rest) = row(&resumed, phase).unwrap();
        assert!(
            runs == 1 && rest.contains("steps: history (1 run with this rod and blow)"),
            "{phase}: {resumed}"
        );
    }
}
