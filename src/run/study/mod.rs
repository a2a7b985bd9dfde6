//! Studies: a preset's `[sweep]` expands into sweep points (confinements × rod lengths × η_d
//! values), each run once per seed (`[sweep] seeds`), from its own specimen and installation:
//! one per (confinement, seed), a [`Specimen`]. A case is one (sweep point, seed), a counted
//! sequence of blows; `study --case K` runs one into `DIR/cases/`, its file named by the
//! sweep point's values and the seed ([`Case::key`]), so a study given more seeds reuses every
//! finished case. `study --collect DIR` checks that every case is there and merges them into
//! `results.csv` (a row per case and blow), `seeds.csv` (a row per case: its counted
//! sequence), `cases.csv` (a row per sweep point over its seeds: N and N60 as geometric means
//! with log-scale intervals, the rest as means with Student-t intervals), `verdicts.json` (the
//! paper's claims paired by seed), `summary.json` and the paper's plots with error bars, and
//! for a confinement sweep the overburden fit ([`crate::run::overburden`]). A plain `study`
//! runs every case that way in one process.

use crate::model::preset::Preset;
use crate::protocol::events::{BlowEnd, BlowResult};
use crate::protocol::measures::Sequence;
use crate::protocol::summary::write_json;
use crate::protocol::summary::{Summary, FORMAT};
use plotters::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

mod figures;
pub mod jobs;
pub mod plan;
mod report;
mod schedule;
mod stats;
mod timing;
mod verdicts;

use figures::{penetrogram, plot, Bar};
use report::distinct;
pub use report::{case_table, markdown};
pub use schedule::Schedule;
pub use stats::{
    cases_csv, points, seed_rows, seeds_csv, t95, PointStats, Scale, SeedRow, Stats,
    CASE_QUANTITIES,
};
pub use timing::{phase_times, specimen_file, study_times, timing_csv, timing_table, PhaseTime};
pub use verdicts::{verdicts, Verdict, Verdicts};

/// One case of a study: a sweep point on one seed.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Case {
    /// Position in the study's case list (points in sweep order, each over the seeds).
    pub index: usize,
    /// The sweep point (σ', rod length, η_d) this case belongs to.
    #[serde(default)]
    pub point: usize,
    pub eta_d: f64,
    pub rod_length: f64,
    /// The specimen's confinement, Pa, when the study sweeps it (None: the preset's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub confinement: Option<f64>,
    #[serde(default = "one")]
    pub seed: u64,
}

fn one() -> u64 {
    1
}

impl Case {
    pub fn overrides(&self) -> Vec<String> {
        let mut o = vec![
            format!("blow.eta_d={}", self.eta_d),
            format!("rod.length={}", self.rod_length),
            format!("seed={}", self.seed),
        ];
        if let Some(c) = self.confinement {
            o.push(format!("specimen.confinement={c}"));
        }
        o
    }

    /// "case 4 (η_d = 1, l = 10 m, seed 2)", with σ' when the study sweeps it, for messages.
    pub fn label(&self) -> String {
        format!(
            "case {} (η_d = {}, l = {} m, {}seed {})",
            self.index,
            self.eta_d,
            self.rod_length,
            self.confinement
                .map_or(String::new(), |c| format!("σ' = {} kPa, ", c / 1e3)),
            self.seed
        )
    }

    /// The case's name among its study's files: its sweep point's values and its seed,
    /// "eta1-l10-seed2" (σ' first when the study sweeps it), so that it does not change when
    /// the study gains seeds or sweep points.
    pub fn key(&self) -> String {
        let sigma = self
            .confinement
            .map_or(String::new(), |c| format!("sigma{c}-"));
        format!(
            "{sigma}eta{}-l{}-seed{}",
            self.eta_d, self.rod_length, self.seed
        )
    }

    /// Whether `other` is the same case: the same sweep point values and seed, wherever
    /// each sits in its study's list.
    pub fn same_as(&self, other: &Case) -> bool {
        self.key() == other.key()
    }

