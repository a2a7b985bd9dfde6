//! Drawing the [`App`]: header, one screen, status bar, overlays. Pure functions of the
//! state, so `TestBackend` tests see exactly what a terminal would.

use super::app::{App, Level, Overlay, Pane, RunState, Screen};
use super::params::Param;
use crate::protocol::events::{BlowEnd, BlowSample, Frame};
use ratatui::buffer::Buffer;
use ratatui::layout::{Alignment, Constraint, Layout, Rect};
use ratatui::style::{Color, Modifier, Style};
use ratatui::symbols::Marker;
use ratatui::text::{Line, Span, Text};
use ratatui::widgets::canvas::{Canvas, Line as CLine, Painter, Points, Shape};
use ratatui::widgets::{
    Axis, Block, Borders, Chart, Clear, Dataset, Gauge, GraphType, List, ListItem, ListState,
    Paragraph, Row, StatefulWidget, Table, TableState, Widget, Wrap,
};

/// Width from which the run screen shows the log beside the blows table, and height from
/// which the bottom row grows with the terminal.
const WIDE: (u16, u16) = (100, 36);

impl Widget for &App {
    fn render(self, area: Rect, buf: &mut Buffer) {
        let [header, body, status] = Layout::vertical([
            Constraint::Length(1),
            Constraint::Min(0),
            Constraint::Length(1),
        ])
        .areas(area);
        render_header(self, header, buf);
        match self.screen {
            Screen::Presets => render_picker(self, body, buf),
            Screen::Params => render_params(self, body, buf),
            Screen::Run => render_run(self, body, buf),
        }
        render_status(self, status, buf);
        match self.overlay {
            Some(Overlay::Help) => render_help(area, buf),
            Some(Overlay::ConfirmQuit) => render_confirm(area, buf),
            None => {}
        }
    }
}

impl App {
    /// Draw into a ratatui frame.
    pub fn render(&self, frame: &mut ratatui::Frame<'_>) {
        frame.render_widget(self, frame.area());
    }
}

fn focus_style(on: bool) -> Style {
    if on {
        Style::new().fg(Color::Yellow)
    } else {
        Style::new().fg(Color::DarkGray)
    }
}

fn render_header(app: &App, area: Rect, buf: &mut Buffer) {
    let mut spans = vec![
        Span::styled(" spt-vcc ", Style::new().bold().reversed()),
        Span::raw(" "),
    ];
    for (k, s) in Screen::ALL.iter().enumerate() {
        let text = format!(" {} {} ", k + 1, s.title());
        let style = if *s == app.screen {
            Style::new().fg(Color::Black).bg(Color::Cyan).bold()
        } else {
            Style::new().fg(Color::Gray)
        };
        spans.push(Span::styled(text, style));
        spans.push(Span::raw(" "));
    }
    if let Some((p, _)) = &app.current {
        spans.push(Span::styled(
            format!(" preset: {}", p.name),
            Style::new().fg(Color::Green),
        ));
    }
    Paragraph::new(Line::from(spans)).render(area, buf);
}

fn state_text(app: &App) -> (String, Color) {
    if app.quitting() {
        return (
            "quitting: waiting for the run to end…".into(),
            Color::Yellow,
        );
    }
    match &app.run {
        None => ("idle".into(), Color::Gray),
        Some(run) => {
            let phase = app
                .live
                .phase
                .map(|p| p.label())
                .unwrap_or_else(|| "starting".into());
            match run.state {
                RunState::Running => (format!("● run {} {}", run.id, phase), Color::Green),
                RunState::Paused => (format!("⏸ run {} paused ({phase})", run.id), Color::Yellow),
                RunState::Cancelling => (format!("✗ run {} cancelling…", run.id), Color::Red),
            }
        }
    }
}

