//! What a blow measured: its [`BlowResult`], how it ended and its energy [`Ledger`]. Both the
//! event stream ([`crate::protocol::events`]) and the run's summary ([`crate::protocol::summary`]) carry these,
//! so they live below both.

use serde::{Deserialize, Serialize};

/// Energy ledger of a blow, J. `residual = input − (kinetic + strain + slip + damping)`,
/// where kinetic and strain are changes since the blow started.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Default)]
pub struct Ledger {
    /// W_H + U_R + wall work + particle gravity work (+ the kinetic energy an inertia floor
    /// changed, `inertia_change`).
    pub input: f64,
    pub kinetic: f64,
    pub strain: f64,
    pub slip: f64,
    pub damping: f64,
    pub wall_work: f64,
    /// The servo walls' work against their target stress (Σ −σ_target·A·Δx outward): equal
    /// to `wall_work` when the servo holds the stress.
    #[serde(default)]
    pub confinement_work: f64,
    /// The kinetic energy the settling stage's inertia floor changed at the switch
    /// (`numerics.settle_inertia_diameter`; 0 without one).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub inertia_change: f64,
    pub residual: f64,
}

fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

/// The SPT's counted penetration (model.md §7): N blows drive the sampler this far, m.
pub const SPT_DEPTH: f64 = 0.30;
/// The reference energy ratio of N60 (N60 = N·ER/ER_REFERENCE).
pub const ER_REFERENCE: f64 = 0.6;

/// Why a blow ended.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
pub enum BlowEnd {
    /// Rod at rest, packing in equilibrium and servo walls still (model.md §5).
    #[default]
    Rest,
    /// Hard stop at `blow.max_duration`.
    MaxDuration,
    /// The user cancelled.
    Cancelled,
}

/// When each part of the settling criterion (model.md §5) last failed, s from the blow's
/// start (a part that never failed reads the settling's start): rest came
/// `blow.rest_duration` after the latest of them, so that part is what the settling stage
/// waited for.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
pub struct RestLastUnmet {
    /// The rod at or above `blow.rest_velocity`.
    pub rod: f64,
    /// The mean unbalanced-force ratio at or above `blow.rest_unbalanced`, on the steps that
    /// measured it (those with the rod nearly at rest).
    pub unbalanced: f64,
    /// A servo wall at or above `blow.rest_wall_speed`.
    pub walls: f64,
}

impl RestLastUnmet {
    /// The part that failed last, as a phrase ("rod", "unbalanced ratio", "servo walls"); None
    /// when none failed after the settling started.
    pub fn binding(&self) -> Option<&'static str> {
        let last = self.rod.max(self.unbalanced).max(self.walls);
        if self.rod == last && self.unbalanced == last && self.walls == last {
            None
        } else if self.walls == last {
            Some("servo walls")
        } else if self.unbalanced == last {
            Some("unbalanced ratio")
        } else {
            Some("rod")
        }
    }
}

