//! TUI tests: screens rendered on `TestBackend` at 80×24 and 160×48, and the app driven by
//! keys against the scripted fake engine.
#![allow(clippy::unwrap_used)]

use crossterm::event::{KeyCode, KeyEvent, KeyModifiers};
use ratatui::backend::TestBackend;
use ratatui::Terminal;
use spt_vcc::protocol::events::SimEvent;
use spt_vcc::tui::app::{Overlay, RunState, Screen};
use spt_vcc::tui::{App, Event, FakeEngine, FnEngine};
use std::path::PathBuf;
use std::sync::mpsc::{self, Receiver};
use std::time::{Duration, Instant};

fn fixtures() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/presets")
}

fn app_with(engine: FakeEngine) -> (App, Receiver<Event>) {
    let (tx, rx) = mpsc::channel();
    (App::new(&fixtures(), None, Box::new(engine), tx), rx)
}

fn slow() -> FakeEngine {
    FakeEngine {
        step_delay: Duration::from_millis(2),
        samples_per_blow: 2000,
        progress_per_phase: 50,
    }
}

fn screen(app: &App, w: u16, h: u16) -> Vec<String> {
    let mut t = Terminal::new(TestBackend::new(w, h)).unwrap();
    t.draw(|f| app.render(f)).unwrap();
    let buf = t.backend().buffer().clone();
    (0..h)
        .map(|y| {
            (0..w)
                .map(|x| buf[(x, y)].symbol().to_string())
                .collect::<String>()
        })
        .collect()
}

fn text(lines: &[String]) -> String {
    lines.join("\n")
}

fn press(app: &mut App, code: KeyCode) {
    app.handle_event(Event::Input(KeyEvent::new(code, KeyModifiers::NONE)));
}

fn type_str(app: &mut App, s: &str) {
    for c in s.chars() {
        press(app, KeyCode::Char(c));
    }
}

/// Feed engine events to the app until `done` holds (panics after `secs`).
fn pump(app: &mut App, rx: &Receiver<Event>, secs: u64, done: impl Fn(&App) -> bool) {
    let deadline = Instant::now() + Duration::from_secs(secs);
    while !done(app) {
        assert!(Instant::now() < deadline, "timed out; log: {:?}", app.log);
        if let Ok(ev) = rx.recv_timeout(Duration::from_millis(20)) {
            app.handle_event(ev);
        }
    }
}

/// Select the preset called `name` with ↓ and open it with Enter.
fn open_by_keys(app: &mut App, name: &str) {
    press(app, KeyCode::Home);
    for _ in 0..app.presets.len() {
        if app.presets[app.picker_index].name() == name {
            break;
        }
        press(app, KeyCode::Down);
    }
    assert_eq!(app.presets[app.picker_index].name(), name);
    press(app, KeyCode::Enter);
    assert_eq!(app.screen, Screen::Params);
}

fn col_of(line: &str, needle: &str) -> usize {
    let byte = line
        .find(needle)
        .unwrap_or_else(|| panic!("{needle:?} not in {line:?}"));
    line[..byte].chars().count()
}

#[test]
fn picker_lists_presets_with_descriptions_and_inline_errors() {
    let (app, _rx) = app_with(FakeEngine::instant());
    for (w, h) in [(80, 24), (160, 48)] {
        let lines = screen(&app, w, h);
        let all = text(&lines);
        assert!(
            lines[0].contains("spt-vcc")
                && lines[0].contains("1 Presets")
                && lines[0].contains("3 Run")
        );
        assert!(
            all.contains("tiny") && all.contains("Tiny fixture: one blow"),
            "{all}"
        );
        assert!(all.contains("sweepy") && all.contains("Fixture with an eta_d sweep"));
        // The broken preset is listed with its error, not dropped.
        assert!(
            all.contains("broken") && all.contains("✗ rod.poisson must lie in (-1, 0"),
            "{all}"
        );
        // Details pane on the right half.
        assert!(col_of(&lines[1], "Details") >= usize::from(w) / 2);
        assert!(
            lines[usize::from(h) - 1].contains("idle")
                && lines[usize::from(h) - 1].contains("help")
        );
        assert_eq!(lines.len(), usize::from(h));
    }
}

