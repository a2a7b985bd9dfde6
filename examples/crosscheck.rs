//! Cross-check against LIGGGHTS: a settled packing in a rigid frictionless container,
//! compressed by a rigid frictionless lid moving down at a constant speed (see
//! `docs/crosscheck.md` and `scripts/crosscheck_liggghts.sh`, which runs both codes).
//!
//! - `run`: our side of the problem; writes the lid stress–strain curve as CSV.
//! - `coord`: the coordination number of a LIGGGHTS dump, counted as `run` counts ours.
//! - `compare`: reads two or more curves, prints the first two side by side as CSV, their
//!   largest relative stress deviation, and plots all of them into an SVG.
//!
//! `cargo build --release --example crosscheck`, then `crosscheck --help`.

use anyhow::{bail, ensure, Context, Result};
use clap::{Parser, Subcommand};
use glam::DVec3;
use plotters::prelude::*;
use spt_vcc::run::bench::read_xyzr;
use spt_vcc::sim::contact::{mix, ContactLaw, Kept, ShearHistory, Turn};
use spt_vcc::sim::{Cylinder, Servo, Shape, Wall, World, WorldParams};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

#[derive(Parser)]
#[command(about = "Lid compression of a peer packing: our side, and the comparison")]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Seat the lid on a peer packing: servo it to a target stress until at rest
    /// (quasi-static: local damping, density scaling); open every contact by shrinking the
    /// spheres a little; write that state
    /// for both codes (LIGGGHTS data, `x y z r`, the lid as STL) and print the lid height.
    Prepare(PrepareArgs),
    /// Compress the packing with our code; CSV `step,strain,stress_pa,lid_contacts` to --out.
    Run(RunArgs),
    /// Particle–particle coordination of a LIGGGHTS `write_dump ... custom id x y z radius`.
    Coord { dump: PathBuf },
    /// Compare curves (`label=path`, the first two are compared) and plot them.
    Compare(CompareArgs),
}

/// The container, shared by `prepare` and `run`.
#[derive(clap::Args, Clone, Copy)]
struct ContainerArgs {
    /// Square box [0, L]² (s1, m1).
    #[arg(long, conflicts_with = "diameter")]
    r#box: Option<f64>,
    /// Cylinder of this diameter around the z axis (l1).
    #[arg(long)]
    diameter: Option<f64>,
}

/// The material, shared by `prepare` and `run`.
#[derive(clap::Args, Clone, Copy)]
struct Material {
    /// Particle shear modulus, Pa.
    #[arg(long, default_value_t = 9e9)]
    shear_modulus: f64,
    /// Particle Poisson ratio.
    #[arg(long, default_value_t = 0.2)]
    poisson: f64,
    /// Particle–particle friction (the walls and the lid are frictionless).
    #[arg(long, default_value_t = 0.28)]
    friction: f64,
    /// Particle density, kg/m³.
    #[arg(long, default_value_t = 2650.0)]
    density: f64,
    /// Neighbour-list skin, m (LIGGGHTS' `neighbor` distance in the peer inputs).
    #[arg(long, default_value_t = 1.66e-3)]
    skin: f64,
    /// Threads (rayon).
    #[arg(long, default_value_t = 2)]
    threads: usize,
    /// Control: LIGGGHTS' total shear form, F_s = k_s(δ)·ξ (see `Kept::Displacement`).
    #[arg(long)]
    shear_total: bool,
    /// Control: LIGGGHTS' projection of the shear history, magnitude not kept (see
    /// `Turn::Project`).
    #[arg(long)]
    shear_project_only: bool,
}

