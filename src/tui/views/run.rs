//! The run screen: progress, the blow charts, the blow table and the log around the chamber.

use super::chamber::render_chamber;
use super::*;
use crate::protocol::series;

pub(super) fn render_run(app: &App, area: Rect, buf: &mut Buffer) {
    let recording = recording_line(&app.run_recording);
    let [gauge_area, info_area, rec_area, main] = Layout::vertical([
        Constraint::Length(1),
        Constraint::Length(1),
        Constraint::Length(u16::from(recording.is_some())),
        Constraint::Min(0),
    ])
    .areas(area);
    render_gauge(app, gauge_area, buf);
    render_info(app, info_area, buf);
    if let Some(line) = recording {
        Paragraph::new(line).render(rec_area, buf);
    }
    if app.zoomed {
        render_pane(app, app.focus, main, buf);
        return;
    }
    let tall = area.height >= WIDE.1;
    let bottom_h = if tall {
        main.height * 35 / 100
    } else {
        7.min(main.height / 2)
    };
    let [middle, bottom] =
        Layout::vertical([Constraint::Min(0), Constraint::Length(bottom_h)]).areas(main);
    let [charts, chamber] =
        Layout::horizontal([Constraint::Percentage(62), Constraint::Percentage(38)]).areas(middle);
    render_pane(app, Pane::Charts, charts, buf);
    render_pane(app, Pane::Chamber, chamber, buf);
    if area.width >= WIDE.0 {
        // The table needs ~64 columns; the log gets the rest.
        let table_w = (bottom.width * 60 / 100).clamp(64, 96);
        let [table, log] =
            Layout::horizontal([Constraint::Length(table_w), Constraint::Min(0)]).areas(bottom);
        render_pane(app, Pane::Blows, table, buf);
        render_pane(app, Pane::Log, log, buf);
    } else {
        render_pane(app, Pane::Blows, bottom, buf);
    }
}

fn render_pane(app: &App, pane: Pane, area: Rect, buf: &mut Buffer) {
    let focused = app.focus == pane;
    match pane {
        Pane::Charts => render_charts(&app.live, focused, area, buf),
        Pane::Chamber => render_chamber(app, focused, area, buf),
        Pane::Blows => render_blows(app, focused, area, buf),
        Pane::Log => render_log(app, focused, area, buf),
    }
}

fn render_gauge(app: &App, area: Rect, buf: &mut Buffer) {
    let (ratio, label) = match (&app.run, &app.live.progress) {
        (_, Some(p)) => {
            let eta = p
                .eta_seconds
                .map_or("ETA —".into(), |s| format!("ETA {}", fmt_duration(s)));
            let paused = if app
                .run
                .as_ref()
                .is_some_and(|r| r.state == RunState::Paused)
            {
                "PAUSED · "
            } else {
                ""
            };
            (
                p.fraction.clamp(0.0, 1.0),
                format!(
                    "{paused}{} · {:.1}% · {eta} · {} particle-steps/s",
                    p.phase.label(),
                    p.fraction * 100.0,
                    fmt_sig(p.particle_steps_per_second, 3)
                ),
            )
        }
        (Some(_), None) => (0.0, "starting…".into()),
        (None, None) => (0.0, "idle: press r to run the current preset".into()),
    };
    Gauge::default()
        .ratio(ratio)
        .label(label)
        .gauge_style(Style::new().fg(Color::Blue).bg(Color::Black))
        .use_unicode(true)
        .render(area, buf);
}

fn render_info(app: &App, area: Rect, buf: &mut Buffer) {
    let mut parts = vec![];
    if let Some(run) = &app.run {
        parts.push(format!("run {} {}", run.id, run.label));
    }
    if let Some(p) = &app.live.progress {
        parts.push(format!("step {}", p.step));
        parts.push(format!("t {} s", fmt_sig(p.sim_time, 4)));
        parts.push(format!("Δt {:.2e} s", p.dt));
        parts.push(format!(
            "σ t/b/l {:.0}/{:.0}/{:.0} kPa",
            p.wall_stress[0] / 1e3,
            p.wall_stress[1] / 1e3,
            p.wall_stress[2] / 1e3
        ));
        parts.push(format!("unbal {:.3}", p.unbalanced));
    }
    if !app.queue.is_empty() {
        parts.push(format!("queue {}", app.queue.len()));
    }
    if parts.is_empty() {
        parts.push("no run yet · r run · s queue sweep · ←/→ pane · z zoom".into());
    }
    Paragraph::new(parts.join(" │ "))
        .style(Style::new().fg(Color::Gray))
        .render(area, buf);
}

