//! A scripted engine for tests and the `tui_fake` example (feature `testing`): plausible
//! phases, progress, samples, frames and blow results from the preset's values, with no
//! physics.

use super::engine::{spawn_run, Engine, RunRequest};
use super::event::Event;
use crate::model::preset::Preset;
use crate::protocol::events::{
    BlowEnd, BlowResult, BlowSample, Command, EventSink, Geometry, Ledger, Phase, Progress,
    SimEvent, Snapshot,
};
use crate::protocol::summary::Summary;
use std::sync::mpsc::{Receiver, Sender};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// A scripted engine: emits plausible phases, progress, samples, frames and blow results
/// from the preset's values, obeying Pause/Resume/Cancel like the runner.
#[derive(Debug, Clone)]
pub struct FakeEngine {
    /// Wall time between emitted samples/progress events (zero in tests).
    pub step_delay: Duration,
    /// Samples per blow.
    pub samples_per_blow: usize,
    /// Progress events per preparation phase.
    pub progress_per_phase: usize,
}

impl FakeEngine {
    /// As fast as possible (tests).
    pub fn instant() -> Self {
        FakeEngine {
            step_delay: Duration::ZERO,
            samples_per_blow: 50,
            progress_per_phase: 3,
        }
    }
    /// No delays and many samples: floods the UI channel (stress test).
    pub fn flood() -> Self {
        FakeEngine {
            step_delay: Duration::ZERO,
            samples_per_blow: 2_000_000,
            progress_per_phase: 100_000,
        }
    }
    /// Roughly a second per phase and per blow (manual testing).
    pub fn realtime() -> Self {
        FakeEngine {
            step_delay: Duration::from_millis(5),
            samples_per_blow: 400,
            progress_per_phase: 200,
        }
    }
}

impl Engine for FakeEngine {
    fn start(
        &mut self,
        request: RunRequest,
        events: Sender<Event>,
    ) -> anyhow::Result<Sender<Command>> {
        let me = self.clone();
        spawn_run(
            request,
            events,
            None,
            Box::new(move |preset, sinks, commands| {
                fake_run(&me, preset, sinks, &commands);
                Ok(())
            }),
        )
    }
}

/// Outcome of polling the command channel.
enum Flow {
    Go,
    Stop,
}

fn poll(commands: &Receiver<Command>) -> Flow {
    loop {
        match commands.try_recv() {
            Ok(Command::Pause) => loop {
                // Paused: block until told otherwise (a dropped sender counts as cancel).
                match commands.recv() {
                    Ok(Command::Resume) => break,
                    Ok(Command::Cancel) | Err(_) => return Flow::Stop,
                    Ok(Command::Pause) => {}
                }
            },
            Ok(Command::Resume) => {}
            Ok(Command::Cancel) => return Flow::Stop,
            Err(_) => return Flow::Go,
        }
    }
}

fn emit(sinks: &mut [Box<dyn EventSink>], ev: SimEvent) {
    for s in sinks.iter_mut() {
        s.event(&ev);
    }
}

/// The scripted run's clock and the geometry its frames draw.
struct FakeRun<'a> {
    cfg: &'a FakeEngine,
    preset: &'a Preset,
    started: Instant,
    want_frames: bool,
    total_units: usize,
    done_units: usize,
    step: u64,
    sim_time: f64,
    tip_z: f64,
    last_frame: Option<Instant>,
}

/// The fake's hammer: the normaliser m_h·g·h of the standard's 63.5 kg and 0.76 m.
const FAKE_MGH: f64 = 63.5 * 9.8 * 0.76;

/// The fake soil force's peak, N.
const FAKE_SOIL_PEAK: f64 = 1.0e5;

fn fake_run(
    cfg: &FakeEngine,
    preset: &Preset,
    sinks: &mut [Box<dyn EventSink>],
    commands: &Receiver<Command>,
) {
    let blows = preset.blow.as_ref().map_or(0, |b| b.count);
    let eta_d = preset.blow.as_ref().map_or(1.0, |b| b.eta_d);
    let mut summary = Summary {
        preset: preset.name.clone(),
        seed: preset.seed,
        threads: 1,
        particles: 600,
        ..Summary::default()
    };
    let mut run = FakeRun {
        cfg,
        preset,
        started: Instant::now(),
        want_frames: sinks.iter().any(|s| s.frames().is_some()),
        total_units: (4 * cfg.progress_per_phase + blows as usize * cfg.samples_per_blow).max(1),
        done_units: 0,
        step: 0,
        sim_time: 0.0,
        tip_z: preset.chamber.height - preset.install.as_ref().map_or(0.0, |i| i.depth),
        last_frame: None,
    };
    let cancelled = 'run: {
        for phase in [
            Phase::Expand,
            Phase::Compress,
            Phase::Confine,
            Phase::Install,
        ] {
            if phase == Phase::Install && preset.rod.is_none() {
                break;
            }
            if let Flow::Stop = run.preparation_phase(phase, sinks, commands) {
                break 'run true;
            }
        }
        emit(
            sinks,
            SimEvent::Log(format!("fake engine: {blows} blow(s), η_d = {eta_d}")),
        );
        for k in 1..=blows {
            match run.blow(k, eta_d, sinks, commands) {
                Some(result) => summary.blows.push(result),
                None => break 'run true,
            }
        }
        false
    };
    summary.run.cancelled = cancelled;
    summary.run.steps = run.step;
    summary.run.wall_seconds = run.started.elapsed().as_secs_f64();
    emit(sinks, SimEvent::Finished(Box::new(summary)));
}

