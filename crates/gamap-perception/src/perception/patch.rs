//! CLIP patch-pyramid scorers: the paper's multi-scale attribute scoring ([`PatchScorer`]) and
//! the single-phrase prompt-ensemble scorer of the categorical baselines ([`CategoricalScorer`]).

use std::sync::Arc;
use std::time::Instant;

use rayon::prelude::*;

use crate::attributes::AttributeSet;
use crate::perception::LevelAggregation;
use crate::perception::clip::ClipModel;
use crate::perception::preprocess::RgbRegion;
use crate::perception::pyramid::Pyramid;
use crate::perception::scorer::{PerceptionError, ScoreOutput, Scorer, check_image};

/// CLIP prompt templates for a category name (a handful of the ImageNet set CLIP and CoW use);
/// their normalised embeddings are averaged.
pub const PROMPT_TEMPLATES: [&str; 7] = [
    "a photo of a {}.",
    "a photo of the {}.",
    "a picture of a {}.",
    "an image of a {}.",
    "a cropped photo of a {}.",
    "a close-up photo of a {}.",
    "a photo of a {} in a room.",
];

/// Wall time of one frame's stages, seconds.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PatchTimings {
    /// Cropping, resizing and normalising every patch.
    pub preprocess_s: f64,
    /// The batched image encoder run.
    pub inference_s: f64,
    /// Cosines and the per-pixel combination over levels.
    pub aggregate_s: f64,
    /// Patches in the batch.
    pub patches: usize,
}

/// Which text each channel is embedded from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Prompting {
    /// The attribute phrase itself (GAMap).
    Phrase,
    /// The mean normalised embedding of [`PROMPT_TEMPLATES`] filled with the phrase.
    Templates,
}

/// GAMap's multi-scale attribute scoring with CLIP: every patch of every pyramid level goes
/// through the image encoder in one batch; a patch's score for an attribute is the cosine of
/// the two embeddings; a pixel's score is the average (or max) over levels of the scores of the
/// patches containing it.
pub struct PatchScorer {
    model: Arc<ClipModel>,
    name: &'static str,
    prompting: Prompting,
    levels: usize,
    aggregation: LevelAggregation,
    /// One L2-normalised embedding per channel.
    texts: Vec<Vec<f32>>,
    /// How many leading channels become per-pixel images (`None`: all of them).
    pixel_channels: Option<usize>,
}

impl PatchScorer {
    /// A patch scorer (`name() = "patch"`) over `levels` pyramid levels (at least 1).
    pub fn new(model: Arc<ClipModel>, levels: usize, aggregation: LevelAggregation) -> Self {
        Self {
            model,
            name: "patch",
            prompting: Prompting::Phrase,
            levels: levels.max(1),
            aggregation,
            texts: Vec::new(),
            pixel_channels: None,
        }
    }

    /// Combines only the first `n` channels into the per-pixel image (all of them stay in the
    /// pyramid). The zero-shot detector compares its 22 negatives patch by patch and never per
    /// pixel: each channel it skips saves a 640×480 image per frame, and with the name and five
    /// attributes (28 channels) they pushed the image past glibc's 32 MiB mmap threshold (a
    /// fresh mapping, zeroed, every frame).
    pub fn set_pixel_channels(&mut self, n: usize) {
        self.pixel_channels = Some(n);
    }

    /// The model it runs.
    pub fn model(&self) -> &Arc<ClipModel> {
        &self.model
    }

    /// The channels' text embeddings (L2-normalised), after `set_attributes`.
    pub fn text_embeddings(&self) -> &[Vec<f32>] {
        &self.texts
    }

    /// Sets the channels from ready embeddings (L2-normalised, `embedding_dim` each), e.g. a
    /// categorical ensemble beside attribute phrases, so one image pass scores them all.
    pub fn set_text_embeddings(&mut self, texts: Vec<Vec<f32>>) -> Result<(), PerceptionError> {
        let d = self.model.embedding_dim();
        if texts.is_empty() {
            return Err(PerceptionError::NoAttributes);
        }
        if let Some(bad) = texts.iter().find(|t| t.len() != d) {
            return Err(PerceptionError::Backend(format!(
                "a text embedding has {} values but the model's embeddings have {d}",
                bad.len()
            )));
        }
        self.texts = texts;
        Ok(())
    }

    fn embed_channels(&self, phrases: &[&str]) -> Result<Vec<Vec<f32>>, PerceptionError> {
        match self.prompting {
            Prompting::Phrase => Ok(self
                .model
                .text_embeddings(phrases)?
                .into_iter()
                .map(|e| e.to_vec())
                .collect()),
            Prompting::Templates => phrases
                .iter()
                .map(|p| {
                    let prompts: Vec<String> = PROMPT_TEMPLATES
                        .iter()
                        .map(|t| t.replace("{}", p))
                        .collect();
                    let refs: Vec<&str> = prompts.iter().map(String::as_str).collect();
                    let embs = self.model.text_embeddings(&refs)?;
                    let mut mean = vec![0f32; self.model.embedding_dim()];
                    for e in &embs {
                        for (m, x) in mean.iter_mut().zip(e.iter()) {
                            *m += x;
                        }
                    }
                    Ok(crate::perception::clip::model::normalised(&mean))
                })
                .collect(),
        }
    }

