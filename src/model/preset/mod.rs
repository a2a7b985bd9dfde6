//! Presets: the TOML description of a scene, with the canonical dotted names of
//! `model.md` §10, SI units, and validation that names the field, the reason and the value.
//!
//! A section maps onto a scene part: an absent `[rod]` means no rod, no installation and
//! no blow; an absent `[blow]` means specimen (and installation) only. Inside a present
//! section every missing field takes the model default.

use serde::{Deserialize, Serialize};
use std::fmt;

pub use crate::protocol::events::{ColorBy, Subset};
pub use crate::protocol::measures::{BlowWalls, DrivingModel};

mod keys;
pub use keys::{Rest, SeatingInputs};
mod load;
mod validate;

/// One bad field: its dotted name, why it is bad, and the value given.
#[derive(Debug, Clone, PartialEq)]
pub struct FieldError {
    pub field: String,
    pub message: String,
}

impl fmt::Display for FieldError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} {}", self.field, self.message)
    }
}

/// Why a preset could not be used. Every variant names the file (or `--set`) it came from.
#[derive(Debug, thiserror::Error)]
pub enum PresetError {
    #[error("{path}: cannot read: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    #[error("{path}: {message}")]
    Syntax { path: String, message: String },
    #[error("{path}: invalid preset:\n{}", list(.errors))]
    Invalid {
        path: String,
        errors: Vec<FieldError>,
    },
}

fn list(errors: &[FieldError]) -> String {
    errors
        .iter()
        .map(|e| format!("  - {e}"))
        .collect::<Vec<_>>()
        .join("\n")
}

impl PresetError {
    /// The dotted names of the bad fields (empty for I/O and syntax errors).
    pub fn fields(&self) -> Vec<&str> {
        match self {
            PresetError::Invalid { errors, .. } => {
                errors.iter().map(|e| e.field.as_str()).collect()
            }
            _ => Vec::new(),
        }
    }
}

/// A whole scene. Field docs give units and the model default.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Preset {
    /// Short name, used for the default output folder `results/<name>/`.
    pub name: String,
    /// One line shown in the TUI's preset picker.
    #[serde(default)]
    pub description: String,
    /// RNG seed for grading sampling and placement (default: 1).
    #[serde(default = "d_seed")]
    pub seed: u64,
    #[serde(default)]
    pub sand: Sand,
    #[serde(default)]
    pub chamber: Chamber,
    #[serde(default)]
    pub specimen: Specimen,
    #[serde(default)]
    pub numerics: Numerics,
    #[serde(default)]
    pub damping: Damping,
    #[serde(default)]
    pub gravity: Gravity,
    /// The rod (absent: specimen only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rod: Option<RodSpec>,
    /// Installation of the rod (needed with a rod).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub install: Option<Install>,
    /// The hammer that defines the driving force (needed with a blow).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hammer: Option<Hammer>,
    /// Blows (absent: no blow).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub blow: Option<Blow>,
    /// How a blow drives the rod (absent: `fairhurst`, the paper's model).
    #[serde(default, skip_serializing_if = "Driving::is_default")]
    pub driving: Driving,
    /// A study's sweep (used by `spt-vcc study`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sweep: Option<Sweep>,
    /// Recording settings (used only when a recording sink is asked for).
    #[serde(default)]
    pub record: Record,
}

fn d_seed() -> u64 {
    1
}

/// Particles (the sand analogue), model.md §1–2.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct Sand {
    /// Particle shear modulus G, Pa (default: 9e9).
    pub shear_modulus: f64,
    /// Particle Poisson ratio ν (default: 0.2).
    pub poisson: f64,
    /// Inter-particle friction μ (default: 0.28).
    pub friction: f64,
    /// Particle density ρ_s, kg/m³ (default: 2650).
    pub density: f64,
    /// Grading: (diameter m, % passing by mass), increasing (default: NE34 ×79).
    pub grading: Vec<[f64; 2]>,
}

impl Default for Sand {
    fn default() -> Self {
        Sand {
            shear_modulus: 9e9,
            poisson: 0.2,
            friction: 0.28,
            density: 2650.0,
            grading: ne34_scaled(),
        }
    }
}

impl Sand {
    /// The grading's D50, m: the diameter at 50 % passing, interpolated linearly between
    /// the table's rows (the largest diameter when no row reaches 50 %).
    pub fn d50(&self) -> f64 {
        let g = &self.grading;
        for w in g.windows(2) {
            let ([d0, p0], [d1, p1]) = (w[0], w[1]);
            if p1 >= 50.0 && p1 > p0 {
                return d0 + (d1 - d0) * ((50.0 - p0) / (p1 - p0)).clamp(0.0, 1.0);
            }
        }
        g.last().map_or(0.0, |r| r[0])
    }
}

