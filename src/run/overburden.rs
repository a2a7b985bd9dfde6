//! The overburden study: how N60 grows with the confinement σ' and which of the field's
//! normalisations C_N makes (N1)60 = C_N·N60 independent of it. The exponent n of
//! N60 ∝ σ'^n is the least-squares slope in log–log over the sweep points' means; its 95 %
//! interval comes from the seeds: each seed's cases are fitted on their own, and the
//! interval's half-width is Student's t (s − 1 dof) times the standard deviation of those s
//! slopes over √s. The fit's own standard error (t with m − 2 dof over m points) is given
//! beside it; it sees the scatter about the line, not the scatter between seeds.
//!
//! The chamber's confinement is isotropic (every wall servo-controlled to σ' before the
//! installation), so σ' is the vertical and the mean effective stress at once.

use crate::run::figure::{finish, plot_error as err};
use crate::run::study::{t95, PointStats, Stats, StudySummary};
use plotters::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The reference pressure of the normalisations, Pa (one atmosphere, rounded as in practice).
pub const P_A: f64 = 100e3;

/// The exponent field practice assumes (Liao & Whitman's square root).
pub const REFERENCE_EXPONENT: f64 = 0.5;

/// A normalisation of the blow count to σ' = p_a.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CnForm {
    /// Liao & Whitman (1986): (p_a/σ')^0.5.
    LiaoWhitman,
    /// Skempton (1986), fine sands of medium density: 2/(1 + σ'/p_a).
    SkemptonFine,
    /// Skempton (1986), dense coarse sands: 3/(2 + σ'/p_a).
    SkemptonCoarse,
}

impl CnForm {
    pub const ALL: [CnForm; 3] = [
        CnForm::LiaoWhitman,
        CnForm::SkemptonFine,
        CnForm::SkemptonCoarse,
    ];

    /// C_N at σ' (Pa).
    pub fn factor(self, sigma: f64) -> f64 {
        let x = sigma / P_A;
        match self {
            CnForm::LiaoWhitman => x.powf(-0.5),
            CnForm::SkemptonFine => 2.0 / (1.0 + x),
            CnForm::SkemptonCoarse => 3.0 / (2.0 + x),
        }
    }

    pub fn formula(self) -> &'static str {
        match self {
            CnForm::LiaoWhitman => "(p_a/σ')^0.5",
            CnForm::SkemptonFine => "2/(1 + σ'/p_a)",
            CnForm::SkemptonCoarse => "3/(2 + σ'/p_a)",
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            CnForm::LiaoWhitman => "Liao & Whitman",
            CnForm::SkemptonFine => "Skempton, fine",
            CnForm::SkemptonCoarse => "Skempton, coarse",
        }
    }
}

/// A least-squares line y = a + b·x.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Line {
    pub intercept: f64,
    pub slope: f64,
    /// 95 % interval of the slope from the residuals (None with fewer than 3 points).
    pub slope_ci95: Option<(f64, f64)>,
}

/// Fit y = a + b·x by least squares; None with fewer than 2 distinct x.
pub fn fit_line(x: &[f64], y: &[f64]) -> Option<Line> {
    let m = x.len();
    if m < 2 || y.len() != m {
        return None;
    }
    let (mx, my) = (
        x.iter().sum::<f64>() / m as f64,
        y.iter().sum::<f64>() / m as f64,
    );
    let sxx: f64 = x.iter().map(|v| (v - mx).powi(2)).sum();
    if sxx <= 0.0 {
        return None;
    }
    let sxy: f64 = x.iter().zip(y).map(|(a, b)| (a - mx) * (b - my)).sum();
    let slope = sxy / sxx;
    let intercept = my - slope * mx;
    let slope_ci95 = (m > 2).then(|| {
        let ssr: f64 = x
            .iter()
            .zip(y)
            .map(|(a, b)| (b - intercept - slope * a).powi(2))
            .sum();
        let half = t95(m - 2) * (ssr / (m - 2) as f64 / sxx).sqrt();
        (slope - half, slope + half)
    });
    Some(Line {
        intercept,
        slope,
        slope_ci95,
    })
}

/// One seed's exponent, from its own cases.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SeedExponent {
    pub seed: u64,
    pub n: f64,
}

/// (N1)60 = C_N·N60 at one sweep point, by one form.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Normalised {
    pub form: CnForm,
    pub c_n: f64,
    /// C_N times the point's N60 mean, and its interval (C_N is exact, so it scales both).
    pub n1_60: f64,
    pub n1_60_ci95: Option<(f64, f64)>,
}

