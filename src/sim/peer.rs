//! The peer benchmark's scene (`shared/anchors/peer-bench`): a packing on a floor inside a
//! cylinder or a square box, open at the top, with the peer codes' material (G = 9 GPa,
//! ν = 0.2, μ = 0.28). The bench, the step benchmarks and the core's own tests build it from
//! plain positions and radii.

use crate::sim::contact::{mix, ContactLaw};
use crate::sim::{Shape, Wall, World, WorldParams};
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
    let plane = |n: DVec3| Shape::Plane {
        normal: n,
        hole_radius: 0.0,
    };
    w.add_wall(Wall::new(plane(DVec3::Z), 0.0, law));
    match container {
        Container::Cylinder(d) => {
            w.add_wall(Wall::new(Shape::Cylinder, d / 2.0, law));
        }
        Container::Box(l) | Container::Rect(l, _) => {
            let ly = match container {
                Container::Rect(_, ly) => ly,
                _ => l,
            };
            w.add_wall(Wall::new(plane(DVec3::X), 0.0, law));
            w.add_wall(Wall::new(plane(-DVec3::X), -l, law));
            w.add_wall(Wall::new(plane(DVec3::Y), 0.0, law));
            w.add_wall(Wall::new(plane(-DVec3::Y), -ly, law));
        }
    }
    w
}
