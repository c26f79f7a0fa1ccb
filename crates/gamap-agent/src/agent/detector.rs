//! Target detection: which pixels of this frame show the target, if any.

use crate::config::{Config, DetectorConfig};
use gamap_perception::attributes::{AttributeSet, Provenance};
use gamap_perception::perception::clip::ClipModel;
use gamap_perception::perception::gradient::upsample_to_frame;
use gamap_perception::perception::oracle::PrivilegedOracleScorer;
use gamap_perception::perception::patch::{CategoricalScorer, PatchScorer};
use gamap_perception::perception::preprocess::RgbRegion;
use gamap_perception::perception::{
    AnyScorer, PerceptionError, PrivilegedScorer, Scorer, clip_model,
};
use gamap_perception::perception::{
    DetectionLocalisation, DetectionQuery, LevelAggregation, PerceptionBackend,
};
use gamap_task::Observation;
use gamap_task::geometry::patch_bounds;
use gamap_task::task::Category;
use gamap_task::task::truth::FrameTruth;

/// The target as seen in one frame.
#[derive(Clone, Debug, PartialEq)]
pub struct Detection {
    /// Pixel indices (`v * width + u`) on the target that have valid depth.
    pub pixels: Vec<u32>,
    /// Detector confidence in [0, 1] (mean score of the pixels for score-based detectors).
    pub confidence: f32,
    /// The pixels of `pixels` that also pass the confirmation threshold (`[detector]
    /// threshold`, above a lower `candidate_threshold`), when at least `min_pixels` do; else
    /// empty. Detectors without the distinction report all pixels here.
    pub strong_pixels: Vec<u32>,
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

    /// Per-pixel scores of the last frame passed to [`Detector::detect`], for score-based
    /// detectors (`-∞` or below the band where a pixel cannot be the target): the agent keeps
    /// the best of them per map cell for its last-resort guess. `None` for the others.
    fn last_scores(&self) -> Option<&[f32]> {
        None
    }

