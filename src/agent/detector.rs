//! Target detection: which pixels of this frame show the target, if any.

use crate::Observation;
use crate::attributes::{AttributeSet, Provenance};
use crate::perception::{PerceptionError, Scorer};
use crate::sim::env::FrameTruth;
use crate::sim::scene::{Category, InstanceId};

/// The target as seen in one frame.
#[derive(Clone, Debug, PartialEq)]
pub struct Detection {
    /// Pixel indices (`v * width + u`) on the target that have valid depth.
    pub pixels: Vec<u32>,
    /// Detector confidence in [0, 1] (mean score of the pixels for score-based detectors).
    pub confidence: f32,
}

/// Decides whether, and where, the target is in view.
pub trait Detector: Send {
    /// Short name for traces and result files.
    fn name(&self) -> String;

    /// True for detectors that read ground truth; the runner passes `truth` only to these.
    fn is_privileged(&self) -> bool {
        false
    }

    /// The target's pixels in this frame, or `None` when it is not detected.
    fn detect(
        &mut self,
        observation: &Observation,
        truth: Option<&FrameTruth<'_>>,
    ) -> Result<Option<Detection>, PerceptionError>;
}

fn valid_depth(observation: &Observation, i: usize) -> bool {
    observation
        .depth
        .get(i)
        .is_some_and(|d| d.is_finite() && *d > 0.0)
}

/// *Privileged* perfect detection: the ground-truth pixels of any instance of the target
/// category, when at least `min_pixels` of them have valid depth.
#[derive(Clone, Debug)]
pub struct PrivilegedOracleDetector {
    target: Category,
    min_pixels: usize,
}

impl PrivilegedOracleDetector {
    /// A detector for `target`.
    pub fn new(target: Category, min_pixels: usize) -> Self {
        Self { target, min_pixels }
    }
}

impl Detector for PrivilegedOracleDetector {
    fn name(&self) -> String {
        "oracle".into()
    }

    fn is_privileged(&self) -> bool {
        true
    }

    fn detect(
        &mut self,
        observation: &Observation,
        truth: Option<&FrameTruth<'_>>,
    ) -> Result<Option<Detection>, PerceptionError> {
        let truth =
            truth.ok_or_else(|| PerceptionError::NeedsGroundTruth("oracle detector".into()))?;
        let is_target: Vec<bool> = truth
            .scene
            .instances
            .iter()
            .map(|i| i.category == self.target)
            .collect();
        let pixels: Vec<u32> = truth
            .instance_mask
            .iter()
            .enumerate()
            .filter(|(i, id)| {
                **id != 0 && is_target[InstanceId(**id).index()] && valid_depth(observation, *i)
            })
            .map(|(i, _)| i as u32)
            .collect();
        Ok((pixels.len() >= self.min_pixels).then_some(Detection {
            pixels,
            confidence: 1.0,
        }))
    }
}

/// Zero-shot detection: score the frame against the target's *name* with the configured
/// scorer, and take the pixels at or above `threshold` when there are at least `min_pixels`.
pub struct ZeroShotDetector {
    scorer: Box<dyn Scorer>,
    threshold: f32,
    min_pixels: usize,
}

impl ZeroShotDetector {
    /// A detector for `target` using `scorer` (which is given the one-channel name set).
    pub fn new(
        mut scorer: Box<dyn Scorer>,
        target: Category,
        threshold: f32,
        min_pixels: usize,
    ) -> Result<Self, PerceptionError> {
        scorer.set_attributes(&category_attribute(target))?;
        Ok(Self {
            scorer,
            threshold,
            min_pixels,
        })
    }
}

/// The single-channel attribute set of a category's name (categorical scoring).
pub fn category_attribute(target: Category) -> AttributeSet {
    AttributeSet {
        target: target.name().into(),
        affordances: Vec::new(),
        geometric: vec![target.name().replace('_', " ")],
        provenance: Provenance::CuratedDefault,
    }
}

impl Detector for ZeroShotDetector {
    fn name(&self) -> String {
        format!("zero-shot({})", self.scorer.name())
    }

    fn is_privileged(&self) -> bool {
        self.scorer.is_privileged()
    }

    fn detect(
        &mut self,
        observation: &Observation,
        truth: Option<&FrameTruth<'_>>,
    ) -> Result<Option<Detection>, PerceptionError> {
        let out = self.scorer.score(observation, truth)?;
        let channel = out.image.channel(0);
        let mut pixels = Vec::new();
        let mut sum = 0.0;
        for (i, s) in channel.iter().enumerate() {
            if *s >= self.threshold && valid_depth(observation, i) {
                pixels.push(i as u32);
                sum += s;
            }
        }
        if pixels.len() < self.min_pixels {
            return Ok(None);
        }
        let confidence = (sum / pixels.len() as f32).clamp(0.0, 1.0);
        Ok(Some(Detection { pixels, confidence }))
    }
}
