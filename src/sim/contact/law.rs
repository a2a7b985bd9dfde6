//! The contact law: material mixing, the law's constants, one contact's evaluation and its
//! elastic energy. The pair kernels repeat `evaluate`'s operations in the same order.

use glam::DVec3;

/// Elastic constants of a contact pair after mixing.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Mixed {
    /// Shear modulus G, Pa.
    pub shear_modulus: f64,
    /// Poisson ratio ν.
    pub poisson: f64,
}

/// Mix two materials by model.md §2. Returns `Err` with the mixed ν if it falls outside
/// (−1, 0.5).
pub fn mix(g1: f64, nu1: f64, g2: f64, nu2: f64) -> Result<Mixed, f64> {
    let e_s = 1.0 / ((1.0 - nu1) / (2.0 * g1) + (1.0 - nu2) / (2.0 * g2));
    let g_s = 1.0 / ((2.0 - nu1) / g1 + (2.0 - nu2) / g2);
    let nu = (4.0 * g_s - e_s) / (2.0 * g_s - e_s);
    if !(nu > -1.0 && nu < 0.5) {
        return Err(nu);
    }
    Ok(Mixed {
        shear_modulus: 2.0 * g_s * (2.0 - nu),
        poisson: nu,
    })
}

/// Constants of a contact law, precomputed once per material pair.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactLaw {
    /// (2/3)·G/(1−ν): h_n = c_n·√(2R̄).
    pub c_n: f64,
    /// k_s/k_n = 2(1−ν)/(2−ν).
    pub shear_ratio: f64,
    /// Coulomb friction μ.
    pub friction: f64,
    /// How the shear history is carried from step to step.
    pub shear: ShearHistory,
}

/// The shear-history variants. The model's is the default (both `false`); the others are
/// LIGGGHTS' `tangential history` choices, for the cross-check's control runs
/// (docs/crosscheck.md), one switch per difference.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ShearHistory {
    /// Keep the shear displacement ξ and take F_s = k_s(δ)·ξ with the current stiffness,
    /// instead of adding k_s(δ)·Δξ to the kept force (the incremental Mindlin form). The
    /// shear slots then hold F_s/k_s.
    pub total: bool,
    /// Project the kept shear onto the contact plane and leave it shorter, instead of
    /// rotating it with its magnitude kept.
    pub project_only: bool,
}

impl ContactLaw {
    pub fn new(m: Mixed, friction: f64) -> Self {
        ContactLaw {
            c_n: 2.0 / 3.0 * m.shear_modulus / (1.0 - m.poisson),
            shear_ratio: 2.0 * (1.0 - m.poisson) / (2.0 - m.poisson),
            friction,
            shear: ShearHistory::default(),
        }
    }

    /// h_n for radii r1, r2 (use `f64::INFINITY` for a wall or the rod).
    #[inline(always)]
    pub fn h_n(&self, r1: f64, r2: f64) -> f64 {
        self.c_n * (2.0 * r_bar(r1, r2)).sqrt()
    }
}

/// R̄ = 2/(1/R1 + 1/R2); a wall (R2 = ∞) gives 2·R1.
#[inline(always)]
pub fn r_bar(r1: f64, r2: f64) -> f64 {
    if r2.is_infinite() {
        2.0 * r1
    } else {
        2.0 * r1 * r2 / (r1 + r2)
    }
}

/// What one contact evaluation returns.
#[derive(Debug, Clone, Copy, Default)]
pub struct ContactOut {
    /// Force on body B (the one `n` points to), N.
    pub force: DVec3,
    /// Normal force magnitude, N.
    pub f_n: f64,
    /// Tangent normal stiffness k_n = 1.5 h_n δ^½, N/m.
    pub k_n: f64,
    /// Energy dissipated by slip in this increment, J.
    pub slip: f64,
}

/// Evaluate a contact with overlap `delta > 0` and unit normal `n` pointing from body A to
/// body B. `v_rel` is B's velocity relative to A at the contact; `shear` is the stored shear
/// force on B, updated in place; `dt` is the step that produced this configuration.
#[inline(always)]
pub fn evaluate(
    law: &ContactLaw,
    h_n: f64,
    delta: f64,
    n: DVec3,
    v_rel: DVec3,
    shear: &mut DVec3,
    dt: f64,
) -> ContactOut {
    let sqrt_d = delta.sqrt();
    let f_n = h_n * delta * sqrt_d;
    let k_n = 1.5 * h_n * sqrt_d;
    let mut slip = 0.0;
    if law.friction > 0.0 {
        let k_s = law.shear_ratio * k_n;
        // Rotate the stored force into the current contact plane, keeping its magnitude.
        let old = *shear;
        let mut fs = old - old.dot(n) * n;
        if !law.shear.project_only {
            let m_old2 = old.length_squared();
            let m_new2 = fs.length_squared();
            if m_new2 > 0.0 {
                fs *= (m_old2 / m_new2).sqrt();
            }
        }
        if law.shear.total {
            fs *= k_s;
        }
        let rotated = fs;
        let du = (v_rel - v_rel.dot(n) * n) * dt;
        fs -= k_s * du;
        let cap = law.friction * f_n;
        let m2 = fs.length_squared();
        if m2 > cap * cap {
            let capped = fs * (cap / m2.sqrt());
            // Slip part of the increment: what the spring did not take up.
            let du_slip = du + (capped - rotated) / k_s;
            slip = -0.5 * (rotated + capped).dot(du_slip);
            fs = capped;
        }
        *shear = if law.shear.total { fs / k_s } else { fs };
        return ContactOut {
            force: f_n * n + fs,
            f_n,
            k_n,
            slip,
        };
    }
    ContactOut {
        force: f_n * n + *shear,
        f_n,
        k_n,
        slip,
    }
}

/// Elastic energy of a contact with h_n `h`, overlap `delta` > 0 and shear slot `shear`:
/// [`strain_energy`] of the law's F_n and k_n, with the same operations as the kernels.
#[inline(always)]
pub fn contact_strain(law: &ContactLaw, h: f64, delta: f64, shear: DVec3) -> f64 {
    let sqrt_d = delta.sqrt();
    let k_n = 1.5 * h * sqrt_d;
    strain_energy(
        law,
        h * delta * sqrt_d,
        delta,
        k_n,
        shear_force(law, k_n, shear),
    )
}

/// The shear force a shear slot stands for at normal stiffness `k_n`: the slot itself, or
/// with [`ShearHistory::total`] the kept displacement times k_s.
#[inline(always)]
pub fn shear_force(law: &ContactLaw, k_n: f64, slot: DVec3) -> DVec3 {
    if law.shear.total {
        slot * (law.shear_ratio * k_n)
    } else {
        slot
    }
}

/// Elastic energy stored in a contact: 0.4·F_n·δ + |F_s|²/(2k_s), J.
#[inline(always)]
pub fn strain_energy(law: &ContactLaw, f_n: f64, delta: f64, k_n: f64, shear: DVec3) -> f64 {
    let normal = 0.4 * f_n * delta;
    if law.friction > 0.0 && k_n > 0.0 {
        normal + shear.length_squared() / (2.0 * law.shear_ratio * k_n)
    } else {
        normal
    }
}
