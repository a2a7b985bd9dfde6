//! Contact physics against closed forms: Hertz impacts (two spheres, sphere–plane,
//! sphere–cylinder wall) and Coulomb sliding.
#![allow(clippy::unwrap_used)]

use glam::DVec3;
use spt_vcc::sim::contact::{mix, ContactLaw};
use spt_vcc::sim::{Cylinder, Shape, Wall, World, WorldParams};

const G: f64 = 9e9;
const NU: f64 = 0.2;
const RHO: f64 = 2650.0;

fn params(f: f64) -> WorldParams {
    WorldParams {
        dt_fraction: f,
        skin: 1e-3,
        damping: 0.0,
        particle_gravity: 0.0,
        rod_gravity: 9.8,
        overlap_cap: 0.5,
    }
}

fn sand_law(mu: f64) -> ContactLaw {
    ContactLaw::new(mix(G, NU, G, NU).unwrap(), mu)
}

struct Impact {
    duration: f64,
    restitution: f64,
    peak_overlap: f64,
}

/// Run until the contact opens again; `gap` gives the overlap and `speed` the normal
/// approach speed of the current state.
fn impact(w: &mut World, gap: impl Fn(&World) -> f64, speed: impl Fn(&World) -> f64) -> Impact {
    let v0 = speed(w);
    let (mut t_in, mut t_out, mut peak) = (None, None, 0.0f64);
    let mut prev = gap(w);
    for _ in 0..2_000_000 {
        let t0 = w.time;
        w.step();
        let d = gap(w);
        // Interpolate the crossings of δ = 0 for a duration better than one step.
        if prev <= 0.0 && d > 0.0 && t_in.is_none() {
            t_in = Some(t0 + (w.time - t0) * (-prev) / (d - prev));
        }
        if prev > 0.0 && d <= 0.0 && t_in.is_some() {
            t_out = Some(t0 + (w.time - t0) * prev / (prev - d));
            break;
        }
        peak = peak.max(d);
        prev = d;
    }
    Impact {
        duration: t_out.unwrap() - t_in.unwrap(),
        restitution: -speed(w) / v0,
        peak_overlap: peak,
    }
}

fn hertz_theory(m_star: f64, r_star: f64, e_star: f64, v: f64) -> (f64, f64) {
    let tc = 2.868 * (m_star * m_star / (r_star * e_star * e_star * v)).powf(0.2);
    let dmax = (15.0 * m_star * v * v / (16.0 * e_star * r_star.sqrt())).powf(0.4);
    (tc, dmax)
}

fn check(imp: &Impact, tc: f64, dmax: f64) {
    assert!(
        (imp.duration / tc - 1.0).abs() < 0.02,
        "duration {} vs {}",
        imp.duration,
        tc
    );
    assert!(
        (imp.restitution - 1.0).abs() < 0.002,
        "restitution {}",
        imp.restitution
    );
    assert!(
        (imp.peak_overlap / dmax - 1.0).abs() < 0.02,
        "peak {} vs {}",
        imp.peak_overlap,
        dmax
    );
}

#[test]
fn two_sphere_head_on_hertz() {
    let (r1, r2, v) = (0.008, 0.006, 1.0);
    let pos = vec![
        DVec3::new(-r1 - 1e-5, 0.0, 0.0),
        DVec3::new(r2 + 1e-5, 0.0, 0.0),
    ];
    let mut w = World::new(pos, vec![r1, r2], RHO, G, NU, sand_law(0.28), params(0.02));
    w.velocities[0] = DVec3::new(0.5 * v, 0.0, 0.0);
    w.velocities[1] = DVec3::new(-0.5 * v, 0.0, 0.0);
    let imp = impact(
        &mut w,
        |w| w.radii[0] + w.radii[1] - (w.positions[1] - w.positions[0]).length(),
        |w| w.velocities[0].x - w.velocities[1].x,
    );
    let m = |r: f64| RHO * 4.0 / 3.0 * std::f64::consts::PI * r * r * r;
    let m_star = m(r1) * m(r2) / (m(r1) + m(r2));
    let r_star = r1 * r2 / (r1 + r2);
    let e_star = G / (1.0 - NU); // E/(2(1−ν²)) with E = 2G(1+ν)
    let (tc, dmax) = hertz_theory(m_star, r_star, e_star, v);
    check(&imp, tc, dmax);
}

fn wall_law() -> (ContactLaw, f64) {
    let m = mix(G, NU, 77e9, 0.3).unwrap();
    (ContactLaw::new(m, 0.0), m.shear_modulus / (1.0 - m.poisson))
}

