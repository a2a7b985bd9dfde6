//! Error against run time (`spt-vcc convergence`): one blow of a preset (or, with
//! `sequence`, its whole counted sequence) at a ladder of time-step fractions f, all from the
//! same installed checkpoint (only `numerics.blow_dt_fraction` changes, which the checkpoint
//! hashes leave out), and the finest f repeated at more seeds for the seed-scatter noise
//! floor 1.96·σ/√n.
//!
//! The reference is the finest f at the preset's seed. Errors are relative to it; the
//! observed order is the least-squares slope of log(error) against log(f).

use crate::model::preset::Preset;
use crate::protocol::events::BlowResult;
use crate::protocol::measures::Sequence;
use crate::run::runner::{self, RunOptions};
use plotters::prelude::*;
use serde::Serialize;
use std::path::{Path, PathBuf};

/// The measured quantities of one blow, in CSV and plot order.
pub const QUANTITIES: [&str; 5] = ["penetration", "W_H", "E_blow", "ER", "N"];

/// The same of a counted sequence: its counted set S, the counted blows' mean W_H, E_blow
/// and ER, and the sequence's N.
pub const SEQUENCE_QUANTITIES: [&str; 5] = ["counted_set", "W_H", "E_blow", "ER", "N"];

fn quantities(b: &BlowResult) -> [f64; 5] {
    [
        b.penetration,
        b.w_h,
        b.e_blow,
        b.er,
        b.n.unwrap_or(f64::NAN),
    ]
}

fn sequence_quantities(q: &Sequence) -> [f64; 5] {
    [
        q.counted_set,
        q.w_h,
        q.e_blow,
        q.er,
        q.n.unwrap_or(f64::NAN),
    ]
}

/// What to run.
#[derive(Debug, Clone)]
pub struct Options {
    /// Time-step fractions of the ladder (the smallest is the reference).
    pub fractions: Vec<f64>,
    /// Seeds in all for the noise floor at the reference f (≥ 3; the preset's seed first).
    pub seeds: usize,
    pub threads: usize,
    pub checkpoint_dir: PathBuf,
    /// Run the preset's whole blow sequence and compare its counted quantities (the
    /// sequence's answer), instead of its first blow alone.
    pub sequence: bool,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            fractions: vec![0.025, 0.05, 0.1, 0.2, 0.4],
            seeds: 3,
            sequence: false,
            threads: 0,
            checkpoint_dir: PathBuf::from(crate::run::checkpoint::DEFAULT_DIR),
        }
    }
}

/// One blow of the study.
#[derive(Debug, Clone, Serialize)]
pub struct RunRow {
    /// "ladder" (preset seed, varying f) or "seed" (reference f, other seeds).
    pub kind: &'static str,
    pub fraction: f64,
    pub seed: u64,
    /// Δt of the blow's last step, s.
    pub dt: f64,
    /// Steps of the blow (of every blow of a sequence).
    pub steps: u64,
    /// Wall seconds of the blow (of every blow of a sequence) alone: specimen and
    /// installation come from checkpoints.
    pub wall_seconds: f64,
    pub values: [f64; 5],
    /// Ledger residual over E_blow (of a sequence: the largest of its blows').
    pub residual_rel: f64,
    /// Relative error against the reference (ladder rows; NaN for seed rows).
    pub errors: [f64; 5],
}

/// The whole study.
#[derive(Debug, Clone, Serialize)]
pub struct Report {
    pub preset: String,
    /// The rows measure whole sequences ([`SEQUENCE_QUANTITIES`]), not first blows.
    pub sequence: bool,
    pub rows: Vec<RunRow>,
    /// Index of the reference row.
    pub reference: usize,
    /// Relative seed noise floor 1.96·σ/(√n·|mean|) per quantity at the reference f.
    pub noise: [f64; 5],
    /// Observed order of convergence in Δt per quantity (None with fewer than two errors).
    pub order: [Option<f64>; 5],
    /// The largest f whose errors are all under the noise floor.
    pub recommended: Option<f64>,
}

