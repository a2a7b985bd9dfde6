//! The pair kernel on AVX2 registers: the auto-vectorised `portable::block` is fragile
//! (small source changes made LLVM fall back to scalar square roots). Its lane type `V`
//! implements [`Lane`] with intrinsics, one IEEE operation per lane and no FMA, so the law
//! it runs (`law::apply_law`) is the portable kernel's code and gives its bits (tested).
//! Two 4-lane vectors are carried side by side: one block's chain of square roots is longer
//! than the out-of-order window can hide, two interleaved blocks fill it.
//!
//! Safety: everything here runs below [`chunk`] and [`listed`], whose only callers
//! (`pair_chunk_avx2` and `listed_avx2` in the parent module) are reached after
//! `is_x86_feature_detected!("avx2")` (which implies the AVX the helpers use). The safe
//! helpers below rely on that: they are private to this file and called only from there.

use super::lane::{cross, minus, Lane};
use super::law::{apply_law, spheres, strain_lane, Hertz, Mindlin};
use super::*;
use std::arch::x86_64::*;

/// AVX2 registers per block, carried side by side: one block's chain of square roots
/// and divisions is longer than the out-of-order window hides; two chains fill it, and a
/// third spills registers (docs/performance.md).
const K: usize = 2;
/// Lanes per block.
const W: usize = 4 * K;

#[derive(Clone, Copy)]
struct V([__m256d; K]);

/// `[f(0), …, f(W − 1)]`, as a loop: `array::from_fn` and `array::map` are not
/// inlined into the AVX2 functions (a call per block).
macro_rules! lanes_of {
    ($l:ident => $e:expr) => {{
        let mut a = [Default::default(); W];
        for $l in 0..W {
            a[$l] = $e;
        }
        a
    }};
}

/// `V` from a function of the register index.
#[inline(always)]
fn each(f: impl Fn(usize) -> __m256d) -> V {
    // SAFETY: AVX is present (see the module note).
    let mut r = [unsafe { _mm256_setzero_pd() }; K];
    for (q, x) in r.iter_mut().enumerate() {
        *x = f(q);
    }
    V(r)
}

macro_rules! lift2 {
    ($name:ident, $op:ident) => {
        #[inline(always)]
        fn $name(a: V, b: V) -> V {
            // SAFETY: AVX is present (see the module note).
            each(|q| unsafe { $op(a.0[q], b.0[q]) })
        }
    };
}
lift2!(add, _mm256_add_pd);
lift2!(sub, _mm256_sub_pd);
lift2!(mul, _mm256_mul_pd);
lift2!(div, _mm256_div_pd);
lift2!(and, _mm256_and_pd);
lift2!(min, _mm256_min_pd);
lift2!(max, _mm256_max_pd);
#[inline(always)]
fn lt(a: V, b: V) -> V {
    // SAFETY: AVX is present (see the module note).
    each(|q| unsafe { _mm256_cmp_pd::<_CMP_LT_OQ>(a.0[q], b.0[q]) })
}
#[inline(always)]
fn gt(a: V, b: V) -> V {
    lt(b, a)
}
#[inline(always)]
fn sqrt(a: V) -> V {
    // SAFETY: AVX is present (see the module note).
    each(|q| unsafe { _mm256_sqrt_pd(a.0[q]) })
}
/// `mask ? b : a` per lane.
#[inline(always)]
fn select(a: V, b: V, mask: V) -> V {
    // SAFETY: AVX is present (see the module note).
    each(|q| unsafe { _mm256_blendv_pd(a.0[q], b.0[q], mask.0[q]) })
}
/// One bit per lane.
#[inline(always)]
fn bits(m: V) -> u32 {
    (0..K).fold(0, |b, q| {
        // SAFETY: AVX is present (see the module note).
        b | (unsafe { _mm256_movemask_pd(m.0[q]) as u32 }) << (4 * q)
    })
}
/// −x exactly (the sign bit flipped; 0 − x would turn −0 into +0).
#[inline(always)]
fn neg(a: V) -> V {
    // SAFETY: AVX is present (see the module note).
    each(|q| unsafe { _mm256_xor_pd(a.0[q], _mm256_set1_pd(-0.0)) })
}
#[inline(always)]
fn splat(x: f64) -> V {
    // SAFETY: AVX is present (see the module note).
    each(|_| unsafe { _mm256_set1_pd(x) })
}
#[inline(always)]
fn zero() -> V {
    // SAFETY: AVX is present (see the module note).
    each(|_| unsafe { _mm256_setzero_pd() })
}
#[inline(always)]
fn from(a: [f64; W]) -> V {
    // SAFETY: AVX is present (see the module note).
    each(|q| unsafe { _mm256_set_pd(a[4 * q + 3], a[4 * q + 2], a[4 * q + 1], a[4 * q]) })
}
#[inline(always)]
fn lanes(v: V) -> [f64; W] {
    let mut a = [0.0; W];
    for q in 0..K {
        // SAFETY: q < K, so lanes 4q..4q + 4 lie in `a` (W = 4K f64); AVX is present (see
        // the module note).
        unsafe { _mm256_storeu_pd(a.as_mut_ptr().add(4 * q), v.0[q]) };
    }
    a
}
macro_rules! lift_op {
    ($tr:ident, $m:ident) => {
        impl std::ops::$tr for V {
            type Output = V;
            #[inline(always)]
            fn $m(self, b: V) -> V {
                $m(self, b)
            }
        }
    };
}
lift_op!(Add, add);
lift_op!(Sub, sub);
lift_op!(Mul, mul);
lift_op!(Div, div);

