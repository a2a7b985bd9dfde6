//! The simplified Hertz–Mindlin contact of model.md §2 (PFC3D's `hertz`), with
//! incremental shear history and a Coulomb cap. One function serves sphere–sphere,
//! sphere–wall and sphere–rod contacts.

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
}

impl ContactLaw {
    pub fn new(m: Mixed, friction: f64) -> Self {
        ContactLaw {
            c_n: 2.0 / 3.0 * m.shear_modulus / (1.0 - m.poisson),
            shear_ratio: 2.0 * (1.0 - m.poisson) / (2.0 - m.poisson),
            friction,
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
        let m_old2 = old.length_squared();
        let m_new2 = fs.length_squared();
        if m_new2 > 0.0 {
            fs *= (m_old2 / m_new2).sqrt();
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
        *shear = fs;
    }
    ContactOut {
        force: f_n * n + *shear,
        f_n,
        k_n,
        slip,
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

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn mixing_same_material_is_identity() {
        let m = mix(9e9, 0.2, 9e9, 0.2).unwrap();
        assert!((m.shear_modulus - 9e9).abs() < 1e-3);
        assert!((m.poisson - 0.2).abs() < 1e-12);
    }

    #[test]
    fn mixing_sand_rod_matches_hand_computation() {
        // Hand computation of model.md §2 for sand (9 GPa, 0.2) and rod (77 GPa, 0.3):
        // e_s = 1/(0.8/18e9 + 0.7/154e9) = 2.04124e10
        // g_s = 1/(1.8/9e9 + 1.7/77e9)   = 4.50292e9
        // ν   = (4 g_s − e_s)/(2 g_s − e_s) = (1.80117e10 − 2.04124e10)/(9.00585e9 − 2.04124e10)
        //     = 0.210465;  G = 2 g_s (2 − ν) = 1.61163e10
        let m = mix(9e9, 0.2, 77e9, 0.3).unwrap();
        let e_s: f64 = 1.0 / (0.8 / 18e9 + 0.7 / 154e9);
        let g_s: f64 = 1.0 / (1.8 / 9e9 + 1.7 / 77e9);
        assert!((e_s / 2.04124e10 - 1.0).abs() < 1e-5);
        assert!((g_s / 4.50292e9 - 1.0).abs() < 1e-5);
        assert!((m.poisson - 0.210465).abs() < 1e-5, "{}", m.poisson);
        assert!(
            (m.shear_modulus / 1.61163e10 - 1.0).abs() < 1e-4,
            "{}",
            m.shear_modulus
        );
    }

    #[test]
    fn mixing_refuses_impossible_poisson() {
        // The mix of valid materials stays valid; two impossible ones (ν = 0.6) mix to
        // ν = 0.6, which is refused (the presets refuse ν ≥ 0.5 before this).
        assert!(mix(9e9, 0.2, 77e9, 0.49).is_ok());
        let nu = mix(9e9, 0.6, 77e9, 0.6).unwrap_err();
        assert!((nu - 0.6).abs() < 1e-12, "{nu}");
    }

    #[test]
    fn hertz_form_equals_e_star_form() {
        // h_n δ^1.5 = (4/3) E* √R* δ^1.5 for two equal spheres.
        let (g, nu, r): (f64, f64, f64) = (9e9, 0.2, 0.008);
        let law = ContactLaw::new(mix(g, nu, g, nu).unwrap(), 0.0);
        let e = 2.0 * g * (1.0 + nu);
        let e_star = e / (2.0 * (1.0 - nu * nu));
        let r_star = r / 2.0;
        let expect = 4.0 / 3.0 * e_star * r_star.sqrt();
        assert!((law.h_n(r, r) / expect - 1.0).abs() < 1e-12);
    }

    #[test]
    fn coulomb_cap_holds_and_slip_is_positive() {
        let law = ContactLaw::new(mix(9e9, 0.2, 9e9, 0.2).unwrap(), 0.3);
        let h = law.h_n(0.01, 0.01);
        let mut shear = DVec3::ZERO;
        let n = DVec3::Z;
        let mut total_slip = 0.0;
        for _ in 0..1000 {
            let out = evaluate(
                &law,
                h,
                1e-5,
                n,
                DVec3::new(1.0, 0.0, 0.0),
                &mut shear,
                1e-6,
            );
            assert!(shear.length() <= 0.3 * out.f_n * (1.0 + 1e-12));
            total_slip += out.slip;
        }
        assert!(total_slip > 0.0);
    }
}