impl Report {
    /// The names of the rows' quantities.
    pub fn quantities(&self) -> [&'static str; 5] {
        if self.sequence {
            SEQUENCE_QUANTITIES
        } else {
            QUANTITIES
        }
    }
}

/// Run the study. `log` receives one line per finished blow.
pub fn run(p: &Preset, o: &Options, log: &mut dyn FnMut(String)) -> anyhow::Result<Report> {
    anyhow::ensure!(
        p.blow.is_some(),
        "convergence needs a preset with [rod], [install], [hammer] and [blow]"
    );
    anyhow::ensure!(o.seeds >= 3, "the noise floor needs at least 3 seeds");
    let mut fractions = o.fractions.clone();
    fractions.sort_by(f64::total_cmp);
    fractions.dedup();
    anyhow::ensure!(
        fractions.len() >= 2,
        "the ladder needs at least two fractions"
    );
    let f_ref = fractions[0];
    // Validate every case before any work.
    let mut cases = Vec::new();
    for &f in &fractions {
        cases.push(("ladder", f, p.seed));
    }
    for k in 1..o.seeds as u64 {
        cases.push(("seed", f_ref, p.seed + k));
    }
    let presets: Vec<Preset> = cases
        .iter()
        .map(|&(_, f, seed)| {
            let text = toml::to_string(p)?;
            let mut set = vec![
                format!("numerics.blow_dt_fraction={f}"),
                format!("seed={seed}"),
            ];
            if !o.sequence {
                set.push("blow.count=1".into());
            }
            Ok(Preset::from_toml_str(&text, &p.name, &set)?)
        })
        .collect::<anyhow::Result<_>>()?;
    let opts = RunOptions {
        threads: o.threads,
        checkpoint_dir: Some(o.checkpoint_dir.clone()),
        ..Default::default()
    };
    let mut rows = Vec::new();
    for (&(kind, f, seed), cp) in cases.iter().zip(&presets) {
        let s = runner::run(cp, &opts, &mut [], None)?;
        if let Some(why) = &s.run.failure {
            anyhow::bail!("f = {f}, seed {seed}: numerical failure: {why}");
        }
        let b = s
            .blows
            .first()
            .ok_or_else(|| anyhow::anyhow!("f = {f}, seed {seed}: no blow finished"))?;
        let values = if o.sequence {
            let q = s
                .sequence
                .as_ref()
                .ok_or_else(|| anyhow::anyhow!("f = {f}, seed {seed}: no sequence"))?;
            if !q.complete {
                anyhow::bail!(
                    "f = {f}, seed {seed}: the sequence is not complete: {}",
                    q.incomplete.as_deref().unwrap_or("no reason given")
                );
            }
            sequence_quantities(q)
        } else {
            quantities(b)
        };
        let blows = if o.sequence {
            &s.blows[..]
        } else {
            &s.blows[..1]
        };
        let residual_rel = blows
            .iter()
            .map(|b| b.ledger.residual / b.e_blow)
            .fold(0.0, |m: f64, r| if r.abs() > m.abs() { r } else { m });
        let row = RunRow {
            kind,
            fraction: f,
            seed,
            dt: s.run.dt,
            steps: blows.iter().map(|b| b.steps).sum(),
            wall_seconds: blows.iter().map(|b| b.wall_seconds).sum(),
            values,
            residual_rel,
            errors: [f64::NAN; 5],
        };
        let what = if o.sequence { "S" } else { "Δρ" };
        log(format!(
            "{kind} f = {f}, seed {seed}: Δt = {:.3e} s, {} steps, {:.2} s, {what} = {:.3} mm, E_blow = {:.2} J, residual {:.1e} of E_blow",
            row.dt,
            row.steps,
            row.wall_seconds,
            row.values[0] * 1e3,
            row.values[2],
            row.residual_rel
        ));
        rows.push(row);
    }
    let mut r = analyse(&p.name, rows);
    r.sequence = o.sequence;
    Ok(r)
}

