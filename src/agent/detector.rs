//! Target detection: which pixels of this frame show the target, if any.

use crate::Observation;
use crate::attributes::{AttributeSet, Provenance};
use crate::config::{
    Config, DetectionQuery, DetectorConfig, LevelAggregation, Method, PerceptionBackend,
};
use crate::perception::clip::ClipModel;
use crate::perception::oracle::PrivilegedOracleScorer;
use crate::perception::patch::{CategoricalScorer, PatchScorer};
use crate::perception::{PerceptionError, Scorer, clip_model};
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

/// Zero-shot detection: score the frame against the configured query (the target's name, its
/// attribute channels, or both; a pixel's score is the mean over the query's channels) on a
/// patch pyramid, and take the pixels at or above the threshold when there are at least
/// `min_pixels` of them.
pub struct ZeroShotDetector {
    scorer: Box<dyn Scorer>,
    query: DetectionQuery,
    threshold: f32,
    min_pixels: usize,
    band: HeightBand,
}

/// The heights (world Z, from the agent's own depth and pose) where a detected object's pixels
/// may lie: above the floor margin and below the ceiling. A patch that scores high for "chair"
/// also covers the floor in front of the chair; without this, the agent would walk to the
/// nearest floor pixel of the patch and stop short of the object.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HeightBand {
    /// Lowest world Z, metres.
    pub min_z: f64,
    /// Highest world Z, metres.
    pub max_z: f64,
}

/// Objects' pixels reach at most this high above the floor (below the simulator's ceilings).
const DETECTION_MAX_HEIGHT_M: f64 = 2.0;

impl HeightBand {
    /// The band of a config: from the obstacle floor margin to [`DETECTION_MAX_HEIGHT_M`].
    pub fn from_config(config: &Config) -> Self {
        Self {
            min_z: config.mapping.floor_z + config.mapping.obstacle_min_height,
            max_z: config.mapping.floor_z + DETECTION_MAX_HEIGHT_M,
        }
    }

    /// Whether pixel `i` has valid depth and a world point inside the band.
    pub fn contains(&self, observation: &Observation, i: usize) -> bool {
        observation
            .world_point(i)
            .is_some_and(|p| (self.min_z..=self.max_z).contains(&p.z))
    }
}

impl ZeroShotDetector {
    /// The detector `config` asks for, for `target` with the agent's `attributes`.
    pub fn from_config(
        config: &Config,
        target: Category,
        attributes: &AttributeSet,
    ) -> Result<Self, PerceptionError> {
        let perception = &config.perception;
        let mut detector = config.detector.clone();
        // CoW detects by the target's name: that is what the categorical baseline is.
        if config.policy.method == Method::Categorical {
            detector.query = DetectionQuery::Name;
        }
        let detector = &detector;
        let query = detector.query;
        let use_name = query != DetectionQuery::Attributes;
        let has_attributes = !attributes.channels().is_empty();
        let use_attributes = query != DetectionQuery::Name && has_attributes;
        if query == DetectionQuery::Attributes && !has_attributes {
            return Err(PerceptionError::Backend(
                "the zero-shot detector's query is \"attributes\" but the attribute set is empty: set [detector] query = \"name-and-attributes\" or N_a + N_g > 0".into(),
            ));
        }
        let levels = detector.levels.max(1);
        let (scorer, threshold): (Box<dyn Scorer>, f32) = match perception.backend {
            PerceptionBackend::Oracle => {
                let phrases = detection_attributes(target, attributes, use_name, use_attributes);
                let mut s = PrivilegedOracleScorer::new(levels, false);
                s.set_attributes(&phrases)?;
                (Box::new(s), detector.threshold.unwrap_or(0.5))
            }
            PerceptionBackend::Clip => {
                let model = clip_model(perception)?;
                let threshold = match detector.threshold {
                    Some(t) => t,
                    None => calibrated_threshold(&model, detector)?,
                };
                let mut texts = Vec::new();
                if use_name {
                    let mut name =
                        CategoricalScorer::new(model.clone(), 1, LevelAggregation::Average);
                    name.set_attributes(&category_attribute(target))?;
                    texts.extend(name.text_embeddings().iter().cloned());
                }
                if use_attributes {
                    let mut attrs = PatchScorer::new(model.clone(), 1, LevelAggregation::Average);
                    attrs.set_attributes(attributes)?;
                    texts.extend(attrs.text_embeddings().iter().cloned());
                }
                let mut s = PatchScorer::new(model, levels, LevelAggregation::Average);
                s.set_text_embeddings(texts)?;
                (Box::new(s), threshold)
            }
        };
        Ok(Self {
            scorer,
            query,
            threshold,
            min_pixels: detector.min_pixels,
            band: HeightBand::from_config(config),
        })
    }