/// Measures of one blow, model.md §7.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, Default)]
pub struct BlowResult {
    /// Blow number, 1-based.
    pub blow: u32,
    pub eta_d: f64,
    /// m
    pub rod_length: f64,
    /// kg
    pub rod_mass: f64,
    /// N
    pub f_max: f64,
    /// s
    pub t_max: f64,
    /// End of the blow (of its settling stage), s.
    pub t_eq: f64,
    pub end: BlowEnd,
    /// The factor the rest criterion was loosened by (`blow.unread_rest_factor`, a blow no
    /// count reads); none: the preset's criterion.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub loose_rest: Option<f64>,
    /// End of the dynamic stage: the first zero of the rod's velocity after t_max, s (None:
    /// the rod never stopped before the hard stop).
    #[serde(default)]
    pub t_switch: Option<f64>,
    /// J
    pub w_h: f64,
    /// J
    pub u_r: f64,
    /// J
    pub e_blow: f64,
    #[serde(rename = "ER")]
    pub er: f64,
    /// Settled set Δρ: the tip's advance relative to the top plate from the seated (or the
    /// previous blow's settled) position to the end of the settling, m.
    pub penetration: f64,
    /// Deepest tip penetration during the blow, m (Δρ plus the rebound, the tip's quake).
    #[serde(default)]
    pub penetration_peak: f64,
    /// The set at t_switch, m.
    #[serde(default)]
    pub penetration_switch: f64,
    /// How far the rod sank under its own weight in seating, before the first blow, m (not
    /// part of any Δρ; 0 without seating).
    #[serde(default)]
    pub seating_sink: f64,
    /// E_blow at t_switch, J: the settling stage changes E_blow only by the rod's weight
    /// over the settling's sink.
    #[serde(default)]
    pub e_blow_switch: f64,
    /// Effective resistance E_blow/Δρ, N (None when Δρ ≤ 0).
    #[serde(default)]
    pub r_eff: Option<f64>,
    /// The quake q = penetration_peak − Δρ, m: the elastic part of the tip's travel.
    #[serde(default)]
    pub quake: f64,
    /// Hiley's resistance R_p = 2·E_blow/(penetration_peak + Δρ), N: it does not hang on
    /// reading the small set (None when the tip never went down).
    #[serde(default)]
    pub r_p: Option<f64>,
    /// The tip's height above the base plate when the blow ended, m.
    #[serde(default)]
    pub clearance: f64,
    /// The installation's mean push resistance over the last quarter of the push, N: a
    /// CPT-like static reference for `r_eff`.
    #[serde(default)]
    pub push_resistance: f64,
    /// Walls in this blow: lid, servo or held.
    #[serde(default)]
    pub walls: BlowWalls,
    /// Rod velocity when the blow ended, m/s (downwards positive): non-zero after the hard
    /// stop means Δρ was still changing.
    #[serde(default)]
    pub end_velocity: f64,
    /// The largest contact overlap of the blow over the smaller radius, against
    /// `numerics.overlap_cap` (0 in files from before it was recorded).
    #[serde(default)]
    pub max_overlap: f64,
    /// 0.30 m / Δρ (None when Δρ ≤ 0).
    #[serde(rename = "N")]
    pub n: Option<f64>,
    #[serde(rename = "N60")]
    pub n60: Option<f64>,
    pub ledger: Ledger,
    /// Confinement σ, Pa (for tables).
    pub confinement: f64,
    pub steps: u64,
    /// Neighbour-list rebuilds during the blow (what the skin costs).
    #[serde(default)]
    pub rebuilds: u64,
    pub wall_seconds: f64,
    /// The settling stage's share of `steps` and `wall_seconds` (the rest is the dynamic
    /// stage's).
    #[serde(default)]
    pub settling_steps: u64,
    #[serde(default)]
    pub settling_wall_seconds: f64,
    /// When each part of the settling criterion last failed (None: no settling stage ran).
    #[serde(default)]
    pub rest_last_unmet: Option<RestLastUnmet>,
    /// The driving model of the blow.
    #[serde(default)]
    pub driving: DrivingModel,
    /// ∫F_top·v_top dt at the rod's top, J: W_H as the field measures it (EFV, ASTM D4633);
    /// the same number as `w_h` in both models.
    #[serde(default)]
    pub e_top: f64,
    /// e_top/(m_h g h).
    #[serde(default)]
    pub er_top: f64,
    /// ∫F_soil·v_tip dt, J: the energy that entered the soil through the sampler.
    #[serde(default)]
    pub e_soil: f64,
    /// N·er_top/0.6, the field's convention (None when Δρ ≤ 0).
    #[serde(default)]
    pub n60_top: Option<f64>,
    /// Under `wave`: the hammer's impacts and the bars' energies.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub wave: Option<Box<WaveBlow>>,
}

impl BlowResult {
    /// Under `wave`: the hammer's work on the rod in its first impact over m_h·g·h, the
    /// energy a field record integrated to the first separation reads (None for the rigid
    /// rod). m_h·g·h is E_blow/ER, so case files written before this was reported give it.
    pub fn er_first(&self) -> Option<f64> {
        let first = self.wave.as_ref()?.impacts.first()?;
        (self.er > 0.0).then(|| first.work * self.er / self.e_blow)
    }