/// Where the latest run records and the command that opens it, `None` when it records
/// nothing.
fn recording_line(rec: &crate::tui::Recording) -> Option<Line<'static>> {
    use crate::tui::Recording;
    let quote = |p: &std::path::Path| {
        let text = p.to_string_lossy().into_owned();
        shlex::try_quote(&text).map_or(text.clone(), |q| q.into_owned())
    };
    let (what, how, command) = match rec {
        Recording::Off => return None,
        Recording::Save(p) => (
            format!("recording {}", p.display()),
            "open it with",
            format!("rerun {}", quote(p)),
        ),
        Recording::Connect(a) => (
            format!("streaming to {a}"),
            "a viewer listens after",
            "rerun".to_string(),
        ),
        Recording::Vtk(d) => (
            format!("ParaView frames in {}", d.display()),
            "open them with",
            format!("paraview {}", quote(&d.join(crate::sinks::vtk::COLLECTION))),
        ),
    };
    Some(Line::from(vec![
        Span::styled(format!("{what} · {how} "), Style::new().fg(Color::Gray)),
        Span::styled(command, Style::new().fg(Color::Cyan).bold()),
    ]))
}

/// A chart line: label, colour, points.
type Series<'a> = (&'a str, Color, Vec<(f64, f64)>);

/// One small chart of a few series.
fn chart(
    title: &str,
    series: &[Series<'_>],
    x_max: f64,
    focused: bool,
    area: Rect,
    buf: &mut Buffer,
) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for (_, _, pts) in series {
        for (_, y) in pts {
            if y.is_finite() {
                lo = lo.min(*y);
                hi = hi.max(*y);
            }
        }
    }
    if !lo.is_finite() {
        (lo, hi) = (0.0, 1.0);
    }
    if hi - lo < 1e-12 * (1.0 + hi.abs()) {
        (lo, hi) = (lo - 1.0, hi + 1.0);
    }
    // A bound within a thousandth of the range of zero is zero (not "6.36e-6" on an axis
    // in mm).
    let range = hi - lo;
    if lo.abs() < 1e-3 * range {
        lo = 0.0;
    }
    if hi.abs() < 1e-3 * range {
        hi = 0.0;
    }
    let datasets = series
        .iter()
        .map(|(name, color, pts)| {
            Dataset::default()
                .name(*name)
                .marker(Marker::Braille)
                .graph_type(GraphType::Line)
                .style(Style::new().fg(*color))
                .data(pts)
        })
        .collect();
    let block = Block::new()
        .borders(Borders::TOP)
        .title(title.to_string())
        .border_style(focus_style(focused));
    Chart::new(datasets)
        .block(block)
        .x_axis(
            Axis::default()
                .bounds([0.0, x_max])
                .labels(["0".to_string(), format!("{} ms", fmt_sig(x_max, 3))])
                .style(Style::new().fg(Color::DarkGray)),
        )
        .y_axis(
            Axis::default()
                .bounds([lo, hi])
                .labels([fmt_sig(lo, 3), fmt_sig(hi, 3)])
                .style(Style::new().fg(Color::DarkGray)),
        )
        .legend_position(if series.len() > 1 {
            Some(ratatui::widgets::LegendPosition::TopLeft)
        } else {
            None
        })
        .hidden_legend_constraints((Constraint::Percentage(60), Constraint::Percentage(60)))
        .render(area, buf);
}

