//! spt-vcc: the Standard Penetration Test as a 3-D DEM simulation in a virtual
//! calibration chamber.
//!
//! - [`sim`]: the DEM core (particles, contacts, walls, rod), no I/O.
//! - [`runner`]: runs a preset's phases (preparation, installation, blows), emitting
//!   [`events::SimEvent`]s to [`events::EventSink`]s.
//! - front ends are sinks: `tui`, `record` (rerun), the results writer.

pub mod events;
pub mod preset;
pub mod record;
pub mod runner;
pub mod summary;
