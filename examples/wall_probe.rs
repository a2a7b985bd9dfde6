//! Diagnostic: seat the rod and run one blow from the installed checkpoint, printing each
//! chamber wall's stress, speed and position change every `EVERY` of sim time, and the work
//! each servo wall did against its target and in all. Needs the installed checkpoint.
//! Usage: `cargo run --release --example wall_probe -- PRESET CHECKPOINTS [--set K=V ...]`
mod common;

use spt_vcc::model::phases::{self, Monitor};
use spt_vcc::model::scene::ChamberWalls;
use spt_vcc::protocol::events::{BlowSample, Phase};
use spt_vcc::sim::World;

const EVERY: f64 = 2e-3;

struct Probe {
    next: f64,
    t0: Option<f64>,
    start: Vec<f64>,
    /// Per wall: ∫F dx and ∫σ_target A dx (outward), J.
    work: Vec<(f64, f64)>,
    last: Vec<(f64, f64)>,
}

impl Monitor for Probe {
    fn tick(&mut self, w: &World, ch: &ChamberWalls, phase: Phase, _f: f64) -> bool {
        if !matches!(phase, Phase::Blow(_)) {
            return true;
        }
        let t0 = *self.t0.get_or_insert(w.time);
        if self.start.is_empty() {
            self.start = w.walls.iter().map(|x| x.position).collect();
            self.last = w.walls.iter().map(|x| (x.position, x.force)).collect();
            self.work = vec![(0.0, 0.0); w.walls.len()];
        }
        for (k, x) in w.walls.iter().enumerate() {
            let (p0, f0) = self.last[k];
            let dx = x.position - p0;
            let target = x.servo.map_or(0.0, |s| s.target);
            self.work[k].0 += 0.5 * (f0 + x.force) * dx;
            self.work[k].1 += target * x.area * dx;
            self.last[k] = (x.position, x.force);
        }
        let t = w.time - t0;
        if t >= self.next {
            self.next += EVERY;
            let tip = w.rod.as_ref().map_or(0.0, |r| r.tip_z);
            print!("t {:6.2} ms tip {:.4}", t * 1e3, tip);
            for (k, name) in [(ch.top, "top"), (ch.bottom, "bot"), (ch.lateral, "lat")] {
                let x = &w.walls[k];
                print!(
                    " | {name} σ {:6.1} kPa v {:+.2e} Δ {:+.3} mm W {:+.2}/{:+.2} J",
                    x.stress() / 1e3,
                    x.speed,
                    (x.position - self.start[k]) * 1e3,
                    self.work[k].0,
                    self.work[k].1
                );
            }
            println!();
        }
        true
    }
    fn sample(&mut self, _w: &World, _c: &ChamberWalls, _s: &BlowSample) {}
    fn log(&mut self, line: String) {
        eprintln!("{line}");
    }
    fn reads_particles(&self, _w: &World, _phase: Phase) -> bool {
        false
    }
}

fn main() -> anyhow::Result<()> {
    let (p, mut w, ch) = common::installed_from_args("wall_probe")?;
    let mut probe = Probe {
        next: 0.0,
        t0: None,
        start: Vec::new(),
        work: Vec::new(),
        last: Vec::new(),
    };
    phases::seat(&mut w, &ch, &p.seating_inputs(), &mut probe)
        .map_err(|e| anyhow::anyhow!("{e:?}"))?;
    let b =
        phases::blow(&mut w, &ch, &p, 1, &mut probe).map_err(|e| anyhow::anyhow!("{:?}", e.0))?;
    println!(
        "Δρ {:.3} mm deepest {:.3} mm, ledger wall work {:.3} J, confinement work {:.3} J",
        b.penetration * 1e3,
        b.penetration_peak * 1e3,
        b.ledger.wall_work,
        b.ledger.confinement_work
    );
    Ok(())
}
