//! Broad phase: a uniform cell grid builds a Verlet half list of particle pairs
//! (i < j, sorted) within r_i + r_j + skin, plus the per-particle gather lists that let
//! the force sum run per particle in a fixed order (bit-identical for any thread count).

use glam::DVec3;
use rayon::prelude::*;

/// Chunk size for parallel loops. Fixed, so that partial sums combine in the same order
/// whatever the thread count.
pub const CHUNK: usize = 1024;

/// The pair list and its gather index.
#[derive(Debug, Clone, Default)]
pub struct PairList {
    /// Pairs (i, j), i < j, sorted.
    pub pairs: Vec<(u32, u32)>,
    /// Pairs whose i is p: `pairs[i_start[p]..i_start[p+1]]` (contiguous, as the list is
    /// sorted), so the gather needs no index for that side.
    pub i_start: Vec<u32>,
    /// Counts of pairs whose j is p, as prefix sums: p has `j_start[p+1] - j_start[p]`.
    pub j_start: Vec<u32>,
    /// Both sides of every particle's pairs in one list, for a gather with one loop per
    /// particle: p's terms are `terms[i_start[p] + j_start[p]..i_start[p+1] + j_start[p+1]]`,
    /// first the pairs whose j is p (increasing, tagged with [`NEGATE`]), then p's own.
    /// Pairs (i, p) come before (p, j) in pair order, so the terms sum in pair order.
    pub terms: Vec<u32>,
}

/// The tag of a gather term whose pair force enters with a minus sign.
pub const NEGATE: u32 = 1 << 31;

impl PairList {
    /// An empty list over `n` particles.
    pub fn empty(n: usize) -> Self {
        PairList {
            pairs: Vec::new(),
            i_start: vec![0; n + 1],
            j_start: vec![0; n + 1],
            terms: Vec::new(),
        }
    }
}