#[derive(clap::Args)]
struct PrepareArgs {
    /// The peer packing, a LIGGGHTS data file (atom style granular).
    #[arg(long)]
    data: PathBuf,
    #[command(flatten)]
    container: ContainerArgs,
    #[command(flatten)]
    material: Material,
    /// Lid stress to seat at, Pa.
    #[arg(long, default_value_t = 1e5)]
    target: f64,
    /// Particle friction while seating. Without friction the seated state has no shear
    /// forces, so positions and radii (all a data file carries) are the whole state and
    /// both codes start from the same equilibrium, contacts closed.
    #[arg(long, default_value_t = 0.0)]
    seat_friction: f64,
    /// Open every contact after seating (shrink the spheres): the start for a packing seated
    /// with friction, whose shear forces a data file cannot carry.
    #[arg(long)]
    open: bool,
    /// Local damping α while seating.
    #[arg(long, default_value_t = 0.7)]
    damping: f64,
    /// Density scaling while seating (the end state is static: masses do not enter it).
    #[arg(long, default_value_t = 100.0)]
    density_scale: f64,
    /// Seated: lid stress within 1 % of the target and the mean unbalanced-force ratio
    /// below this.
    #[arg(long, default_value_t = 1e-4)]
    unbalanced: f64,
    /// Step budget.
    #[arg(long, default_value_t = 400_000)]
    max_steps: u64,
    /// Output files: LIGGGHTS data (two atom types, no velocities), `x y z r`, lid STL.
    #[arg(long)]
    out_data: PathBuf,
    #[arg(long)]
    out_xyzr: PathBuf,
    #[arg(long)]
    out_stl: PathBuf,
}

#[derive(clap::Args)]
struct RunArgs {
    /// `x y z r` lines (from `prepare`).
    #[arg(long)]
    packing: PathBuf,
    #[command(flatten)]
    container: ContainerArgs,
    #[command(flatten)]
    material: Material,
    /// Lid height at the start, m (the top of the highest sphere if not given).
    #[arg(long)]
    lid: Option<f64>,
    /// Lid speed, m/s (down).
    #[arg(long)]
    speed: f64,
    /// Stages run before the compared compression, each `speed:steps:drag` (m/s down, steps,
    /// viscous drag c in N·s/m): e.g. a preload and then a hold with the lid still and
    /// drag on, so the compared stage starts from a jammed packing at rest. The strain
    /// counts the lid's whole travel from `--lid`.
    #[arg(long = "before", value_parser = parse_stage)]
    before: Vec<Stage>,
    /// Lid strain to reach, of the initial lid height.
    #[arg(long, required_unless_present = "steps")]
    strain: Option<f64>,
    /// Steps to run (instead of --strain).
    #[arg(long)]
    steps: Option<u64>,
    /// Time step, s.
    #[arg(long)]
    dt: f64,
    /// Write a sample every this many steps.
    #[arg(long, default_value_t = 1000)]
    every: u64,
    /// Local (Cundall) damping α.
    #[arg(long, default_value_t = 0.0)]
    damping: f64,
    /// Viscous drag −c·v on every sphere, c in N·s/m (LIGGGHTS' `fix viscous c`).
    #[arg(long, default_value_t = 0.0)]
    drag: f64,
    /// Move every sphere by up to this much (m, seeded) before the start: a control that
    /// changes nothing of the problem but the last digits, to see how far chaos alone
    /// takes two runs apart.
    #[arg(long, default_value_t = 0.0)]
    jitter: f64,
    /// The inertial number is reported from this strain and lid stress (Pa) on, where the
    /// comparison starts.
    #[arg(long, default_value_t = 0.0005)]
    skip: f64,
    #[arg(long, default_value_t = 0.0)]
    skip_stress: f64,
    #[arg(long)]
    out: PathBuf,
}

#[derive(clap::Args)]
struct CompareArgs {
    /// `label=path` curves: CSV or whitespace columns `step strain stress ...`; lines that
    /// do not start with a number are skipped.
    #[arg(long = "curve", required = true, num_args = 1)]
    curves: Vec<String>,
    /// Strain below which the deviation is not counted.
    #[arg(long, default_value_t = 0.0005)]
    skip: f64,
    /// Nor is it counted before the second curve first reaches this stress, Pa (the first
    /// contacts form over a range of strains).
    #[arg(long, default_value_t = 0.0)]
    skip_stress: f64,
    /// Plot title.
    #[arg(long, default_value = "lid stress vs strain")]
    title: String,
    #[arg(long)]
    svg: Option<PathBuf>,
}

fn main() -> Result<()> {
    match Cli::parse().cmd {
        Cmd::Prepare(a) => prepare(a),
        Cmd::Run(a) => run(a),
        Cmd::Coord { dump } => {
            let (pos, rad) = read_dump(&dump)?;
            println!("coordination: {:.4}", coordination(&pos, &rad));
            Ok(())
        }
        Cmd::Compare(a) => compare(a),
    }
}