fn render_status(app: &App, area: Rect, buf: &mut Buffer) {
    let (state, color) = state_text(app);
    let right = match app.stats.max_ms {
        m if m > 0.0 => format!(" frame ≤{m:.0} ms │ ? help "),
        _ => " ? help │ q quit ".to_string(),
    };
    let [left_area, right_area] = Layout::horizontal([
        Constraint::Min(0),
        Constraint::Length(right.chars().count() as u16),
    ])
    .areas(area);
    let mut spans = vec![Span::styled(
        format!(" {state} "),
        Style::new().fg(Color::Black).bg(color),
    )];
    if let Some((lvl, line)) = app.log.back() {
        spans.push(Span::styled(format!(" {line}"), level_style(*lvl)));
    }
    Paragraph::new(Line::from(spans)).render(left_area, buf);
    Paragraph::new(right)
        .style(Style::new().fg(Color::Black).bg(Color::Gray))
        .render(right_area, buf);
}

fn level_style(l: Level) -> Style {
    match l {
        Level::Info => Style::new(),
        Level::Warn => Style::new().fg(Color::Yellow),
        Level::Error => Style::new().fg(Color::Red),
    }
}

// ---------------------------------------------------------------- presets

fn render_picker(app: &App, area: Rect, buf: &mut Buffer) {
    let [list_area, detail_area] =
        Layout::horizontal([Constraint::Percentage(50), Constraint::Percentage(50)]).areas(area);
    let items: Vec<ListItem<'_>> = app
        .presets
        .iter()
        .map(|e| {
            let head = Line::from(vec![
                Span::styled(e.name(), Style::new().bold()),
                Span::styled(
                    format!("  {}", e.file_name()),
                    Style::new().fg(Color::DarkGray),
                ),
            ]);
            let second = match &e.preset {
                Ok(p) if p.description.is_empty() => {
                    Line::styled("  (no description)", Style::new().fg(Color::DarkGray))
                }
                Ok(p) => Line::raw(format!("  {}", p.description)),
                Err(err) => Line::styled(
                    format!(
                        "  ✗ {}",
                        err.lines()
                            .last()
                            .unwrap_or("")
                            .trim()
                            .trim_start_matches("- ")
                    ),
                    Style::new().fg(Color::Red),
                ),
            };
            ListItem::new(Text::from(vec![head, second]))
        })
        .collect();
    let mut title_bottom = " Enter open · / find · u rescan ".to_string();
    if let Some(s) = &app.search {
        title_bottom = format!(" find: {s}▏ ");
    }
    let block = Block::bordered()
        .title(format!(" Presets ({}) ", app.presets_dir.display()))
        .title_bottom(title_bottom)
        .border_style(focus_style(true));
    if items.is_empty() {
        Paragraph::new(format!(
            "no *.toml presets in {}",
            app.presets_dir.display()
        ))
        .wrap(Wrap { trim: true })
        .block(block)
        .render(list_area, buf);
    } else {
        let list = List::new(items)
            .block(block)
            .highlight_symbol("▶ ")
            .highlight_style(Style::new().bg(Color::DarkGray));
        let mut state = ListState::default().with_selected(Some(app.picker_index));
        StatefulWidget::render(list, list_area, buf, &mut state);
    }

    let block = Block::bordered()
        .title(" Details ")
        .border_style(focus_style(false));
    let text = match app.presets.get(app.picker_index) {
        None => Text::raw(""),
        Some(e) => match &e.preset {
            Err(err) => Text::from(
                std::iter::once(Line::styled(
                    "Cannot load this preset:",
                    Style::new().fg(Color::Red).bold(),
                ))
                .chain(
                    err.lines()
                        .map(|l| Line::styled(l.to_string(), Style::new().fg(Color::Red))),
                )
                .collect::<Vec<_>>(),
            ),
            Ok(p) => {
                let rec = super::engine::Recording::Off;
                let mut lines = vec![
                    Line::styled(p.name.clone(), Style::new().bold()),
                    Line::raw(p.description.clone()),
                    Line::raw(""),
                ];
                for param in &Param::ALL[..5] {
                    lines.push(Line::from(vec![
                        Span::styled(
                            format!("{:<24}", param.label()),
                            Style::new().fg(Color::Gray),
                        ),
                        Span::raw(format!("{} {}", param.value_text(p, &rec), param.unit())),
                    ]));
                }
                if let Some(sw) = &p.sweep {
                    if !sw.eta_d.is_empty() {
                        lines.push(Line::raw(format!("sweep η_d: {:?}", sw.eta_d)));
                    }
                    if !sw.rod_length.is_empty() {
                        lines.push(Line::raw(format!("sweep l: {:?} m", sw.rod_length)));
                    }
                    if !sw.confinement.is_empty() {
                        let kpa: Vec<f64> = sw.confinement.iter().map(|c| c / 1e3).collect();
                        lines.push(Line::raw(format!("sweep σ': {kpa:?} kPa")));
                    }
                }
                lines.push(Line::styled(
                    e.path.display().to_string(),
                    Style::new().fg(Color::DarkGray),
                ));
                Text::from(lines)
            }
        },
    };
    Paragraph::new(text)
        .wrap(Wrap { trim: false })
        .block(block)
        .render(detail_area, buf);
}

