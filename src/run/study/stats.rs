//! Statistics over seeds (model.md §7): each seed's counted sequence is one value per sweep
//! point; N and N60, positive and skewed, as a geometric mean with a log-scale interval, the
//! rest as an arithmetic mean with a Student-t interval.

use super::*;
use statrs::distribution::{ContinuousCDF, StudentsT};
use std::collections::BTreeMap;

/// Two-sided 95 % quantile of Student's t with `dof` degrees of freedom (NaN for 0).
pub fn t95(dof: usize) -> f64 {
    StudentsT::new(0.0, 1.0, dof as f64).map_or(f64::NAN, |t| t.inverse_cdf(0.975))
}

/// How a quantity is averaged over seeds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Scale {
    /// Arithmetic mean, sample standard deviation, mean ± t·sd/√n.
    #[default]
    Linear,
    /// Geometric mean, standard deviation of ln x, exp(mean ln x ± t·sd(ln x)/√n): never
    /// negative, for positive and skewed quantities such as a blow count.
    Log,
}

/// A sample's centre, spread and 95 % interval on its [`Scale`]. With one value the
/// spread and the interval are None, not zero.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Stats {
    pub n: usize,
    /// The arithmetic mean, or the geometric mean on the log scale.
    pub mean: f64,
    /// The sample standard deviation of x, or of ln x on the log scale.
    pub sd: Option<f64>,
    pub ci95: Option<(f64, f64)>,
    #[serde(default)]
    pub scale: Scale,
}

impl Stats {
    /// Arithmetic statistics of `x` (None when empty).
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
                scale: Scale::Linear,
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
            scale: Scale::Linear,
        })
    }

    /// Log-scale statistics of `x` (None when empty or when a value is not positive).
    pub fn of_log(x: &[f64]) -> Option<Stats> {
        if x.iter().any(|v| !v.is_finite() || *v <= 0.0) {
            return None;
        }
        let ln: Vec<f64> = x.iter().map(|v| v.ln()).collect();
        let s = Stats::of(&ln)?;
        Some(Stats {
            n: s.n,
            mean: s.mean.exp(),
            sd: s.sd,
            ci95: s.ci95.map(|(lo, hi)| (lo.exp(), hi.exp())),
            scale: Scale::Log,
        })
    }

    /// Half-width of the interval over the mean (None with one value).
    pub fn relative_half_width(&self) -> Option<f64> {
        self.ci95.map(|(lo, hi)| 0.5 * (hi - lo) / self.mean.abs())
    }

    /// The interval's upper bound over its lower (None with one value or a bound ≤ 0): the
    /// width `--target-ci` reads, (1 + R)/(1 − R) for a half-width R.
    pub fn ratio_width(&self) -> Option<f64> {
        self.ci95.and_then(|(lo, hi)| (lo > 0.0).then_some(hi / lo))
    }
}

/// One (sweep point, seed): the case's counted sequence, a row of `seeds.csv`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SeedRow {
    pub point: usize,
    pub seed: u64,
    pub eta_d: f64,
    pub rod_length: f64,
    pub confinement: f64,
    pub sequence: Sequence,
}

impl SeedRow {
    /// The row of a finished case (None: it ran no blow and did not fail).
    pub fn of(r: &CaseResult) -> Option<SeedRow> {
        // A case stopped by a numerical failure before its first blow is an incomplete
        // sequence, listed as such, not a case that was never run.
        let mut sequence = r.summary.sequence.clone().or_else(|| {
            r.summary.run.failure.as_ref().map(|f| {
                crate::protocol::measures::Sequence::of(
                    &[],
                    0,
                    0,
                    Some(format!("numerical failure before the first blow: {f}")),
                )
            })
        })?;
        // Case files from before er_first was reported hold the impacts it is read from.
        if sequence.er_first.is_none() {
            sequence.er_first = crate::protocol::measures::Sequence::of(
                &r.summary.blows,
                sequence.counted_from,
                sequence.count,
                None,
            )
            .er_first;
        }
        Some(SeedRow {
            point: r.case.point,
            seed: r.case.seed,
            eta_d: r.case.eta_d,
            rod_length: r.case.rod_length,
            confinement: r
                .summary
                .blows
                .first()
                .map_or(r.case.confinement.unwrap_or(0.0), |b| b.confinement),
            sequence,
        })
    }
}

