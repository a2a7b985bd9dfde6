//! Studies on a Slurm cluster. `study --slurm` writes three batch scripts into `DIR/slurm/`
//! and submits them as dependent jobs: stage 1, an array with a task per specimen (`study
//! --prepare K`: a seed's, at each swept confinement, specimen and installation into the
//! checkpoint folder); stage 2,
//! an array with a task per case (`study --case K`), once every stage-1 task succeeded;
//! stage 3, one job merging the cases (`study --collect`), once every case succeeded.
//!
//! A task takes its index from `SLURM_ARRAY_TASK_ID` and its thread count from
//! `SLURM_CPUS_PER_TASK`, so the scripts also run as they are without Slurm
//! (`SLURM_ARRAY_TASK_ID=K bash DIR/slurm/2-cases.sh`, e.g. under GNU parallel). Each case
//! is its own file, written by atomic rename, and `--collect` reads them in case order: the
//! results are the same bits however the tasks were spread over nodes or ordered in time.

use anyhow::{bail, ensure, Context, Result};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;

/// What every job asks of the scheduler.
#[derive(Debug, Clone, Default)]
pub struct Resources {
    /// `--partition`.
    pub partition: Option<String>,
    /// `--time`, in one of Slurm's forms (HH:MM:SS, D-HH:MM:SS, MM, ...).
    pub time: Option<String>,
    /// `--cpus-per-task` of stages 1 and 2 (the collect job takes one).
    pub cpus_per_task: u32,
    /// `%K` on both arrays: at most K of their tasks run at once.
    pub max_parallel: Option<u32>,
    /// Further sbatch options, one `#SBATCH` line each (`--account=proj`).
    pub extra: Vec<String>,
}

/// An `#SBATCH` line is split on blanks by sbatch, not by a shell: no quoting to rely on.
fn directive_safe(s: &str) -> bool {
    !s.is_empty()
        && !s
            .chars()
            .any(|c| c.is_whitespace() || c.is_control() || c == '"' || c == '\'')
}

/// Slurm's time forms: MM, MM:SS, HH:MM:SS, D-HH, D-HH:MM, D-HH:MM:SS, or UNLIMITED.
pub fn check_time(t: &str) -> Result<()> {
    let digits = |s: &str| !s.is_empty() && s.bytes().all(|b| b.is_ascii_digit());
    let ok = matches!(t, "UNLIMITED" | "INFINITE")
        || match t.split_once('-') {
            Some((d, rest)) => {
                digits(d) && !rest.contains('-') && (1..=3).contains(&rest.split(':').count())
            }
            None => (1..=3).contains(&t.split(':').count()),
        } && t
            .split(['-', ':'])
            .all(|part| digits(part) && part.len() <= 4);
    ensure!(
        ok,
        "--time {t:?}: expected HH:MM:SS (or another Slurm time: MM, MM:SS, D-HH:MM:SS)"
    );
    Ok(())
}

impl Resources {
    /// Refuse, naming the option, what sbatch would reject or misread.
    pub fn check(&self) -> Result<()> {
        if let Some(p) = &self.partition {
            ensure!(
                directive_safe(p),
                "--partition {p:?}: a partition name, without blanks or quotes"
            );
        }
        if let Some(t) = &self.time {
            check_time(t)?;
        }
        ensure!(self.cpus_per_task >= 1, "--cpus-per-task: at least 1");
        ensure!(
            self.max_parallel.is_none_or(|k| k >= 1),
            "--max-parallel: at least 1"
        );
        for o in &self.extra {
            ensure!(
                o.starts_with('-') && directive_safe(o),
                "--sbatch {o:?}: one sbatch option without blanks, e.g. --sbatch=--account=proj"
            );
        }
        Ok(())
    }
}

/// The three stages, in submission order.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stage {
    Prepare,
    Cases,
    Collect,
}

impl Stage {
    pub fn name(self) -> &'static str {
        match self {
            Stage::Prepare => "prepare",
            Stage::Cases => "cases",
            Stage::Collect => "collect",
        }
    }

    /// The script's file name in `DIR/slurm/`.
    pub fn file(self) -> &'static str {
        match self {
            Stage::Prepare => "1-prepare.sh",
            Stage::Cases => "2-cases.sh",
            Stage::Collect => "3-collect.sh",
        }
    }

    fn number(self) -> usize {
        self as usize + 1
    }
}

