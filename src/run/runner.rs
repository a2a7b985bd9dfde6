//! Runs a preset: specimen (from checkpoint or prepared), installation (likewise), blows.
//! Emits [`SimEvent`]s to every sink; the last event is always `Finished`.

use crate::model::phases::{self, Monitor, Stop};
use crate::model::preset::{Blow, ColorBy, Preset, RodSpec, Subset};
use crate::model::scene::{self, ChamberWalls};
use crate::protocol::events::{
    BlowEnd, BlowResult, BlowSample, Command, EventSink, Geometry, Phase, Progress, SimEvent,
    Snapshot, SnapshotRequest,
};
use crate::protocol::summary::{
    remove_stale_temporaries, InstallSummary, SeatingSummary, SpecimenSummary, Summary,
    STALE_TEMPORARY_AGE,
};
use crate::run::checkpoint::{Key, Kind};
use crate::sim::World;
use glam::DVec3;
use std::path::PathBuf;
use std::sync::mpsc::Receiver;
use std::sync::Arc;
use std::time::Instant;

/// How to run (not part of the physics: results do not depend on it).
#[derive(Debug, Clone, Default)]
pub struct RunOptions {
    /// Worker threads (0: all cores).
    pub threads: usize,
    /// Where specimen/installed checkpoints live (None: no checkpoints).
    pub checkpoint_dir: Option<PathBuf>,
    /// Run the workers at a lower scheduling priority (nice 10), so an interactive front end
    /// on the same cores keeps drawing and handling keys while the physics runs.
    pub low_priority: bool,
    /// After seating, hold every wall and the rod on a copy of the state for this much sim
    /// time at the blow's damping and report how the wall stresses move (None: no check).
    pub equilibrium_check: Option<f64>,
}

/// Lower the calling thread's priority (Linux: per thread).
fn lower_priority() {
    #[cfg(target_os = "linux")]
    // SAFETY: gettid and setpriority take no pointers; failure only leaves the priority as is.
    unsafe {
        let tid = libc::syscall(libc::SYS_gettid) as libc::id_t;
        libc::setpriority(libc::PRIO_PROCESS, tid, 10);
    }
}

/// Rough share of the run's wall time per phase, for the ETA.
fn phase_span(phase: Phase, blows: u32, has_rod: bool) -> (f64, f64) {
    let (prep, inst, seat) = if has_rod {
        (0.4, 0.25, 0.05)
    } else {
        (1.0, 0.0, 0.0)
    };
    let blow_share = (1.0f64 - prep - inst - seat).max(0.0);
    match phase {
        Phase::Expand => (0.0, prep * 0.4),
        Phase::Compress => (prep * 0.4, prep * 0.6),
        Phase::Confine => (prep * 0.6, prep),
        Phase::Install => (prep, prep + inst),
        Phase::Seating => (prep + inst, prep + inst + seat),
        Phase::Blow(k) => {
            let per = blow_share / blows.max(1) as f64;
            let a = prep + inst + seat + per * (k - 1) as f64;
            (a, a + per)
        }
    }
}

/// Receives the phases' reports and turns them into events.
struct Driver<'a> {
    sinks: &'a mut [Box<dyn EventSink>],
    commands: Option<&'a Receiver<Command>>,
    frames: Option<SnapshotRequest>,
    /// Overall fraction and time of the first progress report: phases restored from
    /// checkpoints are skipped, so the ETA extrapolates only the work done in this run.
    progress0: Option<(f64, Instant)>,
    last_progress: Instant,
    last_steps: u64,
    rate: f64,
    phase: Option<Phase>,
    blows: u32,
    has_rod: bool,
    last_frame_step: u64,
    last_frame_time: f64,
    frame_ids: Option<Arc<Vec<u32>>>,
    frame_radii: Option<Arc<Vec<f32>>>,
    blow_start: Vec<DVec3>,
    cancelled: bool,
    frames_sent: u64,
    /// A phase just started: its first state gets a frame whatever the cadence.
    frame_due: bool,
    /// The last sim time the driver saw, s (for the run's closing events).
    sim_time: f64,
}