    /// A blow of zeros but for its number, η_d and rod length, for tests to fill in.
    #[cfg(test)]
    pub(crate) fn blank() -> BlowResult {
        BlowResult {
            blow: 1,
            eta_d: 1.0,
            rod_length: 10.0,
            ..Default::default()
        }
    }

    /// One line for a log: the settled set, the deepest point, N, ER, N60, the ledger's
    /// residual and how the blow ended.
    pub fn describe(&self) -> String {
        let opt = |x: Option<f64>| x.map_or("∞".into(), |v| format!("{v:.1}"));
        format!(
            "blow {} done: Δρ = {:.2} mm (deepest {:.2} mm), N = {}, ER = {:.3}, N60 = {}, residual {:.2e} J, {} at {:.1} ms",
            self.blow,
            self.penetration * 1e3,
            self.penetration_peak * 1e3,
            opt(self.n),
            self.er,
            opt(self.n60),
            self.ledger.residual,
            match (self.end, self.loose_rest) {
                (BlowEnd::Rest, Some(_)) => "at the unread blows' looser rest",
                (BlowEnd::Rest, None) => "at rest",
                (BlowEnd::MaxDuration, _) => "stopped by blow.max_duration",
                (BlowEnd::Cancelled, _) => "cancelled",
            },
            self.t_eq * 1e3
        ) + &match (self.end, self.rest_last_unmet) {
            (BlowEnd::Rest, Some(u)) => u
                .binding()
                .map_or(String::new(), |b| format!(" (settling waited for the {b})")),
            _ => String::new(),
        }
    }
}

/// Which chamber walls keep their servo from seating on (model.md §4, "Walls during a blow").
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
pub enum BlowWalls {
    /// Top plate held still, bottom plate and lateral wall servo-controlled: a rigid lid
    /// over a pressurised base, so something carries the rod's weight.
    #[default]
    Lid,
    /// Every wall servo-controlled (BC1 throughout): nothing carries the difference between
    /// the rod's load and σ·a, and the specimen slides down with the rod.
    Servo,
    /// Every wall held where the installation left it.
    Held,
}

impl BlowWalls {
    /// Name as written in a preset.
    pub fn name(self) -> &'static str {
        match self {
            BlowWalls::Lid => "lid",
            BlowWalls::Servo => "servo",
            BlowWalls::Held => "held",
        }
    }
}

/// The driving model of a blow, model.md §6 and §6b.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
pub enum DrivingModel {
    /// Fairhurst's force history imposed on the rigid rod until t_max (the paper's).
    #[default]
    Fairhurst,
    /// The hammer and the rod as elastic bars; the DEM sampler rides the rod's bottom end.
    Wave,
}

impl DrivingModel {
    /// Name as written in a preset.
    pub fn name(self) -> &'static str {
        match self {
            DrivingModel::Fairhurst => "fairhurst",
            DrivingModel::Wave => "wave",
        }
    }
}

/// One hammer impact of a `wave` blow: contact from `start` to `end`, s from the blow's
/// start (`end` None: still in contact when the blow ended).
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
pub struct HammerImpact {
    pub start: f64,
    pub end: Option<f64>,
    /// Largest hammer–anvil force, N.
    pub peak_force: f64,
    /// The hammer's closing speed on the anvil as it struck, m/s.
    pub speed: f64,
    /// The hammer's work on the rod during the impact, J (the first impact's is what a
    /// field EFV record of the first wave reads).
    pub work: f64,
    /// The hammer's mean velocity less the rod's as it struck, m/s.
    pub body_speed: f64,
}

