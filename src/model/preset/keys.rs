//! What decides a checkpoint: the hashes of the specimen, the installation and the seated
//! state, and the derived values they contain.

use super::{Numerics, Preset};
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
    /// a case keeps its key when a study adds seeds or sweep points around it.
    pub fn case_hash(&self) -> String {
        let case = Preset {
            sweep: None,
            ..self.clone()
        };
        case.hash()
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

impl Preset {
    /// Hash of what decides the seated state: the installed state, the whole rod (its mass
    /// sets the sink), the blows' walls and servo, the settling criterion, seating's damping
    /// (under the key `settle`, which it was before seating had its own field), and
    /// the blow's Δt fraction (seating runs at it). A rod-length study seats once per length
    /// and seed; an η_d study once per seed.
    pub fn seating_hash(&self) -> String {
        let b = self.blow.clone().unwrap_or_default();
        let key = serde_json::json!({
            "installed": self.install_hash(), "rod": self.rod, "walls": b.walls,
            "servo_response": b.servo_response,
            "rest": [b.rest_velocity, b.rest_duration, b.rest_unbalanced, b.rest_wall_speed],
            "max_duration": b.max_duration, "settle": self.damping.seat(),
            "blow_fraction": self.numerics.blow_fraction(), "gravity": self.gravity,
        });
        hex_sha256(key.to_string().as_bytes())
    }
}

fn hex_sha256(bytes: &[u8]) -> String {
    let d = Sha256::digest(bytes);
    d.iter().map(|b| format!("{b:02x}")).collect()
}
