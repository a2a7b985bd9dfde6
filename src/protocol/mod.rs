//! The vocabulary between the physics and its front ends: the events a run emits, the measures of a blow and the run's summary. Depends on nothing but the preset types it names.

pub mod events;
pub mod measures;
pub mod series;
pub mod summary;