/// What the bars of a `wave` blow did, beside the measures both models share.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, Default)]
pub struct WaveBlow {
    /// The hammer's impacts, in order.
    pub impacts: Vec<HammerImpact>,
    /// The hammer ended on the anvil (else at rest apart from it, or still moving after the
    /// hard stop).
    pub hammer_on_anvil: bool,
    /// The hammer bar's mass ρ_r·A_h·L, kg (m_h stays the normaliser m_h·g·h).
    pub hammer_mass: f64,
    /// Its kinetic energy at impact, ½·m·v0², J.
    pub hammer_energy: f64,
    /// Work of the hammer's weight over the blow, J.
    pub hammer_gravity_work: f64,
    /// The hammer's energy at the blow's end (kinetic + strain), J.
    pub hammer_energy_end: f64,
    /// The hammer's balance: hammer_energy + hammer_gravity_work − W_H − damping − end
    /// energy, J (round-off only).
    pub hammer_residual: f64,
    /// The rod bar's kinetic and strain energy at the switch to settling, J: what the
    /// settling damping finds in it (`blow.switch_wave_energy` bounds it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rod_energy_switch: Option<f64>,
    /// Kinetic and strain energy of the rod bar at the blow's end, J.
    pub rod_kinetic_end: f64,
    pub rod_strain_end: f64,
    /// The bars' grid: cell Δx (m), sub-step Δx/c (s), cells in hammer and rod.
    pub cell: f64,
    pub sub_step: f64,
    pub cells: (usize, usize),
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn er_first_is_the_first_impacts_work_over_the_hammers_potential_and_none_when_rigid() {
        let potential = 63.5 * 9.8 * 0.76;
        let impact = |work| HammerImpact {
            start: 0.0,
            end: Some(1e-3),
            peak_force: 2e5,
            speed: 3.86,
            work,
            body_speed: 3.86,
        };
        let blow = |k, work: Option<f64>| BlowResult {
            blow: k,
            penetration: 0.01,
            e_blow: 500.0,
            er: 500.0 / potential,
            end: BlowEnd::Rest,
            wave: work.map(|w| {
                Box::new(WaveBlow {
                    impacts: vec![impact(w), impact(1.0)],
                    ..Default::default()
                })
            }),
            ..BlowResult::blank()
        };
        let b = blow(2, Some(446.0));
        assert!((b.er_first().unwrap() - 446.0 / potential).abs() < 1e-12);
        assert_eq!(blow(2, None).er_first(), None);
        // The counted blows' mean: blow 1 (uncounted) is left out.
        let seq = Sequence::of(
            &[
                blow(1, Some(100.0)),
                blow(2, Some(440.0)),
                blow(3, Some(460.0)),
            ],
            2,
            3,
            None,
        );
        assert!((seq.er_first.unwrap() - 450.0 / potential).abs() < 1e-12);
        let rigid = Sequence::of(&[blow(1, None), blow(2, None)], 2, 2, None);
        assert_eq!(rigid.er_first, None);
    }

    #[test]
    fn the_part_that_failed_last_is_what_settling_waited_for() {
        let u = |rod, unbalanced, walls| RestLastUnmet {
            rod,
            unbalanced,
            walls,
        };
        assert_eq!(u(0.074, 0.037, 0.058).binding(), Some("rod"));
        assert_eq!(u(0.040, 0.062, 0.058).binding(), Some("unbalanced ratio"));
        assert_eq!(u(0.074, 0.037, 0.075).binding(), Some("servo walls"));
        // Nothing failed after the settling's first step: rest came as early as it could.
        assert_eq!(u(0.037, 0.037, 0.037).binding(), None);
        let mut b = BlowResult {
            rest_last_unmet: Some(u(0.074, 0.037, 0.058)),
            ..BlowResult::blank()
        };
        assert!(b.describe().ends_with("(settling waited for the rod)"));
        b.end = BlowEnd::MaxDuration;
        assert!(!b.describe().contains("waited"));
    }
}

