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
use crate::protocol::summary::Summary;
use crate::sinks::output::write_json;
use plotters::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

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

/// Two-sided 95 % quantile of Student's t with `dof` degrees of freedom: a table to 30,
/// Cornish–Fisher's expansion beyond (off by less than 1e-3 there). A table rather than a
/// statistics crate: this is the one number the study needs.
pub fn t95(dof: usize) -> f64 {
    const T: [f64; 30] = [
        12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160,
        2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056,
        2.052, 2.048, 2.045, 2.042,
    ];
    match dof {
        0 => f64::NAN,
        1..=30 => T[dof - 1],
        _ => {
            let (z, n) = (1.959_964f64, dof as f64);
            z + (z.powi(3) + z) / (4.0 * n)
                + (5.0 * z.powi(5) + 16.0 * z.powi(3) + 3.0 * z) / (96.0 * n * n)
        }
    }
}

/// Mean, sample standard deviation and 95 % interval (Student t, n − 1 dof) of a sample.
/// With one value the deviation and the interval are None, not zero.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Stats {
    pub n: usize,
    pub mean: f64,
    pub sd: Option<f64>,
    pub ci95: Option<(f64, f64)>,
}

impl Stats {
    pub fn of(x: &[f64]) -> Option<Stats> {
        let n = x.len();
        if n == 0 {
            return None;
        }
        let mean = x.iter().sum::<f64>() / n as f64;
        if n == 1 {
            return Some(Stats {
                n,
                mean,
                sd: None,
                ci95: None,
            });
        }
        let var = x.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
        let sd = var.sqrt();
        let half = t95(n - 1) * sd / (n as f64).sqrt();
        Some(Stats {
            n,
            mean,
            sd: Some(sd),
            ci95: Some((mean - half, mean + half)),
        })
    }

    /// Half-width of the interval over the mean (None with one value).
    pub fn relative_half_width(&self) -> Option<f64> {
        self.ci95.map(|(lo, hi)| 0.5 * (hi - lo) / self.mean.abs())
    }
}

/// The quantities `cases.csv` gives statistics of, with their column prefixes.
pub const CASE_QUANTITIES: [&str; 6] = ["N", "N60", "ER", "penetration", "E_blow", "r_eff"];

fn case_quantity(b: &BlowResult, q: usize) -> Option<f64> {
    match q {
        0 => b.n,
        1 => b.n60,
        2 => Some(b.er),
        3 => Some(b.penetration),
        4 => Some(b.e_blow),
        _ => b.r_eff,
    }
}

/// A sweep point over its seeds (from each seed's first blow).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PointStats {
    pub point: usize,
    pub eta_d: f64,
    pub rod_length: f64,
    /// The specimens' confinement σ', Pa.
    #[serde(default)]
    pub confinement: f64,
    pub seeds: Vec<u64>,
    /// In the order of [`CASE_QUANTITIES`].
    pub stats: Vec<Option<Stats>>,
    /// W_H and U_R (for Fig. 4a).
    pub w_h: Option<Stats>,
    pub u_r: Option<Stats>,
}

impl PointStats {
    pub fn get(&self, name: &str) -> Option<Stats> {
        let k = CASE_QUANTITIES.iter().position(|q| *q == name)?;
        self.stats[k]
    }
}

/// Group finished cases by sweep point (in point order).
pub fn points(results: &[CaseResult]) -> Vec<PointStats> {
    let mut ids: Vec<usize> = results.iter().map(|r| r.case.point).collect();
    ids.sort_unstable();
    ids.dedup();
    ids.iter()
        .map(|&pt| {
            let rs: Vec<&CaseResult> = results.iter().filter(|r| r.case.point == pt).collect();
            let first: Vec<&BlowResult> =
                rs.iter().filter_map(|r| r.summary.blows.first()).collect();
            let stat = |f: &dyn Fn(&BlowResult) -> Option<f64>| {
                Stats::of(&first.iter().filter_map(|b| f(b)).collect::<Vec<_>>())
            };
            PointStats {
                point: pt,
                eta_d: rs[0].case.eta_d,
                rod_length: rs[0].case.rod_length,
                confinement: first.first().map_or(0.0, |b| b.confinement),
                seeds: rs.iter().map(|r| r.case.seed).collect(),
                stats: (0..CASE_QUANTITIES.len())
                    .map(|q| stat(&|b| case_quantity(b, q)))
                    .collect(),
                w_h: stat(&|b| Some(b.w_h)),
                u_r: stat(&|b| Some(b.u_r)),
            }
        })
        .collect()
}

