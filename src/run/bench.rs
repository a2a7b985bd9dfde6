//! Whole-scene throughput: time S steps of a settled packing, like the peer benchmark of
//! `shared/anchors/peer-bench` (floor + cylinder or square box, open top, gravity, Δt = 1e-6 s,
//! G = 9 GPa, ν = 0.2, μ = 0.28), or of a specimen prepared with N particles.

use crate::model::preset::Preset;
use crate::sim::peer::Container;
use crate::sim::World;
use glam::DVec3;
use std::path::Path;
use std::time::Instant;

/// How a packing is laid out for the bench (flattened into the `bench` subcommand).
#[derive(Debug, Clone, Default, clap::Args)]
pub struct Layout {
    /// Tile a box packing NX×NY times side by side (e.g. 5x2) for large N cheaply: the
    /// settled packing is replicated, no preparation or settling is run.
    #[arg(long, value_parser = parse_tile)]
    pub tile: Option<(usize, usize)>,
    /// Scramble the particle order (fixed seed) before the run, to measure locality.
    #[arg(long)]
    pub shuffle: bool,
    /// Keep the file's particle order instead of renumbering in Morton order at rebuilds.
    #[arg(long)]
    pub no_sort: bool,
    /// Cost experiment: also integrate angular velocities and pair torques (the model
    /// blocks rotation), to measure what a rotating-sphere code pays for it.
    #[arg(long)]
    pub rotation: bool,
    /// The near list's skin as a fraction of the neighbour list's (a cost knob only: every
    /// value gives the same bits).
    #[arg(long)]
    pub near_skin: Option<f64>,
    /// Measure the unbalanced-force ratio every step (by default the bench scene, which
    /// never reads it, skips its two sums of |F|, as LIGGGHTS computes its diagnostics only
    /// for output).
    #[arg(long)]
    pub unbalanced: bool,
}

fn parse_tile(s: &str) -> Result<(usize, usize), String> {
    let (a, b) = s.split_once('x').ok_or("expected NXxNY, e.g. 5x2")?;
    let p = |t: &str| t.trim().parse::<usize>().map_err(|e| e.to_string());
    Ok((p(a)?, p(b)?))
}

/// Apply tiling and shuffling to a packing; returns the container to use.
pub fn lay_out(
    pos: &mut Vec<DVec3>,
    rad: &mut Vec<f64>,
    c: Container,
    layout: &Layout,
) -> anyhow::Result<Container> {
    let mut c = c;
    if let Some((nx, ny)) = layout.tile {
        let Container::Box(l) = c else {
            anyhow::bail!("--tile needs a box packing (--box L)");
        };
        anyhow::ensure!(nx >= 1 && ny >= 1, "--tile needs NX, NY >= 1");
        let (p0, r0) = (pos.clone(), rad.clone());
        pos.clear();
        rad.clear();
        // Tile by tile: a tile's wall layer touches the next tile's wall layer at most, so
        // the seams start without overlaps.
        for b in 0..ny {
            for a in 0..nx {
                let off = DVec3::new(a as f64 * l, b as f64 * l, 0.0);
                pos.extend(p0.iter().map(|p| *p + off));
                rad.extend_from_slice(&r0);
            }
        }
        c = Container::Rect(nx as f64 * l, ny as f64 * l);
    }
    if layout.shuffle {
        use rand::seq::SliceRandom;
        use rand::SeedableRng;
        let mut idx: Vec<usize> = (0..pos.len()).collect();
        idx.shuffle(&mut rand_chacha::ChaCha8Rng::seed_from_u64(7));
        *pos = idx.iter().map(|&i| pos[i]).collect();
        *rad = idx.iter().map(|&i| rad[i]).collect();
    }
    Ok(c)
}

/// Peak resident memory of this process (VmHWM), bytes, where /proc is available.
pub fn peak_rss_bytes() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

/// Read `x y z r` lines.
pub fn read_xyzr(path: &Path) -> anyhow::Result<(Vec<DVec3>, Vec<f64>)> {
    let text = std::fs::read_to_string(path)?;
    let mut pos = Vec::new();
    let mut rad = Vec::new();
    for (k, line) in text.lines().enumerate() {
        let v: Vec<f64> = line
            .split_whitespace()
            .map(str::parse)
            .collect::<Result<_, _>>()
            .map_err(|e| anyhow::anyhow!("{}:{}: {e}", path.display(), k + 1))?;
        if v.is_empty() {
            continue;
        }
        anyhow::ensure!(
            v.len() == 4,
            "{}:{}: expected 'x y z r'",
            path.display(),
            k + 1
        );
        pos.push(DVec3::new(v[0], v[1], v[2]));
        rad.push(v[3]);
    }
    Ok((pos, rad))
}

/// Result of a timed run.
#[derive(Debug, Clone, Copy)]
pub struct Timing {
    pub particles: usize,
    pub steps: u64,
    pub seconds: f64,
    pub rebuilds: u64,
    pub near_refreshes: u64,
}

impl Timing {
    pub fn particle_steps_per_second(&self) -> f64 {
        self.particles as f64 * self.steps as f64 / self.seconds
    }
}

/// Relax `relax` steps untimed, then time `steps` steps at a fixed Δt.
pub fn time_steps(w: &mut World, dt: Option<f64>, relax: u64, steps: u64) -> Timing {
    // Each step's second half-kick goes with the next step's drift, as in the phases.
    let step = |w: &mut World| {
        if let Some(dt) = dt {
            w.dt = dt;
        }
        w.step_deferred();
    };
    for _ in 0..relax {
        step(w);
    }
    let (r0, n0) = (w.rebuilds, w.near_refreshes);
    let t = Instant::now();
    for _ in 0..steps {
        step(w);
    }
    w.settle();
    Timing {
        particles: w.len(),
        steps,
        seconds: t.elapsed().as_secs_f64(),
        rebuilds: w.rebuilds - r0,
        near_refreshes: w.near_refreshes - n0,
    }
}

/// A preset whose chamber holds about `n` particles of the default grading, keeping the
/// paper's height/diameter ratio.
pub fn preset_for_particles(n: usize) -> Preset {
    let mut p: Preset = Preset::from_toml_str("name = \"bench\"", "bench", &[]).expect("valid");
    // ≈58,000 particles at full scale (D 0.76 m, H 0.5 m): scale the volume by n/58,000.
    let s = (n as f64 / 58_000.0).cbrt();
    p.name = format!("bench-{n}");
    p.chamber.diameter = 0.76 * s;
    p.chamber.height = 0.5 * s;
    p.specimen.porosity = 0.40;
    p.numerics.density_scale = 100.0;
    p
}