#[test]
fn sphere_on_plane_hertz() {
    let (r, v) = (0.008, 0.5);
    let mut w = World::new(
        vec![DVec3::new(0.0, 0.0, r + 1e-5)],
        vec![r],
        RHO,
        G,
        NU,
        sand_law(0.28),
        params(0.02),
    );
    let (law, e_star) = wall_law();
    w.add_wall(Wall::new(Shape::plane(DVec3::Z), 0.0, law));
    w.velocities[0] = DVec3::new(0.0, 0.0, -v);
    let imp = impact(
        &mut w,
        |w| w.radii[0] - w.positions[0].z,
        |w| -w.velocities[0].z,
    );
    let m = RHO * 4.0 / 3.0 * std::f64::consts::PI * r * r * r;
    let (tc, dmax) = hertz_theory(m, r, e_star, v);
    check(&imp, tc, dmax);
}

#[test]
fn sphere_on_cylinder_wall_hertz() {
    let (r, v, big_r) = (0.008, 0.5, 0.2);
    let x0 = big_r - r - 1e-5;
    let mut w = World::new(
        vec![DVec3::new(x0 * 0.6, x0 * 0.8, 0.1)],
        vec![r],
        RHO,
        G,
        NU,
        sand_law(0.28),
        params(0.02),
    );
    let (law, e_star) = wall_law();
    w.add_wall(Wall::new(Shape::Cylinder(Cylinder), big_r, law));
    w.velocities[0] = DVec3::new(0.6 * v, 0.8 * v, 0.0);
    let rho = |w: &World| (w.positions[0].x.powi(2) + w.positions[0].y.powi(2)).sqrt();
    let imp = impact(
        &mut w,
        |w| w.radii[0] - (big_r - rho(w)),
        |w| w.velocities[0].dot(DVec3::new(0.6, 0.8, 0.0)),
    );
    let m = RHO * 4.0 / 3.0 * std::f64::consts::PI * r * r * r;
    // model.md §2: R2 = ∞ for walls, so the wall's curvature is not in the contact law.
    let (tc, dmax) = hertz_theory(m, r, e_star, v);
    check(&imp, tc, dmax);
}

/// A sphere of radius r resting on a plane of friction μ under gravity g (damping α).
fn sphere_on_frictional_plane(r: f64, mu: f64, g: f64, damping: f64) -> World {
    let m_law = mix(G, NU, 77e9, 0.3).unwrap();
    let mut p = params(0.1);
    p.particle_gravity = g;
    p.damping = damping;
    let mut w = World::new(
        vec![DVec3::new(0.0, 0.0, r)],
        vec![r],
        RHO,
        G,
        NU,
        sand_law(0.28),
        p,
    );
    w.add_wall(Wall::new(
        Shape::plane(DVec3::Z),
        0.0,
        ContactLaw::new(m_law, mu),
    ));
    w
}

/// A sphere pressed on a frictional plane by gravity slides with deceleration μg.
#[test]
fn sliding_sphere_decelerates_at_mu_g() {
    let (r, mu, g) = (0.008, 0.3, 9.81);
    let mut w = sphere_on_frictional_plane(r, mu, g, 0.0);
    // Settle onto the plane first (no sliding yet), with damping.
    w.params.damping = 0.7;
    for _ in 0..20_000 {
        w.step();
    }
    w.params.damping = 0.0;
    let v0 = 0.5;
    w.velocities[0].x = v0;
    let t0 = w.time;
    // Measure after the shear spring has loaded (a few contact periods).
    let mut samples = Vec::new();
    while w.velocities[0].x > 0.1 {
        w.step();
        samples.push((w.time - t0, w.velocities[0].x));
    }
    let (ta, va) = samples[samples.len() / 4];
    let (tb, vb) = samples[3 * samples.len() / 4];
    let decel = (va - vb) / (tb - ta);
    assert!(
        (decel / (mu * g) - 1.0).abs() < 0.01,
        "deceleration {decel} vs {}",
        mu * g
    );
}

/// Below the friction limit the sphere sticks: a tangential force under μF_n
/// produces only elastic creep, no sliding.
#[test]
fn sticks_below_friction_limit() {
    let (r, mu, g) = (0.008, 0.3, 9.81);
    let mut w = sphere_on_frictional_plane(r, mu, g, 0.7);
    for _ in 0..20_000 {
        w.step();
    }
    // Tilt gravity to 0.8 μ: tan θ = 0.8 μ.
    let x0 = w.positions[0].x;
    let mass = w.base_masses[0];
    for _ in 0..50_000 {
        // Tangential pull of 0.8 μ m g applied as a velocity kick each step.
        w.velocities[0].x += 0.8 * mu * g * w.dt;
        w.step();
    }
    let creep = (w.positions[0].x - x0).abs();
    assert!(creep < 1e-5, "moved {creep} m (mass {mass})");
}