// ---------------------------------------------------------------- parameters

fn render_params(app: &App, area: Rect, buf: &mut Buffer) {
    let [table_area, msg_area, info_area] = Layout::vertical([
        Constraint::Length(Param::ALL.len() as u16 + 3),
        Constraint::Length(4),
        Constraint::Min(0),
    ])
    .areas(area);
    let title = match &app.current {
        Some((p, path)) => format!(" Parameters of {} ({}) ", p.name, path.display()),
        None => " Parameters (no preset open) ".into(),
    };
    let wide = area.width >= 110;
    let mut header = vec!["parameter", "value", "unit", "limits"];
    if wide {
        header.push("preset key");
    }
    let rows: Vec<Row<'_>> = Param::ALL
        .iter()
        .map(|param| {
            let value = match (&app.editing, &app.current) {
                (Some(f), _) if f.param == *param => Span::styled(
                    format!("{}▏", f.buffer),
                    Style::new().fg(Color::Black).bg(Color::Yellow),
                ),
                (_, Some((p, _))) => Span::raw(param.value_text(p, &app.recording)),
                (_, None) => Span::raw("—"),
            };
            let mut cells = vec![
                Line::raw(param.label()),
                Line::from(value),
                Line::raw(param.unit()),
                Line::styled(param.limits(), Style::new().fg(Color::DarkGray)),
            ];
            if wide {
                cells.push(Line::styled(param.key(), Style::new().fg(Color::DarkGray)));
            }
            Row::new(cells)
        })
        .collect();
    let mut widths = vec![
        Constraint::Length(23),
        Constraint::Min(16),
        Constraint::Length(4),
        Constraint::Length(20),
    ];
    if wide {
        widths.push(Constraint::Length(22));
    }
    let table = Table::new(rows, widths)
        .header(Row::new(header).style(Style::new().bold().underlined()))
        .row_highlight_style(Style::new().bg(Color::DarkGray))
        .highlight_symbol("▶ ")
        .block(
            Block::bordered()
                .title(title)
                .border_style(focus_style(true)),
        );
    let mut state = TableState::default().with_selected(Some(app.param_index));
    StatefulWidget::render(table, table_area, buf, &mut state);

    let param = app.selected_param();
    let msg: Vec<Line<'_>> = if let Some(f) = &app.editing {
        vec![
            Line::raw(format!(
                "Type {} in {} {}",
                f.param.label(),
                f.param.unit(),
                f.param.limits()
            )),
            Line::styled("Enter apply · Esc cancel", Style::new().fg(Color::DarkGray)),
        ]
    } else {
        match &app.param_message {
            Some(Err(e)) => vec![
                Line::styled(format!("✗ {e}"), Style::new().fg(Color::Red).bold()),
                Line::styled(
                    format!(
                        "refused; kept {} = {} {}",
                        param.label(),
                        app.current
                            .as_ref()
                            .map_or("—".into(), |(p, _)| param.value_text(p, &app.recording)),
                        param.unit()
                    ),
                    Style::new().fg(Color::Red),
                ),
            ],
            Some(Ok(note)) => vec![Line::styled(
                format!("✓ {note}"),
                Style::new().fg(Color::Green),
            )],
            None => vec![Line::styled(
                "←/→ step · Enter type a value · r run with these values",
                Style::new().fg(Color::DarkGray),
            )],
        }
    };
    Paragraph::new(msg)
        .wrap(Wrap { trim: true })
        .block(Block::bordered().title(" Edit "))
        .render(msg_area, buf);

    if let Some((p, _)) = &app.current {
        let mut lines = vec![];
        if let Some(r) = &p.rod {
            lines.push(Line::raw(format!(
                "rod: d = {} m, a = {} m², m_r = {:.1} kg",
                r.diameter,
                r.area,
                r.mass()
            )));
        }
        if let Some(h) = &p.hammer {
            lines.push(Line::raw(format!(
                "hammer: {} kg dropped {} m (theoretical energy {:.0} J)",
                h.mass,
                h.drop,
                h.mass * p.gravity.acceleration * h.drop
            )));
        }
        lines.push(Line::raw(format!(
            "chamber: D = {} m, H = {} m, porosity {}",
            p.chamber.diameter, p.chamber.height, p.specimen.porosity
        )));
        if !app.queue.is_empty() {
            lines.push(Line::raw(format!("queued runs: {}", app.queue.len())));
        }
        Paragraph::new(lines)
            .wrap(Wrap { trim: true })
            .block(
                Block::bordered()
                    .title(" Preset ")
                    .border_style(focus_style(false)),
            )
            .render(info_area, buf);
    }
}

