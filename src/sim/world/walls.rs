//! The walls: shapes, stress servo and contact geometry, and a wall's contacts with its
//! candidates in one particle chunk (the pair pass calls it from each chunk's task).

use crate::sim::contact::{self, ContactLaw};
use glam::DVec3;

/// What the contact pass and the servo ask of a wall's surface. `position` is the wall's one
/// coordinate (a plane's offset n·x, a cylinder's radius), which the servo moves at `speed`.
/// A new shape is a type implementing this, a variant of [`Shape`] and its arm in
/// `each_shape!`.
pub trait Surface {
    /// Gap between the surface and the point x, and the unit normal from the wall to x.
    fn probe(&self, position: f64, x: DVec3) -> (f64, DVec3);
    /// Velocity of the surface at x.
    fn velocity_at(&self, speed: f64, x: DVec3) -> DVec3;
    /// Sign that turns "move away from the specimen" into d position/dt.
    fn outward(&self) -> f64;
}

/// An infinite plane n·x = position, `normal` pointing into the specimen, with a hole of
/// `hole_radius` around the z axis (the top plate's hole for the rod; 0: none).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plane {
    pub normal: DVec3,
    pub hole_radius: f64,
}

/// The inside of an infinite cylinder of radius = position around the z axis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Cylinder;

/// A wall's shape: the surfaces a wall can have, dispatched statically (the contact pass
/// probes a wall once per candidate).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Shape {
    Plane(Plane),
    Cylinder(Cylinder),
}

impl Shape {
    /// A plane without a hole, facing `normal`.
    pub fn plane(normal: DVec3) -> Shape {
        Shape::Plane(Plane {
            normal,
            hole_radius: 0.0,
        })
    }
}

/// `$body` with `$s` bound to the shape's surface, for every variant of [`Shape`].
macro_rules! each_shape {
    ($shape:expr, $s:ident => $body:expr) => {
        match $shape {
            Shape::Plane($s) => $body,
            Shape::Cylinder($s) => $body,
        }
    };
}

impl Surface for Shape {
    #[inline(always)]
    fn probe(&self, position: f64, x: DVec3) -> (f64, DVec3) {
        each_shape!(self, s => s.probe(position, x))
    }
    #[inline(always)]
    fn velocity_at(&self, speed: f64, x: DVec3) -> DVec3 {
        each_shape!(self, s => s.velocity_at(speed, x))
    }
    #[inline(always)]
    fn outward(&self) -> f64 {
        each_shape!(self, s => s.outward())
    }
}

impl Surface for Plane {
    #[inline(always)]
    fn probe(&self, position: f64, x: DVec3) -> (f64, DVec3) {
        let (normal, hole_radius) = (self.normal, self.hole_radius);
        let d = normal.dot(x) - position;
        if hole_radius > 0.0 {
            let rho = (x.x * x.x + x.y * x.y).sqrt();
            if rho < hole_radius {
                // Closest point is the hole's rim.
                if rho == 0.0 {
                    return (f64::INFINITY, normal);
                }
                let on_plane = x - d * normal;
                let rim = DVec3::new(
                    on_plane.x * hole_radius / rho,
                    on_plane.y * hole_radius / rho,
                    on_plane.z,
                );
                let v = x - rim;
                let l = v.length();
                return (l, v / l);
            }
        }
        (d, normal)
    }
    #[inline(always)]
    fn velocity_at(&self, speed: f64, _: DVec3) -> DVec3 {
        self.normal * speed
    }
    fn outward(&self) -> f64 {
        -1.0
    }
}

impl Surface for Cylinder {
    #[inline(always)]
    fn probe(&self, position: f64, x: DVec3) -> (f64, DVec3) {
        let rho = (x.x * x.x + x.y * x.y).sqrt();
        let n = if rho > 0.0 {
            DVec3::new(-x.x / rho, -x.y / rho, 0.0)
        } else {
            DVec3::X
        };
        (position - rho, n)
    }
    #[inline(always)]
    fn velocity_at(&self, speed: f64, x: DVec3) -> DVec3 {
        let rho = (x.x * x.x + x.y * x.y).sqrt();
        if rho > 0.0 {
            DVec3::new(x.x / rho, x.y / rho, 0.0) * speed
        } else {
            DVec3::ZERO
        }
    }
    fn outward(&self) -> f64 {
        1.0
    }
}

/// Stress control of a wall: speed = gain·(σ − target), capped.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Servo {
    /// Target stress, Pa.
    pub target: f64,
    /// Relaxation factor λ: a step corrects λ of the force error with the current stiffness.
    pub relaxation: f64,
    /// Speed cap, m/s.
    pub max_speed: f64,
    /// If set, the servo relaxes its force error with this time constant, s (a step
    /// corrects Δt/τ of it, at most half), so its dynamics do not change with Δt; if not,
    /// it corrects `relaxation` of it per step (quasi-static phases).
    pub response_time: Option<f64>,
}

