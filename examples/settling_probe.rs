//! Diagnostic: seat the rod on the installed checkpoint, check how still the seated state is
//! over several hold durations, then run one blow and measure how much of the settling stage
//! a "freeze the particles at rest" lever could leave out. A particle counts as at rest from
//! the last settling sample at which its speed was at or above a threshold; the particle-steps
//! after that are the most such a lever could save (an upper bound: the contacts of frozen
//! particles with moving ones would still be computed). Usage:
//! `cargo run --release --example settling_probe -- PRESET CHECKPOINTS [--set K=V ...]`
mod common;

use spt_vcc::model::phases::{self, Monitor};
use spt_vcc::model::scene::ChamberWalls;
use spt_vcc::protocol::events::{BlowSample, Phase};
use spt_vcc::sim::World;

/// The rod's rest speed (`blow.rest_velocity`'s default), m/s.
const ROD_REST: f64 = 1e-4;
/// Speeds below which a particle counts as at rest, m/s.
const THRESHOLDS: [f64; 3] = [1e-3, ROD_REST, 1e-5];
/// Steps between the probe's looks at the particles.
const EVERY: u64 = 50;

#[derive(Default)]
struct Probe {
    settling: bool,
    /// Settling looks so far.
    looks: usize,
    /// Per threshold and particle: the last settling look at which it moved.
    last_moving: Vec<Vec<usize>>,
    /// Per look: sim time since the blow's start, and the share at rest per threshold.
    series: Vec<(f64, [f64; 3])>,
    t0: Option<f64>,
}

impl Probe {
    /// Whether this step is one the probe looks at: every `EVERY` steps of a settling stage.
    fn looks_now(&self, w: &World, phase: Phase) -> bool {
        matches!(phase, Phase::Blow(_)) && self.settling && w.step_count.is_multiple_of(EVERY)
    }
}

impl Monitor for Probe {
    fn tick(&mut self, w: &World, _ch: &ChamberWalls, phase: Phase, _f: f64) -> bool {
        if !self.looks_now(w, phase) {
            return true;
        }
        let n = w.len();
        if self.last_moving.is_empty() {
            self.last_moving = vec![vec![0; n]; THRESHOLDS.len()];
        }
        let mut at_rest = [0usize; 3];
        for i in 0..n {
            let v = w.velocities[i].length();
            for (k, &thr) in THRESHOLDS.iter().enumerate() {
                if v >= thr {
                    self.last_moving[k][i] = self.looks;
                } else {
                    at_rest[k] += 1;
                }
            }
        }
        let t = w.time - self.t0.unwrap_or(w.time);
        self.series.push((t, at_rest.map(|c| c as f64 / n as f64)));
        self.looks += 1;
        true
    }
    fn sample(&mut self, w: &World, _c: &ChamberWalls, s: &BlowSample) {
        self.t0.get_or_insert(w.time - s.t);
        self.settling = s.settling;
    }
    fn log(&mut self, line: String) {
        eprintln!("{line}");
    }
    fn reads_particles(&self, w: &World, phase: Phase) -> bool {
        self.looks_now(w, phase)
    }
}

fn main() -> anyhow::Result<()> {
    let (p, mut w, ch) = common::installed_from_args("settling_probe")?;
    let mut probe = Probe::default();
    let seat = phases::seat(&mut w, &ch, &p.seating_inputs(), &mut probe)
        .map_err(|e| anyhow::anyhow!("{e:?}"))?;
    println!("seating sink {:.3} mm", seat.sink * 1e3);
    // SETTLING_PROBE_BLOW_ONLY=1 leaves the equilibrium checks out.
    let checks = std::env::var_os("SETTLING_PROBE_BLOW_ONLY").is_none();
    for damping in [p.damping.blow, p.damping.settle()]
        .into_iter()
        .filter(|_| checks)
    {
        let mut q = p.clone();
        q.damping.blow = damping;
        for ms in [5.0, 10.0, 20.0, 40.0] {
            let c = phases::equilibrium_check(&w, &ch, &q, ms * 1e-3)
                .map_err(|e| anyhow::anyhow!("{e:?}"))?;
            let end: Vec<String> = c
                .start
                .iter()
                .zip(&c.end)
                .map(|(s, e)| format!("{:+.2} %", (e / s - 1.0) * 100.0))
                .collect();
            println!(
                "held {ms:4.0} ms at damping {damping}: end change (top, bottom, lateral) {}, largest change on the way {:.2} %",
                end.join(" / "),
                c.max_relative_change * 100.0
            );
        }
    }
    let b =
        phases::blow(&mut w, &ch, &p, 1, &mut probe).map_err(|e| anyhow::anyhow!("{:?}", e.0))?;
    w.settle();
    where_still_moving(&w, &ch);
    println!(
        "Δρ {:.3} mm, deepest {:.3} mm, t_switch {:.1} ms, at rest {:.1} ms",
        b.penetration * 1e3,
        b.penetration_peak * 1e3,
        b.t_switch.unwrap_or(f64::NAN) * 1e3,
        b.t_eq * 1e3
    );
    let looks = probe.looks;
    anyhow::ensure!(looks > 0, "the blow had no settling stage");
    for (k, thr) in THRESHOLDS.iter().enumerate() {
        let frozen: usize = probe.last_moving[k].iter().map(|&l| looks - 1 - l).sum();
        let share = frozen as f64 / (probe.last_moving[k].len() * (looks - 1).max(1)) as f64;
        println!(
            "threshold {thr:.0e} m/s: at most {:.1} % of the settling stage's particle-steps belong to particles that never move again",
            share * 100.0
        );
    }
    for (t, s) in probe.series.iter().step_by((looks / 12).max(1)) {
        println!(
            "t = {:6.1} ms: at rest {:5.1} % / {:5.1} % / {:5.1} % (below 1e-3 / 1e-4 / 1e-5 m/s)",
            t * 1e3,
            s[0] * 100.0,
            s[1] * 100.0,
            s[2] * 100.0
        );
    }
    Ok(())
}

/// Where the particles faster than the rod's rest speed are when the blow is at rest: near the
/// rod, near a wall (within a D50-sized band), or in the bulk.
fn where_still_moving(w: &World, ch: &ChamberWalls) {
    const BAND: f64 = 0.033;
    let radius = ch.radius(w);
    let (top, bottom) = (ch.z_top(w), ch.z_bottom(w));
    let names = [
        "within 0.1 m of the rod's axis",
        "top band",
        "bottom band",
        "lateral band",
        "bulk",
    ];
    let mut all = [0usize; 5];
    let mut moving = [0usize; 5];
    let mut speed_sum = [0.0f64; 5];
    for i in 0..w.len() {
        let p = w.positions[i];
        let r = (p.x * p.x + p.y * p.y).sqrt();
        let k = if r < 0.1 {
            0
        } else if top - p.z < BAND {
            1
        } else if p.z - bottom < BAND {
            2
        } else if radius - r < BAND {
            3
        } else {
            4
        };
        all[k] += 1;
        let v = w.velocities[i].length();
        if v >= ROD_REST {
            moving[k] += 1;
            speed_sum[k] += v;
        }
    }
    for k in 0..5 {
        println!(
            "at rest: {}: {} of {} particles faster than 0.1 mm/s ({:.1} %), mean speed of those {:.2} mm/s",
            names[k],
            moving[k],
            all[k],
            100.0 * moving[k] as f64 / all[k].max(1) as f64,
            1e3 * speed_sum[k] / moving[k].max(1) as f64
        );
    }
}