// ---------------------------------------------------------------- run

fn render_run(app: &App, area: Rect, buf: &mut Buffer) {
    let [gauge_area, info_area, main] = Layout::vertical([
        Constraint::Length(1),
        Constraint::Length(1),
        Constraint::Min(0),
    ])
    .areas(area);
    render_gauge(app, gauge_area, buf);
    render_info(app, info_area, buf);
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
        Pane::Charts => render_charts(&app.live.samples, focused, area, buf),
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

fn render_charts(samples: &[BlowSample], focused: bool, area: Rect, buf: &mut Buffer) {
    let blow = samples.last().map(|s| s.blow);
    let outer = Block::bordered()
        .title(match blow {
            Some(b) => format!(" Blow {b} time series "),
            None => " Blow time series (no samples yet) ".into(),
        })
        .border_style(focus_style(focused));
    let inner = outer.inner(area);
    outer.render(area, buf);
    let series = |f: fn(&BlowSample) -> f64| -> Vec<(f64, f64)> {
        samples.iter().map(|s| (s.t * 1e3, f(s))).collect()
    };
    let x_max = samples.last().map_or(1.0, |s| (s.t * 1e3).max(1e-6));
    let [top, bot] =
        Layout::vertical([Constraint::Percentage(50), Constraint::Percentage(50)]).areas(inner);
    let [a, b] =
        Layout::horizontal([Constraint::Percentage(50), Constraint::Percentage(50)]).areas(top);
    let [c, d] =
        Layout::horizontal([Constraint::Percentage(50), Constraint::Percentage(50)]).areas(bot);
    chart(
        "F_drv kN",
        &[("F_drv", Color::Red, series(|s| s.f_drv / 1e3))],
        x_max,
        focused,
        a,
        buf,
    );
    chart(
        "v rod m/s",
        &[("v", Color::Cyan, series(|s| s.velocity))],
        x_max,
        focused,
        b,
        buf,
    );
    // The settling stage in its own colour: where it starts is the blow's switch.
    let stage = |settling: bool| -> Vec<(f64, f64)> {
        samples
            .iter()
            .filter(|s| s.settling == settling)
            .map(|s| (s.t * 1e3, s.penetration * 1e3))
            .collect()
    };
    chart(
        "penetration mm",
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
            ("W_H", Color::Yellow, series(|s| s.w_h)),
            ("U_R", Color::Magenta, series(|s| s.u_r)),
            ("E_blow", Color::White, series(|s| s.e_blow)),
        ],
        x_max,
        focused,
        d,
        buf,
    );
}

