//! The TUI with a scripted fake engine, for manual testing and `tests/tmux_e2e.sh`.
//!
//! Usage: `cargo run --release --example tui_fake -- [tui] [--presets-dir DIR] [PRESET]`
//! (DIR defaults to `tests/fixtures/presets`). `--instant` makes runs finish at once;
//! `--flood` sends millions of events as fast as it can (UI stress test).

use spt_vcc::tui::{self, FakeEngine, TuiOptions};
use std::path::PathBuf;

fn main() -> anyhow::Result<()> {
    let mut dir = PathBuf::from("tests/fixtures/presets");
    let mut initial = None;
    let mut engine = FakeEngine::realtime();
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "tui" => {}
            "--presets-dir" => {
                dir = PathBuf::from(
                    args.next()
                        .ok_or_else(|| anyhow::anyhow!("--presets-dir needs a folder"))?,
                );
            }
            "--instant" => engine = FakeEngine::instant(),
            "--flood" => engine = FakeEngine::flood(),
            other if other.starts_with('-') => anyhow::bail!("unknown option {other}"),
            other => initial = Some(PathBuf::from(other)),
        }
    }
    tui::run_with_engine(&dir, initial, TuiOptions::with_threads(1), Box::new(engine))
}
