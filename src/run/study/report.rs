//! A collected study as Markdown: the sweep points' table, the verdicts and the per-case
//! sequence table.

use super::*;

/// "44.1 [38.2, 50.9]": a geometric mean with its log-scale interval, or a mean ± the
/// interval's half-width; the value alone with one seed.
fn show(st: Option<Stats>, scale: f64, digits: usize) -> String {
    match st {
        Some(st) => match (st.ci95, st.scale) {
            (Some((lo, hi)), Scale::Log) => format!(
                "{:.d$} [{:.d$}, {:.d$}]",
                st.mean * scale,
                lo * scale,
                hi * scale,
                d = digits
            ),
            (Some((lo, hi)), Scale::Linear) => format!(
                "{:.d$} ± {:.d$}",
                st.mean * scale,
                0.5 * (hi - lo) * scale,
                d = digits
            ),
            (None, _) => format!("{:.d$}", st.mean * scale, d = digits),
        },
        None => "–".into(),
    }
}

/// A Markdown report of a collected study: a table of the sweep points over their complete
/// seeds (N and N60 as geometric means with their 95 % log-scale intervals, the rest as
/// mean ± half-width), the width of each N60 interval (high / low), the sequences left out,
/// the verdicts, and for a confinement sweep the overburden fit.
pub fn markdown(s: &StudySummary) -> String {
    let swept = distinct(&s.points, |p| p.confinement) > 1;
    let mut out = String::new();
    if swept {
        out += "| σ' (kPa) ";
    }
    out += "| η_d | l (m) | seeds | blows counted | ER | S (mm) | N | N60 | N60 high/low | E_blow (J) | R_eff (kN) | R_p (kN) |\n";
    if swept {
        out += "|---";
    }
    out += "|---|---|---|---|---|---|---|---|---|---|---|---|\n";
    for p in &s.points {
        if swept {
            out += &format!("| {} ", p.confinement / 1e3);
        }
        let counted = s
            .seeds
            .iter()
            .find(|r| r.point == p.point && r.sequence.complete)
            .map_or("–".into(), |r| {
                format!("{}–{}", r.sequence.counted_from, r.sequence.count)
            });
        out += &format!(
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |\n",
            p.eta_d,
            p.rod_length,
            p.seeds.len(),
            counted,
            show(p.get("ER"), 1.0, 3),
            show(p.get("counted_set"), 1e3, 2),
            show(p.get("N"), 1.0, 1),
            show(p.get("N60"), 1.0, 1),
            p.get("N60")
                .and_then(|st| st.ratio_width())
                .map_or("–".into(), |w| format!("{w:.2}")),
            show(p.get("E_blow"), 1.0, 1),
            show(p.get("r_eff"), 1e-3, 1),
            show(p.get("r_p"), 1e-3, 1),
        );
    }
    if s.points.iter().any(|p| p.get("n60_top").is_some()) {
        // Under `wave` also the energy to the first separation, a shorter field record's.
        let first = s.points.iter().any(|p| p.get("er_first").is_some());
        out += "\nThe energy at the rod's top, as the field measures it (er_top = W_H/(m_h·g·h), n60_top = N·er_top/0.6), the work of the rod's weight and the energy into the soil through the sampler";
        out += if first {
            "; er_first is the hammer's work in its first impact over m_h·g·h, what a record cut at the first separation reads:\n\n"
        } else {
            ":\n\n"
        };
        if swept {
            out += "| σ' (kPa) ";
        }
        out += "| η_d | l (m) | er_top | n60_top | U_R (J) | e_soil (J) |";
        out += if first { " er_first |\n" } else { "\n" };
        if swept {
            out += "|---";
        }
        out += "|---|---|---|---|---|---|";
        out += if first { "---|\n" } else { "\n" };
        for p in &s.points {
            if swept {
                out += &format!("| {} ", p.confinement / 1e3);
            }
            out += &format!(
                "| {} | {} | {} | {} | {} | {} |\n",
                p.eta_d,
                p.rod_length,
                show(p.get("er_top"), 1.0, 3),
                show(p.get("n60_top"), 1.0, 1),
                show(p.get("U_R"), 1.0, 1),
                show(p.get("e_soil"), 1.0, 1),
            );
            if first {
                out.pop();
                out += &format!(" {} |\n", show(p.get("er_first"), 1.0, 3));
            }
        }
    }
    let left_out: Vec<String> = s
        .points
        .iter()
        .flat_map(|p| {
            p.incomplete.iter().map(move |(seed, why)| {
                format!(
                    "- η_d = {}, l = {} m, seed {seed}: {why}\n",
                    p.eta_d, p.rod_length
                )
            })
        })
        .collect();
    if !left_out.is_empty() {
        out += "\nSequences left out of the statistics (not complete):\n\n";
        out += &left_out.concat();
    }
    out += &verdicts::markdown(&s.verdicts);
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

/// Each case's blows: how the protocol reached each set (the deepest point, the switch, the
/// end and when) and where the energy went (the servo walls' work beside a pressure
/// boundary's, the ledger's residual), with the counted set at the case's last blow.
pub fn case_table(s: &StudySummary) -> String {
    let swept = s.cases.iter().any(|c| c.case.confinement.is_some());
    let mut out = String::from(if swept { "\n| σ' (kPa) " } else { "\n" });
    out += "| η_d | l (m) | seed | blow | deepest (mm) | Δρ (mm) | quake (mm) | t_switch (ms) | end | t_eq (ms) | E_blow (J) | wall work (J) | confinement work (J) | residual / E_blow |\n";
    out += if swept { "|---" } else { "" };
    out += "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n";
    for c in &s.cases {
        for b in &c.summary.blows {
            if let Some(sigma) = c.case.confinement {
                out += &format!("| {} ", sigma / 1e3);
            }
            let end = match b.end {
                BlowEnd::Rest => "rest",
                BlowEnd::MaxDuration => "max_duration",
                BlowEnd::Cancelled => "cancelled",
            };
            out += &format!(
                "| {} | {} | {} | {} | {:.2} | {:.2} | {:.2} | {} | {} | {:.1} | {:.1} | {:.1} | {:.1} | {:.1e} |\n",
                c.case.eta_d,
                c.case.rod_length,
                c.case.seed,
                b.blow,
                b.penetration_peak * 1e3,
                b.penetration * 1e3,
                b.quake * 1e3,
                b.t_switch.map_or("–".into(), |t| format!("{:.1}", t * 1e3)),
                end,
                b.t_eq * 1e3,
                b.e_blow,
                b.ledger.wall_work,
                b.ledger.confinement_work,
                b.ledger.residual / b.e_blow,
            );
        }
        if let (Some(seq), Some(first)) = (&c.summary.sequence, c.summary.blows.first()) {
            out += &format!(
                "{}| seating sink {:.2} mm; counted blows {}–{}: S = {:.2} mm, N = {}, N60 = {}{} |\n",
                if swept { "| " } else { "" },
                first.seating_sink * 1e3,
                seq.counted_from,
                seq.count,
                seq.counted_set * 1e3,
                seq.n.map_or("–".into(), |n| format!("{n:.1}")),
                seq.n60.map_or("–".into(), |n| format!("{n:.1}")),
                seq.incomplete
                    .as_ref()
                    .map_or(String::new(), |w| format!(" (not complete: {w})")),
            );
        }
    }
    out
}
