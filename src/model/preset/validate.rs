//! Validation: every bad field named with the reason and the value, all at once.

use super::{FieldError, Preset, PresetError};

impl Preset {
    /// Validate every field; all bad fields are reported at once.
    pub fn validated(self, origin: &str) -> Result<Preset, PresetError> {
        let errors = self.validate();
        if errors.is_empty() {
            Ok(self)
        } else {
            Err(PresetError::Invalid {
                path: origin.to_string(),
                errors,
            })
        }
    }

    /// All field errors of this preset.
    pub fn validate(&self) -> Vec<FieldError> {
        let mut v = Validator::default();
        if self.name.trim().is_empty() {
            v.err("name", "must not be empty, got ''".into());
        }
        let s = &self.sand;
        v.positive("sand.shear_modulus", s.shear_modulus);
        v.poisson("sand.poisson", s.poisson);
        v.range_closed("sand.friction", s.friction, 0.0, 10.0);
        v.positive("sand.density", s.density);
        v.grading("sand.grading", &s.grading);
        let c = &self.chamber;
        v.positive("chamber.diameter", c.diameter);
        v.positive("chamber.height", c.height);
        v.positive("chamber.wall_shear_modulus", c.wall_shear_modulus);
        v.poisson("chamber.wall_poisson", c.wall_poisson);
        v.range_closed("chamber.wall_friction", c.wall_friction, 0.0, 10.0);
        let sp = &self.specimen;
        v.range_open("specimen.porosity", sp.porosity, 0.25, 0.6);
        // Zero confinement: without gravity a packing at zero stress has no contacts, and
        // with it the servo can never meet a zero target on the bottom wall, so the
        // specimen cannot be "prepared to a stress". Refused before any work.
        if v.finite("specimen.confinement", sp.confinement) && sp.confinement <= 0.0 {
            v.err(
                "specimen.confinement",
                format!(
                    "must be positive: a specimen cannot be prepared to a servo target of {} Pa (no contacts without gravity, an unreachable target with it), got {}",
                    sp.confinement, sp.confinement
                ),
            );
        }
        v.non_negative("specimen.initial_stress", sp.initial_stress);
        v.range_closed("specimen.prep_friction", sp.prep_friction, 0.0, 10.0);
        v.range_open(
            "specimen.initial_radius_factor",
            sp.initial_radius_factor,
            0.0,
            1.0,
        );
        v.range_open("specimen.stress_tolerance", sp.stress_tolerance, 0.0, 0.5);
        v.range_open("specimen.unbalanced_ratio", sp.unbalanced_ratio, 0.0, 1.0);
        let n = &self.numerics;
        // Δt at or above the critical step of the stiffest contact is unstable for any contact.
        v.range_open("numerics.dt_fraction", n.dt_fraction, 0.0, 1.0);
        if let Some(f) = n.install_dt_fraction {
            v.range_open("numerics.install_dt_fraction", f, 0.0, 1.0);
        }
        if let Some(f) = n.blow_dt_fraction {
            v.range_open("numerics.blow_dt_fraction", f, 0.0, 1.0);
        }
        v.range_closed("numerics.density_scale", n.density_scale, 1.0, 1e6);
        v.range_closed(
            "numerics.install_density_scale",
            n.install_density_scale,
            1.0,
            1e6,
        );
        v.range_open("numerics.skin_fraction", n.skin_fraction, 0.0, 2.0);
        // At half a radius a grain is halfway into a wall or a neighbour: no contact law holds there.
        v.range_open("numerics.overlap_cap", n.overlap_cap, 0.0, 0.5);
        if n.max_stage_steps == 0 {
            v.err(
                "numerics.max_stage_steps",
                "must be at least 1, got 0".into(),
            );
        }
        v.range_closed_open("damping.prepare", self.damping.prepare, 0.0, 1.0);
        v.range_closed_open("damping.blow", self.damping.blow, 0.0, 1.0);
        if let Some(a) = self.damping.settle {
            v.range_closed_open("damping.settle", a, 0.0, 1.0);
        }
        if let Some(a) = self.damping.seat {
            v.range_closed_open("damping.seat", a, 0.0, 1.0);
        }
        v.positive("gravity.acceleration", self.gravity.acceleration);
        if let Some(r) = &self.rod {
            v.positive("rod.shear_modulus", r.shear_modulus);
            v.poisson("rod.poisson", r.poisson);
            v.range_closed("rod.friction", r.friction, 0.0, 10.0);
            v.positive("rod.density", r.density);
            v.positive("rod.length", r.length);
            v.positive("rod.diameter", r.diameter);
            v.positive("rod.area", r.area);
            if r.diameter > 0.0 && r.area > std::f64::consts::PI * r.diameter * r.diameter / 4.0 {
                v.err(
                    "rod.area",
                    format!(
                        "must not exceed the full section π d²/4 = {:.6} m², got {}",
                        std::f64::consts::PI * r.diameter * r.diameter / 4.0,
                        r.area
                    ),
                );
            }
            if r.diameter >= c.diameter * 0.5 {
                v.err(
                    "rod.diameter",
                    format!(
                        "must be below half the chamber diameter ({} m), got {}",
                        c.diameter * 0.5,
                        r.diameter
                    ),
                );
            }
            if self.install.is_none() {
                v.err("install", "section is required with [rod]".into());
            }
        }
        if let Some(i) = &self.install {
            if self.rod.is_none() {
                v.err("install", "needs a [rod] section".into());
            }
            v.positive("install.depth", i.depth);
            v.positive("install.speed", i.speed);
            v.non_negative("install.pullback", i.pullback);
            if let Some(f) = i.max_force {
                v.positive("install.max_force", f);
            }
            if let Some(cap) = i.overlap_cap {
                v.range_open("install.overlap_cap", cap, 0.0, 0.5);
            }
            if let Some(tau) = i.servo_response {
                v.positive("install.servo_response", tau);
            }
            if i.depth >= c.height {
                v.err(
                    "install.depth",
                    format!(
                        "must be less than chamber.height ({} m), got {}",
                        c.height, i.depth
                    ),
                );
            }
            if i.pullback >= i.depth {
                v.err(
                    "install.pullback",
                    format!(
                        "must be less than install.depth ({}), got {}",
                        i.depth, i.pullback
                    ),
                );
            }
        }
        if let Some(h) = &self.hammer {
            v.positive("hammer.mass", h.mass);
            v.positive("hammer.drop", h.drop);
            v.positive("hammer.length", h.length);
            v.positive("hammer.area", h.area);
            v.positive("hammer.modulus", h.modulus);
            v.positive("hammer.wave_speed", h.wave_speed);
        }
        v.positive("driving.cell", self.driving.cell);
        if self.driving.model == super::DrivingModel::Wave {
            if let (Some(h), Some(r)) = (&self.hammer, &self.rod) {
                // The bars' wave speed is the steel's; a preset that says otherwise would
                // have the two models disagree on 2L/c and 2l/c.
                let c = (h.modulus / r.density).sqrt();
                if (h.wave_speed / c - 1.0).abs() > 1e-3 {
                    v.err(
                        "hammer.wave_speed",
                        format!(
                            "must equal √(hammer.modulus / rod.density) = {c:.1} m/s within 0.1 % under driving.model = \"wave\", got {}",
                            h.wave_speed
                        ),
                    );
                }
                if self.driving.cell > h.length.min(r.length) {
                    v.err(
                        "driving.cell",
                        format!(
                            "must not exceed the hammer's or the rod's length ({} m), got {}",
                            h.length.min(r.length),
                            self.driving.cell
                        ),
                    );
                }
            }
        }
        if let Some(b) = &self.blow {
            if self.rod.is_none() {
                v.err("blow", "needs a [rod] section".into());
            }
            if self.hammer.is_none() {
                v.err("blow", "needs a [hammer] section".into());
            }
            v.range_open("blow.eta_d", b.eta_d, 0.0, 10.0);
            if b.count == 0 || b.count > 1000 {
                v.err(
                    "blow.count",
                    format!("must lie in [1, 1000], got {}", b.count),
                );
            }
            v.positive("blow.rest_velocity", b.rest_velocity);
            v.non_negative("blow.rest_duration", b.rest_duration);
            v.range_open("blow.rest_unbalanced", b.rest_unbalanced, 0.0, 1.0);
            v.positive("blow.rest_wall_speed", b.rest_wall_speed);
            v.positive("blow.max_duration", b.max_duration);
            v.non_negative("blow.switch_delay", b.switch_delay);
            if let Some(tau) = b.servo_response {
                v.positive("blow.servo_response", tau);
            }
            if b.switch_delay >= b.max_duration {
                v.err(
                    "blow.switch_delay",
                    format!(
                        "must be less than blow.max_duration ({} s), got {}",
                        b.max_duration, b.switch_delay
                    ),
                );
            }
        }
        if let Some(sw) = &self.sweep {
            if self.blow.is_none() {
                v.err("sweep", "needs a [blow] section".into());
            }
            for (k, e) in sw.eta_d.iter().enumerate() {
                v.range_open(&format!("sweep.eta_d[{k}]"), *e, 0.0, 10.0);
            }
            for (k, l) in sw.rod_length.iter().enumerate() {
                v.positive(&format!("sweep.rod_length[{k}]"), *l);
            }
            for (k, c) in sw.confinement.iter().enumerate() {
                let field = format!("sweep.confinement[{k}]");
                if v.finite(&field, *c) && *c <= self.specimen.initial_stress {
                    v.err(
                        &field,
                        format!(
                            "must exceed specimen.initial_stress ({} Pa): the specimen is compressed from there to it, got {c}",
                            self.specimen.initial_stress
                        ),
                    );
                }
                if sw.confinement[..k].contains(c) {
                    v.err(
                        &field,
                        format!("repeats {c} Pa: each value is one sweep point"),
                    );
                }
            }
            for (k, s) in sw.seeds.iter().enumerate() {
                if sw.seeds[..k].contains(s) {
                    v.err(
                        &format!("sweep.seeds[{k}]"),
                        format!("repeats seed {s}: each seed is one realisation of the packing"),
                    );
                }
            }
        }
        let rc = &self.record;
        if rc.every_steps == 0 {
            v.err("record.every_steps", "must be at least 1, got 0".into());
        }
        v.non_negative("record.every_sim_time", rc.every_sim_time);
        v.positive("record.subset_width", rc.subset_width);
        v.errors
    }
}