/// A wall.
#[derive(Debug, Clone)]
pub struct Wall {
    pub shape: Shape,
    /// Plane offset (n·x on the surface) or cylinder radius, m.
    pub position: f64,
    /// d position/dt, m/s.
    pub speed: f64,
    pub law: ContactLaw,
    pub servo: Option<Servo>,
    /// Total normal force the particles put on the wall, N (≥ 0).
    pub force: f64,
    /// Σ k_n of its contacts, N/m.
    pub stiffness: f64,
    /// Wall area for the stress, m² (set by the chamber each step).
    pub area: f64,
    pub contacts: usize,
    pub(super) candidates: Vec<u32>,
    /// The candidates in particle chunk c: `candidates[cand_chunk[c]..cand_chunk[c + 1]]`.
    pub(super) cand_chunk: Vec<u32>,
    pub(super) shear: Vec<DVec3>,
    pub(super) moved: f64,
    pub(super) parts: Vec<BodyStats>,
}

/// One wall or rod candidate's contact result, from the parallel pass (which adds the
/// force to the particle); the body's sums are taken from these afterwards, in candidate
/// order.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct Slot {
    pub(super) touch: bool,
    pub(super) force: DVec3,
    pub(super) shear: DVec3,
    pub(super) slip: f64,
    /// F·n (walls), k_n, δ/r and |F|.
    pub(super) normal: f64,
    pub(super) k_n: f64,
    pub(super) overlap: f64,
    pub(super) magnitude: f64,
}

/// Sums of a chunk of wall candidates (combined in chunk order: thread-count independent).
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct BodyStats {
    pub(super) force: f64,
    pub(super) stiff: f64,
    pub(super) count: usize,
    pub(super) k_max: f64,
    pub(super) sum_force: f64,
    pub(super) overlap: f64,
    pub(super) worst: usize,
}

impl Wall {
    pub fn new(shape: Shape, position: f64, law: ContactLaw) -> Self {
        Wall {
            shape,
            position,
            speed: 0.0,
            law,
            servo: None,
            force: 0.0,
            stiffness: 0.0,
            area: 1.0,
            contacts: 0,
            candidates: Vec::new(),
            shear: Vec::new(),
            cand_chunk: Vec::new(),
            moved: 0.0,
            parts: Vec::new(),
        }
    }

    /// Measured stress, Pa.
    pub fn stress(&self) -> f64 {
        self.force / self.area
    }

    /// Sign that turns "move away from the specimen" into d position/dt.
    pub(super) fn outward(&self) -> f64 {
        self.shape.outward()
    }

    /// Gap between particle surface and wall, and the unit normal from wall to particle.
    #[inline(always)]
    pub(super) fn probe(&self, x: DVec3) -> (f64, DVec3) {
        // The match right here rather than through `Shape`'s `Surface`: one call level less
        // in the contact pass, which the interleaved benchmark could tell apart.
        each_shape!(&self.shape, s => s.probe(self.position, x))
    }

    /// Velocity of the wall surface at x.
    #[inline(always)]
    fn velocity_at(&self, x: DVec3) -> DVec3 {
        each_shape!(&self.shape, s => s.velocity_at(self.speed, x))
    }
}

/// A wall's contacts with its candidates in one particle chunk (from p0), into their slots
/// and the particles' force sums `acc`.
pub(super) fn wall_chunk(
    wall: &Wall,
    cands: &[u32],
    slots: &mut [Slot],
    b: contact::Bodies,
    dt: f64,
    acc: &mut [DVec3],
    p0: usize,
) {
    let (pos, vel, rad) = (b.pos, b.vel, b.rad);
    let (law, shear) = (&wall.law, &wall.shear);
    let fric = law.friction > 0.0;
    for (&i, slot) in cands.iter().zip(slots) {
        let i = i as usize;
        let (gap, n) = wall.probe(pos[i]);
        let delta = rad[i] - gap;
        if delta <= 0.0 {
            *slot = Slot::default();
            continue;
        }
        let v_rel = vel[i] - wall.velocity_at(pos[i]);
        let mut sh = if fric { shear[i] } else { DVec3::ZERO };
        let h = law.h_n(rad[i], f64::INFINITY);
        let out = contact::evaluate(law, h, delta, n, v_rel, &mut sh, dt);
        *slot = Slot {
            touch: true,
            force: out.force,
            shear: sh,
            slip: out.slip,
            normal: out.force.dot(n),
            k_n: out.k_n,
            overlap: delta / rad[i],
            magnitude: out.force.length(),
        };
        acc[i - p0] += out.force;
    }
}
