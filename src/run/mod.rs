//! Orchestration: the runner that drives a preset's phases and checkpoints them, studies over seeds and sweep points (with the overburden fit), the convergence ladder, the extreme suite, the scene explainer, the output-folder check, the bench and the Slurm path.

pub mod bench;
pub mod checkpoint;
pub mod convergence;
pub mod explain;
pub mod extreme;
mod figure;
pub mod output_check;
pub mod overburden;
pub mod runner;
pub mod slurm;
pub mod study;
