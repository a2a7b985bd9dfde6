//! Micro-benchmarks of the contact kernel and the whole step (divan). Figures only, no
//! assertions: `cargo bench --bench step`. Whole-scene figures come from `spt-vcc bench`.

use glam::DVec3;
use spt_vcc::sim::contact::{self, mix, Bodies, ContactLaw, PairSlots};
use spt_vcc::sim::peer::{peer_world, Container};
use spt_vcc::sim::World;

fn main() {
    divan::main();
}

fn sand() -> ContactLaw {
    ContactLaw::new(mix(9e9, 0.2, 9e9, 0.2).expect("valid"), 0.28)
}

/// A jittered simple-cubic lattice of n³ spheres (radius 7.5–9.1 mm) at 16.4 mm spacing:
/// most neighbours overlap slightly, like a dense settled bed.
fn lattice(n: usize) -> (Vec<DVec3>, Vec<f64>) {
    let mut pos = Vec::new();
    let mut rad = Vec::new();
    let mut seed = 12345u64;
    let mut rnd = move || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (seed >> 11) as f64 / (1u64 << 53) as f64
    };
    let a = 0.0164;
    for z in 0..n {
        for y in 0..n {
            for x in 0..n {
                let j = DVec3::new(rnd(), rnd(), rnd()) - 0.5;
                pos.push(DVec3::new(x as f64, y as f64, z as f64) * a + 0.01 + j * 2e-4);
                rad.push(0.0075 + 0.0016 * rnd());
            }
        }
    }
    (pos, rad)
}

/// The pair kernel alone on a chunk of 1024 lattice pairs (neighbours along x, y, z):
/// as stepped, with the energy ledger on, and with the rotation-cost terms.
#[divan::bench(args = ["plain", "ledger", "rotation"])]
fn pair_kernel(bencher: divan::Bencher, variant: &str) {
    let ledger = variant == "ledger";
    let (pos, rad) = lattice(12);
    let n = 12;
    let mut pairs = Vec::new();
    for i in 0..pos.len() {
        for step in [1, n, n * n] {
            if i + step < pos.len() {
                pairs.push((i as u32, (i + step) as u32));
            }
        }
    }
    pairs.truncate(1024);
    let vel: Vec<DVec3> = (0..pos.len())
        .map(|i| DVec3::new(1e-3, -2e-3, 0.5e-3) * ((i % 7) as f64 - 3.0))
        .collect();
    let rs: Vec<f64> = pairs
        .iter()
        .map(|&(i, j)| (2.0 * contact::r_bar(rad[i as usize], rad[j as usize])).sqrt())
        .collect();
    let law = sand();
    let m = pairs.len();
    let mut shear = vec![DVec3::ZERO; m];
    let mut force = vec![DVec3::ZERO; m];
    let mut slip = vec![0.0; m];
    let rot = variant == "rotation";
    let omega = vec![DVec3::new(0.3, -0.2, 0.1); if rot { pos.len() } else { 0 }];
    let mut torque = vec![DVec3::ZERO; if rot { m } else { 0 }];
    bencher
        .counter(divan::counter::ItemsCount::new(m))
        .bench_local(|| {
            let b = Bodies {
                pos: &pos,
                vel: &vel,
                rad: &rad,
                omega: &omega,
            };
            let s = PairSlots {
                torque: &mut torque,
                ..PairSlots::new(&pairs, &rs, &mut shear, &mut force, &mut slip)
            };
            divan::black_box(contact::pair_chunk(&law, 1e-6, b, s, ledger))
        });
}

/// The scalar contact law (walls and rod use it) for comparison.
#[divan::bench]
fn scalar_evaluate(bencher: divan::Bencher) {
    let law = sand();
    let h = law.h_n(0.008, 0.008);
    let mut shear = DVec3::new(1.0, 0.5, 0.0);
    bencher.bench_local(|| {
        let n = divan::black_box(DVec3::Z);
        contact::evaluate(
            &law,
            h,
            2e-6,
            n,
            DVec3::new(1e-3, 0.0, 0.0),
            &mut shear,
            1e-6,
        )
    });
}

fn world(n: usize) -> World {
    let (pos, rad) = lattice(n);
    let l = n as f64 * 0.0164 + 0.02;
    let mut w = peer_world(pos, rad, Container::Box(l));
    w.set_spatial_sort(true);
    for _ in 0..50 {
        w.dt = 1e-6;
        w.step();
    }
    w
}

/// One whole step (pairs, walls, gather, kicks) at 20³ = 8,000 particles, 1 thread.
#[divan::bench(sample_count = 20)]
fn step_8000(bencher: divan::Bencher) {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .expect("pool");
    let mut w = pool.install(|| world(20));
    bencher
        .counter(divan::counter::ItemsCount::new(w.len()))
        .bench_local(|| {
            pool.install(|| {
                w.dt = 1e-6;
                w.step()
            })
        });
}

/// The neighbour-list build on the lattice (27,000 spheres, peer grading) and on a wide
/// grading (radii 4.75–12 mm, the paper's NE34 ×79 range, 13,824 spheres in a looser
/// lattice), where a 3×3×3 block of cells holds many candidates per particle.
#[divan::bench(args = ["peer", "wide"], sample_count = 20)]
fn neighbour_build(bencher: divan::Bencher, grading: &str) {
    let (pos, rad) = match grading {
        "peer" => lattice(30),
        _ => {
            let (p, r) = lattice(24);
            // Spread to 25 mm spacing; radii 4.75–12 mm, the same jitter stream reused.
            let pos: Vec<DVec3> = p.iter().map(|x| *x * (0.025 / 0.0164)).collect();
            let rad: Vec<f64> = r
                .iter()
                .map(|r| 0.00475 + (r - 0.0075) / 0.0016 * 0.00725)
                .collect();
            (pos, rad)
        }
    };
    bencher.bench(|| {
        spt_vcc::sim::neighbors::build(&pos, &rad, 0.0019)
            .pairs
            .len()
    });
}

/// A whole `World::rebuild` (Morton renumbering, pair search, shear carry, wall
/// candidates, pair cache) at 40³ = 64,000 particles on the default pool: the cost a blow
/// pays every ≈ 80 steps.
#[divan::bench(sample_count = 20)]
fn world_rebuild(bencher: divan::Bencher) {
    let mut w = world(40);
    bencher
        .counter(divan::counter::ItemsCount::new(w.len()))
        .bench_local(|| w.rebuild());
}