/// Errors, noise floor, orders and recommendation from finished rows (row 0 is the
/// reference: finest f, preset seed).
pub fn analyse(preset: &str, mut rows: Vec<RunRow>) -> Report {
    let reference = 0;
    let r = rows[reference].values;
    for row in rows.iter_mut().filter(|r| r.kind == "ladder") {
        for (e, (v, r)) in row.errors.iter_mut().zip(row.values.iter().zip(&r)) {
            *e = ((v - r) / r).abs();
        }
    }
    let f_ref = rows[reference].fraction;
    let mut noise = [f64::NAN; 5];
    for (q, nq) in noise.iter_mut().enumerate() {
        let v: Vec<f64> = rows
            .iter()
            .filter(|row| row.fraction == f_ref)
            .map(|row| row.values[q])
            .collect();
        *nq = noise_floor(&v);
    }
    let mut order = [None; 5];
    for (q, oq) in order.iter_mut().enumerate() {
        let pts: Vec<(f64, f64)> = rows
            .iter()
            .filter(|row| row.kind == "ladder" && row.fraction > f_ref && row.errors[q] > 0.0)
            .map(|row| (row.fraction.ln(), row.errors[q].ln()))
            .collect();
        *oq = slope(&pts);
    }
    // The largest f of the unbroken run of passing fractions from the finest up: an f past
    // one that fails is not trusted even if its error happens to be small.
    let mut ladder: Vec<&RunRow> = rows.iter().filter(|r| r.kind == "ladder").collect();
    ladder.sort_by(|a, b| a.fraction.total_cmp(&b.fraction));
    let mut recommended = None;
    for row in ladder {
        let ok = row.fraction == f_ref
            || (0..5).all(|q| row.errors[q].is_finite() && row.errors[q] < noise[q]);
        if !ok {
            break;
        }
        recommended = Some(row.fraction);
    }
    Report {
        preset: preset.into(),
        sequence: false,
        rows,
        reference,
        noise,
        order,
        recommended,
    }
}

/// 1.96·σ/(√n·|mean|) of a sample (σ with n − 1).
pub fn noise_floor(v: &[f64]) -> f64 {
    let n = v.len() as f64;
    if v.len() < 2 {
        return f64::NAN;
    }
    let mean = v.iter().sum::<f64>() / n;
    let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0);
    1.96 * var.sqrt() / (n.sqrt() * mean.abs())
}

/// Least-squares slope of y on x (None with fewer than two points).
pub fn slope(pts: &[(f64, f64)]) -> Option<f64> {
    if pts.len() < 2 {
        return None;
    }
    let n = pts.len() as f64;
    let (mx, my) = (
        pts.iter().map(|p| p.0).sum::<f64>() / n,
        pts.iter().map(|p| p.1).sum::<f64>() / n,
    );
    let sxx: f64 = pts.iter().map(|p| (p.0 - mx).powi(2)).sum();
    let sxy: f64 = pts.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    (sxx > 0.0).then(|| sxy / sxx)
}

/// `DIR/convergence.csv` and `DIR/convergence.svg`; returns the paths.
pub fn write(dir: &Path, r: &Report) -> anyhow::Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir)?;
    let csv_path = dir.join("convergence.csv");
    std::fs::write(&csv_path, csv(r))?;
    let svg_path = dir.join("convergence.svg");
    plot(&svg_path, r)?;
    Ok(vec![csv_path, svg_path])
}

