//! The numerical settings of each stage of a run, chosen from the preset in one place: the
//! phases put the world into them and `--explain` prints them, so the two cannot disagree.

use crate::model::preset::{BlowWalls, DrivingModel, Preset, SeatingInputs};
use crate::model::scene::ChamberWalls;
use crate::sim::World;

/// A stage of a run, in the order the stages run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stage {
    /// Radius expansion, compression and the confinement ramp.
    Preparation,
    /// The push to depth, the pull-back and the hold.
    Installation,
    /// The rod sinking under its weight before the first blow.
    Seating,
    /// A blow from its start to the switch.
    Dynamic,
    /// A blow from the switch to rest.
    Settling,
}

impl Stage {
    /// Every stage, in the order they run.
    pub const ALL: [Stage; 5] = [
        Stage::Preparation,
        Stage::Installation,
        Stage::Seating,
        Stage::Dynamic,
        Stage::Settling,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Stage::Preparation => "preparation",
            Stage::Installation => "installation",
            Stage::Seating => "seating",
            Stage::Dynamic => "blow, dynamic",
            Stage::Settling => "blow, settling",
        }
    }
}

/// What the chamber's walls do in a stage.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StageWalls {
    /// Fixed while the radii grow, then servo-controlled to each sub-stage's target.
    Preparation,
    /// Every wall servo-controlled to `target`, Pa; `response` a fixed time constant, s, where
    /// given (else the chamber's per-step relaxation).
    Servo { target: f64, response: Option<f64> },
    /// As `blow.walls` says, the servos to `target` with their response fixed in sim time
    /// (`response`, else Δt_R of the state) and a speed cap of [`BLOW_WALL_STEP`] of the
    /// smallest radius per step.
    Blow {
        walls: BlowWalls,
        target: f64,
        response: Option<f64>,
    },
    /// As the dynamic stage left them.
    AsBefore,
}

/// How far a servo wall may move in one step of seating or a blow, as a fraction of the
/// smallest radius (ten times the quasi-static phases' cap, and no cap in m/s).
pub const BLOW_WALL_STEP: f64 = 2e-3;

/// What the rod does in a stage.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StageRod {
    /// No rod yet.
    Absent,
    /// Driven at a set velocity (the push, the pull-back, the hold).
    Velocity,
    /// A free rigid body under its weight and the stage's force, with local damping α on its
    /// net force and its inertial mass scaled by `inertia` (weight kept).
    Rigid { damping: f64, inertia: f64 },
    /// Hammer and rod as elastic bars with the bars' damping α (`driving.model = "wave"`).
    Bars { damping: f64 },
}

/// The settings a stage runs under.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StageSettings {
    pub stage: Stage,
    /// f of Δt = f·min(Δt_R, 2√(m_min/k_max)).
    pub dt_fraction: f64,
    pub density_scale: f64,
    /// Local damping α on the particles.
    pub damping: f64,
    /// The largest contact overlap, of the smaller radius, before the run stops.
    pub overlap_cap: f64,
    pub walls: StageWalls,
    pub rod: StageRod,
}