/// Fontainebleau NE34 grading scaled by 79 (assumed; model.md §1): D10 ≈ 11.9 mm,
/// D50 = 16.6 mm, D60 ≈ 18.2 mm.
pub fn ne34_scaled() -> Vec<[f64; 2]> {
    vec![
        [0.0095, 0.0],
        [0.0119, 10.0],
        [0.0166, 50.0],
        [0.0182, 60.0],
        [0.0210, 85.0],
        [0.0240, 100.0],
    ]
}

/// Chamber geometry and wall material, model.md §4.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct Chamber {
    /// Chamber diameter D_c, m (default: 0.76).
    pub diameter: f64,
    /// Chamber height H, m (default: 0.5).
    pub height: f64,
    /// Wall shear modulus, Pa (assumed: the rod's, 77e9).
    pub wall_shear_modulus: f64,
    /// Wall Poisson ratio (assumed: the rod's, 0.3).
    pub wall_poisson: f64,
    /// Wall friction (assumed: 0, frictionless).
    pub wall_friction: f64,
}

impl Default for Chamber {
    fn default() -> Self {
        Chamber {
            diameter: 0.76,
            height: 0.5,
            wall_shear_modulus: 77e9,
            wall_poisson: 0.3,
            wall_friction: 0.0,
        }
    }
}

/// Specimen preparation, model.md §4.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct Specimen {
    /// Target porosity (default: 0.382).
    pub porosity: f64,
    /// Isotropic confinement σ on every wall, Pa (default: 100e3).
    pub confinement: f64,
    /// Stress of the first isotropic compression, Pa (default: 5e3).
    pub initial_stress: f64,
    /// Friction during radius expansion and the first compression (default: 0.0).
    pub prep_friction: f64,
    /// Radius factor at which particles are placed before expansion (default: 0.6).
    pub initial_radius_factor: f64,
    /// Relative wall-stress tolerance that ends a servo stage (default: 0.01).
    pub stress_tolerance: f64,
    /// Unbalanced-force ratio that counts as equilibrium (default: 0.01).
    pub unbalanced_ratio: f64,
}

impl Default for Specimen {
    fn default() -> Self {
        Specimen {
            porosity: 0.382,
            confinement: 100e3,
            initial_stress: 5e3,
            prep_friction: 0.0,
            initial_radius_factor: 0.6,
            stress_tolerance: 0.01,
            unbalanced_ratio: 0.01,
        }
    }
}

/// Time stepping, model.md §3.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct Numerics {
    /// f in Δt = f·Δt_crit (default: 0.2).
    pub dt_fraction: f64,
    /// Density scaling factor for specimen preparation (default: 1).
    pub density_scale: f64,
    /// Density scaling factor for the rod installation (default: 1). Pushing at 0.4 m/s into
    /// particles k times heavier resists like a k-times-denser sand: keep it small.
    pub install_density_scale: f64,
    /// Neighbour-list skin as a fraction of the smallest radius (default: 0.4).
    pub skin_fraction: f64,
    /// Overlap cap: a contact overlap beyond this fraction of the smaller radius stops the run (default: 0.1).
    pub overlap_cap: f64,
    /// Step budget of each quasi-static stage before it is declared stalled (default: 400000).
    pub max_stage_steps: u64,
    /// f used during blows only (default: `dt_fraction`). Left out of the checkpoint hashes,
    /// so a time-step ladder (`spt-vcc convergence`) reuses one prepared and installed state.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub blow_dt_fraction: Option<f64>,
    /// f used during the rod installation (default: `dt_fraction`). The push is
    /// velocity-controlled, so its step count goes as 1/f.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub install_dt_fraction: Option<f64>,
    /// f of each blow's settling stage (default: the blow's f): the stage after the switch,
    /// where the rod and the packing come to rest, may take a longer step than the impact.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub settle_dt_fraction: Option<f64>,
    /// f of seating (default: the blow's f): the rod's sink under its weight to rest before
    /// the first blow, a quiet stage like each blow's settling.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seat_dt_fraction: Option<f64>,
    /// Factor on the rigid rod's inertial mass in each blow's settling stage (default: 1); its
    /// weight stays m_r·g. The stage starts where the rod stands still, so the change moves no
    /// energy, and a lighter rod follows the packing's slow return to rest in fewer steps.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub settle_rod_inertia: Option<f64>,
    /// In each blow's settling stage every grain smaller than this diameter, m, moves with
    /// the inertial mass of a grain of it, its weight kept (default: none): density scaling
    /// of the light grains, so that Δt is set by a grain of this size instead of the
    /// smallest. The kinetic energy it changes at the switch enters the ledger.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub settle_inertia_diameter: Option<f64>,
}

impl Numerics {
    /// The fraction f a blow runs at.
    pub fn blow_fraction(&self) -> f64 {
        self.blow_dt_fraction.unwrap_or(self.dt_fraction)
    }