#[test]
fn details_show_a_broken_presets_whole_error() {
    let (mut app, _rx) = app_with(FakeEngine::instant());
    press(&mut app, KeyCode::Char('/'));
    type_str(&mut app, "broken");
    press(&mut app, KeyCode::Enter);
    assert_eq!(app.presets[app.picker_index].name(), "broken");
    let all = text(&screen(&app, 160, 48));
    assert!(all.contains("Cannot load this preset"), "{all}");
}

/// The shipped presets in the order a newcomer meets them, not by file name (which put the
/// heaviest, `paper-confinement`, first): the small ones, the quick studies, the full-scale
/// ones each marked with its expected time; the extreme suite after them.
#[test]
fn picker_lists_shipped_presets_newcomer_first() {
    let (tx, _rx) = mpsc::channel();
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("presets");
    let app = App::new(&dir, None, Box::new(FakeEngine::instant()), tx);
    let names: Vec<String> = app.presets.iter().map(|e| e.name()).collect();
    let shipped: Vec<&str> = spt_vcc::model::embedded::PRESETS
        .iter()
        .map(|(n, _)| *n)
        .collect();
    assert_eq!(&names[..shipped.len()], &shipped[..]);
    assert_eq!(&shipped[..2], &["tiny", "quick"]);
    assert!(app.presets[shipped.len()..]
        .iter()
        .all(|e| e.file_name().starts_with("extreme/")));
    assert_eq!(app.picker_index, 0);
    let lines = screen(&app, 160, 48);
    // A row's first line: the name after the border and the highlight mark.
    let row = |name: &str| {
        lines
            .iter()
            .find(|l| {
                l.trim_start_matches(['│', '▶', ' '])
                    .split_whitespace()
                    .next()
                    .is_some_and(|w| w == name)
            })
            .unwrap_or_else(|| panic!("no row for {name}: {}", text(&lines)))
            .clone()
    };
    assert!(row("tiny").contains("▶ tiny"));
    for (name, time) in spt_vcc::model::embedded::FULL_SCALE {
        assert!(row(name).contains(&format!("full scale {time}")), "{name}");
    }
    for name in ["tiny", "quick", "quick-energy", "quick-confinement"] {
        assert!(!row(name).contains("full scale"), "{name}");
    }
}

/// Find: the exact name first (`quick` is not `quick-confinement`), then a prefix, then a
/// part of the name.
#[test]
fn find_prefers_the_exact_name_then_a_prefix() {
    let (tx, _rx) = mpsc::channel();
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("presets");
    let mut app = App::new(&dir, None, Box::new(FakeEngine::instant()), tx);
    for (typed, found) in [
        ("quick", "quick"),
        ("paper", "paper"),
        ("QUICK-C", "quick-confinement"),
        ("paper-r", "paper-rod-length"),
        ("rod-l", "quick-rod-length"),
    ] {
        press(&mut app, KeyCode::End);
        press(&mut app, KeyCode::Char('/'));
        type_str(&mut app, typed);
        press(&mut app, KeyCode::Enter);
        assert_eq!(app.presets[app.picker_index].name(), found, "/{typed}");
    }
    let before = app.picker_index;
    press(&mut app, KeyCode::Char('/'));
    type_str(&mut app, "no-such-preset");
    press(&mut app, KeyCode::Enter);
    assert_eq!(app.picker_index, before);
    assert!(app.log.iter().any(|(_, l)| l.contains("no preset matches")));
}

#[test]
fn picker_search_selects_by_name() {
    let (mut app, _rx) = app_with(FakeEngine::instant());
    press(&mut app, KeyCode::Char('/'));
    type_str(&mut app, "tin");
    assert!(text(&screen(&app, 80, 24)).contains("find: tin"));
    press(&mut app, KeyCode::Enter);
    assert_eq!(app.presets[app.picker_index].name(), "tiny");
    press(&mut app, KeyCode::Enter);
    assert_eq!(app.current.as_ref().unwrap().0.name, "tiny");
}

#[test]
fn opening_a_broken_preset_is_refused_with_its_error() {
    let (mut app, _rx) = app_with(FakeEngine::instant());
    // The shipped `tiny` comes first, then the other files by name.
    assert_eq!(app.presets[0].name(), "tiny");
    press(&mut app, KeyCode::Down);
    assert_eq!(app.presets[app.picker_index].name(), "broken");
    press(&mut app, KeyCode::Enter);
    assert_eq!(app.screen, Screen::Presets);
    assert!(app.current.is_none());
    assert!(
        app.log.back().unwrap().1.contains("rod.poisson")
            || app.log.iter().any(|(_, l)| l.contains("rod.poisson"))
    );
}

