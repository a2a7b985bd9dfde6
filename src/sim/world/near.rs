//! The near list: the pairs within a thin skin of touching, which the pair kernel evaluates
//! while particles are slow; and the per-segment views through which the parallel pair
//! passes write their per-pair arrays.

use super::World;
use crate::sim::neighbors::CHUNK;
use glam::DVec3;
use rayon::prelude::*;

/// The near list's default skin as a fraction of the neighbour list's: in `l1` (a settled
/// packing) 0.02 lists 147k of 213k pairs for 132k contacts.
pub(super) const NEAR_SKIN: f64 = 0.02;
/// Steps the fastest particle should need to use up a near skin (see `World::update_near`).
const NEAR_STEPS: f64 = 50.0;
/// The thickest near skin worth listing, as a fraction of the neighbour list's.
const NEAR_MAX: f64 = 0.1;

/// The pairs the kernel evaluates: those within the near skin of touching at the last
/// refresh, a Verlet list inside the neighbour list (see [`World::refresh_near`]).
#[derive(Debug, Clone, Default)]
pub(super) struct Near {
    pub(super) skin_fraction: f64,
    /// The skin of the last refresh, m, and the fastest particle's speed in the last drift.
    pub(super) skin: f64,
    pub(super) speed: f64,
    /// Segment c's near pairs: offsets into the segment, increasing, in
    /// `offsets[seg[c]..][..len[c]]`.
    pub(super) offsets: Vec<u32>,
    pub(super) len: Vec<u32>,
    /// Radii at the refresh; since then, a bound on any particle's displacement
    /// (Σ max|v|·Δt) and the largest radius growth.
    pub(super) radii: Vec<f64>,
    pub(super) moved: f64,
    pub(super) grow: f64,
    /// Refresh before the next pair pass (new lists, a restore, a new skin).
    pub(super) stale: bool,
    /// The kernel uses the list (else every listed pair, sifted).
    pub(super) active: bool,
}

impl Near {
    pub(super) fn segment(&self, seg: &[u32], c: usize) -> &[u32] {
        let a = seg[c] as usize;
        &self.offsets[a..a + self.len[c] as usize]
    }
}

impl World {
    /// The near list's thinnest skin as a fraction of the neighbour list's (0.02 unless set;
    /// above 0.1 the list is off). It changes no result, only the cost: a thinner one lists
    /// fewer pairs and is refreshed more often.
    pub fn set_near_skin(&mut self, fraction: f64) {
        self.scratch.near.skin_fraction = fraction;
        self.scratch.near.stale = true;
    }

    /// Use the near list when it can be thin: its skin is the set fraction of the
    /// neighbour list's, or more if the fastest particle would use that up in fewer than
    /// [`NEAR_STEPS`] steps at its last speed. Past [`NEAR_MAX`] of the neighbour skin (a
    /// blow's first milliseconds) the refreshes and the extra pairs would cost more than
    /// the sift they save, and the kernel sifts every listed pair instead. Not with the
    /// rotation experiment (the near list does not clear torque slots).
    pub(super) fn update_near(&mut self) {
        let skin = self.params.skin;
        let by_speed = 2.0 * self.scratch.near.speed * self.dt * NEAR_STEPS / 0.9;
        let want = (self.scratch.near.skin_fraction * skin).max(by_speed);
        if self.spin.is_some() || want > NEAR_MAX * skin {
            self.scratch.near.active = false;
        } else if !self.scratch.near.active || self.near_is_stale() {
            self.refresh_near(want);
        }
    }