    /// The specimen (and installation) this case starts from.
    pub fn specimen(&self) -> Specimen {
        Specimen {
            confinement: self.confinement,
            seed: self.seed,
        }
    }
}

/// What a study prepares and installs once and runs several cases from: a seed, at one
/// confinement when the study sweeps it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Specimen {
    pub confinement: Option<f64>,
    pub seed: u64,
}

impl Specimen {
    /// "seed 2" or "σ' = 200 kPa, seed 2".
    pub fn label(&self) -> String {
        match self.confinement {
            Some(c) => format!("σ' = {} kPa, seed {}", c / 1e3, self.seed),
            None => format!("seed {}", self.seed),
        }
    }
}

/// The seeds a study runs: `[sweep] seeds`, else the preset's `seed`.
pub fn seeds(p: &Preset) -> Vec<u64> {
    match &p.sweep {
        Some(s) if !s.seeds.is_empty() => s.seeds.clone(),
        _ => vec![p.seed],
    }
}

/// The confinements a study sweeps (None: the preset's own, not swept).
fn confinements(p: &Preset) -> Vec<Option<f64>> {
    match &p.sweep {
        Some(s) if !s.confinement.is_empty() => s.confinement.iter().copied().map(Some).collect(),
        _ => vec![None],
    }
}

/// The specimens a study prepares, in `--prepare K` order: each confinement over the seeds.
pub fn specimens(p: &Preset) -> Vec<Specimen> {
    let seeds = seeds(p);
    confinements(p)
        .into_iter()
        .flat_map(|confinement| {
            seeds
                .iter()
                .map(move |&seed| Specimen { confinement, seed })
        })
        .collect()
}

/// The cases of a preset: confinements × rod lengths × η_d values (a missing list means the
/// preset's value), each over the seeds, in that order.
pub fn cases(p: &Preset) -> Vec<Case> {
    let sweep = p.sweep.clone().unwrap_or_default();
    let eta0 = p.blow.as_ref().map_or(1.0, |b| b.eta_d);
    let l0 = p.rod.as_ref().map_or(10.0, |r| r.length);
    let etas = if sweep.eta_d.is_empty() {
        vec![eta0]
    } else {
        sweep.eta_d
    };
    let lens = if sweep.rod_length.is_empty() {
        vec![l0]
    } else {
        sweep.rod_length
    };
    let seeds = seeds(p);
    let mut out = Vec::new();
    let mut point = 0;
    for confinement in confinements(p) {
        for &l in &lens {
            for &e in &etas {
                for &seed in &seeds {
                    out.push(Case {
                        index: out.len(),
                        point,
                        eta_d: e,
                        rod_length: l,
                        confinement,
                        seed,
                    });
                }
                point += 1;
            }
        }
    }
    out
}

/// A finished case as written by `--case`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct CaseResult {
    pub case: Case,
    /// [`Preset::case_hash`] of the case's preset (its `[sweep]` and the blows' overlap cap
    /// left out; [`Preset::case_hash_with_cap`] in files that record no cap): a case file
    /// from another preset is refused.
    #[serde(default)]
    pub preset_hash: String,
    /// The overlap cap its blows ran under (absent in files from before the case key left
    /// it out, whose hash then holds it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub blow_overlap_cap: Option<f64>,
    pub summary: Summary,
}

/// What a case file must match to be its case's result.
#[derive(Debug, Clone, PartialEq)]
pub struct CaseKey {
    /// [`Preset::case_hash`].
    pub hash: String,
    /// [`Preset::case_hash_with_cap`], which older files record.
    pub hash_with_cap: String,
    /// The overlap cap the case's blows run under.
    pub blow_cap: f64,
    /// `numerics.overlap_cap`: the blows' cap of an older file whose preset set none.
    pub general_cap: f64,
}