impl Driver<'_> {
    fn emit(&mut self, e: SimEvent) {
        for s in self.sinks.iter_mut() {
            s.event(&e);
        }
    }

    fn poll_commands(&mut self) -> bool {
        let Some(rx) = self.commands else {
            return true;
        };
        loop {
            match rx.try_recv() {
                Ok(Command::Cancel) => return false,
                Ok(Command::Pause) => loop {
                    match rx.recv() {
                        Ok(Command::Resume) => break,
                        Ok(Command::Cancel) | Err(_) => return false,
                        Ok(Command::Pause) => {}
                    }
                },
                Ok(Command::Resume) => {}
                Err(std::sync::mpsc::TryRecvError::Empty) => return true,
                // The front end hung up: stop rather than run unobserved.
                Err(std::sync::mpsc::TryRecvError::Disconnected) => return false,
            }
        }
    }

    fn enter(&mut self, phase: Phase, w: &World) {
        self.sim_time = w.time;
        if self.phase != Some(phase) {
            if let Some(prev) = self.phase {
                self.emit(SimEvent::PhaseEnded {
                    phase: prev,
                    sim_time: w.time,
                    note: String::new(),
                });
            }
            self.phase = Some(phase);
            // The rate restarts with each phase: a phase may start on a world loaded from a
            // checkpoint, whose step count jumped (the old window read 10⁸ p-steps/s).
            self.last_steps = w.step_count;
            self.last_progress = Instant::now();
            self.rate = 0.0;
            self.emit(SimEvent::PhaseStarted {
                phase,
                sim_time: w.time,
            });
            if let Phase::Blow(_) = phase {
                // By particle id: blows renumber the slots (spatial sort).
                self.blow_start = w
                    .slots_by_id()
                    .iter()
                    .map(|&slot| w.positions[slot as usize])
                    .collect();
            }
            self.frame_due = true;
        }
    }

    /// A frame is due at this tick (entering a phase sends one).
    fn frame_is_due(&self, w: &World, phase: Phase) -> bool {
        self.frames.is_some_and(|req| {
            self.frame_due
                || self.phase != Some(phase)
                || if req.every_sim_time > 0.0 {
                    w.time - self.last_frame_time >= req.every_sim_time
                } else {
                    w.step_count - self.last_frame_step >= req.every_steps
                }
        })
    }

    fn frame(&mut self, w: &World, ch: &ChamberWalls, req: SnapshotRequest) -> Snapshot {
        assert!(
            w.is_settled(),
            "a frame reads velocities: settle the world first"
        );
        // Frames name particles by id (their index when the world was made), so that a
        // renumbering of the slots (the blows' spatial sort) keeps every particle's identity.
        let slot_of = w.slots_by_id();
        let ids = match &self.frame_ids {
            Some(ids) if ids.len() <= w.len() => ids.clone(),
            _ => {
                let ids: Vec<u32> = (0..w.len() as u32)
                    .filter(|&id| {
                        let x = w.positions[slot_of[id as usize] as usize];
                        match req.subset {
                            Subset::All => true,
                            Subset::Slice => x.x.abs() < req.subset_width,
                            Subset::NearRod => (x.x * x.x + x.y * x.y).sqrt() < req.subset_width,
                        }
                    })
                    .collect();
                let ids = Arc::new(ids);
                self.frame_ids = Some(ids.clone());
                self.frame_radii = None;
                ids
            }
        };
        let slots: Vec<usize> = ids
            .iter()
            .map(|&id| slot_of[id as usize] as usize)
            .collect();
        // Radii change only during expansion; reuse the Arc otherwise so sinks can skip them.
        let radii_now: Vec<f32> = slots.iter().map(|&s| w.radii[s] as f32).collect();
        let radii = match &self.frame_radii {
            Some(r) if **r == radii_now => r.clone(),
            _ => {
                let r = Arc::new(radii_now);
                self.frame_radii = Some(r.clone());
                r
            }
        };
        let in_blow = matches!(self.phase, Some(Phase::Blow(_)));
        // Displacement since the blow started, by id (zero outside a blow).
        let moved = |id: u32, s: usize| -> DVec3 {
            match self.blow_start.get(id as usize) {
                Some(x0) if in_blow => w.positions[s] - *x0,
                _ => DVec3::ZERO,
            }
        };
        let scalars = ids
            .iter()
            .zip(&slots)
            .map(|(&id, &s)| match req.color_by {
                ColorBy::Speed => w.velocities[s].length() as f32,
                ColorBy::Displacement => moved(id, s).length() as f32,
            })
            .collect();
        let f32x3 = |v: DVec3| [v.x as f32, v.y as f32, v.z as f32];
        let (velocities, displacements) = if req.vectors {
            (
                Some(slots.iter().map(|&s| f32x3(w.velocities[s])).collect()),
                Some(
                    ids.iter()
                        .zip(&slots)
                        .map(|(&id, &s)| f32x3(moved(id, s)))
                        .collect(),
                ),
            )
        } else {
            (None, None)
        };
        Snapshot {
            step: w.step_count,
            sim_time: w.time,
            blow: match self.phase {
                Some(Phase::Blow(k)) => Some(k),
                _ => None,
            },
            positions: slots.iter().map(|&s| f32x3(w.positions[s])).collect(),
            ids,
            radii,
            scalars,
            velocities,
            displacements,
            geometry: geometry(w, ch),
            bars: w.rod.as_ref().and_then(|r| r.wave.as_ref()).map(|wr| {
                crate::protocol::events::BarsFrame {
                    dx: wr.bars.dx(),
                    rod_force: wr.bars.rod_forces().map(|f| f as f32).collect(),
                    hammer_gap: wr.bars.gap(),
                }
            }),
        }
    }

    /// A frame of the state a blow ended on, unless the last frame already shows it: the
    /// frames' time series then ends where the summary's numbers are measured.
    fn closing_frame(&mut self, w: &World, ch: &ChamberWalls) {
        let Some(req) = self.frames else {
            return;
        };
        if self.frames_sent == 0 || self.last_frame_step == w.step_count || !w.is_settled() {
            return;
        }
        self.last_frame_step = w.step_count;
        self.last_frame_time = w.time;
        let f = self.frame(w, ch, req);
        self.frames_sent += 1;
        self.emit(SimEvent::Snapshot(Arc::new(f)));
    }
}

