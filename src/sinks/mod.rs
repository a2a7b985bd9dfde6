//! Consumers of the event stream: the progress printer and results writer, the rerun recorder and the ParaView writer.

pub mod output;
pub mod record;
pub mod vtk;
