//! spt-vcc: the Standard Penetration Test as a 3-D DEM simulation in a virtual
//! calibration chamber. Each folder is a layer; dependencies point one way:
//!
//! - [`sim`]: the DEM core (particles, contacts, walls, rod, driving force): plain
//!   parameters in, no I/O, nothing of presets or front ends.
//! - [`protocol`]: what a run says ([`protocol::events::SimEvent`]) and measures
//!   ([`protocol::measures::BlowResult`], [`protocol::summary::Summary`]).
//! - [`model`]: the preset schema, the scene composed from it and the phases run on it
//!   (built on [`sim`], speaking [`protocol`]).
//! - [`run`]: orchestration: the runner with its checkpoints, studies, the convergence
//!   ladder, the extreme suite, the explainer, the bench and the Slurm path.
//! - [`sinks`] and [`tui`]: front ends fed by the event stream: the progress printer and
//!   results writer, the rerun recorder, the ParaView writer and the terminal UI.
//! - [`alloc`]: system glue (the allocator, with huge pages for big blocks).

#![deny(unsafe_op_in_unsafe_fn)]
#![warn(clippy::undocumented_unsafe_blocks)]

pub mod alloc;
pub mod model;
pub mod protocol;
pub mod run;
pub mod sim;
pub mod sinks;
pub mod tui;
