//! Keys: what each key does on each screen, in the search box and in a field being edited.

use super::*;

impl App {
    /// React to one event.
    pub fn handle_event(&mut self, ev: Event) {
        match ev {
            Event::Input(key) => self.handle_key(key),
            Event::Tick | Event::Resize => {}
            Event::Sim(sim) => self.handle_sim(*sim),
            Event::RunEnded { id, error } => self.run_ended(id, error),
            Event::Terminate => {
                self.push_log(Level::Warn, "terminated by a signal");
                self.request_quit();
            }
        }
    }

    pub fn handle_key(&mut self, key: KeyEvent) {
        let ctrl = key.modifiers.contains(KeyModifiers::CONTROL);
        if ctrl && matches!(key.code, KeyCode::Char('c') | KeyCode::Char('q')) {
            self.request_quit();
            return;
        }
        if self.quitting() {
            return;
        }
        if let Some(overlay) = self.overlay {
            match (overlay, key.code) {
                (Overlay::ConfirmQuit, KeyCode::Char('y' | 'Y' | 'q') | KeyCode::Enter) => {
                    self.request_quit();
                }
                (Overlay::ConfirmQuit, _) => self.overlay = None,
                (Overlay::Help, KeyCode::Esc | KeyCode::Char('?' | 'q') | KeyCode::Enter) => {
                    self.overlay = None;
                }
                (Overlay::Help, _) => {}
            }
            return;
        }
        if self.editing.is_some() {
            self.edit_key(key);
            return;
        }
        if self.search.is_some() {
            self.search_key(key);
            return;
        }
        match key.code {
            KeyCode::Char('q') => {
                if self.is_running() {
                    self.overlay = Some(Overlay::ConfirmQuit);
                } else {
                    self.request_quit();
                }
            }
            KeyCode::Char('?') | KeyCode::F(1) => self.overlay = Some(Overlay::Help),
            KeyCode::Tab => self.screen = Screen::ALL[(self.screen.index() + 1) % 3],
            KeyCode::BackTab => self.screen = Screen::ALL[(self.screen.index() + 2) % 3],
            KeyCode::Char('1') => self.screen = Screen::Presets,
            KeyCode::Char('2') => self.screen = Screen::Params,
            KeyCode::Char('3') => self.screen = Screen::Run,
            KeyCode::Char('r') => self.run_current(),
            KeyCode::Char(' ') => self.toggle_pause(),
            KeyCode::Char('s') => self.queue_sweep(),
            KeyCode::Esc => {
                if self.zoomed {
                    self.zoomed = false;
                } else if self.is_running() {
                    self.cancel_run(true);
                }
            }
            _ => match self.screen {
                Screen::Presets => self.picker_key(key),
                Screen::Params => self.params_key(key),
                Screen::Run => self.run_key(key),
            },
        }
    }

    fn picker_key(&mut self, key: KeyEvent) {
        let n = self.presets.len();
        match key.code {
            KeyCode::Up | KeyCode::Char('k') => {
                self.picker_index = self.picker_index.saturating_sub(1)
            }
            KeyCode::Down | KeyCode::Char('j') => {
                self.picker_index = (self.picker_index + 1).min(n.saturating_sub(1));
            }
            KeyCode::Home | KeyCode::Char('g') => self.picker_index = 0,
            KeyCode::End | KeyCode::Char('G') => self.picker_index = n.saturating_sub(1),
            KeyCode::Char('/') => self.search = Some(String::new()),
            KeyCode::F(5) | KeyCode::Char('u') => self.scan_presets(),
            KeyCode::Enter => self.open_selected(),
            _ => {}
        }
    }

    /// Open the highlighted preset in the editor; a broken one stays put with its error.
    pub fn open_selected(&mut self) {
        let Some(entry) = self.presets.get(self.picker_index).cloned() else {
            return;
        };
        let file = entry.file_name();
        match entry.preset {
            Ok(p) => self.open(p, entry.path),
            Err(e) => self.push_log(Level::Error, format!("cannot open {file}: {e}")),
        }
    }

    /// The picker row `needle` (lower case) finds: the preset of exactly that name, else the
    /// first whose name starts with it, else the first whose name contains it.
    pub fn find_preset(&self, needle: &str) -> Option<usize> {
        let names: Vec<String> = self
            .presets
            .iter()
            .map(|e| e.name().to_lowercase())
            .collect();
        names
            .iter()
            .position(|n| n == needle)
            .or_else(|| names.iter().position(|n| n.starts_with(needle)))
            .or_else(|| names.iter().position(|n| n.contains(needle)))
    }