/// The law's arithmetic on W lanes; a mask is all ones in a set lane.
impl Lane for V {
    type Mask = V;
    #[inline(always)]
    fn splat(x: f64) -> V {
        splat(x)
    }
    #[inline(always)]
    fn sqrt(self) -> V {
        sqrt(self)
    }
    #[inline(always)]
    fn lt(self, b: V) -> V {
        lt(self, b)
    }
    #[inline(always)]
    fn select(a: V, b: V, m: V) -> V {
        select(a, b, m)
    }
    #[inline(always)]
    fn keep(self, m: V) -> V {
        and(self, m)
    }
    #[inline(always)]
    fn both(a: V, b: V) -> V {
        and(a, b)
    }
    #[inline(always)]
    fn any(m: V) -> bool {
        bits(m) != 0
    }
    #[inline(always)]
    fn none() -> V {
        zero()
    }
}

/// Four consecutive DVec3 (12 contiguous f64) as x, y, z vectors: three loads and a
/// 3×4 transpose instead of twelve scalar inserts.
///
/// # Safety
///
/// `p..p + 4` are `DVec3`s of one slice, valid for reads; AVX is present.
#[inline(always)]
unsafe fn load4(p: *const DVec3) -> [__m256d; 3] {
    let f = p as *const f64;
    // SAFETY: by the contract, f..f + 12 are the four `DVec3`s' f64 (`DVec3` is `repr(C)`:
    // x, y, z, no padding), and AVX is present.
    unsafe {
        let (a, b, c) = (
            _mm256_loadu_pd(f),
            _mm256_loadu_pd(f.add(4)),
            _mm256_loadu_pd(f.add(8)),
        );
        let t0 = _mm256_permute2f128_pd::<0x30>(a, b); // x0 y0 | x2 y2
        let t1 = _mm256_permute2f128_pd::<0x21>(a, c); // z0 x1 | z2 x3
        let t2 = _mm256_permute2f128_pd::<0x30>(b, c); // y1 z1 | y3 z3
        [
            _mm256_shuffle_pd::<0b1010>(t0, t1),
            _mm256_shuffle_pd::<0b0101>(t0, t2),
            _mm256_shuffle_pd::<0b1010>(t1, t2),
        ]
    }
}
/// The inverse of [`load4`].
///
/// # Safety
///
/// `p..p + 4` are `DVec3`s of one slice, valid for writes, with no reference to them in
/// use; AVX is present.
#[inline(always)]
unsafe fn store4(p: *mut DVec3, v: [__m256d; 3]) {
    let f = p as *mut f64;
    // SAFETY: by the contract, f..f + 12 are the four `DVec3`s' f64 (`repr(C)`, no
    // padding), writable and unaliased, and AVX is present.
    unsafe {
        let t0 = _mm256_shuffle_pd::<0b0000>(v[0], v[1]); // x0 y0 | x2 y2
        let t1 = _mm256_shuffle_pd::<0b1010>(v[2], v[0]); // z0 x1 | z2 x3
        let t2 = _mm256_shuffle_pd::<0b1111>(v[1], v[2]); // y1 z1 | y3 z3
        _mm256_storeu_pd(f, _mm256_permute2f128_pd::<0x20>(t0, t1));
        _mm256_storeu_pd(f.add(4), _mm256_permute2f128_pd::<0x30>(t2, t0));
        _mm256_storeu_pd(f.add(8), _mm256_permute2f128_pd::<0x31>(t1, t2));
    }
}
/// x, y, z vectors from each register's four lanes (`f(q)`: lanes 4q..4q + 4).
#[inline(always)]
fn join(f: impl Fn(usize) -> [__m256d; 3]) -> [V; 3] {
    let mut v = [zero(); 3];
    for q in 0..K {
        let x = f(q);
        for c in 0..3 {
            v[c].0[q] = x[c];
        }
    }
    v
}
/// Lanes 4q..4q + 4 of x, y, z vectors: the inverse of [`join`].
#[inline(always)]
fn part(v: [V; 3], q: usize) -> [__m256d; 3] {
    [v[0].0[q], v[1].0[q], v[2].0[q]]
}
/// x, y, z of the W consecutive DVec3 at p.
///
/// # Safety
///
/// `p..p + W` are `DVec3`s of one slice, valid for reads; AVX is present.
#[inline(always)]
unsafe fn load(p: *const DVec3) -> [V; 3] {
    // SAFETY: q < K, so p + 4q..p + 4q + 4 lie in the contract's W `DVec3`s; AVX is
    // present (the contract).
    join(|q| unsafe { load4(p.add(4 * q)) })
}
/// The inverse of [`load`].
///
/// # Safety
///
/// `p..p + W` are `DVec3`s of one slice, valid for writes, with no reference to them in
/// use; AVX is present.
#[inline(always)]
unsafe fn store(p: *mut DVec3, v: [V; 3]) {
    for q in 0..K {
        // SAFETY: q < K, so p + 4q..p + 4q + 4 lie in the contract's W `DVec3`s; AVX is
        // present (the contract).
        unsafe { store4(p.add(4 * q), part(v, q)) };
    }
}
/// x, y, z of base[ix[0]], …, base[ix[3]] as vectors, assembled in registers: each (x, y)
/// one 128-bit load. (Four DVec3 copied to the stack and loaded as one vector stall on
/// store forwarding.)
///
/// # Safety
///
/// For l < 4, `base + ix[l]` is a `DVec3` of the slice `base` points into, valid for reads;
/// AVX is present.
#[inline(always)]
unsafe fn gather4(base: *const DVec3, ix: &[usize]) -> [__m256d; 3] {
    // SAFETY: each `ix[l]` (l < 4, bounds-checked) is in the slice by the contract, so the
    // element is aligned and readable (x, y: the first 16 bytes of the `repr(C)` `DVec3`);
    // AVX is present.
    unsafe {
        let xy = |l: usize| _mm_loadu_pd(base.add(ix[l]) as *const f64);
        let z = |l: usize| (*base.add(ix[l])).z;
        let a = _mm256_insertf128_pd::<1>(_mm256_castpd128_pd256(xy(0)), xy(2));
        let b = _mm256_insertf128_pd::<1>(_mm256_castpd128_pd256(xy(1)), xy(3));
        [
            _mm256_unpacklo_pd(a, b),
            _mm256_unpackhi_pd(a, b),
            _mm256_set_pd(z(3), z(2), z(1), z(0)),
        ]
    }
}
/// x, y, z of base[ix[l]] for the W lanes.
///
/// # Safety
///
/// Every `base + ix[l]` is a `DVec3` of the slice `base` points into, valid for reads; AVX
/// is present.
#[inline(always)]
unsafe fn gather(base: *const DVec3, ix: [usize; W]) -> [V; 3] {
    // SAFETY: ix[4q..4q + 4] are among the contract's in-bounds indices; AVX is present
    // (the contract).
    join(|q| unsafe { gather4(base, &ix[4 * q..]) })
}
/// The inverse of [`gather4`]: lane l to base[ix[l]], straight from the registers.
///
/// # Safety
///
/// For l < 4, `base + ix[l]` is a `DVec3` of the slice `base` points into, valid for writes,
/// with no reference to it in use; AVX is present.
#[inline(always)]
unsafe fn scatter4(base: *mut DVec3, ix: &[usize], v: [__m256d; 3]) {
    // SAFETY: each `ix[l]` (l < 4, bounds-checked) is in the slice by the contract, so
    // p..p + 3 are that element's x, y, z (`repr(C)`), writable and unaliased; AVX is
    // present.
    unsafe {
        let lo = _mm256_unpacklo_pd(v[0], v[1]); // x0 y0 | x2 y2
        let hi = _mm256_unpackhi_pd(v[0], v[1]); // x1 y1 | x3 y3
        let xy = [
            _mm256_castpd256_pd128(lo),
            _mm256_castpd256_pd128(hi),
            _mm256_extractf128_pd::<1>(lo),
            _mm256_extractf128_pd::<1>(hi),
        ];
        let (z0, z2) = (
            _mm256_castpd256_pd128(v[2]),
            _mm256_extractf128_pd::<1>(v[2]),
        );
        let z = [z0, _mm_unpackhi_pd(z0, z0), z2, _mm_unpackhi_pd(z2, z2)];
        for l in 0..4 {
            let p = base.add(ix[l]) as *mut f64;
            _mm_storeu_pd(p, xy[l]);
            _mm_store_sd(p.add(2), z[l]);
        }
    }
}
/// The inverse of [`gather`].
///
/// # Safety
///
/// Every `base + ix[l]` is a `DVec3` of the slice `base` points into, valid for writes, with
/// no reference to it in use; AVX is present.
#[inline(always)]
unsafe fn scatter(base: *mut DVec3, ix: [usize; W], v: [V; 3]) {
    for q in 0..K {
        // SAFETY: ix[4q..4q + 4] are among the contract's in-bounds indices; AVX is
        // present (the contract).
        unsafe { scatter4(base, &ix[4 * q..], part(v, q)) };
    }
}
/// x, y, z of base[j] − base[i] for the W pairs.
///
/// # Safety
///
/// For every pair (i, j) in `pp`, `base + i` and `base + j` are `DVec3`s of the slice `base`
/// points into, valid for reads; AVX is present.
#[inline(always)]
unsafe fn diff(base: *const DVec3, pp: &[(usize, usize); W]) -> [V; 3] {
    // SAFETY: the pairs' j are in the slice and AVX is present (the contract).
    let j = unsafe { gather(base, lanes_of!(l => pp[l].1)) };
    // SAFETY: the pairs' i are in the slice and AVX is present (the contract).
    let i = unsafe { gather(base, lanes_of!(l => pp[l].0)) };
    [sub(j[0], i[0]), sub(j[1], i[1]), sub(j[2], i[2])]
}
#[inline(always)]
fn dot(a: [V; 3], b: [V; 3]) -> V {
    add(add(mul(a[0], b[0]), mul(a[1], b[1])), mul(a[2], b[2]))
}
/// x, y, z lanes of W vectors.
#[inline(always)]
fn soa(v: [DVec3; W]) -> [V; 3] {
    [
        from(lanes_of!(l => v[l].x)),
        from(lanes_of!(l => v[l].y)),
        from(lanes_of!(l => v[l].z)),
    ]
}

