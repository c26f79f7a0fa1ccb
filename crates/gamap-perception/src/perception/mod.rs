//! Perception: scoring RGB frames against the target's attributes.
//!
//! Every scorer returns a [`ScoreImage`]: one channel per attribute, one value per pixel,
//! registered with the depth image so mapping can project each pixel's scores.

pub mod bench;
pub mod clip;
pub mod gradient;
pub mod oracle;
pub mod params;
pub mod patch;
pub mod preprocess;
pub mod pyramid;
pub mod runtime;
pub mod scale;
pub mod scorer;

use std::sync::Arc;

pub use clip::{ClipModel, ModelError};
pub use gradient::GradientScorer;
pub use oracle::PrivilegedOracleScorer;
pub use patch::{CategoricalScorer, PatchScorer};
pub use scale::{ScoreScale, ScoreScaleSection, score_scale};
pub use scorer::{AnyScorer, NamedScores, PerceptionError, PrivilegedScorer, ScoreOutput, Scorer};

pub use params::{
    DEFAULT_MODEL, DetectionLocalisation, DetectionQuery, LevelAggregation, PerceptionBackend,
    PerceptionConfig, Precision, ScorerKind,
};

/// Per-pixel attribute scores, `channels × height × width`, channel-major.
#[derive(Clone, Debug, PartialEq)]
pub struct ScoreImage {
    /// Number of attribute channels (C = N_a + N_g for GAMap).
    pub channels: usize,
    /// Image width in pixels.
    pub width: usize,
    /// Image height in pixels.
    pub height: usize,
    /// `data[c * width * height + v * width + u]` is channel `c` at pixel `(u, v)`.
    pub data: Vec<f32>,
}

impl ScoreImage {
    /// An image of zeros.
    pub fn zeros(channels: usize, width: usize, height: usize) -> Self {
        Self {
            channels,
            width,
            height,
            data: vec![0.0; channels * width * height],
        }
    }

    /// One channel as a `height × width` slice.
    pub fn channel(&self, c: usize) -> &[f32] {
        let n = self.width * self.height;
        &self.data[c * n..(c + 1) * n]
    }

    /// One channel, mutable.
    pub fn channel_mut(&mut self, c: usize) -> &mut [f32] {
        let n = self.width * self.height;
        &mut self.data[c * n..(c + 1) * n]
    }

    /// The score of channel `c` at pixel index `i = v * width + u`.
    pub fn at(&self, c: usize, i: usize) -> f32 {
        self.data[c * self.width * self.height + i]
    }
}

/// The shared CLIP model a config names (loaded once per process).
pub fn clip_model(config: &PerceptionConfig) -> Result<Arc<ClipModel>, PerceptionError> {
    let dir = clip::resolve_model_dir(&config.model)?;
    Ok(ClipModel::shared(&dir, config.threads, config.precision)?)
}

/// The name of the scorer [`scorer_from_config`] builds, without loading anything.
pub fn scorer_name(config: &PerceptionConfig) -> &'static str {
    match (&config.backend, config.scorer) {
        (PerceptionBackend::Oracle, _) => "oracle",
        (PerceptionBackend::Clip, ScorerKind::Gradient) => "gradient",
        (PerceptionBackend::Clip, _) => "patch",
    }
}

/// The name of the second scorer that `scorer = "both"` runs for comparison, if any
/// (the name its [`NamedScores`] carry).
pub fn compare_scorer_name(config: &PerceptionConfig) -> Option<&'static str> {
    match (&config.backend, config.scorer) {
        (PerceptionBackend::Clip, ScorerKind::Both) => Some("gradient"),
        _ => None,
    }
}

/// The scorer that fills the GAMap channels.
pub fn scorer_from_config(config: &PerceptionConfig) -> Result<AnyScorer, PerceptionError> {
    Ok(match config.backend {
        PerceptionBackend::Oracle => AnyScorer::Privileged(Box::new(PrivilegedOracleScorer::new(
            config.levels,
            config.level_aggregation == LevelAggregation::Max,
        ))),
        PerceptionBackend::Clip => {
            let model = clip_model(config)?;
            AnyScorer::ZeroShot(match config.scorer {
                ScorerKind::Gradient => Box::new(GradientScorer::new(model)?),
                ScorerKind::Patch | ScorerKind::Both => Box::new(PatchScorer::new(
                    model,
                    config.levels,
                    config.level_aggregation,
                )),
            })
        }
    })
}

/// The second scorer of `scorer = "both"` (gradient, run beside the patch scorer for
/// comparison); `None` for every other setting.
pub fn compare_scorer_from_config(
    config: &PerceptionConfig,
) -> Result<Option<AnyScorer>, PerceptionError> {
    match (&config.backend, config.scorer) {
        (PerceptionBackend::Clip, ScorerKind::Both) => Ok(Some(AnyScorer::ZeroShot(Box::new(
            GradientScorer::new(clip_model(config)?)?,
        )))),
        _ => Ok(None),
    }
}

/// The scorer of the target's name (value map, zero-shot detection): the categorical prompt
/// ensemble on CLIP, the oracle's patch pyramid otherwise.
pub fn target_scorer_from_config(config: &PerceptionConfig) -> Result<AnyScorer, PerceptionError> {
    Ok(match config.backend {
        PerceptionBackend::Oracle => AnyScorer::Privileged(Box::new(PrivilegedOracleScorer::new(
            config.levels,
            config.level_aggregation == LevelAggregation::Max,
        ))),
        PerceptionBackend::Clip => AnyScorer::ZeroShot(Box::new(CategoricalScorer::new(
            clip_model(config)?,
            config.categorical_levels,
            config.level_aggregation,
        ))),
    })
}
