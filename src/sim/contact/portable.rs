//! The portable pair kernel: blocks of pairs with the branches turned into selects, for the
//! compiler to vectorise. The AVX2 kernel shares its precondition check and its pair step.

use super::lane::{cross, dot, minus};
use super::law::{apply_law, spheres, strain_lane, Hertz, Mindlin};
use super::{Bodies, ContactLaw, PairSlots, PairStats};
use glam::DVec3;

/// Lanes per block: one AVX2 register of f64.
const LANES: usize = 4;

/// The portable [`pair_chunk_listed`](super::pair_chunk_listed): the listed pairs one at a
/// time.
pub(super) fn listed_generic(
    law: &ContactLaw,
    dt: f64,
    b: Bodies,
    mut s: PairSlots,
    list: &[u32],
    ledger: bool,
) -> PairStats {
    fn go<const FRIC: bool, const LEDGER: bool, const ROT: bool>(
        law: &ContactLaw,
        dt: f64,
        b: Bodies,
        s: &mut PairSlots,
        list: &[u32],
    ) -> PairStats {
        let mut st = PairStats::default();
        check_chunk::<ROT>(&b, s);
        for &k in list {
            // SAFETY: `check_chunk` passed on b and s just above.
            unsafe { pairs_at::<1, FRIC, LEDGER, ROT>(law, dt, b, s, k as usize, &mut st) };
        }
        st
    }
    let rot = !s.torque.is_empty();
    with_flags!(law, ledger, rot, go(law, dt, b, &mut s, list))
}

#[inline(always)]
pub(super) fn pair_chunk_generic(
    law: &ContactLaw,
    dt: f64,
    b: Bodies,
    s: PairSlots,
    ledger: bool,
) -> PairStats {
    let rot = !s.torque.is_empty();
    with_flags!(law, ledger, rot, chunk(law, dt, b, s))
}

#[inline(always)]
fn chunk<const FRIC: bool, const LEDGER: bool, const ROT: bool>(
    law: &ContactLaw,
    dt: f64,
    b: Bodies,
    mut s: PairSlots,
) -> PairStats {
    let mut st = PairStats::default();
    let n = check_chunk::<ROT>(&b, &s);
    let full = n - n % LANES;
    for k in (0..full).step_by(LANES) {
        // SAFETY: `check_chunk` passed on b and s just above.
        unsafe { pairs_at::<LANES, FRIC, LEDGER, ROT>(law, dt, b, &mut s, k, &mut st) };
    }
    // SAFETY: as above.
    unsafe { tail::<FRIC, LEDGER, ROT>(law, dt, b, &mut s, full, &mut st) };
    st
}

/// The precondition of both kernels' unchecked gathers, checked once per chunk: the per-pair
/// slots match the pairs and every particle index is in bounds. Returns the pair count.
#[inline(always)]
pub(super) fn check_chunk<const ROT: bool>(b: &Bodies, s: &PairSlots) -> usize {
    let n = s.pairs.len();
    assert!(s.rs.len() == n && s.shear.len() == n && s.force.len() == n && s.slip.len() == n);
    assert!(!ROT || (s.torque.len() == n && b.omega.len() == b.pos.len()));
    let top = s.pairs.iter().fold(0, |m, &(i, j)| m.max(i).max(j)) as usize;
    assert!(n == 0 || (top < b.pos.len() && top < b.vel.len() && top < b.rad.len()));
    n
}

/// The pairs of a chunk from `from` on, one at a time (what is left after the full blocks);
/// both kernels end with it.
///
/// # Safety
///
/// `check_chunk::<ROT>` passed on `b` and `s`.
#[inline(always)]
unsafe fn tail<const FRIC: bool, const LEDGER: bool, const ROT: bool>(
    law: &ContactLaw,
    dt: f64,
    b: Bodies,
    s: &mut PairSlots,
    from: usize,
    st: &mut PairStats,
) {
    for k in from..s.pairs.len() {
        // SAFETY: the contract is pairs_at's own.
        unsafe { pairs_at::<1, FRIC, LEDGER, ROT>(law, dt, b, s, k, st) };
    }
}