/// Index of the lid among the walls of [`scene`].
struct Scene {
    world: World,
    lid: usize,
}

/// The packing in its frictionless container with the lid at `h0`, gravity off.
fn scene(
    pos: Vec<DVec3>,
    rad: Vec<f64>,
    c: ContainerArgs,
    m: Material,
    h0: f64,
    damping: f64,
) -> Result<Scene> {
    let (g, nu) = (m.shear_modulus, m.poisson);
    let mixed = mix(g, nu, g, nu).map_err(|nu| anyhow::anyhow!("mixed ν {nu} out of range"))?;
    let law = ContactLaw {
        shear: ShearHistory {
            kept: if m.shear_total {
                Kept::Displacement
            } else {
                Kept::Force
            },
            turn: if m.shear_project_only {
                Turn::Project
            } else {
                Turn::Rotate
            },
        },
        ..ContactLaw::new(mixed, m.friction)
    };
    // The walls and the lid are of the particles' material, without friction, as
    // LIGGGHTS' walls of a second atom type with the same E and ν.
    let wall_law = ContactLaw::new(mixed, 0.0);
    let params = WorldParams {
        dt_fraction: 0.2,
        skin: m.skin,
        damping,
        particle_gravity: 0.0,
        rod_gravity: 0.0,
        overlap_cap: 0.5,
    };
    let mut w = World::new(pos, rad, m.density, g, nu, law, params);
    let plane = Shape::plane;
    w.add_wall(Wall::new(plane(DVec3::Z), 0.0, wall_law));
    let area = match (c.r#box, c.diameter) {
        (Some(l), None) => {
            w.add_wall(Wall::new(plane(DVec3::X), 0.0, wall_law));
            w.add_wall(Wall::new(plane(-DVec3::X), -l, wall_law));
            w.add_wall(Wall::new(plane(DVec3::Y), 0.0, wall_law));
            w.add_wall(Wall::new(plane(-DVec3::Y), -l, wall_law));
            l * l
        }
        (None, Some(d)) => {
            w.add_wall(Wall::new(Shape::Cylinder(Cylinder), d / 2.0, wall_law));
            std::f64::consts::PI * d * d / 4.0
        }
        _ => bail!("give --box L or --diameter D"),
    };
    // The lid: n·x = position with n = −z, so position = −z and a lid moving down has a
    // positive speed.
    let mut lid = Wall::new(plane(-DVec3::Z), -h0, wall_law);
    lid.area = area;
    let lid = w.add_wall(lid);
    Ok(Scene { world: w, lid })
}

fn threads(n: usize) -> Result<()> {
    rayon::ThreadPoolBuilder::new()
        .num_threads(n)
        .build_global()
        .context("thread pool")
}

fn top(pos: &[DVec3], rad: &[f64]) -> f64 {
    pos.iter()
        .zip(rad)
        .map(|(p, r)| p.z + r)
        .fold(f64::NEG_INFINITY, f64::max)
}

