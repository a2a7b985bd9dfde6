//! `spt-vcc bench`: particle-steps per second of a settled packing.

use super::args::ThreadArgs;
use clap::Args;
use spt_vcc::protocol::events::EventSink;
use spt_vcc::run::runner::{self, RunOptions};
use spt_vcc::sinks::output::StderrProgress;
use std::path::PathBuf;

/// `bench`'s arguments.
#[derive(Args)]
pub struct BenchArgs {
    /// Prepare a specimen of about N particles (cached in results/checkpoints).
    #[arg(long, conflicts_with = "packing")]
    particles: Option<usize>,
    /// Read a settled packing from an `x y z r` text file (peer-bench scene).
    #[arg(long)]
    packing: Option<PathBuf>,
    /// Square box side for the packing (default: cylinder of --diameter).
    #[arg(long = "box")]
    box_side: Option<f64>,
    /// Cylinder diameter for the packing, m.
    #[arg(long, default_value_t = 0.76)]
    diameter: f64,
    /// Timed steps.
    #[arg(long, default_value_t = 2000)]
    steps: u64,
    /// Untimed relaxation steps before timing.
    #[arg(long, default_value_t = 1000)]
    relax: u64,
    #[command(flatten)]
    threads: ThreadArgs,
    #[command(flatten)]
    layout: spt_vcc::run::bench::Layout,
}

pub fn bench(a: BenchArgs) -> anyhow::Result<()> {
    let BenchArgs {
        particles,
        packing,
        box_side,
        diameter,
        steps,
        relax,
        threads,
        layout,
    } = a;
    use spt_vcc::run::bench;
    use spt_vcc::sim::peer::{peer_world, Container};
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads.threads)
        .build()?;
    let threads = pool.current_num_threads();
    let (mut world, dt, what) = if let Some(file) = packing {
        let (mut pos, mut rad) = bench::read_xyzr(&file)?;
        let c = box_side.map_or(Container::Cylinder(diameter), Container::Box);
        let c = bench::lay_out(&mut pos, &mut rad, c, &layout)?;
        let w = pool.install(|| {
            let mut w = peer_world(pos, rad, c);
            w.set_spatial_sort(!layout.no_sort);
            w.set_rotation_experiment(layout.rotation);
            if let Some(f) = layout.near_skin {
                w.set_near_skin(f);
            }
            w
        });
        (
            w,
            Some(1e-6),
            format!("packing {} ({c:?}, dt 1e-6 s)", file.display()),
        )
    } else {
        let n = particles.unwrap_or(5000);
        let p = bench::preset_for_particles(n);
        eprintln!("preparing (or loading) a specimen of ≈{n} particles");
        let opts = RunOptions {
            threads,
            checkpoint_dir: Some(PathBuf::from(spt_vcc::run::checkpoint::DEFAULT_DIR)),
            ..Default::default()
        };
        let mut sinks: Vec<Box<dyn EventSink>> = vec![Box::new(StderrProgress::new(false))];
        runner::run(&p, &opts, &mut sinks, None)?;
        let w = pool.install(|| -> anyhow::Result<_> {
            let (mut w, ch, _) = spt_vcc::model::scene::specimen_world(&p)?;
            use spt_vcc::run::checkpoint::{Key, Kind};
            Key::new(
                Kind::Specimen,
                &p,
                std::path::Path::new(spt_vcc::run::checkpoint::DEFAULT_DIR),
            )
            .restore_existing(&mut w)?;
            w.set_density_scale(1.0);
            w.params.damping = p.damping.blow;
            w.law.friction = p.sand.friction;
            ch.set_servo(&mut w, Some(p.specimen.confinement));
            Ok(w)
        })?;
        let what = format!(
            "prepared specimen, servo walls at 100 kPa, dt {:.2e} s",
            w.dt
        );
        (w, None, what)
    };
    world.set_unbalanced_on_request(!layout.unbalanced);
    let t = pool.install(|| bench::time_steps(&mut world, dt, relax, steps));
    let rate = t.particle_steps_per_second();
    println!("scene: {what}");
    println!("particles: {}", t.particles);
    println!("threads: {threads}");
    println!(
        "steps: {} ({} neighbour rebuilds, {} near-list refreshes)",
        t.steps, t.rebuilds, t.near_refreshes
    );
    println!(
        "pair contacts / listed pairs: {} / {} (last step)",
        world.pair_contacts,
        world.listed_pairs()
    );
    println!("seconds: {:.3}", t.seconds);
    println!("ns_per_particle_step: {:.2}", 1e9 / rate);
    if let Some(b) = bench::peak_rss_bytes() {
        println!("peak_rss_mib: {:.0}", b as f64 / (1 << 20) as f64);
    }
    println!("particle_steps_per_second: {rate:.0}");
    Ok(())
}