    /// The fraction f the installation runs at.
    pub fn install_fraction(&self) -> f64 {
        self.install_dt_fraction.unwrap_or(self.dt_fraction)
    }

    /// The fraction f of a blow's settling stage.
    pub fn settle_fraction(&self) -> f64 {
        self.settle_dt_fraction
            .unwrap_or_else(|| self.blow_fraction())
    }

    /// The fraction f seating runs at.
    pub fn seat_fraction(&self) -> f64 {
        self.seat_dt_fraction
            .unwrap_or_else(|| self.blow_fraction())
    }
}

impl Default for Numerics {
    fn default() -> Self {
        Numerics {
            dt_fraction: 0.2,
            density_scale: 1.0,
            install_density_scale: 1.0,
            skin_fraction: 0.4,
            overlap_cap: 0.1,
            max_stage_steps: 400_000,
            blow_dt_fraction: None,
            install_dt_fraction: None,
            settle_dt_fraction: None,
            seat_dt_fraction: None,
            settle_rod_inertia: None,
            settle_inertia_diameter: None,
        }
    }
}

/// Local (Cundall) damping per phase, model.md §3.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct Damping {
    /// α while preparing and installing (default: 0.7).
    pub prepare: f64,
    /// α during a blow's dynamic stage (default: 0.05).
    pub blow: f64,
    /// α in seating and in a blow's settling stage, on the particles and on the rod's net
    /// force (default: `prepare`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub settle: Option<f64>,
    /// α in seating alone (default: `settle`): a control that changes the settling damping
    /// and keeps the seated state.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub seat: Option<f64>,
}

impl Damping {
    /// The α of settling (and of seating unless `seat` is set).
    pub fn settle(&self) -> f64 {
        self.settle.unwrap_or(self.prepare)
    }

    /// The α of seating.
    pub fn seat(&self) -> f64 {
        self.seat.unwrap_or_else(|| self.settle())
    }
}

impl Default for Damping {
    fn default() -> Self {
        Damping {
            prepare: 0.7,
            blow: 0.05,
            settle: None,
            seat: None,
        }
    }
}

/// Gravity. On the rod it is always on; on particles it is optional (model.md §1).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct Gravity {
    /// g, m/s² (default: 9.8, Table 3).
    pub acceleration: f64,
    /// Gravity on particles (default: false).
    pub on_particles: bool,
}

impl Default for Gravity {
    fn default() -> Self {
        Gravity {
            acceleration: 9.8,
            on_particles: false,
        }
    }
}

/// The rod (macro-element), model.md §5, as the preset describes it; the part in the world is
/// [`crate::sim::Rod`].
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct RodSpec {
    /// Rod shear modulus, Pa (default: 77e9).
    pub shear_modulus: f64,
    /// Rod Poisson ratio (default: 0.3; the paper's 0.52 is impossible and refused).
    pub poisson: f64,
    /// Sand–rod friction (default: 0.3).
    pub friction: f64,
    /// Rod density ρ_r, kg/m³ (default: 8050).
    pub density: f64,
    /// Rod length l, m (default: 10).
    pub length: f64,
    /// Outside diameter, m (default: 0.0508).
    pub diameter: f64,
    /// Steel area a, m² (default: 0.002).
    pub area: f64,
}

impl Default for RodSpec {
    fn default() -> Self {
        RodSpec {
            shear_modulus: 77e9,
            poisson: 0.3,
            friction: 0.3,
            density: 8050.0,
            length: 10.0,
            diameter: 0.0508,
            area: 0.002,
        }
    }
}

impl RodSpec {
    /// m_r = ρ_r·a·l, kg.
    pub fn mass(&self) -> f64 {
        self.density * self.area * self.length
    }
}

/// Installation, model.md §5.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct Install {
    /// Tip depth below the top surface, m (default: 0.15).
    pub depth: f64,
    /// Push speed, m/s (default: 0.4).
    pub speed: f64,
    /// Pull-back, m (assumed default: 0.002).
    pub pullback: f64,
    /// Push capacity, N: the push stops where the soil resistance reaches it (refusal) and
    /// the blows start from there. Default: the peak hammer force F_max at η_d = 1 of this
    /// preset's hammer and rod; a static resistance above it means a blow cannot advance
    /// the rod either (SPT refusal).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_force: Option<f64>,
    /// The overlap cap (of the smaller radius) while pushing, pulling back and holding.
    /// Default: `numerics.overlap_cap`. The push is kinematic and quasi-static, and Δt
    /// follows the stiffest contact, so a grain locked under the flat tip (no rotation, no
    /// crushing) is integrated stably past 0.1 R; the blows keep `numerics.overlap_cap`, and
    /// the installation fails if a contact still exceeds that after the hold.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub overlap_cap: Option<f64>,
    /// Time constant of the servo walls during the push and pull-back, s. Default: none, a fixed
    /// share of the stress error per step, so the walls' speed, and with it how far the
    /// specimen slides down with the pushed rod, goes as 1/Δt; a time constant makes the
    /// installation's servo the same at any `numerics.install_dt_fraction`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub servo_response: Option<f64>,
}