    /// Where the target may lie, once the agent knows its floor (a scene file's storey is
    /// not at height 0); detectors that ignore heights ignore it.
    fn set_height_band(&mut self, _band: HeightBand) {}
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
            .categories
            .iter()
            .map(|c| *c == Some(self.target))
            .collect();
        let pixels: Vec<u32> = truth
            .instance_mask
            .iter()
            .enumerate()
            .filter(|(i, id)| {
                **id != 0
                    && is_target.get(usize::from(**id)).copied().unwrap_or(false)
                    && valid_depth(observation, *i)
            })
            .map(|(i, _)| i as u32)
            .collect();
        Ok((pixels.len() >= self.min_pixels).then(|| Detection {
            strong_pixels: pixels.clone(),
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
    scorer: AnyScorer,
    query: DetectionQuery,
    threshold: f32,
    candidate_threshold: f32,
    min_pixels: usize,
    band: HeightBand,
    /// The scorer's first `query_channels` channels are the query; the rest are negatives.
    query_channels: usize,
    negatives: Vec<String>,
    /// `[detector] localisation = "grad-cam"` with a CLIP model: the model and the query's
    /// embeddings.
    grad_cam: Option<GradCamLocaliser>,
    last_scores: Vec<f32>,
}

/// A negative whose embedding is at least this close to the target name's is a synonym of the
/// target, not a negative.
const NEGATIVE_SAME_AS_TARGET: f32 = 0.9;
/// A negative whose embedding is at least this close to the empty caption's says nothing the
/// model can read (sim-clip ignores words outside its vocabulary, e.g. the held-out "sofa").
const NEGATIVE_UNREADABLE: f32 = 0.99;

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
        Self::above(config.mapping.floor_z, config)
    }

    /// The band of a config above a floor at height `floor_z`.
    pub fn above(floor_z: f64, config: &Config) -> Self {
        Self {
            min_z: floor_z + config.mapping.obstacle_min_height,
            max_z: floor_z + DETECTION_MAX_HEIGHT_M,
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
        // A method may fix the query: CoW detects by the target's name, that is what the
        // categorical baseline is.
        if let Some(query) = config.policy.method.needs().detector_query {
            detector.query = query;
        }
        let detector = &detector;
        let mut query = detector.query;
        let mut use_name = query != DetectionQuery::Attributes;
        let has_attributes = !attributes.channels().is_empty();
        let use_attributes = query != DetectionQuery::Name && has_attributes;
        if query == DetectionQuery::Attributes && !has_attributes {
            return Err(PerceptionError::Backend(
                "the zero-shot detector's query is \"attributes\" but the attribute set is empty: set [detector] query = \"name-and-attributes\" or N_a + N_g > 0".into(),
            ));
        }
        let levels = detector.levels.max(1);
        let mut negatives = Vec::new();
        let mut grad_cam = None;
        let (scorer, threshold, query_channels): (AnyScorer, f32, usize) = match perception.backend
        {
            PerceptionBackend::Oracle => {
                let phrases = detection_attributes(target, attributes, use_name, use_attributes);
                let max = detector.level_aggregation == LevelAggregation::Max;
                let mut s = PrivilegedOracleScorer::new(levels, max);
                s.set_attributes(&phrases)?;
                let channels = phrases.channels().len();
                (
                    AnyScorer::Privileged(Box::new(s)),
                    detector.threshold.unwrap_or(0.5),
                    channels,
                )
            }
            PerceptionBackend::Clip => {
                let model = clip_model(perception)?;
                let localise = detector.localisation == DetectionLocalisation::GradCam;
                if localise && !model.has_gradient() {
                    return Err(PerceptionError::Backend(format!(
                        "[detector] localisation = \"grad-cam\" needs a model with a gradient graph, and {} has none: set [detector] localisation = \"patch\" or use a model whose model.toml has a [gradient] section",
                        model.dir().display()
                    )));
                }
                let mut name = CategoricalScorer::new(model.clone(), 1, LevelAggregation::Average);
                name.set_attributes(&category_attribute(target))?;
                let name = name.text_embeddings().to_vec();
                let empty = model.text_embeddings(&[""])?;
                let unreadable = name
                    .iter()
                    .all(|n| empty.iter().any(|z| dot(z, n) >= NEGATIVE_UNREADABLE));
                // A name the model cannot read (sim-clip and the held-out "sofa") is a constant
                // channel that only drags the mean down: the default query then falls back to
                // the attributes, with their own calibrated threshold.
                if query == DetectionQuery::NameAndAttributes && unreadable && use_attributes {
                    query = DetectionQuery::Attributes;
                    use_name = false;
                }
                let mut effective = detector.clone();
                effective.query = query;
                let threshold = match detector.threshold {
                    Some(t) => t,
                    None => calibrated_threshold(&model, &effective)?,
                };
                let mut texts = Vec::new();
                if use_name {
                    texts.extend(name.iter().cloned());
                }
                if use_attributes {
                    let mut attrs = PatchScorer::new(model.clone(), 1, LevelAggregation::Average);
                    attrs.set_attributes(attributes)?;
                    texts.extend(attrs.text_embeddings().iter().cloned());
                }
                let query_channels = texts.len();
                if localise {
                    grad_cam = Some(GradCamLocaliser {
                        model: model.clone(),
                        query: texts.clone(),
                    });
                }
                for (phrase, embedding) in
                    usable_negatives(&model, target, &name, &detector.negatives)?
                {
                    negatives.push(phrase);
                    texts.push(embedding);
                }
                let mut s = PatchScorer::new(model, levels, detector.level_aggregation);
                s.set_text_embeddings(texts)?;
                s.set_pixel_channels(query_channels);
                (AnyScorer::ZeroShot(Box::new(s)), threshold, query_channels)
            }
        };
        Ok(Self {
            scorer,
            query,
            threshold,
            candidate_threshold: detector
                .candidate_threshold
                .unwrap_or(threshold)
                .min(threshold),
            min_pixels: detector.min_pixels,
            band: HeightBand::from_config(config),
            query_channels,
            negatives,
            grad_cam,
            last_scores: Vec::new(),
        })
    }

    /// How many of the scorer's channels are the query (name and/or attributes); the rest are
    /// the negatives.
    pub fn query_channels(&self) -> usize {
        self.query_channels
    }

    /// The negative phrases in use for this target (after dropping its own names and the
    /// phrases the model cannot read).
    pub fn negatives(&self) -> &[String] {
        &self.negatives
    }

    /// The heights a detected pixel must lie at.
    pub fn band(&self) -> HeightBand {
        self.band
    }

    /// The per-pixel threshold in use (the confirmation threshold).
    pub fn threshold(&self) -> f32 {
        self.threshold
    }

    /// The per-pixel threshold at which a detection becomes a candidate (at most
    /// [`Self::threshold`]).
    pub fn candidate_threshold(&self) -> f32 {
        self.candidate_threshold
    }

    /// The frame's per-pixel detection score: the mean over the query's channels, and
    /// `-∞` where the pixel's finest patch scores some negative above the query.
    pub fn score_frame(
        &mut self,
        observation: &Observation,
        truth: Option<&FrameTruth<'_>>,
    ) -> Result<Vec<f32>, PerceptionError> {
        let out = self.scorer.score(observation, truth)?;
        let image = &out.image;
        let n = image.width * image.height;
        let query = self.query_channels.min(image.channels);
        let mut mean = vec![0f32; n];
        for c in 0..query {
            for (m, s) in mean.iter_mut().zip(image.channel(c)) {
                *m += s;
            }
        }
        let k = query.max(1) as f32;
        mean.iter_mut().for_each(|m| *m /= k);
        // The negatives live only in the pyramid (the per-pixel image holds the query).
        if let Some(finest) = out.pyramid.as_ref().and_then(|p| p.last())
            && finest.first().is_some_and(|patch| patch.len() > query)
        {
            let side = (finest.len() as f64).sqrt().round() as usize;
            for (i, patch) in finest.iter().enumerate() {
                let q = patch[..query].iter().sum::<f32>() / k;
                let beaten = patch[query..].iter().any(|&neg| neg >= q);
                if !beaten {
                    continue;
                }
                let (r0, r1, c0, c1) =
                    patch_bounds(image.width, image.height, side, i / side, i % side);
                for r in r0..r1 {
                    mean[r * image.width + c0..r * image.width + c1].fill(f32::NEG_INFINITY);
                }
            }
        }
        if let Some(grad_cam) = &self.grad_cam
            && let Some(finest) = out.pyramid.as_ref().and_then(|p| p.last())
        {
            let side = (finest.len() as f64).sqrt().round() as usize;
            let frame = RgbRegion::full(&observation.rgb, image.width, image.height)
                .map_err(|e| PerceptionError::BadFrame(e.to_string()))?;
            grad_cam.localise(&frame, side, self.candidate_threshold, &mut mean)?;
        }
        Ok(mean)
    }
}

/// Grad-CAM localisation: a pixel of a detected patch whose relevance is at least this share of
/// the patch's peak keeps its score (it is where the model looked); the others keep only their
/// relevance's share of it. Multiplying every pixel (the gradient scorer's rule) would leave
/// only the peak of a patch scoring just above the threshold.
const GRAD_CAM_KEEP: f32 = 0.5;

/// `[detector] localisation = "grad-cam"`: the model whose gradient graph points inside a
/// patch, and the query's embeddings (name and/or attributes, not the negatives).
struct GradCamLocaliser {
    model: std::sync::Arc<ClipModel>,
    query: Vec<Vec<f32>>,
}

impl GradCamLocaliser {
    /// Every finest patch (of `side × side`) with a pixel at or above `floor` is run through
    /// the gradient graph with the query; `R` is the relevance averaged over the query's
    /// channels (each over its own max, so no phrase dominates), over its max, placed on the
    /// patch through the encoder's centre crop. A positive pixel score with `R` below
    /// [`GRAD_CAM_KEEP`] becomes `score · R`; the others stay. A patch whose relevance is zero
    /// everywhere (the model found nothing to point at) drops to 0.
    fn localise(
        &self,
        frame: &RgbRegion<'_>,
        side: usize,
        floor: f32,
        scores: &mut [f32],
    ) -> Result<(), PerceptionError> {
        let (model, query) = (&self.model, &self.query);
        let (width, height) = (frame.width(), frame.height());
        let patches: Vec<(usize, usize, usize, usize)> = (0..side * side)
            .map(|i| patch_bounds(width, height, side, i / side, i % side))
            .filter(|&(r0, r1, c0, c1)| {
                (r0..r1).any(|r| {
                    scores[r * width + c0..r * width + c1]
                        .iter()
                        .any(|s| s.is_finite() && *s >= floor)
                })
            })
            .collect();
        if patches.is_empty() || query.is_empty() {
            return Ok(());
        }
        let pre = model.preprocessor();
        let per = 3 * pre.size() * pre.size();
        let mut batch = vec![0f32; patches.len() * per];
        for (out, &(r0, r1, c0, c1)) in batch.chunks_exact_mut(per).zip(&patches) {
            let region = frame
                .crop(c0, r0, c1 - c0, r1 - r0)
                .map_err(|e| PerceptionError::BadFrame(e.to_string()))?;
            pre.preprocess_into(&region, out)
                .map_err(|e| PerceptionError::BadFrame(e.to_string()))?;
        }
        let texts: Vec<&[f32]> = query.iter().map(Vec::as_slice).collect();
        let cam = model.gradcam(&batch, patches.len(), &texts)?;
        let query = texts.len();
        let g = cam.grid;
        let mut weight = Vec::new();
        for (j, &(r0, r1, c0, c1)) in patches.iter().enumerate() {
            let maps = &cam.relevance[j * query * g * g..(j + 1) * query * g * g];
            let relevance = combined_relevance(maps, g);
            let (pw, ph) = (c1 - c0, r1 - r0);
            weight.resize(pw * ph, 0.0);
            upsample_to_frame(&relevance, g, &pre.geometry(pw, ph), pw, ph, &mut weight);
            for r in r0..r1 {
                let row = &mut scores[r * width + c0..r * width + c1];
                for (s, w) in row
                    .iter_mut()
                    .zip(&weight[(r - r0) * pw..(r - r0 + 1) * pw])
                {
                    if s.is_finite() && *s > 0.0 && *w < GRAD_CAM_KEEP {
                        *s *= w;
                    }
                }
            }
        }
        Ok(())
    }
}

/// One relevance map in [0, 1] from a patch's per-channel Grad-CAM maps (`channels × g × g`,
/// non-negative): each map over its own max (maps that are zero everywhere are left out),
/// averaged, then over the average's max. All zeros when every map is.
fn combined_relevance(maps: &[f32], g: usize) -> Vec<f32> {
    let mut sum = vec![0f32; g * g];
    for map in maps.chunks_exact(g * g) {
        let max = map.iter().copied().fold(0f32, f32::max);
        if max > 0.0 {
            for (s, r) in sum.iter_mut().zip(map) {
                *s += r.max(0.0) / max;
            }
        }
    }
    let max = sum.iter().copied().fold(0f32, f32::max);
    if max > 0.0 {
        sum.iter_mut().for_each(|s| *s /= max);
    }
    sum
}

/// The threshold a CLIP model's manifest records for these detector settings.
fn calibrated_threshold(
    model: &ClipModel,
    detector: &DetectorConfig,
) -> Result<f32, PerceptionError> {
    let manifest = model.manifest();
    let dir = model.dir().display();
    let wanted = (
        detector.query,
        detector.levels.max(1),
        detector.level_aggregation,
        detector.localisation,
        detector.min_pixels,
    );
    if let Some(d) = manifest.detection.iter().find(|d| {
        (
            d.query,
            d.levels,
            d.level_aggregation,
            d.localisation,
            d.min_pixels,
        ) == wanted
            && d.negatives == detector.negatives
    }) {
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
                "\"{}\" with {} levels ({}, {} localisation), {} pixels and {} negatives",
                d.query.name(),
                d.levels,
                d.level_aggregation.name(),
                d.localisation.name(),
                d.min_pixels,
                d.negatives.len()
            )
        })
        .collect();
    Err(PerceptionError::Backend(format!(
        "model {dir} has detection thresholds only for {}, not for query \"{}\" with {} levels ({}, {} localisation), {} pixels and these {} negatives: use one of those [detector] settings (the negatives exactly as calibrated), set [detector] threshold, or recalibrate with `gamap eval calibrate-detector`",
        known.join("; "),
        detector.query.name(),
        detector.levels,
        detector.level_aggregation.name(),
        detector.localisation.name(),
        detector.min_pixels,
        detector.negatives.len()
    )))
}

