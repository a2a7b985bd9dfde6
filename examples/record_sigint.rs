//! Streams fake frames and samples to an `.rrd` forever until Ctrl-C (SIGINT) or SIGTERM;
//! the handler finishes the recording so the file stays readable.
//!
//! Usage: `cargo run --release --example record_sigint -- OUT.rrd [PARTICLES] [--scripted]`
//! Prints `recording` once streaming, and at exit `frames F samples S e_blow_last E`.
//! With `--scripted` it writes one fake installation and blow instead, and exits.

#[path = "../tests/common/fake.rs"]
mod fake;

use spt_vcc::model::preset::Record;
use spt_vcc::protocol::events::{EventSink, Phase, SimEvent};
use spt_vcc::sinks::record::RerunSink;
use std::io::Write;
use std::sync::{Arc, Mutex};

/// The sink and the last E_blow sent, under one lock so the handler reports what was sent.
struct Shared {
    sink: Option<RerunSink>,
    e_blow_last: f64,
}

fn main() -> anyhow::Result<()> {
    let mut args = std::env::args().skip(1);
    let path = args
        .next()
        .ok_or_else(|| anyhow::anyhow!("usage: record_sigint OUT.rrd [PARTICLES]"))?;
    let n: usize = args.next().map_or(Ok(500), |s| s.parse())?;
    if args.next().as_deref() == Some("--scripted") {
        let sent = fake::scripted_run(n, 20, 40);
        let mut sink = RerunSink::save(&path, &Record::default())?;
        for e in &sent.events {
            sink.event(e);
        }
        let stats = sink.finish()?;
        println!(
            "frames {} samples {} e_blow_last {:e}",
            stats.frames, stats.samples, sent.e_blow_last
        );
        return Ok(());
    }

    let sink = RerunSink::save(&path, &Record::default())?;
    let shared = Arc::new(Mutex::new(Shared {
        sink: Some(sink),
        e_blow_last: f64::NAN,
    }));

    let handler_shared = shared.clone();
    ctrlc::set_handler(move || {
        let (sink, e) = match handler_shared.lock() {
            Ok(mut s) => (s.sink.take(), s.e_blow_last),
            Err(_) => std::process::exit(1),
        };
        // finish() runs outside the lock: the recorder never logs under it.
        let code = match sink.map(RerunSink::finish) {
            Some(Ok(stats)) => {
                println!(
                    "frames {} samples {} e_blow_last {e:e}",
                    stats.frames, stats.samples
                );
                130
            }
            Some(Err(err)) => {
                eprintln!("{err}");
                1
            }
            None => 1,
        };
        let _ = std::io::stdout().flush();
        std::process::exit(code);
    })?;

    let particles = fake::Particles::new(n);
    let send = |event: SimEvent, e_blow: Option<f64>| -> bool {
        let Ok(mut s) = shared.lock() else {
            return false;
        };
        let Some(sink) = s.sink.as_mut() else {
            return false;
        };
        sink.event(&event);
        if let Some(e) = e_blow {
            s.e_blow_last = e;
        }
        true
    };

    let dt = 1e-4;
    let mut t = 0.0;
    let mut step = 0u64;
    send(
        SimEvent::PhaseStarted {
            phase: Phase::Blow(1),
            sim_time: 0.0,
        },
        None,
    );
    println!("recording");
    std::io::stdout().flush()?;
    loop {
        for _ in 0..4 {
            let s = fake::sample(1, t, t);
            if !send(SimEvent::Sample(s), Some(s.e_blow)) {
                break;
            }
            t += dt / 4.0;
        }
        let frame = particles.frame(step, t, Some(1), Some(0.35));
        if !send(SimEvent::Snapshot(Arc::new(frame)), None) {
            // The handler has the sink; it exits the process.
            std::thread::park();
        }
        step += 10;
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
}