fn geometry(w: &World, ch: &ChamberWalls) -> Geometry {
    Geometry {
        walls: ch.outlines(w),
        rod: w.rod.as_ref().map(|r| (r.tip_z, r.radius)),
    }
}

impl Monitor for Driver<'_> {
    fn tick(&mut self, w: &World, ch: &ChamberWalls, phase: Phase, stage_fraction: f64) -> bool {
        self.sim_time = w.time;
        self.enter(phase, w);
        if let Some(req) = self.frames {
            let due = self.frame_is_due(w, phase);
            self.frame_due = false;
            if due {
                self.last_frame_step = w.step_count;
                self.last_frame_time = w.time;
                let f = self.frame(w, ch, req);
                self.frames_sent += 1;
                self.emit(SimEvent::Snapshot(Arc::new(f)));
            }
        }
        if !w.step_count.is_multiple_of(32) {
            return true;
        }
        let now = Instant::now();
        let since = now.duration_since(self.last_progress).as_secs_f64();
        if since >= 0.1 {
            let steps = w.step_count - self.last_steps;
            let inst = steps as f64 * w.len() as f64 / since;
            self.rate = if self.rate > 0.0 {
                0.7 * self.rate + 0.3 * inst
            } else {
                inst
            };
            self.last_steps = w.step_count;
            self.last_progress = now;
            let (a, b) = phase_span(phase, self.blows, self.has_rod);
            let fraction = a + (b - a) * stage_fraction.clamp(0.0, 1.0);
            let (f0, t0) = *self.progress0.get_or_insert((fraction, now));
            let done = fraction - f0;
            let eta = (done > 0.005)
                .then(|| now.duration_since(t0).as_secs_f64() * (1.0 - fraction) / done);
            self.emit(SimEvent::Progress(Progress {
                phase,
                fraction,
                eta_seconds: eta,
                particle_steps_per_second: self.rate,
                step: w.step_count,
                sim_time: w.time,
                dt: w.dt,
                wall_stress: ch.stresses(w),
                unbalanced: w.unbalanced,
            }));
            if !self.poll_commands() {
                self.cancelled = true;
                return false;
            }
        }
        true
    }

    fn reads_particles(&self, w: &World, phase: Phase) -> bool {
        self.frame_is_due(w, phase)
    }

    fn sample(&mut self, _w: &World, _ch: &ChamberWalls, s: &BlowSample) {
        self.sim_time = s.sim_time;
        self.emit(SimEvent::Sample(*s));
    }

    fn log(&mut self, line: String) {
        self.emit(SimEvent::Log(line));
    }
}

