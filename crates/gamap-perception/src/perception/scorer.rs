//! The `Scorer` interface every perception backend implements.

use crate::attributes::AttributeSet;
use crate::perception::ScoreImage;
use gamap_task::Observation;
use gamap_task::task::truth::FrameTruth;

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

/// Scores RGB frames against attribute channels from the frame alone (zero-shot: what a
/// robot has).
pub trait Scorer: Send {
    /// Short name used in configs, traces and recordings (`patch`, `gradient`, ...).
    fn name(&self) -> &str;

    /// Sets the attribute channels (text embeddings, if any, are computed once here).
    fn set_attributes(&mut self, attributes: &AttributeSet) -> Result<(), PerceptionError>;

    /// Scores one RGB8 picture (`width × height`, rows top to bottom, tightly packed): a
    /// zero-shot scorer sees the image alone, so a picture that is no observation (the
    /// panel's preview) scores the same way. A buffer that does not match its size is refused
    /// (gamap's implementations call `check_image` first).
    fn score_image(
        &mut self,
        rgb: &[u8],
        width: usize,
        height: usize,
    ) -> Result<ScoreOutput, PerceptionError>;

    /// Scores one observation: its RGB image.
    fn score(&mut self, observation: &Observation) -> Result<ScoreOutput, PerceptionError> {
        let (w, h) = (
            observation.intrinsics.width as usize,
            observation.intrinsics.height as usize,
        );
        self.score_image(&observation.rgb, w, h)
    }
}

/// Checks an RGB8 buffer against its size.
pub(crate) fn check_image(rgb: &[u8], w: usize, h: usize) -> Result<(), PerceptionError> {
    if w == 0 || h == 0 {
        return Err(PerceptionError::BadFrame(format!(
            "the frame is {w}×{h}; it needs at least one pixel in each direction"
        )));
    }
    if rgb.len() != w * h * 3 {
        return Err(PerceptionError::BadFrame(format!(
            "the RGB buffer has {} bytes but a {w}×{h} frame needs {}",
            rgb.len(),
            w * h * 3
        )));
    }
    Ok(())
}

/// A *privileged* scorer: reads the simulator's ground truth of the frame (the
/// perfect-perception ablation). Never part of a zero-shot run.
pub trait PrivilegedScorer: Send {
    /// Short name used in configs, traces and recordings (`oracle`).
    fn name(&self) -> &str;

    /// Sets the attribute channels.
    fn set_attributes(&mut self, attributes: &AttributeSet) -> Result<(), PerceptionError>;

    /// Scores one observation with its ground truth.
    fn score(
        &mut self,
        observation: &Observation,
        truth: &FrameTruth<'_>,
    ) -> Result<ScoreOutput, PerceptionError>;
}

/// A scorer as a config builds it: zero-shot, or privileged. The one place where ground truth
/// is routed: only the privileged kind ever receives it.
pub enum AnyScorer {
    /// Scores from the frame alone.
    ZeroShot(Box<dyn Scorer>),
    /// Reads the frame's ground truth.
    Privileged(Box<dyn PrivilegedScorer>),
}

impl AnyScorer {
    /// The scorer's name.
    pub fn name(&self) -> &str {
        match self {
            AnyScorer::ZeroShot(s) => s.name(),
            AnyScorer::Privileged(s) => s.name(),
        }
    }

    /// True for scorers that read ground truth.
    pub fn is_privileged(&self) -> bool {
        matches!(self, AnyScorer::Privileged(_))
    }

    /// Sets the attribute channels.
    pub fn set_attributes(&mut self, attributes: &AttributeSet) -> Result<(), PerceptionError> {
        match self {
            AnyScorer::ZeroShot(s) => s.set_attributes(attributes),
            AnyScorer::Privileged(s) => s.set_attributes(attributes),
        }
    }

    /// Scores one observation; `truth` reaches only a privileged scorer, which fails without it.
    pub fn score(
        &mut self,
        observation: &Observation,
        truth: Option<&FrameTruth<'_>>,
    ) -> Result<ScoreOutput, PerceptionError> {
        match self {
            AnyScorer::ZeroShot(s) => s.score(observation),
            AnyScorer::Privileged(s) => {
                let truth =
                    truth.ok_or_else(|| PerceptionError::NeedsGroundTruth(s.name().to_string()))?;
                s.score(observation, truth)
            }
        }
    }

    /// Scores a picture alone (see [`Scorer::score_image`]); a privileged scorer cannot, as
    /// a picture has no ground truth.
    pub fn score_image(
        &mut self,
        rgb: &[u8],
        width: usize,
        height: usize,
    ) -> Result<ScoreOutput, PerceptionError> {
        match self {
            AnyScorer::ZeroShot(s) => s.score_image(rgb, width, height),
            AnyScorer::Privileged(s) => {
                Err(PerceptionError::NeedsGroundTruth(s.name().to_string()))
            }
        }
    }
}