/// Indices as a Slurm array: runs collapsed (`0-3,5,7-8`), `%K` appended for a cap.
pub fn array_spec(indices: &[usize], cap: Option<u32>) -> String {
    let mut s = String::new();
    let mut k = 0;
    while k < indices.len() {
        let start = indices[k];
        let mut end = start;
        while k + 1 < indices.len() && indices[k + 1] == end + 1 {
            k += 1;
            end = indices[k];
        }
        if !s.is_empty() {
            s.push(',');
        }
        if end > start {
            let _ = write!(s, "{start}-{end}");
        } else {
            let _ = write!(s, "{start}");
        }
        k += 1;
    }
    if let Some(c) = cap {
        let _ = write!(s, "%{c}");
    }
    s
}

/// What to submit: the study's command line and the tasks still to run.
#[derive(Debug, Clone)]
pub struct Plan {
    /// The preset's name (job names).
    pub name: String,
    /// `spt-vcc study PRESET [--seeds ..] [--set ..]`: the words every stage starts with.
    pub study: Vec<String>,
    /// The study's output folder (absolute).
    pub out: PathBuf,
    /// Words only stages 1 and 2 take (`--checkpoints DIR`, `--rrd`, `--vtk DIR`).
    pub task: Vec<String>,
    /// Stage 1's tasks: (index in the study's specimen list, its label, e.g. "seed 2").
    /// Empty: no stage 1.
    pub specimens: Vec<(usize, String)>,
    /// Stage 2's tasks: case indices. Empty: no stage 2.
    pub cases: Vec<usize>,
    /// Cases in the study (for the scripts' comments).
    pub total_cases: usize,
    pub res: Resources,
}

/// A script written into `DIR/slurm/`.
#[derive(Debug, Clone)]
pub struct Script {
    pub stage: Stage,
    pub path: PathBuf,
    /// The `--array` of stages 1 and 2.
    pub array: Option<String>,
    pub text: String,
}

/// `DIR/slurm/`.
pub fn dir(out: &Path) -> PathBuf {
    out.join("slurm")
}

fn quote(words: &[String]) -> Result<Vec<String>> {
    words
        .iter()
        .map(|w| {
            shlex::try_quote(w)
                .map(|q| q.into_owned())
                .map_err(|_| anyhow::anyhow!("{w:?}: an argument with a NUL byte"))
        })
        .collect()
}

/// Words as one command over several lines: a line per option and its value.
fn command_lines(words: &[String], tail: &[&str]) -> Result<String> {
    let quoted = quote(words)?;
    let mut s = String::from("exec");
    let mut all: Vec<&str> = quoted.iter().map(String::as_str).collect();
    all.extend(tail);
    for (k, w) in all.iter().enumerate() {
        if k > 2 && w.starts_with("--") {
            s += " \\\n    ";
        } else {
            s.push(' ');
        }
        s += w;
    }
    s.push('\n');
    Ok(s)
}

impl Plan {
    /// The stages that have something to do, with their scripts' text.
    pub fn scripts(&self) -> Result<Vec<Script>> {
        let sdir = dir(&self.out);
        ensure!(
            self.out.to_str().is_some_and(directive_safe),
            "--out {}: a folder without blanks or quotes (it is in the scripts' #SBATCH lines)",
            self.out.display()
        );
        let mut stages = Vec::new();
        if !self.specimens.is_empty() {
            let idx: Vec<usize> = self.specimens.iter().map(|s| s.0).collect();
            stages.push((
                Stage::Prepare,
                Some(array_spec(&idx, self.res.max_parallel)),
            ));
        }
        if !self.cases.is_empty() {
            stages.push((
                Stage::Cases,
                Some(array_spec(&self.cases, self.res.max_parallel)),
            ));
        }
        stages.push((Stage::Collect, None));
        let mut out = Vec::new();
        for (n, (stage, array)) in stages.iter().enumerate() {
            let after = n.checked_sub(1).map(|m| stages[m].0);
            let path = sdir.join(stage.file());
            let text = self.script(*stage, array.as_deref(), after, &path)?;
            out.push(Script {
                stage: *stage,
                path,
                array: array.clone(),
                text,
            });
        }
        Ok(out)
    }