/// Run the preset to the end (or until cancelled). Every sink sees every event, and the
/// last event is always `SimEvent::Finished` with the complete summary. `Err` only for
/// problems before any physics (bad scene, thread pool).
pub fn run(
    preset: &Preset,
    opts: &RunOptions,
    sinks: &mut [Box<dyn EventSink>],
    commands: Option<Receiver<Command>>,
) -> anyhow::Result<Summary> {
    let low = opts.low_priority;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(opts.threads)
        .start_handler(move |_| {
            if low {
                lower_priority();
            }
        })
        .build()?;
    let threads = pool.current_num_threads();
    pool.install(move || run_in_pool(preset, opts, sinks, commands.as_ref(), threads))
}

fn run_in_pool(
    p: &Preset,
    opts: &RunOptions,
    sinks: &mut [Box<dyn EventSink>],
    commands: Option<&Receiver<Command>>,
    threads: usize,
) -> anyhow::Result<Summary> {
    let frames = sinks
        .iter()
        .filter_map(|s| s.frames())
        .reduce(SnapshotRequest::merge);
    let blows = p.blow.as_ref().map_or(0, |b| b.count);
    let mut d = Driver {
        sinks,
        commands,
        frames,
        progress0: None,
        last_progress: Instant::now(),
        last_steps: 0,
        rate: 0.0,
        phase: None,
        blows,
        has_rod: p.rod.is_some(),
        last_frame_step: 0,
        last_frame_time: f64::NEG_INFINITY,
        frame_ids: None,
        frame_radii: None,
        blow_start: Vec::new(),
        cancelled: false,
        frames_sent: 0,
        frame_due: false,
        sim_time: 0.0,
    };
    let mut summary = Summary {
        format: crate::protocol::summary::FORMAT,
        preset: p.name.clone(),
        seed: p.seed,
        threads,
        ..Default::default()
    };
    let run_start = Instant::now();
    let mut cut = None;
    let result = run_phases(p, opts, &mut d, &mut summary, &mut cut);
    if let Some(b) = &p.blow {
        if !summary.blows.is_empty() {
            let cut = cut.or_else(|| match &result {
                Err(Stop::Cancelled) => Some("cancelled".to_string()),
                Err(Stop::Failed(why)) => Some(format!("numerical failure: {why}")),
                Ok(()) => None,
            });
            summary.sequence = Some(crate::protocol::measures::Sequence::of(
                &summary.blows,
                b.counted_from(),
                b.count,
                cut,
            ));
        }
    }
    summary.run.wall_seconds = run_start.elapsed().as_secs_f64();
    summary.run.frames = d.frames_sent;
    summary.run.particle_steps_per_second = if summary.run.wall_seconds > 0.0 {
        summary.run.steps as f64 * summary.particles as f64 / summary.run.wall_seconds
    } else {
        0.0
    };
    match result {
        Ok(()) => {}
        Err(Stop::Cancelled) => summary.run.cancelled = true,
        Err(Stop::Failed(why)) => {
            d.emit(SimEvent::Log(format!("numerical failure: {why}")));
            summary.run.failure = Some(why);
        }
    }
    if let Some(phase) = d.phase {
        d.emit(SimEvent::PhaseEnded {
            phase,
            sim_time: d.sim_time,
            note: if summary.run.cancelled {
                "cancelled".into()
            } else {
                String::new()
            },
        });
    }
    d.emit(SimEvent::Finished(Box::new(summary.clone())));
    Ok(summary)
}

/// Restore `w` from `key`'s checkpoint if there is a valid one, returning its info; a
/// refused one is logged with the reason (and the caller makes the state anew).
fn try_restore(w: &mut World, d: &mut Driver, key: Option<&Key>) -> Option<String> {
    let key = key?;
    match key.restore(w) {
        Ok(Some(info)) => {
            d.log(format!(
                "{} state loaded from {}",
                key.kind.name(),
                key.file.display()
            ));
            Some(info)
        }
        Ok(None) => None,
        Err(why) => {
            d.log(format!(
                "checkpoint {} refused: {why}; making the {} state anew",
                key.file.display(),
                key.kind.name()
            ));
            None
        }
    }
}

