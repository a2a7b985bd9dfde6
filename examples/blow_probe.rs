//! Diagnostic: run one blow from the installed checkpoint and print where the particles'
//! kinetic energy sits at a few times (this is how the servo walls' Δt dependence was found:
//! the bulk, not the tip, held the extra energy). Needs the installed checkpoint. Usage:
//! `cargo run --release --example blow_probe -- PRESET CHECKPOINTS [--set K=V ...]`
mod common;

use spt_vcc::model::phases::{self, Monitor};
use spt_vcc::model::scene::ChamberWalls;
use spt_vcc::protocol::events::{BlowSample, Phase};
use spt_vcc::sim::World;

struct Probe {
    times: Vec<f64>,
    t0: Option<f64>,
}

impl Monitor for Probe {
    fn tick(&mut self, w: &World, ch: &ChamberWalls, phase: Phase, _f: f64) -> bool {
        if !matches!(phase, Phase::Blow(_)) {
            return true;
        }
        let t0 = *self.t0.get_or_insert(w.time);
        let t = w.time - t0;
        if self.times.first().is_some_and(|&x| t >= x) {
            self.times.remove(0);
            report(w, ch, t);
        }
        true
    }
    fn sample(&mut self, _w: &World, _c: &ChamberWalls, _s: &BlowSample) {}
    fn log(&mut self, line: String) {
        eprintln!("{line}");
    }
}

fn report(w: &World, ch: &ChamberWalls, t: f64) {
    let tip = w.rod.as_ref().map_or(0.0, |r| r.tip_z);
    let top = ch.z_top(w);
    let mut ke: Vec<(f64, usize)> = (0..w.len())
        .map(|i| (0.5 * w.base_masses[i] * w.velocities[i].length_squared(), i))
        .collect();
    let total: f64 = ke.iter().map(|x| x.0).sum();
    // Regions: near the tip (within 0.05 m), along the shaft, near the top, near the walls, rest.
    let mut reg = [0.0f64; 5];
    for &(e, i) in &ke {
        let p = w.positions[i];
        let r = (p.x * p.x + p.y * p.y).sqrt();
        let k = if (p - glam::DVec3::new(0.0, 0.0, tip)).length() < 0.05 {
            0
        } else if r < 0.06 && p.z > tip {
            1
        } else if top - p.z < 0.03 {
            2
        } else if ch.radius(w) - r < 0.03 || p.z < 0.03 {
            3
        } else {
            4
        };
        reg[k] += e;
    }
    ke.sort_by(|a, b| b.0.total_cmp(&a.0));
    let top10: f64 = ke.iter().take(10).map(|x| x.0).sum();
    let top100: f64 = ke.iter().take(100).map(|x| x.0).sum();
    println!(
        "t={:6.2} ms particle KE {:.3} J; top10 {:.3} top100 {:.3}; tip {:.3} shaft {:.3} top {:.3} walls {:.3} rest {:.3}",
        t * 1e3, total, top10, top100, reg[0], reg[1], reg[2], reg[3], reg[4]
    );
    for &(e, i) in ke.iter().take(5) {
        let p = w.positions[i];
        println!(
            "    KE {:.4} J  |v| {:.2} m/s  r {:.4} z-tip {:+.4} top-z {:.4} R {:.4}",
            e,
            w.velocities[i].length(),
            (p.x * p.x + p.y * p.y).sqrt(),
            p.z - tip,
            top - p.z,
            w.radii[i]
        );
    }
}

fn main() -> anyhow::Result<()> {
    let (p, mut w, ch) = common::installed_from_args("blow_probe")?;
    let mut probe = Probe {
        times: vec![0.001, 0.003, 0.006, 0.009, 0.012, 0.016, 0.0199],
        t0: None,
    };
    let b =
        phases::blow(&mut w, &ch, &p, 1, &mut probe).map_err(|e| anyhow::anyhow!("{:?}", e.0))?;
    println!(
        "Δρ {:.3} mm deepest {:.3} mm",
        b.penetration * 1e3,
        b.penetration_peak * 1e3
    );
    Ok(())
}
