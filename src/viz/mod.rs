//! Rerun logging of [`StepTrace`](crate::agent::StepTrace)s: the entity paths (defined once, in
//! [`paths`]) and [`RerunRecorder`], a [`StepObserver`](crate::eval::runner::StepObserver).
//! The pipeline never calls into this module; a run without a recorder pays nothing for it.

pub mod paths;
pub mod recorder;

pub use recorder::{RecorderOptions, RecorderStats, RerunRecorder, Sink, VizError, score_color};

#[cfg(test)]
mod tests;