/// The CSV: one line per blow, then the noise floor and order lines.
pub fn csv(r: &Report) -> String {
    let mut s = String::from("kind,fraction,seed,dt_s,steps,wall_s,residual_rel");
    for q in r.quantities() {
        s += &format!(",{q}");
    }
    for q in r.quantities() {
        s += &format!(",err_{q}");
    }
    s.push('\n');
    for row in &r.rows {
        let kind = if std::ptr::eq(row, &r.rows[r.reference]) {
            "reference"
        } else {
            row.kind
        };
        s += &format!(
            "{kind},{},{},{:.6e},{},{:.4},{:.3e}",
            row.fraction, row.seed, row.dt, row.steps, row.wall_seconds, row.residual_rel
        );
        for v in row.values {
            s += &format!(",{v:.9e}");
        }
        for e in row.errors {
            s += &format!(",{e:.4e}");
        }
        s.push('\n');
    }
    s += "noise_floor,,,,,,";
    for n in r.noise {
        s += &format!(",{n:.4e}");
    }
    s.push('\n');
    s += "order,,,,,,";
    for o in r.order {
        s += &format!(",{}", o.map_or(String::new(), |o| format!("{o:.3}")));
    }
    s.push('\n');
    s
}

/// Work-precision plot: relative error (x, log) against blow wall seconds (y, log), one
/// line per quantity over the ladder, the noise floor of each as a dashed vertical line.
#[allow(clippy::needless_range_loop)] // q indexes errors, noise and names together
fn plot(path: &Path, r: &Report) -> anyhow::Result<()> {
    let e = crate::run::figure::plot_error;
    let mut ladder: Vec<&RunRow> = r
        .rows
        .iter()
        .enumerate()
        .filter(|(k, row)| row.kind == "ladder" && *k != r.reference)
        .map(|(_, row)| row)
        .collect();
    ladder.sort_by(|a, b| a.fraction.total_cmp(&b.fraction));
    let errs: Vec<f64> = ladder
        .iter()
        .flat_map(|row| row.errors)
        .chain(r.noise)
        .filter(|x| x.is_finite() && *x > 0.0)
        .collect();
    let secs: Vec<f64> = ladder
        .iter()
        .map(|row| row.wall_seconds)
        .filter(|x| *x > 0.0)
        .collect();
    anyhow::ensure!(
        !errs.is_empty() && !secs.is_empty(),
        "nothing to plot for {}",
        path.display()
    );
    let lo = |v: &[f64]| v.iter().cloned().fold(f64::MAX, f64::min);
    let hi = |v: &[f64]| v.iter().cloned().fold(f64::MIN, f64::max);
    let (x0, x1) = (lo(&errs) / 2.0, hi(&errs) * 2.0);
    let (y0, y1) = (lo(&secs) / 1.5, hi(&secs) * 1.5);
    let root = SVGBackend::new(path, (760, 520)).into_drawing_area();
    root.fill(&WHITE).map_err(e)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            format!("{}: work against precision (blow Δt ladder)", r.preset),
            ("sans-serif", 20),
        )
        .margin(12)
        .x_label_area_size(44)
        .y_label_area_size(60)
        .build_cartesian_2d((x0..x1).log_scale(), (y0..y1).log_scale())
        .map_err(e)?;
    chart
        .configure_mesh()
        .x_desc("relative error against the finest f")
        .y_desc("blow wall time (s)")
        .draw()
        .map_err(e)?;
    for q in 0..5 {
        let color = Palette99::pick(q).to_rgba();
        let pts: Vec<(f64, f64)> = ladder
            .iter()
            .filter(|row| row.errors[q].is_finite() && row.errors[q] > 0.0)
            .map(|row| (row.errors[q], row.wall_seconds))
            .collect();
        chart
            .draw_series(LineSeries::new(pts.clone(), color.stroke_width(2)))
            .map_err(e)?
            .label(r.quantities()[q])
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 18, y)], color.stroke_width(2))
            });
        chart
            .draw_series(pts.iter().map(|p| Circle::new(*p, 4, color.filled())))
            .map_err(e)?;
        let n = r.noise[q];
        if n.is_finite() && n > 0.0 {
            // Dashed: short segments along the vertical line x = noise floor.
            let k = 24;
            let ys: Vec<f64> = (0..=k)
                .map(|i| y0 * (y1 / y0).powf(i as f64 / k as f64))
                .collect();
            chart
                .draw_series(
                    ys.chunks(2).filter(|c| c.len() == 2).map(|c| {
                        PathElement::new(vec![(n, c[0]), (n, c[1])], color.stroke_width(1))
                    }),
                )
                .map_err(e)?;
        }
    }
    crate::run::figure::finish(&mut chart, &root, None)
}