impl CaseKey {
    pub fn of(p: &Preset) -> CaseKey {
        CaseKey {
            hash: p.case_hash(),
            hash_with_cap: p.case_hash_with_cap(),
            blow_cap: p
                .blow
                .as_ref()
                .map_or(p.numerics.overlap_cap, |b| b.overlap_cap(&p.numerics)),
            general_cap: p.numerics.overlap_cap,
        }
    }

    /// The blows' cap `r` ran under, if `r` is from this case's preset (None: another).
    fn cap_of(&self, r: &CaseResult) -> Option<f64> {
        match r.blow_overlap_cap {
            Some(cap) => (r.preset_hash == self.hash).then_some(cap),
            None if r.preset_hash == self.hash_with_cap => Some(self.blow_cap),
            None => (r.preset_hash == self.hash).then_some(self.general_cap),
        }
    }

    /// Why `r`, run under the blows' cap `cap`, needs running again under this key's cap
    /// (None: it holds the same numbers). No contact below both caps sees either, so a case
    /// stands unless a cap stopped it (any numerical failure counts, to be safe) or it
    /// reached the lower new cap.
    fn outgrown(&self, r: &CaseResult, cap: f64) -> Option<String> {
        if cap == self.blow_cap {
            return None;
        }
        let why = if let Some(f) = &r.summary.run.failure {
            format!("stopped under blow.overlap_cap {cap} ({f})")
        } else if self.blow_cap < cap {
            let reached = r
                .summary
                .blows
                .iter()
                .map(|b| b.max_overlap)
                .fold(0.0, f64::max);
            if reached > 0.0 && reached <= self.blow_cap {
                return None;
            }
            format!("ran under blow.overlap_cap {cap}, its contacts reached {reached:.3} (0: not recorded)")
        } else {
            return None;
        };
        Some(format!(
            "{why}; this study's cap is {}: it runs again",
            self.blow_cap
        ))
    }
}

/// Where a study in `dir` keeps `case`'s result.
pub fn case_file(dir: &Path, case: &Case) -> PathBuf {
    dir.join("cases").join(format!("{}.json", case.key()))
}

pub fn write_case(dir: &Path, r: &CaseResult) -> std::io::Result<()> {
    std::fs::create_dir_all(dir.join("cases"))?;
    write_json(&case_file(dir, &r.case), r)
}

/// What `--collect` finds against what the study expects.
#[derive(Debug, Default)]
pub struct Inventory {
    /// Finished cases whose case and preset hash match, in case order.
    pub done: Vec<CaseResult>,
    /// Cases with no file, or with one a different blows' cap outgrew (run again).
    pub missing: Vec<Case>,
    /// The files of `missing` a different blows' overlap cap outgrew, with the reason.
    pub outgrown: Vec<(PathBuf, String)>,
    /// Files whose case or preset hash differ from the study's (with the reason).
    pub foreign: Vec<(PathBuf, String)>,
}

impl Inventory {
    /// The foreign files, one indented line each with its reason.
    pub fn foreign_list(&self) -> String {
        list(&self.foreign)
    }

    /// The outgrown files, one indented line each with its reason.
    pub fn outgrown_list(&self) -> String {
        list(&self.outgrown)
    }
}

fn list(files: &[(PathBuf, String)]) -> String {
    files
        .iter()
        .map(|(f, why)| format!("  {}: {why}", f.display()))
        .collect::<Vec<_>>()
        .join("\n")
}

