//! The scene a preset describes: the preset schema and its validation, the shipped presets, the world composed from it, and the phases run on that world (preparation, installation, seating, blows). Depends on the core ([`crate::sim`]) and speaks the [`crate::protocol`].

pub mod embedded;
pub mod estimate;
pub mod phases;
pub mod preset;
pub mod scene;