/// [`super::pair_chunk`] with AVX2.
///
/// # Safety
///
/// The CPU has AVX2 (a caller compiled without it must check).
#[target_feature(enable = "avx2")]
pub(super) fn chunk<const FRIC: bool, const LEDGER: bool, const ROT: bool>(
    law: &ContactLaw,
    dt: f64,
    b: Bodies,
    mut s: PairSlots,
) -> PairStats {
    let mut st = PairStats::default();
    let n = super::portable::check_chunk::<ROT>(&b, &s);
    let full = n - n % W;
    let mut kmax = zero();
    // A third or more of the listed pairs are within the skin but not touching. A cheap
    // first pass finds the touching ones (and clears the others' slots); the contact law
    // then runs on blocks of touching pairs only, in pair order, so every touching pair
    // gets the same operations as in the portable kernel and the stats fold in the same
    // order.
    const BATCH: usize = 256;
    // Touching pairs left over from the last batch's blocks (fewer than W): they lead
    // the next batch's list, so the law keeps pair order and runs one at a time only
    // at the chunk's end. A batch's list holds them and at most BATCH more.
    let mut touching = [0usize; BATCH + W];
    let mut carried = 0;
    let mut k0 = 0;
    while k0 < n {
        let k1 = (k0 + BATCH).min(n);
        let mut m = carried;
        let mut k = k0;
        while k + W <= k1.min(full) {
            if k + PREFETCH + W <= n {
                // SAFETY: pairs k + PREFETCH..k + PREFETCH + W are among the chunk's n (tested
                // just above); AVX2 is enabled here.
                unsafe { prefetch_j(b, &s, k + PREFETCH) };
            }
            // SAFETY: k + W <= full <= n (the loop's test), `check_chunk` passed on b and s
            // above, and AVX2 is enabled here.
            let t = unsafe { sift::<ROT>(b, &mut s, k) };
            for l in 0..W {
                touching[m] = k + l;
                m += ((t >> l) & 1) as usize;
            }
            k += W;
        }
        // The chunk's last few pairs go to the law unsifted (it masks non-touching ones).
        while k < k1 {
            touching[m] = k;
            m += 1;
            k += 1;
        }
        let mfull = m - m % W;
        let mut q = 0;
        while q < mfull {
            let ks: [usize; W] = lanes_of!(l => touching[q + l]);
            // SAFETY: `touching[..m]` holds pair offsets below n (each written as k + l with
            // k + W <= full, or as k < k1 <= n), `check_chunk` passed on b and s above, and
            // AVX2 is enabled here.
            unsafe { block::<FRIC, LEDGER, ROT>(law, dt, b, &mut s, ks, &mut kmax, &mut st) };
            q += W;
        }
        if k1 < n {
            touching.copy_within(mfull..m, 0);
            carried = m - mfull;
        } else {
            for &k in &touching[mfull..m] {
                // SAFETY: `check_chunk` passed on b and s above.
                unsafe {
                    super::portable::pairs_at::<1, FRIC, LEDGER, ROT>(
                        law, dt, b, &mut s, k, &mut st,
                    )
                };
            }
        }
        k0 = k1;
    }
    st.k_max = lanes(kmax).iter().fold(st.k_max, |m, &x| m.max(x));
    st
}

