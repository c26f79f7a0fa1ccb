//! `model.toml`: what a CLIP model directory holds and what its graphs are called.
//!
//! The same format describes OpenAI's CLIP ViT-B/32 exports, an int8 variant, the tiny test
//! model and the project's own models, so one loader serves them all.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::perception::clip::ModelError;
use crate::perception::scale::ScoreScaleSection;
use crate::perception::{DetectionLocalisation, DetectionQuery, LevelAggregation};

/// The manifest file's name inside a model directory.
pub const MANIFEST_FILE: &str = "model.toml";

/// A model directory's `model.toml`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Manifest {
    /// Short name (a registry name for published models).
    pub name: String,
    /// One line for people.
    #[serde(default)]
    pub description: String,
    /// Width of the shared image-text embedding space.
    pub embedding_dim: usize,
    /// CLIP's learned multiplier of cosines before a softmax (`exp(logit_scale)`), if recorded.
    #[serde(default)]
    pub logit_scale: Option<f32>,
    /// The image encoder.
    pub image: ImageSection,
    /// The text encoder.
    pub text: TextSection,
    /// The optional Grad-CAM graph of the gradient scorer.
    #[serde(default)]
    pub gradient: Option<GradientSection>,
    /// Optional int8-quantised encoders (same inputs and outputs as the float ones).
    #[serde(default)]
    pub int8: Option<Int8Section>,
    /// The zero-shot detector's calibrations for this model (`[[detection]]`, one per query).
    #[serde(default)]
    pub detection: Vec<DetectionSection>,
    /// The range each scorer's GA scores are shown on (`[[score_scale]]`, one per scorer;
    /// `gamap eval calibrate-scale`).
    #[serde(default)]
    pub score_scale: Vec<ScoreScaleSection>,
    /// Who made the files and under which licence (free-form).
    #[serde(default)]
    pub provenance: BTreeMap<String, toml::Value>,
}

/// `[image]`: the image encoder graph.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImageSection {
    /// ONNX file, relative to the model directory.
    pub file: String,
    /// Input: float32 `[N, 3, size, size]`, CLIP-normalised.
    pub input: String,
    /// Output: float32 `[N, embedding_dim]`, projected, not normalised.
    pub output: String,
    /// Input side in pixels.
    pub size: usize,
    /// Per-channel mean subtracted after scaling to [0, 1].
    pub mean: [f32; 3],
    /// Per-channel standard deviation divided by.
    pub std: [f32; 3],
}

/// `[text]`: the text encoder graph and its tokenizer.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TextSection {
    /// ONNX file, relative to the model directory.
    pub file: String,
    /// Input: int64 (or int32) token ids `[N, context_length]`.
    pub input: String,
    /// Optional attention-mask input (ones on real tokens, zeros on padding), which some public
    /// exports need.
    #[serde(default)]
    pub attention_mask: Option<String>,
    /// Output: float32 `[N, embedding_dim]`, projected, not normalised.
    pub output: String,
    /// HuggingFace `tokenizer.json`, relative to the model directory.
    pub tokenizer: String,
    /// Token sequence length (77 for CLIP).
    pub context_length: usize,
}

/// `[gradient]`: one graph giving cosines and Grad-CAM relevance for C texts at once.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GradientSection {
    /// ONNX file, relative to the model directory.
    pub file: String,
    /// Input: float32 `[N, 3, size, size]`, as the image encoder's.
    pub image_input: String,
    /// Input: float32 `[C, embedding_dim]`, L2-normalised text embeddings.
    pub text_input: String,
    /// Output: float32 `[N, C]`, cosine of image and text embeddings.
    pub cosine_output: String,
    /// Output: float32 `[N, C, grid, grid]`, raw Grad-CAM (`ReLU(Σ_k α_k A_k)`) at the input of
    /// the last transformer block.
    pub relevance_output: String,
    /// Side of the relevance grid (7 for ViT-B/32 at 224 px).
    pub grid: usize,
}

