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
        self.validate_materials(&mut v);
        self.validate_specimen(&mut v);
        self.validate_rod_and_install(&mut v);
        self.validate_hammer_and_blow(&mut v);
        self.validate_sweep_and_record(&mut v);
        v.errors
    }

    /// The sand and the chamber.
    fn validate_materials(&self, v: &mut Validator) {
        if self.name.trim().is_empty() {
            v.err("name", "must not be empty, got ''".into());
        }
        let s = &self.sand;
        v.positive("sand.shear_modulus", s.shear_modulus);
        v.within(
            "sand.shear_modulus",
            s.shear_modulus,
            (1e8, 1e12),
            "Pa",
            "Δt goes as 1/√G, and the extreme suite runs grains up to 100× the paper's 9 GPa (particle-g-x100); below 0.1 GPa the confinement's Hertz overlaps pass the overlap cap",
        );
        v.poisson("sand.poisson", s.poisson);
        v.range_closed("sand.friction", s.friction, 0.0, 10.0);
        v.positive("sand.density", s.density);
        v.within("sand.density", s.density, DENSITY, "kg/m³", DENSITY_WHY);
        v.grading("sand.grading", &s.grading);
        let c = &self.chamber;
        v.positive("chamber.diameter", c.diameter);
        v.within(
            "chamber.diameter",
            c.diameter,
            (0.05, 2.0),
            "m",
            "the scene is the paper's calibration chamber (0.76 m, Table 2) and its scaled-down test versions; a wider one is a different model and holds millions of grains",
        );
        v.positive("chamber.height", c.height);
        v.within(
            "chamber.height",
            c.height,
            (0.05, 2.0),
            "m",
            "the scene is the paper's calibration chamber (0.5 m, Table 2) and its scaled-down test versions; a taller one is a different model and holds millions of grains",
        );
        v.positive("chamber.wall_shear_modulus", c.wall_shear_modulus);
        v.poisson("chamber.wall_poisson", c.wall_poisson);
        v.range_closed("chamber.wall_friction", c.wall_friction, 0.0, 10.0);
    }

    /// The specimen and the numerics, damping and gravity of its preparation.
    fn validate_specimen(&self, v: &mut Validator) {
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
        v.within(
            "specimen.confinement",
            sp.confinement,
            CONFINEMENT,
            "Pa",
            CONFINEMENT_WHY,
        );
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
        v.fraction("numerics.dt_fraction", n.dt_fraction);
        if let Some(f) = n.install_dt_fraction {
            v.range_open("numerics.install_dt_fraction", f, 0.0, 1.0);
            v.fraction("numerics.install_dt_fraction", f);
        }
        if let Some(f) = n.seat_dt_fraction {
            v.range_open("numerics.seat_dt_fraction", f, 0.0, 1.0);
            v.fraction("numerics.seat_dt_fraction", f);
        }
        if let Some(f) = n.settle_dt_fraction {
            v.range_open("numerics.settle_dt_fraction", f, 0.0, 1.0);
            v.fraction("numerics.settle_dt_fraction", f);
        }
        if let Some(s) = n.settle_rod_inertia {
            v.range_open_closed("numerics.settle_rod_inertia", s, 0.0, 1.0);
            // Under `wave` the rod is a bar of its own mass, not the rigid body this scales.
            if s != 1.0 && self.driving.model == super::DrivingModel::Wave {
                v.err(
                    "numerics.settle_rod_inertia",
                    format!("scales the rigid rod only; driving.model = \"wave\" keeps the bars' mass, got {s}"),
                );
            }
        }
        if let Some(d) = n.settle_inertia_diameter {
            // A floor above the largest grain would make every grain heavier than any is.
            let d_max = self.sand.grading.last().map_or(0.0, |r| r[0]);
            v.range_open_closed("numerics.settle_inertia_diameter", d, 0.0, d_max);
        }
        if let Some(f) = n.blow_dt_fraction {
            v.range_open("numerics.blow_dt_fraction", f, 0.0, 1.0);
            v.fraction("numerics.blow_dt_fraction", f);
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
        if n.max_stage_steps == 0 || n.max_stage_steps > 10_000_000 {
            v.err(
                "numerics.max_stage_steps",
                format!(
                    "must lie in [1, 10000000] (a budget, not a target: the shipped presets give 100000–400000, and a stage not settled in 10⁷ steps has stalled), got {}",
                    n.max_stage_steps
                ),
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
    }

    /// The rod and its installation.
    fn validate_rod_and_install(&self, v: &mut Validator) {
        let c = &self.chamber;
        if let Some(r) = &self.rod {
            v.positive("rod.shear_modulus", r.shear_modulus);
            v.within(
                "rod.shear_modulus",
                r.shear_modulus,
                (9e8, 7.7e12),
                "Pa",
                "the extreme suite's range, from a rod 100× stiffer than steel (rod-stiff, stable) to one 85× softer (rod-soft, where grains already pass the overlap cap)",
            );
            v.poisson("rod.poisson", r.poisson);
            v.range_closed("rod.friction", r.friction, 0.0, 10.0);
            v.positive("rod.density", r.density);
            v.within("rod.density", r.density, DENSITY, "kg/m³", DENSITY_WHY);
            v.positive("rod.length", r.length);
            v.within("rod.length", r.length, ROD_LENGTH, "m", ROD_LENGTH_WHY);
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
            v.within(
                "install.speed",
                i.speed,
                (0.02, 2.0),
                "m/s",
                "the push is quasi-static (model.md §5: 0.4 m/s); from the CPT standard's 20 mm/s (EN ISO 22476-1) to 5× the paper's speed, beyond which no push has been checked",
            );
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
    }

    /// The hammer, the driving model and the blow protocol.
    fn validate_hammer_and_blow(&self, v: &mut Validator) {
        if let Some(h) = &self.hammer {
            v.positive("hammer.mass", h.mass);
            v.within(
                "hammer.mass",
                h.mass,
                (10.0, 127.0),
                "kg",
                "from the lightest standard hammer (10 kg, DPL in EN ISO 22476-2) to twice the SPT's 63.5 kg (EN ISO 22476-3); it sets the energy m_h·g·h that ER is measured against",
            );
            v.positive("hammer.drop", h.drop);
            v.within(
                "hammer.drop",
                h.drop,
                (0.0304, 3.04),
                "m",
                "F_max goes as √h, and the extreme suite holds the blow stable from 0.2 to 2 times the standard's force (eta-0.2, eta-2), that is from 0.04 to 4 times the standard's 0.76 m",
            );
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
            if let Some(j) = b.counted_from {
                if j == 0 || j > b.count {
                    v.err(
                        "blow.counted_from",
                        format!(
                            "must lie in [1, blow.count = {}] (the first counted blow), got {j}",
                            b.count
                        ),
                    );
                }
            }
            if let Some(c) = b.min_clearance {
                v.non_negative("blow.min_clearance", c);
            }
            v.positive("blow.rest_velocity", b.rest_velocity);
            v.non_negative("blow.rest_duration", b.rest_duration);
            v.range_open("blow.rest_unbalanced", b.rest_unbalanced, 0.0, 1.0);
            v.positive("blow.rest_wall_speed", b.rest_wall_speed);
            if let Some(f) = b.unread_rest_factor {
                v.positive("blow.unread_rest_factor", f);
                v.within(
                    "blow.unread_rest_factor",
                    f,
                    (1.0, 1000.0),
                    "",
                    "a factor on the rest criterion of the blows no count reads: below 1 would be stricter than the read blows",
                );
            }
            v.positive("blow.max_duration", b.max_duration);
            if let Some(cap) = b.overlap_cap {
                v.range_open("blow.overlap_cap", cap, 0.0, 0.5);
            }
            v.within(
                "blow.max_duration",
                b.max_duration,
                (1e-3, 10.0),
                "s",
                "a hard stop, not a target: a blow rests within the default 0.3 s, and each second of a blow is millions of steps",
            );
            if let Some(d) = b.seating_max_duration {
                v.positive("blow.seating_max_duration", d);
                v.within(
                    "blow.seating_max_duration",
                    d,
                    (1e-3, 10.0),
                    "s",
                    "a hard stop, not a target: seating rests well within the default 0.3 s",
                );
            }
            v.non_negative("blow.switch_delay", b.switch_delay);
            if let Some(f) = b.switch_wave_energy {
                v.range_open("blow.switch_wave_energy", f, 0.0, 1.0);
                if self.driving.model != super::DrivingModel::Wave {
                    v.err(
                        "blow.switch_wave_energy",
                        format!("waits for the rod bar's waves, which only driving.model = \"wave\" has, got {f}"),
                    );
                }
            }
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
    }

    /// The sweep and the recording.
    fn validate_sweep_and_record(&self, v: &mut Validator) {
        if let Some(sw) = &self.sweep {
            if self.blow.is_none() {
                v.err("sweep", "needs a [blow] section".into());
            }
            for (k, e) in sw.eta_d.iter().enumerate() {
                v.range_open(&format!("sweep.eta_d[{k}]"), *e, 0.0, 10.0);
            }
            for (k, l) in sw.rod_length.iter().enumerate() {
                let field = format!("sweep.rod_length[{k}]");
                v.positive(&field, *l);
                v.within(&field, *l, ROD_LENGTH, "m", ROD_LENGTH_WHY);
            }
            for (k, c) in sw.confinement.iter().enumerate() {
                let field = format!("sweep.confinement[{k}]");
                if v.finite(&field, *c) {
                    if *c <= self.specimen.initial_stress {
                        v.err(
                            &field,
                            format!(
                                "must exceed specimen.initial_stress ({} Pa): the specimen is compressed from there to it, got {c}",
                                self.specimen.initial_stress
                            ),
                        );
                    } else {
                        v.within(&field, *c, CONFINEMENT, "Pa", CONFINEMENT_WHY);
                    }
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
    }
}

/// The time-step fractions accepted (f < 1 is checked on its own), and why.
const DT_FRACTION: (f64, f64) = (1e-3, 1.0);
const DT_FRACTION_WHY: &str = "the steps go as 1/f: below 0.001, 200× under the default, a 0.3 s blow takes billions of steps, and the convergence ladder shows no gain below 0.1";

/// The densities of solids, kg/m³, and why.
const DENSITY: (f64, f64) = (100.0, 25_000.0);
const DENSITY_WHY: &str =
    "a solid's, from foams to the densest metals (quartz 2650, steel 8050); Δt goes as √ρ";

/// The widest grading accepted, as largest over smallest diameter.
const MAX_GRADING_SPAN: f64 = 10.0;

/// The rod lengths the model holds, m, and why.
const ROD_LENGTH: (f64, f64) = (1.0, 30.0);
const ROD_LENGTH_WHY: &str = "the extreme suite runs the rod stably from 1 m (rod-1m) to 30 m (rod-30m), around the paper's 3–12 m; the rod is rigid, so a longer one is a heavier impactor no field test has";

/// The confinements the model holds, Pa, and why.
const CONFINEMENT: (f64, f64) = (10e3, 2e6);
const CONFINEMENT_WHY: &str = "the extreme suite prepares and drives specimens stably from 10 kPa (confinement-10k) to 2 MPa (confinement-2M), around the paper's 100 kPa; beyond it grains pass the overlap cap";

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
    /// A finite positive value outside `[lo, hi]`, refused with the unit and the reason (a
    /// value that is not finite or not positive is reported by the caller's own check).
    fn within(&mut self, field: &str, x: f64, (lo, hi): (f64, f64), unit: &str, why: &str) {
        if x.is_finite() && x > 0.0 && !(lo..=hi).contains(&x) {
            self.err(
                field,
                format!(
                    "must lie in [{lo}, {hi}]{}{unit} ({why}), got {x}",
                    if unit.is_empty() { "" } else { " " }
                ),
            );
        }
    }
    /// A time-step fraction above the smallest accepted (one at or above 1 is refused by the
    /// caller's open-range check alone).
    fn fraction(&mut self, field: &str, x: f64) {
        if x < 1.0 {
            self.within(field, x, DT_FRACTION, "", DT_FRACTION_WHY);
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
    fn range_open_closed(&mut self, field: &str, x: f64, lo: f64, hi: f64) {
        if self.finite(field, x) && !(x > lo && x <= hi) {
            self.err(field, format!("must lie in ({lo}, {hi}], got {x}"));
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
        if g[0][1] != 0.0 {
            self.err(
                field,
                format!(
                    "first row must be 0 % passing: its diameter is the smallest grain, got {}",
                    g[0][1]
                ),
            );
        }
        let (d_min, d_max) = (g[0][0], g[g.len() - 1][0]);
        if d_min > 0.0 && d_max / d_min > MAX_GRADING_SPAN {
            self.err(
                field,
                format!(
                    "largest over smallest diameter must be at most {MAX_GRADING_SPAN} (the cell grid is sized by the largest grain and the step by the smallest; the extreme suite runs 5 (cell-many), the paper's NE34 2.5), got {:.3}",
                    d_max / d_min
                ),
            );
        }
        if g[g.len() - 1][1] != 100.0 {
            self.err(
                field,
                format!("last row must be 100 % passing, got {}", g[g.len() - 1][1]),
            );
        }
    }
}
