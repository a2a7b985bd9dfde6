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

/// Summary of a chunk of pair contacts.
#[derive(Debug, Clone, Copy, Default)]
pub struct PairStats {
    /// Largest k_n, N/m.
    pub k_max: f64,
    pub contacts: usize,
    /// Largest overlap / smaller radius, and the pair's i.
    pub overlap_ratio: f64,
    pub worst: usize,
    /// Σ |force| over contacts, in pair order.
    pub sum_force: f64,
}

/// The particle data a pair chunk reads.
#[derive(Clone, Copy)]
pub struct Bodies<'a> {
    pub pos: &'a [DVec3],
    pub vel: &'a [DVec3],
    pub rad: &'a [f64],
    /// Angular velocities: empty in the model (rotation blocked); filled only by the
    /// rotation-cost experiment of the bench.
    pub omega: &'a [DVec3],
}

/// Per-pair arrays of a chunk: pairs, √(2R̄) per pair, shear history, force on i, slip.
pub struct PairSlots<'a> {
    pub pairs: &'a [(u32, u32)],
    pub rs: &'a [f64],
    pub shear: &'a mut [DVec3],
    pub force: &'a mut [DVec3],
    pub slip: &'a mut [f64],
    /// n × F_s per pair, for the torques of the rotation-cost experiment (else empty).
    pub torque: &'a mut [DVec3],
}

/// Lanes per block: one AVX2 register of f64.
const LANES: usize = 4;

/// All pair contacts of a chunk: the same arithmetic as [`evaluate`], operation for
/// operation (so the bits match), but on blocks of pairs with the branches turned into
/// selects, so that the compiler can use SIMD for the square roots and divisions that
/// dominate a contact. Stats are folded in pair order.
pub fn pair_chunk(law: &ContactLaw, dt: f64, b: Bodies, s: PairSlots, ledger: bool) -> PairStats {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2 (checked just above).
            return unsafe { pair_chunk_avx2(law, dt, b, s, ledger) };
        }
    }
    pair_chunk_generic(law, dt, b, s, ledger)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn pair_chunk_avx2(law: &ContactLaw, dt: f64, b: Bodies, s: PairSlots, ledger: bool) -> PairStats {
    pair_chunk_generic(law, dt, b, s, ledger)
}

#[inline(always)]
fn pair_chunk_generic(
    law: &ContactLaw,
    dt: f64,
    b: Bodies,
    s: PairSlots,
    ledger: bool,
) -> PairStats {
    match (law.friction > 0.0, ledger, !s.torque.is_empty()) {
        (true, false, true) => chunk::<true, false, true>(law, dt, b, s),
        (true, true, _) => chunk::<true, true, false>(law, dt, b, s),
        (true, false, false) => chunk::<true, false, false>(law, dt, b, s),
        (false, true, _) => chunk::<false, true, false>(law, dt, b, s),
        (false, false, _) => chunk::<false, false, false>(law, dt, b, s),
    }
}

#[inline(always)]
fn chunk<const FRIC: bool, const LEDGER: bool, const ROT: bool>(
    law: &ContactLaw,
    dt: f64,
    b: Bodies,
    s: PairSlots,
) -> PairStats {
    let mut st = PairStats::default();
    let n = s.pairs.len();
    assert!(s.rs.len() == n && s.shear.len() == n && s.force.len() == n && s.slip.len() == n);
    assert!(!ROT || (s.torque.len() == n && b.omega.len() == b.pos.len()));
    // One check for the whole chunk lets `block` gather without bounds checks.
    let top = s.pairs.iter().fold(0, |m, &(i, j)| m.max(i).max(j)) as usize;
    assert!(n == 0 || (top < b.pos.len() && top < b.vel.len() && top < b.rad.len()));
    let full = n - n % LANES;
    let mut k = 0;
    while k < full {
        let r = k..k + LANES;
        let tq = if ROT {
            &mut s.torque[r.clone()]
        } else {
            &mut []
        };
        block::<LANES, FRIC, LEDGER, ROT>(
            law,
            dt,
            b,
            &s.pairs[r.clone()],
            &s.rs[r.clone()],
            &mut s.shear[r.clone()],
            &mut s.force[r.clone()],
            &mut s.slip[r],
            tq,
            &mut st,
        );
        k += LANES;
    }
    for k in full..n {
        let r = k..k + 1;
        let tq = if ROT {
            &mut s.torque[r.clone()]
        } else {
            &mut []
        };
        block::<1, FRIC, LEDGER, ROT>(
            law,
            dt,
            b,
            &s.pairs[r.clone()],
            &s.rs[r.clone()],
            &mut s.shear[r.clone()],
            &mut s.force[r.clone()],
            &mut s.slip[r],
            tq,
            &mut st,
        );
    }
    st
}