/// `[[detection]]`: the zero-shot detector's threshold for this model, as calibrated by
/// `gamap eval calibrate-detector` (cosines are not comparable across models, so the threshold
/// belongs to the model), with the settings it holds for.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DetectionSection {
    /// The phrases scored.
    pub query: DetectionQuery,
    /// Pyramid levels of the detection scorer.
    pub levels: usize,
    /// How the levels' patch scores combine (`[detector] level_aggregation`; average when
    /// absent, as calibrations made before the choice existed were).
    #[serde(default = "average_levels")]
    pub level_aggregation: LevelAggregation,
    /// Where the target's pixels lie inside a high-scoring patch (`[detector] localisation`;
    /// the whole patch when absent, as calibrations made before the choice were).
    #[serde(default = "whole_patch")]
    pub localisation: DetectionLocalisation,
    /// Fewest pixels at or above the threshold that make a detection.
    pub min_pixels: usize,
    /// The per-pixel score threshold.
    pub threshold: f32,
    /// The detector's negative phrases when it was calibrated (`[detector] negatives`; empty:
    /// no contrast).
    #[serde(default)]
    pub negatives: Vec<String>,
    /// The command that produced it, and its figures (free-form).
    #[serde(default)]
    pub calibrated_by: String,
}

fn average_levels() -> LevelAggregation {
    LevelAggregation::Average
}

fn whole_patch() -> DetectionLocalisation {
    DetectionLocalisation::Patch
}

/// `[int8]`: dynamically quantised encoder graphs, used with `precision = "int8"`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Int8Section {
    /// Quantised image encoder, relative to the model directory.
    pub image_file: String,
    /// Quantised text encoder (the float one is used when absent).
    #[serde(default)]
    pub text_file: Option<String>,
}

impl Manifest {
    /// Reads and checks `dir/model.toml`.
    pub fn load(dir: &Path) -> Result<Self, ModelError> {
        let path = dir.join(MANIFEST_FILE);
        let text = std::fs::read_to_string(&path).map_err(|e| {
            if e.kind() == std::io::ErrorKind::NotFound {
                ModelError::MissingFile {
                    path: path.clone(),
                    name: dir_name(dir),
                }
            } else {
                ModelError::Manifest {
                    path: path.clone(),
                    message: e.to_string(),
                }
            }
        })?;
        Self::parse(&text, &path)
    }

    /// Parses manifest text (`path` is only for messages).
    pub fn parse(text: &str, path: &Path) -> Result<Self, ModelError> {
        let manifest: Self = toml::from_str(text).map_err(|e| ModelError::Manifest {
            path: path.to_path_buf(),
            message: e.to_string().trim().replace('\n', " "),
        })?;
        let bad = |message: String| ModelError::Manifest {
            path: path.to_path_buf(),
            message,
        };
        if manifest.embedding_dim == 0 {
            return Err(bad("embedding_dim must be positive".into()));
        }
        if manifest.image.size == 0 {
            return Err(bad("[image] size must be positive".into()));
        }
        if manifest
            .image
            .std
            .iter()
            .any(|s| !(s.is_finite() && *s > 0.0))
        {
            return Err(bad("[image] std values must be positive".into()));
        }
        if manifest.text.context_length < 2 {
            return Err(bad(
                "[text] context_length must leave room for the start and end tokens".into(),
            ));
        }
        if manifest
            .detection
            .iter()
            .any(|d| !(d.threshold.is_finite() && d.levels > 0))
        {
            return Err(bad(
                "[detection] needs a finite threshold and at least one level".into(),
            ));
        }
        if let Some(problem) = manifest.score_scale.iter().find_map(|s| s.problem()) {
            return Err(bad(problem));
        }
        for (k, s) in manifest.score_scale.iter().enumerate() {
            if manifest.score_scale[..k]
                .iter()
                .any(|o| o.scorer == s.scorer)
            {
                return Err(bad(format!(
                    "[[score_scale]] of scorer \"{}\" is given twice: keep one",
                    s.scorer
                )));
            }
        }
        if manifest.gradient.as_ref().is_some_and(|g| g.grid == 0) {
            return Err(bad("[gradient] grid must be positive".into()));
        }
        Ok(manifest)
    }
}

