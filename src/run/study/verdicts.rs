//! The paper's two claims as numbers with intervals, paired by seed (model.md §7): the
//! energy study's slope of ln N60 on ln ER, and the rod-length ratios of N60. A trend is a
//! finding only where its interval excludes "no trend".

use super::*;
use crate::run::overburden::fit_line;

/// One seed's value of a verdict.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SeedValue {
    pub seed: u64,
    pub value: f64,
}

/// A verdict: its mean over the seeds with a 95 % interval (None with one seed), and each
/// seed's own value.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Verdict {
    pub mean: f64,
    pub ci95_low: Option<f64>,
    pub ci95_high: Option<f64>,
    pub per_seed: Vec<SeedValue>,
}

impl Verdict {
    fn of(per_seed: Vec<SeedValue>, scale: Scale) -> Option<Verdict> {
        let x: Vec<f64> = per_seed.iter().map(|s| s.value).collect();
        let s = match scale {
            Scale::Linear => Stats::of(&x),
            Scale::Log => Stats::of_log(&x),
        }?;
        Some(Verdict {
            mean: s.mean,
            ci95_low: s.ci95.map(|c| c.0),
            ci95_high: s.ci95.map(|c| c.1),
            per_seed,
        })
    }

    /// "0.70 [0.45, 1.09]" (no interval with one seed).
    pub fn describe(&self, digits: usize) -> String {
        match (self.ci95_low, self.ci95_high) {
            (Some(lo), Some(hi)) => {
                format!("{:.d$} [{lo:.d$}, {hi:.d$}]", self.mean, d = digits)
            }
            _ => format!("{:.d$} (one seed: no interval)", self.mean, d = digits),
        }
    }

    /// Whether the interval excludes `value` (None without an interval).
    pub fn excludes(&self, value: f64) -> Option<bool> {
        Some(value < self.ci95_low? || value > self.ci95_high?)
    }
}

/// The energy study's verdict.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EnergyVerdict {
    /// Per seed, the least-squares slope of ln N60 on ln ER over the η_d points (0: energy
    /// normalisation works; ln N's slope is this minus 1 identically).
    #[serde(rename = "b_N60")]
    pub b_n60: Verdict,
    /// The same with the field's normalisation: ln n60_top on ln er_top.
    #[serde(rename = "b_n60_top", default, skip_serializing_if = "Option::is_none")]
    pub b_n60_top: Option<Verdict>,
}

/// N60 at one rod length over N60 at the reference length, paired by seed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LengthRatio {
    pub rod_length: f64,
    #[serde(flatten)]
    pub ratio: Verdict,
}

/// The rod-length study's verdicts (geometric means over seeds, log-scale intervals).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RodLengthVerdict {
    /// 10 m, or the sweep's nearest length.
    pub l_ref: f64,
    pub ratios: Vec<LengthRatio>,
    pub longest_over_shortest: Verdict,
    /// The ratios of n60_top (N normalised by the energy at the rod's top, the field's way).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub ratios_top: Vec<LengthRatio>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub longest_over_shortest_top: Option<Verdict>,
}

/// `verdicts.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct Verdicts {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub energy: Option<EnergyVerdict>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rod_length: Option<RodLengthVerdict>,
}

/// The complete rows that share everything with `r` but the swept axis `axis` reads.
fn peers(rows: &[SeedRow], fixed: impl Fn(&SeedRow) -> (u64, u64) + Copy) -> Vec<Vec<&SeedRow>> {
    let mut groups: Vec<((u64, u64), Vec<&SeedRow>)> = Vec::new();
    for r in rows.iter().filter(|r| r.sequence.complete) {
        let key = fixed(r);
        match groups.iter_mut().find(|g| g.0 == key) {
            Some(g) => g.1.push(r),
            None => groups.push((key, vec![r])),
        }
    }
    groups.into_iter().map(|g| g.1).collect()
}

/// The distinct values of `axis` among `rows`, sorted.
fn values(rows: &[&SeedRow], axis: fn(&SeedRow) -> f64) -> Vec<f64> {
    let mut v: Vec<f64> = rows.iter().map(|r| axis(r)).collect();
    v.sort_by(f64::total_cmp);
    v.dedup();
    v
}

fn seeds_of(rows: &[&SeedRow]) -> Vec<u64> {
    let mut s: Vec<u64> = rows.iter().map(|r| r.seed).collect();
    s.sort_unstable();
    s.dedup();
    s
}

