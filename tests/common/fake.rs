//! A hand-made event stream standing in for the engine (shared by tests/record.rs and
//! examples/record_sigint.rs through `#[path]`).

#![allow(dead_code)]

use spt_vcc::protocol::events::{
    BlowEnd, BlowResult, BlowSample, Geometry, Ledger, Phase, SimEvent, Snapshot,
};
use spt_vcc::protocol::summary::Summary;
use std::sync::Arc;

/// Chamber of the default preset: D = 0.76 m, H = 0.5 m; rod radius 25.4 mm.
pub const RADIUS: f64 = 0.38;
pub const HEIGHT: f64 = 0.5;
pub const ROD_RADIUS: f64 = 0.0254;

/// Particles on a deterministic scatter inside the chamber.
pub struct Particles {
    pub base: Vec<[f32; 3]>,
    pub ids: Arc<Vec<u32>>,
    pub radii: Arc<Vec<f32>>,
}

impl Particles {
    pub fn new(n: usize) -> Self {
        // Golden-ratio sequences: spread without an RNG.
        let g = 0.618_034_f64;
        let base = (0..n)
            .map(|i| {
                let u = (i as f64 * g).fract();
                let v = (i as f64 * g * g + 0.3).fract();
                let w = (i as f64 * 0.754_877 + 0.1).fract();
                let r = (RADIUS - 0.015) * u.sqrt();
                let a = v * std::f64::consts::TAU;
                [
                    (r * a.cos()) as f32,
                    (r * a.sin()) as f32,
                    (0.01 + w * (HEIGHT - 0.02)) as f32,
                ]
            })
            .collect();
        let radii = (0..n)
            .map(|i| 0.006 + 0.006 * ((i as f64 * 0.37).fract() as f32))
            .collect();
        Particles {
            base,
            ids: Arc::new((0..n as u32).collect()),
            radii: Arc::new(radii),
        }
    }

    /// A frame at `sim_time`, particles swaying a little, the rod tip at `tip`.
    pub fn frame(&self, step: u64, sim_time: f64, blow: Option<u32>, tip: Option<f64>) -> Snapshot {
        let s = (sim_time * 40.0).sin() as f32 * 0.004;
        let positions: Vec<[f32; 3]> = self
            .base
            .iter()
            .enumerate()
            .map(|(i, p)| {
                let k = (i % 7) as f32 / 7.0;
                [p[0] + s * k, p[1] - s * (1.0 - k), p[2] + 0.5 * s]
            })
            .collect();
        let scalars = self
            .base
            .iter()
            .map(|p| {
                // Faster near the rod, decaying with time: something to colour.
                let d = (p[0] * p[0] + p[1] * p[1]).sqrt();
                (0.5 / (0.05 + d)) * (1.0 + s * 100.0).abs()
            })
            .collect();
        Snapshot {
            step,
            sim_time,
            blow,
            ids: self.ids.clone(),
            positions,
            radii: self.radii.clone(),
            scalars,
            velocities: None,
            displacements: None,
            bars: None,
            geometry: Geometry::chamber(
                RADIUS,
                0.0,
                HEIGHT,
                if tip.is_some() { ROD_RADIUS } else { 0.0 },
                tip.map(|t| (t, ROD_RADIUS)),
            ),
        }
    }
}

/// E_blow at time t into a blow, J (with digits that a lossy store would change).
pub fn e_blow(t: f64) -> f64 {
    371.123_456_789_012_3 * (1.0 - (-t / 3.7e-3).exp())
}

pub fn sample(blow: u32, t: f64, sim_time: f64) -> BlowSample {
    let e = e_blow(t);
    let w_h = 1.02 * e;
    let ledger = Ledger {
        input: w_h,
        kinetic: 0.1 * e,
        strain: 0.2 * e,
        slip: 0.5 * e,
        damping: 0.15 * e,
        wall_work: 0.01 * e,
        confinement_work: 0.01 * e,
        inertia_change: 0.0,
        residual: w_h - 0.95 * e,
    };
    BlowSample {
        blow,
        t,
        sim_time,
        f_drv: 2.0e5 * (-t / 1e-3).exp(),
        f_soil: 1.5e5 * (1.0 - (-t / 1e-3).exp()),
        velocity: 4.0 * (-t / 2e-3).exp(),
        penetration: 0.02 * (1.0 - (-t / 3e-3).exp()),
        w_h,
        u_r: w_h - e,
        e_blow: e,
        ledger,
        unbalanced: 0.5 * (-t / 5e-3).exp(),
        settling: t > 5e-3,
        f_top: 2.0e5 * (-t / 1e-3).exp(),
        v_top: 4.0 * (-t / 2e-3).exp(),
    }
}