#[test]
fn editor_shows_values_units_and_limits() {
    let (mut app, _rx) = app_with(FakeEngine::instant());
    open_by_keys(&mut app, "tiny");
    for (w, h) in [(80, 24), (160, 48)] {
        let lines = screen(&app, w, h);
        let all = text(&lines);
        assert!(lines[0].contains("preset: tiny"));
        let row = |needle: &str| {
            lines
                .iter()
                .find(|l| l.contains(needle))
                .unwrap_or_else(|| panic!("{needle}: {all}"))
                .clone()
        };
        let eta = row("η_d dynamic efficiency");
        assert!(
            eta.contains("1.000") && eta.contains("(0, 10)") && eta.contains('▶'),
            "{eta}"
        );
        let rod = row("l rod length");
        assert!(rod.contains("3.00") && rod.contains(" m "), "{rod}");
        let sigma = row("σ confinement");
        assert!(
            sigma.contains("100.0") && sigma.contains("kPa") && sigma.contains("> 0"),
            "{sigma}"
        );
        assert!(row("blows").contains("1…1000"));
        assert!(row("seed").contains('7'));
        assert!(row("driving model").contains("fairhurst"));
        assert!(row("recording").contains("off"));
        // Columns line up: values start in the same column.
        assert_eq!(col_of(&eta, "1.000"), col_of(&sigma, "100.0"));
        // The preset key column only when there is room.
        assert_eq!(all.contains("blow.eta_d"), w >= 110, "{all}");
        assert!(all.contains("m_r = 48.3 kg"));
    }
}

#[test]
fn editor_refuses_invalid_value_and_keeps_old_one() {
    let (mut app, _rx) = app_with(FakeEngine::instant());
    open_by_keys(&mut app, "tiny");
    press(&mut app, KeyCode::Enter);
    type_str(&mut app, "-1");
    let typing = text(&screen(&app, 80, 24));
    assert!(
        typing.contains("-1▏") && typing.contains("Enter apply"),
        "{typing}"
    );
    press(&mut app, KeyCode::Enter);
    let blow = app.current.as_ref().unwrap().0.blow.clone().unwrap();
    assert_eq!(blow.eta_d, 1.0);
    for (w, h) in [(80, 24), (160, 48)] {
        let all = text(&screen(&app, w, h));
        assert!(
            all.contains("✗ blow.eta_d must lie in (0, 10), got -1"),
            "{all}"
        );
        assert!(
            all.contains("refused; kept η_d dynamic efficiency = 1.000"),
            "{all}"
        );
    }
    // Not a number at all.
    press(&mut app, KeyCode::Enter);
    type_str(&mut app, "abc");
    press(&mut app, KeyCode::Enter);
    assert!(text(&screen(&app, 80, 24)).contains("blow.eta_d expects a number, got 'abc'"));
    // Stepping below the limit is refused too.
    for _ in 0..25 {
        press(&mut app, KeyCode::Left);
    }
    let eta = app.current.as_ref().unwrap().0.blow.as_ref().unwrap().eta_d;
    assert!((eta - 0.05).abs() < 1e-9, "{eta}");
    assert!(matches!(&app.param_message, Some(Err(m)) if m.contains("got 0")));
}

