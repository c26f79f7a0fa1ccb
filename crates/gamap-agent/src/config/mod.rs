//! The one configuration of a run, read from TOML; defaults reproduce the paper's settings.
//!
//! The CLI, the evaluation harness and the UI all read and write this type, so a config saved
//! anywhere runs unchanged with `gamap run --config FILE`.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::mapping::{FrontierParams, MapParams};
use crate::planning::PlannerParams;
use gamap_perception::attributes::{AttributesConfig, LlmConfig, Settings as AttributeSettings};
use gamap_perception::perception::{
    DetectionLocalisation, DetectionQuery, LevelAggregation, PerceptionBackend, PerceptionConfig,
};
use gamap_task::task::embodiment::SimConfig;
use gamap_task::task::named_enum;

pub mod ranges;

named_enum! {
    /// Exploration method (policy).
    Method("method") {
        /// GAMap: go to the frontier whose neighbourhood has the highest GA score.
        Gamap => "gamap",
        /// Frontier-based exploration: the nearest frontier (FbE).
        NearestFrontier => "nearest-frontier" | "fbe",
        /// Random actions until the target is detected.
        Random => "random",
        /// CoW-style: nearest frontier until the target's name is detected (its zero-shot
        /// detector always scores the name, whatever `[detector] query` says).
        Categorical => "categorical" | "cow",
        /// VLFM-style: one target score per frame painted over the view cone; best frontier by it.
        ValueMap => "value-map" | "vlfm",
    }
}

/// What a method needs of the agent besides its policy: the one place each method's needs are
/// decided (its policy is `agent::policy::for_method`). A new method is a [`Method`] value, its
/// arm here and its arm there; both matches are exhaustive, so the compiler asks for them.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct MethodNeeds {
    /// Scores every frame against the target's attributes into the GA map (and the comparison
    /// scorer, when configured); without it the GA map stays empty.
    pub ga_scorers: bool,
    /// Scores every frame against the target's name for a value map (VLFM-style).
    pub target_scorer: bool,
    /// Takes a closer look at high-scoring places seen only from afar (`[policy]
    /// inspect_distance_m`).
    pub inspection: bool,
    /// The zero-shot detector's query when the method fixes it (CoW detects by the name
    /// alone); `None` keeps `[detector] query`.
    pub detector_query: Option<DetectionQuery>,
}

impl Method {
    /// What this method needs of the agent.
    pub fn needs(self) -> MethodNeeds {
        let none = MethodNeeds {
            ga_scorers: false,
            target_scorer: false,
            inspection: false,
            detector_query: None,
        };
        match self {
            Method::Gamap => MethodNeeds {
                ga_scorers: true,
                inspection: true,
                ..none
            },
            Method::NearestFrontier | Method::Random => none,
            Method::Categorical => MethodNeeds {
                detector_query: Some(DetectionQuery::Name),
                ..none
            },
            Method::ValueMap => MethodNeeds {
                target_scorer: true,
                ..none
            },
        }
    }
}

named_enum! {
    /// How frontier neighbourhoods are summarised into one value.
    Aggregate("aggregate") {
        /// The highest cell value in the window.
        Max => "max",
        /// The mean of scored cells in the window.
        Mean => "mean",
        /// The median of scored cells in the window (VLFM).
        Median => "median",
    }
}

/// Exploration policy settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PolicyConfig {
    /// The method.
    pub method: Method,
    /// Radius of the window around frontier cells whose map values score the frontier, metres.
    pub window_m: f64,
    /// How window values combine.
    pub aggregate: Aggregate,
    /// A new frontier must beat the current goal's value by this fraction of the spread of all
    /// frontier values before the goal switches (0 = switch whenever another ranks first).
    pub hysteresis: f64,
    /// Value a frontier gives up per metre of path to it, as a fraction of the spread of all
    /// frontier values (0 = rank by value alone, the paper's rule; large = nearest frontier).
    pub distance_weight: f64,
    /// GAMap: a place whose GA score beats every frontier's value but that the camera never
    /// saw from closer than this (horizontally, metres) is visited until it has been (0, or
    /// anything not positive = off: the paper's frontiers-only rule). The default, 1.5, was
    /// the best of 1.0 / 1.5 / 2.0 on the `calib` split with sim-clip (docs/results.md).
    pub inspect_distance_m: f64,
    /// Random policy: probability of MOVE_FORWARD (the rest splits between turns).
    pub random_forward: f64,
    /// Frontier policies first turn in place this many steps (12 × 30° = one full look around)
    /// so the first choice is made on a panorama rather than on one view.
    pub initial_turns: usize,
    /// Goal dilation when heading for a frontier, metres (objects use the planner's
    /// `goal_dilation_m`): small, so a frontier counts as reached only where one can see past it.
    pub frontier_goal_dilation_m: f64,
}