impl StageSettings {
    /// The settings of `stage` for `p`; `None` where `p` has no such stage.
    pub fn of(p: &Preset, stage: Stage) -> Option<StageSettings> {
        let n = &p.numerics;
        match stage {
            Stage::Preparation => Some(StageSettings {
                stage,
                dt_fraction: n.dt_fraction,
                density_scale: n.density_scale,
                damping: p.damping.prepare,
                overlap_cap: n.overlap_cap,
                walls: StageWalls::Preparation,
                rod: StageRod::Absent,
            }),
            Stage::Installation => {
                let (_, inst) = (p.rod.as_ref()?, p.install.as_ref()?);
                Some(StageSettings {
                    stage,
                    dt_fraction: n.install_fraction(),
                    density_scale: n.install_density_scale,
                    damping: p.damping.prepare,
                    overlap_cap: p.install_overlap_cap(),
                    walls: StageWalls::Servo {
                        target: p.specimen.confinement,
                        response: inst.servo_response,
                    },
                    rod: StageRod::Velocity,
                })
            }
            Stage::Seating => {
                p.rod.as_ref()?;
                let b = p.blow.as_ref()?;
                b.seating
                    .then(|| Self::seating(&p.seating_inputs(), n.overlap_cap))
            }
            Stage::Dynamic | Stage::Settling => {
                let (b, _, _) = (p.blow.as_ref()?, p.hammer.as_ref()?, p.rod.as_ref()?);
                let wave = p.driving.model == DrivingModel::Wave;
                let dynamic = stage == Stage::Dynamic;
                let damping = if dynamic {
                    p.damping.blow
                } else {
                    p.damping.settle()
                };
                let rod_damping = if dynamic { 0.0 } else { p.damping.settle() };
                Some(StageSettings {
                    stage,
                    dt_fraction: if dynamic {
                        n.blow_fraction()
                    } else {
                        n.settle_fraction()
                    },
                    density_scale: 1.0,
                    damping,
                    overlap_cap: b.overlap_cap(n),
                    walls: if dynamic {
                        StageWalls::Blow {
                            walls: b.walls,
                            target: p.specimen.confinement,
                            response: b.servo_response,
                        }
                    } else {
                        StageWalls::AsBefore
                    },
                    rod: match (wave, dynamic) {
                        (true, _) => StageRod::Bars {
                            damping: rod_damping,
                        },
                        (false, true) => StageRod::Rigid {
                            damping: 0.0,
                            inertia: 1.0,
                        },
                        (false, false) => StageRod::Rigid {
                            damping: rod_damping,
                            inertia: n.settle_rod_inertia.unwrap_or(1.0),
                        },
                    },
                })
            }
        }
    }

    /// Seating's settings from what seating reads (its checkpoint key) and the general
    /// overlap cap the installation hands over.
    pub fn seating(s: &SeatingInputs, overlap_cap: f64) -> StageSettings {
        StageSettings {
            stage: Stage::Seating,
            dt_fraction: s.dt_fraction,
            density_scale: 1.0,
            damping: s.settle,
            overlap_cap,
            walls: StageWalls::Blow {
                walls: s.walls,
                target: s.confinement,
                response: s.servo_response,
            },
            rod: StageRod::Rigid {
                damping: s.settle,
                inertia: 1.0,
            },
        }
    }

    /// Start a stage from a state: Δt from the fraction and the density scale, the particles'
    /// damping, the overlap cap and the walls. The settling stage continues the dynamic
    /// stage's state: it changes the fraction (Δt follows at the next step) and the damping
    /// only. The rod is the phase's to set, from [`StageSettings::rod`].
    pub fn enter(&self, w: &mut World, ch: &ChamberWalls) {
        w.params.dt_fraction = self.dt_fraction;
        if self.stage != Stage::Settling {
            w.set_density_scale(self.density_scale);
        }
        w.params.damping = self.damping;
        w.params.overlap_cap = self.overlap_cap;
        match self.walls {
            StageWalls::Preparation => ch.set_servo(w, None),
            StageWalls::Servo { target, response } => {
                ch.set_servo(w, Some(target));
                if let Some(tau) = response {
                    ch.set_servo_response(w, tau);
                }
            }
            StageWalls::Blow {
                walls,
                target,
                response,
            } => blow_walls(w, ch, target, walls, response),
            StageWalls::AsBefore => {}
        }
    }

    /// The rod's local damping α in this stage (0 where it has none).
    pub fn rod_damping(&self) -> f64 {
        match self.rod {
            StageRod::Rigid { damping, .. } | StageRod::Bars { damping } => damping,
            StageRod::Absent | StageRod::Velocity => 0.0,
        }
    }
}

