//! The `Scorer` interface every perception backend implements.

use crate::Observation;
use crate::attributes::AttributeSet;
use crate::perception::ScoreImage;
use crate::sim::env::FrameTruth;

/// Why a frame could not be scored.
#[derive(Debug, thiserror::Error)]
pub enum PerceptionError {
    /// `score` before `set_attributes`.
    #[error(
        "the scorer has no attributes yet: call set_attributes with the target's attribute set first"
    )]
    NoAttributes,
    /// A privileged scorer was run without ground truth.
    #[error(
        "scorer '{0}' is privileged and needs the simulator's ground truth, which only the built-in simulator provides"
    )]
    NeedsGroundTruth(String),
    /// The frame cannot be scored (zero size, wrong buffer length).
    #[error("cannot score this frame: {0}")]
    BadFrame(String),
    /// Anything the backend reports (model files, runtime).
    #[error("{0}")]
    Backend(String),
    /// The CLIP model or ONNX Runtime failed.
    #[error(transparent)]
    Model(#[from] crate::perception::clip::ModelError),
}

/// What a scorer produces for one frame.
#[derive(Clone, Debug)]
pub struct ScoreOutput {
    /// Per-pixel scores, one channel per attribute (affordances first).
    pub image: ScoreImage,
    /// Per-level patch scores when the scorer works on a patch pyramid:
    /// `levels[k][patch][channel]`, patches row-major within a level.
    pub pyramid: Option<Vec<Vec<Vec<f32>>>>,
}

/// Scores with the name of the scorer that made them (the side-by-side comparison in traces).
#[derive(Clone, Debug)]
pub struct NamedScores {
    /// The scorer's [`Scorer::name`].
    pub scorer: String,
    /// What it produced.
    pub output: ScoreOutput,
}

/// Scores RGB frames against attribute channels.
pub trait Scorer: Send {
    /// Short name used in configs, traces and recordings (`patch`, `gradient`, `oracle`, ...).
    fn name(&self) -> &str;

    /// True for scorers that read ground truth; the runner passes `truth` only to these.
    fn is_privileged(&self) -> bool {
        false
    }

    /// Sets the attribute channels (text embeddings, if any, are computed once here).
    fn set_attributes(&mut self, attributes: &AttributeSet) -> Result<(), PerceptionError>;

    /// Scores one observation.
    fn score(
        &mut self,
        observation: &Observation,
        truth: Option<&FrameTruth<'_>>,
    ) -> Result<ScoreOutput, PerceptionError>;
}