impl Default for PolicyConfig {
    fn default() -> Self {
        Self {
            method: Method::Gamap,
            window_m: 0.5,
            aggregate: Aggregate::Max,
            hysteresis: 0.2,
            distance_weight: 0.0,
            inspect_distance_m: 1.5,
            random_forward: 0.6,
            initial_turns: 12,
            frontier_goal_dilation_m: 0.1,
        }
    }
}

named_enum! {
    /// Which detector decides that the target is in view.
    DetectorKind("detector") {
        /// *Privileged*: ground-truth visible target pixels.
        Oracle => "oracle",
        /// Zero-shot: the perception backend's score of the target's name, thresholded.
        ZeroShot => "zero-shot",
    }
}

/// Target detection and stopping.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DetectorConfig {
    /// The detector.
    pub kind: DetectorKind,
    /// Fewest target pixels (with valid depth) that count as a detection.
    pub min_pixels: usize,
    /// Zero-shot detector: the phrases it scores.
    pub query: DetectionQuery,
    /// Zero-shot detector: pyramid levels of its patch scorer (level 3 = 16 patches, which is
    /// what localises the target; 1 would mark the whole frame).
    pub levels: usize,
    /// Zero-shot detector: how a pixel's patch scores over the levels combine. `max` lets a
    /// small target that fills one fine patch be detected; the average dilutes it with the
    /// whole frame's score. The model's thresholds are calibrated per choice. Always written
    /// to files (a missing key means the default), but left out of [`Config::hash`] when it is
    /// the average, so configs from before the choice keep their hash.
    pub level_aggregation: LevelAggregation,
    /// Zero-shot detector: a pixel is on the target when its score is at least this. Unset
    /// means the model's calibrated `[detection] threshold` (`gamap eval calibrate-detector`),
    /// or 0.5 with the oracle backend, whose scores are label fractions.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub threshold: Option<f32>,
    /// Zero-shot detector: pixels at or above this lower score already make a *candidate*
    /// detection, which the agent approaches; only frames at `threshold` confirm it (with
    /// `confirm_before_stop`). Far-away targets score lower than close ones, so this trades
    /// a closer look for recall. Unset: `threshold`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub candidate_threshold: Option<f32>,
    /// Zero-shot detector with a CLIP model: where inside a high-scoring patch the target's
    /// pixels are. `patch` takes the whole finest patch (160×120 px of a 640×480 frame, which
    /// also covers the table in front and the wall behind); `grad-cam` runs every finest patch
    /// at or above the candidate threshold through the model's gradient graph with the query,
    /// and a pixel whose Grad-CAM relevance is under half the patch's peak keeps only that
    /// share of its score, so the detection keeps the part the model looked at. Needs a model with a
    /// gradient graph; thresholds are calibrated per choice; the privileged oracle backend
    /// ignores it. Always written to files (a missing key means the default), but left out of
    /// [`Config::hash`] when it is `patch`, so configs from before the choice keep their hash.
    pub localisation: DetectionLocalisation,
    /// STOP when the agent is this close (horizontally) to a detected target point, metres.
    /// Success needs a view point within 0.1 m, and view points reach 1 m from the object.
    pub stop_distance_m: f64,
    /// Share of a detection's pixels, nearest first (by depth), left out of the target's
    /// points: a few stray near pixels (a wall edge at the frame's margin, the near corner of
    /// a patch) otherwise make the agent stop at once, since it stops by the nearest target
    /// point; and the nearest detected pixels are the likeliest to lie off the object (a
    /// table in front of the sofa). 0 keeps every pixel (the evaluation judges a detection by
    /// its 0.1 quantile, `eval::failure::NEAREST_FRACTION`). Left out of [`Config::hash`] when
    /// 0, so configs from before the choice keep their hash (and files from before it must
    /// name 0, since a missing key reads as the default).
    pub drop_nearest_fraction: f64,
    /// STOP only at a confirmed target: detected again as the agent came closer, and not
    /// contradicted by frames that showed its place without detecting it (`agent::confirm`);
    /// a refuted target is dropped and its place ignored from then on.
    pub confirm_before_stop: bool,
    /// Zero-shot detector with a CLIP model: phrases for what the target is *not* (structure,
    /// other household objects). A pixel is detected only where its finest pyramid patch scores
    /// the query above every negative, CLIP's zero-shot classification rule; negatives that
    /// name the target (a shared word, or an embedding within 0.9 cosine of the target's name)
    /// or that the model cannot read (the empty caption's embedding) are left out. Empty turns
    /// the contrast off. The privileged oracle backend ignores them.
    pub negatives: Vec<String>,
    /// When exploration runs out (no reachable frontier is left) or 85 % of the step budget is
    /// spent without a target, head for the place that scored highest for the target so far
    /// (the detector's per-pixel scores, best per map cell) and STOP there: a STOP without a
    /// target is a sure failure, the best guess is not. Score-based detectors only.
    pub last_resort: bool,
}