/// [`super::pair_chunk_listed`]: the law on blocks of W listed pairs, then one at a
/// time.
///
/// # Safety
///
/// The CPU has AVX2 (a caller compiled without it must check).
#[target_feature(enable = "avx2")]
pub(super) fn listed<const FRIC: bool, const LEDGER: bool, const ROT: bool>(
    law: &ContactLaw,
    dt: f64,
    b: Bodies,
    mut s: PairSlots,
    list: &[u32],
) -> PairStats {
    let mut st = PairStats::default();
    let n = super::portable::check_chunk::<ROT>(&b, &s);
    assert!(
        list.iter().all(|&k| (k as usize) < n),
        "listed pair outside the chunk"
    );
    let mut kmax = zero();
    let full = list.len() - list.len() % W;
    let mut q = 0;
    while q < full {
        if let Some(&k) = list.get(q + PREFETCH / 2) {
            if k as usize + W <= n {
                // SAFETY: pairs k..k + W are among the chunk's n (tested just above); AVX2 is
                // enabled here.
                unsafe { prefetch_j(b, &s, k as usize) };
            }
        }
        let ks: [usize; W] = lanes_of!(l => list[q + l] as usize);
        // SAFETY: every listed offset is below n (asserted above), `check_chunk` passed on b
        // and s (so the pairs' particle indices are in bounds), and AVX2 is enabled here.
        unsafe { block::<FRIC, LEDGER, ROT>(law, dt, b, &mut s, ks, &mut kmax, &mut st) };
        q += W;
    }
    for &k in &list[full..] {
        // SAFETY: `check_chunk` passed on b and s above.
        unsafe {
            super::portable::pairs_at::<1, FRIC, LEDGER, ROT>(
                law, dt, b, &mut s, k as usize, &mut st,
            )
        };
    }
    st.k_max = lanes(kmax).iter().fold(st.k_max, |m, &x| m.max(x));
    st
}

