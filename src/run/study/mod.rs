//! Studies: a preset's `[sweep]` expands into sweep points (confinements × rod lengths × η_d
//! values), each run once per seed (`[sweep] seeds`), from its own specimen and installation:
//! one per (confinement, seed), a [`Specimen`]. A case is one (sweep point, seed); `study
//! --case K` runs one into `DIR/cases/case-K.json`; `study --collect DIR` checks that every
//! case is there and merges them into `results.csv` (a row per case and blow), `cases.csv` (a
//! row per sweep point: mean, standard deviation and 95 % interval over the seeds),
//! `summary.json` and the paper's plots with error bars (Fig. 3: N, N60 vs ER; Fig. 4a: W_H,
//! U_R, E_blow over m_h g h vs l; Fig. 4b: N, N60 vs l), and for a confinement sweep the
//! overburden fit ([`crate::run::overburden`]: `overburden.json`, Fig. 5). A plain `study` runs
//! every case that way in one process.

use crate::model::preset::Preset;
use crate::protocol::events::{BlowEnd, BlowResult};
use crate::protocol::summary::write_json;
use crate::protocol::summary::Summary;
use plotters::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

mod figures;
mod report;
mod schedule;
mod stats;
mod timing;

use figures::{plot, Bar};
use report::distinct;
pub use report::{case_table, markdown};
pub use schedule::Schedule;
pub use stats::{cases_csv, points, t95, PointStats, Stats, CASE_QUANTITIES};
pub use timing::{phase_times, specimen_file, study_times, timing_csv, timing_table, PhaseTime};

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
    /// [`Preset::hash`] of the case's preset: a case file from another preset is refused.
    #[serde(default)]
    pub preset_hash: String,
    pub summary: Summary,
}

pub fn case_file(dir: &Path, k: usize) -> PathBuf {
    dir.join("cases").join(format!("case-{k}.json"))
}

pub fn write_case(dir: &Path, r: &CaseResult) -> std::io::Result<()> {
    std::fs::create_dir_all(dir.join("cases"))?;
    write_json(&case_file(dir, r.case.index), r)
}

/// Read every `cases/case-*.json` under `dir`, in case order.
pub fn read_cases(dir: &Path) -> anyhow::Result<Vec<CaseResult>> {
    let mut out = Vec::new();
    let cases = dir.join("cases");
    for e in std::fs::read_dir(&cases).map_err(|e| anyhow::anyhow!("{}: {e}", cases.display()))? {
        let path = e?.path();
        if path.extension().is_some_and(|x| x == "json") {
            let text = std::fs::read_to_string(&path)?;
            let r: CaseResult = serde_json::from_str(&text)
                .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
            out.push(r);
        }
    }
    out.sort_by_key(|r| r.case.index);
    Ok(out)
}

/// What `--collect` finds against what the study expects.
#[derive(Debug, Default)]
pub struct Inventory {
    /// Finished cases whose case and preset hash match, in case order.
    pub done: Vec<CaseResult>,
    /// Cases with no file.
    pub missing: Vec<Case>,
    /// Files whose case or preset hash differ from the study's (with the reason).
    pub foreign: Vec<(PathBuf, String)>,
}

impl Inventory {
    /// The foreign files, one indented line each with its reason.
    pub fn foreign_list(&self) -> String {
        self.foreign
            .iter()
            .map(|(f, why)| format!("  {}: {why}", f.display()))
            .collect::<Vec<_>>()
            .join("\n")
    }
}

/// Sort the files of `dir` against the expected cases and their preset hashes.
pub fn inventory(dir: &Path, expected: &[(Case, String)]) -> anyhow::Result<Inventory> {
    let mut inv = Inventory::default();
    for (case, hash) in expected {
        let path = case_file(dir, case.index);
        let text = match std::fs::read_to_string(&path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                inv.missing.push(case.clone());
                continue;
            }
            Err(e) => anyhow::bail!("{}: {e}", path.display()),
        };
        let r: CaseResult = match serde_json::from_str(&text) {
            Ok(r) => r,
            Err(e) => {
                inv.foreign.push((path, format!("unreadable: {e}")));
                continue;
            }
        };
        if r.case != *case {
            inv.foreign.push((
                path,
                format!(
                    "holds {}, the study expects {}",
                    r.case.label(),
                    case.label()
                ),
            ));
        } else if r.preset_hash != *hash {
            inv.foreign.push((
                path,
                "was made from a different preset (hash mismatch)".into(),
            ));
        } else {
            inv.done.push(r);
        }
    }
    Ok(inv)
}

/// One row per (case, blow).
pub fn csv(results: &[CaseResult]) -> String {
    let mut s = String::from(
        "case,point,seed,blow,eta_d,rod_length,confinement,rod_mass,F_max,t_max,walls,t_switch,t_eq,end,seating_sink,W_H,U_R,E_blow,E_blow_switch,ER,\
penetration,penetration_peak,penetration_switch,N,N60,R_eff,push_resistance,end_velocity,\
ledger_input,ledger_kinetic,ledger_strain,ledger_slip,ledger_damping,ledger_wall_work,ledger_confinement_work,ledger_residual,steps,wall_seconds\n",
    );
    let opt = |x: Option<f64>| x.map_or(String::new(), |v| format!("{v}"));
    for r in results {
        for b in &r.summary.blows {
            let l = &b.ledger;
            let row: Vec<String> = vec![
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
                opt(b.n),
                opt(b.n60),
                opt(b.r_eff),
                b.push_resistance.to_string(),
                b.end_velocity.to_string(),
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
            ];
            s += &row.join(",");
            s.push('\n');
        }
    }
    s
}