    /// The heights a detected pixel must lie at.
    pub fn band(&self) -> HeightBand {
        self.band
    }

    /// The per-pixel threshold in use.
    pub fn threshold(&self) -> f32 {
        self.threshold
    }

    /// The frame's per-pixel detection score: the mean over the query's channels.
    pub fn score_frame(
        &mut self,
        observation: &Observation,
        truth: Option<&FrameTruth<'_>>,
    ) -> Result<Vec<f32>, PerceptionError> {
        let out = self.scorer.score(observation, truth)?;
        let image = &out.image;
        let n = image.width * image.height;
        let mut mean = vec![0f32; n];
        for c in 0..image.channels {
            for (m, s) in mean.iter_mut().zip(image.channel(c)) {
                *m += s;
            }
        }
        let k = image.channels.max(1) as f32;
        mean.iter_mut().for_each(|m| *m /= k);
        Ok(mean)
    }
}

/// The threshold a CLIP model's manifest records for these detector settings.
fn calibrated_threshold(
    model: &ClipModel,
    detector: &DetectorConfig,
) -> Result<f32, PerceptionError> {
    let manifest = model.manifest();
    let dir = model.dir().display();
    let wanted = (detector.query, detector.levels.max(1), detector.min_pixels);
    if let Some(d) = manifest
        .detection
        .iter()
        .find(|d| (d.query, d.levels, d.min_pixels) == wanted)
    {
        return Ok(d.threshold);
    }
    if manifest.detection.is_empty() {
        return Err(PerceptionError::Backend(format!(
            "model {dir} has no calibrated zero-shot detection threshold: run `gamap eval calibrate-detector --model {dir}` and add the [[detection]] sections it prints to {dir}/model.toml, or set [detector] threshold"
        )));
    }
    let known: Vec<String> = manifest
        .detection
        .iter()
        .map(|d| {
            format!(
                "\"{}\" with {} levels and {} pixels",
                d.query.name(),
                d.levels,
                d.min_pixels
            )
        })
        .collect();
    Err(PerceptionError::Backend(format!(
        "model {dir} has detection thresholds only for {}, not for query \"{}\" with {} levels and {} pixels: use one of those [detector] settings, set [detector] threshold, or recalibrate with `gamap eval calibrate-detector`",
        known.join("; "),
        detector.query.name(),
        detector.levels,
        detector.min_pixels
    )))
}

/// The oracle's phrases for a detection query (the name channel first).
fn detection_attributes(
    target: Category,
    attributes: &AttributeSet,
    use_name: bool,
    use_attributes: bool,
) -> AttributeSet {
    let mut set = AttributeSet {
        target: target.name().into(),
        affordances: Vec::new(),
        geometric: Vec::new(),
        provenance: Provenance::CuratedDefault,
    };
    if use_name {
        set.geometric.push(target.name().replace('_', " "));
    }
    if use_attributes {
        set.affordances
            .extend(attributes.affordances.iter().cloned());
        set.geometric.extend(attributes.geometric.iter().cloned());
    }
    set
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
        format!("zero-shot({}, {})", self.scorer.name(), self.query.name())
    }

    fn is_privileged(&self) -> bool {
        self.scorer.is_privileged()
    }

    fn detect(
        &mut self,
        observation: &Observation,
        truth: Option<&FrameTruth<'_>>,
    ) -> Result<Option<Detection>, PerceptionError> {
        let scores = self.score_frame(observation, truth)?;
        let mut pixels = Vec::new();
        let mut sum = 0.0;
        for (i, s) in scores.iter().enumerate() {
            if *s >= self.threshold && self.band.contains(observation, i) {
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