/// The zero-shot detector's default negative vocabulary (`[detector] negatives`; empty turns the
/// contrast off):
/// structure and common household objects, the goal categories among them (each target drops
/// its own name). `models/sim-clip-2` has thresholds calibrated with exactly this list.
pub const DEFAULT_NEGATIVES: [&str; 24] = [
    "a wall",
    "the floor",
    "a ceiling",
    "a doorway",
    "a door",
    "a table",
    "a cabinet",
    "a shelf",
    "a sink",
    "a bathtub",
    "a lamp",
    "a rug",
    "a counter",
    "a refrigerator",
    "a stove",
    "a desk",
    "a nightstand",
    "a wardrobe",
    "a chair",
    "a bed",
    "a sofa",
    "a plant",
    "a toilet",
    "a tv",
];

impl Default for DetectorConfig {
    fn default() -> Self {
        Self {
            kind: DetectorKind::ZeroShot,
            min_pixels: 200,
            query: DetectionQuery::NameAndAttributes,
            levels: 3,
            level_aggregation: LevelAggregation::Average,
            // Measured on the calib split with sim-clip-2 (docs/results.md, "Grad-CAM inside the
            // patch"): per-frame recall at precision >= 0.9 0.57 against 0.23; GAMap SR 73.3
            // against 71.7, SPL 43.6 against 39.6 (fewer STOPs short of the goal).
            localisation: DetectionLocalisation::GradCam,
            threshold: None,
            candidate_threshold: None,
            stop_distance_m: 0.8,
            // Measured on the calib split with Grad-CAM (docs/results.md, "Leaving the nearest
            // pixels out"): 0, 0.1, 0.25, 0.4, 0.55, 0.7 gave SR 73.3, 80.0, 86.7, 90.0, 88.3,
            // 90.0 and SPL 43.6, 50.2, 52.4, 54.4, 51.9, 47.6 (fewer STOPs short of the goal
            // or on the table in front of it).
            drop_nearest_fraction: 0.4,
            // Measured on the calib split with sim-clip-2 (docs/results.md, "Confirming
            // detections"): the negatives win (SR 71.7 against 66.7, SPL 39.6 against 36.0);
            // confirming before STOP costs SR (63.3), as it did with sim-clip.
            confirm_before_stop: false,
            negatives: DEFAULT_NEGATIVES.iter().map(|s| s.to_string()).collect(),
            last_resort: true,
        }
    }
}

named_enum! {
    /// How many storeys the agent's map knows (`[agent] storeys`).
    StoreyMode("storey mode") {
        /// One 2D map on the storey the episode starts on, as the paper's agent and its peers:
        /// another storey's floor is never entered on purpose.
        Single => "single",
        /// A map per storey: the agent tells storeys apart by its own height, finds stairs in
        /// depth, takes them as `[agent] stair_choice` says or when the target was seen beyond,
        /// and stops only on the target's storey (`agent::storeys`). On a one-storey house it
        /// acts exactly as `single`.
        Multi => "multi",
    }
}

// `named_enum!` derives no Default, so it cannot be derived here.
#[allow(clippy::derivable_impls)]
impl Default for StoreyMode {
    fn default() -> Self {
        StoreyMode::Single
    }
}