fn render_charts(live: &crate::tui::app::Live, focused: bool, area: Rect, buf: &mut Buffer) {
    let samples = &live.samples[..];
    let blow = samples.last().map(|s| s.blow);
    let outer = Block::bordered()
        .title(match blow {
            Some(b) => format!(" Blow {b} time series "),
            None => " Blow time series (no samples yet) ".into(),
        })
        .border_style(focus_style(focused));
    let inner = outer.inner(area);
    outer.render(area, buf);
    // A series of the shared table, divided by `unit` (1e3 for kN).
    let series = |column: &str, unit: f64| -> Vec<(f64, f64)> {
        let get = series::series(column).get;
        samples.iter().map(|s| (s.t * 1e3, get(s) / unit)).collect()
    };
    let x_max = samples.last().map_or(1.0, |s| (s.t * 1e3).max(1e-6));
    let [top, bot] =
        Layout::vertical([Constraint::Percentage(50), Constraint::Percentage(50)]).areas(inner);
    let [a, b] =
        Layout::horizontal([Constraint::Percentage(50), Constraint::Percentage(50)]).areas(top);
    let [c, d] =
        Layout::horizontal([Constraint::Percentage(50), Constraint::Percentage(50)]).areas(bot);
    // F_top is the force at the rod's top: the imposed F_drv on the rigid rod, the hammer's
    // contact force under `wave`; F_soil is what the sand returns at the sampler.
    chart(
        "F_top F_soil kN",
        &[
            ("F_top", Color::Red, series("f_top_N", 1e3)),
            ("F_soil", Color::Green, series("f_soil_N", 1e3)),
        ],
        x_max,
        focused,
        a,
        buf,
    );
    chart(
        "v rod m/s",
        &[("v", Color::Cyan, series("velocity_m_s", 1.0))],
        x_max,
        focused,
        b,
        buf,
    );
    // The settling stage in its own colour: where it starts is the blow's switch. The set is
    // the run's cumulative one, the earlier blows' sets included.
    let before = live.set_before;
    let stage = |settling: bool| -> Vec<(f64, f64)> {
        samples
            .iter()
            .filter(|s| s.settling == settling)
            .map(|s| (s.t * 1e3, (before + s.penetration) * 1e3))
            .collect()
    };
    chart(
        "cumulative set mm",
        &[
            ("dynamic", Color::Green, stage(false)),
            ("settling", Color::Blue, stage(true)),
        ],
        x_max,
        focused,
        c,
        buf,
    );
    chart(
        "W_H U_R E_blow J",
        &[
            ("W_H", Color::Yellow, series("w_h_J", 1.0)),
            ("U_R", Color::Magenta, series("u_r_J", 1.0)),
            ("E_blow", Color::White, series("e_blow_J", 1.0)),
        ],
        x_max,
        focused,
        d,
        buf,
    );
}

/// A row per case (η_d, l, σ) that ran on two seeds or more: over the seeds' counted
/// sequences (each run's last row), N and N60 as geometric means with their 95 % interval,
/// the sets and ER as mean ± half-width.
fn seed_rows(app: &App) -> Vec<Row<'static>> {
    use crate::run::study::Stats;
    /// (η_d, l, σ), each seed's last row.
    type Group<'a> = ((f64, f64, f64), Vec<&'a crate::tui::app::BlowRow>);
    let mut groups: Vec<Group> = Vec::new();
    for r in &app.blows {
        let b = &r.result;
        let key = (b.eta_d, b.rod_length, b.confinement);
        match groups.iter_mut().find(|g| g.0 == key) {
            Some(g) => match g.1.iter_mut().find(|x| x.seed == r.seed) {
                // A later blow of the same run carries the sequence further.
                Some(x) if x.run == r.run => *x = r,
                Some(_) => {}
                None => g.1.push(r),
            },
            None => groups.push((key, vec![r])),
        }
    }
    let show = |s: Option<Stats>, scale: f64, p: usize| -> String {
        match s {
            Some(s) => match (s.ci95, s.scale) {
                (Some((lo, hi)), crate::run::study::Scale::Log) => {
                    format!("{:.p$}[{:.p$},{:.p$}]", s.mean, lo, hi)
                }
                (Some((lo, hi)), _) => {
                    format!("{:.p$}±{:.p$}", s.mean * scale, 0.5 * (hi - lo) * scale)
                }
                (None, _) => format!("{:.p$}", s.mean * scale),
            },
            None => "—".into(),
        }
    };
    groups
        .into_iter()
        .filter(|g| g.1.len() >= 2)
        .map(|((eta, l, _sigma), rows)| {
            let seqs: Vec<_> = rows.iter().map(|r| &r.sequence).collect();
            Row::new(vec![
                "μ".to_string(),
                format!("{}s", rows.len()),
                format!("{eta:.3}"),
                format!("{l:.1}"),
                String::new(),
                show(
                    Stats::of(&seqs.iter().map(|q| q.counted_set).collect::<Vec<_>>()),
                    1e3,
                    2,
                ),
                show(
                    Stats::of_log(&seqs.iter().filter_map(|q| q.n).collect::<Vec<_>>()),
                    1.0,
                    1,
                ),
                show(
                    Stats::of(&seqs.iter().map(|q| q.er).collect::<Vec<_>>()),
                    1.0,
                    3,
                ),
                show(
                    Stats::of_log(&seqs.iter().filter_map(|q| q.n60).collect::<Vec<_>>()),
                    1.0,
                    1,
                ),
                "95%".to_string(),
                String::new(),
            ])
            .style(Style::new().fg(Color::Yellow))
        })
        .collect()
}