/// All pairs with gap < `skin` by a cell grid.
pub fn build(positions: &[DVec3], radii: &[f64], skin: f64) -> PairList {
    let n = positions.len();
    if n == 0 {
        return PairList::empty(0);
    }
    let r_max = radii.iter().cloned().fold(0.0, f64::max);
    // Cells as wide as the largest reach, and per particle only the cells its own reach
    // r_i + r_max + skin can touch (rows found from the distance to each slab). Half-reach
    // cells visit fewer candidates but pay per row (a √, two ÷, a loop exit the predictor
    // misses) for rows of one or two particles: the whole build was 22–27 % slower on the
    // benches' gradings and in a full-scale blow's rebuilds (session 7).
    let cell = (2.0 * r_max + skin).max(1e-12);
    let (mut lo, mut hi) = (positions[0], positions[0]);
    for p in positions {
        lo = lo.min(*p);
        hi = hi.max(*p);
    }
    let dims = ((hi - lo) / cell).floor().as_uvec3() + glam::UVec3::ONE;
    let (nx, ny, nz) = (dims.x as usize, dims.y as usize, dims.z as usize);
    // Offsets from `lo` are ≥ 0, where `as usize` (truncation) is floor: `f64::floor` is a
    // libm call on baseline x86-64 (no SSE4.1), a measurable part of the search.
    let cell_of = |p: DVec3| -> (usize, usize, usize) {
        let c = (p - lo) / cell;
        (
            (c.x as usize).min(nx - 1),
            (c.y as usize).min(ny - 1),
            (c.z as usize).min(nz - 1),
        )
    };
    let flat = |c: (usize, usize, usize)| (c.2 * ny + c.1) * nx + c.0;
    // Counting sort by cell; within a cell particles stay in index order.
    let cells: Vec<usize> = positions.par_iter().map(|p| flat(cell_of(*p))).collect();
    let mut start = vec![0u32; nx * ny * nz + 1];
    for &c in &cells {
        start[c + 1] += 1;
    }
    for k in 0..nx * ny * nz {
        start[k + 1] += start[k];
    }
    let mut fill = start.clone();
    let mut sorted = vec![0u32; n];
    for (i, &c) in cells.iter().enumerate() {
        sorted[fill[c] as usize] = i as u32;
        fill[c] += 1;
    }
    // Cell range [a, b] along one axis that a point at `x` (offset from lo) reaches within
    // `ext`; a margin of 1e-9 cell keeps it conservative under rounding.
    let margin = 1e-9 * cell;
    let range = |x: f64, ext: f64, n: usize| -> (usize, usize) {
        // floor(v).max(0) as usize = v.max(0) as usize, without the libm call.
        let a = ((x - ext - margin) / cell).max(0.0) as usize;
        let b = (((x + ext + margin) / cell).max(0.0) as usize).min(n - 1);
        (a.min(n - 1), b)
    };
    // Squared distance from x to the slab of cell c along one axis.
    let gap2 = |x: f64, c: usize| -> f64 {
        let (a, b) = (c as f64 * cell, (c + 1) as f64 * cell);
        let g = ((a - x).max(x - b) - margin).max(0.0);
        g * g
    };
    let per_chunk: Vec<Vec<(u32, u32)>> = (0..n)
        .into_par_iter()
        .chunks(CHUNK)
        .map(|idx| {
            let mut out = Vec::new();
            let mut mine: Vec<u32> = Vec::new();
            for i in idx {
                let pi = positions[i];
                let ri = radii[i];
                let reach_max = ri + r_max + skin;
                let reach2 = reach_max * reach_max;
                let q = pi - lo;
                let mut len = 0;
                let (z0, z1) = range(q.z, reach_max, nz);
                for z in z0..=z1 {
                    let rem_z = reach2 - gap2(q.z, z);
                    if rem_z < 0.0 {
                        continue;
                    }
                    let (y0, y1) = range(q.y, rem_z.sqrt(), ny);
                    for y in y0..=y1 {
                        let rem_y = rem_z - gap2(q.y, y);
                        if rem_y < 0.0 {
                            continue;
                        }
                        // The x cells of a row are adjacent: one contiguous run.
                        let (x0, x1) = range(q.x, rem_y.sqrt(), nx);
                        let run = &sorted[start[flat((x0, y, z))] as usize
                            ..start[flat((x1, y, z)) + 1] as usize];
                        if mine.len() < len + run.len() + 1 {
                            mine.resize(len + run.len() + 1, 0);
                        }
                        // Branch-free: "j > i" is a coin toss the predictor cannot learn.
                        for &j in run {
                            let reach = ri + radii[j as usize] + skin;
                            let near =
                                (positions[j as usize] - pi).length_squared() < reach * reach;
                            mine[len] = j;
                            len += ((j as usize > i) & near) as usize;
                        }
                    }
                }
                let mine = &mut mine[..len];
                mine.sort_unstable();
                out.extend(mine.iter().map(|&j| (i as u32, j)));
            }
            out
        })
        .collect();
    let pairs: Vec<(u32, u32)> = per_chunk.into_iter().flatten().collect();
    with_index(n, pairs)
}

/// The gather index of a sorted pair list.
pub fn with_index(n: usize, pairs: Vec<(u32, u32)>) -> PairList {
    let mut i_start = vec![0u32; n + 1];
    let mut j_start = vec![0u32; n + 1];
    for &(i, j) in &pairs {
        i_start[i as usize + 1] += 1;
        j_start[j as usize + 1] += 1;
    }
    for k in 0..n {
        i_start[k + 1] += i_start[k];
        j_start[k + 1] += j_start[k];
    }
    assert!(
        pairs.len() < NEGATE as usize,
        "pair list too long for the gather's tag bit"
    );
    // Each particle's terms: its j-side pairs (filled in pair order, so increasing), then
    // its own pairs.
    let mut terms = vec![0u32; 2 * pairs.len()];
    let mut fill: Vec<u32> = (0..n).map(|p| i_start[p] + j_start[p]).collect();
    for (k, &(_, j)) in pairs.iter().enumerate() {
        terms[fill[j as usize] as usize] = k as u32 | NEGATE;
        fill[j as usize] += 1;
    }
    for p in 0..n {
        let own = (i_start[p] + j_start[p + 1]) as usize;
        for (t, k) in terms[own..].iter_mut().zip(i_start[p]..i_start[p + 1]) {
            *t = k;
        }
    }
    PairList {
        pairs,
        i_start,
        j_start,
        terms,
    }
}

