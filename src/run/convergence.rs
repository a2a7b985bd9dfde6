//! Error against run time (`spt-vcc convergence`): one blow of a preset (or, with
//! `sequence`, its whole counted sequence) at a ladder of time-step fractions f, all from the
//! same installed checkpoint (only `numerics.blow_dt_fraction` changes, which the checkpoint
//! hashes leave out), and the finest f repeated at more seeds for the seed-scatter noise
//! floor 1.96·σ/√n.
//!
//! The reference is the finest f at the preset's seed. Errors are relative to it; the
//! observed order is the least-squares slope of log(error) against log(f).
//!
//! A blow sequence is ill-conditioned on its trajectory: a change of f in the fourth digit
//! moves its set as much as a different seed may. With `draws` > 1 every rung is run at
//! f·(1 ± m·10⁻³) as well, and a rung is judged by the mean of its draws, so one lucky draw
//! does not pass a biased f. Over every run at the preset's seed the least-squares trend of
//! each quantity with f and its 95 % interval bound the bias a coarser f can carry, whatever
//! the scatter of one draw.

use crate::model::preset::Preset;
use crate::protocol::events::BlowResult;
use crate::protocol::measures::Sequence;
use crate::run::runner::{self, RunOptions};
use crate::run::study::{t95, Stats};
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
    /// Runs per rung at the preset's seed: f itself, then f·(1 + 10⁻³), f·(1 − 10⁻³),
    /// f·(1 + 2·10⁻³), … (≥ 1).
    pub draws: usize,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            fractions: vec![0.025, 0.05, 0.1, 0.2, 0.4],
            seeds: 3,
            sequence: false,
            draws: 1,
            threads: 0,
            checkpoint_dir: PathBuf::from(crate::run::checkpoint::DEFAULT_DIR),
        }
    }
}

/// One blow of the study.
#[derive(Debug, Clone, Serialize)]
pub struct RunRow {
    /// "ladder" (preset seed, varying f), "draw" (preset seed, f nudged by [`draw_offset`])
    /// or "seed" (reference f, other seeds).
    pub kind: &'static str,
    /// The rung's f.
    pub fraction: f64,
    /// The f this row ran at: the rung's, or a draw's nudged one.
    pub draw_fraction: f64,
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
    /// Relative error against the reference rung's mean (ladder and draw rows; NaN for seed
    /// rows).
    pub errors: [f64; 5],
}

/// One f of the ladder at the preset's seed: the mean of its draws.
#[derive(Debug, Clone, Serialize)]
pub struct Rung {
    pub fraction: f64,
    pub draws: usize,
    pub mean: [f64; 5],
    /// The draws' sample standard deviation over |mean| (NaN with one draw).
    pub draw_scatter: [f64; 5],
    /// |mean − the reference rung's mean| / |the reference rung's mean|.
    pub errors: [f64; 5],
    /// Mean wall seconds of a draw.
    pub wall_seconds: f64,
    pub steps: u64,
}

/// The relative nudge of f for draw `d` of a rung: 0, +10⁻³, −10⁻³, +2·10⁻³, −2·10⁻³, …
pub fn draw_offset(d: usize) -> f64 {
    let m = d.div_ceil(2) as f64 * 1e-3;
    if d % 2 == 1 {
        m
    } else {
        -m
    }
}

/// f·(1 + δ) rounded to 12 decimals, so that it prints (and parses back) as typed: a
/// draw's f is its decimal, the same bits as `--set numerics.blow_dt_fraction=…`.
fn nudged(f: f64, delta: f64) -> f64 {
    (f * (1.0 + delta) * 1e12).round() / 1e12
}

