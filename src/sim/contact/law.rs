//! The contact law: material mixing, the law's constants, one contact's evaluation and its
//! elastic energy, written once over [`Lane`] for the pair kernels and the walls' and rod's
//! contacts.

use super::lane::{dot, less, minus, plus, scale, Lane, V3};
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

/// How the shear history is carried from step to step. The model's is the default; the
/// others are LIGGGHTS' `tangential history` choices, for the cross-check's control runs
/// (docs/crosscheck.md), one choice per difference.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ShearHistory {
    pub kept: Kept,
    pub turn: Turn,
}

/// What a contact's shear slot keeps.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Kept {
    /// The shear force, incremented by k_s(δ)·Δξ each step (the incremental Mindlin form).
    #[default]
    Force,
    /// The shear displacement ξ, the force being k_s(δ)·ξ with the current stiffness.
    Displacement,
}

/// How the kept shear follows the contact plane as it turns.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Turn {
    /// Rotated into the new plane, its magnitude kept.
    #[default]
    Rotate,
    /// Projected onto the new plane, left shorter.
    Project,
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

/// A normal contact law: the force and its tangent stiffness at overlap δ for a pair of
/// geometric factor h, given the speed at which the bodies close (asked for only by a law
/// that reads it).
pub(super) trait NormalLaw {
    fn normal<V: Lane>(&self, h: V, delta: V, closing: impl FnOnce() -> V) -> (V, V);
}

/// Hertz: F_n = h·δ^{3/2}, k_n = 1.5·h·δ^{1/2}, with h = c_n·√(2R̄).
pub(super) struct Hertz;

impl NormalLaw for Hertz {
    #[inline(always)]
    fn normal<V: Lane>(&self, h: V, delta: V, _closing: impl FnOnce() -> V) -> (V, V) {
        let sqrt_d = delta.sqrt();
        (h * delta * sqrt_d, V::splat(1.5) * h * sqrt_d)
    }
}

/// A tangential contact law: its stiffness from the normal one, the shear force on B after
/// a step from the kept slot, and what the slot keeps of it.
pub(super) trait ShearLaw {
    fn stiffness<V: Lane>(&self, k_n: V) -> V;
    /// (the shear force, the slip energy (+0 where a contact stuck; with LEDGER only), the
    /// touching lanes that slid) for normal force `f_n` and stiffness `k_s`.
    #[allow(clippy::too_many_arguments)]
    fn shear<V: Lane, const LEDGER: bool>(
        &self,
        f_n: V,
        k_s: V,
        n: V3<V>,
        v_rel: V3<V>,
        slot: V3<V>,
        touch: V::Mask,
        dt: f64,
    ) -> (V3<V>, V, V::Mask);
    fn kept<V: Lane>(&self, shear: V3<V>, k_s: V) -> V3<V>;
}

/// Mindlin's incremental spring, k_s = (k_s/k_n)·k_n, with a Coulomb cap μ·F_n, its history
/// carried as `history` says.
pub(super) struct Mindlin {
    pub ratio: f64,
    pub friction: f64,
    pub history: ShearHistory,
}

impl Mindlin {
    #[inline(always)]
    pub fn of(law: &ContactLaw) -> Self {
        Mindlin {
            ratio: law.shear_ratio,
            friction: law.friction,
            history: law.shear,
        }
    }
}

impl ShearLaw for Mindlin {
    #[inline(always)]
    fn stiffness<V: Lane>(&self, k_n: V) -> V {
        V::splat(self.ratio) * k_n
    }

    #[inline(always)]
    fn shear<V: Lane, const LEDGER: bool>(
        &self,
        f_n: V,
        k_s: V,
        n: V3<V>,
        v_rel: V3<V>,
        slot: V3<V>,
        touch: V::Mask,
        dt: f64,
    ) -> (V3<V>, V, V::Mask) {
        // Turn the kept shear into the contact plane (a kept displacement is turned, then
        // made a force).
        let on = dot(slot, n);
        let m_old2 = dot(slot, slot);
        let mut t = less(slot, on, n);
        if self.history.turn == Turn::Rotate {
            let m_new2 = dot(t, t);
            let zero = V::splat(0.0);
            let sc = V::select(V::splat(1.0), (m_old2 / m_new2).sqrt(), m_new2.gt(zero));
            t = scale(t, sc);
        }
        if self.history.kept == Kept::Displacement {
            t = scale(t, k_s);
        }
        let turned = t;
        let u = scale(less(v_rel, dot(v_rel, n), n), V::splat(dt));
        t = less(t, k_s, u);
        let cap = V::splat(self.friction) * f_n;
        let m2 = dot(t, t);
        let slide = V::both(touch, m2.gt(cap * cap));
        let mut slip = V::splat(0.0);
        // Sliding contacts are few in a packing: the cap's square root and division run
        // only for a lane that has one.
        if V::any(slide) {
            let capped = scale(t, cap / m2.sqrt());
            if LEDGER {
                // The slip part of the increment: what the spring did not take up.
                let d = minus(capped, turned);
                let e = plus(u, [d[0] / k_s, d[1] / k_s, d[2] / k_s]);
                slip = (V::splat(-0.5) * dot(plus(turned, capped), e)).keep(slide);
            }
            t = [
                V::select(t[0], capped[0], slide),
                V::select(t[1], capped[1], slide),
                V::select(t[2], capped[2], slide),
            ];
        }
        (t, slip, slide)
    }

    /// The force, or with [`Kept::Displacement`] F_s/k_s.
    #[inline(always)]
    fn kept<V: Lane>(&self, s: V3<V>, k_s: V) -> V3<V> {
        match self.history.kept {
            Kept::Force => s,
            Kept::Displacement => [s[0] / k_s, s[1] / k_s, s[2] / k_s],
        }
    }
}