/// A sweep point of the overburden study.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OverburdenPoint {
    /// σ', Pa.
    pub confinement: f64,
    pub n60: Stats,
    pub normalised: Vec<Normalised>,
}

/// How flat one form leaves (N1)60 against σ'.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FormFlatness {
    pub form: CnForm,
    pub formula: String,
    /// Log–log slope of (N1)60 against σ' over the point means (0: flat).
    pub slope: f64,
    /// Its 95 % interval from the seeds (each seed's slope of ln C_N·N60).
    pub slope_ci95: Option<(f64, f64)>,
    /// Largest over smallest (N1)60 mean.
    pub spread: f64,
}

/// `overburden.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Overburden {
    pub p_a: f64,
    /// Exponent of N60 ∝ σ'^n over the point means.
    pub n: f64,
    /// 95 % interval of n from the per-seed refits (None with fewer than 2 seeds fitted).
    pub n_ci95: Option<(f64, f64)>,
    /// How `n_ci95` was obtained.
    pub n_ci95_method: String,
    /// 95 % interval of n from the fit's own standard error (None with 2 points).
    pub n_ci95_fit: Option<(f64, f64)>,
    pub n_per_seed: Vec<SeedExponent>,
    /// N60 at σ' = p_a on the fitted line.
    pub n60_at_p_a: f64,
    pub reference_n: f64,
    pub points: Vec<OverburdenPoint>,
    pub forms: Vec<FormFlatness>,
    /// The form whose (N1)60 slope is smallest in magnitude.
    pub flattest: CnForm,
}

/// Half-width of the 95 % interval of the mean of `x` (None with fewer than 2 values).
fn seed_half_width(x: &[f64]) -> Option<f64> {
    Stats::of(x)?.ci95.map(|(lo, hi)| 0.5 * (hi - lo))
}

/// The overburden analysis of a collected study; None unless it sweeps σ' over at least two
/// values with N60 at each.
pub fn analyse(s: &StudySummary) -> Option<Overburden> {
    let mut pts: Vec<&PointStats> = s.points.iter().filter(|p| p.get("N60").is_some()).collect();
    pts.sort_by(|a, b| a.confinement.total_cmp(&b.confinement));
    let mut sigmas: Vec<f64> = pts.iter().map(|p| p.confinement).collect();
    sigmas.dedup();
    if sigmas.len() < 2 || sigmas.len() != pts.len() {
        return None;
    }
    let lx: Vec<f64> = sigmas.iter().map(|v| v.ln()).collect();
    let n60: Vec<Stats> = pts.iter().filter_map(|p| p.get("N60")).collect();
    let ly: Vec<f64> = n60.iter().map(|st| st.mean.ln()).collect();
    let line = fit_line(&lx, &ly)?;
    // Each seed's own cases, at the confinements it has.
    let mut seeds: Vec<u64> = s.cases.iter().map(|c| c.case.seed).collect();
    seeds.sort_unstable();
    seeds.dedup();
    // Each seed's complete sequences, at the confinements it has.
    let seed_points = |seed: u64| -> Vec<(f64, f64)> {
        let mut v: Vec<(f64, f64)> = s
            .cases
            .iter()
            .filter(|c| c.case.seed == seed)
            .filter_map(|c| {
                let sigma = c.case.confinement?;
                let seq = c.summary.sequence.as_ref().filter(|q| q.complete)?;
                Some((sigma, seq.n60?))
            })
            .collect();
        v.sort_by(|a, b| a.0.total_cmp(&b.0));
        v
    };
    let seed_slope = |seed: u64, form: Option<CnForm>| -> Option<f64> {
        let v = seed_points(seed);
        let x: Vec<f64> = v.iter().map(|p| p.0.ln()).collect();
        let y: Vec<f64> = v
            .iter()
            .map(|&(sg, n)| (n * form.map_or(1.0, |f| f.factor(sg))).ln())
            .collect();
        Some(fit_line(&x, &y)?.slope)
    };
    let n_per_seed: Vec<SeedExponent> = seeds
        .iter()
        .filter_map(|&seed| {
            Some(SeedExponent {
                seed,
                n: seed_slope(seed, None)?,
            })
        })
        .collect();
    let per_seed: Vec<f64> = n_per_seed.iter().map(|e| e.n).collect();
    let n_ci95 = seed_half_width(&per_seed).map(|h| (line.slope - h, line.slope + h));
    let points: Vec<OverburdenPoint> = sigmas
        .iter()
        .zip(&n60)
        .map(|(&sigma, st)| OverburdenPoint {
            confinement: sigma,
            n60: *st,
            normalised: CnForm::ALL
                .iter()
                .map(|&form| {
                    let c_n = form.factor(sigma);
                    Normalised {
                        form,
                        c_n,
                        n1_60: c_n * st.mean,
                        n1_60_ci95: st.ci95.map(|(lo, hi)| (c_n * lo, c_n * hi)),
                    }
                })
                .collect(),
        })
        .collect();
    let forms: Vec<FormFlatness> = CnForm::ALL
        .iter()
        .enumerate()
        .map(|(k, &form)| {
            let y: Vec<f64> = points.iter().map(|p| p.normalised[k].n1_60.ln()).collect();
            let slope = fit_line(&lx, &y).map_or(f64::NAN, |l| l.slope);
            let slopes: Vec<f64> = seeds
                .iter()
                .filter_map(|&seed| seed_slope(seed, Some(form)))
                .collect();
            let vals: Vec<f64> = points.iter().map(|p| p.normalised[k].n1_60).collect();
            let (lo, hi) = vals
                .iter()
                .fold((f64::MAX, f64::MIN), |(a, b), &v| (a.min(v), b.max(v)));
            FormFlatness {
                form,
                formula: form.formula().into(),
                slope,
                slope_ci95: seed_half_width(&slopes).map(|h| (slope - h, slope + h)),
                spread: hi / lo,
            }
        })
        .collect();
    let flattest = forms
        .iter()
        .min_by(|a, b| a.slope.abs().total_cmp(&b.slope.abs()))
        .map_or(CnForm::LiaoWhitman, |f| f.form);
    Some(Overburden {
        p_a: P_A,
        n: line.slope,
        n_ci95,
        n_ci95_method: "per-seed refit: each seed's cases fitted alone; the half-width is \
                        t(s − 1)·sd/√s over the s seeds' exponents, about the fit of the means"
            .into(),
        n_ci95_fit: line.slope_ci95,
        n_per_seed,
        n60_at_p_a: (line.intercept + line.slope * P_A.ln()).exp(),
        reference_n: REFERENCE_EXPONENT,
        points,
        forms,
        flattest,
    })
}