/// One block of `L` pairs: gather, branch-free arithmetic lane by lane, scatter.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn block<const L: usize, const FRIC: bool, const LEDGER: bool, const ROT: bool>(
    law: &ContactLaw,
    dt: f64,
    b: Bodies,
    pp: &[(u32, u32)],
    rs: &[f64],
    sh: &mut [DVec3],
    pf: &mut [DVec3],
    slip: &mut [f64],
    tq: &mut [DVec3],
    st: &mut PairStats,
) {
    let z = [0.0f64; L];
    let (mut dx, mut dy, mut dz) = (z, z, z);
    let (mut vx, mut vy, mut vz) = (z, z, z);
    let (mut ox, mut oy, mut oz) = (z, z, z);
    let (mut reach, mut rmin, mut h) = (z, z, z);
    let (mut wx, mut wy, mut wz) = (z, z, z);
    for l in 0..L {
        let (i, j) = (pp[l].0 as usize, pp[l].1 as usize);
        // SAFETY: `chunk` checked that every index of the chunk is below the length of
        // pos, vel and rad (the gathers are most of the kernel's bounds checks).
        let (d, v, ri, rj) = unsafe {
            (
                *b.pos.get_unchecked(j) - *b.pos.get_unchecked(i),
                *b.vel.get_unchecked(j) - *b.vel.get_unchecked(i),
                *b.rad.get_unchecked(i),
                *b.rad.get_unchecked(j),
            )
        };
        (dx[l], dy[l], dz[l]) = (d.x, d.y, d.z);
        (vx[l], vy[l], vz[l]) = (v.x, v.y, v.z);
        (ox[l], oy[l], oz[l]) = (sh[l].x, sh[l].y, sh[l].z);
        reach[l] = ri + rj;
        rmin[l] = ri.min(rj);
        h[l] = law.c_n * rs[l];
        if ROT {
            let w = b.omega[i] * ri + b.omega[j] * rj;
            (wx[l], wy[l], wz[l]) = (w.x, w.y, w.z);
        }
    }
    let (mut cx_, mut cy_, mut cz_) = (z, z, z);
    let mut touch = [false; L];
    let (mut fx, mut fy, mut fz) = (z, z, z);
    let (mut sx, mut sy, mut sz) = (z, z, z);
    let (mut kn, mut flen, mut ratio, mut slp) = (z, z, z, z);
    for l in 0..L {
        let d2 = (dx[l] * dx[l] + dy[l] * dy[l]) + dz[l] * dz[l];
        touch[l] = d2 < reach[l] * reach[l];
        let dist = d2.sqrt();
        let (nx, ny, nz) = (dx[l] / dist, dy[l] / dist, dz[l] / dist);
        let delta = reach[l] - dist;
        let sqrt_d = delta.sqrt();
        let f_n = h[l] * delta * sqrt_d;
        let k_n = 1.5 * h[l] * sqrt_d;
        let (mut tx, mut ty, mut tz) = (ox[l], oy[l], oz[l]);
        if FRIC {
            let k_s = law.shear_ratio * k_n;
            // Rotate the stored force into the contact plane, keeping its magnitude.
            let on = (tx * nx + ty * ny) + tz * nz;
            let m_old2 = (tx * tx + ty * ty) + tz * tz;
            (tx, ty, tz) = (tx - on * nx, ty - on * ny, tz - on * nz);
            let m_new2 = (tx * tx + ty * ty) + tz * tz;
            let sc = if m_new2 > 0.0 {
                (m_old2 / m_new2).sqrt()
            } else {
                1.0
            };
            (tx, ty, tz) = (tx * sc, ty * sc, tz * sc);
            let (rx, ry, rz) = (tx, ty, tz);
            let (mut ax, mut ay, mut az) = (vx[l], vy[l], vz[l]);
            if ROT {
                // Contact-point velocity: v_j − v_i − (r_i ω_i + r_j ω_j) × n.
                ax -= wy[l] * nz - wz[l] * ny;
                ay -= wz[l] * nx - wx[l] * nz;
                az -= wx[l] * ny - wy[l] * nx;
            }
            let vn = (ax * nx + ay * ny) + az * nz;
            let (ux, uy, uz) = (
                (ax - vn * nx) * dt,
                (ay - vn * ny) * dt,
                (az - vn * nz) * dt,
            );
            (tx, ty, tz) = (tx - k_s * ux, ty - k_s * uy, tz - k_s * uz);
            let cap = law.friction * f_n;
            let m2 = (tx * tx + ty * ty) + tz * tz;
            let slide = m2 > cap * cap;
            let c = cap / m2.sqrt();
            let (cx, cy, cz) = (tx * c, ty * c, tz * c);
            if LEDGER {
                let (ex, ey, ez) = (
                    ux + (cx - rx) / k_s,
                    uy + (cy - ry) / k_s,
                    uz + (cz - rz) / k_s,
                );
                let e = -0.5 * (((rx + cx) * ex + (ry + cy) * ey) + (rz + cz) * ez);
                slp[l] = if slide { e } else { 0.0 };
            }
            if slide {
                (tx, ty, tz) = (cx, cy, cz);
            }
        }
        (sx[l], sy[l], sz[l]) = (tx, ty, tz);
        if ROT {
            // Torque on either end is −r·(n × F_s).
            (cx_[l], cy_[l], cz_[l]) = (ny * tz - nz * ty, nz * tx - nx * tz, nx * ty - ny * tx);
        }
        let (gx, gy, gz) = (f_n * nx + tx, f_n * ny + ty, f_n * nz + tz);
        (fx[l], fy[l], fz[l]) = (gx, gy, gz);
        kn[l] = k_n;
        flen[l] = ((gx * gx + gy * gy) + gz * gz).sqrt();
        ratio[l] = delta / rmin[l];
    }
    for l in 0..L {
        if !touch[l] {
            sh[l] = DVec3::ZERO;
            pf[l] = DVec3::ZERO;
            if ROT {
                tq[l] = DVec3::ZERO;
            }
            continue;
        }
        if ROT {
            tq[l] = DVec3::new(cx_[l], cy_[l], cz_[l]);
        }
        if FRIC {
            sh[l] = DVec3::new(sx[l], sy[l], sz[l]);
        }
        // Force on i; j gets the opposite.
        pf[l] = DVec3::new(-fx[l], -fy[l], -fz[l]);
        st.contacts += 1;
        st.k_max = st.k_max.max(kn[l]);
        st.sum_force += flen[l];
        if ratio[l] > st.overlap_ratio {
            st.overlap_ratio = ratio[l];
            st.worst = pp[l].0 as usize;
        }
        if LEDGER {
            slip[l] += slp[l];
        }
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