/// Pairs this far ahead have their j's position, velocity and radius prefetched: the
/// j side is a scattered read (i is sequential, which the hardware prefetches itself).
const PREFETCH: usize = 32;

/// Prefetch the j-side particle data of pairs k..k+W, and the slots of pairs further
/// on.
///
/// # Safety
///
/// k + W <= `s.pairs.len()`; the CPU has AVX2.
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn prefetch_j(b: Bodies, s: &PairSlots, k: usize) {
    // SAFETY: k <= k + W <= the pairs' length (the contract).
    let pr = unsafe { s.pairs.as_ptr().add(k) };
    for l in 0..W {
        // SAFETY: l < W, so pair k + l is in bounds (the contract).
        let j = unsafe { (*pr.add(l)).1 } as usize;
        // wrapping_add: a prefetch never faults, and j is in bounds anyway.
        _mm_prefetch::<_MM_HINT_T0>(b.pos.as_ptr().wrapping_add(j) as *const i8);
        _mm_prefetch::<_MM_HINT_T0>(b.vel.as_ptr().wrapping_add(j) as *const i8);
        _mm_prefetch::<_MM_HINT_T0>(b.rad.as_ptr().wrapping_add(j) as *const i8);
    }
    // The per-pair streams further ahead: their shear and force slots (1.5 cache lines
    // each per 4 pairs; the force for writing). The hardware prefetcher alone left the
    // sift's shear loads waiting.
    let sh = s.shear.as_ptr().wrapping_add(k + STREAM_AHEAD) as *const i8;
    let fo = s.force.as_ptr().wrapping_add(k + STREAM_AHEAD) as *const i8;
    let kept_force = k + STREAM_AHEAD < s.kept_forces();
    for line in (0..W * size_of::<DVec3>()).step_by(64) {
        _mm_prefetch::<_MM_HINT_T0>(sh.wrapping_add(line));
        if kept_force {
            _mm_prefetch::<_MM_HINT_ET0>(fo.wrapping_add(line));
        }
    }
}
/// Pairs ahead for the per-pair streams (6 KiB of shear): in `l1` bench runs 256 beat
/// 128 and 512.
const STREAM_AHEAD: usize = 256;