/// What the law gives for a lane of contacts.
pub(super) struct LawOut<V: Lane> {
    pub f_n: V,
    pub k_n: V,
    pub k_s: V,
    /// The shear force on B after this step: turned, incremented and capped.
    pub shear: V3<V>,
    /// Energy dissipated by slip (+0 where a contact stuck; with LEDGER only).
    pub slip: V,
    /// The touching contacts that slid.
    pub slide: V::Mask,
}

impl<V: Lane> LawOut<V> {
    /// The total force on B.
    #[inline(always)]
    pub fn force(&self, n: V3<V>) -> V3<V> {
        plus(scale(n, self.f_n), self.shear)
    }

    /// What the shear slot keeps under the shear law `s`.
    #[inline(always)]
    pub fn kept(&self, s: &impl ShearLaw) -> V3<V> {
        s.kept(self.shear, self.k_s)
    }
}

/// A contact law, normal and shear, on a lane of contacts with overlaps `delta`, unit
/// normals `n` from A to B, geometric factors `h`, the relative velocity of B's contact
/// point `v_rel` and the shear slots `slot`; `touch` marks the lanes in contact, `dt` is the
/// step that produced this configuration. Without FRIC the slots are left as they are.
/// Every kernel and the walls' and rod's contacts run this, so they share its bits.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub(super) fn apply_law<
    V: Lane,
    N: NormalLaw,
    S: ShearLaw,
    const FRIC: bool,
    const LEDGER: bool,
>(
    normal: &N,
    shear: &S,
    dt: f64,
    n: V3<V>,
    delta: V,
    h: V,
    v_rel: V3<V>,
    slot: V3<V>,
    touch: V::Mask,
) -> LawOut<V> {
    let (f_n, k_n) = normal.normal(h, delta, || V::splat(0.0) - dot(v_rel, n));
    let k_s = shear.stiffness(k_n);
    let (t, slip, slide) = if FRIC {
        shear.shear::<V, LEDGER>(f_n, k_s, n, v_rel, slot, touch, dt)
    } else {
        (slot, V::splat(0.0), V::none())
    };
    LawOut {
        f_n,
        k_n,
        k_s,
        shear: t,
        slip,
        slide,
    }
}

/// The sphere–sphere geometry of a lane of pairs B − A = `d` with radii summing to
/// `reach`: (in contact, unit normal from A to B, overlap). Lanes not in contact carry
/// whatever the arithmetic gives (NaN at d = 0); the masks clear them.
#[inline(always)]
pub(super) fn spheres<V: Lane>(d: V3<V>, reach: V) -> (V::Mask, V3<V>, V) {
    let d2 = dot(d, d);
    let touch = d2.lt(reach * reach);
    let dist = d2.sqrt();
    (touch, [d[0] / dist, d[1] / dist, d[2] / dist], reach - dist)
}

/// Elastic energy stored in a lane of contacts with shear force `shear`: 0.4·F_n·δ +
/// |F_s|²/(2k_s), +0 where δ ≤ 0.
#[inline(always)]
pub(super) fn strain_lane<V: Lane, const FRIC: bool>(
    law: &ContactLaw,
    f_n: V,
    delta: V,
    k_n: V,
    shear: V3<V>,
) -> V {
    let zero = V::splat(0.0);
    let normal = V::splat(0.4) * f_n * delta;
    let e = if FRIC {
        let twice_ks = V::splat(2.0 * law.shear_ratio) * k_n;
        V::select(normal, normal + dot(shear, shear) / twice_ks, k_n.gt(zero))
    } else {
        normal
    };
    e.keep(delta.gt(zero))
}

#[inline(always)]
fn v3(v: DVec3) -> V3<f64> {
    [v.x, v.y, v.z]
}

#[inline(always)]
fn dv(v: V3<f64>) -> DVec3 {
    DVec3::new(v[0], v[1], v[2])
}

/// Evaluate a contact with overlap `delta > 0` and unit normal `n` pointing from body A to
/// body B. `v_rel` is B's velocity relative to A at the contact; `shear` is the stored shear
/// slot of B, updated in place; `dt` is the step that produced this configuration.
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
    let (n3, v, slot) = (v3(n), v3(v_rel), v3(*shear));
    let m = Mindlin::of(law);
    let out = if law.friction > 0.0 {
        apply_law::<f64, _, _, true, true>(&Hertz, &m, dt, n3, delta, h_n, v, slot, true)
    } else {
        apply_law::<f64, _, _, false, true>(&Hertz, &m, dt, n3, delta, h_n, v, slot, true)
    };
    if law.friction > 0.0 {
        *shear = dv(out.kept(&m));
    }
    ContactOut {
        force: dv(out.force(n3)),
        f_n: out.f_n,
        k_n: out.k_n,
        slip: out.slip,
    }
}

/// Elastic energy of a contact with h_n `h`, overlap `delta` > 0 and shear slot `shear`:
/// [`strain_energy`] of the law's F_n and k_n, with the same operations as the kernels.
#[inline(always)]
pub fn contact_strain(law: &ContactLaw, h: f64, delta: f64, shear: DVec3) -> f64 {
    let (f_n, k_n) = Hertz.normal(h, delta, || 0.0);
    strain_energy(law, f_n, delta, k_n, shear_force(law, k_n, shear))
}

/// The shear force a shear slot stands for at normal stiffness `k_n`: the slot itself, or
/// with [`Kept::Displacement`] the kept displacement times k_s.
#[inline(always)]
pub fn shear_force(law: &ContactLaw, k_n: f64, slot: DVec3) -> DVec3 {
    match law.shear.kept {
        Kept::Force => slot,
        Kept::Displacement => slot * (law.shear_ratio * k_n),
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
