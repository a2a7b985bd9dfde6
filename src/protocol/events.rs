//! Typed events the physics run emits, and the sink trait its front ends implement.
//!
//! The core knows nothing of terminals, files or rerun: the runner calls every
//! [`EventSink`] with [`SimEvent`]s in order. The TUI forwards them over a channel, the
//! recorder logs them from its own thread, the results writer serialises the summary.
//! Particle frames are built only when some sink asks for them ([`EventSink::frames`]).

pub use crate::protocol::measures::{BlowEnd, BlowResult, Ledger};
use serde::{Deserialize, Serialize};
use std::sync::Arc;

/// The phases of a run, in order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Phase {
    /// Placing particles and radius expansion.
    Expand,
    /// Isotropic compression to the initial stress at reduced friction.
    Compress,
    /// Friction reset and stress ramp to the confinement.
    Confine,
    /// Rod push, pull-back and equilibrium.
    Install,
    /// The rod, freed, sinks under its own weight until at rest (before the first blow).
    Seating,
    /// Blow number k (1-based).
    Blow(u32),
}

impl Phase {
    /// Human name, e.g. "blow 2".
    pub fn label(&self) -> String {
        match self {
            Phase::Expand => "radius expansion".into(),
            Phase::Compress => "compression".into(),
            Phase::Confine => "confinement".into(),
            Phase::Install => "installation".into(),
            Phase::Seating => "seating".into(),
            Phase::Blow(k) => format!("blow {k}"),
        }
    }
}

/// Progress of the whole run, sent a few times per second at most.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Progress {
    pub phase: Phase,
    /// Fraction of the whole run done, 0..1 (an estimate for quasi-static stages).
    pub fraction: f64,
    /// Estimated wall seconds left, if known.
    pub eta_seconds: Option<f64>,
    /// Recent throughput, particle-steps per wall second.
    pub particle_steps_per_second: f64,
    /// Steps done in the whole run.
    pub step: u64,
    /// Sim time in the whole run, s.
    pub sim_time: f64,
    /// Current time step, s.
    pub dt: f64,
    /// Wall stresses (top, bottom, lateral), Pa.
    pub wall_stress: [f64; 3],
    /// Mean unbalanced-force ratio.
    pub unbalanced: f64,
}

/// One time-series sample of a blow (every few steps).
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Default)]
pub struct BlowSample {
    /// Blow number, 1-based.
    pub blow: u32,
    /// Time since the blow started, s.
    pub t: f64,
    /// Sim time in the whole run, s.
    pub sim_time: f64,
    /// Driving force, N (downwards positive).
    pub f_drv: f64,
    /// Soil resistance on the rod, N (upwards positive).
    pub f_soil: f64,
    /// Rod velocity, m/s (downwards positive).
    pub velocity: f64,
    /// Tip penetration since the blow started, m (downwards positive).
    pub penetration: f64,
    /// Running energies of this blow, J.
    pub w_h: f64,
    pub u_r: f64,
    pub e_blow: f64,
    pub ledger: Ledger,
    /// Mean unbalanced-force ratio of the packing (the rest criterion's second half).
    pub unbalanced: f64,
    /// In the settling stage (after t_switch), not the dynamic one.
    #[serde(default)]
    pub settling: bool,
    /// Force (compression) and velocity (down) at the rod's top, N and m/s: F_drv and the
    /// rod's velocity for the rigid rod, the bar's top under `wave`.
    #[serde(default)]
    pub f_top: f64,
    #[serde(default)]
    pub v_top: f64,
}

/// A wall as the front ends draw it, in the chamber's frame (z up, the rod on the axis).
/// A new wall shape adds a variant here, and each front end's `match` on it (the compiler
/// names them) draws it.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
pub enum WallOutline {
    /// A horizontal plate at height `z` out to `radius`, with a hole of `hole` around the
    /// axis (0: none).
    Plate { z: f64, radius: f64, hole: f64 },
    /// A cylinder of `radius` around the axis from `z_bottom` to `z_top`.
    Tube {
        radius: f64,
        z_bottom: f64,
        z_top: f64,
    },
}

