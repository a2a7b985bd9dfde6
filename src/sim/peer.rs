//! The peer benchmark's scene (`shared/anchors/peer-bench`): a packing on a floor inside a
//! cylinder or a square box, open at the top, with the peer codes' material (G = 9 GPa,
//! ν = 0.2, μ = 0.28). The bench, the step benchmarks and the core's own tests build it from
//! plain positions and radii.

use crate::sim::contact::{mix, ContactLaw};
use crate::sim::{Cylinder, Shape, Wall, World, WorldParams};
use glam::DVec3;

/// Container of a packing file.
#[derive(Debug, Clone, Copy)]
pub enum Container {
    /// Cylinder of this diameter centred on x = y = 0.
    Cylinder(f64),
    /// Square box [0, L]².
    Box(f64),
    /// Box [0, Lx] × [0, Ly] (a tiled box packing).
    Rect(f64, f64),
}

/// The peer-benchmark scene around a packing.
pub fn peer_world(positions: Vec<DVec3>, radii: Vec<f64>, container: Container) -> World {
    let (g, nu, mu) = (9e9, 0.2, 0.28);
    let law = ContactLaw::new(mix(g, nu, g, nu).expect("valid sand"), mu);
    let params = WorldParams {
        dt_fraction: 0.2,
        skin: 1.66e-3,
        damping: 0.05,
        particle_gravity: 9.81,
        rod_gravity: 9.81,
        overlap_cap: 0.5,
    };
    let mut w = World::new(positions, radii, 2650.0, g, nu, law, params);
    w.add_wall(Wall::new(Shape::plane(DVec3::Z), 0.0, law));
    match container {
        Container::Cylinder(d) => {
            w.add_wall(Wall::new(Shape::Cylinder(Cylinder), d / 2.0, law));
        }
        Container::Box(l) => add_box_sides(&mut w, law, l, l),
        Container::Rect(lx, ly) => add_box_sides(&mut w, law, lx, ly),
    }
    w
}

/// The four sides of the box [0, lx] × [0, ly], in the order x, −x, y, −y.
fn add_box_sides(w: &mut World, law: ContactLaw, lx: f64, ly: f64) {
    for (normal, offset) in [
        (DVec3::X, 0.0),
        (-DVec3::X, -lx),
        (DVec3::Y, 0.0),
        (-DVec3::Y, -ly),
    ] {
        w.add_wall(Wall::new(Shape::plane(normal), offset, law));
    }
}