const SPEED_COLORS: [Color; 5] = [
    Color::Blue,
    Color::Cyan,
    Color::Green,
    Color::Yellow,
    Color::Red,
];

fn render_chamber(app: &App, focused: bool, area: Rect, buf: &mut Buffer) {
    let Some(frame) = app.live.frame.as_deref() else {
        Paragraph::new("no particle frame yet")
            .alignment(Alignment::Center)
            .block(
                Block::bordered()
                    .title(" Chamber x=0 slice ")
                    .border_style(focus_style(focused)),
            )
            .render(area, buf);
        return;
    };
    let half_width = app
        .current
        .as_ref()
        .map_or(f64::INFINITY, |(p, _)| p.record.subset_width);
    let title = format!(
        " Slice |x|<{} m · {} · t {} s ",
        fmt_sig(half_width, 2),
        frame.blow.map_or("prep".into(), |b| format!("blow {b}")),
        fmt_sig(frame.sim_time, 4)
    );
    draw_chamber(frame, half_width, title, focused, area, buf);
}

/// A circle outline with about one point per dot of its circumference (ratatui's `Circle`
/// paints 360 points whatever its size, too slow for the thousands of a full-scale slice).
struct Ring {
    x: f64,
    y: f64,
    radius: f64,
    /// Canvas dots per metre along x (the finer axis bounds the point count).
    dots_per_m: f64,
    color: Color,
}

/// Unit circle in [`RING_POINTS`] steps, shared by every ring (no trigonometry per draw).
const RING_POINTS: usize = 64;
fn unit_circle() -> &'static [(f64, f64); RING_POINTS] {
    static TABLE: std::sync::OnceLock<[(f64, f64); RING_POINTS]> = std::sync::OnceLock::new();
    TABLE.get_or_init(|| {
        std::array::from_fn(|k| {
            let (s, c) = (std::f64::consts::TAU * k as f64 / RING_POINTS as f64).sin_cos();
            (c, s)
        })
    })
}

impl Shape for Ring {
    fn draw(&self, painter: &mut Painter) {
        // About 1.5 points per dot of circumference, as a stride through the shared table.
        let n = (1.5 * std::f64::consts::TAU * self.radius * self.dots_per_m).ceil() as usize;
        let stride = (RING_POINTS / n.clamp(4, RING_POINTS)).max(1);
        for &(c, s) in unit_circle().iter().step_by(stride) {
            if let Some((gx, gy)) =
                painter.get_point(self.x + self.radius * c, self.y + self.radius * s)
            {
                painter.paint(gx, gy, self.color);
            }
        }
    }
}