impl WallOutline {
    /// Its outer radius and the heights it spans, m.
    pub fn extent(&self) -> (f64, f64, f64) {
        match *self {
            WallOutline::Plate { z, radius, .. } => (radius, z, z),
            WallOutline::Tube {
                radius,
                z_bottom,
                z_top,
            } => (radius, z_bottom, z_top),
        }
    }

    /// The radius of its hole around the axis, m (0: none).
    pub fn hole(&self) -> f64 {
        match *self {
            WallOutline::Plate { hole, .. } => hole,
            WallOutline::Tube { .. } => 0.0,
        }
    }

    /// Whether it differs from `other` by more than `eps` anywhere (or is another kind).
    fn moved(&self, other: &WallOutline, eps: f64) -> bool {
        let ((ra, za, ta), (rb, zb, tb)) = (self.extent(), other.extent());
        std::mem::discriminant(self) != std::mem::discriminant(other)
            || [(ra, rb), (za, zb), (ta, tb), (self.hole(), other.hole())]
                .iter()
                .any(|(a, b)| (a - b).abs() > eps)
    }
}

/// Geometry a frame needs to draw the chamber and the rod.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Geometry {
    /// The walls, in the world's order (the chamber's: bottom plate, top plate, lateral
    /// wall).
    pub walls: Vec<WallOutline>,
    /// Rod tip height and outside radius, m (None without a rod).
    pub rod: Option<(f64, f64)>,
}

impl Geometry {
    /// The calibration chamber of inner radius `radius` between plates at `z_bottom` and
    /// `z_top`, the top one with a hole of `hole` for the rod, in the world's order of walls.
    pub fn chamber(
        radius: f64,
        z_bottom: f64,
        z_top: f64,
        hole: f64,
        rod: Option<(f64, f64)>,
    ) -> Geometry {
        Geometry {
            walls: vec![
                WallOutline::Plate {
                    z: z_bottom,
                    radius,
                    hole: 0.0,
                },
                WallOutline::Plate {
                    z: z_top,
                    radius,
                    hole,
                },
                WallOutline::Tube {
                    radius,
                    z_bottom,
                    z_top,
                },
            ],
            rod,
        }
    }

    /// The largest radius of any wall, m (what a view must span across).
    pub fn radius(&self) -> f64 {
        self.walls.iter().map(|w| w.extent().0).fold(0.0, f64::max)
    }

    /// The lowest height any wall reaches, m.
    pub fn z_bottom(&self) -> f64 {
        let low = self.walls.iter().map(|w| w.extent().1);
        low.fold(f64::INFINITY, f64::min)
    }

    /// The highest height any wall reaches, m.
    pub fn z_top(&self) -> f64 {
        let high = self.walls.iter().map(|w| w.extent().2);
        high.fold(f64::NEG_INFINITY, f64::max)
    }

    /// Whether a wall or the rod moved by more than `eps` (or the rod appeared or went).
    pub fn moved(&self, other: &Geometry, eps: f64) -> bool {
        let rod = match (self.rod, other.rod) {
            (Some((ta, ra)), Some((tb, rb))) => (ta - tb).abs() > eps || (ra - rb).abs() > eps,
            (None, None) => false,
            _ => true,
        };
        rod || self.walls.len() != other.walls.len()
            || self
                .walls
                .iter()
                .zip(&other.walls)
                .any(|(a, b)| a.moved(b, eps))
    }
}

/// The particles at one step, for drawing and for ParaView frames (f32: it is for display
/// only). Named apart from `ratatui::Frame`, the terminal frame the TUI draws into.
#[derive(Debug, Clone, PartialEq)]
pub struct Snapshot {
    pub step: u64,
    pub sim_time: f64,
    /// Blow number if inside a blow.
    pub blow: Option<u32>,
    /// Particle ids (index when the world was made; stable across frames of a run, also when
    /// a blow renumbers the slots).
    pub ids: Arc<Vec<u32>>,
    pub positions: Vec<[f32; 3]>,
    /// Radii of `ids`, m (same every frame unless the radii change, e.g. in expansion).
    pub radii: Arc<Vec<f32>>,
    /// Speed, m/s, or displacement since the blow started, m, as the request chose.
    pub scalars: Vec<f32>,
    /// Velocities of `ids`, m/s, when the request asked for vectors.
    pub velocities: Option<Vec<[f32; 3]>>,
    /// Displacements of `ids` since the blow started, m (zero outside a blow), when the
    /// request asked for vectors.
    pub displacements: Option<Vec<[f32; 3]>>,
    pub geometry: Geometry,
    /// The hammer and rod bars under `driving.model = "wave"` (None for the rigid rod).
    pub bars: Option<BarsFrame>,
}