/// Sort the files of `dir` against the expected cases and their preset hashes.
pub fn inventory(dir: &Path, expected: &[(Case, CaseKey)]) -> anyhow::Result<Inventory> {
    let mut inv = Inventory::default();
    for (case, key) in expected {
        let path = case_file(dir, case);
        let text = match std::fs::read_to_string(&path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                inv.missing.push(case.clone());
                continue;
            }
            Err(e) => anyhow::bail!("{}: {e}", path.display()),
        };
        let mut r: CaseResult = match serde_json::from_str(&text) {
            Ok(r) => r,
            Err(e) => {
                inv.foreign.push((
                    path,
                    format!(
                        "unreadable as {}'s result ({e}): a broken file; delete it to run the case again",
                        case.label()
                    ),
                ));
                continue;
            }
        };
        if r.summary.format != FORMAT {
            inv.foreign.push((
                path,
                format!(
                    "is of results format {}, this spt-vcc writes {FORMAT} (a case's N now comes from its counted sequence): run the case again",
                    r.summary.format
                ),
            ));
        } else if !r.case.same_as(case) {
            inv.foreign.push((
                path,
                format!(
                    "holds {}, the study expects {}",
                    r.case.label(),
                    case.label()
                ),
            ));
        } else if let Some(why) = key.cap_of(&r).map(|cap| key.outgrown(&r, cap)) {
            match why {
                Some(why) => {
                    inv.outgrown.push((path, why));
                    inv.missing.push(case.clone());
                }
                None => {
                    r.case = case.clone();
                    inv.done.push(r);
                }
            }
        } else {
            inv.foreign.push((
                path,
                "was made from a different preset (hash mismatch)".into(),
            ));
        }
    }
    Ok(inv)
}

/// One row per (case, blow).
pub fn csv(results: &[CaseResult]) -> String {
    let mut w = csv::Writer::from_writer(Vec::new());
    let _ = w.write_record([
        "case",
        "point",
        "seed",
        "blow",
        "eta_d",
        "rod_length",
        "confinement",
        "rod_mass",
        "F_max",
        "t_max",
        "walls",
        "t_switch",
        "t_eq",
        "end",
        "seating_sink",
        "W_H",
        "U_R",
        "E_blow",
        "E_blow_switch",
        "ER",
        "penetration",
        "penetration_peak",
        "penetration_switch",
        "quake",
        "N",
        "N60",
        "R_eff",
        "r_p",
        "push_resistance",
        "end_velocity",
        "clearance",
        "ledger_input",
        "ledger_kinetic",
        "ledger_strain",
        "ledger_slip",
        "ledger_damping",
        "ledger_wall_work",
        "ledger_confinement_work",
        "ledger_residual",
        "steps",
        "wall_seconds",
    ]);
    let opt = |x: Option<f64>| x.map_or(String::new(), |v| format!("{v}"));
    for r in results {
        for b in &r.summary.blows {
            let l = &b.ledger;
            let _ = w.write_record([
                r.case.index.to_string(),
                r.case.point.to_string(),
                r.case.seed.to_string(),
                b.blow.to_string(),
                b.eta_d.to_string(),
                b.rod_length.to_string(),
                b.confinement.to_string(),
                b.rod_mass.to_string(),
                b.f_max.to_string(),
                b.t_max.to_string(),
                b.walls.name().to_string(),
                opt(b.t_switch),
                b.t_eq.to_string(),
                end_name(b),
                b.seating_sink.to_string(),
                b.w_h.to_string(),
                b.u_r.to_string(),
                b.e_blow.to_string(),
                b.e_blow_switch.to_string(),
                b.er.to_string(),
                b.penetration.to_string(),
                b.penetration_peak.to_string(),
                b.penetration_switch.to_string(),
                b.quake.to_string(),
                opt(b.n),
                opt(b.n60),
                opt(b.r_eff),
                opt(b.r_p),
                b.push_resistance.to_string(),
                b.end_velocity.to_string(),
                b.clearance.to_string(),
                l.input.to_string(),
                l.kinetic.to_string(),
                l.strain.to_string(),
                l.slip.to_string(),
                l.damping.to_string(),
                l.wall_work.to_string(),
                l.confinement_work.to_string(),
                l.residual.to_string(),
                b.steps.to_string(),
                b.wall_seconds.to_string(),
            ]);
        }
    }
    stats::csv_text(w)
}

fn end_name(b: &BlowResult) -> String {
    serde_json::to_value(b.end)
        .ok()
        .and_then(|v| v.as_str().map(str::to_string))
        .unwrap_or_default()
}