    fn script(
        &self,
        stage: Stage,
        array: Option<&str>,
        after: Option<Stage>,
        path: &Path,
    ) -> Result<String> {
        let mut s = String::from("#!/bin/bash\n");
        let what = match stage {
            Stage::Prepare => {
                let labels: Vec<&str> = self.specimens.iter().map(|s| s.1.as_str()).collect();
                format!(
                    "one array task per specimen ({}):\n\
                     # its preparation and installation into the checkpoint folder, as `study \
                     --prepare K`\n# (K: the specimen's 0-based place in the study's list: \
                     each confinement over the seeds).",
                    labels.join("; ")
                )
            }
            Stage::Cases => format!(
                "one array task per case, a sweep point on\n# one seed ({} of the study's {} \
                 cases), as `study --case K` writing cases/case-K.json.",
                self.cases.len(),
                self.total_cases
            ),
            Stage::Collect => "every case merged into results.csv,\n# cases.csv, \
                 summary.json and the plots; names any missing case and then writes nothing."
                .to_string(),
        };
        let _ = writeln!(
            s,
            "# spt-vcc study `{}`, stage {} of 3 ({}): {what}",
            self.name,
            stage.number(),
            stage.name()
        );
        let dep = after.map_or(String::new(), |a| {
            format!(" --dependency=afterok:<{} job>", a.name())
        });
        let _ = writeln!(
            s,
            "# Written and submitted by `spt-vcc study --slurm`:\n#   sbatch --parsable{dep} {}",
            path.display()
        );
        if stage != Stage::Collect {
            s += "# SLURM_ARRAY_TASK_ID: the task's K. SLURM_CPUS_PER_TASK: its worker threads.\n";
            let _ = writeln!(
                s,
                "# Without Slurm: SLURM_ARRAY_TASK_ID=K bash {}",
                path.display()
            );
        }
        let job = format!("spt-{}-{}", sanitize(&self.name), stage.name());
        let _ = writeln!(s, "#SBATCH --job-name={job}");
        if let Some(a) = array {
            let _ = writeln!(s, "#SBATCH --array={a}");
        }
        let cpus = if stage == Stage::Collect {
            1
        } else {
            self.res.cpus_per_task
        };
        let _ = writeln!(s, "#SBATCH --cpus-per-task={cpus}");
        if let Some(t) = &self.res.time {
            let _ = writeln!(s, "#SBATCH --time={t}");
        }
        if let Some(p) = &self.res.partition {
            let _ = writeln!(s, "#SBATCH --partition={p}");
        }
        let log = dir(&self.out).join("logs").join(match stage {
            Stage::Collect => format!("{}-%j.out", stage.name()),
            _ => format!("{}-%A_%a.out", stage.name()),
        });
        let _ = writeln!(s, "#SBATCH --output={}", log.display());
        for o in &self.res.extra {
            let _ = writeln!(s, "#SBATCH {o}");
        }
        s += "set -euo pipefail\n";
        let mut words = self.study.clone();
        words.push("--out".into());
        words.push(path_word(&self.out)?);
        let tail: Vec<&str> = match stage {
            Stage::Prepare => vec![
                "--threads",
                "\"${SLURM_CPUS_PER_TASK:-1}\"",
                "--prepare",
                "\"${SLURM_ARRAY_TASK_ID:?the specimen index K}\"",
            ],
            Stage::Cases => vec![
                "--threads",
                "\"${SLURM_CPUS_PER_TASK:-1}\"",
                "--case",
                "\"${SLURM_ARRAY_TASK_ID:?the case index K}\"",
            ],
            Stage::Collect => vec![],
        };
        match stage {
            Stage::Collect => {
                let out = words.pop().unwrap_or_default();
                words.pop();
                words.push("--collect".into());
                words.push(out);
            }
            _ => words.extend(self.task.iter().cloned()),
        }
        s += &command_lines(&words, &tail)?;
        Ok(s)
    }
}

/// A path as a command-line word (UTF-8 only: it goes into a script).
pub fn path_word(p: &Path) -> Result<String> {
    p.to_str()
        .map(str::to_string)
        .ok_or_else(|| anyhow::anyhow!("{}: not UTF-8", p.display()))
}

fn sanitize(name: &str) -> String {
    name.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '_'
            }
        })
        .collect()
}