fn prepare(a: PrepareArgs) -> Result<()> {
    threads(a.material.threads)?;
    let (pos, rad, bounds) = read_data(&a.data)?;
    let h_top = top(&pos, &rad);
    let n = pos.len();
    let seat = Material {
        friction: a.seat_friction,
        ..a.material
    };
    let Scene { world: mut w, lid } = scene(pos, rad, a.container, seat, h_top, a.damping)?;
    w.set_density_scale(a.density_scale);
    w.set_unbalanced_on_request(true);
    let r_min = w.radii.iter().cloned().fold(f64::INFINITY, f64::min);
    w.walls[lid].servo = Some(Servo {
        target: a.target,
        relaxation: 0.2,
        max_speed: (2e-4 * r_min / w.dt).min(0.2),
        response_time: None,
    });
    let t = Instant::now();
    // Seat: the servo brings the lid to the target and the packing to rest.
    let mut s = 0u64;
    loop {
        ensure!(s < a.max_steps, "not seated within {} steps", a.max_steps);
        let check = s.is_multiple_of(200);
        if check {
            w.measure_unbalanced_next_step();
        }
        w.step();
        s += 1;
        if !check {
            continue;
        }
        let l = &w.walls[lid];
        let err = (l.stress() - a.target).abs() / a.target;
        if s % 10_000 == 1 {
            eprintln!(
                "prepare: step {s}, lid {:.6} m, stress {:.1} Pa, unbalanced {:.2e}",
                -l.position,
                l.stress(),
                w.unbalanced
            );
        }
        if err < 0.01 && w.unbalanced < a.unbalanced {
            break;
        }
    }
    let l = &w.walls[lid];
    eprintln!(
        "prepare: {n} particles, {s} steps in {:.1} s; lid {:.6} m (from {h_top:.6}), stress {:.1} Pa, coordination {:.3}, unbalanced {:.2e}",
        t.elapsed().as_secs_f64(),
        -l.position,
        l.stress(),
        w.coordination(),
        w.unbalanced
    );
    let seated_stress = l.stress();
    let seated_z = w.coordination();
    let pos = w.positions.clone();
    let (rad, h0) = if a.open {
        let (rad, mean, max) = opened(&pos, &w.radii, a.container);
        println!("radius_shrink: mean {mean:.3e}, max {max:.3e} of the radius");
        let h0 = top(&pos, &rad);
        (rad, h0)
    } else {
        (w.radii.clone(), -w.walls[lid].position)
    };
    write_state(
        &pos,
        &rad,
        a.material.density,
        &bounds,
        &a.out_data,
        &a.out_xyzr,
    )?;
    write_stl(&a.out_stl, a.container, h0)?;
    println!("lid_height: {h0:.17e}");
    println!("lid_area: {:.17e}", w.walls[lid].area);
    println!("seated_stress: {seated_stress:.6e}");
    println!("seated_coordination: {seated_z:.4}");
    println!("seated_lid_height: {:.17e}", -w.walls[lid].position);
    println!("start_coordination: {:.4}", coordination(&pos, &rad));
    Ok(())
}

/// Radii that open every contact of a seated packing (a data file carries no contact
/// history, and a frictional packing that loses its tangential forces collapses; one
/// without contacts has none to lose): each sphere shrinks by half its largest pair overlap
/// (so every pair's gap is at least zero) or its wall overlap, and a hair more. Also the
/// mean and largest shrink as fractions of the radius.
fn opened(pos: &[DVec3], radii: &[f64], c: ContainerArgs) -> (Vec<f64>, f64, f64) {
    let n = pos.len();
    let mut shrink = vec![0.0f64; n];
    for_each_pair(pos, radii, |i, j, overlap| {
        shrink[i] = shrink[i].max(overlap / 2.0);
        shrink[j] = shrink[j].max(overlap / 2.0);
    });
    for (i, (p, r)) in pos.iter().zip(radii).enumerate() {
        let wall = match (c.r#box, c.diameter) {
            (Some(l), _) => [p.x, p.y, l - p.x, l - p.y, p.z]
                .iter()
                .map(|g| r - g)
                .fold(0.0, f64::max),
            (None, Some(d)) => (r - p.z).max((p.x * p.x + p.y * p.y).sqrt() + r - d / 2.0),
            _ => 0.0,
        };
        shrink[i] = shrink[i].max(wall);
    }
    let frac = || shrink.iter().zip(radii).map(|(s, r)| s / r);
    let max = frac().fold(0.0, f64::max);
    let mean = frac().sum::<f64>() / n as f64;
    let rad = radii
        .iter()
        .zip(&shrink)
        .map(|(r, s)| (r - s) * (1.0 - 1e-9))
        .collect();
    (rad, mean, max)
}

/// Positions, radii and the box lines of a LIGGGHTS data file (atom style granular:
/// `id type diameter density x y z ...`), in file order.
fn read_data(path: &Path) -> Result<(Vec<DVec3>, Vec<f64>, Vec<String>)> {
    let text = std::fs::read_to_string(path).with_context(|| path.display().to_string())?;
    let mut pos = Vec::new();
    let mut rad = Vec::new();
    let mut bounds = Vec::new();
    let mut section = "";
    for line in text.lines() {
        let l = line.split('#').next().unwrap_or("").trim();
        if l.is_empty() {
            continue;
        }
        if l.ends_with("xlo xhi") || l.ends_with("ylo yhi") || l.ends_with("zlo zhi") {
            bounds.push(l.to_string());
            continue;
        }
        if l.starts_with(|c: char| c.is_ascii_alphabetic()) {
            section = if l.starts_with("Atoms") {
                "atoms"
            } else {
                "other"
            };
            continue;
        }
        if section == "atoms" {
            let v: Vec<f64> = l
                .split_whitespace()
                .map(str::parse)
                .collect::<Result<_, _>>()
                .with_context(|| format!("{}: {l}", path.display()))?;
            ensure!(v.len() >= 7, "{}: short Atoms line {l}", path.display());
            pos.push(DVec3::new(v[4], v[5], v[6]));
            rad.push(0.5 * v[2]);
        }
    }
    ensure!(bounds.len() == 3, "{}: no box bounds", path.display());
    Ok((pos, rad, bounds))
}

