//! Scene assembly: a [`World`] composed from the parts a preset names (walls with servos,
//! rod, gravity on particles only when asked), and the chamber's stress bookkeeping.

use crate::model::preset::Preset;
use crate::protocol::events::WallOutline;
use crate::sim::contact::{mix, ContactLaw};
use crate::sim::{Cylinder, Plane, Rod, Servo, Shape, Wall, World, WorldParams};
use glam::DVec3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::f64::consts::PI;

/// Why a preset's scene cannot be built; each names the preset field to change.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SceneError {
    /// Two materials whose mixed Poisson ratio leaves (−1, 0.5).
    #[error("{field}: {pair} mixed Poisson ratio {nu} outside (-1, 0.5)")]
    Mix {
        field: &'static str,
        pair: &'static str,
        nu: f64,
    },
    /// Random placement found no free spot for a particle.
    #[error(
        "could not place particle {particle} of {count} at radius factor {factor}: lower \
         specimen.initial_radius_factor"
    )]
    Placement {
        particle: usize,
        count: usize,
        factor: f64,
    },
}

/// Indices of the chamber walls in `World::walls`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChamberWalls {
    pub bottom: usize,
    pub top: usize,
    pub lateral: usize,
    /// Radius of the top plate's hole (0 without a rod), m.
    pub hole: f64,
}

impl ChamberWalls {
    pub fn radius(&self, w: &World) -> f64 {
        w.walls[self.lateral].position
    }
    pub fn z_bottom(&self, w: &World) -> f64 {
        w.walls[self.bottom].position
    }
    pub fn z_top(&self, w: &World) -> f64 {
        -w.walls[self.top].position
    }
    pub fn height(&self, w: &World) -> f64 {
        self.z_top(w) - self.z_bottom(w)
    }
    pub fn volume(&self, w: &World) -> f64 {
        PI * self.radius(w).powi(2) * self.height(w)
    }

    /// Open the top plate's hole for a rod of radius `r`.
    pub fn open_hole(&mut self, w: &mut World, r: f64) {
        self.hole = r;
        if let Shape::Plane(plate) = &mut w.walls[self.top].shape {
            plate.hole_radius = r;
        }
        self.update_areas(w);
    }

    /// Wall areas follow the walls (call before each step while walls move).
    pub fn update_areas(&self, w: &mut World) {
        let r = self.radius(w);
        let h = self.height(w);
        w.walls[self.bottom].area = PI * r * r;
        w.walls[self.top].area = PI * (r * r - self.hole * self.hole);
        w.walls[self.lateral].area = 2.0 * PI * r * h;
    }

    /// Every wall of `w` as the front ends draw it, in the world's order of walls: a plate
    /// (the chamber's planes are horizontal) spans the lateral wall's radius, the lateral wall
    /// the plates' heights.
    pub fn outlines(&self, w: &World) -> Vec<WallOutline> {
        let (radius, z_bottom, z_top) = (self.radius(w), self.z_bottom(w), self.z_top(w));
        w.walls
            .iter()
            .map(|wall| match wall.shape {
                Shape::Plane(plate) => WallOutline::Plate {
                    z: wall.position / plate.normal.z,
                    radius,
                    hole: plate.hole_radius,
                },
                Shape::Cylinder(_) => WallOutline::Tube {
                    radius: wall.position,
                    z_bottom,
                    z_top,
                },
            })
            .collect()
    }

    /// (top, bottom, lateral) stresses, Pa.
    pub fn stresses(&self, w: &World) -> [f64; 3] {
        [
            w.walls[self.top].stress(),
            w.walls[self.bottom].stress(),
            w.walls[self.lateral].stress(),
        ]
    }

    /// Servo every wall to `target` (None: fix the walls). The speed cap keeps a wall's
    /// move per step below 2e-4 of the smallest radius, so that a wall closing on a loose
    /// packing cannot ram heavy (density-scaled) particles into deep overlaps.
    pub fn set_servo(&self, w: &mut World, target: Option<f64>) {
        let r_min = w.radii.iter().cloned().fold(f64::INFINITY, f64::min);
        let max_speed = (2e-4 * r_min / w.dt).min(0.2);
        for k in [self.bottom, self.top, self.lateral] {
            let wall = &mut w.walls[k];
            wall.servo = target.map(|t| Servo {
                target: t,
                relaxation: 0.2,
                max_speed,
                response_time: None,
            });
            if target.is_none() {
                wall.speed = 0.0;
            }
        }
    }

    /// Hold wall `k` still where it is (no servo).
    pub fn hold(&self, w: &mut World, k: usize) {
        w.walls[k].servo = None;
        w.walls[k].speed = 0.0;
    }

    /// Give the servos a fixed time constant τ (s) instead of a per-step relaxation.
    pub fn set_servo_response(&self, w: &mut World, tau: f64) {
        for k in [self.bottom, self.top, self.lateral] {
            if let Some(s) = &mut w.walls[k].servo {
                s.response_time = Some(tau);
            }
        }
    }