impl Default for Install {
    fn default() -> Self {
        Install {
            depth: 0.15,
            speed: 0.4,
            pullback: 0.002,
            max_force: None,
            overlap_cap: None,
            servo_response: None,
        }
    }
}

/// Hammer and rod wave data for the Fairhurst force, model.md §6 (Table 3).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct Hammer {
    /// m_h, kg (default: 63.5).
    pub mass: f64,
    /// Drop height h, m (default: 0.76).
    pub drop: f64,
    /// Hammer length L, m (default: 0.97).
    pub length: f64,
    /// Hammer area A_h, m² (default: 0.008).
    pub area: f64,
    /// Young's modulus of the rod steel E, Pa (default: 200e9).
    pub modulus: f64,
    /// Wave speed c, m/s (default: 4984).
    pub wave_speed: f64,
}

impl Hammer {
    /// The part of the hammer the force history uses.
    pub fn params(&self) -> crate::sim::driving::HammerParams {
        crate::sim::driving::HammerParams {
            drop: self.drop,
            length: self.length,
            area: self.area,
            modulus: self.modulus,
            wave_speed: self.wave_speed,
        }
    }
}

impl Default for Hammer {
    fn default() -> Self {
        Hammer {
            mass: 63.5,
            drop: 0.76,
            length: 0.97,
            area: 0.008,
            modulus: 200e9,
            wave_speed: 4984.0,
        }
    }
}

/// How a blow drives the rod, model.md §6b.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct Driving {
    /// `fairhurst` or `wave` (default: fairhurst).
    pub model: DrivingModel,
    /// Under `wave`: the bars' largest cell length Δx, m (default: 0.005; the sub-step is
    /// Δx/c).
    pub cell: f64,
}

impl Default for Driving {
    fn default() -> Self {
        Driving {
            model: DrivingModel::Fairhurst,
            cell: 0.005,
        }
    }
}

impl Driving {
    fn is_default(&self) -> bool {
        *self == Driving::default()
    }
}

/// Where the dynamic stage of a blow ends and settling begins.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
pub enum SwitchAt {
    /// The deepest point: the rod's velocity first falls to zero after t_max (model.md §5).
    /// The settling stage's damping then suppresses the elastic rebound still to come, so
    /// the set depends on where it starts; kept for comparison.
    Deepest,
    /// The top of the rod's elastic rebound: after the deepest point the rod rises and its
    /// velocity returns to zero (at the deepest point if it does not rise faster than
    /// `blow.rest_velocity` within `blow.rest_duration`). The rebound then happens at the
    /// blow's damping, not the settling stage's.
    #[default]
    Rebound,
}

impl SwitchAt {
    /// Name as written in a preset.
    pub fn name(self) -> &'static str {
        match self {
            SwitchAt::Deepest => "deepest",
            SwitchAt::Rebound => "rebound",
        }
    }
}