#[test]
fn editor_converts_units_and_steps_values() {
    let (mut app, _rx) = app_with(FakeEngine::instant());
    open_by_keys(&mut app, "tiny");
    press(&mut app, KeyCode::Right);
    assert_eq!(
        app.current.as_ref().unwrap().0.blow.as_ref().unwrap().eta_d,
        1.05
    );
    press(&mut app, KeyCode::Down);
    press(&mut app, KeyCode::Char('j'));
    press(&mut app, KeyCode::Enter);
    type_str(&mut app, "150");
    press(&mut app, KeyCode::Enter);
    assert_eq!(app.current.as_ref().unwrap().0.specimen.confinement, 150e3);
    assert!(text(&screen(&app, 80, 24)).contains("✓ σ confinement = 150.0 kPa"));
    press(&mut app, KeyCode::Down);
    press(&mut app, KeyCode::Enter);
    type_str(&mut app, "2.5");
    press(&mut app, KeyCode::Enter);
    assert!(matches!(&app.param_message, Some(Err(m)) if m.contains("whole number")));
    press(&mut app, KeyCode::Right);
    assert_eq!(
        app.current.as_ref().unwrap().0.blow.as_ref().unwrap().count,
        2
    );
    press(&mut app, KeyCode::Down);
    press(&mut app, KeyCode::Down);
    press(&mut app, KeyCode::Right);
    assert_eq!(
        app.current.as_ref().unwrap().0.driving.model,
        spt_vcc::protocol::measures::DrivingModel::Wave
    );
    press(&mut app, KeyCode::Down);
    press(&mut app, KeyCode::Right);
    assert!(text(&screen(&app, 80, 24)).contains("save results/tiny/run.rrd"));
    press(&mut app, KeyCode::Enter);
    type_str(&mut app, "connect");
    press(&mut app, KeyCode::Enter);
    assert_eq!(
        app.recording,
        spt_vcc::tui::Recording::Connect(spt_vcc::tui::Recording::DEFAULT_ADDR.into())
    );
}

#[test]
fn select_edit_run_and_blow_row_appears() {
    let (mut app, rx) = app_with(FakeEngine::instant());
    open_by_keys(&mut app, "tiny");
    press(&mut app, KeyCode::Enter);
    type_str(&mut app, "0.9");
    press(&mut app, KeyCode::Enter);
    press(&mut app, KeyCode::Char('r'));
    assert_eq!(app.screen, Screen::Run);
    assert!(app.is_running());
    pump(&mut app, &rx, 20, |a| !a.is_running());
    assert_eq!(app.blows.len(), 1);
    assert_eq!(app.blows[0].result.eta_d, 0.9);
    assert_eq!(app.blows[0].run, 1);
    assert!(
        app.log.iter().any(|(_, l)| l.contains("run 1 finished")),
        "{:?}",
        app.log
    );
    for (w, h) in [(80, 24), (160, 48)] {
        let lines = screen(&app, w, h);
        let all = text(&lines);
        let row = lines
            .iter()
            .find(|l| l.contains("0.900"))
            .unwrap_or_else(|| panic!("{all}"));
        // run, blow, η_d, l, Δρ mm, the counted set S (the one blow counts itself), the
        // counted N, ER, N60, how it ended.
        for cell in ["1", "0.900", "3.0", "9.00 ", "33.3", "52.5", "rest"] {
            assert!(row.contains(cell), "{cell} in {row}");
        }
        assert!(all.contains("Blows (1)") && all.contains("N60") && all.contains("resid J"));
        assert!(
            all.contains("Blow 1 time series")
                && all.contains("F_top F_soil kN")
                && all.contains("W_H U_R E_blow J")
        );
        assert!(all.contains("cumulative set mm") && all.contains("v rod m/s"));
        // Charts left, chamber slice right, table below both.
        let title_row = lines
            .iter()
            .position(|l| l.contains("Blow 1 time series"))
            .unwrap();
        assert!(
            col_of(&lines[title_row], "Slice |x|<0.05")
                > col_of(&lines[title_row], "Blow 1 time series")
        );
        assert!(lines.iter().position(|l| l.contains("Blows (1)")).unwrap() > title_row);
        assert!(lines[1].contains("100.0%"), "{}", lines[1]);
        // The log pane shows beside the table only on big terminals.
        assert_eq!(all.contains("┌ Log"), w >= 100, "{all}");
        if w >= 100 {
            assert!(all.contains("blow 1 done: Δρ = 9.00 mm"));
        }
    }
}

#[test]
fn zoomed_log_pane_fills_the_run_screen() {
    let (mut app, rx) = app_with(FakeEngine::instant());
    open_by_keys(&mut app, "tiny");
    press(&mut app, KeyCode::Char('r'));
    pump(&mut app, &rx, 20, |a| !a.is_running());
    press(&mut app, KeyCode::Left); // Charts → Log
    press(&mut app, KeyCode::Char('z'));
    let all = text(&screen(&app, 80, 24));
    assert!(
        all.contains("┌ Log") && all.contains("blow 1 done") && !all.contains("Blows ("),
        "{all}"
    );
    press(&mut app, KeyCode::Esc);
    assert!(!app.zoomed);
}

