//! The simplified Hertz–Mindlin contact of model.md §2 (PFC3D's `hertz`), with
//! incremental shear history and a Coulomb cap. One function serves sphere–sphere,
//! sphere–wall and sphere–rod contacts.
//!
//! This file holds the pair kernels' shared types and their dispatch; the law itself is in
//! `law`, the kernels that apply it to chunks of pairs in `portable` and `avx2`.

use glam::DVec3;

/// `f::<FRIC, LEDGER, ROT>(args)` for a law with or without friction, the energy ledger on
/// or off, and pair torques (the rotation experiment, which runs without the ledger) or not.
macro_rules! with_flags {
    ($law:expr, $ledger:expr, $rot:expr, $($f:ident)::+ ($($a:expr),*)) => {
        match ($law.friction > 0.0, $ledger, $rot) {
            (true, false, true) => $($f)::+::<true, false, true>($($a),*),
            (true, true, _) => $($f)::+::<true, true, false>($($a),*),
            (true, false, false) => $($f)::+::<true, false, false>($($a),*),
            (false, true, _) => $($f)::+::<false, true, false>($($a),*),
            (false, false, _) => $($f)::+::<false, false, false>($($a),*),
        }
    };
}

mod lane;
mod law;
mod portable;

#[cfg(target_arch = "x86_64")]
mod avx2;

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests;

pub use law::{
    contact_strain, evaluate, mix, r_bar, shear_force, strain_energy, ContactLaw, ContactOut, Kept,
    Mixed, ShearHistory, Turn,
};
use portable::{listed_generic, pair_chunk_generic};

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
    /// With [`PairSlots::strain`]: Σ [`strain_energy`] over contacts, in pair order, J.
    pub strain: f64,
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
    /// Also sum the contacts' elastic energy (a blow's ledger samples it every few steps;
    /// the kernel has every term of it at hand).
    pub strain: bool,
    /// Also sum |F| over the contacts (the unbalanced-force ratio's scale; only steps
    /// whose ratio is read need it: a square root per block).
    pub force_sum: bool,
    /// Add each pair's force into the particles' sums as it is computed, instead of
    /// keeping it in `force` (which then holds only the first `ext_in` pairs', and +0 or
    /// stale values elsewhere).
    pub sums: Option<Sums<'a>>,
}

impl<'a> PairSlots<'a> {
    /// The force slots read after the pass: all of them, or with the sums only the first
    /// `ext_in` (the kick reads those; the others are never read and need no clearing).
    fn kept_forces(&self) -> usize {
        self.sums.as_ref().map_or(usize::MAX, |x| x.ext_in)
    }

    /// Slots with no torques, no sums of strain or |F|, and the forces kept in `force`.
    pub fn new(
        pairs: &'a [(u32, u32)],
        rs: &'a [f64],
        shear: &'a mut [DVec3],
        force: &'a mut [DVec3],
        slip: &'a mut [f64],
    ) -> Self {
        PairSlots {
            pairs,
            rs,
            shear,
            force,
            slip,
            torque: &mut [],
            strain: false,
            force_sum: false,
            sums: None,
        }
    }
}

/// The force sums of a chunk's particles (from p0), which own every pair j and, past the
/// first `ext_in` pairs, every pair i too (see `neighbors::PairList`). Pairs are added in
/// pair order, so each particle's sum runs in pair order; a non-touching pair adds ±0,
/// which changes no sum that started from +0 (it is never −0).
pub struct Sums<'a> {
    pub acc: &'a mut [DVec3],
    pub p0: usize,
    pub ext_in: usize,
}

impl Sums<'_> {
    /// Pair k = (i, j) with force f on i.
    #[inline(always)]
    fn add(&mut self, k: usize, (i, j): (usize, usize), f: DVec3, force: &mut [DVec3]) {
        // j gets the opposite (x − y is x + (−y) exactly, as a gather would add it).
        self.acc[j - self.p0] -= f;
        if k >= self.ext_in {
            self.acc[i - self.p0] += f;
        } else {
            force[k] = f;
        }
    }
}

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

/// [`pair_chunk`] on the listed pairs of the chunk only (offsets into it, increasing); the
/// other pairs' slots are left alone. Each listed pair gets the same operations as in
/// `pair_chunk` (a non-touching one has its slots cleared, as there), so a list that holds
/// every touching pair gives `pair_chunk`'s bits without its sifting pass.
pub fn pair_chunk_listed(
    law: &ContactLaw,
    dt: f64,
    b: Bodies,
    s: PairSlots,
    list: &[u32],
    ledger: bool,
) -> PairStats {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2 (checked just above).
            return unsafe { listed_avx2(law, dt, b, s, list, ledger) };
        }
    }
    listed_generic(law, dt, b, s, list, ledger)
}

/// [`pair_chunk_listed`] with AVX2.
///
/// # Safety
///
/// The CPU has AVX2 (a caller compiled without it must check).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn listed_avx2(
    law: &ContactLaw,
    dt: f64,
    b: Bodies,
    s: PairSlots,
    list: &[u32],
    ledger: bool,
) -> PairStats {
    let rot = !s.torque.is_empty();
    with_flags!(law, ledger, rot, avx2::listed(law, dt, b, s, list))
}

/// [`pair_chunk`] with AVX2.
///
/// # Safety
///
/// The CPU has AVX2 (a caller compiled without it must check).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn pair_chunk_avx2(law: &ContactLaw, dt: f64, b: Bodies, s: PairSlots, ledger: bool) -> PairStats {
    let rot = !s.torque.is_empty();
    with_flags!(law, ledger, rot, avx2::chunk(law, dt, b, s))
}