    /// Largest relative stress error against `target`.
    pub fn stress_error(&self, w: &World, target: f64) -> f64 {
        self.stresses(w)
            .iter()
            .map(|s| ((s - target) / target.max(1.0)).abs())
            .fold(0.0, f64::max)
    }

    /// Porosity inside the walls: 1 − ΣV_p / V.
    pub fn porosity(&self, w: &World) -> f64 {
        let solid: f64 = w.radii.iter().map(|r| 4.0 / 3.0 * PI * r * r * r).sum();
        1.0 - solid / self.volume(w)
    }
}

/// Laws of the preset's material pairs. Errors name the preset fields whose mix is
/// impossible.
pub struct Laws {
    pub sand: ContactLaw,
    pub wall: ContactLaw,
    pub rod: Option<ContactLaw>,
}

pub fn laws(p: &Preset) -> Result<Laws, SceneError> {
    let mixed = |field, pair| move |nu| SceneError::Mix { field, pair, nu };
    let s = &p.sand;
    let sand = ContactLaw::new(
        mix(s.shear_modulus, s.poisson, s.shear_modulus, s.poisson)
            .map_err(mixed("sand.poisson", "sand–sand"))?,
        s.friction,
    );
    let c = &p.chamber;
    let wall = ContactLaw::new(
        mix(
            s.shear_modulus,
            s.poisson,
            c.wall_shear_modulus,
            c.wall_poisson,
        )
        .map_err(mixed("chamber.wall_poisson", "sand–wall"))?,
        c.wall_friction,
    );
    let rod = match &p.rod {
        Some(r) => Some(ContactLaw::new(
            mix(s.shear_modulus, s.poisson, r.shear_modulus, r.poisson)
                .map_err(mixed("rod.poisson", "sand–rod"))?,
            r.friction,
        )),
        None => None,
    };
    Ok(Laws { sand, wall, rod })
}

/// World parameters for a phase.
pub fn world_params(p: &Preset, r_min: f64, damping: f64) -> WorldParams {
    WorldParams {
        dt_fraction: p.numerics.dt_fraction,
        skin: p.numerics.skin_fraction * r_min,
        damping,
        particle_gravity: if p.gravity.on_particles {
            p.gravity.acceleration
        } else {
            0.0
        },
        rod_gravity: p.gravity.acceleration,
        overlap_cap: p.numerics.overlap_cap,
    }
}

/// Sample particle radii from the grading (by mass) until their volume fills the solid
/// fraction of the chamber at the target porosity, then scale them all by a hair so the
/// volume is exact.
pub fn sample_radii(p: &Preset, rng: &mut ChaCha8Rng) -> Vec<f64> {
    let g = &p.sand.grading;
    let d_min = g[0][0];
    let inverse_cdf = |u: f64| -> f64 {
        let pct = u * 100.0;
        for k in 1..g.len() {
            if pct <= g[k][1] {
                let (d0, p0) = (g[k - 1][0], g[k - 1][1]);
                let (d1, p1) = (g[k][0], g[k][1]);
                if p1 <= p0 {
                    return d1;
                }
                return d0 + (d1 - d0) * (pct - p0) / (p1 - p0);
            }
        }
        g[g.len() - 1][0]
    };
    let r_c = p.chamber.diameter / 2.0;
    let target = (1.0 - p.specimen.porosity) * PI * r_c * r_c * p.chamber.height;
    let mut radii = Vec::new();
    let mut volume = 0.0;
    while volume < target {
        // The table is by mass; accepting with (d_min/d)³ turns it into a number law.
        let d = inverse_cdf(rng.random::<f64>());
        if rng.random::<f64>() > (d_min / d).powi(3) {
            continue;
        }
        let r = d / 2.0;
        radii.push(r);
        volume += 4.0 / 3.0 * PI * r * r * r;
    }
    let s = (target / volume).cbrt();
    radii.iter().map(|r| r * s).collect()
}