named_enum! {
    /// When the agent on every storey takes a stair to a storey it has not been on
    /// (`[agent] stair_choice`; with `storeys = "single"` there are none).
    StairChoice("stair choice") {
        /// Only once nothing reachable is left to explore on the current storey.
        WhenExplored => "when_explored",
        /// As a frontier among the storey's own: the flight to a storey not yet visited counts
        /// as one more frontier, at the path's length to its foot plus the flight's, with
        /// nothing scored for it (the score beyond it lies on another storey's map), so each
        /// method weighs it as it weighs an unscored frontier. A flight back to a storey
        /// already visited is still taken only when this one is explored.
        AsFrontier => "as_frontier",
    }
}

// `named_enum!` derives no Default, so it cannot be derived here.
#[allow(clippy::derivable_impls)]
impl Default for StairChoice {
    fn default() -> Self {
        StairChoice::AsFrontier
    }
}

/// The agent's own settings across methods (`[agent]`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AgentConfig {
    /// One storey or every storey (every method alike).
    pub storeys: StoreyMode,
    /// When a stair to a new storey is taken (`storeys = "multi"` only).
    #[serde(skip_serializing_if = "StairChoice::is_default")]
    pub stair_choice: StairChoice,
}

impl StairChoice {
    /// Whether this is the default (then it is not written, so configs keep their hash).
    pub fn is_default(&self) -> bool {
        *self == Self::default()
    }
}

impl AgentConfig {
    /// Whether these are the defaults (then the section is not written, so configs from before
    /// it keep their hash and text).
    pub fn is_default(&self) -> bool {
        *self == Self::default()
    }
}

/// Everything one run needs.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Config {
    /// Seed of every random choice of the agent (the episode's own seed is in the episode).
    pub seed: u64,
    /// The simulator (Habitat defaults).
    pub sim: SimConfig,
    /// Attribute counts and source.
    pub attributes: AttributesConfig,
    /// The LLM that generates attributes when `attributes.source = "llm"`.
    pub llm: LlmConfig,
    /// Perception.
    pub perception: PerceptionConfig,
    /// Mapping.
    pub mapping: MapParams,
    /// Frontier detection.
    pub frontier: FrontierParams,
    /// Path planning.
    pub planner: PlannerParams,
    /// Exploration policy.
    pub policy: PolicyConfig,
    /// Target detection.
    pub detector: DetectorConfig,
    /// The agent across methods: storeys.
    #[serde(skip_serializing_if = "AgentConfig::is_default")]
    pub agent: AgentConfig,
}

/// A config file that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// Unreadable file.
    #[error("cannot read config {path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The cause.
        source: std::io::Error,
    },
    /// Not valid TOML or wrong fields.
    #[error("config {path} is not valid: {message}; compare with `gamap config`")]
    Invalid {
        /// The file.
        path: String,
        /// What is wrong.
        message: String,
    },
}

/// The `[detector]` choices added after results were recorded, each with the value every
/// config had before it, as they appear in the section's compact JSON: [`Config::hash`] leaves
/// them out of the detector's part, so older configs keep their hash. (`[perception]` has a
/// `level_aggregation` of its own, which stays in.)
const DETECTOR_CHOICES_ADDED_LATER_JSON: [&str; 3] = [
    ",\"level_aggregation\":\"average\"",
    ",\"localisation\":\"patch\"",
    ",\"drop_nearest_fraction\":0.0",
];

