//! What every integration test file shares: the checkout's root, the binary under test, and
//! (for the sink tests) the scripted engine in `fake`.
#![allow(dead_code)]

pub mod fake;

use std::path::Path;
use std::process::Command;

/// The checkout: presets, scripts and docs are found from here.
pub fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// The `spt-vcc` binary under test, working in the checkout.
pub fn spt_vcc() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_spt-vcc"));
    c.current_dir(root());
    c
}