fn dot(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// The negatives that say something other than the target: each phrase's embedding (as the
/// attribute channels embed phrases), without those sharing a word with the target's name,
/// those within [`NEGATIVE_SAME_AS_TARGET`] cosine of its name (`name`: the name ensemble's
/// embedding) and those the model cannot read.
fn usable_negatives(
    model: &std::sync::Arc<ClipModel>,
    target: Category,
    name: &[Vec<f32>],
    phrases: &[String],
) -> Result<Vec<(String, Vec<f32>)>, PerceptionError> {
    if phrases.is_empty() {
        return Ok(Vec::new());
    }
    let words = |s: &str| -> Vec<String> {
        s.split(|c: char| !c.is_alphanumeric())
            .filter(|w| !w.is_empty())
            .map(str::to_lowercase)
            .collect()
    };
    let target_words = words(target.name());
    let empty = model.text_embeddings(&[""])?;
    let mut embedder = PatchScorer::new(model.clone(), 1, LevelAggregation::Average);
    embedder.set_attributes(&AttributeSet {
        target: target.name().into(),
        affordances: Vec::new(),
        geometric: phrases.to_vec(),
        provenance: Provenance::CuratedDefault,
    })?;
    Ok(phrases
        .iter()
        .zip(embedder.text_embeddings())
        .filter(|(p, e)| {
            words(p).iter().all(|w| !target_words.contains(w))
                && name.iter().all(|n| dot(n, e) < NEGATIVE_SAME_AS_TARGET)
                && empty.iter().all(|z| dot(z, e) < NEGATIVE_UNREADABLE)
        })
        .map(|(p, e)| (p.clone(), e.clone()))
        .collect())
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
    fn last_scores(&self) -> Option<&[f32]> {
        Some(&self.last_scores)
    }

    fn set_height_band(&mut self, band: HeightBand) {
        self.band = band;
    }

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
        let mut strong_pixels = Vec::new();
        let mut sum = 0.0;
        for (i, s) in scores.iter().enumerate() {
            if *s >= self.candidate_threshold && self.band.contains(observation, i) {
                pixels.push(i as u32);
                sum += s;
                if *s >= self.threshold {
                    strong_pixels.push(i as u32);
                }
            }
        }
        self.last_scores = scores;
        if pixels.len() < self.min_pixels {
            return Ok(None);
        }
        if strong_pixels.len() < self.min_pixels {
            strong_pixels.clear();
        }
        let confidence = (sum / pixels.len() as f32).clamp(0.0, 1.0);
        Ok(Some(Detection {
            pixels,
            confidence,
            strong_pixels,
        }))
    }
}

#[cfg(test)]
mod tests {
    use super::combined_relevance;

    #[test]
    fn relevance_maps_are_each_scaled_to_their_max_then_averaged() {
        // Two 2×2 maps: the first peaks at cell 0 (max 4), the second at cell 3 (max 1), so
        // unscaled the first would drown the second. Scaled: [1, .5, 0, 0] and [0, 0, .5, 1];
        // mean [.5, .25, .25, .5]; over its max: [1, .5, .5, 1].
        let maps = [4.0, 2.0, 0.0, 0.0, 0.0, 0.0, 0.5, 1.0];
        assert_eq!(combined_relevance(&maps, 2), vec![1.0, 0.5, 0.5, 1.0]);
        // A map that is zero everywhere says nothing and is left out of the mean.
        let maps = [0.0, 0.0, 0.0, 0.0, 0.0, 2.0, 1.0, 0.0];
        assert_eq!(combined_relevance(&maps, 2), vec![0.0, 1.0, 0.5, 0.0]);
        // All zero: all zero (the patch then drops out of the detection).
        assert_eq!(combined_relevance(&[0.0; 8], 2), vec![0.0; 4]);
    }
}
