//! The rod macro-element against closed forms: free flight under the Fairhurst force
//! (exact energy bookkeeping) and a step load on a Hertzian foundation.
#![allow(clippy::unwrap_used)]

use glam::DVec3;
use spt_vcc::model::preset::Hammer;
use spt_vcc::sim::contact::{mix, ContactLaw};
use spt_vcc::sim::driving::Fairhurst;
use spt_vcc::sim::{Rod, RodDrive, World, WorldParams};

fn params() -> WorldParams {
    WorldParams {
        dt_fraction: 0.2,
        skin: 1e-3,
        damping: 0.0,
        particle_gravity: 0.0,
        rod_gravity: 9.8,
        overlap_cap: 0.5,
    }
}

fn rod_law() -> ContactLaw {
    ContactLaw::new(mix(9e9, 0.2, 77e9, 0.3).unwrap(), 0.3)
}

#[test]
fn rod_in_empty_space_energy_is_exact() {
    let mut w = World::new(
        Vec::new(),
        Vec::new(),
        2650.0,
        9e9,
        0.2,
        rod_law(),
        params(),
    );
    let m = 161.0;
    let force = Fairhurst::new(&Hammer::default().params(), 1.0, 0.002, 8050.0, 10.0, 9.8);
    let mut rod = Rod::new(0.0254, 1.0, m, rod_law());
    rod.drive = RodDrive::Free {
        force: Some(force),
        t0: 0.0,
    };
    w.set_rod(Some(rod));
    w.set_ledger(true);
    // A step that does not divide the pulses: the exact impulse per half-kick matters.
    let dt = 1.7e-6;
    while w.time < 6e-3 {
        w.dt = dt;
        w.step();
    }
    let r = w.rod.as_ref().unwrap();
    let ke = 0.5 * m * r.velocity * r.velocity;
    let (w_h, u_r) = (w.ledger.w_h, w.ledger.u_r);
    assert!(
        ((w_h + u_r) / ke - 1.0).abs() < 1e-6,
        "W_H + U_R = {} vs ½mv² = {ke}",
        w_h + u_r
    );
    let dz = 1.0 - r.tip_z;
    assert!(
        (u_r / (m * 9.8 * dz) - 1.0).abs() < 1e-9,
        "U_R {u_r} vs m g Δz {}",
        m * 9.8 * dz
    );
    // The ledger: input (W_H + U_R) against the kinetic energy gained.
    let residual = w_h + u_r - w.kinetic_energy();
    assert!(residual.abs() < 1e-6 * w_h, "residual {residual} J");
    // The impulse reached the rod exactly: m v = ∫F dt + m g t.
    let impulse = force.impulse(0.0, w.time) + m * 9.8 * w.time;
    assert!((m * -r.velocity / impulse - 1.0).abs() < 1e-9);
}

/// A step load F (driving force held constant plus the rod's weight) applied to a rod
/// resting on a Hertzian foundation F_n = h δ^{3/2} (the tip on an immovable sphere)
/// overshoots to δ_max = (F/(0.4 h))^{2/3}, where its work equals the strain energy.
#[test]
fn step_load_on_hertzian_foundation() {
    let r = 0.01;
    let mut w = World::new(
        vec![DVec3::new(0.0, 0.0, 0.5)],
        vec![r],
        2650.0,
        9e9,
        0.2,
        rod_law(),
        params(),
    );
    w.set_base_masses(vec![1e15]); // immovable
    let m = 161.0;
    // A long hammer and rod: one pulse of 40 ms, much longer than the response.
    let hammer = Hammer {
        length: 100.0,
        ..Hammer::default()
    };
    let force = Fairhurst::new(&hammer.params(), 0.05, 0.002, 8050.0, 500.0, 9.8);
    let mut rod = Rod::new(0.0254, 0.5 + r, m, rod_law());
    rod.drive = RodDrive::Free {
        force: Some(force),
        t0: 0.0,
    };
    w.set_rod(Some(rod));
    w.set_ledger(true);
    let law = rod_law();
    let h = law.h_n(r, f64::INFINITY);
    let load = force.f_max + m * 9.8;
    let expect = (load / (0.4 * h)).powf(2.0 / 3.0);
    let mut peak: f64 = 0.0;
    let mut peak_energy = 0.0;
    let mut peak_strain = 0.0;
    while w.time < 0.01 {
        w.dt = 2e-7;
        w.step();
        let delta = 0.5 + r - w.rod.as_ref().unwrap().tip_z;
        if delta > peak {
            peak = delta;
            peak_energy = w.ledger.w_h + w.ledger.u_r;
            peak_strain = w.strain_energy();
        }
    }
    assert!(
        (peak / expect - 1.0).abs() < 0.01,
        "δ_max {peak} vs {expect}"
    );
    assert!(
        (peak_energy / peak_strain - 1.0).abs() < 0.01,
        "work {peak_energy} vs strain {peak_strain}"
    );
}