/// The blows, each with its own set and the run's counted sequence up to it (S, and the
/// N and N60 it gives: the standard's count over blows j … this one).
fn render_blows(app: &App, focused: bool, area: Rect, buf: &mut Buffer) {
    let header = Row::new([
        "run", "#", "η_d", "l m", "Δρ mm", "S mm", "N", "ER", "N60", "end", "resid J",
    ])
    .style(Style::new().bold().underlined());
    let opt = |x: Option<f64>| x.map_or("—".into(), |v| format!("{v:.1}"));
    let mut rows: Vec<Row<'_>> = app
        .blows
        .iter()
        .map(|r| {
            let (b, q) = (&r.result, &r.sequence);
            let counted = b.blow >= q.counted_from;
            Row::new(vec![
                r.run.to_string(),
                b.blow.to_string(),
                format!("{:.3}", b.eta_d),
                format!("{:.1}", b.rod_length),
                format!("{:.2}", b.penetration * 1e3),
                if counted {
                    format!("{:.2}", q.counted_set * 1e3)
                } else {
                    "seat".into()
                },
                if counted { opt(q.n) } else { "—".into() },
                format!("{:.3}", b.er),
                if counted { opt(q.n60) } else { "—".into() },
                match b.end {
                    BlowEnd::Rest => "rest".into(),
                    BlowEnd::MaxDuration => "max".into(),
                    BlowEnd::Cancelled => "cncl".into(),
                },
                fmt_sig(b.ledger.residual, 3),
            ])
        })
        .collect();
    rows.extend(seed_rows(app));
    // Fits a 62-column pane; the seeds' interval rows need a wider one.
    let widths = [
        Constraint::Length(3),
        Constraint::Length(2),
        Constraint::Length(5),
        Constraint::Length(4),
        Constraint::Length(6),
        Constraint::Length(6),
        Constraint::Length(5),
        Constraint::Length(5),
        Constraint::Length(5),
        Constraint::Length(4),
        Constraint::Min(6),
    ];
    let table = Table::new(rows, widths)
        .header(header)
        .row_highlight_style(if focused {
            Style::new().bg(Color::DarkGray)
        } else {
            Style::new()
        })
        .block(
            Block::bordered()
                .title(format!(" Blows ({}) ", app.blows.len()))
                .border_style(focus_style(focused)),
        );
    let mut state =
        TableState::default().with_selected((!app.blows.is_empty()).then_some(app.blow_scroll));
    StatefulWidget::render(table, area, buf, &mut state);
}

fn render_log(app: &App, focused: bool, area: Rect, buf: &mut Buffer) {
    let visible = area.height.saturating_sub(2) as usize;
    let end = app.log.len().saturating_sub(app.log_scroll);
    let start = end.saturating_sub(visible);
    let lines: Vec<Line<'_>> = app
        .log
        .range(start..end)
        .map(|(lvl, l)| Line::styled(l.as_str(), level_style(*lvl)))
        .collect();
    Paragraph::new(lines)
        .block(
            Block::bordered()
                .title(" Log ")
                .border_style(focus_style(focused)),
        )
        .render(area, buf);
}

// ---------------------------------------------------------------- overlays