/// Save to `key`'s checkpoint (a failure is logged, not fatal: the run goes on).
fn store(w: &mut World, d: &mut Driver, key: Option<&Key>, info: String) {
    let Some(key) = key else {
        return;
    };
    match key.store(w, info) {
        Ok(()) => d.log(format!(
            "{} state saved to {}",
            key.kind.name(),
            key.file.display()
        )),
        Err(e) => d.log(format!(
            "could not save checkpoint {}: {e}",
            key.file.display()
        )),
    }
}

fn specimen_info(w: &World, ch: &ChamberWalls) -> SpecimenSummary {
    let [top, bottom, lateral] = ch.stresses(w);
    SpecimenSummary {
        porosity: ch.porosity(w),
        stress_top: top,
        stress_bottom: bottom,
        stress_lateral: lateral,
        coordination: w.coordination(),
        radius: ch.radius(w),
        height: ch.height(w),
        from_checkpoint: false,
        wall_seconds: 0.0,
        steps: 0,
    }
}

/// What the phases share: the preset, the run's options, the world and its chamber, and the
/// steps taken so far (loaded states take none).
struct Run<'p> {
    p: &'p Preset,
    opts: &'p RunOptions,
    w: World,
    ch: ChamberWalls,
    steps: u64,
}

impl Run<'_> {
    /// The checkpoint key of `kind`'s state, if the run keeps checkpoints.
    fn key(&self, kind: Kind) -> Option<Key> {
        self.opts
            .checkpoint_dir
            .as_deref()
            .map(|dir| Key::new(kind, self.p, dir))
    }
}

/// Run the phases into `summary`; `cut` gets the reason when a sequence stops short of its
/// blows without a failure (the tip too close to the base plate).
fn run_phases(
    p: &Preset,
    opts: &RunOptions,
    d: &mut Driver,
    summary: &mut Summary,
    cut: &mut Option<String>,
) -> Result<(), Stop> {
    let (w, ch, final_radii) = scene::specimen_world(p).map_err(|e| Stop::Failed(e.to_string()))?;
    summary.particles = w.len();
    d.log(format!(
        "{} particles in a {:.3} m × {:.3} m chamber",
        w.len(),
        p.chamber.diameter,
        p.chamber.height
    ));
    let mut run = Run {
        p,
        opts,
        w,
        ch,
        steps: 0,
    };
    if let Some(dir) = &opts.checkpoint_dir {
        let removed = remove_stale_temporaries(dir, STALE_TEMPORARY_AGE);
        if !removed.is_empty() {
            d.log(format!(
                "removed {} temporary file(s) that killed writes left in {} (older than {} s)",
                removed.len(),
                dir.display(),
                STALE_TEMPORARY_AGE.as_secs()
            ));
        }
    }
    specimen_phase(&mut run, d, summary, &final_radii)?;
    let Some(rod) = &p.rod else {
        return Ok(());
    };
    let push = install_phase(&mut run, d, summary, rod)?;
    let Some(blow_p) = &p.blow else {
        return Ok(());
    };
    let seating_sink = if blow_p.seating {
        seating_phase(&mut run, d, summary)?
    } else {
        0.0
    };
    blow_phases(
        &mut run,
        d,
        summary,
        cut,
        blow_p,
        seating_sink,
        push.final_mean,
    )
}