impl Config {
    /// The sections attribute resolution reads (`[attributes]`, `[llm]`).
    pub fn attribute_settings(&self) -> AttributeSettings<'_> {
        AttributeSettings {
            attributes: &self.attributes,
            llm: &self.llm,
        }
    }

    /// The defaults with *privileged* perfect perception: the oracle scorer and the oracle
    /// detector read the simulator's labels (the perfect-perception ablation, and fast tests
    /// of everything after perception).
    pub fn privileged_oracle() -> Self {
        let mut config = Self::default();
        config.perception.backend = PerceptionBackend::Oracle;
        config.detector.kind = DetectorKind::Oracle;
        config
    }

    /// Reads a TOML config; missing fields take their defaults, unknown fields are errors.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Io {
            path: path.display().to_string(),
            source,
        })?;
        Self::from_toml(&text).map_err(|message| ConfigError::Invalid {
            path: path.display().to_string(),
            message,
        })
    }

    /// The config file a command was given (`--config`), or the built-in default.
    pub fn load_or_default(path: Option<&Path>) -> Result<Self, ConfigError> {
        path.map_or_else(|| Ok(Self::default()), Self::load)
    }

    /// Parses TOML text and checks every value against its range ([`ranges::RANGES`]); the
    /// error is one sentence.
    pub fn from_toml(text: &str) -> Result<Self, String> {
        let one_line = |e: toml::de::Error| e.to_string().trim().replace('\n', " ");
        let document: toml::Value = toml::from_str(text).map_err(one_line)?;
        ranges::check_toml(&document).map_err(|e| e.to_string())?;
        let config: Self = toml::from_str(text).map_err(one_line)?;
        // The ranges were checked on the document; what is left is between knobs.
        ranges::check_order(&config).map_err(|e| e.to_string())?;
        Ok(config)
    }

    /// Checks every value against its range and the orderings between values (a depth range
    /// that is empty, say): for configs edited in code, on the command line, by a sweep or in
    /// the panel. Files are checked when read.
    pub fn validate(&self) -> Result<(), ranges::RangeError> {
        ranges::check(self)
    }

    /// The config as TOML text.
    pub fn to_toml(&self) -> String {
        toml::to_string_pretty(self).expect("configs always serialise to TOML")
    }

    /// A short stable hash of the config (FNV-1a over its canonical JSON), recorded with every
    /// result so runs of different configs never mix.
    pub fn hash(&self) -> String {
        let json = serde_json::to_string(self).expect("configs always serialise");
        // The detector section's JSON is the same text inside the whole config's, so the cut
        // stays inside it. (Inside a JSON string the quotes would be escaped, so only the
        // fields themselves can match.)
        let detector = serde_json::to_string(&self.detector).expect("configs always serialise");
        let detector_as_before = DETECTOR_CHOICES_ADDED_LATER_JSON
            .iter()
            .fold(detector.clone(), |d, field| d.replacen(field, "", 1));
        let json = json.replacen(&detector, &detector_as_before, 1);
        let mut h: u64 = 0xCBF2_9CE4_8422_2325;
        for b in json.bytes() {
            h ^= u64::from(b);
            h = h.wrapping_mul(0x0000_0100_0000_01B3);
        }
        format!("{h:016x}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use gamap_perception::perception::{DEFAULT_MODEL, Precision, ScorerKind};

    #[test]
    fn the_forward_step_rule_is_written_and_hashed_only_when_not_the_default() {
        use gamap_task::task::embodiment::ForwardStepRule;
        let default = Config::default();
        assert!(!default.to_toml().contains("forward_step_rule"));
        let mut newer = Config::default();
        newer.sim.forward_step_rule = ForwardStepRule::Habitat2026;
        let text = newer.to_toml();
        assert!(
            text.contains("forward_step_rule = \"habitat-2026\""),
            "{text}"
        );
        assert_eq!(Config::from_toml(&text).unwrap(), newer);
        assert_ne!(newer.hash(), default.hash());
        let bad = text.replace("habitat-2026", "sliding");
        let e = Config::from_toml(&bad).unwrap_err();
        assert!(e.contains("fork-2021") && e.contains("habitat-2026"), "{e}");
    }

    #[test]
    fn the_detector_choices_added_later_are_always_written_and_hashed_only_when_not_the_old_way() {
        let default = Config::default();
        assert_eq!(
            default.detector.level_aggregation,
            LevelAggregation::Average
        );
        assert_eq!(
            default.detector.localisation,
            DetectionLocalisation::GradCam
        );
        assert_eq!(default.detector.drop_nearest_fraction, 0.4);
        let mut grad_cam = default.clone();
        grad_cam.detector.drop_nearest_fraction = 0.0;
        let mut patch = grad_cam.clone();
        patch.detector.localisation = DetectionLocalisation::Patch;
        // Files round-trip every choice (a missing key would read as the default).
        let mut level_max = default.clone();
        level_max.detector.level_aggregation = LevelAggregation::Max;
        for c in [&default, &grad_cam, &patch, &level_max] {
            let text = c.to_toml();
            let detector = &text[text.find("[detector]").unwrap()..];
            let detector = &detector[..detector[1..].find("\n[").map_or(detector.len(), |e| e + 1)];
            for key in [
                "level_aggregation = ",
                "localisation = ",
                "drop_nearest_fraction = ",
            ] {
                assert!(detector.contains(key), "{key} missing from {detector}");
            }
            assert_eq!(&Config::from_toml(&text).unwrap(), c);
        }
        // The whole patch keeping every pixel hashes as the same config did before the keys
        // existed: FNV-1a of its JSON with the fields cut out, computed here independently.
        let json = serde_json::to_string(&patch).unwrap();
        // The first level aggregation after the detector's key is the detector's; the
        // perception's stays.
        let average = ",\"level_aggregation\":\"average\"";
        let (head, tail) = json.split_at(json.find("\"detector\":").unwrap());
        let without = (head.to_string() + &tail.replacen(average, "", 1))
            .replace(",\"localisation\":\"patch\"", "")
            .replace(",\"drop_nearest_fraction\":0.0", "");
        assert_eq!(json.len() - without.len(), 30 + 23 + 28);
        assert_eq!(
            (
                json.matches(average).count(),
                without.matches(average).count()
            ),
            (2, 1)
        );
        let fnv = without.bytes().fold(0xCBF2_9CE4_8422_2325u64, |h, b| {
            (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01B3)
        });
        assert_eq!(patch.hash(), format!("{fnv:016x}"));
        assert_ne!(patch.hash(), grad_cam.hash());
        assert_ne!(level_max.hash(), default.hash());
        // Dropping near pixels (the default) is hashed like any other value once it is not 0.
        assert!(
            serde_json::to_string(&default)
                .unwrap()
                .contains("\"drop_nearest_fraction\":0.4")
        );
        assert_ne!(default.hash(), grad_cam.hash());
    }

    #[test]
    fn defaults_are_the_papers() {
        let c = Config::default();
        assert_eq!((c.attributes.affordances, c.attributes.geometric), (1, 3));
        assert_eq!(c.perception.levels, 3);
        assert_eq!(c.policy.method, Method::Gamap);
        assert_eq!(c.mapping.fusion, crate::mapping::TemporalFusion::Max);
        assert_eq!(c.sim.max_steps, 500);
        // The shipped simulator-trained model with zero-shot detection; the oracle is opt-in.
        assert_eq!(c.perception.backend, PerceptionBackend::Clip);
        assert_eq!(c.perception.model, DEFAULT_MODEL);
        assert_eq!(c.detector.kind, DetectorKind::ZeroShot);
        let oracle = Config::privileged_oracle();
        assert_eq!(oracle.perception.backend, PerceptionBackend::Oracle);
        assert_eq!(oracle.detector.kind, DetectorKind::Oracle);
        let clip = Config::from_toml(
            "[perception]\nbackend = \"clip\"\nmodel = \"models/clip-b32\"\nscorer = \"both\"\nprecision = \"int8\"\n",
        )
        .unwrap();
        assert_eq!(clip.perception.backend, PerceptionBackend::Clip);
        assert_eq!(clip.perception.scorer, ScorerKind::Both);
        assert_eq!(clip.perception.precision, Precision::Int8);
        assert_eq!(
            (clip.perception.threads, clip.perception.categorical_levels),
            (2, 1)
        );
    }

    #[test]
    fn toml_round_trips_and_partial_files_fill_defaults() {
        let c = Config::default();
        assert_eq!(Config::from_toml(&c.to_toml()).unwrap(), c);
        let partial = Config::from_toml("[policy]\nmethod = \"value-map\"\n").unwrap();
        assert_eq!(partial.policy.method, Method::ValueMap);
        assert_eq!(partial.sim, SimConfig::default());
        assert_ne!(partial.hash(), c.hash());
        assert_eq!(c.hash(), Config::default().hash());
    }

    #[test]
    fn malformed_configs_explain_themselves() {
        let err = Config::from_toml("[policy]\nmethod = \"teleport\"\n").unwrap_err();
        assert!(err.contains("teleport"), "{err}");
        let err = Config::from_toml("[policy]\nwindoww_m = 3\n").unwrap_err();
        assert!(err.contains("windoww_m"), "{err}");
        assert_eq!("fbe".parse::<Method>().unwrap(), Method::NearestFrontier);
        assert!(
            "teleport"
                .parse::<Method>()
                .unwrap_err()
                .to_string()
                .contains("nearest-frontier (fbe)")
        );
    }
}
