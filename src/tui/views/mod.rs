//! Drawing the [`App`]: header, one screen, status bar, overlays. Pure functions of the
//! state, so `TestBackend` tests see exactly what a terminal would.

use super::app::{App, Level, Overlay, Pane, RunState, Screen};
use super::params::Param;
use crate::protocol::events::BlowEnd;
use ratatui::buffer::Buffer;
use ratatui::layout::{Alignment, Constraint, Layout, Rect};
use ratatui::style::{Color, Modifier, Style};
use ratatui::symbols::Marker;
use ratatui::text::{Line, Span, Text};
use ratatui::widgets::{
    Axis, Block, Borders, Chart, Clear, Dataset, Gauge, GraphType, List, ListItem, ListState,
    Paragraph, Row, StatefulWidget, Table, TableState, Widget, Wrap,
};

/// Width from which the run screen shows the log beside the blows table, and height from
/// which the bottom row grows with the terminal.
mod chamber;
mod run;
mod setup;

use run::render_run;
use setup::{render_params, render_picker};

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
