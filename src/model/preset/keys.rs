//! What decides a checkpoint: the hashes of the specimen, the installation and the seated
//! state, and the derived values they contain.

use super::{Blow, BlowWalls, Gravity, Numerics, Preset, RodSpec};
use serde::Serialize;
use sha2::{Digest, Sha256};

impl Preset {
    /// Hash of the parts that decide the prepared specimen (not the rod, blow or recording),
    /// so a blow-only change reuses the specimen checkpoint.
    pub fn specimen_hash(&self) -> String {
        // Neither the installation's density scaling and Δt nor the blow's own Δt touches
        // the specimen.
        let numerics = Numerics {
            install_density_scale: 1.0,
            blow_dt_fraction: None,
            install_dt_fraction: None,
            settle_dt_fraction: None,
            seat_dt_fraction: None,
            settle_rod_inertia: None,
            settle_inertia_diameter: None,
            ..self.numerics.clone()
        };
        let key = serde_json::json!({
            "seed": self.seed, "sand": self.sand, "chamber": self.chamber,
            "specimen": self.specimen, "numerics": numerics,
            "damping_prepare": self.damping.prepare, "gravity": self.gravity,
        });
        hex_sha256(key.to_string().as_bytes())
    }

    /// Hash of the whole preset (every field, as written back to TOML): a study's case
    /// file records it, so a file made from another preset is not mistaken for its case.
    pub fn hash(&self) -> String {
        hex_sha256(toml::to_string(self).unwrap_or_default().as_bytes())
    }

    /// Hash of what decides one case's physics: the whole preset without its `[sweep]`, so
    /// a case keeps its key when a study adds seeds or sweep points around it, and without
    /// the blows' overlap cap, which changes nothing until a contact reaches it: a case file
    /// records its cap, and a study decides from the file whether the case needs running
    /// again under another ([`crate::run::study::CaseKey`]).
    pub fn case_hash(&self) -> String {
        let mut case = self.without_sweep();
        if let Some(b) = case.blow.as_mut() {
            b.overlap_cap = None;
        }
        case.hash()
    }

    /// The case hash that files written before [`Preset::case_hash`] left out the blows'
    /// overlap cap record: the whole preset without its `[sweep]`. The same as
    /// [`Preset::case_hash`] for a preset that does not set `blow.overlap_cap`.
    pub fn case_hash_with_cap(&self) -> String {
        self.without_sweep().hash()
    }

    /// The case this preset runs: itself without its `[sweep]`.
    fn without_sweep(&self) -> Preset {
        Preset {
            sweep: None,
            ..self.clone()
        }
    }

    /// The tip's smallest distance above the base plate through a sequence, m:
    /// `blow.min_clearance`, else 8·D50.
    pub fn min_clearance(&self) -> f64 {
        self.blow
            .as_ref()
            .and_then(|b| b.min_clearance)
            .unwrap_or(8.0 * self.sand.d50())
    }

    /// The overlap cap while installing: `install.overlap_cap`, else `numerics.overlap_cap`.
    pub fn install_overlap_cap(&self) -> f64 {
        self.install
            .as_ref()
            .and_then(|i| i.overlap_cap)
            .unwrap_or(self.numerics.overlap_cap)
    }

    /// The installation's push capacity, N (`install.max_force`, else the peak hammer force
    /// at η_d = 1); infinite without a rod or an installation.
    pub fn push_limit(&self) -> f64 {
        let (Some(rod), Some(inst)) = (&self.rod, &self.install) else {
            return f64::INFINITY;
        };
        inst.max_force.unwrap_or_else(|| {
            let hammer = self.hammer.clone().unwrap_or_default();
            crate::sim::driving::Fairhurst::new(
                &hammer.params(),
                1.0,
                rod.area,
                rod.density,
                rod.length,
                self.gravity.acceleration,
            )
            .f_max
        })
    }

    /// Hash of what decides the installed state: the specimen plus the rod's geometry and
    /// contact material and the installation. Rod length and density are left out: the push
    /// is velocity-controlled, so the rod's mass does not matter, and a rod-length study can
    /// start every case from one installed state.
    pub fn install_hash(&self) -> String {
        let rod = self.rod.as_ref().map(|r| {
            serde_json::json!({"G": r.shear_modulus, "nu": r.poisson, "mu": r.friction,
                               "d": r.diameter})
        });
        let mut key = serde_json::json!({
            "specimen": self.specimen_hash(), "rod": rod, "install": self.install,
            "install_density_scale": self.numerics.install_density_scale,
            "push_limit": self.push_limit(),
        });
        // Only when it differs from `dt_fraction` (already in the specimen's key), so the
        // installations made before the field existed keep their key.
        let f = self.numerics.install_fraction();
        if f != self.numerics.dt_fraction {
            key["install_dt_fraction"] = f.into();
        }
        hex_sha256(key.to_string().as_bytes())
    }
}