/// Place particles (radii × `factor`) at random without overlap inside the chamber.
pub fn place(
    p: &Preset,
    radii: &[f64],
    factor: f64,
    rng: &mut ChaCha8Rng,
) -> Result<Vec<DVec3>, SceneError> {
    let r_c = p.chamber.diameter / 2.0;
    let h = p.chamber.height;
    let r_max = radii.iter().cloned().fold(0.0, f64::max) * factor;
    let cell = 2.0 * r_max;
    let n_xy = ((2.0 * r_c) / cell).ceil() as usize + 1;
    let n_z = (h / cell).ceil() as usize + 1;
    let mut grid: Vec<Vec<u32>> = vec![Vec::new(); n_xy * n_xy * n_z];
    let idx = |x: DVec3| -> (usize, usize, usize) {
        (
            (((x.x + r_c) / cell) as usize).min(n_xy - 1),
            (((x.y + r_c) / cell) as usize).min(n_xy - 1),
            ((x.z / cell) as usize).min(n_z - 1),
        )
    };
    let mut out: Vec<DVec3> = Vec::with_capacity(radii.len());
    for (k, r0) in radii.iter().enumerate() {
        let r = r0 * factor;
        let mut placed = false;
        for _ in 0..100_000 {
            let rho = (r_c - r) * rng.random::<f64>().sqrt();
            let th = rng.random::<f64>() * 2.0 * PI;
            let x = DVec3::new(
                rho * th.cos(),
                rho * th.sin(),
                r + (h - 2.0 * r) * rng.random::<f64>(),
            );
            let (cx, cy, cz) = idx(x);
            let mut ok = true;
            'outer: for z in cz.saturating_sub(1)..=(cz + 1).min(n_z - 1) {
                for y in cy.saturating_sub(1)..=(cy + 1).min(n_xy - 1) {
                    for xx in cx.saturating_sub(1)..=(cx + 1).min(n_xy - 1) {
                        for &j in &grid[(z * n_xy + y) * n_xy + xx] {
                            let rj = radii[j as usize] * factor;
                            if (out[j as usize] - x).length_squared() < (r + rj) * (r + rj) {
                                ok = false;
                                break 'outer;
                            }
                        }
                    }
                }
            }
            if ok {
                grid[(cz * n_xy + cy) * n_xy + cx].push(k as u32);
                out.push(x);
                placed = true;
                break;
            }
        }
        if !placed {
            return Err(SceneError::Placement {
                particle: k,
                count: radii.len(),
                factor,
            });
        }
    }
    Ok(out)
}

/// The specimen scene: particles at their placed positions (radii × factor), chamber walls
/// at the preset geometry, no rod. Masses are those of the final radii.
pub fn specimen_world(p: &Preset) -> Result<(World, ChamberWalls, Vec<f64>), SceneError> {
    let laws = laws(p)?;
    let mut rng = ChaCha8Rng::seed_from_u64(p.seed);
    let radii = sample_radii(p, &mut rng);
    let factor = p.specimen.initial_radius_factor;
    let positions = place(p, &radii, factor, &mut rng)?;
    let r_min = radii.iter().cloned().fold(f64::INFINITY, f64::min);
    let s = &p.sand;
    let placed: Vec<f64> = radii.iter().map(|r| r * factor).collect();
    let mut w = World::new(
        positions,
        placed,
        s.density,
        s.shear_modulus,
        s.poisson,
        laws.sand,
        world_params(p, r_min, p.damping.prepare),
    );
    let final_masses = radii
        .iter()
        .map(|r| s.density * 4.0 / 3.0 * PI * r * r * r)
        .collect();
    w.set_base_masses(final_masses);
    // The top plate's hole opens when the rod arrives (see `ChamberWalls::open_hole`); during
    // preparation it is closed so the specimen does not depend on the rod.
    let hole = 0.0;
    let bottom = w.add_wall(Wall::new(Shape::plane(DVec3::Z), 0.0, laws.wall));
    let top = w.add_wall(Wall::new(
        Shape::Plane(Plane {
            normal: -DVec3::Z,
            hole_radius: hole,
        }),
        -p.chamber.height,
        laws.wall,
    ));
    let lateral = w.add_wall(Wall::new(
        Shape::Cylinder(Cylinder),
        p.chamber.diameter / 2.0,
        laws.wall,
    ));
    let chamber = ChamberWalls {
        bottom,
        top,
        lateral,
        hole,
    };
    chamber.update_areas(&mut w);
    // Renumber the particles along a Morton curve at every rebuild: the sampling places them
    // in random order, and the pair kernel's gathers would miss the cache (the figure is in
    // docs/performance.md). The returned radii are by particle id (see `World::ids`).
    w.set_spatial_sort(true);
    Ok((w, chamber, radii))
}

/// The rod part, tip at `tip_z`, mass from the preset.
pub fn rod_part(p: &Preset, tip_z: f64) -> Option<Rod> {
    let laws = laws(p).ok()?;
    let r = p.rod.as_ref()?;
    Some(Rod::new(r.diameter / 2.0, tip_z, r.mass(), laws.rod?))
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::protocol::events::Geometry;

    /// The front ends draw the chamber from the world's own walls: the lateral wall spans the
    /// plates, each plate the lateral wall's radius, and the top plate shows the rod's hole
    /// once it is opened; a wall that moves moves its outline.
    #[test]
    fn outlines_follow_the_worlds_walls() {
        let tiny = crate::model::embedded::PRESETS[0].1;
        let p = Preset::from_toml_str(tiny, "tiny", &[]).unwrap();
        let (mut w, mut ch, _) = specimen_world(&p).unwrap();
        let closed = Geometry::chamber(0.1, 0.0, 0.2, 0.0, None);
        assert_eq!(ch.outlines(&w), closed.walls);
        ch.open_hole(&mut w, 0.02);
        w.walls[ch.lateral].position = 0.11;
        let open = Geometry {
            walls: ch.outlines(&w),
            rod: None,
        };
        assert_eq!(open.radius(), 0.11);
        assert_eq!((open.z_bottom(), open.z_top()), (0.0, 0.2));
        assert!(open.walls.iter().any(|o| o.hole() == 0.02));
        assert!(open.moved(&closed, 1e-5));
        assert!(!open.moved(&open.clone(), 0.0));
    }
}