/// The counted sequence of a case (model.md §5 "Blow sequence"): blows `counted_from` …
/// `count` in one specimen, N from their cumulative set as the standard counts it.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, Default)]
pub struct Sequence {
    /// The first counted blow j.
    pub counted_from: u32,
    /// The blows the sequence was to drive, k.
    pub count: u32,
    /// Counted blows that ran: k − j + 1 when complete.
    pub blows_counted: u32,
    /// S = ρ_k − ρ_{j−1}: the sum of the counted blows' settled sets, m.
    pub counted_set: f64,
    /// 0.30 m · blows_counted / S (None when S ≤ 0 or nothing was counted).
    #[serde(rename = "N")]
    pub n: Option<f64>,
    /// The mean of the counted blows' ER.
    #[serde(rename = "ER")]
    pub er: f64,
    /// N · ER / 0.6.
    #[serde(rename = "N60")]
    pub n60: Option<f64>,
    /// Means over the counted blows, J.
    #[serde(rename = "W_H")]
    pub w_h: f64,
    #[serde(rename = "U_R")]
    pub u_r: f64,
    #[serde(rename = "E_blow")]
    pub e_blow: f64,
    /// Σ E_blow / S over the counted blows, N.
    pub r_eff: Option<f64>,
    /// The mean of the counted blows' R_p, N.
    pub r_p: Option<f64>,
    /// The mean of the counted blows' er_top (W_H at the rod's top over m_h·g·h, the
    /// field's energy ratio).
    #[serde(default)]
    pub er_top: f64,
    /// N · er_top / 0.6: N60 as the field normalises it.
    #[serde(default)]
    pub n60_top: Option<f64>,
    /// The mean of the counted blows' energy into the soil through the sampler, J.
    #[serde(default)]
    pub e_soil: f64,
    /// Under `wave`: the mean of the counted blows' [`BlowResult::er_first`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub er_first: Option<f64>,
    /// Every blow ran, ended at rest, and S > 0: only complete sequences enter a case's
    /// statistics.
    pub complete: bool,
    /// Why the sequence is not complete.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub incomplete: Option<String>,
}

impl Sequence {
    /// The sequence measured by `blows` (in order, from blow 1) when `count` blows were to
    /// run and counting starts at blow `counted_from`; `cut` says why the sequence stopped
    /// early, if it did.
    pub fn of(blows: &[BlowResult], counted_from: u32, count: u32, cut: Option<String>) -> Self {
        let counted: Vec<&BlowResult> = blows
            .iter()
            .filter(|b| b.blow >= counted_from && b.blow <= count)
            .collect();
        let n_counted = counted.len() as u32;
        let sum = |f: &dyn Fn(&BlowResult) -> f64| counted.iter().map(|b| f(b)).sum::<f64>();
        let mean = |f: &dyn Fn(&BlowResult) -> f64| {
            if counted.is_empty() {
                0.0
            } else {
                sum(f) / counted.len() as f64
            }
        };
        let set = sum(&|b| b.penetration);
        let n = (n_counted > 0 && set > 0.0).then(|| SPT_DEPTH * n_counted as f64 / set);
        let er = mean(&|b| b.er);
        let r_ps: Vec<f64> = counted.iter().filter_map(|b| b.r_p).collect();
        let incomplete = if let Some(why) = cut {
            Some(why)
        } else if let Some(b) = blows.iter().find(|b| b.end != BlowEnd::Rest) {
            Some(format!(
                "blow {} ended by {}, not at rest",
                b.blow,
                match b.end {
                    BlowEnd::MaxDuration => "blow.max_duration",
                    _ => "cancellation",
                }
            ))
        } else if n_counted < (count + 1).saturating_sub(counted_from) {
            Some(format!("{} of the {} blows ran", blows.len(), count))
        } else if set <= 0.0 {
            Some(format!(
                "the counted set is {:.3} mm, not positive",
                set * 1e3
            ))
        } else {
            None
        };
        Sequence {
            counted_from,
            count,
            blows_counted: n_counted,
            counted_set: set,
            n,
            er,
            n60: n.map(|n| n * er / ER_REFERENCE),
            w_h: mean(&|b| b.w_h),
            u_r: mean(&|b| b.u_r),
            e_blow: mean(&|b| b.e_blow),
            r_eff: (set > 0.0 && n_counted > 0).then(|| sum(&|b| b.e_blow) / set),
            r_p: (!r_ps.is_empty()).then(|| r_ps.iter().sum::<f64>() / r_ps.len() as f64),
            er_top: mean(&|b| b.er_top),
            // Case files from before er_top was measured read it as 0.
            n60_top: n
                .filter(|_| mean(&|b| b.er_top) > 0.0)
                .map(|n| n * mean(&|b| b.er_top) / ER_REFERENCE),
            e_soil: mean(&|b| b.e_soil),
            er_first: counted
                .iter()
                .map(|b| b.er_first())
                .sum::<Option<f64>>()
                .filter(|_| !counted.is_empty())
                .map(|s| s / counted.len() as f64),
            complete: incomplete.is_none(),
            incomplete,
        }
    }
}