    /// Scores one RGB8 frame (`width × height`, tightly packed) and reports stage timings.
    pub fn score_rgb(
        &self,
        rgb: &[u8],
        width: usize,
        height: usize,
    ) -> Result<(ScoreOutput, PatchTimings), PerceptionError> {
        if self.texts.is_empty() {
            return Err(PerceptionError::NoAttributes);
        }
        let n_min = 1usize << (self.levels - 1);
        if width < n_min || height < n_min {
            return Err(PerceptionError::BadFrame(format!(
                "a {width}×{height} frame is too small for {} pyramid levels (the finest cuts it into {n_min}×{n_min}): use fewer levels",
                self.levels
            )));
        }
        let frame = RgbRegion::full(rgb, width, height)
            .map_err(|e| PerceptionError::BadFrame(e.to_string()))?;
        let t0 = Instant::now();
        let pyramid = Pyramid::new(width, height, self.levels);
        let patches = pyramid.patches();
        let cached = self.model.cached_pyramid(rgb, width, height, self.levels);
        let t1;
        let raw = match cached {
            Some(raw) => {
                t1 = Instant::now();
                raw
            }
            None => {
                let pre = self.model.preprocessor();
                let per = 3 * pre.size() * pre.size();
                let mut batch = vec![0f32; patches.len() * per];
                batch
                    .par_chunks_mut(per)
                    .zip(patches.par_iter())
                    .try_for_each(|(out, p)| {
                        let region = frame.crop(p.x0, p.y0, p.width(), p.height())?;
                        pre.preprocess_into(&region, out)
                    })
                    .map_err(|e| PerceptionError::BadFrame(e.to_string()))?;
                t1 = Instant::now();
                let raw: Arc<[f32]> = self.model.encode_pixels(&batch, patches.len())?.into();
                self.model
                    .cache_pyramid(rgb, width, height, self.levels, raw.clone());
                raw
            }
        };
        let t2 = Instant::now();
        let d = self.model.embedding_dim();
        let c = self.texts.len();
        let mut flat = Vec::with_capacity(patches.len() * c);
        for e in raw.chunks_exact(d) {
            let v = crate::perception::clip::model::normalised(e);
            flat.extend(
                self.texts
                    .iter()
                    .map(|t| v.iter().zip(t).map(|(a, b)| a * b).sum::<f32>()),
            );
        }
        let levels = pyramid.split_levels(&flat, c);
        // The pixel channels are a prefix of each patch's scores, so aggregating that many
        // reads exactly those.
        let pixel = self.pixel_channels.map_or(c, |n| n.min(c));
        let image = pyramid.aggregate(&levels, pixel, self.aggregation);
        let t3 = Instant::now();
        Ok((
            ScoreOutput {
                image,
                pyramid: Some(levels),
            },
            PatchTimings {
                preprocess_s: (t1 - t0).as_secs_f64(),
                inference_s: (t2 - t1).as_secs_f64(),
                aggregate_s: (t3 - t2).as_secs_f64(),
                patches: patches.len(),
            },
        ))
    }
}

impl Scorer for PatchScorer {
    fn name(&self) -> &str {
        self.name
    }

    fn set_attributes(&mut self, attributes: &AttributeSet) -> Result<(), PerceptionError> {
        let phrases = attributes.channels();
        if phrases.is_empty() {
            return Err(PerceptionError::NoAttributes);
        }
        self.texts = self.embed_channels(&phrases)?;
        Ok(())
    }

    fn score_image(
        &mut self,
        rgb: &[u8],
        width: usize,
        height: usize,
    ) -> Result<ScoreOutput, PerceptionError> {
        check_image(rgb, width, height)?;
        self.score_rgb(rgb, width, height).map(|(out, _)| out)
    }
}

/// The categorical baselines' scorer (CoW-, VLFM-style) and the zero-shot detector's: each
/// channel is a category name embedded through a prompt-template ensemble, scored on a patch
/// pyramid (one level, the whole frame, by default).
pub struct CategoricalScorer(PatchScorer);

impl CategoricalScorer {
    /// A categorical scorer (`name() = "categorical"`) over `levels` pyramid levels.
    pub fn new(model: Arc<ClipModel>, levels: usize, aggregation: LevelAggregation) -> Self {
        let mut inner = PatchScorer::new(model, levels, aggregation);
        inner.name = "categorical";
        inner.prompting = Prompting::Templates;
        Self(inner)
    }

    /// The channels' ensemble embeddings (L2-normalised), after `set_attributes`.
    pub fn text_embeddings(&self) -> &[Vec<f32>] {
        self.0.text_embeddings()
    }
}

impl Scorer for CategoricalScorer {
    fn name(&self) -> &str {
        self.0.name()
    }

    fn set_attributes(&mut self, attributes: &AttributeSet) -> Result<(), PerceptionError> {
        self.0.set_attributes(attributes)
    }

    fn score_image(
        &mut self,
        rgb: &[u8],
        width: usize,
        height: usize,
    ) -> Result<ScoreOutput, PerceptionError> {
        self.0.score_image(rgb, width, height)
    }
}
