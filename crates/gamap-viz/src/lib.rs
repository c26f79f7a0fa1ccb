//! Rerun logging of [`StepTrace`](gamap_agent::agent::StepTrace)s: the entity paths (defined once, in
//! [`paths`]), [`RerunRecorder`], a [`StepObserver`](gamap_eval::runner::StepObserver), and the
//! default viewer layout ([`blueprint`]) it sends with every recording.
//! The pipeline never calls into this module; a run without a recorder pays nothing for it.

pub mod blueprint;
pub mod colour;
pub mod draw;
pub mod failures;
pub mod paths;
pub mod pictures;
pub mod recorder;
pub mod rerun;
pub mod score_pictures;
pub mod viewer;

pub use blueprint::{LayoutSpec, default_blueprint};
pub use colour::score_color;
pub use failures::{FailureRecorder, recording_file_name, run_keeping_failed_recording};
pub use pictures::{MapMarks, ga_map_figure, ga_map_picture};
pub use recorder::{RecorderOptions, RecorderStats, RerunRecorder, Sink, VizError};

#[cfg(test)]
mod tests;