/// One row per sweep point: `case,eta_d,rod_length,confinement,n_seeds`, then for each of
/// [`CASE_QUANTITIES`] its mean, sd and 95 % interval (empty where one seed gives none).
pub fn cases_csv(points: &[PointStats]) -> String {
    let mut s = String::from("case,eta_d,rod_length,confinement,n_seeds");
    for q in CASE_QUANTITIES {
        s += &format!(",{q}_mean,{q}_sd,{q}_ci95_low,{q}_ci95_high");
    }
    s.push('\n');
    for p in points {
        s += &format!(
            "{},{},{},{},{}",
            p.point,
            p.eta_d,
            p.rod_length,
            p.confinement,
            p.seeds.len()
        );
        for st in &p.stats {
            match st {
                Some(st) => {
                    let o = |x: Option<f64>| x.map_or(String::new(), |v| v.to_string());
                    s += &format!(
                        ",{},{},{},{}",
                        st.mean,
                        o(st.sd),
                        o(st.ci95.map(|c| c.0)),
                        o(st.ci95.map(|c| c.1))
                    );
                }
                None => s += ",,,,",
            }
        }
        s.push('\n');
    }
    s
}

/// A Markdown report of a collected study: a table of the sweep points (mean ± half-width
/// of the 95 % interval over the seeds), the seed scatter of the settled set, and, for a
/// rod-length sweep, N60 at the longest rod over N60 at the shortest with its interval
/// (paired by seed: both lengths share each seed's specimen).
pub fn markdown(s: &StudySummary) -> String {
    let pm = |st: Option<Stats>, scale: f64, digits: usize| match st {
        Some(st) => match st.ci95 {
            Some((lo, hi)) => format!(
                "{:.d$} ± {:.d$}",
                st.mean * scale,
                0.5 * (hi - lo) * scale,
                d = digits
            ),
            None => format!("{:.d$}", st.mean * scale, d = digits),
        },
        None => "–".into(),
    };
    let swept = distinct(&s.points, |p| p.confinement) > 1;
    let mut out = String::from(if swept {
        "| σ' (kPa) | η_d | l (m) | seeds | ER | Δρ (mm) | N | N60 | E_blow (J) | R_eff (kN) | Δρ scatter |\n|---|---|---|---|---|---|---|---|---|---|---|\n"
    } else {
        "| η_d | l (m) | seeds | ER | Δρ (mm) | N | N60 | E_blow (J) | R_eff (kN) | Δρ scatter |\n|---|---|---|---|---|---|---|---|---|---|\n"
    });
    for p in &s.points {
        if swept {
            out += &format!("| {} ", p.confinement / 1e3);
        }
        let scatter = p
            .get("penetration")
            .and_then(|st| st.sd.map(|sd| 1.96 * sd / ((st.n as f64).sqrt() * st.mean)));
        out += &format!(
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |\n",
            p.eta_d,
            p.rod_length,
            p.seeds.len(),
            pm(p.get("ER"), 1.0, 3),
            pm(p.get("penetration"), 1e3, 2),
            pm(p.get("N"), 1.0, 1),
            pm(p.get("N60"), 1.0, 1),
            pm(p.get("E_blow"), 1.0, 1),
            pm(p.get("r_eff"), 1e-3, 1),
            scatter.map_or("–".into(), |x| format!("{:.0} %", 100.0 * x)),
        );
    }
    let mut lens: Vec<f64> = s.points.iter().map(|p| p.rod_length).collect();
    lens.sort_by(f64::total_cmp);
    lens.dedup();
    if let (Some(&short), Some(&long)) = (lens.first(), lens.last()) {
        if lens.len() > 1 {
            let n60 = |l: f64, seed: u64| {
                s.cases
                    .iter()
                    .find(|c| c.case.rod_length == l && c.case.seed == seed)
                    .and_then(|c| c.summary.blows.first().and_then(|b| b.n60))
            };
            let mut seeds: Vec<u64> = s.cases.iter().map(|c| c.case.seed).collect();
            seeds.sort_unstable();
            seeds.dedup();
            let ratios: Vec<f64> = seeds
                .iter()
                .filter_map(|&seed| Some(n60(long, seed)? / n60(short, seed)?))
                .collect();
            out += &format!(
                "\nN60({long} m) / N60({short} m), per seed and paired: {}\n",
                pm(Stats::of(&ratios), 1.0, 2)
            );
        }
    }
    if let Some(o) = crate::run::overburden::analyse(s) {
        out += &crate::run::overburden::markdown(&o);
    }
    out
}

/// How many distinct values `f` takes over the points.
fn distinct(pts: &[PointStats], f: fn(&PointStats) -> f64) -> usize {
    let mut v: Vec<f64> = pts.iter().map(f).collect();
    v.sort_by(f64::total_cmp);
    v.dedup();
    v.len()
}

