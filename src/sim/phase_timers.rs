//! Wall time of each part of a step, summed over the process: a profiling aid for the
//! speed work. Built with `--features phase-timers` it prints a table when the program
//! ends; without the feature every call here is empty and compiles away. Wall time (not a
//! sampling profiler's CPU time) shows what one core waits for while the other works.

/// The parts of `World::step`, in step order.
#[derive(Debug, Clone, Copy)]
pub enum StepPart {
    /// First half-kick and drift.
    Drift,
    /// The radius check and, when due, the neighbour-list rebuild.
    Rebuild,
    /// Wall and pair contacts, added into the particles' force sums (one parallel region).
    Contacts,
    /// The rod's contacts (serial, before the pairs) and the walls' and rod's own sums from
    /// their slots (after).
    BodySums,
    /// The pairs across chunks, gravity, damping and the second half-kick.
    Kick,
    /// Rod kick, Δt, servo, checks.
    Tail,
}

#[cfg_attr(not(feature = "phase-timers"), allow(dead_code))]
const NAMES: [&str; 6] = ["drift", "rebuild", "contacts", "body sums", "kick", "tail"];

#[cfg(feature = "phase-timers")]
mod imp {
    use std::sync::atomic::{AtomicU64, Ordering};
    use std::time::Instant;

    static NANOS: [AtomicU64; 6] = [const { AtomicU64::new(0) }; 6];
    static STEPS: AtomicU64 = AtomicU64::new(0);

    pub struct Clock(Instant);

    pub fn start() -> Clock {
        Clock(Instant::now())
    }

    pub fn lap(c: &mut Clock, part: super::StepPart) {
        let now = Instant::now();
        NANOS[part as usize].fetch_add((now - c.0).as_nanos() as u64, Ordering::Relaxed);
        c.0 = now;
        if matches!(part, super::StepPart::Tail) {
            STEPS.fetch_add(1, Ordering::Relaxed);
        }
    }

    pub fn report() {
        let steps = STEPS.load(Ordering::Relaxed).max(1) as f64;
        let all: u64 = NANOS.iter().map(|n| n.load(Ordering::Relaxed)).sum();
        eprintln!("phase timers ({steps} steps):");
        for (name, n) in super::NAMES.iter().zip(&NANOS) {
            let n = n.load(Ordering::Relaxed) as f64;
            eprintln!(
                "  {name:13} {:9.3} s  {:8.1} µs/step  {:5.1} %",
                n * 1e-9,
                n * 1e-3 / steps,
                100.0 * n / all.max(1) as f64
            );
        }
    }
}

#[cfg(not(feature = "phase-timers"))]
mod imp {
    pub struct Clock;

    #[inline(always)]
    pub fn start() -> Clock {
        Clock
    }

    #[inline(always)]
    pub fn lap(_: &mut Clock, _: super::StepPart) {}

    #[inline(always)]
    pub fn report() {}
}

pub use imp::{lap, report, start, Clock};
