//! Statistics over seeds: Student's t interval of each quantity per sweep point.

use super::*;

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