/// Pairs k..k+W: a bit per touching pair (d² < (r_i + r_j)², the law's own test, with
/// the same operations); the others' shear history, force and torque are cleared as the
/// law would.
///
/// # Safety
///
/// k + W <= `s.pairs.len()`; `check_chunk::<ROT>` passed on `b` and `s` (every slot array has
/// the pairs' length, every particle index is below the length of pos and rad); the CPU
/// has AVX2.
#[inline(always)]
unsafe fn sift<const ROT: bool>(b: Bodies, s: &mut PairSlots, k: usize) -> u32 {
    // SAFETY: k <= k + W <= the pairs' length (the contract).
    let pr = unsafe { s.pairs.as_ptr().add(k) };
    let p = |l: usize| {
        // SAFETY: l < W, so pair k + l is in bounds (the contract).
        let (i, j) = unsafe { *pr.add(l) };
        (i as usize, j as usize)
    };
    let pp: [(usize, usize); W] = lanes_of!(l => p(l));
    // SAFETY: the pairs' indices are below pos's length (`check_chunk`); AVX is present.
    let d = unsafe { diff(b.pos.as_ptr(), &pp) };
    // SAFETY: i is one of the pairs' indices, below rad's length (`check_chunk`).
    let r = |i: usize| unsafe { *b.rad.get_unchecked(i) };
    let ri = from(lanes_of!(l => r(pp[l].0)));
    let rj = from(lanes_of!(l => r(pp[l].1)));
    let reach = add(ri, rj);
    let touch = lt(dot(d, d), mul(reach, reach));
    // SAFETY: shear has the pairs' length (`check_chunk`), so k + W is within it.
    let sh = unsafe { s.shear.as_mut_ptr().add(k) };
    // SAFETY: shear[k..k + W] is in bounds (above); AVX is present.
    let t = unsafe { load(sh) };
    // Most non-touching pairs' histories are cleared already: store only when a bit is
    // left to clear, so their cache lines stay clean.
    // SAFETY: AVX is present (the contract).
    let left = unsafe {
        (0..K).fold(_mm256_setzero_pd(), |m, q| {
            let [x, y, z] = part(t, q);
            _mm256_or_pd(
                m,
                _mm256_andnot_pd(touch.0[q], _mm256_or_pd(_mm256_or_pd(x, y), z)),
            )
        })
    };
    // SAFETY: AVX is present (the contract).
    let left = unsafe { _mm256_castpd_si256(left) };
    // SAFETY: AVX is present (the contract).
    if unsafe { _mm256_testz_si256(left, left) } == 0 {
        // SAFETY: shear[k..k + W] is in bounds and only `s` (borrowed mutably) reaches it.
        unsafe { store(sh, [and(t[0], touch), and(t[1], touch), and(t[2], touch)]) };
    }
    let z = [zero(); 3];
    // Touching pairs' forces are written by the law. Slots nobody reads are left alone,
    // which spares the pass a third of its memory traffic.
    if k < s.kept_forces() {
        // SAFETY: force has the pairs' length (`check_chunk`), so force[k..k + W] is in
        // bounds, and only `s` (borrowed mutably) reaches it.
        unsafe { store(s.force.as_mut_ptr().add(k), z) };
    }
    if ROT {
        // SAFETY: with ROT, torque has the pairs' length (`check_chunk`), so
        // torque[k..k + W] is in bounds, and only `s` (borrowed mutably) reaches it.
        unsafe { store(s.torque.as_mut_ptr().add(k), z) };
    }
    bits(touch)
}