/// The quantities `cases.csv` gives statistics of, in its column order, with their column
/// prefixes and scales. A collected `summary.json` stores them by name; files written before
/// that stored a list in this order, so the first twelve keep their places.
pub const CASE_QUANTITIES: [(&str, Scale); 13] = [
    ("N", Scale::Log),
    ("N60", Scale::Log),
    ("ER", Scale::Linear),
    ("counted_set", Scale::Linear),
    ("W_H", Scale::Linear),
    ("U_R", Scale::Linear),
    ("E_blow", Scale::Linear),
    ("r_eff", Scale::Linear),
    ("r_p", Scale::Linear),
    ("n60_top", Scale::Log),
    ("er_top", Scale::Linear),
    ("e_soil", Scale::Linear),
    ("er_first", Scale::Linear),
];

fn case_quantity(s: &Sequence, q: &str) -> Option<f64> {
    match q {
        "N" => s.n,
        "N60" => s.n60,
        "ER" => Some(s.er),
        "counted_set" => Some(s.counted_set),
        "W_H" => Some(s.w_h),
        "U_R" => Some(s.u_r),
        "E_blow" => Some(s.e_blow),
        "r_eff" => s.r_eff,
        "r_p" => s.r_p,
        "n60_top" => s.n60_top,
        "er_top" => Some(s.er_top),
        "e_soil" => Some(s.e_soil),
        "er_first" => s.er_first,
        _ => None,
    }
}

/// A sweep point over its complete seeds.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PointStats {
    pub point: usize,
    pub eta_d: f64,
    pub rod_length: f64,
    /// The specimens' confinement σ', Pa.
    #[serde(default)]
    pub confinement: f64,
    /// The seeds whose sequence is complete: the statistics are over these.
    pub seeds: Vec<u64>,
    /// Seeds whose sequence was cut short, with the reason: left out of the statistics.
    #[serde(default)]
    pub incomplete: Vec<(u64, String)>,
    /// Each quantity of [`CASE_QUANTITIES`] that has statistics, by name.
    #[serde(deserialize_with = "stats_by_name")]
    pub stats: BTreeMap<String, Stats>,
}

impl PointStats {
    pub fn get(&self, name: &str) -> Option<Stats> {
        self.stats.get(name).copied()
    }
}

/// A point's statistics as stored: by name, or (files of earlier versions) a list in the
/// order of [`CASE_QUANTITIES`].
#[derive(Deserialize)]
#[serde(untagged)]
enum StoredStats {
    ByName(BTreeMap<String, Option<Stats>>),
    ByPosition(Vec<Option<Stats>>),
}

fn stats_by_name<'de, D: serde::Deserializer<'de>>(
    d: D,
) -> Result<BTreeMap<String, Stats>, D::Error> {
    let named: Vec<(String, Option<Stats>)> = match StoredStats::deserialize(d)? {
        StoredStats::ByName(m) => m.into_iter().collect(),
        StoredStats::ByPosition(v) => {
            if v.len() > CASE_QUANTITIES.len() {
                return Err(serde::de::Error::custom(format!(
                    "{} statistics by position, this spt-vcc knows {} quantities",
                    v.len(),
                    CASE_QUANTITIES.len()
                )));
            }
            CASE_QUANTITIES
                .iter()
                .map(|q| q.0.to_string())
                .zip(v)
                .collect()
        }
    };
    Ok(named
        .into_iter()
        .filter_map(|(k, st)| st.map(|st| (k, st)))
        .collect())
}

/// Every finished case's row, in case order.
pub fn seed_rows(results: &[CaseResult]) -> Vec<SeedRow> {
    results.iter().filter_map(SeedRow::of).collect()
}