#[test]
fn pause_resume_and_cancel() {
    let (mut app, rx) = app_with(slow());
    open_by_keys(&mut app, "tiny");
    press(&mut app, KeyCode::Char('r'));
    pump(&mut app, &rx, 20, |a| a.live.progress.is_some());
    press(&mut app, KeyCode::Char(' '));
    assert_eq!(app.run.as_ref().unwrap().state, RunState::Paused);
    // Drain what was in flight, then nothing more comes while paused.
    std::thread::sleep(Duration::from_millis(100));
    while let Ok(ev) = rx.try_recv() {
        app.handle_event(ev);
    }
    assert!(text(&screen(&app, 80, 24)).contains("paused"));
    let step = app.live.progress.as_ref().unwrap().step;
    std::thread::sleep(Duration::from_millis(150));
    while let Ok(ev) = rx.try_recv() {
        app.handle_event(ev);
    }
    assert_eq!(app.live.progress.as_ref().unwrap().step, step);
    press(&mut app, KeyCode::Char(' '));
    assert_eq!(app.run.as_ref().unwrap().state, RunState::Running);
    pump(&mut app, &rx, 20, |a| {
        a.live.progress.as_ref().unwrap().step > step
    });
    press(&mut app, KeyCode::Esc);
    assert_eq!(app.run.as_ref().unwrap().state, RunState::Cancelling);
    pump(&mut app, &rx, 20, |a| !a.is_running());
    assert!(
        app.log.iter().any(|(_, l)| l.contains("run 1 cancelled")),
        "{:?}",
        app.log
    );
}

#[test]
fn quit_while_running_asks_then_cancels_and_keeps_results() {
    let (mut app, rx) = app_with(slow());
    open_by_keys(&mut app, "tiny");
    app.blows.clear();
    press(&mut app, KeyCode::Char('r'));
    press(&mut app, KeyCode::Char('q'));
    assert_eq!(app.overlay, Some(Overlay::ConfirmQuit));
    for (w, h) in [(80, 24), (160, 48)] {
        let all = text(&screen(&app, w, h));
        assert!(
            all.contains("Quit?") && all.contains("A run is going"),
            "{all}"
        );
    }
    press(&mut app, KeyCode::Char('n'));
    assert_eq!(app.overlay, None);
    assert!(!app.quitting());
    press(&mut app, KeyCode::Char('q'));
    press(&mut app, KeyCode::Char('y'));
    assert!(app.quitting());
    assert!(!app.should_exit());
    pump(&mut app, &rx, 20, App::should_exit);
    assert!(app.log.iter().any(|(_, l)| l.contains("cancelled")));
}

#[test]
fn quit_when_idle_needs_no_confirmation() {
    let (mut app, _rx) = app_with(FakeEngine::instant());
    press(&mut app, KeyCode::Char('q'));
    assert!(app.should_exit());
}

#[test]
fn ctrl_c_and_signals_quit() {
    let (mut app, rx) = app_with(slow());
    open_by_keys(&mut app, "tiny");
    press(&mut app, KeyCode::Char('r'));
    app.handle_event(Event::Terminate);
    assert!(app.quitting());
    pump(&mut app, &rx, 20, App::should_exit);
    let (mut app, _rx) = app_with(FakeEngine::instant());
    app.handle_event(Event::Input(KeyEvent::new(
        KeyCode::Char('c'),
        KeyModifiers::CONTROL,
    )));
    assert!(app.should_exit());
}

#[test]
fn help_lists_every_key() {
    let (mut app, _rx) = app_with(FakeEngine::instant());
    press(&mut app, KeyCode::Char('?'));
    for (w, h) in [(80, 24), (160, 48)] {
        let all = text(&screen(&app, w, h));
        assert!(all.contains("Keys"));
        for (key, what) in spt_vcc::tui::views::HELP {
            assert!(all.contains(key), "{key} missing:\n{all}");
            assert!(all.contains(what), "{what} missing:\n{all}");
        }
    }
    press(&mut app, KeyCode::Esc);
    assert_eq!(app.overlay, None);
}