impl FakeRun<'_> {
    fn fraction(&self) -> f64 {
        self.done_units as f64 / self.total_units as f64
    }

    /// One preparation phase: its progress events, ramping the wall stress.
    fn preparation_phase(
        &mut self,
        phase: Phase,
        sinks: &mut [Box<dyn EventSink>],
        commands: &Receiver<Command>,
    ) -> Flow {
        let sigma = self.preset.specimen.confinement;
        emit(
            sinks,
            SimEvent::PhaseStarted {
                phase,
                sim_time: self.sim_time,
            },
        );
        for _ in 0..self.cfg.progress_per_phase {
            if let Flow::Stop = poll(commands) {
                return Flow::Stop;
            }
            std::thread::sleep(self.cfg.step_delay);
            self.done_units += 1;
            self.step += 100;
            self.sim_time += 1e-4;
            let fraction = self.fraction();
            let elapsed = self.started.elapsed().as_secs_f64();
            emit(
                sinks,
                SimEvent::Progress(Progress {
                    phase,
                    fraction,
                    eta_seconds: (fraction > 0.0).then(|| elapsed * (1.0 - fraction) / fraction),
                    particle_steps_per_second: 600.0 * 100.0
                        / self.cfg.step_delay.as_secs_f64().max(1e-3),
                    step: self.step,
                    sim_time: self.sim_time,
                    dt: 1e-6,
                    wall_stress: [sigma * fraction.min(1.0); 3],
                    unbalanced: 0.01 / (1.0 + self.done_units as f64),
                }),
            );
        }
        emit(
            sinks,
            SimEvent::PhaseEnded {
                phase,
                sim_time: self.sim_time,
                note: format!("{} done (fake)", phase.label()),
            },
        );
        Flow::Go
    }

    /// Blow `k`: its samples, frames and progress, then its result; `None` if cancelled.
    fn blow(
        &mut self,
        k: u32,
        eta_d: f64,
        sinks: &mut [Box<dyn EventSink>],
        commands: &Receiver<Command>,
    ) -> Option<BlowResult> {
        let phase = Phase::Blow(k);
        emit(
            sinks,
            SimEvent::PhaseStarted {
                phase,
                sim_time: self.sim_time,
            },
        );
        let duration = 0.02;
        let pen_final = 0.01 * eta_d;
        let n = self.cfg.samples_per_blow.max(2);
        let mut last = BlowSample::default();
        for i in 0..n {
            if let Flow::Stop = poll(commands) {
                return None;
            }
            std::thread::sleep(self.cfg.step_delay);
            let s = i as f64 / (n - 1) as f64;
            last = fake_sample(k, s, duration, self.sim_time, eta_d, pen_final);
            emit(sinks, SimEvent::Sample(last));
            self.done_units += 1;
            self.step += 10;
            self.frame_if_due(k, &last, sinks);
            if i % 10 == 0 {
                let fraction = self.fraction();
                emit(
                    sinks,
                    SimEvent::Progress(Progress {
                        phase,
                        fraction,
                        eta_seconds: Some(
                            self.started.elapsed().as_secs_f64() * (1.0 - fraction) / fraction,
                        ),
                        particle_steps_per_second: 6.0e6,
                        step: self.step,
                        sim_time: last.sim_time,
                        dt: 1e-7,
                        wall_stress: [self.preset.specimen.confinement; 3],
                        unbalanced: 0.1 * last.f_soil / FAKE_SOIL_PEAK,
                    }),
                );
            }
        }
        self.sim_time += duration;
        self.tip_z -= pen_final;
        let result = self.result(k, eta_d, &last, n, duration, pen_final);
        emit(sinks, SimEvent::BlowDone(Box::new(result.clone())));
        emit(
            sinks,
            SimEvent::PhaseEnded {
                phase,
                sim_time: self.sim_time,
                note: format!("Δρ = {:.1} mm", pen_final * 1e3),
            },
        );
        Some(result)
    }

    /// Frames at most 20/s of wall time, like a modest recording cadence.
    fn frame_if_due(&mut self, k: u32, last: &BlowSample, sinks: &mut [Box<dyn EventSink>]) {
        let due = self
            .last_frame
            .is_none_or(|t| t.elapsed() >= Duration::from_millis(50));
        if !(self.want_frames && due) {
            return;
        }
        self.last_frame = Some(Instant::now());
        let p = self.preset;
        let rod_radius = p.rod.as_ref().map_or(0.0, |r| r.diameter / 2.0);
        emit(
            sinks,
            SimEvent::Snapshot(Arc::new(fake_frame(
                self.step,
                last.sim_time,
                k,
                p.chamber.diameter / 2.0,
                p.chamber.height,
                (self.tip_z - last.penetration, rod_radius),
                p.rod.is_some(),
            ))),
        );
    }

    /// Blow `k`'s result from its last sample.
    fn result(
        &self,
        k: u32,
        eta_d: f64,
        last: &BlowSample,
        n: usize,
        duration: f64,
        pen_final: f64,
    ) -> BlowResult {
        let rod = self.preset.rod.as_ref();
        let n_blows = 0.3 / pen_final;
        let er = last.e_blow / FAKE_MGH;
        BlowResult {
            blow: k,
            eta_d,
            rod_length: rod.map_or(0.0, |r| r.length),
            rod_mass: rod.map_or(0.0, |r| r.mass()),
            f_max: 2.0e5 * eta_d,
            t_max: 0.15 * duration,
            t_eq: duration,
            end: BlowEnd::Rest,
            w_h: last.w_h,
            u_r: last.u_r,
            e_blow: last.e_blow,
            er,
            penetration: pen_final,
            penetration_peak: 1.1 * pen_final,
            penetration_switch: 1.05 * pen_final,
            t_switch: Some(0.3 * duration),
            seating_sink: 0.0,
            e_blow_switch: last.e_blow,
            r_eff: Some(last.e_blow / pen_final),
            push_resistance: 0.0,
            walls: crate::model::preset::BlowWalls::Lid,
            end_velocity: 0.0,
            n: Some(n_blows),
            n60: Some(n_blows * er / 0.6),
            ledger: last.ledger,
            confinement: self.preset.specimen.confinement,
            steps: n as u64 * 10,
            rebuilds: n as u64,
            wall_seconds: 0.0,
            e_top: last.w_h,
            quake: 0.1 * pen_final,
            r_p: Some(2.0 * last.e_blow / (2.1 * pen_final)),
            clearance: self.tip_z,
            ..Default::default()
        }
    }
}