/// Seating, blows and their two stages with the settling criterion, model.md §5.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct Blow {
    /// Dynamic efficiency η_d (default: 1.0).
    pub eta_d: f64,
    /// Blows in sequence (default: 1).
    pub count: u32,
    /// The first counted blow j of the sequence (default: min(2, count)): blows before it
    /// seat the sampler in the driven state, and N comes from the set of blows j … count.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub counted_from: Option<u32>,
    /// Smallest distance the tip keeps above the base plate through a sequence, m
    /// (default: 8·D50 of the grading). A blow that ends closer stops the sequence.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub min_clearance: Option<f64>,
    /// Walls from seating on: `lid`, `servo` or `held` (default: lid).
    pub walls: BlowWalls,
    /// Time constant of the servo walls from seating on, s (default: the Rayleigh step).
    /// Fixed in sim time, so that Δρ does not depend on Δt.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub servo_response: Option<f64>,
    /// Let the rod sink under its own weight until at rest before the first blow (default:
    /// true). Its sink is reported as `seating_sink` and is not part of any Δρ.
    pub seating: bool,
    /// Where settling begins: `rebound` or `deepest` (default: rebound).
    pub switch_at: SwitchAt,
    /// The settling stage starts this long after t_switch, s (default: 0). A sensitivity
    /// knob: the settled Δρ should not depend on it.
    pub switch_delay: f64,
    /// Under `driving.model = "wave"`: the switch also waits until the rod bar's kinetic and
    /// strain energy is below this fraction of the hammer's work so far (default: none, the
    /// rod's motion alone), so that settling does not damp waves the rod still carries.
    /// 0 reads as none, so `--set blow.switch_wave_energy=0` undoes a preset's gate and
    /// gives the key of a preset without one.
    #[serde(
        skip_serializing_if = "Option::is_none",
        deserialize_with = "zero_is_none"
    )]
    pub switch_wave_energy: Option<f64>,
    /// Rod speed below which it counts as at rest, m/s (default: 1e-4).
    pub rest_velocity: f64,
    /// How long rest must hold, s (default: 2e-3).
    pub rest_duration: f64,
    /// Mean unbalanced-force ratio that counts as rest (default: 1e-3).
    pub rest_unbalanced: f64,
    /// Servo wall speed below which a wall counts as at rest, m/s (default: 1e-4).
    pub rest_wall_speed: f64,
    /// The rest criterion's rod and wall speeds and unbalanced ratio times this after the
    /// blows whose settled position no count reads (neither blow `counted_from` − 1 nor the
    /// last; default: none, every blow at the full criterion). The next blow starts from the
    /// motion left.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub unread_rest_factor: Option<f64>,
    /// Hard stop of seating and of each blow, s after it starts (default: 0.3); reported.
    pub max_duration: f64,
    /// Seating's own hard stop, s (default: `max_duration`): a study that lengthens only the
    /// blows' stop keeps its seated states by pinning seating's here.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub seating_max_duration: Option<f64>,
    /// Overlap cap of the blows alone (default: `numerics.overlap_cap`): left out of every
    /// checkpoint key and of the case key, so a study may allow its blows more than the
    /// preparation without making its specimens again, and rerun only the cases a lower cap
    /// stopped.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub overlap_cap: Option<f64>,
}

impl Blow {
    /// The first counted blow j: `counted_from`, else min(2, count).
    pub fn counted_from(&self) -> u32 {
        self.counted_from.unwrap_or(self.count.min(2))
    }

    /// Whether blow `number`'s settled position is read by the count (blow j − 1, or the
    /// last): the blows between settle only as far as `unread_rest_factor` asks.
    pub fn is_read(&self, number: u32) -> bool {
        number + 1 == self.counted_from() || number >= self.count
    }

    /// The rest criterion after blow `number` and the factor it was loosened by, if any.
    pub fn rest_after(&self, number: u32) -> (Rest, Option<f64>) {
        let mut rest = self.rest();
        match self.unread_rest_factor {
            Some(f) if !self.is_read(number) => {
                rest.velocity *= f;
                rest.unbalanced = (rest.unbalanced * f).min(0.5);
                rest.wall_speed *= f;
                (rest, Some(f))
            }
            _ => (rest, None),
        }
    }

    /// Seating's hard stop, s.
    pub fn seating_max_duration(&self) -> f64 {
        self.seating_max_duration.unwrap_or(self.max_duration)
    }

    /// The overlap cap the blows run under.
    pub fn overlap_cap(&self, numerics: &Numerics) -> f64 {
        self.overlap_cap.unwrap_or(numerics.overlap_cap)
    }
}

impl Default for Blow {
    fn default() -> Self {
        Blow {
            eta_d: 1.0,
            count: 1,
            counted_from: None,
            min_clearance: None,
            walls: BlowWalls::Lid,
            servo_response: None,
            seating: true,
            switch_at: SwitchAt::Rebound,
            switch_delay: 0.0,
            switch_wave_energy: None,
            rest_velocity: 1e-4,
            rest_duration: 2e-3,
            rest_unbalanced: 1e-3,
            rest_wall_speed: 1e-4,
            unread_rest_factor: None,
            max_duration: 0.3,
            seating_max_duration: None,
            overlap_cap: None,
        }
    }
}

/// A study's sweep: each listed value is one sweep point; each point runs once per seed,
/// from that seed's installed state.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, Default)]
#[serde(deny_unknown_fields, default)]
pub struct Sweep {
    /// η_d values (Fig. 3 study).
    pub eta_d: Vec<f64>,
    /// Rod lengths, m (Fig. 4 study).
    pub rod_length: Vec<f64>,
    /// Confinements σ', Pa (the overburden study): each value is its own specimen and
    /// installation on every seed.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub confinement: Vec<f64>,
    /// Seeds: each has its own specimen and installation, and every sweep point runs on
    /// each (empty: the preset's `seed` alone).
    pub seeds: Vec<u64>,
}

/// Recording decimation (used only when a sink is asked for).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct Record {
    /// A particle frame every this many steps (default: 200).
    pub every_steps: u64,
    /// Or every this much sim time, s, if > 0 (default: 0, off).
    pub every_sim_time: f64,
    /// Particle subset (default: all).
    pub subset: Subset,
    /// Half-width of the slice or radius around the rod, m (default: 0.05).
    pub subset_width: f64,
    /// Colour particles by speed or by displacement since the blow started (default: speed).
    pub color_by: ColorBy,
}

