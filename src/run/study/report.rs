//! A collected study as Markdown: the sweep points' table and the per-case ledger table.

use super::*;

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
pub(super) fn distinct(pts: &[PointStats], f: fn(&PointStats) -> f64) -> usize {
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