/// A Markdown section: n against 0.5 and (N1)60 per form.
pub fn markdown(o: &Overburden) -> String {
    let ci =
        |c: Option<(f64, f64)>| c.map_or("–".into(), |(lo, hi)| format!("{lo:.2} … {hi:.2}"));
    let mut s = format!(
        "\nN60 ∝ σ'^n: n = {:.2} (95 % interval over the seeds {}; from the fit's residuals {}), \
         field practice {}; N60 at σ' = {} kPa on the line {:.1}.\n\n",
        o.n,
        ci(o.n_ci95),
        ci(o.n_ci95_fit),
        o.reference_n,
        o.p_a / 1e3,
        o.n60_at_p_a
    );
    s += "| σ' (kPa) | N60 |";
    for f in CnForm::ALL {
        s += &format!(" (N1)60 {} |", f.formula());
    }
    s += "\n|---|---|";
    s += &"---|".repeat(CnForm::ALL.len());
    s.push('\n');
    let pm = |m: f64, c: Option<(f64, f64)>| match c {
        Some((lo, hi)) => format!("{m:.1} ± {:.1}", 0.5 * (hi - lo)),
        None => format!("{m:.1}"),
    };
    for p in &o.points {
        s += &format!(
            "| {} | {} |",
            p.confinement / 1e3,
            pm(p.n60.mean, p.n60.ci95)
        );
        for n in &p.normalised {
            s += &format!(" {} |", pm(n.n1_60, n.n1_60_ci95));
        }
        s.push('\n');
    }
    s += "| log–log slope of (N1)60 | |";
    for f in &o.forms {
        s += &format!(" {:.2} ({}) |", f.slope, ci(f.slope_ci95));
    }
    s.push('\n');
    s
}