/// Spheres at rest as a LIGGGHTS data file (type 1, two atom types) and as `x y z r`
/// lines, in order, with every digit.
fn write_state(
    pos: &[DVec3],
    rad: &[f64],
    density: f64,
    bounds: &[String],
    data: &Path,
    xyzr: &Path,
) -> Result<()> {
    let mut d = std::io::BufWriter::new(std::fs::File::create(data)?);
    writeln!(d, "LIGGGHTS data file: spt-vcc crosscheck prepare\n")?;
    writeln!(d, "{} atoms\n2 atom types\n", pos.len())?;
    for b in bounds {
        writeln!(d, "{b}")?;
    }
    writeln!(d, "\nAtoms\n")?;
    let mut x = std::io::BufWriter::new(std::fs::File::create(xyzr)?);
    for (i, (p, r)) in pos.iter().zip(rad).enumerate() {
        writeln!(
            d,
            "{} 1 {:e} {density:e} {:e} {:e} {:e} 0 0 0",
            i + 1,
            2.0 * r,
            p.x,
            p.y,
            p.z
        )?;
        writeln!(x, "{:e} {:e} {:e} {:e}", p.x, p.y, p.z, r)?;
    }
    d.flush()?;
    x.flush()?;
    Ok(())
}

/// The lid for LIGGGHTS: two triangles at height h covering the container.
fn write_stl(path: &Path, c: ContainerArgs, h: f64) -> Result<()> {
    let (lo, hi) = match (c.r#box, c.diameter) {
        (Some(l), _) => (-0.005, l + 0.005),
        (None, Some(d)) => (-d / 2.0 - 0.005, d / 2.0 + 0.005),
        _ => bail!("give --box L or --diameter D"),
    };
    let mut f = std::io::BufWriter::new(std::fs::File::create(path)?);
    writeln!(f, "solid lid")?;
    for tri in [
        [(lo, lo), (hi, lo), (hi, hi)],
        [(lo, lo), (hi, hi), (lo, hi)],
    ] {
        writeln!(f, "  facet normal 0 0 1\n    outer loop")?;
        for (a, b) in tri {
            writeln!(f, "      vertex {a:e} {b:e} {h:e}")?;
        }
        writeln!(f, "    endloop\n  endfacet")?;
    }
    writeln!(f, "endsolid lid")?;
    f.flush()?;
    Ok(())
}

/// One stage of a compression: lid speed (m/s, down), steps, viscous drag c (N·s/m).
#[derive(Clone, Copy, Debug)]
struct Stage {
    speed: f64,
    steps: u64,
    drag: f64,
}

fn parse_stage(s: &str) -> Result<Stage, String> {
    let v: Vec<&str> = s.split(':').collect();
    let bad = || format!("a stage is speed:steps:drag (m/s, steps, N s/m), got `{s}`");
    if v.len() != 3 {
        return Err(bad());
    }
    let st = Stage {
        speed: v[0].parse().map_err(|_| bad())?,
        steps: v[1].parse().map_err(|_| bad())?,
        drag: v[2].parse().map_err(|_| bad())?,
    };
    if !(st.speed.is_finite() && st.drag >= 0.0) {
        return Err(format!("{}: speed must be finite and drag ≥ 0", bad()));
    }
    Ok(st)
}

