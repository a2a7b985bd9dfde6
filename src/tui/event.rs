//! The one channel the UI thread listens on, and the input thread that feeds it.

use crate::protocol::events::SimEvent;
use crossterm::event::{KeyEvent, KeyEventKind};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::Sender;
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

/// Everything the UI thread reacts to.
#[derive(Debug)]
pub enum Event {
    Input(KeyEvent),
    /// No input for a poll period (keeps the clock and the ETA moving).
    Tick,
    Resize,
    /// Boxed: a blow's result is far larger than a key press.
    Sim(Box<SimEvent>),
    /// A run's engine thread ended (always after its last `Sim` event); `error` if it failed.
    RunEnded {
        id: u64,
        error: Option<String>,
    },
    /// SIGINT/SIGTERM/SIGHUP: leave as after Ctrl-C.
    Terminate,
}

/// How long the input thread waits for a terminal event before sending a `Tick`.
pub const POLL: Duration = Duration::from_millis(50);

/// Read crossterm events until `stop` is set or the UI hangs up.
pub fn spawn_input_thread(
    tx: Sender<Event>,
    stop: Arc<AtomicBool>,
) -> std::io::Result<JoinHandle<()>> {
    std::thread::Builder::new()
        .name("spt-tui-input".into())
        .spawn(move || {
            while !stop.load(Ordering::Relaxed) {
                let ev = match crossterm::event::poll(POLL) {
                    Ok(true) => match crossterm::event::read() {
                        // Release events (Windows, kitty protocol) would double every key.
                        Ok(crossterm::event::Event::Key(k)) if k.kind != KeyEventKind::Release => {
                            Event::Input(k)
                        }
                        Ok(crossterm::event::Event::Resize(..)) => Event::Resize,
                        Ok(_) => continue,
                        Err(_) => Event::Tick,
                    },
                    Ok(false) => Event::Tick,
                    Err(_) => {
                        std::thread::sleep(POLL);
                        Event::Tick
                    }
                };
                if tx.send(ev).is_err() {
                    break;
                }
            }
        })
}