/// The specimen: from its checkpoint, or prepared and saved.
fn specimen_phase(
    run: &mut Run,
    d: &mut Driver,
    summary: &mut Summary,
    final_radii: &[f64],
) -> Result<(), Stop> {
    let p = run.p;
    let key = run.key(Kind::Specimen);
    let loaded = try_restore(&mut run.w, d, key.as_ref()).is_some();
    let t = Instant::now();
    let mut prepare_steps = 0;
    if !loaded {
        run.w.law.friction = p.specimen.prep_friction;
        let s0 = run.w.step_count;
        phases::prepare(&mut run.w, &run.ch, final_radii, p, d)?;
        prepare_steps = run.w.step_count - s0;
        run.steps += prepare_steps;
        store(&mut run.w, d, key.as_ref(), String::new());
    }
    let (w, ch) = (&mut run.w, &mut run.ch);
    w.law.friction = p.sand.friction;
    ch.update_areas(w);
    summary.specimen = specimen_info(w, ch);
    summary.specimen.from_checkpoint = loaded;
    summary.specimen.wall_seconds = t.elapsed().as_secs_f64();
    summary.specimen.steps = prepare_steps;
    summary.run.dt = w.dt;
    d.log(format!(
        "specimen: porosity {:.4}, stresses (top, bottom, lateral) {:.0} / {:.0} / {:.0} Pa, coordination {:.2}",
        summary.specimen.porosity,
        summary.specimen.stress_top,
        summary.specimen.stress_bottom,
        summary.specimen.stress_lateral,
        summary.specimen.coordination
    ));
    summary.run.steps = run.steps;
    Ok(())
}

/// The installation: the rod's tip starts flush with the top wall, sealing the hole, and is
/// pushed to depth; from its checkpoint (with the push's figures) or run and saved.
fn install_phase(
    run: &mut Run,
    d: &mut Driver,
    summary: &mut Summary,
    rod: &RodSpec,
) -> Result<phases::PushForce, Stop> {
    let p = run.p;
    run.ch.open_hole(&mut run.w, rod.diameter / 2.0);
    let start_tip = run.ch.z_top(&run.w);
    run.w.set_rod(scene::rod_part(p, start_tip));
    let key = run.key(Kind::Installed);
    let info = try_restore(&mut run.w, d, key.as_ref());
    let loaded = info.is_some();
    // Wall areas follow the walls a restored state moved.
    run.ch.update_areas(&mut run.w);
    let t = Instant::now();
    // The push's figures travel with the installed state, so a summary reads the same
    // whether or not the state was loaded.
    let mut push: phases::PushForce = info
        .and_then(|i| serde_json::from_str(&i).ok())
        .unwrap_or_default();
    let mut install_steps = 0;
    if !loaded {
        let s0 = run.w.step_count;
        push = phases::install(&mut run.w, &run.ch, p, d)?;
        install_steps = run.w.step_count - s0;
        log_push(d, p, rod, &push);
        run.steps += install_steps;
        store(
            &mut run.w,
            d,
            key.as_ref(),
            serde_json::to_string(&push).unwrap_or_default(),
        );
    }
    let (tip_z, soil) = run
        .w
        .rod
        .as_ref()
        .map(|r| (r.tip_z, r.soil_force))
        .unwrap_or_default();
    summary.install = Some(InstallSummary {
        tip_z,
        depth: run.ch.z_top(&run.w) - tip_z,
        soil_force: soil,
        push_force_max: push.max,
        push_force_final: push.final_mean,
        refusal_depth: push.refusal_depth,
        max_overlap: Some(push.max_overlap),
        density_scale: p.numerics.install_density_scale,
        from_checkpoint: loaded,
        wall_seconds: t.elapsed().as_secs_f64(),
        steps: install_steps,
    });
    summary.run.steps = run.steps;
    Ok(push)
}

fn log_push(d: &mut Driver, p: &Preset, rod: &RodSpec, push: &phases::PushForce) {
    d.log(format!(
        "push resistance: max {:.0} N, last quarter {:.0} N (rod weight at l = {} m: {:.0} N)",
        push.max,
        push.final_mean,
        rod.length,
        rod.mass() * p.gravity.acceleration
    ));
    d.log(format!(
        "push: largest contact overlap {:.3} of the smaller radius (install.overlap_cap {}; the blows run under numerics.overlap_cap {})",
        push.max_overlap,
        p.install_overlap_cap(),
        p.numerics.overlap_cap
    ));
    if let Some(z) = push.refusal_depth {
        d.log(format!(
            "refusal: the push resistance reached the push capacity {:.0} N (install.max_force; by default the peak hammer force at η_d = 1) at a tip depth of {z:.4} m, short of install.depth; the blows start from there",
            p.push_limit()
        ));
    }
}