fn run(a: RunArgs) -> Result<()> {
    threads(a.material.threads)?;
    let (mut pos, rad) = read_xyzr(&a.packing)?;
    if a.jitter > 0.0 {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        for p in &mut pos {
            *p += DVec3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
            ) * a.jitter;
        }
    }
    ensure!(!pos.is_empty(), "empty packing");
    let h0 = a.lid.unwrap_or_else(|| top(&pos, &rad));
    let n = pos.len();
    let Scene { world: mut w, lid } = scene(pos, rad, a.container, a.material, h0, a.damping)?;
    let steps = match (a.steps, a.strain) {
        (Some(s), _) => s,
        (None, Some(e)) => (e * h0 / (a.speed * a.dt)).round() as u64,
        (None, None) => bail!("give --steps or --strain"),
    };
    let mut stages = a.before.clone();
    stages.push(Stage {
        speed: a.speed,
        steps,
        drag: a.drag,
    });
    eprintln!(
        "ours: {n} particles, lid at {h0:.6} m, dt {:.3e} s, damping {}, stages (m/s, steps, N s/m) {stages:?}",
        a.dt, a.damping
    );
    let mut out = std::io::BufWriter::new(std::fs::File::create(&a.out)?);
    writeln!(out, "step,strain,stress_pa,lid_contacts")?;
    let t = Instant::now();
    // Lowest and last lid stress past the skip, for the inertial number.
    let (mut low, mut last) = (f64::INFINITY, 0.0);
    let (mut s, mut travel) = (0u64, 0.0);
    let total: u64 = stages.iter().map(|st| st.steps).sum();
    for (k, st) in stages.iter().enumerate() {
        w.walls[lid].speed = st.speed;
        w.set_viscous_drag(st.drag);
        let compared = k + 1 == stages.len();
        for _ in 0..st.steps {
            w.dt = a.dt;
            w.step_deferred();
            s += 1;
            travel += st.speed * a.dt;
            if s.is_multiple_of(a.every) || s == total {
                let l = &w.walls[lid];
                let strain = travel / h0;
                writeln!(out, "{s},{strain:.8e},{:.8e},{}", l.stress(), l.contacts)?;
                if compared && strain > a.skip && (low.is_finite() || l.stress() >= a.skip_stress) {
                    low = low.min(l.stress());
                    last = l.stress();
                }
            }
        }
        if !compared {
            eprintln!(
                "ours: stage {k} ends at strain {:.6e}, lid stress {:.6e} Pa, kinetic energy {:.6e} J",
                travel / h0,
                w.walls[lid].stress(),
                w.kinetic_energy()
            );
        }
    }
    let steps = total;
    w.settle();
    out.flush()?;
    ensure!(w.check_finite().is_none(), "non-finite state");
    let z = coordination(&w.positions, &w.radii);
    eprintln!(
        "ours: {steps} steps in {:.1} s, {:.2} M particle-steps/s",
        t.elapsed().as_secs_f64(),
        n as f64 * steps as f64 / t.elapsed().as_secs_f64() / 1e6
    );
    println!("coordination: {z:.4}");
    println!("coordination_world: {:.4}", w.coordination());
    println!("kinetic_energy: {:.6e}", w.kinetic_energy());
    println!("lid_contacts: {}", w.walls[lid].contacts);
    // I = γ̇·d·√(ρ/σ), γ̇ the lid's strain rate, d the mean diameter.
    let d = 2.0 * w.radii.iter().sum::<f64>() / n as f64;
    let inertial = |sigma: f64| a.speed / h0 * d * (a.material.density / sigma).sqrt();
    println!(
        "inertial_number: {:.2e} at the lowest stress compared ({low:.4e} Pa), {:.2e} at the end ({last:.4e} Pa)",
        inertial(low),
        inertial(last)
    );
    Ok(())
}

/// Calls `f(i, j, overlap)` for every touching pair i < j (overlap > 0).
fn for_each_pair(pos: &[DVec3], rad: &[f64], mut f: impl FnMut(usize, usize, f64)) {
    let r_max = rad.iter().cloned().fold(0.0, f64::max);
    let cell = 2.0 * r_max;
    let key = |p: DVec3| {
        (
            (p.x / cell).floor() as i64,
            (p.y / cell).floor() as i64,
            (p.z / cell).floor() as i64,
        )
    };
    let mut grid: std::collections::HashMap<(i64, i64, i64), Vec<usize>> = Default::default();
    for (i, p) in pos.iter().enumerate() {
        grid.entry(key(*p)).or_default().push(i);
    }
    for (i, p) in pos.iter().enumerate() {
        let (cx, cy, cz) = key(*p);
        for dx in -1..=1 {
            for dy in -1..=1 {
                for dz in -1..=1 {
                    let Some(c) = grid.get(&(cx + dx, cy + dy, cz + dz)) else {
                        continue;
                    };
                    for &j in c {
                        let overlap = rad[i] + rad[j] - (pos[j] - *p).length();
                        if j > i && overlap > 0.0 {
                            f(i, j, overlap);
                        }
                    }
                }
            }
        }
    }
}