/// The bars at one frame: the rod's axial force along its length and the hammer's gap.
#[derive(Debug, Clone, PartialEq)]
pub struct BarsFrame {
    /// Cell length, m: cell k's centre is (k + ½)·dx below the rod's top.
    pub dx: f64,
    /// Axial force at each rod cell's centre, compression positive, top first, N.
    pub rod_force: Vec<f32>,
    /// Gap between the hammer and the anvil, m (0 in contact).
    pub hammer_gap: f64,
}

/// Which particles a frame holds, and how often frames come.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SnapshotRequest {
    /// A frame every this many steps.
    pub every_steps: u64,
    /// Or, if > 0, every this much sim time, s.
    pub every_sim_time: f64,
    pub subset: Subset,
    /// Half-width of a slice or radius around the axis, m.
    pub subset_width: f64,
    pub color_by: ColorBy,
    /// Also velocity and displacement vectors ([`Snapshot::velocities`],
    /// [`Snapshot::displacements`]); off, they are not built.
    pub vectors: bool,
}

impl SnapshotRequest {
    /// One request that serves both: the finer cadence, the wider subset (every particle
    /// when the two differ in kind), vectors if either wants them, and `self`'s colour.
    /// A sink may thus get more particles or frames than it asked for, never fewer.
    pub fn merge(self, other: SnapshotRequest) -> SnapshotRequest {
        let (subset, subset_width) = if self.subset == other.subset {
            (self.subset, self.subset_width.max(other.subset_width))
        } else {
            (Subset::All, self.subset_width)
        };
        SnapshotRequest {
            every_steps: self.every_steps.min(other.every_steps),
            every_sim_time: self.every_sim_time.min(other.every_sim_time),
            subset,
            subset_width,
            color_by: self.color_by,
            vectors: self.vectors || other.vectors,
        }
    }
}

/// Everything the run says, in order.
#[derive(Debug, Clone)]
pub enum SimEvent {
    /// A phase starts.
    PhaseStarted {
        phase: Phase,
        sim_time: f64,
    },
    /// A phase ends, with a one-line description of its outcome.
    PhaseEnded {
        phase: Phase,
        sim_time: f64,
        note: String,
    },
    Progress(Progress),
    Sample(BlowSample),
    Snapshot(Arc<Snapshot>),
    BlowDone(Box<BlowResult>),
    /// A line for a log pane.
    Log(String),
    /// The run ended (finished, cancelled or failed); the summary is complete.
    Finished(Box<crate::protocol::summary::Summary>),
}

/// A consumer of events. Called on the engine thread: keep it cheap (forward to a channel).
pub trait EventSink: Send {
    fn event(&mut self, event: &SimEvent);
    /// Particle frames this sink wants; `None` (the default) means none are built for it.
    fn frames(&self) -> Option<SnapshotRequest> {
        None
    }
}

/// A sink that forwards every event to a channel (for the TUI).
pub struct ChannelSink {
    pub sender: std::sync::mpsc::Sender<SimEvent>,
    pub frames: Option<SnapshotRequest>,
}

impl EventSink for ChannelSink {
    fn event(&mut self, event: &SimEvent) {
        // A closed channel means the UI is gone; the run is cancelled through Command.
        let _ = self.sender.send(event.clone());
    }
    fn frames(&self) -> Option<SnapshotRequest> {
        self.frames
    }
}

/// Commands from a front end to a running engine.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Command {
    Pause,
    Resume,
    Cancel,
}

/// Which particles a recording frame holds.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Default)]
#[serde(rename_all = "snake_case")]
pub enum Subset {
    #[default]
    All,
    /// Particles within `subset_width` of the x = 0 plane.
    Slice,
    /// Particles within `subset_width` of the rod axis.
    NearRod,
}

/// How particles are coloured in a recording.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Default)]
#[serde(rename_all = "snake_case")]
pub enum ColorBy {
    #[default]
    Speed,
    Displacement,
}