/// The study summary: every case, its counted sequence, the sweep points' statistics and
/// the verdicts.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct StudySummary {
    /// [`FORMAT`] when written: `report` refuses another.
    #[serde(default)]
    pub format: u32,
    pub preset: String,
    pub cases: Vec<CaseResult>,
    /// Each case's counted sequence, in case order (seeds.csv).
    #[serde(default)]
    pub seeds: Vec<SeedRow>,
    /// Each sweep point over its complete seeds.
    #[serde(default)]
    pub points: Vec<PointStats>,
    #[serde(default)]
    pub verdicts: Verdicts,
}

impl StudySummary {
    /// The summary of finished cases.
    pub fn of(preset: &str, results: Vec<CaseResult>) -> StudySummary {
        let seeds = seed_rows(&results);
        StudySummary {
            format: FORMAT,
            preset: preset.into(),
            points: points(&seeds),
            verdicts: verdicts(&seeds),
            seeds,
            cases: results,
        }
    }

    /// Read `DIR/summary.json`, refusing a study of another results format by name.
    pub fn read(dir: &Path) -> anyhow::Result<StudySummary> {
        let path = dir.join("summary.json");
        let text = std::fs::read_to_string(&path)
            .map_err(|e| anyhow::anyhow!("cannot read {}: {e}", path.display()))?;
        let v: serde_json::Value = serde_json::from_str(&text)
            .map_err(|e| anyhow::anyhow!("{} is not a study summary: {e}", path.display()))?;
        let format = v.get("format").and_then(|f| f.as_u64()).unwrap_or(0);
        anyhow::ensure!(
            format == FORMAT as u64,
            "{} is of results format {format}, this spt-vcc reads {FORMAT} (a case's N now \
             comes from its counted sequence of blows): collect it again with `study --collect`, \
             or run its cases again if their files are of the old format too",
            path.display()
        );
        serde_json::from_value(v)
            .map_err(|e| anyhow::anyhow!("{} is not a study summary: {e}", path.display()))
    }
}

/// Write results.csv, seeds.csv, cases.csv, verdicts.json, summary.json, timing.csv and the
/// plots from finished cases; returns the files written, the time per phase that timing.csv
/// holds, and the summary.
pub fn collect(
    dir: &Path,
    preset: &str,
    results: Vec<CaseResult>,
    hammer_energy: f64,
) -> anyhow::Result<(Vec<PathBuf>, Vec<PhaseTime>, StudySummary)> {
    anyhow::ensure!(
        !results.is_empty(),
        "no finished cases in {}",
        dir.join("cases").display()
    );
    let write = |name: &str, text: String| -> anyhow::Result<PathBuf> {
        let path = dir.join(name);
        // The error names the path.
        crate::protocol::summary::write_atomic(&path, text.as_bytes())?;
        Ok(path)
    };
    let mut written = vec![write("results.csv", csv(&results))?];
    let times = study_times(dir, &results)?;
    let summary = StudySummary::of(preset, results);
    written.push(write("seeds.csv", seeds_csv(&summary.seeds))?);
    written.push(write("cases.csv", cases_csv(&summary.points))?);
    write_json(&dir.join("verdicts.json"), &summary.verdicts)?;
    written.push(dir.join("verdicts.json"));
    write_json(&dir.join("summary.json"), &summary)?;
    written.push(dir.join("summary.json"));
    written.push(write("timing.csv", timing_csv(&times))?);
    if let Some(o) = crate::run::overburden::analyse(&summary) {
        let files = [
            dir.join("overburden.json"),
            dir.join("fig5_N60_vs_confinement.svg"),
            dir.join("fig5b_N1_60.svg"),
        ];
        write_json(&files[0], &o)?;
        crate::run::overburden::plot_n60(&files[1], &o)?;
        crate::run::overburden::plot_n1_60(&files[2], &o)?;
        written.extend(files);
    }
    written.extend(figures_of(dir, &summary, hammer_energy)?);
    Ok((written, times, summary))
}