#[test]
fn sweep_queue_runs_each_case_in_turn() {
    let (mut app, rx) = app_with(FakeEngine::instant());
    open_by_keys(&mut app, "sweepy");
    press(&mut app, KeyCode::Char('s'));
    pump(&mut app, &rx, 30, |a| {
        a.runs_started == 3 && !a.is_running()
    });
    let etas: Vec<f64> = app.blows.iter().map(|b| b.result.eta_d).collect();
    assert_eq!(etas, vec![0.6, 0.6, 0.8, 0.8, 1.0, 1.0]);
    let runs: Vec<u64> = app.blows.iter().map(|b| b.run).collect();
    assert_eq!(runs, vec![1, 1, 2, 2, 3, 3]);
    assert!(text(&screen(&app, 160, 48)).contains("Blows (6)"));
}

#[test]
fn rerun_while_running_cancels_then_starts_the_edited_preset() {
    let (mut app, rx) = app_with(slow());
    open_by_keys(&mut app, "tiny");
    press(&mut app, KeyCode::Char('r'));
    press(&mut app, KeyCode::Char('2'));
    press(&mut app, KeyCode::Right);
    press(&mut app, KeyCode::Char('r'));
    assert_eq!(app.run.as_ref().unwrap().state, RunState::Cancelling);
    pump(&mut app, &rx, 20, |a| a.runs_started == 2);
    assert_eq!(app.run.as_ref().unwrap().id, 2);
    press(&mut app, KeyCode::Esc);
    pump(&mut app, &rx, 20, |a| !a.is_running());
}

#[test]
fn run_screen_before_any_run_says_how_to_start() {
    let (mut app, _rx) = app_with(FakeEngine::instant());
    press(&mut app, KeyCode::Tab);
    press(&mut app, KeyCode::Tab);
    assert_eq!(app.screen, Screen::Run);
    for (w, h) in [(80, 24), (160, 48)] {
        let all = text(&screen(&app, w, h));
        assert!(all.contains("idle: press r to run"), "{all}");
        assert!(all.contains("no particle frame yet") && all.contains("Blows (0)"));
    }
    press(&mut app, KeyCode::BackTab);
    assert_eq!(app.screen, Screen::Params);
    assert!(text(&screen(&app, 80, 24)).contains("no preset open"));
}

#[test]
fn initial_preset_by_name_opens_the_editor() {
    let (tx, _rx) = mpsc::channel();
    let app = App::new(
        &fixtures(),
        Some("tiny".into()),
        Box::new(FakeEngine::instant()),
        tx,
    );
    assert_eq!(app.screen, Screen::Params);
    assert_eq!(app.current.as_ref().unwrap().0.name, "tiny");
    assert_eq!(app.presets[app.picker_index].name(), "tiny");
}

#[test]
fn engine_error_and_panic_are_reported_and_the_ui_stays_usable() {
    let (tx, rx) = mpsc::channel();
    let engine = FnEngine::new(|p, sinks, _commands| {
        for s in sinks.iter_mut() {
            s.event(&SimEvent::Log(format!("starting {}", p.name)));
        }
        if p.seed == 7 {
            anyhow::bail!("the runner is not written yet")
        }
        panic!("boom in the engine")
    });
    let mut app = App::new(&fixtures(), Some("tiny".into()), Box::new(engine), tx);
    press(&mut app, KeyCode::Char('r'));
    pump(&mut app, &rx, 20, |a| !a.is_running());
    assert!(app.log.iter().any(|(_, l)| l == "starting tiny"));
    assert!(app
        .log
        .iter()
        .any(|(_, l)| l.contains("run 1 error: the runner is not written yet")));
    press(&mut app, KeyCode::Char('2'));
    press(&mut app, KeyCode::Down);
    press(&mut app, KeyCode::Down);
    press(&mut app, KeyCode::Down);
    press(&mut app, KeyCode::Down);
    press(&mut app, KeyCode::Right);
    assert_eq!(app.current.as_ref().unwrap().0.seed, 8);
    press(&mut app, KeyCode::Char('r'));
    pump(&mut app, &rx, 20, |a| !a.is_running());
    assert!(
        app.log
            .iter()
            .any(|(_, l)| l.contains("engine panicked: boom in the engine")),
        "{:?}",
        app.log
    );
    assert!(text(&screen(&app, 80, 24)).contains("engine panicked"));
}

