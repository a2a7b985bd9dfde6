//! Unit tests of the world: bits across thread counts and against the deferred kick, the
//! near list, the spatial sort and the unbalanced ratio on request; the servo's time scale.

use super::*;
use crate::sim::contact;
use crate::sim::peer::{peer_world, Container};

/// The bit patterns of vectors, for exact comparisons.
fn bits(v: &[DVec3]) -> Vec<u64> {
    v.iter()
        .flat_map(|x| x.to_array().map(f64::to_bits))
        .collect()
}

/// Uniform numbers in [0, 1) from a seeded linear congruential generator.
fn lcg(mut seed: u64) -> impl FnMut() -> f64 {
    move || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (seed >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// A jittered cubic lattice, stored in a scrambled order, with random velocities.
fn scrambled_bed() -> World {
    let n = 7;
    let mut pos = Vec::new();
    let mut rad = Vec::new();
    let mut rnd = lcg(99);
    for k in 0..n * n * n {
        let q = (k * 101) % (n * n * n);
        let c = DVec3::new((q % n) as f64, (q / n % n) as f64, (q / n / n) as f64);
        pos.push(c * 0.0164 + 0.01 + (DVec3::new(rnd(), rnd(), rnd()) - 0.5) * 4e-4);
        rad.push(0.0075 + 0.0016 * rnd());
    }
    let mut w = peer_world(pos, rad, Container::Box(n as f64 * 0.0164 + 0.02));
    for v in w.velocities.iter_mut() {
        *v = DVec3::new(rnd() - 0.5, rnd() - 0.5, rnd() - 0.5) * 0.2;
    }
    w
}

/// `f` on a pool of `threads` workers.
fn on_threads<T: Send>(threads: usize, f: impl FnOnce() -> T + Send) -> T {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(f)
}

fn run(threads: usize, sort_at: Option<u64>) -> World {
    on_threads(threads, || {
        let mut w = scrambled_bed();
        w.set_ledger(true);
        for s in 0..600 {
            if Some(s) == sort_at {
                w.set_spatial_sort(true);
            }
            if s % 100 == 50 {
                w.rebuild();
            }
            w.dt = 1e-6;
            w.step();
        }
        w
    })
}

/// One grain between a fixed floor and a servo-controlled lid, settled at 50 N: the time
/// the lid takes to carry 95 N after its target is raised to 100 N, at Δt fraction `f`.
fn lid_rise_time(f: f64, response_time: Option<f64>) -> f64 {
    let law = ContactLaw::new(contact::mix(9e9, 0.2, 9e9, 0.2).unwrap(), 0.28);
    let params = WorldParams {
        dt_fraction: f,
        skin: 1e-3,
        damping: 0.7,
        particle_gravity: 0.0,
        rod_gravity: 0.0,
        overlap_cap: 0.5,
    };
    let r = 0.01;
    let mut w = World::new(
        vec![DVec3::new(0.0, 0.0, r)],
        vec![r],
        2650.0,
        9e9,
        0.2,
        law,
        params,
    );
    let plane = Shape::plane;
    w.add_wall(Wall::new(plane(DVec3::Z), 0.0, law));
    let mut lid = Wall::new(plane(-DVec3::Z), -(2.0 * r + 2e-5), law);
    lid.area = 1e-4;
    lid.servo = Some(Servo {
        target: 0.5e6, // 50 N on the lid
        relaxation: 0.2,
        max_speed: 5.0,
        response_time: Some(2e-3),
    });
    w.add_wall(lid);
    w.rebuild();
    while w.time < 0.04 {
        w.step();
    }
    assert!(
        (w.walls[1].force / 50.0 - 1.0).abs() < 1e-3,
        "{}",
        w.walls[1].force
    );
    let servo = w.walls[1].servo.as_mut().unwrap();
    servo.target = 1e6;
    servo.response_time = response_time;
    let t0 = w.time;
    while w.time < t0 + 0.1 {
        w.step();
        if w.walls[1].force >= 95.0 {
            return w.time - t0;
        }
    }
    panic!("the lid never reached 95 N at f = {f}");
}

#[test]
fn a_deferred_kick_changes_no_bit() {
    // Eager steps against deferred ones settled at odd moments, with the ledger,
    // damping, gravity and walls on, and between steps a rebuild, the spatial sort, a
    // density change, a damping edit while a kick waits and measured steps.
    let run = |deferred: bool| {
        let mut w = scrambled_bed();
        w.params.damping = 0.3;
        w.set_ledger(true);
        w.set_unbalanced_on_request(true);
        let (mut waited, mut unbalanced) = (0, Vec::new());
        for s in 0..600u64 {
            match s {
                150 => w.set_spatial_sort(true),
                300 => w.set_density_scale(2.0),
                400 => w.params.damping = 0.1,
                _ if s % 100 == 50 => w.rebuild(),
                _ if s % 7 == 3 => w.settle(),
                _ => {}
            }
            if s % 37 == 0 {
                w.measure_unbalanced_next_step();
            }
            w.dt = 1e-6;
            if deferred {
                w.step_deferred();
            } else {
                w.step();
            }
            waited += usize::from(!w.is_settled());
            if s % 37 == 0 {
                unbalanced.push(w.unbalanced.to_bits());
            }
        }
        w.settle();
        let energies = [w.kinetic_energy(), w.damping_energy(), w.slip_energy()];
        let state = [bits(&w.positions), bits(&w.velocities), bits(&w.forces)];
        (waited, state, energies.map(f64::to_bits), unbalanced)
    };
    let eager = run(false);
    let deferred = on_threads(2, || run(true));
    assert_eq!(eager.0, 0);
    // Every step but the measured ones, those before a settle and the last of each
    // stretch before an edit leaves its kick waiting.
    assert!(deferred.0 > 450, "{} of 600 steps deferred", deferred.0);
    assert_eq!(
        (&deferred.1, deferred.2, &deferred.3),
        (&eager.1, eager.2, &eager.3)
    );
}

#[test]
fn servo_with_a_response_time_acts_in_sim_time_not_in_steps() {
    // τ = 2 ms is several contact periods (≈ 0.3 ms): the lid closes exponentially
    // whatever Δt (measured 9.2 ms at both f: the lid sees one of two contacts in series,
    // so the chain relaxes with ≈ 2τ, and 95 % takes ≈ 3 of those).
    let (a, b) = (
        lid_rise_time(0.2, Some(2e-3)),
        lid_rise_time(0.05, Some(2e-3)),
    );
    assert!(
        (a / b - 1.0).abs() < 0.05,
        "rise time {a:.3e} s at f = 0.2 vs {b:.3e} s at f = 0.05"
    );
    assert!(a > 2e-3 && a < 2e-2, "rise time {a:.3e} s against τ = 2 ms");
    // The per-step rule (preparation) closes in a few steps, so in sim time it is much
    // faster at 4× smaller steps (measured 0.165 vs 0.011 ms): the Δt dependence the
    // blows' walls had before they got a response time.
    let (c, d) = (lid_rise_time(0.2, None), lid_rise_time(0.05, None));
    assert!(c / d > 2.0, "per-step servo: {c:.3e} s vs {d:.3e} s");
}

#[test]
fn strain_summed_by_the_kernel_is_the_pass_over_the_pairs() {
    let mut w = scrambled_bed();
    for _ in 0..50 {
        w.step();
    }
    w.measure_strain_next_step();
    w.step();
    let measured = w.strain_energy();
    assert!(w.pair_strain.is_some_and(|(s, _)| s == w.step_count));
    w.pair_strain = None;
    let direct = w.strain_energy();
    assert!(direct > 0.0 && w.pair_contacts > 100);
    assert_eq!(measured.to_bits(), direct.to_bits(), "{measured} {direct}");
    // The request is for one step only.
    w.step();
    assert!(w.pair_strain.is_none());
}

/// The converging cluster of [`run_near`], with the ledger on and sorted.
/// Sand grains (G 9 GPa, ν 0.2, μ 0.28) without walls or gravity, local damping α.
fn free_world(pos: Vec<DVec3>, rad: Vec<f64>, damping: f64) -> World {
    let law = ContactLaw::new(contact::mix(9e9, 0.2, 9e9, 0.2).unwrap(), 0.28);
    let params = WorldParams {
        dt_fraction: 0.2,
        skin: 1.66e-3,
        damping,
        particle_gravity: 0.0,
        rod_gravity: 0.0,
        overlap_cap: 0.5,
    };
    World::new(pos, rad, 2650.0, 9e9, 0.2, law, params)
}

fn cluster_world() -> World {
    let n = 6;
    let mut rnd = lcg(7);
    let (mut pos, mut rad, mut vel) = (Vec::new(), Vec::new(), Vec::new());
    let centre = DVec3::splat(2.5 * 0.0164);
    for k in 0..n * n * n {
        let c = DVec3::new((k % n) as f64, (k / n % n) as f64, (k / n / n) as f64);
        pos.push(c * 0.0164 + (DVec3::new(rnd(), rnd(), rnd()) - 0.5) * 2e-4);
        rad.push(0.008 + (rnd() - 0.5) * 2e-4);
        let p = *pos.last().unwrap();
        vel.push((centre - p) * 12.0 + (DVec3::new(rnd(), rnd(), rnd()) - 0.5) * 0.05);
    }
    let mut w = free_world(pos, rad, 0.05);
    w.velocities = vel;
    w.set_ledger(true);
    w.set_spatial_sort(true);
    w
}

/// A free cluster (no walls, no gravity) of 6³ spheres of 7.9–8.1 mm on a 16.4 mm
/// lattice jittered by ± 0.1 mm (gaps from 0 to ≈ 0.8 mm), converging on its centre
/// (neighbours close at ≈ 0.2 m/s), so that contacts keep forming from outside the near
/// list; stepped with the near list at `fraction` of the skin (above `NEAR_MAX`: off).
/// A fast spell (steps 2000–2100) turns the list off and on again; a radius grows at
/// step 2500.
/// Returns the world and the most contacts seen on a step with the list on.
fn run_near(threads: usize, fraction: f64) -> (World, usize) {
    on_threads(threads, || {
        let mut w = cluster_world();
        w.set_near_skin(fraction);
        let mut touching_while_listed = 0;
        for s in 0..3000 {
            if s == 2000 || s == 2100 {
                let f = if s == 2000 { 10.0 } else { 0.1 };
                w.velocities.iter_mut().for_each(|v| *v *= f);
            }
            if s == 2500 {
                // A radius change between steps, as the expansion makes.
                w.radii_and_ids_mut().0[7] *= 1.002;
            }
            w.dt = 1e-6;
            w.step();
            if w.scratch.near.active {
                touching_while_listed = touching_while_listed.max(w.pair_contacts);
            }
        }
        (w, touching_while_listed)
    })
}

#[test]
fn force_sums_run_in_pair_order_across_chunks() {
    // 2,744 particles of a lattice a little tighter than touching, numbered in a
    // scrambled order, so that most pairs join particles of different chunks.
    let n = 14;
    let total = n * n * n;
    let mut rnd = lcg(5);
    let (mut pos, mut rad) = (Vec::new(), Vec::new());
    for k in 0..total {
        let q = (k * 1031) % total;
        let c = DVec3::new((q % n) as f64, (q / n % n) as f64, (q / n / n) as f64);
        pos.push(c * 0.0164 + (DVec3::new(rnd(), rnd(), rnd()) - 0.5) * 2e-4);
        rad.push(0.0083 + (rnd() - 0.5) * 2e-4);
    }
    let world = || free_world(pos.clone(), rad.clone(), 0.0);
    let stepped = |threads: usize| {
        on_threads(threads, || {
            let mut w = world();
            w.step();
            w
        })
    };
    let (one, two) = (stepped(1), stepped(2));
    assert!(
        one.pairs.ext.len() > one.pairs.pairs.len() / 2,
        "pairs across chunks"
    );
    // At rest, the first step's forces are the contacts' at the start. Each pair's
    // force from the kernel alone, then summed per particle in pair order (a pair (h, p)
    // before (p, j)), as a serial gather would: the step must give these bits.
    let w = world();
    let pairs = w.pairs.sorted();
    let rs: Vec<f64> = pairs
        .iter()
        .map(|&(i, j)| (2.0 * contact::r_bar(rad[i as usize], rad[j as usize])).sqrt())
        .collect();
    let m = pairs.len();
    let (mut sh, mut f, mut sl) = (vec![DVec3::ZERO; m], vec![DVec3::ZERO; m], vec![0.0; m]);
    let b = contact::Bodies {
        pos: &pos,
        vel: &w.velocities,
        rad: &rad,
        omega: &[],
    };
    let slots = contact::PairSlots::new(&pairs, &rs, &mut sh, &mut f, &mut sl);
    let st = contact::pair_chunk(&w.law, w.dt, b, slots, false);
    assert!(st.contacts > 2 * total, "{} contacts", st.contacts);
    let mut want = vec![DVec3::ZERO; total];
    for (k, &(i, j)) in pairs.iter().enumerate() {
        want[j as usize] -= f[k];
        want[i as usize] += f[k];
    }
    assert_eq!(bits(&one.forces), bits(&want));
    assert_eq!(bits(&two.forces), bits(&want));
}

#[test]
fn the_rotation_experiment_spins_and_is_thread_independent() {
    let run = |threads: usize| {
        on_threads(threads, || {
            let mut w = scrambled_bed();
            w.set_rotation_experiment(true);
            for _ in 0..200 {
                w.step();
            }
            w
        })
    };
    let (one, two) = (run(1), run(2));
    let spin = one.spin.as_ref().unwrap();
    assert_eq!(bits(&one.positions), bits(&two.positions));
    assert_eq!(bits(&spin.omega), bits(&two.spin.as_ref().unwrap().omega));
    // The torque terms were built and used: the spheres turn.
    assert!(spin.omega.iter().filter(|o| o.length() > 1e-3).count() > 100);
}

#[test]
fn the_near_list_changes_no_bit() {
    let (full, _) = run_near(1, 1.0);
    let (near, touching) = run_near(1, NEAR_SKIN);
    let (near2, _) = run_near(2, NEAR_SKIN);
    assert_eq!(full.near_refreshes, 0);
    // Refreshed as particles moved, after the fast spell (off during it) and the growth.
    assert!(near.near_refreshes >= 4, "{}", near.near_refreshes);
    assert!(touching >= 100, "{touching}");
    for w in [&near, &near2] {
        assert_eq!(w.ids(), full.ids());
        assert_eq!(w.positions, full.positions);
        assert_eq!(w.velocities, full.velocities);
        assert_eq!(w.forces, full.forces);
        assert_eq!(w.shear, full.shear);
        assert_eq!(w.strain_energy().to_bits(), full.strain_energy().to_bits());
        assert_eq!(w.slip_energy().to_bits(), full.slip_energy().to_bits());
        assert_eq!(w.unbalanced.to_bits(), full.unbalanced.to_bits());
        assert_eq!(w.k_max.to_bits(), full.k_max.to_bits());
    }
}

/// The unbalanced-force ratio on request: the same trajectory to the bit, and on the
/// steps that ask for it the ratio of measuring every step; the others keep the last.
#[test]
fn the_unbalanced_ratio_on_request_changes_no_bit() {
    let (mut every, mut asked) = (cluster_world(), cluster_world());
    asked.set_unbalanced_on_request(true);
    let (mut values, mut most) = (Vec::new(), 0);
    for s in 0..3000 {
        let ask = s % 7 == 0;
        if ask {
            asked.measure_unbalanced_next_step();
        }
        let last = asked.unbalanced;
        (every.dt, asked.dt) = (1e-6, 1e-6);
        every.step();
        asked.step();
        assert_eq!(asked.positions, every.positions);
        assert_eq!(asked.velocities, every.velocities);
        assert_eq!(asked.shear, every.shear);
        assert_eq!(asked.slip_energy().to_bits(), every.slip_energy().to_bits());
        let expect = if ask { every.unbalanced } else { last };
        assert_eq!(asked.unbalanced.to_bits(), expect.to_bits(), "step {s}");
        values.push(every.unbalanced);
        most = most.max(every.pair_contacts);
    }
    assert!(most >= 30, "{most}");
    // The ratio moves from step to step, so a skipped step would show.
    assert!(values.windows(2).filter(|v| v[0] != v[1]).count() > 1000);
}

#[test]
fn spatial_sort_keeps_the_physics_and_is_thread_independent() {
    let plain = run(1, None);
    let sorted = run(1, Some(200));
    let sorted2 = run(2, Some(200));
    // Bit for bit across thread counts.
    assert_eq!(sorted.positions, sorted2.positions);
    assert_eq!(sorted.velocities, sorted2.velocities);
    assert_eq!(sorted.ids(), sorted2.ids());
    // It did renumber, and each particle follows the same path as without sorting
    // (only the order of force sums differs).
    assert!(sorted.ids().iter().enumerate().any(|(s, &i)| s as u32 != i));
    assert!(plain.pair_contacts > 20, "{}", plain.pair_contacts);
    assert_eq!(sorted.pair_contacts, plain.pair_contacts);
    for (s, &i) in sorted.ids().iter().enumerate() {
        let i = i as usize;
        assert_eq!(sorted.radii[s], plain.radii[i]);
        let dx = (sorted.positions[s] - plain.positions[i]).length();
        let dv = (sorted.velocities[s] - plain.velocities[i]).length();
        assert!(dx < 1e-12 && dv < 1e-8, "particle {i}: dx {dx:e} dv {dv:e}");
    }
    let (es, ep) = (sorted.strain_energy(), plain.strain_energy());
    assert!((es / ep - 1.0).abs() < 1e-9, "{es} vs {ep}");
    let (ss, sp) = (sorted.slip_energy(), plain.slip_energy());
    assert!(
        (ss - sp).abs() <= 1e-9 * sp.abs().max(1e-12),
        "{ss} vs {sp}"
    );
}

#[test]
fn an_inertia_floor_makes_light_grains_heavy_but_not_their_weight() {
    // Two free grains far apart, radii 5 and 9 mm, falling from rest under gravity.
    let mut w = free_world(
        vec![DVec3::ZERO, DVec3::new(0.1, 0.0, 0.0)],
        vec![0.005, 0.009],
        0.0,
    );
    w.params.particle_gravity = 9.81;
    w.velocities = vec![DVec3::new(0.0, 0.0, -0.3), DVec3::new(0.2, 0.0, 0.0)];
    let dt0 = w.critical_dt();
    let inv0 = w.scratch.inv_masses.clone();
    let m = w.base_masses.clone();
    // The floor at 7 mm: the 5 mm grain takes a 7 mm grain's mass, the 9 mm one keeps its
    // own. Its kinetic energy grows by ½·v²·(m_7 − m_5), which the call returns.
    let change = w.set_inertia_floor(0.007);
    let m7 = 2650.0 * 4.0 / 3.0 * std::f64::consts::PI * 0.007f64.powi(3);
    assert!((1.0 / w.scratch.inv_masses[0] / m7 - 1.0).abs() < 1e-12);
    assert_eq!(w.scratch.inv_masses[1], inv0[1]);
    assert!(
        (change / (0.5 * 0.09 * (m7 - m[0])) - 1.0).abs() < 1e-12,
        "{change}"
    );
    // No contact: the Rayleigh step, which grows with the radius, is the 7 mm grain's.
    assert!((w.critical_dt() / dt0 - 1.4).abs() < 1e-12);
    // Weighed by its own mass, the heavier grain falls at g·m_5/m_7.
    // From the second step on: the first half-kick has no force computed yet.
    w.step();
    w.settle();
    let (v0, t0) = (w.velocities[0].z, w.time);
    for _ in 0..100 {
        w.step();
    }
    w.settle();
    let a = (w.velocities[0].z - v0) / (w.time - t0);
    assert!((a / (-9.81 * m[0] / m7) - 1.0).abs() < 1e-9, "a = {a}");
    // Lifted, every grain has its own mass and the step its own bits again.
    w.set_inertia_floor(0.0);
    assert_eq!(w.scratch.inv_masses, inv0);
    assert_eq!(w.critical_dt().to_bits(), dt0.to_bits());
}