/// The whole study.
#[derive(Debug, Clone, Serialize)]
pub struct Report {
    pub preset: String,
    /// The rows measure whole sequences ([`SEQUENCE_QUANTITIES`]), not first blows.
    pub sequence: bool,
    pub rows: Vec<RunRow>,
    /// The ladder's rungs, finest first; the first is the reference.
    pub rungs: Vec<Rung>,
    /// Index of the reference row (the finest f at the preset's seed, not nudged).
    pub reference: usize,
    /// Relative seed noise floor 1.96·σ/(√n·|mean|) per quantity at the reference f.
    pub noise: [f64; 5],
    /// Observed order of convergence in Δt per quantity (None with fewer than two errors).
    pub order: [Option<f64>; 5],
    /// The largest f whose rung errors are all under the noise floor, with every finer f.
    pub recommended: Option<f64>,
    /// Each quantity's linear trend with f over every run at the preset's seed (None with
    /// fewer than three runs or a single f).
    pub trend: [Option<Trend>; 5],
    /// The largest rung f up to which the trends' 95 % bounds keep the bias against the
    /// reference under the noise floor for every quantity (None without trends).
    pub trend_recommended: Option<f64>,
}

/// The least-squares line of a quantity on f, as a share of the quantity's mean per 0.1 of
/// f, with its 95 % Student-t interval. A curved dependence on f widens the interval rather
/// than hiding in it, through the residuals.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Trend {
    pub runs: usize,
    pub per_tenth: f64,
    pub ci95_low: f64,
    pub ci95_high: f64,
}

impl Trend {
    /// The line through `(f, value)` points; None with fewer than three or a single f.
    pub fn of(pts: &[(f64, f64)]) -> Option<Trend> {
        let n = pts.len();
        if n < 3 || pts.iter().all(|p| p.0 == pts[0].0) {
            return None;
        }
        let nf = n as f64;
        let mx = pts.iter().map(|p| p.0).sum::<f64>() / nf;
        let my = pts.iter().map(|p| p.1).sum::<f64>() / nf;
        if my == 0.0 {
            return None;
        }
        let b = slope(pts)?;
        let sxx: f64 = pts.iter().map(|p| (p.0 - mx).powi(2)).sum();
        let ssr: f64 = pts
            .iter()
            .map(|p| (p.1 - my - b * (p.0 - mx)).powi(2))
            .sum();
        let half = t95(n - 2) * (ssr / (nf - 2.0) / sxx).sqrt();
        let rel = |v: f64| v * 0.1 / my.abs();
        Some(Trend {
            runs: n,
            per_tenth: rel(b),
            ci95_low: rel(b - half),
            ci95_high: rel(b + half),
        })
    }

    /// Whether the interval leaves out zero.
    pub fn resolved(&self) -> bool {
        self.ci95_low > 0.0 || self.ci95_high < 0.0
    }