/// The settling criterion (model.md §5): rod speed, how long, unbalanced-force ratio and
/// servo-wall speed. Its key is the list `[velocity, duration, unbalanced, wall_speed]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(into = "[f64; 4]")]
pub struct Rest {
    pub velocity: f64,
    pub duration: f64,
    pub unbalanced: f64,
    pub wall_speed: f64,
}

impl From<Rest> for [f64; 4] {
    fn from(r: Rest) -> Self {
        [r.velocity, r.duration, r.unbalanced, r.wall_speed]
    }
}

impl Blow {
    /// The settling criterion of seating and of every blow.
    pub fn rest(&self) -> Rest {
        Rest {
            velocity: self.rest_velocity,
            duration: self.rest_duration,
            unbalanced: self.rest_unbalanced,
            wall_speed: self.rest_wall_speed,
        }
    }
}

/// Everything seating (model.md §5.1) reads beyond the installed state, declared once: the
/// seated state's checkpoint key is this struct as JSON, and `phases::seat` takes its
/// settings from it and from nothing else, so a field it reads cannot be left out of the
/// key. The field names are the key's.
#[derive(Debug, Clone, Serialize)]
pub struct SeatingInputs {
    /// The installed state's key ([`Preset::install_hash`]).
    pub installed: String,
    /// The whole rod (its mass sets the sink).
    pub rod: Option<RodSpec>,
    pub walls: BlowWalls,
    pub servo_response: Option<f64>,
    pub rest: Rest,
    pub max_duration: f64,
    /// Seating's damping (under the key `settle`, which it was before seating had its own
    /// field).
    pub settle: f64,
    /// Seating's Δt fraction (under the key `blow_fraction`, seating's fraction before it
    /// had its own field).
    #[serde(rename = "blow_fraction")]
    pub dt_fraction: f64,
    pub gravity: Gravity,
    /// The servo walls' target, Pa: the specimen's confinement, already in `installed`.
    #[serde(skip)]
    pub confinement: f64,
}

impl Preset {
    /// What seating reads (the defaults of `[blow]` without one). A rod-length study seats
    /// once per length and seed; an η_d study once per seed.
    pub fn seating_inputs(&self) -> SeatingInputs {
        let b = self.blow.clone().unwrap_or_default();
        SeatingInputs {
            installed: self.install_hash(),
            rod: self.rod.clone(),
            walls: b.walls,
            servo_response: b.servo_response,
            rest: b.rest(),
            max_duration: b.seating_max_duration(),
            settle: self.damping.seat(),
            dt_fraction: self.numerics.seat_fraction(),
            gravity: self.gravity.clone(),
            confinement: self.specimen.confinement,
        }
    }

    /// Hash of what decides the seated state: [`SeatingInputs`].
    pub fn seating_hash(&self) -> String {
        let key = serde_json::to_value(self.seating_inputs()).unwrap_or_default();
        hex_sha256(key.to_string().as_bytes())
    }
}