/// A memory order for the particles: by Morton (Z-order) key of their grid cell, ties in
/// index order. Depends on positions only, so it is the same for any thread count; nearby
/// particles end up near in memory, which keeps the pair pass in cache at large N.
pub fn morton_order(positions: &[DVec3], cell: f64) -> Vec<u32> {
    let Some(&first) = positions.first() else {
        return Vec::new();
    };
    let lo = positions.iter().fold(first, |a, p| a.min(*p));
    let cell = cell.max(1e-12);
    let mut keyed: Vec<(u64, u32)> = positions
        .par_iter()
        .enumerate()
        .map(|(i, p)| {
            // Offsets ≥ 0: `as u64` below truncates, which is floor here. 21 bits per axis:
            // 2M cells per axis is far beyond any chamber.
            let c = (*p - lo) / cell;
            let m = |x: f64| spread((x.max(0.0) as u64).min((1 << 21) - 1));
            ((m(c.x) | m(c.y) << 1 | m(c.z) << 2), i as u32)
        })
        .collect();
    keyed.par_sort_unstable();
    keyed.into_iter().map(|(_, i)| i).collect()
}

/// Spread the low 21 bits of x to every third bit.
fn spread(mut x: u64) -> u64 {
    x &= 0x1f_ffff;
    x = (x | x << 32) & 0x1f00000000ffff;
    x = (x | x << 16) & 0x1f0000ff0000ff;
    x = (x | x << 8) & 0x100f00f00f00f00f;
    x = (x | x << 4) & 0x10c30c30c30c30c3;
    x = (x | x << 2) & 0x1249249249249249;
    x
}

/// Carry the shear history from an old pair list to a new one. `old_of` maps a slot of
/// the new numbering to its slot in the old one (`None`: the numbering did not change).
/// Each new pair looks itself up among its old i's pairs (contiguous and sorted by j, a few
/// entries): parallel, and no renamed copy of the old list to sort. The shear is the
/// force on j, so a pair whose ends swapped order carries it negated.
pub fn carry(
    old: &PairList,
    old_shear: &[DVec3],
    new: &[(u32, u32)],
    old_of: Option<&[u32]>,
) -> Vec<DVec3> {
    let mut out = vec![DVec3::ZERO; new.len()];
    if old_shear.len() != old.pairs.len() {
        // No history yet (a fresh world): every pair starts from zero.
        return out;
    }
    let find = |i: u32, j: u32| -> Option<usize> {
        let (a, b) = (
            old.i_start[i as usize] as usize,
            old.i_start[i as usize + 1] as usize,
        );
        old.pairs[a..b].iter().position(|p| p.1 == j).map(|k| a + k)
    };
    new.par_chunks(CHUNK)
        .zip(out.par_chunks_mut(CHUNK))
        .for_each(|(pp, o)| {
            for (&(a, b), o) in pp.iter().zip(o) {
                let (i, j) = old_of.map_or((a, b), |m| (m[a as usize], m[b as usize]));
                *o = if i < j {
                    find(i, j).map_or(DVec3::ZERO, |k| old_shear[k])
                } else {
                    find(j, i).map_or(DVec3::ZERO, |k| -old_shear[k])
                };
            }
        });
    out
}

