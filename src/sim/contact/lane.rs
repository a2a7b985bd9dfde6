//! The number type the contact arithmetic is written over: one `f64` (a wall or rod
//! contact, a lane of the portable kernel) or a SIMD register of them (the AVX2 kernel).
//! Every operation is one IEEE operation per lane, without FMA, so code written once over
//! [`Lane`] gives the same bits on every lane type.

use std::ops::{Add, Div, Mul, Sub};

/// A lane of f64 contacts and its comparison mask.
pub(super) trait Lane:
    Copy + Add<Output = Self> + Sub<Output = Self> + Mul<Output = Self> + Div<Output = Self>
{
    type Mask: Copy;
    fn splat(x: f64) -> Self;
    fn sqrt(self) -> Self;
    fn lt(self, b: Self) -> Self::Mask;
    /// `m ? b : a` per lane.
    fn select(a: Self, b: Self, m: Self::Mask) -> Self;
    /// `self` where `m`, else +0.
    fn keep(self, m: Self::Mask) -> Self;
    fn both(a: Self::Mask, b: Self::Mask) -> Self::Mask;
    fn any(m: Self::Mask) -> bool;
    /// The mask with no lane set.
    fn none() -> Self::Mask;

    #[inline(always)]
    fn gt(self, b: Self) -> Self::Mask {
        b.lt(self)
    }
}

impl Lane for f64 {
    type Mask = bool;
    #[inline(always)]
    fn splat(x: f64) -> Self {
        x
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        f64::sqrt(self)
    }
    #[inline(always)]
    fn lt(self, b: Self) -> bool {
        self < b
    }
    #[inline(always)]
    fn select(a: Self, b: Self, m: bool) -> Self {
        if m {
            b
        } else {
            a
        }
    }
    #[inline(always)]
    fn keep(self, m: bool) -> Self {
        if m {
            self
        } else {
            0.0
        }
    }
    #[inline(always)]
    fn both(a: bool, b: bool) -> bool {
        a && b
    }
    #[inline(always)]
    fn any(m: bool) -> bool {
        m
    }
    #[inline(always)]
    fn none() -> bool {
        false
    }
}

/// A vector of lanes, x, y, z.
pub(super) type V3<V> = [V; 3];

/// (a·b) in the order every kernel sums it: (x + y) + z.
#[inline(always)]
pub(super) fn dot<V: Lane>(a: V3<V>, b: V3<V>) -> V {
    (a[0] * b[0] + a[1] * b[1]) + a[2] * b[2]
}

/// s·a, lane by lane.
#[inline(always)]
pub(super) fn scale<V: Lane>(a: V3<V>, s: V) -> V3<V> {
    [a[0] * s, a[1] * s, a[2] * s]
}

/// a − s·n: a with s of n taken off.
#[inline(always)]
pub(super) fn less<V: Lane>(a: V3<V>, s: V, n: V3<V>) -> V3<V> {
    [a[0] - s * n[0], a[1] - s * n[1], a[2] - s * n[2]]
}

#[inline(always)]
pub(super) fn plus<V: Lane>(a: V3<V>, b: V3<V>) -> V3<V> {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

#[inline(always)]
pub(super) fn minus<V: Lane>(a: V3<V>, b: V3<V>) -> V3<V> {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

/// a × b, each component as the kernels compute it: a_y·b_z − a_z·b_y, …
#[inline(always)]
pub(super) fn cross<V: Lane>(a: V3<V>, b: V3<V>) -> V3<V> {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