/// Write the scripts (executable) and an empty `logs/` beside them. A stage's script from an
/// earlier submission that this one leaves out is removed, so the folder shows what was sent.
pub fn write(scripts: &[Script]) -> Result<()> {
    if let Some(d) = scripts.first().and_then(|sc| sc.path.parent()) {
        for stage in [Stage::Prepare, Stage::Cases, Stage::Collect] {
            let old = d.join(stage.file());
            if !scripts.iter().any(|sc| sc.stage == stage) && old.exists() {
                std::fs::remove_file(&old)
                    .with_context(|| format!("cannot remove {}", old.display()))?;
            }
        }
    }
    for sc in scripts {
        let d = sc.path.parent().unwrap_or(Path::new("."));
        std::fs::create_dir_all(d.join("logs"))
            .with_context(|| format!("cannot create {}", d.join("logs").display()))?;
        std::fs::write(&sc.path, &sc.text)
            .with_context(|| format!("cannot write {}", sc.path.display()))?;
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            std::fs::set_permissions(&sc.path, std::fs::Permissions::from_mode(0o755))?;
        }
    }
    Ok(())
}

/// Refuse before any work if `sbatch` cannot run here.
pub fn check_sbatch() -> Result<()> {
    match Command::new("sbatch").arg("--version").output() {
        Ok(o) if o.status.success() => Ok(()),
        Ok(o) => bail!(
            "--slurm: `sbatch --version` failed ({}): {}",
            o.status,
            String::from_utf8_lossy(&o.stderr).trim()
        ),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => bail!(
            "--slurm: sbatch is not on PATH (run this where Slurm's commands are, or add \
             --dry-run to only write the scripts)"
        ),
        Err(e) => bail!("--slurm: cannot run sbatch: {e}"),
    }
}

/// `sbatch --parsable` prints `ID` or `ID;CLUSTER`.
pub fn parse_job_id(stdout: &str) -> Option<String> {
    let id = stdout.trim().split(';').next()?.trim();
    (!id.is_empty() && id.bytes().all(|b| b.is_ascii_digit())).then(|| id.to_string())
}

/// The file the submitted job ids are kept in (`stage id` lines), for `--resume`.
pub fn jobs_file(out: &Path) -> PathBuf {
    dir(out).join("jobs")
}

/// Submit the scripts in order, each after the one before (`afterok`), recording the ids in
/// [`jobs_file`] as they come. A failed submission names the jobs already in the queue.
pub fn submit(out: &Path, scripts: &[Script]) -> Result<Vec<(Stage, String)>> {
    let mut ids: Vec<(Stage, String)> = Vec::new();
    let mut record = String::new();
    for sc in scripts {
        let mut cmd = Command::new("sbatch");
        cmd.arg("--parsable");
        if let Some((_, prev)) = ids.last() {
            cmd.arg(format!("--dependency=afterok:{prev}"));
        }
        cmd.arg(&sc.path);
        let res = cmd.output();
        let fail = |why: String| {
            let queued: Vec<&str> = ids.iter().map(|(_, id)| id.as_str()).collect();
            let hint = if queued.is_empty() {
                String::new()
            } else {
                format!(
                    "; already submitted: {} (`scancel {}` withdraws them)",
                    queued.join(", "),
                    queued.join(" ")
                )
            };
            anyhow::anyhow!("sbatch {}: {why}{hint}", sc.path.display())
        };
        let o = res.map_err(|e| fail(e.to_string()))?;
        if !o.status.success() {
            return Err(fail(format!(
                "{}: {}",
                o.status,
                String::from_utf8_lossy(&o.stderr).trim()
            )));
        }
        let stdout = String::from_utf8_lossy(&o.stdout);
        let id = parse_job_id(&stdout)
            .ok_or_else(|| fail(format!("no job id in its output {:?}", stdout.trim())))?;
        let _ = writeln!(record, "{} {id}", sc.stage.name());
        std::fs::write(jobs_file(out), &record)?;
        ids.push((sc.stage, id));
    }
    Ok(ids)
}