/// Particles of the slice on the (y, z) plane, the walls and the rod.
fn draw_chamber(
    frame: &Frame,
    half_width: f64,
    title: String,
    focused: bool,
    area: Rect,
    buf: &mut Buffer,
) {
    let g = frame.geometry;
    let in_slice: Vec<usize> = (0..frame.positions.len())
        .filter(|&i| f64::from(frame.positions[i][0]).abs() < half_width)
        .collect();
    let smax = in_slice
        .iter()
        .filter_map(|&i| frame.scalars.get(i).copied())
        .fold(0.0f32, f32::max)
        .max(1e-12);
    let bucket = |i: usize| {
        let s = frame.scalars.get(i).copied().unwrap_or(0.0) / smax;
        ((s * SPEED_COLORS.len() as f32) as usize).min(SPEED_COLORS.len() - 1)
    };
    // Outlines only when a particle spans a few dots; otherwise one dot per particle.
    let dots_per_m = f64::from(area.width.saturating_sub(2)) * 2.0 / (2.0 * g.radius.max(1e-9));
    let r_typ = frame.radii.first().map_or(0.0, |r| f64::from(*r));
    // Rings cost ~20 points each: past a few thousand particles one dot each reads as well.
    let circles = r_typ * dots_per_m >= 1.5 && in_slice.len() <= 6000;
    let mut buckets: Vec<Vec<(f64, f64)>> = vec![Vec::new(); SPEED_COLORS.len()];
    if !circles {
        for &i in &in_slice {
            let p = frame.positions[i];
            buckets[bucket(i)].push((f64::from(p[1]), f64::from(p[2])));
        }
    }
    let top_extra = 0.1 * (g.z_top - g.z_bottom);
    Canvas::default()
        .block(
            Block::bordered()
                .title(title)
                .border_style(focus_style(focused)),
        )
        .marker(Marker::Braille)
        .x_bounds([-g.radius * 1.02, g.radius * 1.02])
        .y_bounds([g.z_bottom - 0.01, g.z_top + top_extra])
        .paint(|ctx| {
            if circles {
                for &i in &in_slice {
                    let p = frame.positions[i];
                    ctx.draw(&Ring {
                        x: f64::from(p[1]),
                        y: f64::from(p[2]),
                        radius: f64::from(frame.radii.get(i).copied().unwrap_or(0.005)),
                        dots_per_m,
                        color: SPEED_COLORS[bucket(i)],
                    });
                }
            } else {
                for (k, pts) in buckets.iter().enumerate() {
                    ctx.draw(&Points {
                        coords: pts,
                        color: SPEED_COLORS[k],
                    });
                }
            }
            ctx.layer();
            let wall = Color::White;
            for y in [-g.radius, g.radius] {
                ctx.draw(&CLine {
                    x1: y,
                    y1: g.z_bottom,
                    x2: y,
                    y2: g.z_top,
                    color: wall,
                });
            }
            for z in [g.z_bottom, g.z_top] {
                ctx.draw(&CLine {
                    x1: -g.radius,
                    y1: z,
                    x2: g.radius,
                    y2: z,
                    color: wall,
                });
            }
            if let Some((tip, r)) = g.rod {
                let rod = Color::LightMagenta;
                let top = g.z_top + top_extra;
                for y in [-r, r] {
                    ctx.draw(&CLine {
                        x1: y,
                        y1: tip,
                        x2: y,
                        y2: top,
                        color: rod,
                    });
                }
                ctx.draw(&CLine {
                    x1: -r,
                    y1: tip,
                    x2: r,
                    y2: tip,
                    color: rod,
                });
            }
        })
        .render(area, buf);
}

