//! The range a scorer's values are shown on: pictures, recordings and the panel colour GA
//! scores on one fixed scale per model, so that colours compare across steps and episodes.
//!
//! CLIP cosines of one model crowd into a narrow band (the differences that decide a frontier
//! are a few hundredths), so the unit interval shows them all as one colour. The band is
//! measured once per model and scorer on a tuning split (`gamap eval calibrate-scale`) and
//! stored in its `model.toml` as `[[score_scale]]`.

use serde::{Deserialize, Serialize};

use crate::perception::clip::{self, Manifest};
use crate::perception::{PerceptionBackend, PerceptionConfig, PerceptionError, scorer_name};

/// The score range shown from the bottom to the top of the colour scale (values outside it
/// are clamped), and where it comes from.
#[derive(Clone, Debug, PartialEq)]
pub struct ScoreScale {
    /// The score shown as the scale's lowest colour.
    pub lo: f32,
    /// The score shown as its highest colour.
    pub hi: f32,
    /// Where the range comes from, for legends ("sim-clip-2 patch scores on calib, 1st–99th
    /// percentile").
    pub source: String,
}

impl ScoreScale {
    /// The unit interval: the oracle's scores, and a model without a measured range.
    pub fn unit(source: impl Into<String>) -> Self {
        Self {
            lo: 0.0,
            hi: 1.0,
            source: source.into(),
        }
    }

    /// A score's place on the scale, 0 at `lo` and 1 at `hi`, clamped (infinities at the
    /// ends); NaN stays NaN (no colour).
    pub fn position(&self, v: f32) -> f32 {
        if v.is_nan() {
            return f32::NAN;
        }
        ((v - self.lo) / (self.hi - self.lo).max(f32::EPSILON)).clamp(0.0, 1.0)
    }

    /// The score at a place on the scale (the inverse of [`Self::position`] inside it).
    pub fn value_at(&self, position: f32) -> f32 {
        self.lo + position * (self.hi - self.lo)
    }
}

/// `[[score_scale]]` of a `model.toml`: a scorer's measured range on this model.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScoreScaleSection {
    /// The scorer measured ([`SCALED_SCORERS`]: as [`scorer_name`] names it).
    pub scorer: String,
    /// The low end (a low percentile of the mapped GA scores).
    pub lo: f32,
    /// The high end (a high percentile).
    pub hi: f32,
    /// The command that measured it, and its figures (free-form).
    #[serde(default)]
    pub calibrated_by: String,
}

/// The scorers of a CLIP model that a `[[score_scale]]` can be for (the oracle's scores are
/// 0 to 1 by construction).
pub const SCALED_SCORERS: [&str; 2] = ["patch", "gradient"];

impl ScoreScaleSection {
    /// Why the section cannot be used, if it cannot: a scorer a model does not have, or ends
    /// that are not finite with low below high.
    pub fn problem(&self) -> Option<String> {
        if !SCALED_SCORERS.contains(&self.scorer.as_str()) {
            return Some(format!(
                "[[score_scale]] scorer \"{}\" is not one of {}",
                self.scorer,
                SCALED_SCORERS.join(", ")
            ));
        }
        if !(self.lo.is_finite() && self.hi.is_finite() && self.lo < self.hi) {
            return Some(format!(
                "[[score_scale]] of scorer \"{}\" needs finite lo < hi, not {} and {}",
                self.scorer, self.lo, self.hi
            ));
        }
        None
    }
}

/// The scale the configured scorer's GA scores are shown on: the model's measured range for
/// that scorer, else the unit interval (with a source that says it is not measured).
pub fn score_scale(config: &PerceptionConfig) -> Result<ScoreScale, PerceptionError> {
    score_scale_of(config, scorer_name(config))
}

/// [`score_scale`] for the named scorer of the configured model ("patch", "gradient").
fn score_scale_of(config: &PerceptionConfig, scorer: &str) -> Result<ScoreScale, PerceptionError> {
    if config.backend == PerceptionBackend::Oracle {
        return Ok(ScoreScale::unit("oracle scores (0 to 1)"));
    }
    let dir = clip::resolve_model_dir(&config.model)?;
    let manifest = Manifest::load(&dir)?;
    Ok(scale_of(&manifest, scorer))
}

/// [`score_scale_of`], or the unit interval saying why when the model cannot be read (a
/// picture or a recording is still drawn; the run itself reports the missing model).
pub fn scale_of_scorer(config: &PerceptionConfig, scorer: &str) -> ScoreScale {
    score_scale_of(config, scorer).unwrap_or_else(|e| ScoreScale::unit(format!("0 to 1 ({e})")))
}

/// [`scale_of_scorer`] of the configured scorer: what pictures of a run colour GA scores on.
pub fn scale_for(config: &PerceptionConfig) -> ScoreScale {
    scale_of_scorer(config, scorer_name(config))
}

/// The range `manifest` holds for `scorer`, else the unit interval.
pub fn scale_of(manifest: &Manifest, scorer: &str) -> ScoreScale {
    match manifest.score_scale.iter().find(|s| s.scorer == scorer) {
        Some(s) => ScoreScale {
            lo: s.lo,
            hi: s.hi,
            source: format!(
                "{} {scorer} scores as measured on a tuning split",
                manifest.name
            ),
        },
        None => ScoreScale::unit(format!(
            "0 to 1: {} has no measured {scorer} score range (gamap eval calibrate-scale)",
            manifest.name
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn positions_run_from_lo_to_hi_clamped_and_invert() {
        let s = ScoreScale {
            lo: 0.2,
            hi: 0.3,
            source: String::new(),
        };
        assert_eq!(s.position(0.2), 0.0);
        assert!((s.position(0.25) - 0.5).abs() < 1e-5);
        assert_eq!(s.position(0.5), 1.0);
        assert_eq!(s.position(-1.0), 0.0);
        assert!(s.position(f32::NAN).is_nan());
        assert!((s.value_at(s.position(0.27)) - 0.27).abs() < 1e-6);
        assert_eq!(ScoreScale::unit("x").position(0.4), 0.4);
    }
}