    /// The largest relative bias between two f a `df` apart that the interval allows.
    pub fn bias_bound(&self, df: f64) -> f64 {
        self.ci95_low.abs().max(self.ci95_high.abs()) * df.abs() / 0.1
    }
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
    anyhow::ensure!(o.draws >= 1, "draws: a rung needs at least one run");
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
        cases.push(("ladder", f, f, p.seed));
        for d in 1..o.draws {
            cases.push(("draw", f, nudged(f, draw_offset(d)), p.seed));
        }
    }
    for k in 1..o.seeds as u64 {
        cases.push(("seed", f_ref, f_ref, p.seed + k));
    }
    let presets: Vec<Preset> = cases
        .iter()
        .map(|&(_, _, f, seed)| {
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
    for (&(kind, rung, f, seed), cp) in cases.iter().zip(&presets) {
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
            fraction: rung,
            draw_fraction: f,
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
/// reference: finest f, preset seed, not nudged).
pub fn analyse(preset: &str, mut rows: Vec<RunRow>) -> Report {
    let reference = 0;
    let f_ref = rows[reference].fraction;
    let at_seed = |row: &RunRow| row.kind == "ladder" || row.kind == "draw";
    let mut fractions: Vec<f64> = rows
        .iter()
        .filter(|r| at_seed(r))
        .map(|r| r.fraction)
        .collect();
    fractions.sort_by(f64::total_cmp);
    fractions.dedup();
    let mut rungs: Vec<Rung> = fractions
        .iter()
        .map(|&f| {
            let members: Vec<&RunRow> = rows
                .iter()
                .filter(|r| at_seed(r) && r.fraction == f)
                .collect();
            let n = members.len() as f64;
            let mut mean = [0.0; 5];
            let mut draw_scatter = [f64::NAN; 5];
            for q in 0..5 {
                let v: Vec<f64> = members.iter().map(|r| r.values[q]).collect();
                if let Some(st) = Stats::of(&v) {
                    mean[q] = st.mean;
                    draw_scatter[q] = st.sd.map_or(f64::NAN, |sd| sd / st.mean.abs());
                }
            }
            Rung {
                fraction: f,
                draws: members.len(),
                mean,
                draw_scatter,
                errors: [f64::NAN; 5],
                wall_seconds: members.iter().map(|r| r.wall_seconds).sum::<f64>() / n,
                steps: (members.iter().map(|r| r.steps).sum::<u64>() as f64 / n).round() as u64,
            }
        })
        .collect();
    let r = rungs[0].mean;
    let rel = |v: f64, r: f64| ((v - r) / r).abs();
    for rung in &mut rungs {
        rung.errors = std::array::from_fn(|q| rel(rung.mean[q], r[q]));
    }
    for row in rows.iter_mut().filter(|r| at_seed(r)) {
        row.errors = std::array::from_fn(|q| rel(row.values[q], r[q]));
    }
    // The floor is the seeds' scatter: the reference f's unnudged runs, one per seed.
    let mut noise = [f64::NAN; 5];
    for (q, nq) in noise.iter_mut().enumerate() {
        let v: Vec<f64> = rows
            .iter()
            .filter(|row| row.fraction == f_ref && row.kind != "draw")
            .map(|row| row.values[q])
            .collect();
        *nq = noise_floor(&v);
    }
    let mut order = [None; 5];
    for (q, oq) in order.iter_mut().enumerate() {
        let pts: Vec<(f64, f64)> = rungs
            .iter()
            .filter(|g| g.fraction > f_ref && g.errors[q] > 0.0)
            .map(|g| (g.fraction.ln(), g.errors[q].ln()))
            .collect();
        *oq = slope(&pts);
    }
    // The largest f of the unbroken run of passing fractions from the finest up: an f past
    // one that fails is not trusted even if its error happens to be small.
    let mut recommended = None;
    for g in &rungs {
        let ok = g.fraction == f_ref
            || (0..5).all(|q| g.errors[q].is_finite() && g.errors[q] < noise[q]);
        if !ok {
            break;
        }
        recommended = Some(g.fraction);
    }
    let trend: [Option<Trend>; 5] = std::array::from_fn(|q| {
        let pts: Vec<(f64, f64)> = rows
            .iter()
            .filter(|r| at_seed(r))
            .map(|r| (r.draw_fraction, r.values[q]))
            .collect();
        Trend::of(&pts)
    });
    let mut trend_recommended = None;
    if trend.iter().all(Option::is_some) {
        for g in &rungs {
            let ok = (0..5)
                .all(|q| trend[q].is_some_and(|t| t.bias_bound(g.fraction - f_ref) < noise[q]));
            if !ok {
                break;
            }
            trend_recommended = Some(g.fraction);
        }
    }
    Report {
        preset: preset.into(),
        sequence: false,
        rows,
        rungs,
        reference,
        noise,
        order,
        recommended,
        trend,
        trend_recommended,
    }
}

/// 1.96·σ/(√n·|mean|) of a sample (σ with n − 1).
pub fn noise_floor(v: &[f64]) -> f64 {
    Stats::of(v)
        .and_then(|st| {
            st.sd
                .map(|sd| 1.96 * sd / ((st.n as f64).sqrt() * st.mean.abs()))
        })
        .unwrap_or(f64::NAN)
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
    let mut s = String::from("kind,fraction,draw_fraction,seed,dt_s,steps,wall_s,residual_rel");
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
            "{kind},{},{},{},{:.6e},{},{:.4},{:.3e}",
            row.fraction,
            row.draw_fraction,
            row.seed,
            row.dt,
            row.steps,
            row.wall_seconds,
            row.residual_rel
        );
        for v in row.values {
            s += &format!(",{v:.9e}");
        }
        for e in row.errors {
            s += &format!(",{e:.4e}");
        }
        s.push('\n');
    }
    // A rung's mean over its draws and its error; a second line with the draws' scatter.
    for g in &r.rungs {
        s += &format!(
            "rung_mean,{},,,,{},{:.4},",
            g.fraction, g.steps, g.wall_seconds
        );
        for v in g.mean {
            s += &format!(",{v:.9e}");
        }
        for e in g.errors {
            s += &format!(",{e:.4e}");
        }
        s += &format!("\nrung_draw_scatter,{},,,,,,", g.fraction);
        for d in g.draw_scatter {
            s += &format!(",{d:.4e}");
        }
        s.push('\n');
    }
    s += "noise_floor,,,,,,,";
    for n in r.noise {
        s += &format!(",{n:.4e}");
    }
    s.push('\n');
    s += "order,,,,,,,";
    for o in r.order {
        s += &format!(",{}", o.map_or(String::new(), |o| format!("{o:.3}")));
    }
    s.push('\n');
    // The trend with f, as a share of the mean per 0.1 of f, in the quantities' columns.
    if r.trend.iter().any(Option::is_some) {
        type Part = fn(&Trend) -> f64;
        let parts: [(&str, Part); 3] = [
            ("trend_per_tenth", |t| t.per_tenth),
            ("trend_ci95_low", |t| t.ci95_low),
            ("trend_ci95_high", |t| t.ci95_high),
        ];
        for (kind, part) in parts {
            s += &format!("{kind},,,,,,,");
            for t in &r.trend {
                s += &format!(
                    ",{}",
                    t.map_or(String::new(), |t| format!("{:.4e}", part(&t)))
                );
            }
            s.push('\n');
        }
    }
    s
}

/// Work-precision plot: a rung's relative error (x, log) against its blow wall seconds (y,
/// log), one line per quantity over the ladder, the noise floor of each as a dashed
/// vertical line.
#[allow(clippy::needless_range_loop)] // q indexes errors, noise and names together
fn plot(path: &Path, r: &Report) -> anyhow::Result<()> {
    let e = crate::run::figure::plot_error;
    let ladder = &r.rungs[1..];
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
    // The ladder by f, each rung's draws after it, then the other seeds.
    let mut rows: Vec<(usize, &RunRow)> = r.rows.iter().enumerate().collect();
    rows.sort_by(|(_, a), (_, b)| {
        (a.kind == "seed")
            .cmp(&(b.kind == "seed"))
            .then(a.fraction.total_cmp(&b.fraction))
            .then((a.kind == "draw").cmp(&(b.kind == "draw")))
            .then(a.draw_fraction.total_cmp(&b.draw_fraction))
            .then(a.seed.cmp(&b.seed))
    });
    for (k, row) in rows {
        let label = if row.kind == "draw" {
            row.draw_fraction
        } else {
            row.fraction
        };
        let tag = if k == r.reference {
            " (reference)".to_string()
        } else if row.kind == "seed" {
            format!(" (seed {})", row.seed)
        } else if row.kind == "draw" {
            format!(" (draw of {})", row.fraction)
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
            label,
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
    if let Some(t0) = r.trend.iter().flatten().next() {
        let span = r.rungs.last().map_or(0.0, |g| g.fraction) - r.rungs[0].fraction;
        s += &format!(
            "\nTrend with f over the {} runs at the preset's seed (least squares, share of the mean per 0.1 of f, 95 %), and the largest bias it allows between the finest and the coarsest f:\n\n| quantity | trend per 0.1 of f | 95 % interval | resolved | bias bound over the ladder | noise floor |\n|---|---|---|---|---|---|\n",
            t0.runs
        );
        for (q, name) in r.quantities().iter().enumerate() {
            if let Some(t) = r.trend[q] {
                s += &format!(
                    "| {name} | {:+.2} % | [{:+.2} %, {:+.2} %] | {} | {:.2} % | {:.2} % |\n",
                    t.per_tenth * 100.0,
                    t.ci95_low * 100.0,
                    t.ci95_high * 100.0,
                    if t.resolved() { "yes" } else { "no" },
                    t.bias_bound(span) * 100.0,
                    r.noise[q] * 100.0
                );
            }
        }
    }
    if r.rungs.iter().any(|g| g.draws > 1) {
        s += &format!(
            "\nEach rung as the mean of its draws (errors against the reference rung's mean):\n\n| f | draws | steps | {wall} (s) | {set} (mm) | draw scatter {set} | err {set} | err W_H | err E_blow | err ER | err N |\n|---|---|---|---|---|---|---|---|---|---|---|\n",
        );
        for (k, g) in r.rungs.iter().enumerate() {
            let err = |q: usize| {
                if k == 0 {
                    "–".to_string()
                } else {
                    format!("{:.2e}", g.errors[q])
                }
            };
            let scatter = if g.draw_scatter[0].is_finite() {
                format!("{:.2e}", g.draw_scatter[0])
            } else {
                "–".into()
            };
            s += &format!(
                "| {}{} | {} | {} | {:.2} | {:.3} | {scatter} | {} | {} | {} | {} | {} |\n",
                g.fraction,
                if k == 0 { " (reference)" } else { "" },
                g.draws,
                g.steps,
                g.wall_seconds,
                g.mean[0] * 1e3,
                err(0),
                err(1),
                err(2),
                err(3),
                err(4),
            );
        }
    }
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
            draw_fraction: f,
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

    #[test]
    fn draw_offsets_alternate_and_print_as_decimals() {
        let d: Vec<f64> = (0..5).map(draw_offset).collect();
        assert_eq!(d, [0.0, 1e-3, -1e-3, 2e-3, -2e-3]);
        assert_eq!(nudged(0.1, 1e-3).to_string(), "0.1001");
        assert_eq!(nudged(0.4, -1e-3).to_string(), "0.3996");
    }

    /// A biased rung whose plain run happens to land on the reference passes a one-draw
    /// ladder and fails once its draws are averaged.
    #[test]
    fn a_rung_is_judged_by_the_mean_of_its_draws() {
        let draw = |f: f64, nudge: usize, v: f64| RunRow {
            kind: "draw",
            draw_fraction: nudged(f, draw_offset(nudge)),
            ..row("ladder", f, 1, v)
        };
        // Seeds 1.00 / 1.03 / 0.97: floor 1.96·0.03/√3 = 3.4 %. f = 0.2 is unbiased with a
        // draw scatter of 1 %; f = 0.4 averages −6 % but its plain run reads −1 %.
        let rows = vec![
            row("ladder", 0.1, 1, 1.0),
            draw(0.1, 1, 1.01),
            draw(0.1, 2, 0.99),
            row("ladder", 0.2, 1, 1.01),
            draw(0.2, 1, 0.99),
            draw(0.2, 2, 1.0),
            row("ladder", 0.4, 1, 0.99),
            draw(0.4, 1, 0.92),
            draw(0.4, 2, 0.91),
            row("seed", 0.1, 2, 1.03),
            row("seed", 0.1, 3, 0.97),
        ];
        let one_draw: Vec<RunRow> = rows.iter().filter(|r| r.kind != "draw").cloned().collect();
        assert_eq!(analyse("t", one_draw).recommended, Some(0.4));
        let r = analyse("t", rows);
        assert_eq!(r.rungs.len(), 3);
        assert!(r.rungs.iter().all(|g| g.draws == 3));
        assert!((r.rungs[2].errors[0] - 0.06).abs() < 1e-12);
        assert!((r.rungs[1].draw_scatter[0] - 0.01).abs() < 1e-12);
        // The draws of the reference f are not seeds: the floor is the three seeds'.
        let floor = 1.96 * 0.03 / 3f64.sqrt();
        assert!((r.noise[0] / floor - 1.0).abs() < 1e-9);
        assert_eq!(r.recommended, Some(0.2));
        // The line through all nine runs falls by 2.2 % per 0.1 of f, [−3.9 %, −0.5 %]; a
        // bias of 3.9 % between f = 0.1 and 0.2 is not excluded by it, against a 3.4 % floor.
        let t = r.trend[0].unwrap();
        assert!(t.resolved());
        assert!((t.per_tenth + 0.021863).abs() < 1e-6, "{t:?}");
        assert!((t.ci95_low + 0.039051).abs() < 1e-6, "{t:?}");
        assert_eq!(r.trend_recommended, Some(0.1));
    }

    /// y = 1 + 0.5 f with residuals ±0.01 at each of three f: the slope is exact, and its
    /// interval is t(4 dof)·√(SSR/4/Sxx) with SSR = 6·10⁻⁴ and Sxx = 0.04.
    #[test]
    fn a_trend_is_the_least_squares_line_with_its_t_interval() {
        let mut pts = vec![];
        for f in [0.1, 0.2, 0.3] {
            pts.push((f, 1.0 + 0.5 * f + 0.01));
            pts.push((f, 1.0 + 0.5 * f - 0.01));
        }
        let t = Trend::of(&pts).unwrap();
        let mean = 1.1;
        let half = 2.776445 * (6e-4 / 4.0 / 0.04f64).sqrt();
        assert_eq!(t.runs, 6);
        assert!((t.per_tenth - 0.05 / mean).abs() < 1e-12);
        assert!((t.ci95_high - (0.5 + half) * 0.1 / mean).abs() < 1e-7);
        assert!((t.ci95_low - (0.5 - half) * 0.1 / mean).abs() < 1e-7);
        assert!(t.resolved());
        assert!((t.bias_bound(0.2) - 2.0 * t.ci95_high).abs() < 1e-15);
        assert!(Trend::of(&pts[..2]).is_none());
        assert!(Trend::of(&[(0.1, 1.0), (0.1, 1.1), (0.1, 0.9)]).is_none());
    }

    /// The committed quick-scale ladder's 23 draws (`assets/quick-energy-convergence/
    /// draws.csv`): the trend with f the docs quote, computed by hand from that file.
    #[test]
    fn the_quick_ladder_resolves_no_trend_with_f() {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/assets/quick-energy-convergence/draws.csv"
        );
        let text = std::fs::read_to_string(path).unwrap();
        let mut lines = text.lines().filter(|l| !l.starts_with('#'));
        let header: Vec<&str> = lines.next().unwrap().split(',').collect();
        let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
        let rows: Vec<Vec<f64>> = lines
            .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
            .collect();
        let trend = |name: &str| {
            let pts: Vec<(f64, f64)> = rows.iter().map(|r| (r[0], r[col(name)])).collect();
            Trend::of(&pts).unwrap()
        };
        let s = trend("counted_set");
        assert_eq!(s.runs, 23);
        assert!((s.per_tenth + 0.00193).abs() < 1e-5, "{s:?}");
        assert!((s.ci95_high - s.per_tenth - 0.01514).abs() < 1e-5, "{s:?}");
        assert!(!s.resolved());
        let e = trend("E_blow");
        assert!((e.per_tenth + 0.00025).abs() < 1e-5, "{e:?}");
        assert!((e.ci95_high - e.per_tenth - 0.00309).abs() < 1e-5, "{e:?}");
        assert!(!e.resolved());
    }
}