#[test]
fn frames_are_requested_as_a_slice_and_drawn() {
    let (tx, rx) = mpsc::channel();
    let seen = std::sync::Arc::new(std::sync::Mutex::new(None));
    let seen2 = seen.clone();
    let engine = FnEngine::new(move |_p, sinks, _c| {
        *seen2.lock().unwrap() = sinks[0].frames();
        Ok(())
    });
    let mut app = App::new(&fixtures(), Some("tiny".into()), Box::new(engine), tx);
    press(&mut app, KeyCode::Char('r'));
    pump(&mut app, &rx, 20, |a| !a.is_running());
    let req = seen.lock().unwrap().unwrap();
    assert_eq!(req.subset, spt_vcc::model::preset::Subset::Slice);
    assert!(req.every_steps >= 50 && req.subset_width > 0.0);

    let (mut app, rx) = app_with(FakeEngine::instant());
    open_by_keys(&mut app, "tiny");
    press(&mut app, KeyCode::Char('r'));
    pump(&mut app, &rx, 20, |a| !a.is_running());
    let frame = app.live.frame.clone().unwrap();
    assert!(frame.geometry.rod.is_some());
    for (w, h) in [(80, 24), (160, 48)] {
        let lines = screen(&app, w, h);
        let title = lines
            .iter()
            .position(|l| l.contains("Slice |x|<0.05"))
            .unwrap();
        // Something was painted inside the canvas (braille dots of particles or walls).
        let painted = lines[title + 1..title + 6]
            .iter()
            .flat_map(|l| l.chars())
            .filter(|c| ('\u{2801}'..='\u{28FF}').contains(c))
            .count();
        assert!(painted > 20, "{}", lines.join("\n"));
        // The legend under the slice: quantity, the five colours, and the top of the scale,
        // the fastest particle in the slice (to the two significant figures shown).
        let legend = lines
            .iter()
            .find(|l| l.contains("speed 0 █████ "))
            .unwrap_or_else(|| panic!("no legend: {}", lines.join("\n")));
        let shown: f64 = legend
            .split("█████ ")
            .nth(1)
            .and_then(|r| r.split(" m/s").next())
            .and_then(|v| v.trim().parse().ok())
            .unwrap_or_else(|| panic!("no scale top in {legend:?}"));
        let fastest = frame
            .positions
            .iter()
            .zip(&frame.scalars)
            .filter(|(p, _)| p[0].abs() < 0.05)
            .map(|(_, s)| f64::from(*s))
            .fold(0.0, f64::max);
        assert!(fastest > 0.0);
        assert!(
            (shown - fastest).abs() <= 0.05 * fastest,
            "{shown} vs {fastest}"
        );
    }
}

/// The run view says where the run records and the command that opens it, and still does
/// after the run ended; with no recording it says nothing of one.
#[test]
fn run_view_shows_the_recording_and_how_to_open_it() {
    let dir = tempfile::tempdir().unwrap();
    let cases = [
        (
            spt_vcc::tui::Recording::Save(dir.path().join("my run.rrd")),
            format!("rerun '{}'", dir.path().join("my run.rrd").display()),
        ),
        (
            spt_vcc::tui::Recording::Vtk(dir.path().join("vtk")),
            format!(
                "paraview {}",
                dir.path().join("vtk/run-1/run.pvd").display()
            ),
        ),
        (
            spt_vcc::tui::Recording::Connect("rerun+http://127.0.0.1:9876/proxy".into()),
            "streaming to rerun+http://127.0.0.1:9876/proxy".into(),
        ),
    ];
    for (rec, expect) in cases {
        let (mut app, rx) = app_with(FakeEngine::instant());
        open_by_keys(&mut app, "tiny");
        app.recording = rec;
        press(&mut app, KeyCode::Char('r'));
        pump(&mut app, &rx, 20, |a| !a.is_running());
        let all = text(&screen(&app, 160, 48));
        assert!(all.contains(&expect), "{expect:?} not in\n{all}");
    }
    let (mut app, rx) = app_with(FakeEngine::instant());
    open_by_keys(&mut app, "tiny");
    press(&mut app, KeyCode::Char('r'));
    pump(&mut app, &rx, 20, |a| !a.is_running());
    let all = text(&screen(&app, 160, 48));
    assert!(!all.contains("open it with") && !all.contains("ParaView frames"));
}