/// A row per case (η_d, l, σ) that ran on two seeds or more: the mean and the 95 %
/// interval's half-width over the seeds' first blows.
fn seed_rows(app: &App) -> Vec<Row<'static>> {
    /// (η_d, l, σ), the first blows, the seeds they came from.
    type Group<'a> = (
        (f64, f64, f64),
        Vec<&'a crate::protocol::events::BlowResult>,
        Vec<u64>,
    );
    let mut groups: Vec<Group> = Vec::new();
    for r in app.blows.iter().filter(|r| r.result.blow == 1) {
        let b = &r.result;
        let key = (b.eta_d, b.rod_length, b.confinement);
        match groups.iter_mut().find(|g| g.0 == key) {
            Some(g) if g.2.contains(&r.seed) => {}
            Some(g) => {
                g.1.push(b);
                g.2.push(r.seed);
            }
            None => groups.push((key, vec![b], vec![r.seed])),
        }
    }
    let pm = |x: Vec<f64>, scale: f64| -> String {
        // mm with two decimals, ER (given in %, scaled back) with three, N with one.
        let p = if scale == 1e3 {
            2
        } else if scale == 0.01 {
            3
        } else {
            1
        };
        match crate::run::study::Stats::of(&x) {
            Some(s) => match s.ci95 {
                Some((lo, hi)) => format!("{:.p$}±{:.p$}", s.mean * scale, 0.5 * (hi - lo) * scale),
                None => format!("{:.p$}", s.mean * scale),
            },
            None => "—".into(),
        }
    };
    groups
        .into_iter()
        .filter(|g| g.2.len() >= 2)
        .map(|((eta, l, _sigma), bs, seeds)| {
            Row::new(vec![
                "μ".to_string(),
                format!("{}s", seeds.len()),
                format!("{eta:.3}"),
                format!("{l:.1}"),
                pm(bs.iter().map(|b| b.penetration).collect(), 1e3),
                pm(bs.iter().map(|b| b.penetration_peak).collect(), 1e3),
                pm(bs.iter().filter_map(|b| b.n).collect(), 1.0),
                pm(bs.iter().map(|b| b.er * 100.0).collect(), 0.01),
                pm(bs.iter().filter_map(|b| b.n60).collect(), 1.0),
                "±95%".to_string(),
                String::new(),
            ])
            .style(Style::new().fg(Color::Yellow))
        })
        .collect()
}