/// Brute-force reference: all pairs with gap < skin, sorted.
pub fn brute_force(positions: &[DVec3], radii: &[f64], skin: f64) -> Vec<(u32, u32)> {
    let mut out = Vec::new();
    for i in 0..positions.len() {
        for j in i + 1..positions.len() {
            let reach = radii[i] + radii[j] + skin;
            if (positions[j] - positions[i]).length_squared() < reach * reach {
                out.push((i as u32, j as u32));
            }
        }
    }
    out
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]
        #[test]
        fn grid_equals_brute_force(
            pts in prop::collection::vec((-1.0f64..1.0, -1.0f64..1.0, -0.5f64..0.5, 0.01f64..0.12), 0..400),
            skin in 0.0f64..0.05,
        ) {
            let positions: Vec<DVec3> = pts.iter().map(|p| DVec3::new(p.0, p.1, p.2)).collect();
            let radii: Vec<f64> = pts.iter().map(|p| p.3).collect();
            let grid = build(&positions, &radii, skin);
            prop_assert_eq!(&grid.pairs, &brute_force(&positions, &radii, skin));
            // Every pair appears once from each end in the gather terms: first the pairs
            // whose j is p, tagged and increasing, then p's own, in order.
            prop_assert_eq!(grid.terms.len(), 2 * grid.pairs.len());
            for p in 0..positions.len() {
                let (is, js) = (grid.i_start[p], grid.j_start[p]);
                let terms = &grid.terms[(is + js) as usize..(grid.i_start[p + 1] + grid.j_start[p + 1]) as usize];
                let nj = (grid.j_start[p + 1] - js) as usize;
                let (jside, iside) = terms.split_at(nj);
                prop_assert!(jside.iter().all(|&t| t & NEGATE != 0));
                prop_assert!(jside.windows(2).all(|w| w[0] < w[1]));
                for &t in jside {
                    prop_assert_eq!(grid.pairs[(t & !NEGATE) as usize].1 as usize, p);
                }
                prop_assert!(iside.iter().copied().eq(is..grid.i_start[p + 1]));
                for k in is..grid.i_start[p + 1] {
                    prop_assert_eq!(grid.pairs[k as usize].0 as usize, p);
                }
            }
        }
    }

    #[test]
    fn morton_order_is_a_permutation_and_local() {
        let mut pts = Vec::new();
        for k in 0..1000u32 {
            // A scrambled 10×10×10 lattice.
            let q = (k * 389) % 1000;
            pts.push(DVec3::new(
                (q % 10) as f64,
                (q / 10 % 10) as f64,
                (q / 100) as f64,
            ));
        }
        let order = morton_order(&pts, 1.0);
        let mut seen = order.clone();
        seen.sort_unstable();
        assert_eq!(seen, (0..1000).collect::<Vec<u32>>());
        // The first 8 particles in the new order fill one 2×2×2 block.
        for &i in &order[..8] {
            assert!(pts[i as usize].max_element() <= 1.0);
        }
        assert_eq!(spread(0b111), 0b1001001);
    }

    #[test]
    fn carry_keeps_matching_pairs() {
        let sh = |x: f64| DVec3::new(x, 0.0, 0.0);
        let old = with_index(7, vec![(0, 1), (0, 3), (2, 5)]);
        let st = vec![sh(1.0), sh(2.0), sh(3.0)];
        let new = vec![(0, 2), (0, 3), (2, 5), (4, 6)];
        assert_eq!(
            carry(&old, &st, &new, None),
            vec![sh(0.0), sh(2.0), sh(3.0), sh(0.0)]
        );
        // Renumbered: new slot s was old slot old_of[s]. New (1, 4) is old (3, 0): the
        // ends swapped, so the force on j flips sign; new (2, 5) is old (2, 5).
        let old_of = [6, 3, 2, 1, 0, 5, 4];
        let new = vec![(1, 4), (2, 5), (3, 6)];
        assert_eq!(
            carry(&old, &st, &new, Some(&old_of)),
            vec![sh(-2.0), sh(3.0), sh(0.0)]
        );
    }
}