/// Each case's first blow: how the protocol reached its set (the deepest point, the switch,
/// the end and when) and where the energy went (the servo walls' work beside a pressure
/// boundary's, the ledger's residual).
pub fn case_table(s: &StudySummary) -> String {
    let swept = s.cases.iter().any(|c| c.case.confinement.is_some());
    let mut out = String::from(if swept { "\n| σ' (kPa) " } else { "\n" });
    out += "| η_d | l (m) | seed | seating sink (mm) | deepest (mm) | Δρ (mm) | t_switch (ms) | end | t_eq (ms) | E_blow (J) | wall work (J) | confinement work (J) | residual / E_blow |\n";
    out += if swept { "|---" } else { "" };
    out += "|---|---|---|---|---|---|---|---|---|---|---|---|---|\n";
    for c in &s.cases {
        let Some(b) = c.summary.blows.first() else {
            continue;
        };
        if let Some(sigma) = c.case.confinement {
            out += &format!("| {} ", sigma / 1e3);
        }
        let end = match b.end {
            BlowEnd::Rest => "rest",
            BlowEnd::MaxDuration => "max_duration",
            BlowEnd::Cancelled => "cancelled",
        };
        out += &format!(
            "| {} | {} | {} | {:.2} | {:.2} | {:.2} | {} | {} | {:.1} | {:.1} | {:.1} | {:.1} | {:.1e} |\n",
            c.case.eta_d,
            c.case.rod_length,
            c.case.seed,
            b.seating_sink * 1e3,
            b.penetration_peak * 1e3,
            b.penetration * 1e3,
            b.t_switch.map_or("–".into(), |t| format!("{:.1}", t * 1e3)),
            end,
            b.t_eq * 1e3,
            b.e_blow,
            b.ledger.wall_work,
            b.ledger.confinement_work,
            b.ledger.residual / b.e_blow,
        );
    }
    out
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

/// Write results.csv, cases.csv, summary.json and the plots from finished cases.
pub fn collect(
    dir: &Path,
    preset: &str,
    results: Vec<CaseResult>,
    hammer_energy: f64,
) -> anyhow::Result<Vec<PathBuf>> {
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
    let mut written = vec![
        dir.join("results.csv"),
        dir.join("cases.csv"),
        dir.join("summary.json"),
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
    Ok(written)
}

/// A plotting backend's error as an anyhow error (the figures of a study and of the
/// overburden fit).
pub(super) fn plot_error<E: std::fmt::Display>(e: E) -> anyhow::Error {
    anyhow::anyhow!("{e}")
}

/// A mean with its interval, at x.
#[derive(Debug, Clone, Copy)]
struct Bar {
    x: f64,
    y: f64,
    lo: f64,
    hi: f64,
}

/// Lines through the means, with markers and 95 % error bars, of several series.
fn plot(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[(&str, Vec<Bar>)],
) -> anyhow::Result<()> {
    let all: Vec<Bar> = series.iter().flat_map(|s| s.1.iter().copied()).collect();
    anyhow::ensure!(!all.is_empty(), "nothing to plot for {}", path.display());
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, 0.0f64, f64::MIN);
    for b in &all {
        x0 = x0.min(b.x);
        x1 = x1.max(b.x);
        y0 = y0.min(b.lo);
        y1 = y1.max(b.hi);
    }
    let pad = |a: f64, b: f64| {
        if b > a {
            0.08 * (b - a)
        } else {
            0.5f64.max(a.abs() * 0.1)
        }
    };
    let (px, py) = (pad(x0, x1), pad(y0, y1));
    let e = plot_error;
    let root = SVGBackend::new(path, (720, 480)).into_drawing_area();
    root.fill(&WHITE).map_err(e)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 18))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(56)
        .build_cartesian_2d((x0 - px)..(x1 + px), (y0 - py).min(0.0)..(y1 + py))
        .map_err(e)?;
    chart
        .configure_mesh()
        .x_desc(x_label)
        .y_desc(y_label)
        .draw()
        .map_err(e)?;
    for (k, (name, bars)) in series.iter().enumerate() {
        let color = Palette99::pick(k).to_rgba();
        let mut bars = bars.clone();
        bars.sort_by(|a, b| a.x.total_cmp(&b.x));
        chart
            .draw_series(LineSeries::new(
                bars.iter().map(|b| (b.x, b.y)),
                color.stroke_width(2),
            ))
            .map_err(e)?
            .label(*name)
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 18, y)], color.stroke_width(2))
            });
        chart
            .draw_series(
                bars.iter()
                    .map(|b| Circle::new((b.x, b.y), 4, color.filled())),
            )
            .map_err(e)?;
        chart
            .draw_series(
                bars.iter().filter(|b| b.hi > b.lo).map(|b| {
                    ErrorBar::new_vertical(b.x, b.lo, b.y, b.hi, color.stroke_width(2), 8)
                }),
            )
            .map_err(e)?;
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(e)?;
    root.present().map_err(e)?;
    Ok(())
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