impl Default for Record {
    fn default() -> Self {
        Record {
            every_steps: 200,
            every_sim_time: 0.0,
            subset: Subset::All,
            subset_width: 0.05,
            color_by: ColorBy::Speed,
        }
    }
}

/// An optional fraction where 0 means "not set".
fn zero_is_none<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Option<f64>, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.filter(|f| *f != 0.0))
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    const MIN: &str = "name = \"t\"\n";

    /// A preset with a rod, an installation, a hammer and a blow, all defaults.
    const BLOW_PRESET: &str = "name = \"t\"\n[rod]\n[install]\n[hammer]\n[blow]\n";

    /// [`BLOW_PRESET`] under `--set` assignments.
    fn blow_preset(set: &[&str]) -> Preset {
        let set: Vec<String> = set.iter().map(|s| s.to_string()).collect();
        Preset::from_toml_str(BLOW_PRESET, "x", &set).unwrap()
    }

    /// The fields [`BLOW_PRESET`] under `set` is refused for.
    fn blow_preset_refuses(set: &str) -> Vec<String> {
        let e = Preset::from_toml_str(BLOW_PRESET, "x", &[set.into()]).unwrap_err();
        e.fields().into_iter().map(|f| f.to_string()).collect()
    }

    #[test]
    fn a_wave_energy_share_of_zero_is_no_gate_and_keeps_the_key() {
        let tiny = crate::model::embedded::PRESETS
            .iter()
            .find(|(n, _)| *n == "tiny")
            .unwrap()
            .1;
        let with = |extra: &[&str]| {
            let mut sets = vec!["driving.model=\"wave\"".to_string()];
            sets.extend(extra.iter().map(|s| s.to_string()));
            Preset::from_toml_str(tiny, "x", &sets).unwrap()
        };
        let (none, zero) = (with(&[]), with(&["blow.switch_wave_energy=0"]));
        let gated = with(&["blow.switch_wave_energy=0.01"]);
        assert_eq!(zero.blow.as_ref().unwrap().switch_wave_energy, None);
        assert_eq!(zero.case_hash(), none.case_hash());
        assert_ne!(gated.case_hash(), none.case_hash());
    }

    #[test]
    fn the_read_blows_are_the_one_before_the_count_and_the_last() {
        let b = |count, counted_from| Blow {
            count,
            counted_from,
            unread_rest_factor: Some(10.0),
            ..Blow::default()
        };
        let read = |b: &Blow| (1..=b.count).filter(|&k| b.is_read(k)).collect::<Vec<_>>();
        assert_eq!(read(&b(5, None)), vec![1, 5]);
        assert_eq!(read(&b(3, Some(3))), vec![2, 3]);
        // Counted from the first: the seated state is the reading before it.
        assert_eq!(read(&b(4, Some(1))), vec![4]);
        assert_eq!(read(&b(1, None)), vec![1]);
        let seq = b(5, None);
        let (full, none) = seq.rest_after(1);
        let (loose, f) = seq.rest_after(3);
        assert_eq!((full, none), (seq.rest(), None));
        assert_eq!(f, Some(10.0));
        assert_eq!(loose.velocity, 10.0 * seq.rest_velocity);
        assert_eq!(loose.duration, seq.rest_duration);
    }

    #[test]
    fn an_unread_rest_factor_below_one_is_refused_by_name() {
        let tiny = crate::model::embedded::PRESETS
            .iter()
            .find(|(n, _)| *n == "tiny")
            .unwrap()
            .1;
        let e =
            Preset::from_toml_str(tiny, "x", &["blow.unread_rest_factor=0.5".into()]).unwrap_err();
        assert_eq!(e.fields(), vec!["blow.unread_rest_factor"]);
        let plain = Preset::from_toml_str(tiny, "x", &[]).unwrap();
        let loose =
            Preset::from_toml_str(tiny, "x", &["blow.unread_rest_factor=10".into()]).unwrap();
        // A new field, absent from every key that has no value for it.
        assert_ne!(loose.case_hash(), plain.case_hash());
    }

    #[test]
    fn poisson_052_is_refused_by_name() {
        let e = Preset::from_toml_str(MIN, "x", &["sand.poisson=0.52".into()]).unwrap_err();
        assert_eq!(e.fields(), vec!["sand.poisson"]);
        assert!(e.to_string().contains("sand.poisson must lie in (-1, 0.5)"));
        assert!(e.to_string().contains("got 0.52"));
    }

    #[test]
    fn a_settling_rod_inertia_outside_0_1_or_under_wave_is_refused_by_name() {
        for bad in ["0", "1.5", "-0.1"] {
            let e =
                Preset::from_toml_str(MIN, "x", &[format!("numerics.settle_rod_inertia={bad}")])
                    .unwrap_err();
            assert_eq!(e.fields(), vec!["numerics.settle_rod_inertia"], "{bad}");
            assert!(e.to_string().contains("must lie in (0, 1]"), "{e}");
        }
        let e = Preset::from_toml_str(
            MIN,
            "x",
            &[
                "numerics.settle_rod_inertia=0.1".into(),
                "driving.model=\"wave\"".into(),
            ],
        )
        .unwrap_err();
        assert_eq!(e.fields(), vec!["numerics.settle_rod_inertia"]);
        assert!(e.to_string().contains("scales the rigid rod only"), "{e}");
        // Unset or 1 leaves every hash as it was.
        let a = Preset::from_toml_str(MIN, "x", &[]).unwrap();
        let b =
            Preset::from_toml_str(MIN, "x", &["numerics.settle_rod_inertia=0.1".into()]).unwrap();
        assert_eq!(a.specimen_hash(), b.specimen_hash());
    }

    #[test]
    fn a_settling_inertia_diameter_beyond_the_grading_is_refused_by_name() {
        let d_max = Sand::default().grading.last().unwrap()[0];
        for bad in ["0".to_string(), "-0.01".into(), format!("{}", 1.5 * d_max)] {
            let e = Preset::from_toml_str(
                MIN,
                "x",
                &[format!("numerics.settle_inertia_diameter={bad}")],
            )
            .unwrap_err();
            assert_eq!(
                e.fields(),
                vec!["numerics.settle_inertia_diameter"],
                "{bad}"
            );
            assert!(e.to_string().contains("must lie in (0, "), "{e}");
        }
        // A settling-stage field: no part of the specimen's (or so the installation's) key.
        let a = Preset::from_toml_str(MIN, "x", &[]).unwrap();
        let b = Preset::from_toml_str(
            MIN,
            "x",
            &["numerics.settle_inertia_diameter=0.0166".into()],
        )
        .unwrap();
        assert_eq!(a.specimen_hash(), b.specimen_hash());
        assert_eq!(a.install_hash(), b.install_hash());
        assert_ne!(a.case_hash(), b.case_hash());
    }

    #[test]
    fn the_blows_overlap_cap_is_checked_and_left_out_of_every_checkpoint_key() {
        assert_eq!(
            blow_preset_refuses("blow.overlap_cap=0.5"),
            vec!["blow.overlap_cap"]
        );
        let a = blow_preset(&[]);
        let b = blow_preset(&["blow.overlap_cap=0.15"]);
        assert_eq!(a.specimen_hash(), b.specimen_hash());
        assert_eq!(a.install_hash(), b.install_hash());
        assert_eq!(a.seating_hash(), b.seating_hash());
        // The case key too: the case file records the cap instead.
        assert_eq!(a.case_hash(), b.case_hash());
        assert_eq!(a.case_hash(), a.case_hash_with_cap());
        assert_ne!(b.case_hash(), b.case_hash_with_cap());
        let blow = b.blow.as_ref().unwrap();
        assert_eq!(blow.overlap_cap(&b.numerics), 0.15);
        assert_eq!(
            a.blow.as_ref().unwrap().overlap_cap(&a.numerics),
            a.numerics.overlap_cap
        );
    }

    #[test]
    fn a_confinement_sweep_below_the_initial_stress_or_repeated_is_refused_by_index() {
        let text = "name = \"t\"\n[rod]\n[install]\n[hammer]\n[blow]\n[sweep]\n";
        let e = Preset::from_toml_str(text, "x", &["sweep.confinement=[2e3, 100e3, 100e3]".into()])
            .unwrap_err();
        assert_eq!(
            e.fields(),
            vec!["sweep.confinement[0]", "sweep.confinement[2]"]
        );
        assert!(e
            .to_string()
            .contains("must exceed specimen.initial_stress"));
        // An empty list is no sweep and leaves the preset's hash as it was.
        let a = Preset::from_toml_str(text, "x", &[]).unwrap();
        let b = Preset::from_toml_str(text, "x", &["sweep.confinement=[]".into()]).unwrap();
        assert_eq!(a.hash(), b.hash());
    }

    #[test]
    fn unknown_field_is_named_with_section() {
        let e =
            Preset::from_toml_str("name=\"t\"\n[sand]\nshear_mod = 1.0\n", "x", &[]).unwrap_err();
        assert_eq!(e.fields(), vec!["sand.shear_mod"]);
    }

    #[test]
    fn syntax_error_has_line_and_column() {
        let e = Preset::from_toml_str("name = \"t\"\n[sand\n", "x", &[]).unwrap_err();
        assert!(e.to_string().contains("line 2"), "{e}");
    }

    #[test]
    fn set_creates_section_and_hash_ignores_blow() {
        let a = Preset::from_toml_str(MIN, "x", &[]).unwrap();
        let b = Preset::from_toml_str(
            MIN,
            "x",
            &["rod.length=5".into(), "install.depth=0.1".into()],
        )
        .unwrap();
        assert_eq!(b.rod.as_ref().unwrap().length, 5.0);
        assert_eq!(a.specimen_hash(), b.specimen_hash());
        let c = Preset::from_toml_str(MIN, "x", &["seed=2".into()]).unwrap();
        assert_ne!(a.specimen_hash(), c.specimen_hash());
    }

    #[test]
    fn seating_is_keyed_by_its_own_damping_and_the_settling_damping_leaves_it() {
        let base = blow_preset(&[]);
        assert_eq!(base.damping.seat(), base.damping.settle());
        // The default's key is the one seating had before it had its own field.
        assert_eq!(
            base.seating_hash(),
            blow_preset(&["damping.seat=0.7"]).seating_hash()
        );
        let settle_only = blow_preset(&["damping.settle=0.5", "damping.seat=0.7"]);
        assert_eq!(settle_only.damping.settle(), 0.5);
        assert_eq!(base.seating_hash(), settle_only.seating_hash());
        assert_ne!(
            base.seating_hash(),
            blow_preset(&["damping.settle=0.5"]).seating_hash()
        );
        assert_ne!(
            base.seating_hash(),
            blow_preset(&["damping.seat=0.5"]).seating_hash()
        );
        assert_eq!(
            blow_preset_refuses("damping.seat=1.0"),
            vec!["damping.seat"]
        );
    }

    #[test]
    fn the_seating_f_keys_the_seated_state_alone() {
        let base = blow_preset(&[]);
        // At the blows' f it is the key seating had before it had its own field.
        let same = blow_preset(&[&format!(
            "numerics.seat_dt_fraction={}",
            base.numerics.blow_fraction()
        )]);
        assert_eq!(base.seating_hash(), same.seating_hash());
        let longer = blow_preset(&["numerics.seat_dt_fraction=0.8"]);
        assert_eq!(base.specimen_hash(), longer.specimen_hash());
        assert_eq!(base.install_hash(), longer.install_hash());
        assert_ne!(base.seating_hash(), longer.seating_hash());
        assert_eq!(
            blow_preset_refuses("numerics.seat_dt_fraction=1.5"),
            vec!["numerics.seat_dt_fraction"]
        );
    }

    #[test]
    fn seating_s_own_hard_stop_lets_the_blows_stop_move_without_seating_again() {
        let base = blow_preset(&[]);
        let longer_blows = blow_preset(&["blow.max_duration=0.5"]);
        let pinned = blow_preset(&["blow.max_duration=0.5", "blow.seating_max_duration=0.3"]);
        assert_ne!(base.seating_hash(), longer_blows.seating_hash());
        assert_eq!(base.seating_hash(), pinned.seating_hash());
        assert_ne!(base.case_hash(), pinned.case_hash());
        assert_eq!(
            blow_preset_refuses("blow.seating_max_duration=-1"),
            vec!["blow.seating_max_duration"]
        );
    }

    #[test]
    fn the_installation_f_keys_the_installation_not_the_specimen() {
        let text = "name = \"t\"\n[rod]\n[install]\n";
        let base = Preset::from_toml_str(text, "x", &[]).unwrap();
        let at = |f: &str| {
            Preset::from_toml_str(text, "x", &[format!("numerics.install_dt_fraction={f}")])
        };
        let fast = at("0.4").unwrap();
        assert_eq!(fast.numerics.install_fraction(), 0.4);
        assert_eq!(base.numerics.install_fraction(), base.numerics.dt_fraction);
        assert_eq!(base.specimen_hash(), fast.specimen_hash());
        assert_ne!(base.install_hash(), fast.install_hash());
        // The preset's own f spelled out is the same installation, and the same key as
        // before the field existed.
        let spelled = at("0.2").unwrap();
        assert_eq!(base.install_hash(), spelled.install_hash());
        let e = at("1.0").unwrap_err();
        assert_eq!(e.fields(), vec!["numerics.install_dt_fraction"]);
    }

    #[test]
    fn the_installation_servo_time_constant_keys_the_installation() {
        let text = "name = \"t\"\n[rod]\n[install]\n";
        let with = |tau: &str| {
            Preset::from_toml_str(text, "x", &[format!("install.servo_response={tau}")])
        };
        let base = Preset::from_toml_str(text, "x", &[]).unwrap();
        let timed = with("2.7e-5").unwrap();
        assert_eq!(base.specimen_hash(), timed.specimen_hash());
        assert_ne!(base.install_hash(), timed.install_hash());
        let e = with("0").unwrap_err();
        assert_eq!(e.fields(), vec!["install.servo_response"]);
    }
}