/// The paper's figures of a study (those its sweep has axes for) and its penetrogram.
fn figures_of(dir: &Path, s: &StudySummary, hammer_energy: f64) -> anyhow::Result<Vec<PathBuf>> {
    let pts = &s.points;
    let mut written = Vec::new();
    let distinct = |f: fn(&PointStats) -> f64| distinct(pts, f);
    // A point's value and interval as an error bar at x.
    let bars = |x: &dyn Fn(&PointStats) -> Option<f64>,
                y: &dyn Fn(&PointStats) -> Option<Stats>,
                scale: f64|
     -> Vec<Bar> {
        pts.iter()
            .filter_map(|p| {
                let (x, s) = (x(p)?, y(p)?);
                let (lo, hi) = s.ci95.unwrap_or((s.mean, s.mean));
                Some(Bar {
                    x,
                    y: s.mean / scale,
                    lo: lo / scale,
                    hi: hi / scale,
                })
            })
            .collect()
    };
    let er = |p: &PointStats| p.get("ER").map(|s| s.mean);
    let len = |p: &PointStats| Some(p.rod_length);
    if distinct(|p| p.eta_d) > 1 {
        let path = dir.join("fig3_N_vs_ER.svg");
        plot(
            &path,
            "Fig. 3: blow count against energy ratio (geometric mean, 95 % interval over seeds)",
            "ER",
            "blow count",
            &[
                ("N", bars(&er, &|p| p.get("N"), 1.0)),
                ("N60", bars(&er, &|p| p.get("N60"), 1.0)),
            ],
        )?;
        written.push(path);
    }
    if distinct(|p| p.rod_length) > 1 {
        let path = dir.join("fig4a_energy_vs_l.svg");
        plot(
            &path,
            "Fig. 4a: energies / m_h g h against rod length (mean, 95 % interval)",
            "rod length l (m)",
            "energy / m_h g h",
            &[
                ("W_H", bars(&len, &|p| p.get("W_H"), hammer_energy)),
                ("U_R", bars(&len, &|p| p.get("U_R"), hammer_energy)),
                ("E_blow", bars(&len, &|p| p.get("E_blow"), hammer_energy)),
            ],
        )?;
        written.push(path);
        let path = dir.join("fig4b_N_vs_l.svg");
        plot(
            &path,
            "Fig. 4b: blow count against rod length (geometric mean, 95 % interval)",
            "rod length l (m)",
            "blow count",
            &[
                ("N", bars(&len, &|p| p.get("N"), 1.0)),
                ("N60", bars(&len, &|p| p.get("N60"), 1.0)),
            ],
        )?;
        written.push(path);
    }
    let path = dir.join("fig_sequence.svg");
    penetrogram(&path, s)?;
    written.push(path);
    Ok(written)
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn cases_run_each_point_over_the_seeds_and_keep_their_key_when_seeds_are_added() {
        let mut p = Preset::from_toml_str(
            "name = \"t\"\n[rod]\n[install]\n[hammer]\n[blow]\n[sweep]\neta_d = [0.7, 1.0]\nseeds = [4, 5]\n",
            "x",
            &[],
        )
        .unwrap();
        let c = cases(&p);
        let key: Vec<(usize, f64, u64)> = c.iter().map(|c| (c.point, c.eta_d, c.seed)).collect();
        assert_eq!(
            key,
            vec![(0, 0.7, 4), (0, 0.7, 5), (1, 1.0, 4), (1, 1.0, 5)]
        );
        assert!(c.iter().enumerate().all(|(k, c)| c.index == k));
        assert_eq!(c[2].key(), "eta1-l10-seed4");
        // A third seed moves every index but no key, and no case's physics.
        let hash = |p: &Preset, c: &Case| {
            let mut q = p.clone();
            q.seed = c.seed;
            q.blow.as_mut().unwrap().eta_d = c.eta_d;
            q.case_hash()
        };
        let mut more = p.clone();
        more.sweep.as_mut().unwrap().seeds.push(6);
        let c3 = cases(&more);
        let same = c3.iter().find(|x| x.same_as(&c[2])).unwrap();
        assert_ne!(same.index, c[2].index);
        assert_eq!(
            case_file(Path::new("d"), same),
            case_file(Path::new("d"), &c[2])
        );
        assert_eq!(hash(&more, same), hash(&p, &c[2]));
        p.sweep.as_mut().unwrap().seeds.clear();
        assert!(cases(&p).iter().all(|c| c.seed == p.seed));
    }

    fn blow(k: u32, set: f64, er: f64) -> BlowResult {
        BlowResult {
            blow: k,
            penetration: set,
            penetration_peak: 2.0 * set,
            er,
            e_blow: 100.0 * er,
            w_h: 90.0 * er,
            u_r: 10.0 * er,
            r_p: Some(2.0 * 100.0 * er / (3.0 * set)),
            er_top: 0.9 * er,
            e_soil: 80.0 * er,
            ..BlowResult::blank()
        }
    }

    /// A case file keeps its case under another blows' overlap cap unless a cap stopped it
    /// or its contacts reached the new, lower cap; files from before the case key left the
    /// cap out are read by their old hash.
    #[test]
    fn a_case_file_stands_under_another_blows_cap_unless_a_cap_could_have_acted() {
        let preset = |cap: &str| {
            Preset::from_toml_str(
                &format!("name = \"t\"\n[rod]\n[install]\n[hammer]\n[blow]\n{cap}\n"),
                "x",
                &[],
            )
            .unwrap()
        };
        let (general, raised) = (preset(""), preset("overlap_cap = 0.15"));
        let tmp = tempfile::tempdir().unwrap();
        let case = cases(&general).remove(0);
        let write = |hash: String, cap: Option<f64>, reached: f64, failure: Option<&str>| {
            let mut b = blow(1, 0.004, 0.4);
            b.max_overlap = reached;
            let mut summary = Summary {
                format: FORMAT,
                blows: vec![b],
                ..Default::default()
            };
            summary.run.failure = failure.map(String::from);
            let r = CaseResult {
                case: case.clone(),
                preset_hash: hash,
                blow_overlap_cap: cap,
                summary,
            };
            write_case(tmp.path(), &r).unwrap();
        };
        let sort = |p: &Preset| {
            let inv = inventory(tmp.path(), &[(case.clone(), CaseKey::of(p))]).unwrap();
            (inv.done.len(), inv.missing.len(), inv.foreign.len())
        };
        let (g, r) = (CaseKey::of(&general), CaseKey::of(&raised));
        assert_eq!((g.hash == r.hash, r.blow_cap), (true, 0.15));
        // Finished under the general 0.1 (a file of before, no cap recorded): stands at 0.15.
        write(general.case_hash_with_cap(), None, 0.0, None);
        assert_eq!(sort(&raised), (1, 0, 0));
        // Stopped at the 0.1 cap: runs again under 0.15, stands under 0.1.
        write(
            g.hash.clone(),
            Some(0.1),
            0.1,
            Some("contact overlap exceeds the cap"),
        );
        assert_eq!(sort(&raised), (0, 1, 0));
        assert_eq!(sort(&general), (1, 0, 0));
        // Finished under 0.15: stands under 0.1 only if its contacts stayed below 0.1.
        write(r.hash.clone(), Some(0.15), 0.08, None);
        assert_eq!(sort(&general), (1, 0, 0));
        write(r.hash.clone(), Some(0.15), 0.12, None);
        assert_eq!(sort(&general), (0, 1, 0));
        write(r.hash.clone(), Some(0.15), 0.0, None);
        assert_eq!(sort(&general), (0, 1, 0));
        // A file of before from the raised preset: its old hash holds the cap.
        write(raised.case_hash_with_cap(), None, 0.12, None);
        assert_eq!(sort(&raised), (1, 0, 0));
        assert_eq!(sort(&general), (0, 0, 1));
    }

    /// A case of four blows counted from the second: seeds.csv and cases.csv hold the
    /// counted sequence, computed by hand here.
    #[test]
    fn a_counted_sequence_reaches_seeds_csv_and_cases_csv_as_computed_by_hand() {
        let sets = [[0.004, 0.008, 0.009, 0.007], [0.003, 0.006, 0.010, 0.008]];
        let results: Vec<CaseResult> = sets
            .iter()
            .enumerate()
            .map(|(k, s)| {
                let blows: Vec<BlowResult> = s
                    .iter()
                    .enumerate()
                    .map(|(b, &x)| blow(b as u32 + 1, x, 0.4))
                    .collect();
                CaseResult {
                    case: Case {
                        index: k,
                        point: 0,
                        eta_d: 1.0,
                        rod_length: 10.0,
                        confinement: None,
                        seed: k as u64 + 1,
                    },
                    preset_hash: String::new(),
                    blow_overlap_cap: None,
                    summary: Summary {
                        format: FORMAT,
                        sequence: Some(Sequence::of(&blows, 2, 4, None)),
                        blows,
                        ..Default::default()
                    },
                }
            })
            .collect();
        let s = StudySummary::of("t", results);
        // Seed 1: S = 8 + 9 + 7 = 24 mm over 3 blows, N = 0.9/0.024 = 37.5; seed 2: 24 mm too.
        let seq = &s.seeds[0].sequence;
        assert!((seq.counted_set - 0.024).abs() < 1e-15);
        assert!((seq.n.unwrap() - 37.5).abs() < 1e-9);
        assert!((seq.n60.unwrap() - 37.5 * 0.4 / 0.6).abs() < 1e-9);
        assert!((seq.r_eff.unwrap() - 3.0 * 40.0 / 0.024).abs() < 1e-6);
        assert!(seq.complete && seq.blows_counted == 3);
        // The field's normalisation: er_top = 0.36 on every blow, e_soil = 32 J.
        assert!((seq.n60_top.unwrap() - 37.5 * 0.36 / 0.6).abs() < 1e-9);
        assert!((seq.er_top - 0.36).abs() < 1e-15 && (seq.e_soil - 32.0).abs() < 1e-12);
        let csv = seeds_csv(&s.seeds);
        let head: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
        assert_eq!(
            head,
            "point,seed,eta_d,rod_length,confinement,blows_counted,counted_set,N,ER,N60,W_H,U_R,E_blow,r_eff,r_p,er_top,n60_top,e_soil,er_first,complete"
                .split(',')
                .collect::<Vec<_>>()
        );
        let cases = cases_csv(&s.points);
        let mut lines = cases.lines();
        let head: Vec<&str> = lines.next().unwrap().split(',').collect();
        let row: Vec<&str> = lines.next().unwrap().split(',').collect();
        let col = |name: &str| row[head.iter().position(|h| *h == name).unwrap()];
        assert_eq!(head[0], "point");
        assert_eq!(col("n_seeds"), "2");
        // Both seeds give N = 37.5: a geometric mean of 37.5 with no spread.
        let g: f64 = col("N_gmean").parse().unwrap();
        assert!((g - 37.5).abs() < 1e-9, "{g}");
        assert_eq!(col("N_lnsd").parse::<f64>().unwrap(), 0.0);
        // One seed cut short leaves the other alone, with no spread columns.
        let mut short = s.cases.clone();
        short[1].summary.blows.truncate(2);
        let b = short[1].summary.blows.clone();
        short[1].summary.sequence = Some(Sequence::of(&b, 2, 4, None));
        let s2 = StudySummary::of("t", short);
        assert!(!s2.seeds[1].sequence.complete);
        assert_eq!(s2.points[0].seeds, vec![1]);
        assert_eq!(s2.points[0].incomplete.len(), 1);
        let csv = cases_csv(&s2.points);
        let row: Vec<&str> = csv.lines().nth(1).unwrap().split(',').collect();
        assert_eq!(row[4], "1");
        assert_eq!(row[6], "", "one seed has no spread: {csv}");
    }
}