fn end_name(b: &BlowResult) -> String {
    serde_json::to_value(b.end)
        .ok()
        .and_then(|v| v.as_str().map(str::to_string))
        .unwrap_or_default()
}

/// The study summary: every case, their first blows and the sweep points' statistics.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct StudySummary {
    pub preset: String,
    pub cases: Vec<CaseResult>,
    /// First blow of each case, in case order.
    pub blows: Vec<BlowResult>,
    /// Each sweep point over its seeds.
    #[serde(default)]
    pub points: Vec<PointStats>,
}

/// Write results.csv, cases.csv, summary.json, timing.csv and the plots from finished
/// cases; returns the files written and the time per phase that timing.csv holds.
pub fn collect(
    dir: &Path,
    preset: &str,
    results: Vec<CaseResult>,
    hammer_energy: f64,
) -> anyhow::Result<(Vec<PathBuf>, Vec<PhaseTime>)> {
    anyhow::ensure!(
        !results.is_empty(),
        "no finished cases in {}",
        dir.join("cases").display()
    );
    std::fs::write(dir.join("results.csv"), csv(&results))?;
    let pts = points(&results);
    std::fs::write(dir.join("cases.csv"), cases_csv(&pts))?;
    let first: Vec<BlowResult> = results
        .iter()
        .filter_map(|r| r.summary.blows.first().cloned())
        .collect();
    let summary = StudySummary {
        preset: preset.into(),
        cases: results.clone(),
        blows: first,
        points: pts.clone(),
    };
    write_json(&dir.join("summary.json"), &summary)?;
    let times = study_times(dir, &results)?;
    std::fs::write(dir.join("timing.csv"), timing_csv(&times))?;
    let mut written = vec![
        dir.join("results.csv"),
        dir.join("cases.csv"),
        dir.join("summary.json"),
        dir.join("timing.csv"),
    ];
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
    let distinct = |f: fn(&PointStats) -> f64| distinct(&pts, f);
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
            "Fig. 3: blow count against energy ratio (mean, 95 % interval over seeds)",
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
                ("W_H", bars(&len, &|p| p.w_h, hammer_energy)),
                ("U_R", bars(&len, &|p| p.u_r, hammer_energy)),
                ("E_blow", bars(&len, &|p| p.get("E_blow"), hammer_energy)),
            ],
        )?;
        written.push(path);
        let path = dir.join("fig4b_N_vs_l.svg");
        plot(
            &path,
            "Fig. 4b: blow count against rod length (mean, 95 % interval)",
            "rod length l (m)",
            "blow count",
            &[
                ("N", bars(&len, &|p| p.get("N"), 1.0)),
                ("N60", bars(&len, &|p| p.get("N60"), 1.0)),
            ],
        )?;
        written.push(path);
    }
    Ok((written, times))
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn stats_match_a_hand_computation() {
        // 2, 4, 9: mean 5, deviations −3, −1, 4, variance (9 + 1 + 16)/2 = 13,
        // half-width t(2) √13/√3 = 4.303 · 2.0817 = 8.9574.
        let s = Stats::of(&[2.0, 4.0, 9.0]).unwrap();
        assert_eq!(s.n, 3);
        assert!((s.mean - 5.0).abs() < 1e-12);
        assert!((s.sd.unwrap() - 13f64.sqrt()).abs() < 1e-12);
        let (lo, hi) = s.ci95.unwrap();
        let half = 4.303 * 13f64.sqrt() / 3f64.sqrt();
        assert!((hi - 5.0 - half).abs() < 1e-9 && (5.0 - lo - half).abs() < 1e-9);
        assert!((half - 8.9574).abs() < 1e-3);
        // One value: a mean, no spread, no interval.
        let one = Stats::of(&[7.0]).unwrap();
        assert_eq!((one.mean, one.sd, one.ci95), (7.0, None, None));
        assert!(Stats::of(&[]).is_none());
    }

    #[test]
    fn t_quantiles_join_the_normal_limit() {
        assert_eq!(t95(2), 4.303);
        // Beyond the table the expansion continues it smoothly (t(31) < t(30)) and tends to z.
        assert!(t95(31) < t95(30) && (t95(31) - 2.0395).abs() < 1e-3);
        assert!((t95(10_000) - 1.96).abs() < 1e-3);
    }

    #[test]
    fn cases_run_each_point_over_the_seeds_and_csv_leaves_one_seed_blank() {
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
        p.sweep.as_mut().unwrap().seeds.clear();
        assert!(cases(&p).iter().all(|c| c.seed == p.seed));
        let pt = PointStats {
            point: 0,
            eta_d: 1.0,
            rod_length: 10.0,
            confinement: 100e3,
            seeds: vec![1],
            stats: vec![Stats::of(&[3.0]); CASE_QUANTITIES.len()],
            w_h: None,
            u_r: None,
        };
        let csv = cases_csv(&[pt]);
        let row = csv.lines().nth(1).unwrap();
        assert!(row.starts_with("0,1,10,100000,1,3,,,,3,,,"), "{row}");
        assert_eq!(
            csv.lines().next().unwrap().split(',').count(),
            row.split(',').count()
        );
    }
}