/// Particle–particle contacts per particle (overlap > 0), from positions: the same count
/// for both codes' end states.
fn coordination(pos: &[DVec3], rad: &[f64]) -> f64 {
    let mut touching = 0usize;
    for_each_pair(pos, rad, |_, _, _| touching += 1);
    2.0 * touching as f64 / pos.len() as f64
}

/// Positions and radii of a LIGGGHTS custom dump with columns `id x y z radius`.
fn read_dump(path: &Path) -> Result<(Vec<DVec3>, Vec<f64>)> {
    let text = std::fs::read_to_string(path).with_context(|| path.display().to_string())?;
    let mut lines = text.lines();
    let cols: Vec<&str> = lines
        .by_ref()
        .find(|l| l.starts_with("ITEM: ATOMS"))
        .context("no ITEM: ATOMS line")?
        .split_whitespace()
        .skip(2)
        .collect();
    let col = |name: &str| {
        cols.iter()
            .position(|c| *c == name)
            .with_context(|| format!("no column {name}"))
    };
    let (x, y, z, r) = (col("x")?, col("y")?, col("z")?, col("radius")?);
    let mut pos = Vec::new();
    let mut rad = Vec::new();
    for l in lines {
        let v: Vec<f64> = l
            .split_whitespace()
            .map(str::parse)
            .collect::<Result<_, _>>()?;
        pos.push(DVec3::new(v[x], v[y], v[z]));
        rad.push(v[r]);
    }
    Ok((pos, rad))
}

/// A curve: (strain, stress Pa) samples in strain order.
struct Curve {
    label: String,
    pts: Vec<(f64, f64)>,
}

fn read_curve(spec: &str) -> Result<Curve> {
    let (label, path) = spec.split_once('=').context("a curve is label=path")?;
    let text = std::fs::read_to_string(path).with_context(|| path.to_string())?;
    let mut pts = Vec::new();
    for l in text.lines() {
        let v: Vec<&str> = l
            .split(|c: char| c == ',' || c.is_whitespace())
            .filter(|s| !s.is_empty())
            .collect();
        if v.len() < 3 || v[0].parse::<f64>().is_err() {
            continue;
        }
        pts.push((v[1].parse()?, v[2].parse()?));
    }
    ensure!(pts.len() >= 2, "{path}: fewer than two samples");
    Ok(Curve {
        label: label.to_string(),
        pts,
    })
}

/// Linear interpolation of a curve at strain e (None outside its range).
fn at(c: &Curve, e: f64) -> Option<f64> {
    let k = c.pts.partition_point(|p| p.0 < e);
    if k == 0 {
        return (c.pts[0].0 == e).then_some(c.pts[0].1);
    }
    let (a, b) = (c.pts[k - 1], *c.pts.get(k)?);
    Some(a.1 + (b.1 - a.1) * (e - a.0) / (b.0 - a.0))
}

/// `(strain, stress, reference stress, relative deviation)` at each of `c`'s samples inside
/// the reference's range.
fn against<'a>(
    c: &'a Curve,
    reference: &'a Curve,
) -> impl Iterator<Item = (f64, f64, f64, f64)> + 'a {
    c.pts
        .iter()
        .filter_map(move |&(e, s)| at(reference, e).map(|r| (e, s, r, (s - r) / r)))
}