/// The jobs of an earlier submission (from [`jobs_file`]) still in the queue.
pub fn still_queued(out: &Path) -> Result<Vec<String>> {
    let Ok(text) = std::fs::read_to_string(jobs_file(out)) else {
        return Ok(Vec::new());
    };
    let ours: Vec<&str> = text
        .lines()
        .filter_map(|l| l.split_whitespace().nth(1))
        .collect();
    if ours.is_empty() {
        return Ok(Vec::new());
    }
    // %F: an array task's array job id, a plain job's own id.
    let o = Command::new("squeue")
        .args(["--noheader", "--format=%F"])
        .output()
        .context("--resume: cannot run squeue to see whether the earlier jobs have left")?;
    ensure!(
        o.status.success(),
        "--resume: squeue failed ({}): {}",
        o.status,
        String::from_utf8_lossy(&o.stderr).trim()
    );
    let queue = String::from_utf8_lossy(&o.stdout);
    let mut left: Vec<String> = ours
        .iter()
        .filter(|id| queue.lines().any(|l| l.trim() == **id))
        .map(|id| id.to_string())
        .collect();
    left.dedup();
    Ok(left)
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn arrays_collapse_runs_and_take_the_cap() {
        assert_eq!(array_spec(&[0, 1, 2, 3], Some(2)), "0-3%2");
        assert_eq!(array_spec(&[1, 3], None), "1,3");
        assert_eq!(array_spec(&[0, 1, 2, 5, 7, 8], None), "0-2,5,7-8");
        assert_eq!(array_spec(&[4], Some(1)), "4%1");
    }

    #[test]
    fn times_and_job_ids() {
        for t in ["00:10:00", "10", "10:30", "1-00", "2-12:00:00", "UNLIMITED"] {
            assert!(check_time(t).is_ok(), "{t}");
        }
        for t in ["", "1h", "1:2:3:4", "-1", "1-", "10:xx", "1-2-3"] {
            let e = check_time(t).unwrap_err().to_string();
            assert!(e.starts_with("--time"), "{t}: {e}");
        }
        assert_eq!(parse_job_id("123\n").as_deref(), Some("123"));
        assert_eq!(parse_job_id("77;cluster\n").as_deref(), Some("77"));
        assert_eq!(parse_job_id("Submitted batch job 5"), None);
    }

    #[test]
    fn scripts_hold_the_exact_commands() {
        let plan = Plan {
            name: "tiny".into(),
            study: ["/bin/spt-vcc", "study", "presets/tiny.toml", "--set"]
                .into_iter()
                .map(String::from)
                .chain(["sweep.eta_d=[0.8, 1.0]".to_string()])
                .collect(),
            out: PathBuf::from("/r/tiny"),
            task: vec!["--checkpoints".into(), "/r/tiny/checkpoints".into()],
            specimens: vec![(1, "seed 2".into())],
            cases: vec![1, 3],
            total_cases: 4,
            res: Resources {
                cpus_per_task: 2,
                max_parallel: Some(3),
                time: Some("00:05:00".into()),
                ..Default::default()
            },
        };
        let sc = plan.scripts().unwrap();
        assert_eq!(sc.len(), 3);
        assert!(
            sc[0].text.contains("#SBATCH --array=1%3\n"),
            "{}",
            sc[0].text
        );
        assert!(sc[1].text.contains("#SBATCH --array=1,3%3\n"));
        assert!(sc[1].text.contains("#SBATCH --cpus-per-task=2\n"));
        assert!(sc[2].text.contains("#SBATCH --cpus-per-task=1\n"));
        assert!(sc[1].text.contains(
            "exec /bin/spt-vcc study presets/tiny.toml \\\n    --set 'sweep.eta_d=[0.8, 1.0]' \\\n"
        ));
        assert!(sc[1].text.contains("--case \"${SLURM_ARRAY_TASK_ID:?"));
        assert!(sc[2].text.contains("--collect /r/tiny\n"));
        assert!(!sc[2].text.contains("--checkpoints"));
        // Every #SBATCH line comes before the first command, or sbatch ignores it.
        for s in &sc {
            let first_cmd = s.text.find("\nset -euo").unwrap();
            assert!(s.text.rfind("#SBATCH").unwrap() < first_cmd);
        }
        let mut bad = plan.clone();
        bad.out = PathBuf::from("/r/my study");
        assert!(bad.scripts().unwrap_err().to_string().starts_with("--out"));
        let mut bad = plan.res.clone();
        bad.partition = Some("a b".into());
        assert!(bad
            .check()
            .unwrap_err()
            .to_string()
            .starts_with("--partition"));
        bad.partition = None;
        bad.extra = vec!["account=x".into()];
        assert!(bad.check().unwrap_err().to_string().starts_with("--sbatch"));
    }
}
