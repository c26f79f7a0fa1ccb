//! Perception: scoring RGB frames against the target's attributes.
//!
//! Every scorer returns a [`ScoreImage`]: one channel per attribute, one value per pixel,
//! registered with the depth image so mapping can project each pixel's scores.

pub mod oracle;
pub mod scorer;

pub use oracle::PrivilegedOracleScorer;
pub use scorer::{PerceptionError, ScoreOutput, Scorer};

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

/// The scorer a config asks for.
pub fn scorer_from_config(config: &crate::config::PerceptionConfig) -> Box<dyn Scorer> {
    match config.backend {
        crate::config::PerceptionBackend::Oracle => Box::new(PrivilegedOracleScorer::new(
            config.levels,
            config.level_aggregation == crate::config::LevelAggregation::Max,
        )),
    }
}