fn compare(a: CompareArgs) -> Result<()> {
    let curves: Vec<Curve> = a
        .curves
        .iter()
        .map(|s| read_curve(s))
        .collect::<Result<_>>()?;
    ensure!(curves.len() >= 2, "need two curves to compare");
    let (c0, c1) = (&curves[0], &curves[1]);
    let from = c1
        .pts
        .iter()
        .find(|p| p.0 > a.skip && p.1 >= a.skip_stress)
        .map_or(f64::INFINITY, |p| p.0);
    println!(
        "strain,stress_{}_pa,stress_{}_pa,relative",
        c0.label, c1.label
    );
    let mut worst: (f64, f64) = (0.0, 0.0);
    for (e, s0, s1, rel) in against(c0, c1) {
        println!("{e:.6e},{s0:.6e},{s1:.6e},{rel:.5}");
        if e >= from && rel.abs() > worst.0 {
            worst = (rel.abs(), e);
        }
    }
    if let Some(svg) = &a.svg {
        plot(&curves, &a.title, from, svg)?;
    }
    println!("compared_from_strain: {from:.6e}");
    println!("worst_at_strain: {:.6e}", worst.1);
    println!("max_relative_stress_deviation: {:.5}", worst.0);
    Ok(())
}

/// The curves (upper panel) and, from strain `from` on, each one's relative deviation from the
/// second curve with the ±2 % band (lower panel).
fn plot(curves: &[Curve], title: &str, from: f64, svg: &Path) -> Result<()> {
    let err = |e: &dyn std::fmt::Display| anyhow::anyhow!("{e}");
    let x_max = curves
        .iter()
        .flat_map(|c| c.pts.iter().map(|p| p.0 * 100.0))
        .fold(0.0, f64::max);
    let y_max = curves
        .iter()
        .flat_map(|c| c.pts.iter().map(|p| p.1 / 1e3))
        .fold(0.0, f64::max);
    let root = SVGBackend::new(svg, (900, 820)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let root = root
        .titled(title, ("sans-serif", 22))
        .map_err(|e| err(&e))?;
    let (upper, lower) = root.split_vertically(520);
    let mut chart = ChartBuilder::on(&upper)
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(70)
        .build_cartesian_2d(0.0..x_max * 1.02, 0.0..y_max * 1.05)
        .map_err(|e| err(&e))?;
    chart
        .configure_mesh()
        .x_desc("lid strain (%)")
        .y_desc("lid stress (kPa)")
        .draw()
        .map_err(|e| err(&e))?;
    let colours = [BLUE, RED, GREEN, MAGENTA, CYAN, BLACK];
    let style = |k: usize| {
        let col = colours[k % colours.len()];
        if k < 2 {
            col.stroke_width(2)
        } else {
            col.stroke_width(1)
        }
    };
    for (k, c) in curves.iter().enumerate() {
        let col = colours[k % colours.len()];
        chart
            .draw_series(LineSeries::new(
                c.pts.iter().map(|p| (p.0 * 100.0, p.1 / 1e3)),
                style(k),
            ))
            .map_err(|e| err(&e))?
            .label(c.label.clone())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], col));
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(|e| err(&e))?;
    // Relative deviations from the reference over the compared range.
    let reference = &curves[1];
    let deviations: Vec<(usize, Vec<(f64, f64)>)> = curves
        .iter()
        .enumerate()
        .filter(|&(k, _)| k != 1)
        .map(|(k, c)| {
            let pts = against(c, reference)
                .filter(|p| p.0 >= from)
                .map(|(e, _, _, rel)| (e * 100.0, 100.0 * rel))
                .collect();
            (k, pts)
        })
        .collect();
    let d_max = deviations
        .iter()
        .flat_map(|(_, v)| v.iter().map(|p| p.1.abs()))
        .fold(2.5, f64::max);
    let x_from = if from.is_finite() { from * 100.0 } else { 0.0 };
    let mut dev = ChartBuilder::on(&lower)
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(70)
        .build_cartesian_2d(x_from..x_max * 1.02, -d_max * 1.1..d_max * 1.1)
        .map_err(|e| err(&e))?;
    dev.configure_mesh()
        .x_desc("lid strain (%)")
        .y_desc(format!("relative to {} (%)", reference.label))
        .draw()
        .map_err(|e| err(&e))?;
    for band in [-2.0, 2.0] {
        dev.draw_series(LineSeries::new(
            [(x_from, band), (x_max * 1.02, band)],
            BLACK.mix(0.5).stroke_width(1),
        ))
        .map_err(|e| err(&e))?;
    }
    for (k, pts) in deviations {
        dev.draw_series(LineSeries::new(pts, style(k)))
            .map_err(|e| err(&e))?;
    }
    root.present().map_err(|e| err(&e))?;
    Ok(())
}