    fn search_key(&mut self, key: KeyEvent) {
        let Some(buf) = self.search.as_mut() else {
            return;
        };
        match key.code {
            KeyCode::Esc => self.search = None,
            KeyCode::Enter => {
                let needle = buf.to_lowercase();
                self.search = None;
                match self.find_preset(&needle) {
                    Some(k) => self.picker_index = k,
                    None => self.push_log(Level::Warn, format!("no preset matches '{needle}'")),
                }
            }
            KeyCode::Backspace => {
                buf.pop();
            }
            KeyCode::Char(c) => buf.push(c),
            _ => {}
        }
    }

    fn params_key(&mut self, key: KeyEvent) {
        let n = Param::ALL.len();
        match key.code {
            KeyCode::Up | KeyCode::Char('k') => {
                self.param_index = self.param_index.saturating_sub(1)
            }
            KeyCode::Down | KeyCode::Char('j') => {
                self.param_index = (self.param_index + 1).min(n - 1)
            }
            KeyCode::Left | KeyCode::Char('h') => self.adjust(-1),
            KeyCode::Right | KeyCode::Char('l') => self.adjust(1),
            KeyCode::Enter | KeyCode::Char('e') => {
                if self.current.is_some() {
                    self.editing = Some(EditField {
                        param: Param::ALL[self.param_index],
                        buffer: String::new(),
                    });
                } else {
                    self.param_message =
                        Some(Err("open a preset first (Presets screen, Enter)".into()));
                }
            }
            _ => {}
        }
    }

    fn edit_key(&mut self, key: KeyEvent) {
        let Some(field) = self.editing.as_mut() else {
            return;
        };
        match key.code {
            KeyCode::Esc => self.editing = None,
            KeyCode::Enter => {
                let field = field.clone();
                self.editing = None;
                if !field.buffer.trim().is_empty() || field.param == Param::Recording {
                    self.apply_edit(field.param, |p, rec| {
                        params::apply_text(field.param, &field.buffer, p, rec)
                    });
                }
            }
            KeyCode::Backspace => {
                field.buffer.pop();
            }
            KeyCode::Char(c) => field.buffer.push(c),
            _ => {}
        }
    }

    fn adjust(&mut self, dir: i32) {
        let param = Param::ALL[self.param_index];
        self.apply_edit(param, |p, rec| params::adjust(param, dir, p, rec));
    }

    /// Apply an edit; a refused value leaves the preset untouched and shows why.
    fn apply_edit(
        &mut self,
        param: Param,
        f: impl FnOnce(&Preset, &Recording) -> params::EditResult,
    ) {
        let Some((preset, path)) = self.current.take() else {
            self.param_message = Some(Err("open a preset first (Presets screen, Enter)".into()));
            return;
        };
        match f(&preset, &self.recording) {
            Ok((p, rec)) => {
                let note = format!(
                    "{} = {} {}",
                    param.label(),
                    param.value_text(&p, &rec),
                    param.unit()
                );
                self.current = Some((p, path));
                self.recording = rec;
                self.param_message = Some(Ok(note));
            }
            Err(msg) => {
                self.current = Some((preset, path));
                self.param_message = Some(Err(msg));
            }
        }
    }

    fn run_key(&mut self, key: KeyEvent) {
        let k = Pane::ALL.iter().position(|p| *p == self.focus).unwrap_or(0);
        match key.code {
            KeyCode::Left | KeyCode::Char('h') => self.focus = Pane::ALL[(k + 3) % 4],
            KeyCode::Right | KeyCode::Char('l') => self.focus = Pane::ALL[(k + 1) % 4],
            KeyCode::Char('z') | KeyCode::Enter => self.zoomed = !self.zoomed,
            KeyCode::Up | KeyCode::Char('k') => match self.focus {
                Pane::Log => {
                    self.log_scroll = (self.log_scroll + 1).min(self.log.len().saturating_sub(1))
                }
                Pane::Blows => self.blow_scroll = self.blow_scroll.saturating_sub(1),
                _ => {}
            },
            KeyCode::Down | KeyCode::Char('j') => match self.focus {
                Pane::Log => self.log_scroll = self.log_scroll.saturating_sub(1),
                Pane::Blows => {
                    self.blow_scroll =
                        (self.blow_scroll + 1).min(self.blows.len().saturating_sub(1))
                }
                _ => {}
            },
            _ => {}
        }
    }
}
