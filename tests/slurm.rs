//! `study --slurm` without a cluster (the real one: tests/slurm_e2e.sh). No sbatch on PATH:
//! a clear error before anything is written, while `--dry-run` writes the three scripts, and
//! those run as they are (a seed's preparation and two cases through them, then a collect
//! that names the two cases missing). A stand-in sbatch then records the submissions:
//! `--resume` submits only the missing seed and cases, each stage after the one before, and
//! refuses while an earlier job is queued or when a case file is from another preset; with
//! every case done it submits the collect alone.
#![allow(clippy::unwrap_used)]

use std::path::Path;
use std::process::{Command, Output};

mod common;
use common::spt_vcc;

const STUDY: [&str; 6] = [
    "study",
    "presets/tiny.toml",
    "--seeds",
    "1,2",
    "--set",
    "sweep.eta_d=[0.8, 1.0]",
];

fn spt(args: &[&str], path: &str, envs: &[(&str, &str)]) -> Output {
    spt_vcc()
        .args(STUDY)
        .args(args)
        .env("PATH", path)
        .envs(envs.iter().copied())
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap()
}

fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// `bash SCRIPT` as a Slurm task would run it.
fn task(script: &Path, k: Option<usize>) -> Output {
    let mut c = Command::new("bash");
    c.arg(script).env("SLURM_CPUS_PER_TASK", "1");
    if let Some(k) = k {
        c.env("SLURM_ARRAY_TASK_ID", k.to_string());
    }
    c.output().unwrap()
}