/// Pairs ks (increasing).
///
/// # Safety
///
/// Every `ks[l]` is below `s.pairs.len()`; `check_chunk::<ROT>` passed on `b` and `s` (every
/// slot array has the pairs' length, every particle index is below the length of pos, vel,
/// rad, and omega with ROT); the CPU has AVX2.
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn block<const FRIC: bool, const LEDGER: bool, const ROT: bool>(
    law: &ContactLaw,
    dt: f64,
    b: Bodies,
    s: &mut PairSlots,
    ks: [usize; W],
    kmax: &mut V,
    st: &mut PairStats,
) {
    let pr = s.pairs.as_ptr();
    let p = |l: usize| {
        // SAFETY: ks[l] is below the pairs' length (the contract).
        let (i, j) = unsafe { *pr.add(ks[l]) };
        (i as usize, j as usize)
    };
    let pp: [(usize, usize); W] = lanes_of!(l => p(l));
    let (pos, vel, rad) = (b.pos, b.vel, b.rad);
    // SAFETY: the pairs' indices are below pos's length (`check_chunk`); AVX2 is enabled.
    let d = unsafe { diff(pos.as_ptr(), &pp) };
    // SAFETY: the pairs' indices are below vel's length (`check_chunk`); AVX2 is enabled.
    let v = unsafe { diff(vel.as_ptr(), &pp) };
    // SAFETY: i is one of the pairs' indices, below rad's length (`check_chunk`).
    let r = |i: usize| unsafe { *rad.get_unchecked(i) };
    let ri = from(lanes_of!(l => r(pp[l].0)));
    let rj = from(lanes_of!(l => r(pp[l].1)));
    let shp = s.shear.as_mut_ptr();
    // SAFETY: shear has the pairs' length (`check_chunk`) and every ks[l] is below it (the
    // contract); AVX2 is enabled.
    let mut t = unsafe { gather(shp, ks) };
    let rsp = s.rs.as_ptr();
    // SAFETY: rs has the pairs' length (`check_chunk`) and every ks[l] is below it.
    let rs = unsafe { from(lanes_of!(l => *rsp.add(ks[l]))) };

    let reach = add(ri, rj);
    let rmin = min(ri, rj);
    let h = mul(splat(law.c_n), rs);
    let (touch, nrm, delta) = spheres(d, reach);
    let touch_bits = bits(touch);
    let mut a = v;
    if ROT {
        let om = b.omega;
        let wl = |l: usize| {
            let (i, j) = pp[l];
            // SAFETY: i and j are below rad's length, and with ROT omega has pos's length
            // (`check_chunk`).
            unsafe {
                *om.get_unchecked(i) * *rad.get_unchecked(i)
                    + *om.get_unchecked(j) * *rad.get_unchecked(j)
            }
        };
        let w = soa(lanes_of!(l => wl(l)));
        // Contact-point velocity: v_j − v_i − (r_i ω_i + r_j ω_j) × n.
        a = minus(a, cross(w, nrm));
    }
    let m = Mindlin::of(law);
    let out = apply_law::<V, _, _, FRIC, LEDGER>(&Hertz, &m, dt, nrm, delta, h, a, t, touch);
    let slide_bits = bits(out.slide);
    let (f_n, k_n, slp) = (out.f_n, out.k_n, out.slip);
    t = out.shear;
    let g = out.force(nrm);
    *kmax = max(*kmax, and(k_n, touch));
    // Non-touching lanes (only among a chunk's last pairs) store zeros (the mask clears
    // their NaNs).
    let store = |p: *mut DVec3, v: [V; 3]| {
        // SAFETY: `p` is the base of shear, force or torque (below), each with the pairs'
        // length (`check_chunk`) and reached only through `s` (borrowed mutably); every
        // ks[l] is below that length (the contract); AVX2 is enabled.
        unsafe {
            scatter(
                p,
                ks,
                [and(v[0], touch), and(v[1], touch), and(v[2], touch)],
            )
        };
    };
    let kept = if FRIC { out.kept(&m) } else { [zero(); 3] };
    store(shp, kept);
    // Force on i; j gets the opposite.
    match &mut s.sums {
        None => store(s.force.as_mut_ptr(), [neg(g[0]), neg(g[1]), neg(g[2])]),
        Some(sums) => {
            let m = |c: usize| lanes(and(neg(g[c]), touch));
            let (fx, fy, fz) = (m(0), m(1), m(2));
            for l in 0..W {
                let f = DVec3::new(fx[l], fy[l], fz[l]);
                sums.add(ks[l], pp[l], f, s.force);
            }
        }
    }
    if ROT {
        // Torque on either end is −r·(n × F_s).
        store(s.torque.as_mut_ptr(), cross(nrm, t));
    }
    if touch_bits == 0 {
        return;
    }
    let energy = if s.strain {
        strain_lane::<V, FRIC>(law, f_n, delta, k_n, t)
    } else {
        zero()
    };
    st.contacts += touch_bits.count_ones() as usize;
    // The sums in pair order, branch-free: a non-touching lane adds +0, which leaves a
    // sum of non-negative terms (from +0) as it is.
    if s.force_sum {
        let fl = lanes(and(sqrt(dot(g, g)), touch));
        st.sum_force = fl.iter().fold(st.sum_force, |a, &x| a + x);
    }
    if s.strain {
        let e = lanes(and(energy, touch));
        st.strain = e.iter().fold(st.strain, |a, &x| a + x);
    }
    // The overlap ratio's division only for a block that may hold a new maximum M: a
    // ratio fl(δ/r) > M needs δ > M·r > fl(M(1 − 1e-12)·r), so none is missed.
    let beat = mul(splat(st.overlap_ratio * (1.0 - 1e-12)), rmin);
    if bits(and(touch, gt(delta, beat))) != 0 {
        let ratio = lanes(div(delta, rmin));
        for l in 0..W {
            if touch_bits & (1 << l) != 0 && ratio[l] > st.overlap_ratio {
                st.overlap_ratio = ratio[l];
                st.worst = pp[l].0;
            }
        }
    }
    // Only sliding contacts dissipate: the others' slip terms are +0, and a slip sum
    // never holds −0 (it starts at +0, and x + y = −0 needs both −0), so skipping them
    // changes no bit and saves a read and a write per contact.
    if LEDGER && slide_bits != 0 {
        let sl = lanes(slp);
        for l in 0..W {
            if slide_bits & (1 << l) != 0 {
                // SAFETY: slip has the pairs' length (`check_chunk`) and ks[l] is below it.
                unsafe { *s.slip.get_unchecked_mut(ks[l]) += sl[l] };
            }
        }
    }
}