pub fn blow_result(blow: u32, e: f64) -> BlowResult {
    BlowResult {
        blow,
        eta_d: 1.0,
        rod_length: 10.0,
        rod_mass: 161.0,
        f_max: 2.0e5,
        t_max: 1e-3,
        t_eq: 0.01,
        end: BlowEnd::Rest,
        w_h: 1.02 * e,
        u_r: 0.02 * e,
        e_blow: e,
        er: e / 473.0,
        penetration: 0.02,
        penetration_peak: 0.022,
        penetration_switch: 0.021,
        t_switch: Some(0.005),
        seating_sink: 0.0,
        e_blow_switch: e,
        r_eff: Some(e / 0.02),
        push_resistance: 0.0,
        walls: spt_vcc::model::preset::BlowWalls::Lid,
        end_velocity: 0.0,
        n: Some(15.0),
        n60: Some(15.0 * e / 473.0 / 0.6),
        ledger: Ledger::default(),
        confinement: 1e5,
        steps: 1000,
        rebuilds: 7,
        wall_seconds: 1.0,
        e_top: 1.02 * e,
        quake: 0.002,
        r_p: Some(2.0 * e / 0.042),
        clearance: 0.15,
        ..Default::default()
    }
}

/// What a scripted run sent, for the checker.
pub struct Sent {
    pub events: Vec<SimEvent>,
    pub frames: usize,
    pub samples: usize,
    pub e_blow_last: f64,
}

/// Installation (with two radius changes) then one blow, then `Finished`.
pub fn scripted_run(n: usize, install_frames: usize, blow_frames: usize) -> Sent {
    let p = Particles::new(n);
    let mut events = Vec::new();
    let mut frames = 0;
    let mut samples = 0;
    let dt = 1e-4;
    let mut t = 0.0;
    let mut step = 0;

    // Expansion: radii grow, a new Arc each frame.
    events.push(SimEvent::PhaseStarted {
        phase: Phase::Expand,
        sim_time: t,
    });
    for k in 0..2 {
        let mut f = p.frame(step, t, None, None);
        f.radii = Arc::new(p.radii.iter().map(|r| r * (0.8 + 0.1 * k as f32)).collect());
        events.push(SimEvent::Snapshot(Arc::new(f)));
        frames += 1;
        t += dt;
        step += 10;
    }
    events.push(SimEvent::PhaseEnded {
        phase: Phase::Expand,
        sim_time: t,
        note: "porosity 0.38".into(),
    });

    events.push(SimEvent::PhaseStarted {
        phase: Phase::Install,
        sim_time: t,
    });
    for k in 0..install_frames {
        let tip = HEIGHT - 0.15 * (k + 1) as f64 / install_frames as f64;
        events.push(SimEvent::Snapshot(Arc::new(p.frame(
            step,
            t,
            None,
            Some(tip),
        ))));
        frames += 1;
        t += dt;
        step += 10;
    }
    events.push(SimEvent::PhaseEnded {
        phase: Phase::Install,
        sim_time: t,
        note: "tip at 0.35 m".into(),
    });
    events.push(SimEvent::Log("installed".into()));

    let t0 = t;
    events.push(SimEvent::PhaseStarted {
        phase: Phase::Blow(1),
        sim_time: t,
    });
    let mut e_last = 0.0;
    for _ in 0..blow_frames {
        for _ in 0..4 {
            let s = sample(1, t - t0, t);
            e_last = s.e_blow;
            events.push(SimEvent::Sample(s));
            samples += 1;
            t += dt / 4.0;
        }
        let tip = HEIGHT - 0.15 - 0.02 * (1.0 - (-(t - t0) / 3e-3).exp());
        events.push(SimEvent::Snapshot(Arc::new(p.frame(
            step,
            t,
            Some(1),
            Some(tip),
        ))));
        frames += 1;
        step += 10;
    }
    events.push(SimEvent::BlowDone(Box::new(blow_result(1, e_last))));
    events.push(SimEvent::PhaseEnded {
        phase: Phase::Blow(1),
        sim_time: t,
        note: "rest".into(),
    });
    let summary = Summary {
        preset: "fake".into(),
        particles: n,
        blows: vec![blow_result(1, e_last)],
        ..Summary::default()
    };
    events.push(SimEvent::Finished(Box::new(summary)));
    Sent {
        events,
        frames,
        samples,
        e_blow_last: e_last,
    }
}