#[derive(Default)]
struct Validator {
    errors: Vec<FieldError>,
}

impl Validator {
    fn err(&mut self, field: &str, message: String) {
        self.errors.push(FieldError {
            field: field.to_string(),
            message,
        });
    }
    fn finite(&mut self, field: &str, x: f64) -> bool {
        if x.is_finite() {
            true
        } else {
            self.err(field, format!("must be a finite number, got {x}"));
            false
        }
    }
    fn positive(&mut self, field: &str, x: f64) {
        if self.finite(field, x) && x <= 0.0 {
            self.err(field, format!("must be positive, got {x}"));
        }
    }
    fn non_negative(&mut self, field: &str, x: f64) {
        if self.finite(field, x) && x < 0.0 {
            self.err(field, format!("must not be negative, got {x}"));
        }
    }
    fn poisson(&mut self, field: &str, x: f64) {
        if self.finite(field, x) && !(x > -1.0 && x < 0.5) {
            self.err(
                field,
                format!("must lie in (-1, 0.5) for an isotropic solid, got {x}"),
            );
        }
    }
    fn range_open(&mut self, field: &str, x: f64, lo: f64, hi: f64) {
        if self.finite(field, x) && !(x > lo && x < hi) {
            self.err(field, format!("must lie in ({lo}, {hi}), got {x}"));
        }
    }
    fn range_closed(&mut self, field: &str, x: f64, lo: f64, hi: f64) {
        if self.finite(field, x) && !(x >= lo && x <= hi) {
            self.err(field, format!("must lie in [{lo}, {hi}], got {x}"));
        }
    }
    fn range_closed_open(&mut self, field: &str, x: f64, lo: f64, hi: f64) {
        if self.finite(field, x) && !(x >= lo && x < hi) {
            self.err(field, format!("must lie in [{lo}, {hi}), got {x}"));
        }
    }
    fn grading(&mut self, field: &str, g: &[[f64; 2]]) {
        if g.len() < 2 {
            self.err(
                field,
                format!(
                    "needs at least two (diameter, % passing) rows, got {}",
                    g.len()
                ),
            );
            return;
        }
        for (k, [d, p]) in g.iter().enumerate() {
            if !(d.is_finite() && *d > 0.0) {
                self.err(
                    field,
                    format!("row {k}: diameter must be positive, got {d}"),
                );
            }
            if !(p.is_finite() && (0.0..=100.0).contains(p)) {
                self.err(
                    field,
                    format!("row {k}: % passing must lie in [0, 100], got {p}"),
                );
            }
            if k > 0 && (g[k - 1][0] >= *d || g[k - 1][1] > *p) {
                self.err(
                    field,
                    format!("row {k}: diameters must increase and % passing must not fall, got {d} after {}", g[k - 1][0]),
                );
            }
        }
        if g[g.len() - 1][1] != 100.0 {
            self.err(
                field,
                format!("last row must be 100 % passing, got {}", g[g.len() - 1][1]),
            );
        }
    }
}