    /// List the pairs within `skin` (m) of touching and clear the others' shear history
    /// and force (what the kernel writes for a pair that does not touch). Until particles
    /// have moved or grown enough for a pair outside to touch, the kernel evaluates only
    /// these, and only these enter the force sums. Bits: an outside pair's slots stay +0,
    /// as the kernel would keep them, and leaving a ±0 term out of a force sum changes
    /// nothing (a sum that starts from +0 is never −0), so a step gives the bits of
    /// evaluating every listed pair.
    fn refresh_near(&mut self, skin: f64) {
        let (pos, rad) = (&self.positions, &self.radii);
        let pl = &self.pairs;
        let near = &mut self.scratch.near;
        near.offsets.resize(pl.pairs.len(), 0);
        near.len.resize(pl.segments(), 0);
        let bounds = &pl.seg[..];
        let offsets = SegSlices::new(&mut near.offsets, bounds);
        let shear = SegSlices::new(&mut self.shear, bounds);
        let force = SegSlices::new(&mut self.scratch.pair_force, bounds);
        near.len.par_iter_mut().enumerate().for_each(|(c, len)| {
            // SAFETY: `enumerate` gives each segment index c to one task only, and the task
            // takes its own c once from each array.
            let (off, sh, pf) = unsafe { (offsets.take(c), shear.take(c), force.take(c)) };
            let pp = &pl.pairs[bounds[c] as usize..bounds[c + 1] as usize];
            let mut m = 0;
            for (k, &(i, j)) in pp.iter().enumerate() {
                let (i, j) = (i as usize, j as usize);
                let reach = rad[i] + rad[j] + skin;
                if (pos[j] - pos[i]).length_squared() < reach * reach {
                    off[m] = k as u32;
                    m += 1;
                } else {
                    sh[k] = DVec3::ZERO;
                    pf[k] = DVec3::ZERO;
                }
            }
            *len = m as u32;
        });
        near.radii.clone_from(&self.radii);
        near.skin = skin;
        near.moved = 0.0;
        near.grow = 0.0;
        near.stale = false;
        near.active = true;
        self.near_refreshes += 1;
    }

    /// Whether a pair outside the near list may touch: particles moved at most `moved`
    /// each (Σ max|v|·Δt over the steps since the refresh) and grew at most `grow`.
    fn near_is_stale(&self) -> bool {
        let n = &self.scratch.near;
        // A 10 % margin for the rounding of the gap test and of the sums.
        n.stale || 2.0 * (n.moved + n.grow) >= 0.9 * n.skin
    }
}

/// The largest growth of any radius since `then` (max is exact: any split gives the same).
pub(super) fn max_growth(now: &[f64], then: &[f64]) -> f64 {
    now.par_chunks(CHUNK)
        .zip(then.par_chunks(CHUNK))
        .map(|(r, r0)| r.iter().zip(r0).fold(0.0, |g: f64, (r, r0)| g.max(r - r0)))
        .reduce(|| 0.0, f64::max)
}

/// Disjoint mutable views of a per-pair array, one per segment, for the tasks of a
/// parallel loop over segments (rayon splits only at even chunk sizes). An empty array
/// (an unused slot kind) gives empty views.
pub(super) struct SegSlices<'a, T> {
    ptr: *mut T,
    bounds: &'a [u32],
    empty: bool,
    _life: std::marker::PhantomData<&'a mut [T]>,
}

// SAFETY: the views handed out are disjoint (see `take`), as from `split_at_mut`.
unsafe impl<T: Send> Sync for SegSlices<'_, T> {}

impl<'a, T> SegSlices<'a, T> {
    pub(super) fn new(v: &'a mut [T], bounds: &'a [u32]) -> Self {
        let empty = v.is_empty();
        assert!(
            empty
                || (bounds.windows(2).all(|w| w[0] <= w[1])
                    && bounds.last().is_some_and(|&e| e as usize <= v.len())),
            "segment bounds outside the array"
        );
        SegSlices {
            ptr: v.as_mut_ptr(),
            bounds,
            empty,
            _life: std::marker::PhantomData,
        }
    }

    /// Segment c's view.
    ///
    /// # Safety
    ///
    /// No other view of segment c from this `SegSlices` is in use: each c is taken at most
    /// once while the views live.
    pub(super) unsafe fn take(&self, c: usize) -> &'a mut [T] {
        if self.empty {
            return &mut [];
        }
        let (a, b) = (self.bounds[c] as usize, self.bounds[c + 1] as usize);
        // SAFETY: a ≤ b ≤ the array's length (checked in `new`); segments are disjoint
        // and the caller holds no other view of this one.
        unsafe { std::slice::from_raw_parts_mut(self.ptr.add(a), b - a) }
    }
}