/// The group that sweeps `axis` over the most values, if one sweeps it at all.
fn widest(
    rows: &[SeedRow],
    axis: fn(&SeedRow) -> f64,
    fixed: impl Fn(&SeedRow) -> (u64, u64) + Copy,
) -> Option<Vec<&SeedRow>> {
    let mut best: Option<Vec<&SeedRow>> = None;
    for g in peers(rows, fixed) {
        let n = values(&g, axis).len();
        if n >= 2 && best.as_ref().is_none_or(|b| values(b, axis).len() < n) {
            best = Some(g);
        }
    }
    best
}

/// The verdicts a study's rows answer: the energy slope when it sweeps η_d, the rod-length
/// ratios when it sweeps l.
pub fn verdicts(rows: &[SeedRow]) -> Verdicts {
    Verdicts {
        energy: energy(rows),
        rod_length: rod_length(rows),
    }
}

/// The energy measure and the normalised N a verdict pairs: (ER, N60) or (er_top, n60_top).
type Energy = fn(&Sequence) -> (f64, Option<f64>);

const PAPER: Energy = |s| (s.er, s.n60);
const FIELD: Energy = |s| (s.er_top, s.n60_top);

fn energy(rows: &[SeedRow]) -> Option<EnergyVerdict> {
    let g = widest(
        rows,
        |r| r.eta_d,
        |r| (r.rod_length.to_bits(), r.confinement.to_bits()),
    )?;
    let slope = |by: Energy| {
        let per_seed: Vec<SeedValue> = seeds_of(&g)
            .into_iter()
            .filter_map(|seed| {
                let pts: Vec<(f64, f64)> = g
                    .iter()
                    .filter(|r| r.seed == seed)
                    .filter_map(|r| {
                        let (er, n60) = by(&r.sequence);
                        Some((er.ln(), n60?.ln()))
                    })
                    .filter(|(x, y)| x.is_finite() && y.is_finite())
                    .collect();
                let (x, y): (Vec<f64>, Vec<f64>) = pts.into_iter().unzip();
                let value = fit_line(&x, &y)?.slope;
                Some(SeedValue { seed, value })
            })
            .collect();
        Verdict::of(per_seed, Scale::Linear)
    };
    Some(EnergyVerdict {
        b_n60: slope(PAPER)?,
        b_n60_top: slope(FIELD),
    })
}

fn rod_length(rows: &[SeedRow]) -> Option<RodLengthVerdict> {
    let g = widest(
        rows,
        |r| r.rod_length,
        |r| (r.eta_d.to_bits(), r.confinement.to_bits()),
    )?;
    let lens = values(&g, |r| r.rod_length);
    let l_ref = *lens
        .iter()
        .min_by(|a, b| (*a - 10.0).abs().total_cmp(&(*b - 10.0).abs()))?;
    let n60 = |l: f64, seed: u64, by: Energy| {
        g.iter()
            .find(|r| r.rod_length == l && r.seed == seed)
            .and_then(|r| by(&r.sequence).1)
    };
    let ratio = |num: f64, den: f64, by: Energy| -> Option<Verdict> {
        let per_seed: Vec<SeedValue> = seeds_of(&g)
            .into_iter()
            .filter_map(|seed| {
                Some(SeedValue {
                    seed,
                    value: n60(num, seed, by)? / n60(den, seed, by)?,
                })
            })
            .collect();
        Verdict::of(per_seed, Scale::Log)
    };
    let ratios = |by: Energy| -> Vec<LengthRatio> {
        lens.iter()
            .filter_map(|&l| {
                Some(LengthRatio {
                    rod_length: l,
                    ratio: ratio(l, l_ref, by)?,
                })
            })
            .collect()
    };
    let (short, long) = (*lens.first()?, *lens.last()?);
    Some(RodLengthVerdict {
        l_ref,
        ratios: ratios(PAPER),
        longest_over_shortest: ratio(long, short, PAPER)?,
        ratios_top: ratios(FIELD),
        longest_over_shortest_top: ratio(long, short, FIELD),
    })
}