/// Group the seeds' rows by sweep point (in point order).
pub fn points(rows: &[SeedRow]) -> Vec<PointStats> {
    let mut ids: Vec<usize> = rows.iter().map(|r| r.point).collect();
    ids.sort_unstable();
    ids.dedup();
    ids.iter()
        .map(|&pt| {
            let rs: Vec<&SeedRow> = rows.iter().filter(|r| r.point == pt).collect();
            let done: Vec<&SeedRow> = rs.iter().copied().filter(|r| r.sequence.complete).collect();
            let stats = CASE_QUANTITIES
                .iter()
                .filter_map(|&(q, scale)| {
                    let x: Vec<f64> = done
                        .iter()
                        .filter_map(|r| case_quantity(&r.sequence, q))
                        .collect();
                    let st = match scale {
                        Scale::Linear => Stats::of(&x),
                        Scale::Log => Stats::of_log(&x),
                    };
                    st.map(|st| (q.to_string(), st))
                })
                .collect();
            PointStats {
                point: pt,
                eta_d: rs[0].eta_d,
                rod_length: rs[0].rod_length,
                confinement: rs[0].confinement,
                seeds: done.iter().map(|r| r.seed).collect(),
                incomplete: rs
                    .iter()
                    .filter(|r| !r.sequence.complete)
                    .map(|r| (r.seed, r.sequence.incomplete.clone().unwrap_or_default()))
                    .collect(),
                stats,
            }
        })
        .collect()
}

/// A number for a CSV cell (empty for None).
fn cell(x: Option<f64>) -> String {
    x.map_or(String::new(), |v| v.to_string())
}

/// `seeds.csv`: one row per (sweep point, seed).
pub fn seeds_csv(rows: &[SeedRow]) -> String {
    let mut w = csv::Writer::from_writer(Vec::new());
    let head = [
        "point",
        "seed",
        "eta_d",
        "rod_length",
        "confinement",
        "blows_counted",
        "counted_set",
        "N",
        "ER",
        "N60",
        "W_H",
        "U_R",
        "E_blow",
        "r_eff",
        "r_p",
        "er_top",
        "n60_top",
        "e_soil",
        "er_first",
        "complete",
    ];
    let _ = w.write_record(head);
    for r in rows {
        let s = &r.sequence;
        let _ = w.write_record([
            r.point.to_string(),
            r.seed.to_string(),
            r.eta_d.to_string(),
            r.rod_length.to_string(),
            r.confinement.to_string(),
            s.blows_counted.to_string(),
            s.counted_set.to_string(),
            cell(s.n),
            s.er.to_string(),
            cell(s.n60),
            s.w_h.to_string(),
            s.u_r.to_string(),
            s.e_blow.to_string(),
            cell(s.r_eff),
            cell(s.r_p),
            s.er_top.to_string(),
            cell(s.n60_top),
            s.e_soil.to_string(),
            cell(s.er_first),
            s.complete.to_string(),
        ]);
    }
    csv_text(w)
}

/// The text a CSV writer into memory holds.
pub(super) fn csv_text(w: csv::Writer<Vec<u8>>) -> String {
    w.into_inner()
        .map(|b| String::from_utf8_lossy(&b).into_owned())
        .unwrap_or_default()
}

