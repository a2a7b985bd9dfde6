//! The setup screens: the preset picker and the parameter editor.

use super::*;

/// "full scale" (with the expected time of a shipped preset) for a preset in the paper's
/// chamber, whose runs take long; `None` for a smaller one.
fn full_scale(p: &crate::model::preset::Preset) -> Option<String> {
    const PAPER_DIAMETER: f64 = 0.76;
    if p.chamber.diameter < PAPER_DIAMETER - 1e-9 {
        return None;
    }
    Some(match crate::model::embedded::full_scale_time(&p.name) {
        Some(t) => format!("full scale {t}"),
        None => "full scale".into(),
    })
}

pub(super) fn render_picker(app: &App, area: Rect, buf: &mut Buffer) {
    let [list_area, detail_area] =
        Layout::horizontal([Constraint::Percentage(50), Constraint::Percentage(50)]).areas(area);
    let items: Vec<ListItem<'_>> = app.presets.iter().map(picker_item).collect();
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
    Paragraph::new(preset_details(app))
        .wrap(Wrap { trim: false })
        .block(block)
        .render(detail_area, buf);
}

/// A preset's two lines in the picker: name, scale and file; description or load error.
fn picker_item(e: &crate::tui::app::PresetEntry) -> ListItem<'_> {
    let mut head = vec![Span::styled(e.name(), Style::new().bold())];
    if let Some(note) = e.preset.as_ref().ok().and_then(full_scale) {
        head.push(Span::styled(
            format!("  {note}"),
            Style::new().fg(Color::Yellow),
        ));
    }
    head.push(Span::styled(
        format!("  {}", e.file_name()),
        Style::new().fg(Color::DarkGray),
    ));
    let head = Line::from(head);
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
}

/// The picker's details of the selected preset: its main values and sweeps, or why it
/// does not load.
fn preset_details(app: &App) -> Text<'_> {
    match app.presets.get(app.picker_index) {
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
                let rec = crate::tui::Recording::Off;
                let mut lines = vec![
                    Line::styled(p.name.clone(), Style::new().bold()),
                    Line::raw(p.description.clone()),
                ];
                if let Some(note) = full_scale(p) {
                    let time = crate::model::embedded::full_scale_time(&p.name)
                        .map_or(String::new(), |_| " on 2 cores from nothing".into());
                    lines.push(Line::styled(
                        format!("{note}{time}: try tiny or quick first"),
                        Style::new().fg(Color::Yellow),
                    ));
                }
                lines.push(Line::raw(""));
                for param in &Param::ALL[..6] {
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
    }
}

// ---------------------------------------------------------------- parameters

pub(super) fn render_params(app: &App, area: Rect, buf: &mut Buffer) {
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

    let msg = edit_message(app);
    Paragraph::new(msg)
        .wrap(Wrap { trim: true })
        .block(Block::bordered().title(" Edit "))
        .render(msg_area, buf);

    if let Some((p, _)) = &app.current {
        let lines = preset_info(app, p);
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

/// The edit box's lines: the field being typed, the last edit's verdict, or the keys.
fn edit_message(app: &App) -> Vec<Line<'_>> {
    let param = app.selected_param();
    if let Some(f) = &app.editing {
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
    }
}

/// The preset box's lines: rod, hammer, chamber and the queue.
fn preset_info<'a>(app: &App, p: &crate::model::preset::Preset) -> Vec<Line<'a>> {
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
    lines
}

// ---------------------------------------------------------------- run