/// The verdicts as Markdown lines, for `report` and `study`.
pub fn markdown(v: &Verdicts) -> String {
    let mut out = String::new();
    if let Some(e) = &v.energy {
        let b = &e.b_n60;
        out += &format!(
            "\nEnergy normalisation: the slope b_N60 of ln N60 on ln ER, per seed and paired: {} ({}; 0 means N60 does not move with ER)\n",
            b.describe(3),
            match b.excludes(0.0) {
                Some(true) => "the interval excludes 0: N60 moves with ER",
                Some(false) => "the interval holds 0: no trend found",
                None => "no interval",
            }
        );
        if let Some(b) = &e.b_n60_top {
            out += &format!(
                "The same with the energy at the rod's top (ln n60_top on ln er_top, the field's normalisation): {}\n",
                b.describe(3)
            );
        }
    }
    if let Some(r) = &v.rod_length {
        out += &format!(
            "\nRod length: N60(l) / N60({} m), per seed and paired (geometric mean [95 % interval]):\n\n| l (m) | ratio | seeds |\n|---|---|---|\n",
            r.l_ref
        );
        for x in &r.ratios {
            out += &format!(
                "| {} | {} | {} |\n",
                x.rod_length,
                x.ratio.describe(2),
                x.ratio.per_seed.len()
            );
        }
        let lo = &r.longest_over_shortest;
        out += &format!(
            "\nN60 at the longest rod over N60 at the shortest: {} ({})\n",
            lo.describe(2),
            match lo.excludes(1.0) {
                Some(true) => "the interval excludes 1: rod length moves N60",
                Some(false) => "the interval holds 1: no effect of rod length found",
                None => "no interval",
            }
        );
        if let Some(t) = &r.longest_over_shortest_top {
            out += &format!(
                "The same with the energy at the rod's top (n60_top, the field's normalisation): {}\n",
                t.describe(2)
            );
        }
    }
    out
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn row(point: usize, seed: u64, eta_d: f64, l: f64, er: f64, n60: f64) -> SeedRow {
        SeedRow {
            point,
            seed,
            eta_d,
            rod_length: l,
            confinement: 100e3,
            sequence: Sequence {
                er,
                n60: Some(n60),
                n: Some(n60 * 0.6 / er),
                complete: true,
                ..Default::default()
            },
        }
    }

    #[test]
    fn energy_slope_is_each_seeds_least_squares_slope_in_log_log() {
        // Seed 1: N60 ∝ ER^0.5 exactly; seed 2: N60 ∝ ER^-0.1; seed 3: flat.
        let ers = [0.2, 0.4, 0.8];
        let mut rows = Vec::new();
        for (seed, b) in [(1u64, 0.5f64), (2, -0.1), (3, 0.0)] {
            for (k, &er) in ers.iter().enumerate() {
                rows.push(row(k, seed, 0.5 + k as f64, 10.0, er, 30.0 * er.powf(b)));
            }
        }
        let v = verdicts(&rows);
        assert!(v.rod_length.is_none());
        let b = v.energy.unwrap().b_n60;
        let per: Vec<f64> = b.per_seed.iter().map(|s| s.value).collect();
        for (got, want) in per.iter().zip([0.5, -0.1, 0.0]) {
            assert!((got - want).abs() < 1e-12, "{per:?}");
        }
        // The mean of the three slopes, with t(2) · sd / √3 either side.
        let mean = 0.4 / 3.0;
        assert!((b.mean - mean).abs() < 1e-12);
        let sd = (per.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / 2.0).sqrt();
        let half = t95(2) * sd / 3f64.sqrt();
        assert!((b.ci95_high.unwrap() - mean - half).abs() < 1e-12);
        assert!((mean - b.ci95_low.unwrap() - half).abs() < 1e-12);
    }

    #[test]
    fn rod_length_ratios_are_paired_geometric_means() {
        // Two seeds at 3, 10 and 12 m; seed 2's 12 m sequence was cut short.
        let mut rows = vec![
            row(0, 1, 1.0, 3.0, 0.8, 20.0),
            row(1, 1, 1.0, 10.0, 0.4, 40.0),
            row(2, 1, 1.0, 12.0, 0.3, 30.0),
            row(0, 2, 1.0, 3.0, 0.8, 10.0),
            row(1, 2, 1.0, 10.0, 0.4, 40.0),
            row(2, 2, 1.0, 12.0, 0.3, 60.0),
        ];
        rows[5].sequence.complete = false;
        let r = verdicts(&rows).rod_length.unwrap();
        assert_eq!(r.l_ref, 10.0);
        let at = |l: f64| r.ratios.iter().find(|x| x.rod_length == l).unwrap();
        // 3 m: 0.5 and 0.25, geometric mean √(0.125).
        let three = &at(3.0).ratio;
        assert!((three.mean - 0.125f64.sqrt()).abs() < 1e-12);
        let (lo, hi) = (three.ci95_low.unwrap(), three.ci95_high.unwrap());
        let half = t95(1) * (0.5f64.ln() - 0.25f64.ln()).abs() / 2f64.sqrt() / 2f64.sqrt();
        assert!((hi / three.mean - half.exp()).abs() < 1e-9 && lo > 0.0);
        // 12 m: only seed 1 is complete, so one value and no interval.
        assert_eq!(at(12.0).ratio.per_seed.len(), 1);
        assert!(at(12.0).ratio.ci95_low.is_none());
        assert!((r.longest_over_shortest.mean - 1.5).abs() < 1e-12);
        assert_eq!(at(10.0).ratio.mean, 1.0);
    }
}