/// `cases.csv`: one row per sweep point, `point,eta_d,rod_length,confinement,n_seeds`, then
/// for N and N60 `_gmean,_lnsd,_ci95_low,_ci95_high` and for the others
/// `_mean,_sd,_ci95_low,_ci95_high` (empty where one seed gives none). `n_seeds` counts the
/// complete sequences the row is made of.
pub fn cases_csv(points: &[PointStats]) -> String {
    let mut w = csv::Writer::from_writer(Vec::new());
    let mut head: Vec<String> = ["point", "eta_d", "rod_length", "confinement", "n_seeds"]
        .map(String::from)
        .to_vec();
    for (q, scale) in CASE_QUANTITIES {
        let (c, s) = match scale {
            Scale::Log => ("gmean", "lnsd"),
            Scale::Linear => ("mean", "sd"),
        };
        head.extend([
            format!("{q}_{c}"),
            format!("{q}_{s}"),
            format!("{q}_ci95_low"),
            format!("{q}_ci95_high"),
        ]);
    }
    let _ = w.write_record(&head);
    for p in points {
        let mut row = vec![
            p.point.to_string(),
            p.eta_d.to_string(),
            p.rod_length.to_string(),
            p.confinement.to_string(),
            p.seeds.len().to_string(),
        ];
        for (q, _) in CASE_QUANTITIES {
            match p.get(q) {
                Some(st) => row.extend([
                    st.mean.to_string(),
                    cell(st.sd),
                    cell(st.ci95.map(|c| c.0)),
                    cell(st.ci95.map(|c| c.1)),
                ]),
                None => row.extend([String::new(), String::new(), String::new(), String::new()]),
            }
        }
        let _ = w.write_record(&row);
    }
    csv_text(w)
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn t_quantiles_are_students() {
        // Reference values of the two-sided 95 % quantile (any statistics table).
        for (dof, t) in [(1, 12.7062), (2, 4.3027), (10, 2.2281), (30, 2.0423)] {
            assert!((t95(dof) - t).abs() < 1e-4, "t95({dof}) = {}", t95(dof));
        }
        assert!((t95(100_000) - 1.95997).abs() < 1e-4);
        assert!(t95(0).is_nan());
    }

    #[test]
    fn linear_stats_match_a_hand_computation() {
        // 2, 4, 9: mean 5, variance (9 + 1 + 16)/2 = 13, half-width t(2)·√13/√3.
        let s = Stats::of(&[2.0, 4.0, 9.0]).unwrap();
        assert_eq!((s.n, s.scale), (3, Scale::Linear));
        assert!((s.mean - 5.0).abs() < 1e-12);
        assert!((s.sd.unwrap() - 13f64.sqrt()).abs() < 1e-12);
        let half = 4.302_652_729_749_464 * 13f64.sqrt() / 3f64.sqrt();
        let (lo, hi) = s.ci95.unwrap();
        assert!((hi - 5.0 - half).abs() < 1e-9 && (5.0 - lo - half).abs() < 1e-9);
        let one = Stats::of(&[7.0]).unwrap();
        assert_eq!((one.mean, one.sd, one.ci95), (7.0, None, None));
        assert!(Stats::of(&[]).is_none());
    }

    #[test]
    fn log_stats_are_a_geometric_mean_with_a_positive_interval() {
        // 10, 20, 80: ln mean = ln(16000)/3, so the geometric mean is 16000^(1/3) = 25.198.
        let x = [10.0, 20.0, 80.0];
        let s = Stats::of_log(&x).unwrap();
        assert_eq!(s.scale, Scale::Log);
        assert!((s.mean - 16000f64.powf(1.0 / 3.0)).abs() < 1e-9);
        let ln: Vec<f64> = x.iter().map(|v: &f64| v.ln()).collect();
        let m = ln.iter().sum::<f64>() / 3.0;
        let sd = (ln.iter().map(|v| (v - m).powi(2)).sum::<f64>() / 2.0).sqrt();
        assert!((s.sd.unwrap() - sd).abs() < 1e-12);
        let half = t95(2) * sd / 3f64.sqrt();
        let (lo, hi) = s.ci95.unwrap();
        assert!((lo - (m - half).exp()).abs() < 1e-9 && (hi - (m + half).exp()).abs() < 1e-9);
        // So wide a scatter still gives a positive lower bound, which a linear interval
        // on these values would not.
        assert!(lo > 0.0 && Stats::of(&x).unwrap().ci95.unwrap().0 < 0.0);
        assert!((s.ratio_width().unwrap() - hi / lo).abs() < 1e-12);
        assert!(Stats::of_log(&[1.0, 0.0]).is_none());
    }

    #[test]
    fn point_statistics_are_stored_by_name_and_read_from_older_lists_by_position() {
        let n = Stats::of_log(&[10.0, 20.0]).unwrap();
        let er = Stats::of(&[0.5, 0.7]).unwrap();
        let point = |stats: serde_json::Value| {
            serde_json::json!({"point": 0, "eta_d": 1.0, "rod_length": 10.0, "seeds": [1, 2],
                               "stats": stats})
        };
        // An older file: N, N60 (absent), ER, and nothing after.
        let old: PointStats =
            serde_json::from_value(point(serde_json::json!([n, null, er]))).unwrap();
        assert_eq!(
            (old.get("N"), old.get("N60"), old.get("ER")),
            (Some(n), None, Some(er))
        );
        assert_eq!(old.get("e_soil"), None);
        // Written again, it is an object by name and reads back the same.
        let text = serde_json::to_value(&old).unwrap();
        assert_eq!(text["stats"]["ER"]["mean"], serde_json::json!(er.mean));
        let again: PointStats = serde_json::from_value(text).unwrap();
        assert_eq!(again.stats, old.stats);
        // A list longer than the quantities this binary knows is refused, not shifted.
        let long =
            serde_json::Value::Array(vec![serde_json::json!(null); CASE_QUANTITIES.len() + 1]);
        assert!(serde_json::from_value::<PointStats>(point(long)).is_err());
    }
}