/// A Markdown table of the ladder for the README and the terminal.
pub fn markdown(r: &Report) -> String {
    let (set, wall) = if r.sequence {
        ("S", "blows' wall")
    } else {
        ("Δρ", "blow wall")
    };
    let mut s = format!(
        "| f | Δt (s) | steps | {wall} (s) | {set} (mm) | err {set} | err W_H | err E_blow | err ER | err N | residual / E_blow |\n|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    let mut rows: Vec<(usize, &RunRow)> = r.rows.iter().enumerate().collect();
    rows.sort_by(|a, b| {
        (a.1.kind, a.1.fraction, a.1.seed)
            .partial_cmp(&(b.1.kind, b.1.fraction, b.1.seed))
            .unwrap_or(std::cmp::Ordering::Equal)
    });
    for (k, row) in rows {
        let tag = if k == r.reference {
            " (reference)".to_string()
        } else if row.kind == "seed" {
            format!(" (seed {})", row.seed)
        } else {
            String::new()
        };
        let err = |q: usize| {
            if row.errors[q].is_finite() && k != r.reference {
                format!("{:.2e}", row.errors[q])
            } else {
                "–".into()
            }
        };
        s += &format!(
            "| {}{tag} | {:.3e} | {} | {:.2} | {:.3} | {} | {} | {} | {} | {} | {:.1e} |\n",
            row.fraction,
            row.dt,
            row.steps,
            row.wall_seconds,
            row.values[0] * 1e3,
            err(0),
            err(1),
            err(2),
            err(3),
            err(4),
            row.residual_rel
        );
    }
    s += "| noise floor 1.96σ/√n |  |  |  |  |";
    for n in r.noise {
        s += &format!(" {n:.2e} |");
    }
    s += "  |\n| observed order in Δt |  |  |  |  |";
    for o in r.order {
        s += &format!(" {} |", o.map_or("–".into(), |o| format!("{o:.2}")));
    }
    s += "  |\n";
    s
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn row(kind: &'static str, f: f64, seed: u64, v: f64) -> RunRow {
        RunRow {
            kind,
            fraction: f,
            seed,
            dt: f * 1e-5,
            steps: 1,
            wall_seconds: 0.1 / f,
            values: [v; 5],
            residual_rel: 0.0,
            errors: [f64::NAN; 5],
        }
    }

    #[test]
    fn second_order_ladder_gives_order_two_and_the_right_choice() {
        // q(f) = 1 + 0.5 f²: errors against f = 0.025 grow as f², seed scatter ±0.01.
        let q = |f: f64| 1.0 + 0.5 * f * f;
        let mut rows = vec![row("ladder", 0.025, 1, q(0.025))];
        for f in [0.05, 0.1, 0.2, 0.4] {
            rows.push(row("ladder", f, 1, q(f)));
        }
        rows.push(row("seed", 0.025, 2, q(0.025) + 0.01));
        rows.push(row("seed", 0.025, 3, q(0.025) - 0.01));
        let r = analyse("t", rows);
        // Errors minus the reference's own f² term: slope slightly above 2.
        let o = r.order[0].unwrap();
        assert!((o - 2.0).abs() < 0.15, "{o}");
        // Noise: σ = 0.01 (samples -0.01, 0, +0.01), n = 3 → 1.96·0.01/√3/mean.
        let expect = 1.96 * 0.01 / 3f64.sqrt() / q(0.025);
        assert!((r.noise[0] / expect - 1.0).abs() < 1e-9);
        // err(0.1) = 0.5(0.01 − 0.000625) ≈ 4.7e-3 < 1.13e-2 < err(0.2) ≈ 1.97e-2.
        assert_eq!(r.recommended, Some(0.1));
    }
}
