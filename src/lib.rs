//! spt-vcc: the Standard Penetration Test as a 3-D DEM simulation in a virtual
//! calibration chamber.
//!
//! - [`sim`]: the DEM core (particles, contacts, walls, rod, driving force), no I/O.
//! - [`scene`] and [`phases`]: a world composed from a preset, and the phases run on it.
//! - [`runner`]: runs a preset's phases (preparation, installation, blows), emitting
//!   [`events::SimEvent`]s to [`events::EventSink`]s.
//! - Front ends are sinks: the progress printer and results writer ([`output`]), the TUI,
//!   the rerun recorder ([`record`]), the ParaView writer ([`vtk`]).

pub mod alloc;
pub mod bench;
pub mod checkpoint;
pub mod convergence;
pub mod embedded;
pub mod events;
pub mod explain;
pub mod extreme;
pub mod measures;
pub mod output;
pub mod overburden;
pub mod phases;
pub mod preset;
pub mod record;
pub mod runner;
pub mod scene;
pub mod sim;
pub mod slurm;
pub mod study;
pub mod summary;
pub mod tui;
pub mod vtk;
