//! Perception's section of the run configuration (`[perception]`) and the names of its choices.
//! `gamap::config::Config` holds one of these; perception itself reads only this.

use serde::{Deserialize, Serialize};

use gamap_task::task::named_enum;

named_enum! {
    /// Where per-pixel attribute scores come from.
    PerceptionBackend("perception backend") {
        /// *Privileged* perfect perception from the simulator's part labels (ablation / stand-in).
        Oracle => "oracle",
        /// CLIP on ONNX Runtime (`model` names the model directory).
        Clip => "clip",
    }
}

named_enum! {
    /// Which CLIP scorer fills the GAMap channels.
    ScorerKind("scorer") {
        /// The paper's patch pyramid.
        Patch => "patch",
        /// Grad-CAM on the whole frame (needs a model with a `[gradient]` graph).
        Gradient => "gradient",
        /// Patch drives the map; gradient runs too and is kept in each step's trace for comparison.
        Both => "both",
    }
}

named_enum! {
    /// Which encoder weights of a CLIP model run.
    Precision("precision") {
        /// The float32 graphs.
        Fp32 => "fp32",
        /// The model's `[int8]` graphs (about twice as fast on CPU).
        Int8 => "int8",
    }
}

/// How a frame's pixels get their scores.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PerceptionConfig {
    /// The scoring backend.
    pub backend: PerceptionBackend,
    /// CLIP backend: the model directory (or a registry name, where a registry resolves it).
    pub model: String,
    /// CLIP backend: which scorer fills the GAMap channels.
    pub scorer: ScorerKind,
    /// CLIP backend: float32 or the model's int8 encoders.
    pub precision: Precision,
    /// CLIP backend: ONNX Runtime threads per model.
    pub threads: usize,
    /// Pyramid levels L (level k has 4^(k-1) patches); used by patch scorers.
    pub levels: usize,
    /// How a pixel's per-level patch scores combine.
    pub level_aggregation: LevelAggregation,
    /// CLIP backend: pyramid levels of the categorical (target-name) scorer; 1 = the whole frame.
    pub categorical_levels: usize,
}

named_enum! {
    /// Combination of a pixel's patch scores over pyramid levels.
    LevelAggregation("level aggregation") {
        /// The paper's: average over levels.
        Average => "average" | "avg" | "mean",
        /// Ablation: max over levels.
        Max => "max",
    }
}

impl LevelAggregation {
    /// The paper's aggregation.
    pub fn is_average(&self) -> bool {
        *self == Self::Average
    }
}

named_enum! {
    /// Where, inside a patch that scores high for the target, the zero-shot detector puts the
    /// target's pixels (`[detector] localisation`).
    DetectionLocalisation("detection localisation") {
        /// Every pixel of the patch.
        Patch => "patch",
        /// The pixels the model's Grad-CAM relevance points at inside the finest patch.
        GradCam => "grad-cam" | "gradcam",
    }
}

impl DetectionLocalisation {
    /// True for the whole-patch choice (the one left out of serialised configs and manifests).
    pub fn is_patch(&self) -> bool {
        *self == Self::Patch
    }
}

/// The model the built-in default runs: the image-text model trained on the simulator and
/// shipped in `models/sim-clip-2` (real CLIP: `model = "clip-vit-b32"` after `gamap models fetch`).
pub const DEFAULT_MODEL: &str = "sim-clip-2";

impl Default for PerceptionConfig {
    fn default() -> Self {
        Self {
            backend: PerceptionBackend::Clip,
            model: DEFAULT_MODEL.into(),
            scorer: ScorerKind::Patch,
            precision: Precision::Fp32,
            threads: 2,
            levels: 3,
            level_aggregation: LevelAggregation::Average,
            categorical_levels: 1,
        }
    }
}

named_enum! {
    /// Which phrases the zero-shot detector scores; a pixel's detection score is the mean over them.
    DetectionQuery("detection query") {
        /// The target's name with the categorical prompt ensemble (CoW's detector).
        Name => "name",
        /// The target's attribute channels (the same N_a + N_g phrases as the map).
        Attributes => "attributes",
        /// The name and the attribute channels together.
        NameAndAttributes => "name-and-attributes",
    }
}