/// Fig. 5: N60 against σ' in log–log with its interval, the fitted line and the σ'^0.5
/// reference through the line at the middle of the range.
pub fn plot_n60(path: &Path, o: &Overburden) -> anyhow::Result<()> {
    let kpa: Vec<f64> = o.points.iter().map(|p| p.confinement / 1e3).collect();
    let (x0, x1) = (kpa[0] / 1.3, kpa[kpa.len() - 1] * 1.3);
    let mut y0 = f64::MAX;
    let mut y1 = f64::MIN;
    for p in &o.points {
        let (lo, hi) = p.n60.ci95.unwrap_or((p.n60.mean, p.n60.mean));
        y0 = y0.min(lo.max(1e-3));
        y1 = y1.max(hi);
    }
    let line = |k: f64| o.n60_at_p_a * (k * 1e3 / o.p_a).powf(o.n);
    let mid = (x0 * x1).sqrt();
    let reference = |k: f64| line(mid) * (k / mid).powf(o.reference_n);
    for k in [x0, x1] {
        y0 = y0.min(line(k)).min(reference(k));
        y1 = y1.max(line(k)).max(reference(k));
    }
    let root = SVGBackend::new(path, (720, 480)).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            "Fig. 5: N60 against confinement (mean, 95 % interval over seeds)",
            ("sans-serif", 18),
        )
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(56)
        .build_cartesian_2d((x0..x1).log_scale(), ((y0 / 1.2)..(y1 * 1.2)).log_scale())
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("σ' (kPa)")
        .y_desc("N60")
        .draw()
        .map_err(err)?;
    let xs: Vec<f64> = (0..=40)
        .map(|k| x0 * (x1 / x0).powf(k as f64 / 40.0))
        .collect();
    let blue = Palette99::pick(0).to_rgba();
    let red = Palette99::pick(1).to_rgba();
    let grey = RGBColor(120, 120, 120);
    chart
        .draw_series(LineSeries::new(
            xs.iter().map(|&k| (k, line(k))),
            red.stroke_width(2),
        ))
        .map_err(err)?
        .label(format!("fit: n = {:.2}", o.n))
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], red.stroke_width(2)));
    chart
        .draw_series(DashedLineSeries::new(
            xs.iter().map(|&k| (k, reference(k))),
            6,
            4,
            grey.stroke_width(2),
        ))
        .map_err(err)?
        .label(format!("σ'^{}", o.reference_n))
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], grey.stroke_width(2)));
    chart
        .draw_series(
            o.points
                .iter()
                .map(|p| Circle::new((p.confinement / 1e3, p.n60.mean), 4, blue.filled())),
        )
        .map_err(err)?
        .label("N60")
        .legend(move |(x, y)| Circle::new((x + 9, y), 4, blue.filled()));
    chart
        .draw_series(o.points.iter().filter_map(|p| {
            let (lo, hi) = p.n60.ci95?;
            Some(ErrorBar::new_vertical(
                p.confinement / 1e3,
                lo.max(y0 / 1.2),
                p.n60.mean,
                hi,
                blue.stroke_width(2),
                8,
            ))
        }))
        .map_err(err)?;
    finish(&mut chart, &root, Some(SeriesLabelPosition::UpperLeft))
}