/// Seating: the rod sinks under its weight to rest; from its checkpoint (every η_d of a rod
/// length seats alike) or run and saved. Returns the sink, m.
fn seating_phase(run: &mut Run, d: &mut Driver, summary: &mut Summary) -> Result<f64, Stop> {
    let p = run.p;
    let key = run.key(Kind::Seated);
    let info = try_restore(&mut run.w, d, key.as_ref());
    run.ch.update_areas(&mut run.w);
    let restored = info
        .and_then(|i| serde_json::from_str::<SeatingSummary>(&i).ok())
        .map(|s| SeatingSummary {
            from_checkpoint: true,
            wall_seconds: 0.0,
            ..s
        });
    let mut seat = match restored {
        Some(s) => {
            d.log(format!(
                "seating: the rod sank {:.3} mm under its weight (from the checkpoint)",
                s.sink * 1e3
            ));
            s
        }
        None => {
            let s0 = run.w.step_count;
            let s = phases::seat(&mut run.w, &run.ch, &p.seating_inputs(), d)?;
            run.steps += run.w.step_count - s0;
            store(
                &mut run.w,
                d,
                key.as_ref(),
                serde_json::to_string(&s).unwrap_or_default(),
            );
            s
        }
    };
    summary.run.steps = run.steps;
    if let Some(duration) = run.opts.equilibrium_check {
        let c = phases::equilibrium_check(&run.w, &run.ch, p, duration)?;
        d.log(format!(
            "pre-blow equilibrium, every wall and the rod held for {:.1} ms at damping {}: stresses {:.1} / {:.1} / {:.1} → {:.1} / {:.1} / {:.1} kPa, largest change {:.2} %",
            c.duration * 1e3,
            p.damping.blow,
            c.start[0] / 1e3,
            c.start[1] / 1e3,
            c.start[2] / 1e3,
            c.end[0] / 1e3,
            c.end[1] / 1e3,
            c.end[2] / 1e3,
            c.max_relative_change * 100.0
        ));
        seat.equilibrium = Some(c);
    }
    let sink = seat.sink;
    summary.seating = Some(seat);
    Ok(sink)
}

/// The blows of the sequence, each from the previous one at rest, until `blow.count` or the
/// tip closer to the base plate than `blow.min_clearance` (the reason goes to `cut`).
#[allow(clippy::too_many_arguments)]
fn blow_phases(
    run: &mut Run,
    d: &mut Driver,
    summary: &mut Summary,
    cut: &mut Option<String>,
    blow_p: &Blow,
    seating_sink: f64,
    push_resistance: f64,
) -> Result<(), Stop> {
    let p = run.p;
    for k in 1..=blow_p.count {
        let s0 = run.w.step_count;
        let r = phases::blow(&mut run.w, &run.ch, p, k, d);
        d.closing_frame(&run.w, &run.ch);
        run.steps += run.w.step_count - s0;
        summary.run.steps = run.steps;
        summary.run.dt = run.w.dt;
        let attach = |mut res: BlowResult| {
            res.seating_sink = seating_sink;
            res.push_resistance = push_resistance;
            res
        };
        match r.map(attach) {
            Ok(res) => {
                if res.end == BlowEnd::MaxDuration {
                    d.log(format!(
                        "blow {k}: the rod was still moving at {:.2} mm/s when blow.max_duration = {} s stopped it (deepest {:.2} mm): Δρ had not settled",
                        res.end_velocity * 1e3,
                        blow_p.max_duration,
                        res.penetration_peak * 1e3
                    ));
                }
                d.emit(SimEvent::BlowDone(Box::new(res.clone())));
                let clearance = res.clearance;
                summary.blows.push(res);
                let min = p.min_clearance();
                if clearance < min {
                    let why = format!(
                        "blow {k} left the tip {:.1} mm above the base plate, closer than blow.min_clearance = {:.1} mm: the sequence stops after {k} of {} blows and is left out of the case's statistics",
                        clearance * 1e3,
                        min * 1e3,
                        blow_p.count
                    );
                    d.log(why.clone());
                    *cut = Some(why);
                    break;
                }
            }
            Err(e) => {
                let (stop, partial) = *e;
                if let Some(res) = partial {
                    summary.blows.push(attach(res));
                }
                return Err(stop);
            }
        }
    }
    Ok(())
}
