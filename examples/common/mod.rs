//! What the diagnostic examples share: `PRESET CHECKPOINTS [--set K=V ...]` on the command
//! line, read into the preset and its installed world.
use spt_vcc::model::preset::Preset;
use spt_vcc::model::scene::ChamberWalls;
use spt_vcc::sim::World;
use std::path::PathBuf;

/// The preset (with its `--set` overrides) and its installed world from the checkpoint
/// folder; `name` is the example's, for the usage line.
pub fn installed_from_args(name: &str) -> anyhow::Result<(Preset, World, ChamberWalls)> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    anyhow::ensure!(
        args.len() >= 2,
        "usage: {name} PRESET CHECKPOINTS [--set K=V ...]"
    );
    let preset = PathBuf::from(&args[0]);
    let dir = PathBuf::from(&args[1]);
    let sets: Vec<String> = args[2..]
        .chunks(2)
        .filter(|c| c[0] == "--set")
        .map(|c| c[1].clone())
        .collect();
    let p = Preset::load(&preset, &sets).map_err(|e| anyhow::anyhow!("{e}"))?;
    let (w, ch) = spt_vcc::run::extreme::installed_world(&p, &dir)?;
    Ok((p, w, ch))
}