/// Fig. 5b: (N1)60 per form against σ' (log x): a flat series normalises the DEM.
pub fn plot_n1_60(path: &Path, o: &Overburden) -> anyhow::Result<()> {
    let kpa: Vec<f64> = o.points.iter().map(|p| p.confinement / 1e3).collect();
    let (x0, x1) = (kpa[0] / 1.3, kpa[kpa.len() - 1] * 1.3);
    let mut y1 = f64::MIN;
    for n in o.points.iter().flat_map(|p| &p.normalised) {
        y1 = y1.max(n.n1_60_ci95.map_or(n.n1_60, |c| c.1));
    }
    let root = SVGBackend::new(path, (720, 480)).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            "Fig. 5b: (N1)60 = C_N·N60 per normalisation (flat: it normalises the DEM)",
            ("sans-serif", 18),
        )
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(56)
        .build_cartesian_2d((x0..x1).log_scale(), 0.0..(y1 * 1.15))
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("σ' (kPa)")
        .y_desc("(N1)60")
        .draw()
        .map_err(err)?;
    for (k, form) in CnForm::ALL.iter().enumerate() {
        let color = Palette99::pick(k).to_rgba();
        let pts: Vec<(f64, &Normalised)> = o
            .points
            .iter()
            .map(|p| (p.confinement / 1e3, &p.normalised[k]))
            .collect();
        chart
            .draw_series(LineSeries::new(
                pts.iter().map(|(x, n)| (*x, n.n1_60)),
                color.stroke_width(2),
            ))
            .map_err(err)?
            .label(format!("{}: {}", form.name(), form.formula()))
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 18, y)], color.stroke_width(2))
            });
        chart
            .draw_series(
                pts.iter()
                    .map(|(x, n)| Circle::new((*x, n.n1_60), 4, color.filled())),
            )
            .map_err(err)?;
        chart
            .draw_series(pts.iter().filter_map(|(x, n)| {
                let (lo, hi) = n.n1_60_ci95?;
                Some(ErrorBar::new_vertical(
                    *x,
                    lo,
                    n.n1_60,
                    hi,
                    color.stroke_width(2),
                    8,
                ))
            }))
            .map_err(err)?;
    }
    finish(&mut chart, &root, Some(SeriesLabelPosition::LowerRight))
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::protocol::measures::Sequence;
    use crate::protocol::summary::Summary;
    use crate::run::study::{Case, CaseResult};
    use rand::{Rng, SeedableRng};

    #[test]
    fn normalisations_match_hand_values() {
        // σ' = 400 kPa: x = 4. (1/4)^0.5 = 0.5; 2/5 = 0.4; 3/6 = 0.5.
        // σ' = 50 kPa: x = 0.5. √2 = 1.41421; 2/1.5 = 1.33333; 3/2.5 = 1.2.
        let cases = [
            (400e3, [0.5, 0.4, 0.5]),
            (50e3, [std::f64::consts::SQRT_2, 4.0 / 3.0, 1.2]),
            (100e3, [1.0, 1.0, 1.0]),
        ];
        for (sigma, want) in cases {
            for (form, w) in CnForm::ALL.iter().zip(want) {
                assert!(
                    (form.factor(sigma) - w).abs() < 1e-12,
                    "{form:?} at {sigma}"
                );
            }
        }
    }

    /// A study summary of synthetic cases: N60 = a·σ'^n·exp(ε) at each (σ', seed).
    fn synthetic(n: f64, sd: f64, rng: &mut impl Rng, seeds: &[u64]) -> StudySummary {
        let sigmas = [50e3, 100e3, 200e3, 400e3];
        let mut cases = Vec::new();
        for (pt, &sigma) in sigmas.iter().enumerate() {
            for &seed in seeds {
                // Box–Muller: one standard normal from two uniforms.
                let (u1, u2): (f64, f64) = (rng.random::<f64>().max(1e-300), rng.random());
                let z = (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos();
                let n60 = 12.0 * (sigma / P_A).powf(n) * (sd * z).exp();
                let sequence = Sequence {
                    n60: Some(n60),
                    er: 0.6,
                    n: Some(n60),
                    complete: true,
                    ..Default::default()
                };
                cases.push(CaseResult {
                    case: Case {
                        index: cases.len(),
                        point: pt,
                        eta_d: 1.0,
                        rod_length: 10.0,
                        confinement: Some(sigma),
                        seed,
                    },
                    preset_hash: String::new(),
                    blow_overlap_cap: None,
                    summary: Summary {
                        sequence: Some(sequence),
                        ..Default::default()
                    },
                });
            }
        }
        StudySummary::of("synthetic", cases)
    }

    #[test]
    fn exact_power_law_gives_its_exponent() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let o = analyse(&synthetic(0.37, 0.0, &mut rng, &[1, 2, 3])).unwrap();
        assert!((o.n - 0.37).abs() < 1e-12, "{}", o.n);
        assert!((o.n60_at_p_a - 12.0).abs() < 1e-9);
        let (lo, hi) = o.n_ci95.unwrap();
        assert!(hi - lo < 1e-9);
        // Liao & Whitman divides σ'^0.5 out: (N1)60 has slope n − 0.5.
        let lw = o
            .forms
            .iter()
            .find(|f| f.form == CnForm::LiaoWhitman)
            .unwrap();
        assert!((lw.slope - (0.37 - 0.5)).abs() < 1e-12);
    }

    /// With log-normal noise of known size the per-seed interval covers the true exponent in
    /// 95 % of studies: over 2,000 synthetic 4 σ' × 3 seed studies the coverage must be
    /// within 1.5 percentage points of 95 % (three binomial standard deviations, 0.49 each).
    #[test]
    fn seed_interval_covers_the_true_exponent_95_percent_of_the_time() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let trials = 2000;
        let mut covered = 0;
        for _ in 0..trials {
            let o = analyse(&synthetic(0.5, 0.15, &mut rng, &[1, 2, 3])).unwrap();
            let (lo, hi) = o.n_ci95.unwrap();
            if lo <= 0.5 && 0.5 <= hi {
                covered += 1;
            }
        }
        let rate = covered as f64 / trials as f64;
        assert!((rate - 0.95).abs() < 0.015, "coverage {rate}");
    }

    #[test]
    fn fewer_than_two_confinements_is_no_overburden_study() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let mut s = synthetic(0.5, 0.1, &mut rng, &[1, 2]);
        s.points.truncate(1);
        assert!(analyse(&s).is_none());
    }
}