fn hex_sha256(bytes: &[u8]) -> String {
    let d = Sha256::digest(bytes);
    d.iter().map(|b| format!("{b:02x}")).collect()
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    /// The checkpoint keys of every shipped preset (as is, under `wave`, with a 3 m rod), the
    /// first 16 hex digits of the specimen, installed and seated keys: stored checkpoints
    /// stay valid only while these hold. Seating reads nothing of the driving model, so
    /// `wave` seats from the same state.
    const PINNED: &[(&str, &str, &str, &str, &str)] = &[
        (
            "tiny",
            "",
            "d0463d5038e51d9c",
            "2414b0148de8592a",
            "361b07e29d4ebb3b",
        ),
        (
            "tiny",
            "driving.model=wave",
            "d0463d5038e51d9c",
            "2414b0148de8592a",
            "361b07e29d4ebb3b",
        ),
        (
            "tiny",
            "rod.length=3.0",
            "d0463d5038e51d9c",
            "2414b0148de8592a",
            "317fdbe13aa416d4",
        ),
        (
            "quick",
            "",
            "ea29475d4da82c88",
            "9c12794eeaae3e2f",
            "defd40c8bf20e2c9",
        ),
        (
            "quick",
            "driving.model=wave",
            "ea29475d4da82c88",
            "9c12794eeaae3e2f",
            "defd40c8bf20e2c9",
        ),
        (
            "quick",
            "rod.length=3.0",
            "ea29475d4da82c88",
            "9c12794eeaae3e2f",
            "56e8f35db0288bf6",
        ),
        (
            "quick-energy",
            "",
            "cc90e03d1911aea7",
            "ad74c0d8d657214d",
            "480a6bb69b9da735",
        ),
        (
            "quick-energy",
            "driving.model=wave",
            "cc90e03d1911aea7",
            "ad74c0d8d657214d",
            "480a6bb69b9da735",
        ),
        (
            "quick-energy",
            "rod.length=3.0",
            "cc90e03d1911aea7",
            "ad74c0d8d657214d",
            "4382d9333bd00c6a",
        ),
        (
            "quick-rod-length",
            "",
            "cc90e03d1911aea7",
            "ad74c0d8d657214d",
            "480a6bb69b9da735",
        ),
        (
            "quick-rod-length",
            "driving.model=wave",
            "cc90e03d1911aea7",
            "ad74c0d8d657214d",
            "480a6bb69b9da735",
        ),
        (
            "quick-rod-length",
            "rod.length=3.0",
            "cc90e03d1911aea7",
            "ad74c0d8d657214d",
            "4382d9333bd00c6a",
        ),
        (
            "quick-rod-length-wave",
            "",
            "cc90e03d1911aea7",
            "ad74c0d8d657214d",
            "480a6bb69b9da735",
        ),
        (
            "quick-rod-length-wave",
            "driving.model=wave",
            "cc90e03d1911aea7",
            "ad74c0d8d657214d",
            "480a6bb69b9da735",
        ),
        (
            "quick-rod-length-wave",
            "rod.length=3.0",
            "cc90e03d1911aea7",
            "ad74c0d8d657214d",
            "4382d9333bd00c6a",
        ),
        (
            "quick-confinement",
            "",
            "cc90e03d1911aea7",
            "40da3f6ed3b3eb7b",
            "310a6505f961832f",
        ),
        (
            "quick-confinement",
            "driving.model=wave",
            "cc90e03d1911aea7",
            "40da3f6ed3b3eb7b",
            "310a6505f961832f",
        ),
        (
            "quick-confinement",
            "rod.length=3.0",
            "cc90e03d1911aea7",
            "40da3f6ed3b3eb7b",
            "3f92c3f03d3702b8",
        ),
        (
            "paper",
            "",
            "a1b2fe82353f560a",
            "bb8178ead7376811",
            "16079e78b6739806",
        ),
        (
            "paper",
            "driving.model=wave",
            "a1b2fe82353f560a",
            "bb8178ead7376811",
            "16079e78b6739806",
        ),
        (
            "paper",
            "rod.length=3.0",
            "a1b2fe82353f560a",
            "bb8178ead7376811",
            "90ffd5888fb843ed",
        ),
        (
            "paper-energy",
            "",
            "a1b2fe82353f560a",
            "bb8178ead7376811",
            "16079e78b6739806",
        ),
        (
            "paper-energy",
            "driving.model=wave",
            "a1b2fe82353f560a",
            "bb8178ead7376811",
            "16079e78b6739806",
        ),
        (
            "paper-energy",
            "rod.length=3.0",
            "a1b2fe82353f560a",
            "bb8178ead7376811",
            "90ffd5888fb843ed",
        ),
        (
            "paper-rod-length",
            "",
            "a1b2fe82353f560a",
            "bb8178ead7376811",
            "16079e78b6739806",
        ),
        (
            "paper-rod-length",
            "driving.model=wave",
            "a1b2fe82353f560a",
            "bb8178ead7376811",
            "16079e78b6739806",
        ),
        (
            "paper-rod-length",
            "rod.length=3.0",
            "a1b2fe82353f560a",
            "bb8178ead7376811",
            "90ffd5888fb843ed",
        ),
        (
            "paper-rod-length-wave",
            "",
            "a1b2fe82353f560a",
            "bb8178ead7376811",
            "c9d063be1d6352a0",
        ),
        (
            "paper-rod-length-wave",
            "driving.model=wave",
            "a1b2fe82353f560a",
            "bb8178ead7376811",
            "c9d063be1d6352a0",
        ),
        (
            "paper-rod-length-wave",
            "rod.length=3.0",
            "a1b2fe82353f560a",
            "bb8178ead7376811",
            "3031ac62efa90de8",
        ),
        (
            "paper-confinement",
            "",
            "a1b2fe82353f560a",
            "bb8178ead7376811",
            "16079e78b6739806",
        ),
        (
            "paper-confinement",
            "driving.model=wave",
            "a1b2fe82353f560a",
            "bb8178ead7376811",
            "16079e78b6739806",
        ),
        (
            "paper-confinement",
            "rod.length=3.0",
            "a1b2fe82353f560a",
            "bb8178ead7376811",
            "90ffd5888fb843ed",
        ),
    ];

    #[test]
    fn the_checkpoint_keys_of_the_shipped_presets_keep_their_values() {
        for &(name, set, specimen, install, seating) in PINNED {
            let text = crate::model::embedded::PRESETS
                .iter()
                .find(|(n, _)| *n == name)
                .unwrap()
                .1;
            let sets: Vec<String> = [set]
                .into_iter()
                .filter(|s| !s.is_empty())
                .map(String::from)
                .collect();
            let p = Preset::from_toml_str(text, name, &sets).unwrap();
            let got = (
                &p.specimen_hash()[..16],
                &p.install_hash()[..16],
                &p.seating_hash()[..16],
            );
            assert_eq!(got, (specimen, install, seating), "{name} {set}");
        }
        assert_eq!(PINNED.len(), 3 * crate::model::embedded::PRESETS.len());
    }
}