fn render_blows(app: &App, focused: bool, area: Rect, buf: &mut Buffer) {
    let header = Row::new([
        "run", "#", "η_d", "l m", "Δρ mm", "peak", "N", "ER", "N60", "end", "resid J",
    ])
    .style(Style::new().bold().underlined());
    let opt = |x: Option<f64>| x.map_or("—".into(), |v| format!("{v:.1}"));
    let mut rows: Vec<Row<'_>> = app
        .blows
        .iter()
        .map(|r| {
            let b = &r.result;
            Row::new(vec![
                r.run.to_string(),
                b.blow.to_string(),
                format!("{:.3}", b.eta_d),
                format!("{:.1}", b.rod_length),
                format!("{:.2}", b.penetration * 1e3),
                format!("{:.2}", b.penetration_peak * 1e3),
                opt(b.n),
                format!("{:.3}", b.er),
                opt(b.n60),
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
    // Fits a 62-column pane; the seeds' "mean ± CI" rows need a wider one.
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

fn popup(area: Rect, w: u16, h: u16) -> Rect {
    let w = w.min(area.width);
    let h = h.min(area.height);
    Rect::new(
        area.x + (area.width - w) / 2,
        area.y + (area.height - h) / 2,
        w,
        h,
    )
}

/// Every key, in the order of the help overlay (also used by tests).
pub const HELP: &[(&str, &str)] = &[
    ("Tab / Shift-Tab", "next / previous screen (1 2 3 jump)"),
    ("r", "run the current preset with the edited values"),
    ("Space", "pause / resume the run"),
    ("Esc", "cancel the run and the queue · close"),
    ("s", "queue the preset's sweep (η_d, l, σ', seeds)"),
    ("?", "this help"),
    ("q", "quit (asks while a run goes)"),
    ("Ctrl-C", "quit now, cancelling the run"),
    ("↑/↓  j/k", "move (presets, parameters); scroll"),
    ("Enter", "open preset · edit value · zoom pane"),
    ("/", "find a preset by name · u rescan"),
    ("←/→  h/l", "step a value · focus a run pane"),
    ("z", "zoom the focused run pane"),
    ("typing", "Enter apply · Esc cancel · Backspace"),
];

fn render_help(area: Rect, buf: &mut Buffer) {
    let r = popup(area, 66, HELP.len() as u16 + 4);
    Clear.render(r, buf);
    let mut lines: Vec<Line<'_>> = HELP
        .iter()
        .map(|(k, v)| {
            Line::from(vec![
                Span::styled(format!(" {k:<17}"), Style::new().fg(Color::Yellow).bold()),
                Span::raw(*v),
            ])
        })
        .collect();
    lines.push(Line::styled(
        " Esc/?/q close",
        Style::new().fg(Color::DarkGray),
    ));
    Paragraph::new(lines)
        .block(
            Block::bordered()
                .title(" Keys ")
                .border_style(Style::new().fg(Color::Yellow)),
        )
        .render(r, buf);
}

fn render_confirm(area: Rect, buf: &mut Buffer) {
    let r = popup(area, 44, 5);
    Clear.render(r, buf);
    Paragraph::new(vec![
        Line::raw("A run is going. Quit and cancel it?"),
        Line::styled(
            "y / Enter: quit    n / Esc: stay",
            Style::new().add_modifier(Modifier::BOLD),
        ),
    ])
    .alignment(Alignment::Center)
    .block(
        Block::bordered()
            .title(" Quit? ")
            .border_style(Style::new().fg(Color::Red)),
    )
    .render(r, buf);
}

// ---------------------------------------------------------------- formatting

/// `x` with `sig` significant digits, plain or in e-notation for very small/large values.
pub fn fmt_sig(x: f64, sig: usize) -> String {
    if x == 0.0 || !x.is_finite() {
        return format!("{x}");
    }
    let mag = x.abs().log10().floor() as i32;
    if !(-3..6).contains(&mag) {
        return format!("{:.*e}", sig.saturating_sub(1), x);
    }
    let decimals = (sig as i32 - 1 - mag).max(0) as usize;
    format!("{x:.decimals$}")
}

fn fmt_duration(s: f64) -> String {
    if !s.is_finite() {
        return "—".into();
    }
    let s = s.round() as u64;
    if s >= 3600 {
        format!("{}:{:02}:{:02}", s / 3600, s / 60 % 60, s % 60)
    } else {
        format!("{}:{:02}", s / 60, s % 60)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A ring spanning several cells paints its outline (left, right, top and bottom cells)
    /// and leaves its centre empty, with far fewer points than ratatui's 360-point circle.
    #[test]
    fn ring_paints_a_closed_outline_only() {
        let area = Rect::new(0, 0, 20, 10);
        let mut buf = Buffer::empty(area);
        // 40 × 40 dots over 1 m × 1 m: a radius of 0.3 m spans 12 dots.
        Canvas::default()
            .marker(Marker::Braille)
            .x_bounds([0.0, 1.0])
            .y_bounds([0.0, 1.0])
            .paint(|ctx| {
                ctx.draw(&Ring {
                    x: 0.5,
                    y: 0.5,
                    radius: 0.3,
                    dots_per_m: 40.0,
                    color: Color::White,
                });
            })
            .render(area, &mut buf);
        let dotted = |x: u16, y: u16| {
            buf[(x, y)]
                .symbol()
                .chars()
                .any(|c| ('\u{2801}'..='\u{28FF}').contains(&c))
        };
        // Dots map as floor(u·39) for u in [0, 1] (40 dots a side): the centre falls in cell
        // (9, 4) and the outline 12 dots away, in columns 3 and 15 and rows 1 and 7 (± 1 cell).
        assert!(!dotted(9, 4), "centre painted");
        let near =
            |x: u16, y: u16| (x - 1..=x + 1).any(|xx| (y - 1..=y + 1).any(|yy| dotted(xx, yy)));
        for (x, y) in [(3, 4), (15, 4), (9, 1), (9, 7)] {
            assert!(near(x, y), "outline missing near ({x}, {y})");
        }
    }
}