/// Pairs k..k + L as one block (L = 1: a pair alone). The slots are indexed with checks; the
/// bodies are gathered without them.
///
/// # Safety
///
/// `check_chunk::<ROT>` passed on `b` and `s`: every particle index in `s.pairs` is below the
/// length of `b.pos`, `b.vel` and `b.rad`.
#[inline(always)]
pub(super) unsafe fn pairs_at<
    const L: usize,
    const FRIC: bool,
    const LEDGER: bool,
    const ROT: bool,
>(
    law: &ContactLaw,
    dt: f64,
    b: Bodies,
    s: &mut PairSlots,
    k: usize,
    st: &mut PairStats,
) {
    let r = k..k + L;
    let tq = if ROT {
        &mut s.torque[r.clone()]
    } else {
        &mut []
    };
    // SAFETY: pp is a slice of s.pairs, whose indices are in bounds (the contract).
    unsafe {
        block::<L, FRIC, LEDGER, ROT>(
            law,
            dt,
            b,
            &s.pairs[r.clone()],
            &s.rs[r.clone()],
            &mut s.shear[r.clone()],
            &mut s.force[r.clone()],
            &mut s.slip[r],
            tq,
            (s.strain, s.force_sum),
            st,
        )
    };
    if let Some(sums) = &mut s.sums {
        for q in k..k + L {
            let (i, j) = s.pairs[q];
            sums.add(q, (i as usize, j as usize), s.force[q], s.force);
        }
    }
}

/// One block of `L` pairs: gather, branch-free arithmetic lane by lane, scatter.
///
/// # Safety
///
/// Every particle index in `pp` is below the length of `b.pos`, `b.vel` and `b.rad`.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
unsafe fn block<const L: usize, const FRIC: bool, const LEDGER: bool, const ROT: bool>(
    law: &ContactLaw,
    dt: f64,
    b: Bodies,
    pp: &[(u32, u32)],
    rs: &[f64],
    sh: &mut [DVec3],
    pf: &mut [DVec3],
    slip: &mut [f64],
    tq: &mut [DVec3],
    (strain, force_sum): (bool, bool),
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
        // SAFETY: i and j come from pp, whose indices are below the length of pos, vel and
        // rad (the contract; unchecked because the gathers are most of the kernel's bounds
        // checks).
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
    let (mut kn, mut flen, mut ratio, mut slp, mut energy) = (z, z, z, z, z);
    let m = Mindlin::of(law);
    for l in 0..L {
        let (t, n, delta) = spheres([dx[l], dy[l], dz[l]], reach[l]);
        touch[l] = t;
        let mut a = [vx[l], vy[l], vz[l]];
        if ROT {
            // Contact-point velocity: v_j − v_i − (r_i ω_i + r_j ω_j) × n.
            a = minus(a, cross([wx[l], wy[l], wz[l]], n));
        }
        let slot = [ox[l], oy[l], oz[l]];
        let out = apply_law::<f64, _, _, FRIC, LEDGER>(&Hertz, &m, dt, n, delta, h[l], a, slot, t);
        [sx[l], sy[l], sz[l]] = out.kept(&m);
        let f = out.shear;
        if ROT {
            // Torque on either end is −r·(n × F_s).
            [cx_[l], cy_[l], cz_[l]] = cross(n, f);
        }
        let g = out.force(n);
        [fx[l], fy[l], fz[l]] = g;
        kn[l] = out.k_n;
        slp[l] = out.slip;
        if strain {
            energy[l] = strain_lane::<f64, FRIC>(law, out.f_n, delta, out.k_n, f);
        }
        flen[l] = dot(g, g).sqrt();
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
        if strain {
            st.strain += energy[l];
        }
        if force_sum {
            st.sum_force += flen[l];
        }
        if ratio[l] > st.overlap_ratio {
            st.overlap_ratio = ratio[l];
            st.worst = pp[l].0 as usize;
        }
        if LEDGER {
            slip[l] += slp[l];
        }
    }
}