/// A blow's sample at `s` ∈ [0, 1] of its `duration`: a half-sine force pulse over the first
/// 30 % and a smooth settling penetration towards `pen_final`.
fn fake_sample(
    k: u32,
    s: f64,
    duration: f64,
    sim_time: f64,
    eta_d: f64,
    pen_final: f64,
) -> BlowSample {
    let t = s * duration;
    let pulse = if s < 0.3 {
        (s / 0.3 * std::f64::consts::PI).sin()
    } else {
        0.0
    };
    let settle = 1.0 - (-s * 8.0).exp();
    let w_h = FAKE_MGH * eta_d * settle;
    let u_r = 0.05 * FAKE_MGH * eta_d * settle;
    BlowSample {
        blow: k,
        t,
        sim_time: sim_time + t,
        f_drv: 2.0e5 * eta_d * pulse,
        f_soil: FAKE_SOIL_PEAK * pulse,
        velocity: 4.0 * eta_d * pulse * (1.0 - s),
        penetration: pen_final * settle,
        w_h,
        u_r,
        e_blow: w_h + u_r,
        ledger: Ledger {
            input: w_h + u_r,
            residual: 1e-3 * (w_h + u_r),
            ..Ledger::default()
        },
        unbalanced: 0.5 * (1.0 - s),
        settling: s > 0.3,
        f_top: 2.0e5 * eta_d * pulse,
        v_top: 4.0 * eta_d * pulse * (1.0 - s),
    }
}

/// A lattice of particles in the x = 0 slice, faster near the rod tip.
fn fake_frame(
    step: u64,
    sim_time: f64,
    blow: u32,
    radius: f64,
    height: f64,
    rod: (f64, f64),
    with_rod: bool,
) -> Snapshot {
    let r = 0.0083f32;
    let mut positions = Vec::new();
    let mut scalars = Vec::new();
    let d = 2.0 * f64::from(r);
    let mut z = d / 2.0;
    let mut row = 0;
    while z < height - d / 2.0 {
        let mut y = -radius + d / 2.0 + if row % 2 == 1 { d / 2.0 } else { 0.0 };
        while y < radius - d / 2.0 {
            let inside_rod = with_rod && y.abs() < rod.1 + d / 2.0 && z > rod.0;
            if !inside_rod {
                positions.push([0.0, y as f32, z as f32]);
                let dist = (y * y + (z - rod.0) * (z - rod.0)).sqrt();
                scalars.push((0.5 / (1.0 + 20.0 * dist)) as f32);
            }
            y += d;
        }
        z += d * 0.87;
        row += 1;
    }
    let count = positions.len();
    Snapshot {
        step,
        sim_time,
        blow: Some(blow),
        ids: Arc::new((0..count as u32).collect()),
        positions,
        radii: Arc::new(vec![r; count]),
        scalars,
        velocities: None,
        displacements: None,
        bars: None,
        geometry: Geometry::chamber(
            radius,
            0.0,
            height,
            if with_rod { rod.1 } else { 0.0 },
            with_rod.then_some(rod),
        ),
    }
}
