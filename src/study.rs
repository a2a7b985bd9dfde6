//! Studies: a preset's `[sweep]` expands into independent cases that all start from the
//! same installed checkpoint. `study --case K` runs one case into `DIR/cases/case-K.json`;
//! `study --collect DIR` merges finished cases into `results.csv`, `summary.json` and the
//! paper's plots (Fig. 3: N, N60 vs ER; Fig. 4a: W_H, U_R, E_blow over m_h g h vs l;
//! Fig. 4b: N, N60 vs l). A plain `study` runs every case that way in one process.

use crate::events::BlowResult;
use crate::output::write_json;
use crate::preset::Preset;
use crate::summary::Summary;
use plotters::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// One case of a study: the overrides that make it.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Case {
    pub index: usize,
    pub eta_d: f64,
    pub rod_length: f64,
}

impl Case {
    pub fn overrides(&self) -> Vec<String> {
        vec![
            format!("blow.eta_d={}", self.eta_d),
            format!("rod.length={}", self.rod_length),
        ]
    }
}

/// The cases of a preset: η_d values × rod lengths (a missing list means the preset's value).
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
    let mut out = Vec::new();
    for &l in &lens {
        for &e in &etas {
            out.push(Case {
                index: out.len(),
                eta_d: e,
                rod_length: l,
            });
        }
    }
    out
}

/// A finished case as written by `--case`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct CaseResult {
    pub case: Case,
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

/// One row per (case, blow).
pub fn csv(results: &[CaseResult]) -> String {
    let mut s = String::from(
        "case,blow,eta_d,rod_length,rod_mass,F_max,t_max,t_eq,end,W_H,U_R,E_blow,ER,penetration,N,N60,\
ledger_input,ledger_kinetic,ledger_strain,ledger_slip,ledger_damping,ledger_wall_work,ledger_residual,steps,wall_seconds\n",
    );
    for r in results {
        for b in &r.summary.blows {
            let opt = |x: Option<f64>| x.map_or(String::new(), |v| format!("{v}"));
            s += &format!(
                "{},{},{},{},{},{},{},{},{:?},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}\n",
                r.case.index,
                b.blow,
                b.eta_d,
                b.rod_length,
                b.rod_mass,
                b.f_max,
                b.t_max,
                b.t_eq,
                b.end,
                b.w_h,
                b.u_r,
                b.e_blow,
                b.er,
                b.penetration,
                opt(b.n),
                opt(b.n60),
                b.ledger.input,
                b.ledger.kinetic,
                b.ledger.strain,
                b.ledger.slip,
                b.ledger.damping,
                b.ledger.wall_work,
                b.ledger.residual,
                b.steps,
                b.wall_seconds
            );
        }
    }
    s
}

/// The study summary: every case's first blow plus the cases' full summaries.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct StudySummary {
    pub preset: String,
    pub cases: Vec<CaseResult>,
    /// First blow of each case, in case order.
    pub blows: Vec<BlowResult>,
}

/// Write results.csv, summary.json and the plots from finished cases.
pub fn collect(dir: &Path, preset: &str, hammer_energy: f64) -> anyhow::Result<Vec<PathBuf>> {
    let results = read_cases(dir)?;
    anyhow::ensure!(
        !results.is_empty(),
        "no finished cases in {}",
        dir.join("cases").display()
    );
    std::fs::write(dir.join("results.csv"), csv(&results))?;
    let first: Vec<BlowResult> = results
        .iter()
        .filter_map(|r| r.summary.blows.first().cloned())
        .collect();
    write_json(
        &dir.join("summary.json"),
        &StudySummary {
            preset: preset.into(),
            cases: results.clone(),
            blows: first.clone(),
        },
    )?;
    let mut written = vec![dir.join("results.csv"), dir.join("summary.json")];
    let distinct = |f: fn(&BlowResult) -> f64| {
        let mut v: Vec<f64> = first.iter().map(f).collect();
        v.sort_by(f64::total_cmp);
        v.dedup();
        v.len()
    };
    if distinct(|b| b.eta_d) > 1 {
        let path = dir.join("fig3_N_vs_ER.svg");
        let pts = |f: fn(&BlowResult) -> Option<f64>| -> Vec<(f64, f64)> {
            first
                .iter()
                .filter_map(|b| f(b).map(|y| (b.er, y)))
                .collect()
        };
        plot(
            &path,
            "Fig. 3: blow count against energy ratio",
            "ER",
            "blow count",
            &[("N", pts(|b| b.n)), ("N60", pts(|b| b.n60))],
        )?;
        written.push(path);
    }
    if distinct(|b| b.rod_length) > 1 {
        let path = dir.join("fig4a_energy_vs_l.svg");
        let e = |f: fn(&BlowResult) -> f64| -> Vec<(f64, f64)> {
            first
                .iter()
                .map(|b| (b.rod_length, f(b) / hammer_energy))
                .collect()
        };
        plot(
            &path,
            "Fig. 4a: energies / m_h g h against rod length",
            "rod length l (m)",
            "energy / m_h g h",
            &[
                ("W_H", e(|b| b.w_h)),
                ("U_R", e(|b| b.u_r)),
                ("E_blow", e(|b| b.e_blow)),
            ],
        )?;
        written.push(path);
        let path = dir.join("fig4b_N_vs_l.svg");
        let n = |f: fn(&BlowResult) -> Option<f64>| -> Vec<(f64, f64)> {
            first
                .iter()
                .filter_map(|b| f(b).map(|y| (b.rod_length, y)))
                .collect()
        };
        plot(
            &path,
            "Fig. 4b: blow count against rod length",
            "rod length l (m)",
            "blow count",
            &[("N", n(|b| b.n)), ("N60", n(|b| b.n60))],
        )?;
        written.push(path);
    }
    Ok(written)
}

/// A line-and-marker plot of several series.
fn plot(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[(&str, Vec<(f64, f64)>)],
) -> anyhow::Result<()> {
    let all: Vec<(f64, f64)> = series.iter().flat_map(|s| s.1.iter().copied()).collect();
    anyhow::ensure!(!all.is_empty(), "nothing to plot for {}", path.display());
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, 0.0f64, f64::MIN);
    for (x, y) in &all {
        x0 = x0.min(*x);
        x1 = x1.max(*x);
        y0 = y0.min(*y);
        y1 = y1.max(*y);
    }
    let pad = |a: f64, b: f64| {
        if b > a {
            0.08 * (b - a)
        } else {
            0.5f64.max(a.abs() * 0.1)
        }
    };
    let (px, py) = (pad(x0, x1), pad(y0, y1));
    let root = SVGBackend::new(path, (720, 480)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| anyhow::anyhow!("{e}"))?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(56)
        .build_cartesian_2d((x0 - px)..(x1 + px), (y0 - py).min(0.0)..(y1 + py))
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    chart
        .configure_mesh()
        .x_desc(x_label)
        .y_desc(y_label)
        .draw()
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    for (k, (name, pts)) in series.iter().enumerate() {
        let color = Palette99::pick(k).to_rgba();
        let mut pts = pts.clone();
        pts.sort_by(|a, b| a.0.total_cmp(&b.0));
        chart
            .draw_series(LineSeries::new(pts.clone(), color.stroke_width(2)))
            .map_err(|e| anyhow::anyhow!("{e}"))?
            .label(*name)
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 18, y)], color.stroke_width(2))
            });
        chart
            .draw_series(pts.iter().map(|p| Circle::new(*p, 4, color.filled())))
            .map_err(|e| anyhow::anyhow!("{e}"))?;
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    root.present().map_err(|e| anyhow::anyhow!("{e}"))?;
    Ok(())
}