#[test]
fn slurm_scripts_run_as_they_are_and_resume_submits_what_is_missing() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("study");
    let out_s = out.to_str().unwrap();
    let empty = tmp.path().join("no-slurm");
    std::fs::create_dir(&empty).unwrap();
    let no_slurm = empty.to_str().unwrap();

    // No sbatch: refused before any work, nothing written.
    let o = spt(&["--slurm", "--out", out_s], no_slurm, &[]);
    assert!(!o.status.success());
    assert!(text(&o).contains("sbatch is not on PATH"), "{}", text(&o));
    assert!(!out.exists());
    // Bad options name themselves.
    let o = spt(
        &["--slurm", "--dry-run", "--time", "1h", "--out", out_s],
        no_slurm,
        &[],
    );
    assert!(!o.status.success() && text(&o).contains("--time \"1h\""));
    assert!(!out.exists());
    let o = spt(&["--max-parallel", "2", "--out", out_s], no_slurm, &[]);
    assert!(
        !o.status.success() && text(&o).contains("--slurm"),
        "{}",
        text(&o)
    );

    // --dry-run needs no sbatch.
    let o = spt(
        &[
            "--slurm",
            "--dry-run",
            "--max-parallel",
            "2",
            "--out",
            out_s,
        ],
        no_slurm,
        &[],
    );
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("nothing submitted"));
    let sdir = out.join("slurm");
    let read = |f: &str| std::fs::read_to_string(sdir.join(f)).unwrap();
    assert!(read("1-prepare.sh").contains("\n#SBATCH --array=0-1%2\n"));
    assert!(read("2-cases.sh").contains("\n#SBATCH --array=0-3%2\n"));
    assert!(read("2-cases.sh").contains("--threads \"${SLURM_CPUS_PER_TASK:-1}\""));
    assert!(read("3-collect.sh").contains(&format!("--collect {out_s}\n")));
    assert!(!sdir.join("jobs").exists());

    // The scripts without Slurm: seed 1 (index 0) and its two cases, 0 and 2.
    let path = std::env::var("PATH").unwrap();
    let ok = |o: Output| assert!(o.status.success(), "{}", text(&o));
    ok(task(&sdir.join("1-prepare.sh"), Some(0)));
    ok(task(&sdir.join("2-cases.sh"), Some(2)));
    ok(task(&sdir.join("2-cases.sh"), Some(0)));
    let o = task(&sdir.join("2-cases.sh"), None);
    assert!(!o.status.success() && text(&o).contains("the case index K"));
    let o = task(&sdir.join("3-collect.sh"), None);
    assert!(!o.status.success());
    let err = text(&o);
    assert!(err.contains("2 of 4 cases are missing"), "{err}");
    assert!(
        err.contains("case 1 (η_d = 0.8, l = 10 m, seed 2)"),
        "{err}"
    );
    assert!(err.contains("case 3 (η_d = 1, l = 10 m, seed 2)"), "{err}");
    assert!(!out.join("cases.csv").exists());

    // A stand-in sbatch (ids from 101) and squeue (FAKE_QUEUED is in the queue).
    let bin = tmp.path().join("bin");
    std::fs::create_dir(&bin).unwrap();
    let log = tmp.path().join("sbatch.log");
    let fake = |name: &str, body: &str| {
        let f = bin.join(name);
        std::fs::write(&f, format!("#!/bin/sh\n{body}\n")).unwrap();
        Command::new("chmod").arg("+x").arg(&f).status().unwrap();
    };
    fake(
        "sbatch",
        &format!(
            "[ \"$1\" = --version ] && {{ echo 'slurm 0'; exit 0; }}\necho \"$@\" >> {log}\n\
             echo \"$(( $(wc -l < {log}) + 100 ));spt\"",
            log = log.display()
        ),
    );
    fake("squeue", "echo \"${FAKE_QUEUED:-}\"");
    let fake_path = format!("{}:{path}", bin.display());

    // Without --resume, finished cases are not overwritten.
    let o = spt(&["--slurm", "--out", out_s], &fake_path, &[]);
    assert!(!o.status.success());
    assert!(text(&o).contains("already holds 2 of the study's 4 cases"));
    assert!(!log.exists());

    let o = spt(&["--slurm", "--resume", "--out", out_s], &fake_path, &[]);
    assert!(o.status.success(), "{}", text(&o));
    let said = text(&o);
    assert!(said.contains("2 of 4 cases done, 2 to run"), "{said}");
    assert!(said.contains("watch: squeue -j 101,102,103"), "{said}");
    let calls = std::fs::read_to_string(&log).unwrap();
    let s = sdir.display();
    assert_eq!(
        calls,
        format!(
            "--parsable {s}/1-prepare.sh\n\
             --parsable --dependency=afterok:101 {s}/2-cases.sh\n\
             --parsable --dependency=afterok:102 {s}/3-collect.sh\n"
        )
    );
    assert!(read("1-prepare.sh").contains("\n#SBATCH --array=1\n"));
    assert!(read("2-cases.sh").contains("\n#SBATCH --array=1,3\n"));
    assert_eq!(read("jobs"), "prepare 101\ncases 102\ncollect 103\n");

    // An earlier job still queued: no second submission.
    let o = spt(
        &["--slurm", "--resume", "--out", out_s],
        &fake_path,
        &[("FAKE_QUEUED", "102")],
    );
    assert!(!o.status.success());
    assert!(text(&o).contains("job(s) 102 of the earlier submission are still in the queue"));
    // Case files of another preset are refused by name.
    let o = spt(
        &[
            "--slurm",
            "--resume",
            "--out",
            out_s,
            "--set",
            "blow.count=2",
        ],
        &fake_path,
        &[],
    );
    assert!(!o.status.success());
    let err = text(&o);
    assert!(
        err.contains("eta0.8-l10-seed1.json: was made from a different preset"),
        "{err}"
    );
    assert!(err.contains("eta1-l10-seed1.json"), "{err}");
    assert_eq!(std::fs::read_to_string(&log).unwrap(), calls);

    // The submitted tasks, run by hand; then nothing is left but the collect.
    ok(task(&sdir.join("1-prepare.sh"), Some(1)));
    ok(task(&sdir.join("2-cases.sh"), Some(3)));
    ok(task(&sdir.join("2-cases.sh"), Some(1)));
    std::fs::remove_file(&log).unwrap();
    let o = spt(&["--slurm", "--resume", "--out", out_s], &fake_path, &[]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("4 of 4 cases done, 0 to run"));
    assert_eq!(
        std::fs::read_to_string(&log).unwrap(),
        format!("--parsable {s}/3-collect.sh\n")
    );
    assert!(!sdir.join("1-prepare.sh").exists() && !sdir.join("2-cases.sh").exists());
    ok(task(&sdir.join("3-collect.sh"), None));
    let cases = std::fs::read_to_string(out.join("cases.csv")).unwrap();
    assert_eq!(cases.lines().count(), 3, "{cases}");
}