/// The directory's last component, used to suggest `gamap models fetch NAME`.
pub(crate) fn dir_name(dir: &Path) -> String {
    dir.file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| dir.display().to_string())
}

/// A file of the model directory that must exist.
pub(crate) fn required(dir: &Path, file: &str) -> Result<PathBuf, ModelError> {
    let path = dir.join(file);
    if path.is_file() {
        Ok(path)
    } else {
        Err(ModelError::MissingFile {
            path,
            name: dir_name(dir),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const TINY: &str = r#"
name = "clip-tiny-random"
description = "random weights"
embedding_dim = 64
[image]
file = "image.onnx"
input = "pixel_values"
output = "image_embeds"
size = 224
mean = [0.48145466, 0.4578275, 0.40821073]
std = [0.26862954, 0.26130258, 0.27577711]
[text]
file = "text.onnx"
input = "input_ids"
output = "text_embeds"
tokenizer = "tokenizer.json"
context_length = 77
[provenance]
made_by = "scripts/clip/export_tiny.py"
licence = "MIT"
"#;

    #[test]
    fn the_documented_format_parses() {
        let m = Manifest::parse(TINY, Path::new("model.toml")).unwrap();
        assert_eq!(m.embedding_dim, 64);
        assert_eq!(m.image.mean[2], 0.408_210_73);
        assert_eq!(m.text.attention_mask, None);
        assert!(m.gradient.is_none());
        assert_eq!(m.provenance["licence"].as_str(), Some("MIT"));
    }

    #[test]
    fn typos_and_bad_values_name_the_file_and_the_field() {
        let typo = TINY.replace("context_length", "context_lenght");
        let err = Manifest::parse(&typo, Path::new("/m/model.toml")).unwrap_err();
        let text = err.to_string();
        assert!(text.contains("/m/model.toml"), "{text}");
        assert!(text.contains("context_lenght"), "{text}");
        let zero = TINY.replace("embedding_dim = 64", "embedding_dim = 0");
        let err = Manifest::parse(&zero, Path::new("model.toml")).unwrap_err();
        assert!(err.to_string().contains("embedding_dim"), "{err}");
    }

    #[test]
    fn score_scales_parse_per_scorer_fall_back_to_0_to_1_and_bad_ones_are_refused() {
        use crate::perception::scale::scale_of;
        let body = TINY.replace(
            "[provenance]\nmade_by = \"scripts/clip/export_tiny.py\"\nlicence = \"MIT\"\n",
            "",
        );
        let with = format!(
            "{body}\n[[score_scale]]\nscorer = \"patch\"\nlo = -0.3\nhi = 0.4\ncalibrated_by = \"x\"\n"
        );
        let m = Manifest::parse(&with, Path::new("model.toml")).unwrap();
        let patch = scale_of(&m, "patch");
        assert_eq!((patch.lo, patch.hi), (-0.3, 0.4));
        assert!(
            patch.source.contains("clip-tiny-random"),
            "{}",
            patch.source
        );
        // No range for the gradient scorer: 0 to 1, and the legend says it is not measured.
        let gradient = scale_of(&m, "gradient");
        assert_eq!((gradient.lo, gradient.hi), (0.0, 1.0));
        assert!(
            gradient.source.contains("calibrate-scale"),
            "{}",
            gradient.source
        );
        for bad in ["lo = 0.5\nhi = 0.4", "lo = nan\nhi = 0.4"] {
            let text = with.replace("lo = -0.3\nhi = 0.4", bad);
            let err = Manifest::parse(&text, Path::new("model.toml")).unwrap_err();
            assert!(err.to_string().contains("finite lo < hi"), "{err}");
        }
        // A misspelt scorer would silently fall back to 0-1; one given twice is ambiguous.
        let typo = with.replace("scorer = \"patch\"", "scorer = \"Patch\"");
        let err = Manifest::parse(&typo, Path::new("model.toml")).unwrap_err();
        assert!(
            err.to_string().contains("not one of patch, gradient"),
            "{err}"
        );
        let twice = format!("{with}\n[[score_scale]]\nscorer = \"patch\"\nlo = 0\nhi = 1\n");
        let err = Manifest::parse(&twice, Path::new("model.toml")).unwrap_err();
        assert!(err.to_string().contains("given twice"), "{err}");
    }

    #[test]
    fn detection_calibrations_parse_per_query_and_bad_ones_are_refused() {
        let with = format!(
            "{TINY}\n[[detection]]\nquery = \"name\"\nlevels = 3\nmin_pixels = 200\nthreshold = 0.6\n\n[[detection]]\nquery = \"name-and-attributes\"\nlevels = 3\nmin_pixels = 200\nthreshold = 0.55\ncalibrated_by = \"x\"\n"
        )
        .replace("[provenance]\nmade_by = \"scripts/clip/export_tiny.py\"\nlicence = \"MIT\"\n", "");
        let m = Manifest::parse(&with, Path::new("model.toml")).unwrap();
        assert_eq!(m.detection.len(), 2);
        assert_eq!(m.detection[1].query, DetectionQuery::NameAndAttributes);
        assert_eq!(m.detection[1].threshold, 0.55);
        // Calibrations from before the choice existed are of the level average.
        assert_eq!(m.detection[0].level_aggregation, LevelAggregation::Average);
        let max = with.replace(
            "query = \"name\"\nlevels = 3\n",
            "query = \"name\"\nlevels = 3\nlevel_aggregation = \"max\"\n",
        );
        let m = Manifest::parse(&max, Path::new("model.toml")).unwrap();
        assert_eq!(m.detection[0].level_aggregation, LevelAggregation::Max);
        assert_eq!(m.detection[1].level_aggregation, LevelAggregation::Average);
        // Likewise the whole-patch localisation, and Grad-CAM where written.
        assert_eq!(m.detection[0].localisation, DetectionLocalisation::Patch);
        let cam = with.replace(
            "query = \"name\"\nlevels = 3\n",
            "query = \"name\"\nlevels = 3\nlocalisation = \"grad-cam\"\n",
        );
        let m = Manifest::parse(&cam, Path::new("model.toml")).unwrap();
        assert_eq!(m.detection[0].localisation, DetectionLocalisation::GradCam);
        assert_eq!(m.detection[1].localisation, DetectionLocalisation::Patch);
        assert!(
            Manifest::parse(TINY, Path::new("model.toml"))
                .unwrap()
                .detection
                .is_empty()
        );
        let nan = with.replace("threshold = 0.6", "threshold = nan");
        let err = Manifest::parse(&nan, Path::new("model.toml")).unwrap_err();
        assert!(err.to_string().contains("[detection]"), "{err}");
        let bad = with.replace("query = \"name\"", "query = \"vibes\"");
        let err = Manifest::parse(&bad, Path::new("model.toml")).unwrap_err();
        assert!(err.to_string().contains("vibes"), "{err}");
    }

    #[test]
    fn a_missing_manifest_suggests_fetching_the_model() {
        let dir = std::env::temp_dir().join(format!("gamap-no-model-{}", std::process::id()));
        let err = Manifest::load(&dir).unwrap_err();
        let text = err.to_string();
        assert!(text.contains("model.toml"), "{text}");
        assert!(text.contains("gamap models fetch"), "{text}");
    }
}