/// Walls from seating on, as `blow.walls` says, with the servo's response fixed in sim time
/// (so that Δρ does not depend on Δt); `target` is the servo's stress, Pa. Call after Δt is
/// set: the servo's speed cap follows it.
fn blow_walls(
    w: &mut World,
    ch: &ChamberWalls,
    target: f64,
    walls: BlowWalls,
    servo_response: Option<f64>,
) {
    match walls {
        BlowWalls::Servo => ch.set_servo(w, Some(target)),
        BlowWalls::Held => ch.set_servo(w, None),
        BlowWalls::Lid => {
            ch.set_servo(w, Some(target));
            ch.hold(w, ch.top);
        }
    }
    let tau = servo_response.unwrap_or_else(|| w.rayleigh_dt());
    ch.set_servo_response(w, tau);
    // A servo wall in a blow follows a packing whose grains move at up to the rod's speed:
    // the quasi-static cap would hold it back and let its stress run above the target.
    let r_min = w.radii.iter().cloned().fold(f64::INFINITY, f64::min);
    let cap = BLOW_WALL_STEP * r_min / w.dt;
    for wall in &mut w.walls {
        if let Some(s) = &mut wall.servo {
            s.max_speed = cap;
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn shipped(name: &str, overrides: &[&str]) -> Preset {
        let text = crate::model::embedded::PRESETS
            .iter()
            .find(|(n, _)| *n == name)
            .map(|(_, t)| *t)
            .unwrap();
        let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
        Preset::from_toml_str(text, name, &o).unwrap()
    }

    fn stages(p: &Preset) -> Vec<StageSettings> {
        Stage::ALL
            .iter()
            .filter_map(|&s| StageSettings::of(p, s))
            .collect()
    }

    /// The rod-length preset's stages carry the fields it sets: each stage its own f and
    /// density scale, the installation's and the blows' overlap caps, the blows' walls.
    #[test]
    fn each_stage_reads_its_own_fields() {
        let p = shipped("paper-rod-length", &[]);
        let s = stages(&p);
        let names: Vec<_> = s.iter().map(|s| s.stage).collect();
        assert_eq!(names, Stage::ALL);
        let f: Vec<_> = s.iter().map(|s| s.dt_fraction).collect();
        assert_eq!(f, [0.2, 0.2, 0.4, 0.4, 0.8]);
        let scale: Vec<_> = s.iter().map(|s| s.density_scale).collect();
        assert_eq!(scale, [100.0, 10.0, 1.0, 1.0, 1.0]);
        let cap: Vec<_> = s.iter().map(|s| s.overlap_cap).collect();
        assert_eq!(cap, [0.1, 0.3, 0.1, 0.15, 0.15]);
        let alpha: Vec<_> = s.iter().map(|s| s.damping).collect();
        assert_eq!(
            alpha,
            [0.7, 0.7, p.damping.seat(), 0.05, p.damping.settle()]
        );
        assert!(matches!(
            s[3].walls,
            StageWalls::Blow {
                walls: BlowWalls::Lid,
                response: None,
                ..
            }
        ));
        assert_eq!(s[4].walls, StageWalls::AsBefore);
        assert_eq!(
            s[3].rod,
            StageRod::Rigid {
                damping: 0.0,
                inertia: 1.0
            }
        );
    }

    /// Under `wave` the blows drive bars, which take the settling damping after the switch;
    /// the lighter settling rod belongs to the rigid rod only.
    #[test]
    fn the_rod_follows_the_driving_model() {
        let rigid = shipped("quick", &["numerics.settle_rod_inertia=0.1"]);
        assert_eq!(
            StageSettings::of(&rigid, Stage::Settling).unwrap().rod,
            StageRod::Rigid {
                damping: rigid.damping.settle(),
                inertia: 0.1
            }
        );
        let wave = shipped("quick", &["driving.model=\"wave\""]);
        let settling = StageSettings::of(&wave, Stage::Settling).unwrap();
        assert_eq!(
            settling.rod,
            StageRod::Bars {
                damping: wave.damping.settle()
            }
        );
        assert_eq!(
            StageSettings::of(&wave, Stage::Dynamic).unwrap().rod,
            StageRod::Bars { damping: 0.0 }
        );
    }

    /// A stage the preset does not have is absent: no seating when `blow.seating = false`,
    /// and preparation alone without a rod.
    #[test]
    fn absent_stages_are_none() {
        let p = shipped("tiny", &["blow.seating=false"]);
        assert!(StageSettings::of(&p, Stage::Seating).is_none());
        assert!(StageSettings::of(&p, Stage::Dynamic).is_some());
        let mut bare = shipped("tiny", &[]);
        bare.rod = None;
        assert_eq!(
            stages(&bare).iter().map(|s| s.stage).collect::<Vec<_>>(),
            [Stage::Preparation]
        );
    }
}
