//! The DEM core: particles, contacts, walls, rod, driving force. No terminal, file or
//! recording code lives here.

pub mod contact;
pub mod driving;
pub mod neighbors;
pub mod peer;
pub mod phase_timers;
pub mod wave;
pub mod world;

pub use world::{
    rayleigh_step, Cylinder, Divergence, Plane, Rod, RodDrive, Servo, Shape, Surface, Wall, World,
    WorldParams,
};
