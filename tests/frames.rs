//! Frames name particles by id: the blows renumber the particle slots along a Morton curve
//! (spatial sort), and a recording or the TUI must still see each particle as itself.
#![allow(clippy::unwrap_used)]

use spt_vcc::model::preset::{ColorBy, Preset, Subset};
use spt_vcc::protocol::events::{BlowSample, EventSink, SimEvent, Snapshot, SnapshotRequest};
use spt_vcc::run::runner::{self, RunOptions};
use std::path::Path;
use std::sync::{Arc, Mutex};

struct Collect {
    frames: Arc<Mutex<Vec<Arc<Snapshot>>>>,
}

impl EventSink for Collect {
    fn event(&mut self, event: &SimEvent) {
        if let SimEvent::Snapshot(f) = event {
            self.frames.lock().unwrap().push(f.clone());
        }
    }
    fn frames(&self) -> Option<SnapshotRequest> {
        Some(SnapshotRequest {
            every_steps: 100,
            every_sim_time: 0.0,
            subset: Subset::All,
            subset_width: 0.0,
            color_by: ColorBy::Displacement,
            vectors: false,
        })
    }
}

/// `tiny` from nothing (preparation, installation, the blow) on 2 threads into `sink`.
fn run_tiny(sink: Box<dyn EventSink>) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("presets/tiny.toml");
    let p = Preset::load(&path, &[]).unwrap();
    let ck = tempfile::tempdir().unwrap();
    let opts = RunOptions {
        threads: 2,
        checkpoint_dir: Some(ck.path().to_path_buf()),
        ..Default::default()
    };
    let s = runner::run(&p, &opts, &mut [sink], None).unwrap();
    assert!(s.run.failure.is_none(), "{:?}", s.run.failure);
}

#[test]
fn particles_keep_their_identity_when_a_blow_renumbers_them() {
    let frames = Arc::new(Mutex::new(Vec::new()));
    run_tiny(Box::new(Collect {
        frames: frames.clone(),
    }));
    let frames = frames.lock().unwrap();
    let first_blow = frames.iter().position(|f| f.blow.is_some()).unwrap();
    assert!(first_blow > 0, "no frame before the blow");
    let (before, at) = (&frames[first_blow - 1], &frames[first_blow]);
    // The same particles, in the same order, on both sides of the renumbering.
    assert_eq!(before.ids, at.ids);
    // Installation ended in equilibrium and the blow's first frame is within 100 steps of
    // its start: by id, no particle moved more than a millimetre (a slot-indexed frame
    // after the Morton renumbering puts most particles centimetres away).
    let worst = before
        .positions
        .iter()
        .zip(&at.positions)
        .map(|(a, b)| {
            let d: f32 = (0..3).map(|k| (a[k] - b[k]).powi(2)).sum();
            d.sqrt()
        })
        .fold(0.0f32, f32::max);
    assert!(
        worst < 1e-3,
        "a particle jumped {worst} m across the renumbering"
    );
    // Displacement since the blow started is tracked by id too: tiny at the first frame.
    let d0 = at.scalars.iter().cloned().fold(0.0f32, f32::max);
    assert!(d0 < 1e-3, "displacement {d0} m at the blow's first frame");
    // And the rod's neighbours move during the blow (the scalars are not all zero).
    let last = frames.last().unwrap();
    assert!(last.scalars.iter().cloned().fold(0.0f32, f32::max) > 1e-3);
}

/// The blow samples of a run and the number of frames, and with `every` a frame coloured
/// by speed every `every` steps: such frames read velocities, so the world applies its
/// deferred half-kick first.
struct Samples {
    every: Option<u64>,
    seen: Arc<Mutex<(Vec<BlowSample>, usize)>>,
}

impl EventSink for Samples {
    fn event(&mut self, event: &SimEvent) {
        let mut seen = self.seen.lock().unwrap();
        match event {
            SimEvent::Sample(x) => seen.0.push(*x),
            SimEvent::Snapshot(_) => seen.1 += 1,
            _ => {}
        }
    }
    fn frames(&self) -> Option<SnapshotRequest> {
        self.every.map(|every_steps| SnapshotRequest {
            every_steps,
            every_sim_time: 0.0,
            subset: Subset::All,
            subset_width: 0.0,
            color_by: ColorBy::Speed,
            vectors: false,
        })
    }
}

#[test]
fn frames_that_read_velocities_change_no_bit() {
    // From nothing each time, so that preparation and installation run here too.
    let run = |every: Option<u64>| {
        let seen = Arc::new(Mutex::new((Vec::new(), 0)));
        run_tiny(Box::new(Samples {
            every,
            seen: seen.clone(),
        }));
        let seen = seen.lock().unwrap();
        seen.clone()
    };
    let (plain, none) = run(None);
    let (watched, frames) = run(Some(7));
    assert_eq!(none, 0);
    assert!(frames > 300, "{frames} frames");
    assert!(plain.len() > 50, "{} samples", plain.len());
    // Every sample (rod, energies, the ledger with the particles' kinetic energy) to the
    // bit: `{:?}` prints each f64 so that it reads back exactly, −0 included.
    let bits = |v: &[BlowSample]| format!("{v:?}");
    assert_eq!(bits(&watched), bits(&plain));
}
