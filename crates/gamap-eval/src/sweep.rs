//! Ablation sweeps: a grid of configs (base config + per-point overrides), each run by the
//! episode harness into its own ordinary eval folder, with a sweep-level index.
//!
//! Layout of a sweep folder `OUT/`:
//!
//! - `base.toml`: the base config; a rerun with a different one is refused.
//! - `<point>/`: one normal `gamap eval` folder per grid point (`episodes.jsonl`, `config.toml`,
//!   `summary.md`, `summary.json`) plus `point.json` (its group and overrides). Point names
//!   join the overrides: `na1-ng3`, `levels2`, `fusion_average`, `guidance_categorical`.
//! - `sweep.json` / `sweep.csv` (rewritten after every point): one entry per point folder:
//!   overrides, the effective axis values, config hash, SR / SPL / SoftSPL / DTS with 95 %
//!   intervals, per-frame times and failure counts.
//!
//! Axes are grouped: the axes of one group are crossed (a product grid); separate groups run
//! one after the other, not crossed, so `na × ng` and `levels` can share one folder. Resume is
//! the harness's own: each point skips the episodes its `episodes.jsonl` already holds.
//!
//! A point whose config was already run, by an earlier point (the base config is a point of
//! most groups: `na1-ng3`, `levels3`, `fusion_max`, ...) or in a `--reuse` eval folder, takes
//! those records instead of running the episodes again: the same config gives the same record
//! (every random choice is seeded). Its folder is still a whole eval folder of its own.

use std::collections::{BTreeMap, HashMap, HashSet};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

use serde::{Deserialize, Serialize};

use crate::folder::{CONFIG_TOML, FolderError, FolderOptions, FolderRun, run_folder};
use crate::harness::{HarnessError, Progress, RunReport};
use crate::paired::{PairedComparison, compare, format_p};
use crate::results::{EPISODES_FILE, EpisodeRecord, ResultsError, read_records, write_atomic};
use crate::runner::run_episode;
use crate::summary::{CONFIDENCE, FailureBreakdown, MeanInterval, Rate, summarize};
use gamap_agent::config::{Config, Method};
use gamap_agent::mapping::TemporalFusion;
use gamap_perception::attributes::AttributeSource;
use gamap_perception::attributes::curated_lists;
use gamap_perception::perception::{LevelAggregation, PerceptionBackend, ScorerKind};
use gamap_sim::episode::{Episode, EpisodeSet};
use gamap_task::task::{Category, UnknownName, named_enum};

/// The sweep's base config file in the sweep folder.
pub const BASE_TOML: &str = "base.toml";
/// A point folder's description: group and overrides.
pub const POINT_JSON: &str = "point.json";
/// The sweep index, JSON.
pub const SWEEP_JSON: &str = "sweep.json";
/// The sweep index, CSV (one row per point).
pub const SWEEP_CSV: &str = "sweep.csv";

const AXES_HELP: &str = "write it as AXIS=VALUES[,AXIS=VALUES...] with VALUES a range A..B (inclusive) or a list v1,v2, e.g. --axes na=0..3,ng=0..3 or --axes fusion=max,average (axes: na, ng, levels, level-aggregation, fusion, scorer, guidance)";

named_enum! {
    /// One configuration knob a sweep varies.
    Axis("axis") {
        /// N_a, `[attributes] affordances`.
        Na => "na",
        /// N_g, `[attributes] geometric`.
        Ng => "ng",
        /// Pyramid levels L, `[perception] levels`.
        Levels => "levels" | "l",
        /// `[perception] level_aggregation`: average or max.
        LevelAggregation => "level-aggregation" | "aggregation" | "agg",
        /// Temporal fusion, `[mapping] fusion`: max, average or replacement.
        Fusion => "fusion" | "temporal-fusion",
        /// `[perception] scorer`: patch, gradient (or both).
        Scorer => "scorer",
        /// `[policy] method`: GA guidance (gamap) against categorical, or any other method.
        Guidance => "guidance" | "method",
    }
}

impl Axis {
    /// The prefix of this axis in point names.
    fn short(self) -> &'static str {
        match self {
            Axis::LevelAggregation => "agg",
            other => other.name(),
        }
    }

    fn is_count(self) -> bool {
        matches!(self, Axis::Na | Axis::Ng | Axis::Levels)
    }

    /// Parses one value of this axis; the error is the reason, without the surrounding text.
    fn parse_value(self, s: &str) -> Result<Value, String> {
        let t = s.trim().to_ascii_lowercase();
        let bad = |what: &str| format!("'{s}' is not {what}");
        match self {
            Axis::Na | Axis::Ng | Axis::Levels => t
                .parse::<usize>()
                .map(Value::Count)
                .map_err(|_| bad("a whole number")),
            Axis::LevelAggregation => t
                .parse()
                .map(Value::Aggregation)
                .map_err(|e: UnknownName| e.to_string()),
            Axis::Fusion => t
                .parse()
                .map(Value::Fusion)
                .map_err(|e: UnknownName| e.to_string()),
            Axis::Scorer => t
                .parse()
                .map(Value::Scorer)
                .map_err(|e: UnknownName| e.to_string()),
            Axis::Guidance => t
                .parse()
                .map(Value::Method)
                .map_err(|e: UnknownName| e.to_string()),
        }
    }
}

/// One value of an axis.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Value {
    /// N_a, N_g or L.
    Count(usize),
    /// A level aggregation.
    Aggregation(LevelAggregation),
    /// A temporal fusion.
    Fusion(TemporalFusion),
    /// A scorer.
    Scorer(ScorerKind),
    /// A method.
    Method(Method),
}

impl Value {
    /// The value as written in `--axes` and point names: `3`, `max`, `replacement`, `categorical`.
    pub fn label(&self) -> String {
        match self {
            Value::Count(n) => n.to_string(),
            Value::Aggregation(a) => a.name().into(),
            Value::Fusion(f) => f.name().into(),
            Value::Scorer(k) => k.name().into(),
            Value::Method(m) => m.name().into(),
        }
    }

    fn to_json(self) -> serde_json::Value {
        match self {
            Value::Count(n) => serde_json::json!(n),
            other => serde_json::json!(other.label()),
        }
    }
}

/// An `--axes` string that cannot be used.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("invalid --axes '{text}': {reason}; {AXES_HELP}")]
pub struct AxesParseError {
    text: String,
    reason: String,
}

/// One group of axes, crossed: every combination of their values is a point.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Grid {
    axes: Vec<(Axis, Vec<Value>)>,
}

impl Grid {
    /// The axes and their values, in the order given.
    pub fn axes(&self) -> &[(Axis, Vec<Value>)] {
        &self.axes
    }

    /// The group's label in the index: the axis keys joined by `+`, e.g. `na+ng`.
    pub fn label(&self) -> String {
        self.axes
            .iter()
            .map(|(a, _)| a.name())
            .collect::<Vec<_>>()
            .join("+")
    }

    /// Every combination, the first axis varying slowest.
    pub fn combinations(&self) -> Vec<Vec<(Axis, Value)>> {
        let mut out: Vec<Vec<(Axis, Value)>> = vec![Vec::new()];
        for (axis, values) in &self.axes {
            out = out
                .into_iter()
                .flat_map(|prefix| {
                    values.iter().map(move |v| {
                        let mut p = prefix.clone();
                        p.push((*axis, *v));
                        p
                    })
                })
                .collect();
        }
        out
    }
}

impl std::str::FromStr for Grid {
    type Err = AxesParseError;

    /// `na=0..3,ng=0..3`, `levels=1..4`, `fusion=max,average,replacement`: a token with `=`
    /// starts an axis, a token without one adds a value to the axis before it.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let err = |reason: String| AxesParseError {
            text: s.to_string(),
            reason,
        };
        let mut axes: Vec<(Axis, Vec<Value>)> = Vec::new();
        for token in s.split(',') {
            let token = token.trim();
            if token.is_empty() {
                return Err(err("there is an empty entry".into()));
            }
            let values_text = match token.split_once('=') {
                Some((key, values)) => {
                    let axis: Axis = key
                        .parse()
                        .map_err(|_| err(format!("'{}' is not an axis", key.trim())))?;
                    if axes.iter().any(|(a, _)| *a == axis) {
                        return Err(err(format!("axis '{axis}' appears twice")));
                    }
                    axes.push((axis, Vec::new()));
                    values
                }
                None if axes.is_empty() => {
                    return Err(err(format!("'{token}' comes before any AXIS=")));
                }
                None => token,
            };
            let (axis, values) = axes.last_mut().expect("an axis was pushed above");
            let new = parse_values(*axis, values_text).map_err(&err)?;
            for v in new {
                if values.contains(&v) {
                    return Err(err(format!(
                        "value {} of '{axis}' is listed twice",
                        v.label()
                    )));
                }
                values.push(v);
            }
        }
        if axes.is_empty() {
            return Err(err("there is no axis".into()));
        }
        Ok(Grid { axes })
    }
}

/// The values of one token: a range `A..B` / `A..=B` (inclusive, counts only) or one value.
fn parse_values(axis: Axis, text: &str) -> Result<Vec<Value>, String> {
    let text = text.trim();
    if text.is_empty() {
        return Err(format!("'{axis}' has no value"));
    }
    let values = if let Some((a, b)) = text.split_once("..") {
        if !axis.is_count() {
            return Err(format!(
                "'{axis}' takes a list of names, not the range '{text}'"
            ));
        }
        let b = b.strip_prefix('=').unwrap_or(b);
        let parse = |x: &str| {
            x.trim()
                .parse::<usize>()
                .map_err(|_| format!("'{text}' is not a range of whole numbers"))
        };
        let (a, b) = (parse(a)?, parse(b)?);
        if b < a {
            return Err(format!("the range {a}..{b} is empty"));
        }
        (a..=b).map(Value::Count).collect()
    } else {
        vec![axis.parse_value(text)?]
    };
    if axis == Axis::Levels && values.contains(&Value::Count(0)) {
        return Err("levels start at 1 (level 1 is the whole frame)".into());
    }
    Ok(values)
}

/// One grid point: its folder name, group, overrides and full config.
#[derive(Clone, Debug, PartialEq)]
pub struct Point {
    /// Folder name, e.g. `na1-ng3`.
    pub name: String,
    /// Label of the group it belongs to, e.g. `na+ng`.
    pub group: String,
    /// The axis values set on the base config.
    pub overrides: Vec<(Axis, Value)>,
    /// Base config with the overrides applied.
    pub config: Config,
    /// Why the point's config differs from its overrides' face value, if it does.
    pub note: Option<String>,
}

/// Why a sweep cannot run.
#[derive(Debug, thiserror::Error)]
pub enum SweepError {
    /// A bad `--axes`.
    #[error(transparent)]
    Axes(#[from] AxesParseError),
    /// No `--axes` at all.
    #[error("a sweep needs at least one --axes group, e.g. --axes na=0..3,ng=0..3")]
    NoAxes,
    /// `--point` beyond the plan.
    #[error(
        "--point {point} does not exist: these axes give {points} points; `gamap sweep --count-points` with the same axes prints how many"
    )]
    NoSuchPoint {
        /// The point asked for, 1-based.
        point: usize,
        /// Points in the plan.
        points: usize,
    },
    /// A point that cannot be run as asked.
    #[error("sweep point {point}: {reason}")]
    BadPoint {
        /// The point.
        point: String,
        /// What is wrong and what to do.
        reason: String,
    },
    /// The folder holds a sweep of another base config.
    #[error(
        "{folder} holds a sweep made with a different base configuration (hash {old}, now {new}); use a new --out folder, or pass the config in {folder}/base.toml to resume it"
    )]
    BaseChanged {
        /// Sweep folder.
        folder: PathBuf,
        /// Hash of the saved base.
        old: String,
        /// Hash of this run's base.
        new: String,
    },
    /// A point folder holds results of another config.
    #[error(
        "{folder} was run with a different configuration (hash {old}, now {new}); use a new --out folder or delete that point folder to rerun it"
    )]
    PointChanged {
        /// Point folder.
        folder: PathBuf,
        /// Hash of its saved config.
        old: String,
        /// Hash of the point's config now.
        new: String,
    },
    /// The folder holds a sweep over another split.
    #[error(
        "{folder} holds a sweep over split '{old}', not '{new}'; use a new --out folder for another split"
    )]
    SplitChanged {
        /// Sweep folder.
        folder: PathBuf,
        /// Split of the saved index.
        old: String,
        /// Split of this run.
        new: String,
    },
    /// A `--reuse` folder that is not an eval folder.
    #[error(
        "--reuse {0} is not an eval folder (it has no config.toml); pass a folder `gamap eval --out` or `gamap sweep` wrote"
    )]
    BadReuse(PathBuf),
    /// A saved file cannot be read.
    #[error(
        "cannot use {path}: {message}; delete it if it is damaged (results in episodes.jsonl are kept)"
    )]
    Saved {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// Writing failed.
    #[error("cannot write {path}: {source}; check the output folder and free space")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// The harness failed.
    #[error(transparent)]
    Harness(#[from] HarnessError),
    /// A point's result folder failed.
    #[error(transparent)]
    Folder(#[from] FolderError),
    /// A results file failed.
    #[error(transparent)]
    Results(#[from] ResultsError),
    /// The split cannot be loaded.
    #[error(transparent)]
    Split(#[from] gamap_sim::episode::EpisodeError),
    /// The episodes or their scenes cannot be loaded (the sentence says why).
    #[error("{0}")]
    Episodes(String),
    /// Some episodes failed (they were reported as they happened).
    #[error("{0} episodes failed; rerun the same command to retry them")]
    EpisodesFailed(usize),
}

/// The folder name of a point with these overrides.
fn point_name(overrides: &[(Axis, Value)]) -> String {
    overrides
        .iter()
        .map(|(axis, value)| {
            if axis.is_count() {
                format!("{}{}", axis.short(), value.label())
            } else {
                format!("{}_{}", axis.short(), value.label())
            }
        })
        .collect::<Vec<_>>()
        .join("-")
}

/// `base` with `overrides` applied, checked; the note says when the config is not the
/// overrides' face value (GAMap with `N_a = N_g = 0` runs nearest-frontier exploration).
pub fn apply(
    base: &Config,
    overrides: &[(Axis, Value)],
) -> Result<(Config, Option<String>), SweepError> {
    let name = point_name(overrides);
    let bad = |reason: String| SweepError::BadPoint {
        point: name.clone(),
        reason,
    };
    let mut config = base.clone();
    for (axis, value) in overrides {
        match (axis, value) {
            (Axis::Na, Value::Count(n)) => config.attributes.affordances = *n,
            (Axis::Ng, Value::Count(n)) => config.attributes.geometric = *n,
            (Axis::Levels, Value::Count(n)) => config.perception.levels = *n,
            (Axis::LevelAggregation, Value::Aggregation(a)) => {
                config.perception.level_aggregation = *a;
            }
            (Axis::Fusion, Value::Fusion(f)) => config.mapping.fusion = *f,
            (Axis::Scorer, Value::Scorer(s)) => config.perception.scorer = *s,
            (Axis::Guidance, Value::Method(m)) => config.policy.method = *m,
            (axis, value) => {
                return Err(bad(format!(
                    "'{}' is not a value of axis '{axis}'",
                    value.label()
                )));
            }
        }
    }
    if config.perception.levels == 0 {
        return Err(bad("levels start at 1 (level 1 is the whole frame)".into()));
    }
    config.validate().map_err(|e| bad(e.to_string()))?;
    let (na, ng) = (config.attributes.affordances, config.attributes.geometric);
    if config.attributes.source == AttributeSource::Curated {
        for category in Category::GOALS {
            let (aff, geo) = curated_lists(category);
            for (what, have, want) in [("N_a", aff.len(), na), ("N_g", geo.len(), ng)] {
                if want > have {
                    return Err(bad(format!(
                        "{what} = {want} but the curated list of '{}' has {have}; sweep {what} within 0..{have} or set [attributes] source = \"llm\" in the base config",
                        category.name()
                    )));
                }
            }
        }
    }
    let mut notes: Vec<&str> = Vec::new();
    if config.policy.method.needs().ga_scorers && na + ng == 0 {
        // No channel means no GA score on any frontier, and GAMap's policy then ranks frontiers
        // by distance alone: exactly nearest-frontier exploration, so run that explicitly.
        config.policy.method = Method::NearestFrontier;
        notes.push(
            "N_a = N_g = 0 leaves GAMap no attribute channel, so this point runs nearest-frontier exploration (GAMap's policy without GA scores)",
        );
    }
    let sets_scorer = overrides.iter().any(|(a, _)| *a == Axis::Scorer);
    if sets_scorer && config.perception.backend == PerceptionBackend::Oracle {
        notes.push("the oracle perception backend has no scorer, so the scorer setting changes nothing; sweep it with --perception clip");
    }
    let note = (!notes.is_empty()).then(|| notes.join("; "));
    Ok((config, note))
}

/// The points of every group, in order; a point named twice (the same overrides in two groups)
/// is kept once, in its first group.
pub fn plan(base: &Config, grids: &[Grid]) -> Result<Vec<Point>, SweepError> {
    if grids.is_empty() {
        return Err(SweepError::NoAxes);
    }
    let mut points = Vec::new();
    let mut seen = HashSet::new();
    for grid in grids {
        for overrides in grid.combinations() {
            let name = point_name(&overrides);
            if !seen.insert(name.clone()) {
                continue;
            }
            let (config, note) = apply(base, &overrides)?;
            points.push(Point {
                name,
                group: grid.label(),
                overrides,
                config,
                note,
            });
        }
    }
    Ok(points)
}

/// `point.json`: what a point folder is, so the index can be rebuilt from the folders alone.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
struct PointFile {
    name: String,
    group: String,
    overrides: BTreeMap<String, serde_json::Value>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    note: Option<String>,
}

impl PointFile {
    fn of(point: &Point) -> Self {
        Self {
            name: point.name.clone(),
            group: point.group.clone(),
            overrides: point
                .overrides
                .iter()
                .map(|(a, v)| (a.name().to_string(), v.to_json()))
                .collect(),
            note: point.note.clone(),
        }
    }
}

/// One point of the index.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct IndexEntry {
    /// Folder name.
    pub name: String,
    /// Group label (`na+ng`, `levels`).
    pub group: String,
    /// The axis values the point sets (`{"na": 1, "ng": 3}`).
    pub overrides: BTreeMap<String, serde_json::Value>,
    /// Method actually run.
    pub method: String,
    /// Hash of the point's config.
    pub config_hash: String,
    /// N_a of the point's config.
    pub na: usize,
    /// N_g of the point's config.
    pub ng: usize,
    /// L of the point's config.
    pub levels: usize,
    /// Level aggregation of the point's config.
    pub level_aggregation: LevelAggregation,
    /// Temporal fusion of the point's config.
    pub fusion: TemporalFusion,
    /// Scorer of the point's config.
    pub scorer: ScorerKind,
    /// Episodes recorded.
    pub n: usize,
    /// Success rate with its Wilson interval.
    pub sr: Rate,
    /// SPL with its t interval.
    pub spl: MeanInterval,
    /// SoftSPL with its t interval.
    pub soft_spl: MeanInterval,
    /// Distance to success, metres.
    pub dts: MeanInterval,
    /// Perception time per frame, ms: the mean over episodes of each episode's mean, with a t
    /// interval; `None` when no record has it.
    pub perception_ms: Option<MeanInterval>,
    /// Whole-step time per frame, ms, likewise.
    pub step_ms: Option<MeanInterval>,
    /// Mean wall time of an episode, seconds.
    pub seconds_per_episode: f64,
    /// Failure types.
    pub failures: FailureBreakdown,
    /// Why the config is not the overrides' face value, if it is not.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub note: Option<String>,
    /// The point against the sweep's default point (the base config), episode by episode:
    /// A = the default, B = this point. Absent for the default itself, or with no default point.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub vs_default: Option<PairedComparison>,
    /// The same on the held-out sofa's episodes only.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub vs_default_sofa: Option<PairedComparison>,
}

/// Pairs every point with the point of the base config (`base_hash`), if the sweep has one:
/// exact McNemar on success and the paired t test on SPL, all episodes and the held-out sofa's
/// apart. `records[i]` are the records of `points[i]`.
fn pair_with_default(points: &mut [IndexEntry], records: &[Vec<EpisodeRecord>], base_hash: &str) {
    let Some(default) = points.iter().position(|p| p.config_hash == base_hash) else {
        return;
    };
    let base = records[default].clone();
    let sofa = Category::Sofa.name();
    for (i, (point, mine)) in points.iter_mut().zip(records).enumerate() {
        if i == default {
            continue;
        }
        let all = compare(&base, mine, |_| true);
        let held_out = compare(&base, mine, |r| r.category == sofa);
        point.vs_default = (all.pairs > 0).then_some(all);
        point.vs_default_sofa = (held_out.pairs > 0).then_some(held_out);
    }
}

/// `sweep.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SweepIndex {
    /// Split the episodes came from.
    pub split: String,
    /// Hash of `base.toml`.
    pub base_config_hash: String,
    /// Confidence level of the intervals.
    pub confidence: f64,
    /// Group labels, in order of first appearance.
    pub groups: Vec<String>,
    /// One entry per point folder.
    pub points: Vec<IndexEntry>,
}

fn timing_interval(
    records: &[&EpisodeRecord],
    f: fn(&EpisodeRecord) -> Option<f64>,
) -> Option<MeanInterval> {
    let values: Vec<f64> = records.iter().filter_map(|r| f(r)).collect();
    (!values.is_empty()).then(|| MeanInterval::new(&values, 0.0, f64::INFINITY))
}

/// The index entry of one point from its config and its folder's records (only those of its
/// config hash count).
fn index_entry(
    name: &str,
    group: &str,
    overrides: BTreeMap<String, serde_json::Value>,
    note: Option<String>,
    config: &Config,
    records: &[EpisodeRecord],
) -> IndexEntry {
    let hash = config.hash();
    let mine: Vec<EpisodeRecord> = records
        .iter()
        .filter(|r| r.config_hash == hash)
        .cloned()
        .collect();
    let refs: Vec<&EpisodeRecord> = mine.iter().collect();
    let summary = summarize(&mine);
    let method = summary.methods.into_iter().next();
    let n = mine.len();
    let empty = || MeanInterval::new(&[], 0.0, 1.0);
    let (sr, spl, soft_spl, dts, failures) = match method {
        Some(m) => (m.sr, m.spl, m.soft_spl, m.dts, m.failures),
        None => (Rate::new(0, 0), empty(), empty(), empty(), no_failures()),
    };
    IndexEntry {
        name: name.to_string(),
        group: group.to_string(),
        overrides,
        method: config.policy.method.name().to_string(),
        config_hash: hash,
        na: config.attributes.affordances,
        ng: config.attributes.geometric,
        levels: config.perception.levels,
        level_aggregation: config.perception.level_aggregation,
        fusion: config.mapping.fusion,
        scorer: config.perception.scorer,
        n,
        sr,
        spl,
        soft_spl,
        dts,
        perception_ms: timing_interval(&refs, |r| r.perception_ms_mean),
        step_ms: timing_interval(&refs, |r| r.step_ms_mean),
        seconds_per_episode: if n == 0 {
            0.0
        } else {
            mine.iter().map(|r| r.seconds).sum::<f64>() / n as f64
        },
        failures,
        note,
        vs_default: None,
        vs_default_sofa: None,
    }
}

/// The serde name of a unit enum value (`max`, `average`, `patch`).
fn serde_name<T: Serialize>(v: &T) -> String {
    serde_json::to_value(v)
        .ok()
        .and_then(|v| v.as_str().map(str::to_string))
        .unwrap_or_default()
}

fn no_failures() -> FailureBreakdown {
    use crate::summary::FailureCount;
    let zero = || FailureCount {
        count: 0,
        percent: 0.0,
    };
    FailureBreakdown {
        detection: zero(),
        planning: zero(),
        exploration: zero(),
        unclassified: zero(),
    }
}

impl SweepIndex {
    /// A Markdown table: one row per point with SR, SPL (95 % intervals), time per frame and
    /// failure counts.
    pub fn to_markdown(&self) -> String {
        let mut out = String::from(
            "| point | group | method | N | SR % [95% CI] | SPL % [95% CI] | perception ms/frame | step ms/frame | det / plan / expl / unclass. |\n|---|---|---|---|---|---|---|---|---|\n",
        );
        let ci = |m: &MeanInterval, scale: f64| match (m.low, m.high) {
            (Some(l), Some(h)) => {
                format!("{:.1} [{:.1}, {:.1}]", scale * m.mean, scale * l, scale * h)
            }
            _ => format!("{:.1} [n/a]", scale * m.mean),
        };
        let ms = |m: &Option<MeanInterval>| m.as_ref().map_or("-".into(), |m| ci(m, 1.0));
        for p in &self.points {
            let f = &p.failures;
            out.push_str(&format!(
                "| {} | {} | {} | {} | {:.1} [{:.1}, {:.1}] | {} | {} | {} | {} / {} / {} / {} |\n",
                p.name,
                p.group,
                p.method,
                p.n,
                100.0 * p.sr.value,
                100.0 * p.sr.low,
                100.0 * p.sr.high,
                ci(&p.spl, 100.0),
                ms(&p.perception_ms),
                ms(&p.step_ms),
                f.detection.count,
                f.planning.count,
                f.exploration.count,
                f.unclassified.count
            ));
        }
        if self.points.iter().any(|p| p.vs_default.is_some()) {
            out.push_str(
                "\nAgainst the default point, episode by episode (exact McNemar on success, paired t on SPL):\n\n| point | pairs | only point / only default | McNemar p | SPL point − default, points [95% CI] | paired t p | sofa: only point / only default, p |\n|---|---|---|---|---|---|---|\n",
            );
            for p in &self.points {
                let Some(c) = &p.vs_default else { continue };
                let d = &c.spl_difference;
                let sofa = p.vs_default_sofa.as_ref().map_or("-".into(), |s| {
                    format!("{} / {}, {}", s.only_b, s.only_a, format_p(s.mcnemar_p))
                });
                out.push_str(&format!(
                    "| {} | {} | {} / {} | {} | {} | {} | {sofa} |\n",
                    p.name,
                    c.pairs,
                    c.only_b,
                    c.only_a,
                    format_p(c.mcnemar_p),
                    ci(d, 100.0),
                    c.spl_p.map_or("-".into(), format_p),
                ));
            }
        }
        out
    }

    /// The index as CSV: a header and one row per point; missing numbers are empty cells.
    pub fn to_csv(&self) -> String {
        let mut out = String::from(
            "name,group,method,config_hash,na,ng,levels,level_aggregation,fusion,scorer,n,successes,sr,sr_low,sr_high,spl,spl_low,spl_high,soft_spl,dts,perception_ms,perception_ms_low,perception_ms_high,step_ms,step_ms_low,step_ms_high,seconds_per_episode,detection,planning,exploration,unclassified,vs_default_pairs,vs_default_only_point,vs_default_only_default,vs_default_mcnemar_p,vs_default_spl_diff,vs_default_spl_diff_low,vs_default_spl_diff_high,vs_default_spl_p,sofa_pairs,sofa_only_point,sofa_only_default,sofa_mcnemar_p\n",
        );
        let opt = |v: Option<f64>| v.map_or(String::new(), |v| format!("{v}"));
        let timing = |m: &Option<MeanInterval>| match m {
            Some(m) => [Some(m.mean), m.low, m.high].map(opt),
            None => [String::new(), String::new(), String::new()],
        };
        for p in &self.points {
            let [pm, pl, ph] = timing(&p.perception_ms);
            let [sm, sl, sh] = timing(&p.step_ms);
            let row = [
                p.name.clone(),
                p.group.clone(),
                p.method.clone(),
                p.config_hash.clone(),
                p.na.to_string(),
                p.ng.to_string(),
                p.levels.to_string(),
                serde_name(&p.level_aggregation),
                serde_name(&p.fusion),
                serde_name(&p.scorer),
                p.n.to_string(),
                p.sr.successes.to_string(),
                format!("{}", p.sr.value),
                format!("{}", p.sr.low),
                format!("{}", p.sr.high),
                format!("{}", p.spl.mean),
                opt(p.spl.low),
                opt(p.spl.high),
                format!("{}", p.soft_spl.mean),
                format!("{}", p.dts.mean),
                pm,
                pl,
                ph,
                sm,
                sl,
                sh,
                format!("{}", p.seconds_per_episode),
                p.failures.detection.count.to_string(),
                p.failures.planning.count.to_string(),
                p.failures.exploration.count.to_string(),
                p.failures.unclassified.count.to_string(),
            ];
            let paired = |c: &Option<PairedComparison>, full: bool| -> Vec<String> {
                match c {
                    Some(c) if full => vec![
                        c.pairs.to_string(),
                        c.only_b.to_string(),
                        c.only_a.to_string(),
                        format!("{}", c.mcnemar_p),
                        format!("{}", c.spl_difference.mean),
                        opt(c.spl_difference.low),
                        opt(c.spl_difference.high),
                        opt(c.spl_p),
                    ],
                    Some(c) => vec![
                        c.pairs.to_string(),
                        c.only_b.to_string(),
                        c.only_a.to_string(),
                        format!("{}", c.mcnemar_p),
                    ],
                    None => vec![String::new(); if full { 8 } else { 4 }],
                }
            };
            let mut row = row.to_vec();
            row.extend(paired(&p.vs_default, true));
            row.extend(paired(&p.vs_default_sofa, false));
            out.push_str(&row.join(","));
            out.push('\n');
        }
        out
    }
}

/// How to run a sweep.
#[derive(Clone, Copy, Debug)]
pub struct SweepOptions<'a> {
    /// The episodes' name (recorded in the index; a folder keeps one split): the split as given,
    /// or for scene files `files-<episodes file>`.
    pub split: &'a str,
    /// Worker threads per point.
    pub jobs: usize,
    /// Progress line of each point's run.
    pub progress: Progress,
    /// Eval folders (of the same split) whose records a point of the same config takes
    /// instead of running them again.
    pub reuse: &'a [PathBuf],
    /// Run only this point (0-based, in plan order), e.g. one array task of a cluster job per
    /// point; `None` runs them all (and, after points run apart, finds them done).
    pub only_point: Option<usize>,
}

/// What one point's run did.
#[derive(Clone, Debug)]
pub struct PointRun {
    /// The harness's report; episodes taken from another run count as run now.
    pub report: RunReport,
    /// How many of the records run now were taken from `reused_from`.
    pub reused: usize,
    /// The earlier point or `--reuse` folder of the same config they came from.
    pub reused_from: Option<String>,
}

/// Records already made, per config hash: where they came from, and each by episode id.
type MadeRecords = HashMap<String, (String, HashMap<String, EpisodeRecord>)>;

/// Adds the records of `config_hash` in `dir` to `made` (keeping records already there).
fn remember_records(
    made: &mut MadeRecords,
    config_hash: &str,
    source: &str,
    dir: &Path,
) -> Result<(), SweepError> {
    let records = read_records(&dir.join(EPISODES_FILE))?.records;
    let (_, by_episode) = made
        .entry(config_hash.to_string())
        .or_insert_with(|| (source.to_string(), HashMap::new()));
    for r in records.into_iter().filter(|r| r.config_hash == config_hash) {
        by_episode.entry(r.episode_id.clone()).or_insert(r);
    }
    Ok(())
}

/// What a sweep did.
#[derive(Clone, Debug)]
pub struct SweepReport {
    /// Each point's run, in plan order.
    pub runs: Vec<(String, RunReport)>,
    /// The index written to `sweep.json` / `sweep.csv`.
    pub index: SweepIndex,
}

impl SweepReport {
    /// Whether every point has every episode recorded.
    pub fn is_complete(&self) -> bool {
        self.runs.iter().all(|(_, r)| r.is_complete())
    }
}

fn read_config(path: &Path) -> Result<Config, SweepError> {
    Config::load(path).map_err(|e| SweepError::Saved {
        path: path.to_path_buf(),
        message: e.to_string(),
    })
}

fn write(path: &Path, bytes: &[u8]) -> Result<(), SweepError> {
    write_atomic(path, bytes).map_err(|source| SweepError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// Refuses a folder that holds a sweep of another base config, split, or point config, before
/// anything is written.
fn check_folder(
    base: &Config,
    points: &[Point],
    out: &Path,
    split: &str,
) -> Result<(), SweepError> {
    let base_path = out.join(BASE_TOML);
    if base_path.is_file() {
        let old = read_config(&base_path)?.hash();
        if old != base.hash() {
            return Err(SweepError::BaseChanged {
                folder: out.to_path_buf(),
                old,
                new: base.hash(),
            });
        }
    }
    let index_path = out.join(SWEEP_JSON);
    if index_path.is_file() {
        let old = read_index(out)?;
        if old.split != split {
            return Err(SweepError::SplitChanged {
                folder: out.to_path_buf(),
                old: old.split,
                new: split.to_string(),
            });
        }
    }
    for point in points {
        let dir = out.join(&point.name);
        let path = dir.join(CONFIG_TOML);
        if path.is_file() {
            let old = read_config(&path)?.hash();
            if old != point.config.hash() {
                return Err(SweepError::PointChanged {
                    folder: dir,
                    old,
                    new: point.config.hash(),
                });
            }
        }
    }
    Ok(())
}

/// Reads `OUT/sweep.json`.
fn read_index(out: &Path) -> Result<SweepIndex, SweepError> {
    let path = out.join(SWEEP_JSON);
    let saved = |message: String| SweepError::Saved {
        path: path.clone(),
        message,
    };
    let text = std::fs::read_to_string(&path).map_err(|e| saved(e.to_string()))?;
    serde_json::from_str(&text).map_err(|e| saved(e.to_string()))
}

/// Rebuilds the index from the point folders of `out`, in the order they were first run: the
/// points of the saved index, then the points of `current` that have a folder, in plan order,
/// then any other point folder by name.
fn build_index(
    out: &Path,
    split: &str,
    base: &Config,
    current: &[Point],
) -> Result<SweepIndex, SweepError> {
    let mut names: Vec<String> = Vec::new();
    if out.join(SWEEP_JSON).is_file() {
        names.extend(
            read_index(out)?
                .points
                .into_iter()
                .map(|p| p.name)
                .filter(|n| out.join(n).join(POINT_JSON).is_file()),
        );
    }
    for p in current {
        // A point not started yet has no folder (the index is written after every point).
        if !names.contains(&p.name) && out.join(&p.name).join(POINT_JSON).is_file() {
            names.push(p.name.clone());
        }
    }
    let mut others = Vec::new();
    let entries = std::fs::read_dir(out).map_err(|source| SweepError::Io {
        path: out.to_path_buf(),
        source,
    })?;
    for entry in entries.flatten() {
        let name = entry.file_name().to_string_lossy().into_owned();
        if entry.path().join(POINT_JSON).is_file() && !names.contains(&name) {
            others.push(name);
        }
    }
    others.sort();
    names.extend(others);
    let mut groups: Vec<String> = Vec::new();
    let mut points = Vec::new();
    let mut point_records = Vec::new();
    for name in names {
        let dir = out.join(&name);
        let point_path = dir.join(POINT_JSON);
        let saved = |message: String| SweepError::Saved {
            path: point_path.clone(),
            message,
        };
        let text = std::fs::read_to_string(&point_path).map_err(|e| saved(e.to_string()))?;
        let file: PointFile = serde_json::from_str(&text).map_err(|e| saved(e.to_string()))?;
        let config = read_config(&dir.join(CONFIG_TOML))?;
        let records = read_records(&dir.join(EPISODES_FILE))?.records;
        if !groups.contains(&file.group) {
            groups.push(file.group.clone());
        }
        points.push(index_entry(
            &file.name,
            &file.group,
            file.overrides,
            file.note,
            &config,
            &records,
        ));
        let hash = config.hash();
        point_records.push(
            records
                .into_iter()
                .filter(|r| r.config_hash == hash)
                .collect::<Vec<_>>(),
        );
    }
    pair_with_default(&mut points, &point_records, &base.hash());
    Ok(SweepIndex {
        split: split.to_string(),
        base_config_hash: base.hash(),
        confidence: CONFIDENCE,
        groups,
        points,
    })
}

/// Runs every point over `episodes` into `out/<point>/`, resuming what is there and taking the
/// records of a config already run (an earlier point, `options.reuse`); writes each point's
/// summary, and the sweep index after every point. `on_point` hears of each finished point.
///
/// An episode that fails is reported in its point's [`RunReport`] and retried by the next run;
/// the sweep goes on with the other points.
pub fn run_sweep<F>(
    base: &Config,
    points: &[Point],
    set: &EpisodeSet,
    episodes: &[Episode],
    out: &Path,
    options: &SweepOptions<'_>,
    mut on_point: F,
) -> Result<SweepReport, SweepError>
where
    F: FnMut(usize, &Point, &PointRun),
{
    check_folder(base, points, out, options.split)?;
    let mut made = MadeRecords::new();
    for dir in options.reuse {
        let hash = read_config(&dir.join(CONFIG_TOML))?.hash();
        remember_records(&mut made, &hash, &dir.display().to_string(), dir)?;
    }
    std::fs::create_dir_all(out).map_err(|source| SweepError::Io {
        path: out.to_path_buf(),
        source,
    })?;
    write(&out.join(BASE_TOML), base.to_toml().as_bytes())?;
    let mut runs = Vec::new();
    let mut index = None;
    if let Some(k) = options.only_point
        && k >= points.len()
    {
        return Err(SweepError::NoSuchPoint {
            point: k + 1,
            points: points.len(),
        });
    }
    for (i, point) in points.iter().enumerate() {
        if options.only_point.is_some_and(|k| k != i) {
            continue;
        }
        let dir = out.join(&point.name);
        // The point file first, so that an interrupted point is still found by the index.
        std::fs::create_dir_all(&dir).map_err(|source| SweepError::Io {
            path: dir.clone(),
            source,
        })?;
        let file = serde_json::to_string_pretty(&PointFile::of(point))
            .expect("point files always serialise");
        write(&dir.join(POINT_JSON), file.as_bytes())?;
        let folder_options = FolderOptions {
            shard: None,
            jobs: options.jobs,
            progress: options.progress,
        };
        let hash = point.config.hash();
        let known = made.get(&hash);
        let reused = AtomicUsize::new(0);
        let FolderRun { report, .. } =
            run_folder(&point.config, episodes, &dir, &folder_options, |episode| {
                let same = known
                    .and_then(|(_, by_episode)| by_episode.get(&episode.episode_id))
                    // The same id in another split would be another episode.
                    .filter(|r| {
                        r.scene_id == episode.scene_id
                            && episode.category().is_ok_and(|c| c.name() == r.category)
                    });
                if let Some(record) = same {
                    reused.fetch_add(1, Ordering::Relaxed);
                    return Ok(record.clone());
                }
                run_episode(&point.config, set, episode, None).map(|run| run.record)
            })?;
        let reused = reused.into_inner();
        let run = PointRun {
            reused_from: (reused > 0).then(|| known.map(|k| k.0.clone())).flatten(),
            reused,
            report,
        };
        remember_records(&mut made, &hash, &point.name, &dir)?;
        // After every point, so that a long sweep stopped part way has an index of what it did.
        index = Some(write_index(out, options.split, base, points)?);
        on_point(i, point, &run);
        runs.push((point.name.clone(), run.report));
    }
    // The last point's index is the sweep's; with no point, the index of what the folder holds.
    let index = match index {
        Some(index) => index,
        None => write_index(out, options.split, base, points)?,
    };
    Ok(SweepReport { runs, index })
}

/// Builds the index of `out` (see [`build_index`]) and writes `sweep.json` and `sweep.csv`.
fn write_index(
    out: &Path,
    split: &str,
    base: &Config,
    points: &[Point],
) -> Result<SweepIndex, SweepError> {
    let index = build_index(out, split, base, points)?;
    let json = serde_json::to_string_pretty(&index).expect("the index always serialises");
    write(&out.join(SWEEP_JSON), json.as_bytes())?;
    write(&out.join(SWEEP_CSV), index.to_csv().as_bytes())?;
    Ok(index)
}

/// `gamap sweep`: parses the `--axes` groups, runs the sweep over the first `limit` episodes of
/// the set `load_episodes` gives (a built-in split, or scene files: `options.split` names it in
/// the index) into `out`, printing one line per point and the index table. The episodes are
/// loaded only once the folder is known to hold this sweep.
pub fn cli(
    base: &Config,
    axes: &[String],
    out: &Path,
    limit: Option<usize>,
    count_points: bool,
    options: &SweepOptions<'_>,
    load_episodes: impl FnOnce() -> Result<EpisodeSet, SweepError>,
) -> Result<(), SweepError> {
    let split = options.split;
    let grids = axes
        .iter()
        .map(|a| a.parse::<Grid>())
        .collect::<Result<Vec<_>, _>>()?;
    let points = plan(base, &grids)?;
    if count_points {
        println!("{}", points.len());
        return Ok(());
    }
    // Refuse a mismatched folder before loading anything.
    check_folder(base, &points, out, split)?;
    let set = load_episodes()?;
    let episodes: Vec<Episode> = set
        .episodes
        .iter()
        .take(limit.unwrap_or(usize::MAX))
        .cloned()
        .collect();
    for dir in options.reuse {
        if !dir.join(CONFIG_TOML).is_file() {
            return Err(SweepError::BadReuse(dir.clone()));
        }
    }
    let total = points.len();
    let report = run_sweep(
        base,
        &points,
        &set,
        &episodes,
        out,
        options,
        |i, point, point_run| {
            let run = &point_run.report;
            for failure in &run.failed {
                eprintln!(
                    "point {}: episode {} failed: {}",
                    point.name, failure.episode_id, failure.error
                );
            }
            let note = point
                .note
                .as_deref()
                .map(|n| format!("\n    note: {n}"))
                .unwrap_or_default();
            let reused = point_run
                .reused_from
                .as_deref()
                .map(|from| {
                    format!(
                        " ({} of them taken from {from}, the same config)",
                        point_run.reused
                    )
                })
                .unwrap_or_default();
            println!(
                "[{}/{total}] {}: {} episodes, {} run now{reused}, {} already done, {} failed, {:.1} s{note}",
                i + 1,
                point.name,
                run.total,
                run.completed,
                run.skipped,
                run.failed.len(),
                run.seconds
            );
        },
    )?;
    println!();
    println!("{}", report.index.to_markdown());
    println!(
        "index: {} and {}",
        out.join(SWEEP_JSON).display(),
        out.join(SWEEP_CSV).display()
    );
    let failed: usize = report.runs.iter().map(|(_, r)| r.failed.len()).sum();
    if failed > 0 {
        return Err(SweepError::EpisodesFailed(failed));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::failure::FailureType;
    use crate::results::tests::record;

    fn grid(s: &str) -> Grid {
        s.parse().unwrap_or_else(|e| panic!("{s}: {e}"))
    }

    fn names(points: &[Point]) -> Vec<&str> {
        points.iter().map(|p| p.name.as_str()).collect()
    }

    #[test]
    fn ranges_are_inclusive_and_groups_are_products() {
        let g = grid("na=0..3,ng=0..3");
        assert_eq!(g.label(), "na+ng");
        let combos = g.combinations();
        assert_eq!(combos.len(), 16);
        // The first axis varies slowest.
        assert_eq!(point_name(&combos[0]), "na0-ng0");
        assert_eq!(point_name(&combos[1]), "na0-ng1");
        assert_eq!(point_name(&combos[4]), "na1-ng0");
        assert_eq!(point_name(&combos[15]), "na3-ng3");
        let l = grid("L=1..=4");
        assert_eq!(
            l.axes()[0],
            (Axis::Levels, (1..=4).map(Value::Count).collect())
        );
        // A bare token continues the axis before it; names and aliases are case-blind.
        let g = grid("fusion=max,Average,replace,scorer=patch,gradient,method=cow");
        assert_eq!(g.combinations().len(), 3 * 2);
        assert_eq!(
            point_name(&g.combinations()[5]),
            "fusion_replacement-scorer_gradient-guidance_categorical"
        );
        assert_eq!(point_name(&grid("agg=max").combinations()[0]), "agg_max");
        assert_eq!(grid("na=0,2,3").axes()[0].1.len(), 3);
    }

    #[test]
    fn bad_axes_are_one_sentence_naming_the_problem() {
        for (bad, why) in [
            ("na=0..x", "'0..x' is not a range of whole numbers"),
            ("foo=1", "'foo' is not an axis"),
            (
                "fusion=maxx",
                "unknown temporal fusion 'maxx': use one of max, average (avg, mean), replacement (replace)",
            ),
            ("na=3..1", "the range 3..1 is empty"),
            ("na=1,na=2", "axis 'na' appears twice"),
            ("na=1,1", "value 1 of 'na' is listed twice"),
            ("max,na=1", "'max' comes before any AXIS="),
            ("levels=0..2", "levels start at 1"),
            ("fusion=max..average", "takes a list of names"),
            ("na=", "'na' has no value"),
            ("na=1,,ng=2", "empty entry"),
            (
                "guidance=teleport",
                "unknown method 'teleport': use one of gamap",
            ),
        ] {
            let err = bad.parse::<Grid>().unwrap_err().to_string();
            assert!(err.contains(why), "{bad}: {err}");
            assert!(
                err.starts_with(&format!("invalid --axes '{bad}': ")),
                "{err}"
            );
            assert!(err.contains("e.g. --axes na=0..3,ng=0..3"), "{err}");
            assert!(!err.contains('\n'), "{err}");
        }
    }

    #[test]
    fn overrides_set_exactly_their_fields() {
        // CLIP perception, so the scorer override is meaningful (plan loads no model).
        let mut base = Config::default();
        base.perception.backend = PerceptionBackend::Clip;
        let g = grid(
            "na=2,ng=1,levels=4,agg=max,fusion=replacement,scorer=gradient,guidance=categorical",
        );
        let points = plan(&base, &[g]).unwrap();
        assert_eq!(points.len(), 1);
        let p = &points[0];
        let mut want = base.clone();
        want.attributes.affordances = 2;
        want.attributes.geometric = 1;
        want.perception.levels = 4;
        want.perception.level_aggregation = LevelAggregation::Max;
        want.mapping.fusion = TemporalFusion::Replacement;
        want.perception.scorer = ScorerKind::Gradient;
        want.policy.method = Method::Categorical;
        assert_eq!(p.config, want);
        assert_eq!(p.note, None);
        assert_eq!(
            p.name,
            "na2-ng1-levels4-agg_max-fusion_replacement-scorer_gradient-guidance_categorical"
        );
    }

    #[test]
    fn gamap_without_attributes_runs_nearest_frontier_explicitly() {
        let base = Config::default();
        let points = plan(&base, &[grid("na=0..1,ng=0")]).unwrap();
        assert_eq!(names(&points), ["na0-ng0", "na1-ng0"]);
        assert_eq!(points[0].config.policy.method, Method::NearestFrontier);
        assert!(
            points[0]
                .note
                .as_deref()
                .unwrap()
                .contains("nearest-frontier")
        );
        assert_eq!(
            (
                points[0].config.attributes.affordances,
                points[0].config.attributes.geometric
            ),
            (0, 0)
        );
        assert_eq!(points[1].config.policy.method, Method::Gamap);
        assert_eq!(points[1].note, None);
        let mut oracle = base.clone();
        oracle.perception.backend = PerceptionBackend::Oracle;
        let both = plan(&oracle, &[grid("na=0,ng=0,scorer=gradient")]).unwrap();
        let note = both[0].note.as_deref().unwrap();
        assert!(
            note.contains("nearest-frontier") && note.contains("has no scorer"),
            "{note}"
        );
        // Categorical guidance reads no attributes: unchanged, no note.
        let cat = plan(&base, &[grid("guidance=categorical,na=0,ng=0")]).unwrap();
        assert_eq!(cat[0].config.policy.method, Method::Categorical);
        assert_eq!(cat[0].note, None);
    }

    #[test]
    fn points_are_paired_with_the_default_point_episode_by_episode() {
        let base = Config::default();
        let mut other = base.clone();
        other.perception.levels = 1;
        let (bh, oh) = (base.hash(), other.hash());
        let rec = |id: &str, hash: &str, success: bool, spl: f64, category: &str| {
            let mut r = record(id, hash, success);
            r.metrics.spl = spl;
            r.category = category.into();
            r
        };
        // The default solves e1, e2, s1; the point e1, e3, s2 (s* are sofas).
        let default = vec![
            rec("e1", &bh, true, 0.8, "chair"),
            rec("e2", &bh, true, 0.6, "bed"),
            rec("e3", &bh, false, 0.0, "bed"),
            rec("s1", &bh, true, 0.5, "sofa"),
            rec("s2", &bh, false, 0.0, "sofa"),
        ];
        let point = vec![
            rec("e1", &oh, true, 0.7, "chair"),
            rec("e2", &oh, false, 0.0, "bed"),
            rec("e3", &oh, true, 0.4, "bed"),
            rec("s1", &oh, false, 0.0, "sofa"),
            rec("s2", &oh, true, 0.3, "sofa"),
        ];
        let none = BTreeMap::new();
        let mut points = vec![
            index_entry("levels3", "levels", none.clone(), None, &base, &default),
            index_entry("levels1", "levels", none, None, &other, &point),
        ];
        pair_with_default(&mut points, &[default, point], &bh);
        assert!(
            points[0].vs_default.is_none(),
            "the default is not paired with itself"
        );
        let all = points[1].vs_default.as_ref().unwrap();
        assert_eq!((all.pairs, all.only_a, all.only_b), (5, 2, 2));
        assert_eq!(all.mcnemar_p, 1.0);
        // SPL differences −0.1, −0.6, +0.4, −0.5, +0.3: mean −0.1.
        assert!((all.spl_difference.mean + 0.1).abs() < 1e-12);
        let sofa = points[1].vs_default_sofa.as_ref().unwrap();
        assert_eq!((sofa.pairs, sofa.only_a, sofa.only_b), (2, 1, 1));

        let index = SweepIndex {
            split: "val-mini".into(),
            base_config_hash: bh.clone(),
            confidence: CONFIDENCE,
            groups: vec!["levels".into()],
            points,
        };
        let md = index.to_markdown();
        assert!(
            md.contains("| levels1 | 5 | 2 / 2 | 1.000 | -10.0 ["),
            "{md}"
        );
        assert!(md.contains("| 1 / 1, 1.000 |"), "{md}");
        let csv = index.to_csv();
        let lines: Vec<&str> = csv.lines().collect();
        let header: Vec<&str> = lines[0].split(',').collect();
        for line in &lines[1..] {
            assert_eq!(line.split(',').count(), header.len());
        }
        let row: Vec<&str> = lines[2].split(',').collect();
        let col = |name: &str| row[header.iter().position(|h| *h == name).unwrap()];
        assert_eq!(col("vs_default_pairs"), "5");
        assert_eq!(col("vs_default_only_point"), "2");
        assert_eq!(col("sofa_only_default"), "1");
        // The default's own row has empty cells there; an old sweep.json without the fields reads.
        let first: Vec<&str> = lines[1].split(',').collect();
        assert_eq!(
            first[header
                .iter()
                .position(|h| *h == "vs_default_pairs")
                .unwrap()],
            ""
        );
        let mut old = serde_json::to_value(&index).unwrap();
        for p in old["points"].as_array_mut().unwrap() {
            p.as_object_mut().unwrap().remove("vs_default");
        }
        let back: SweepIndex = serde_json::from_value(old).unwrap();
        assert!(back.points[1].vs_default.is_none());
    }

    #[test]
    fn counts_beyond_the_curated_lists_are_refused_before_running() {
        let base = Config::default();
        // Every goal category has at least 3 affordances and 4 parts (the paper's 0..3 grid).
        plan(&base, &[grid("na=0..3,ng=0..4")]).unwrap();
        let err = plan(&base, &[grid("na=4")]).unwrap_err().to_string();
        assert!(err.starts_with("sweep point na4: N_a = 4"), "{err}");
        assert!(err.contains("source = \"llm\""), "{err}");
        // With LLM attributes the counts are the LLM's business.
        let mut llm = base.clone();
        llm.attributes.source = AttributeSource::Llm;
        plan(&llm, &[grid("na=5")]).unwrap();
        assert!(matches!(plan(&base, &[]), Err(SweepError::NoAxes)));
    }

    #[test]
    fn groups_run_separately_and_repeated_points_run_once() {
        let base = Config::default();
        let points = plan(
            &base,
            &[
                grid("na=0..1,ng=3"),
                grid("levels=1..2"),
                grid("levels=2..3"),
            ],
        )
        .unwrap();
        assert_eq!(
            names(&points),
            ["na0-ng3", "na1-ng3", "levels1", "levels2", "levels3"]
        );
        assert_eq!(points[3].group, "levels");
        // Separate groups are not crossed: a levels point keeps the base's N_a, N_g.
        assert_eq!(
            points[2].config.attributes.affordances,
            base.attributes.affordances
        );
        assert_eq!(points[2].config.perception.levels, 1);
    }

    #[test]
    fn a_point_folder_of_another_config_is_refused() {
        let dir = crate::results::tests::temp_dir("sweep-point");
        let base = Config::default();
        let points = plan(&base, &[grid("levels=1..2")]).unwrap();
        check_folder(&base, &points, &dir, "val-mini").unwrap();
        std::fs::create_dir_all(dir.join("levels2")).unwrap();
        // levels2's folder holds the config of levels1: not this point's.
        std::fs::write(
            dir.join("levels2").join(CONFIG_TOML),
            points[0].config.to_toml(),
        )
        .unwrap();
        let err = check_folder(&base, &points, &dir, "val-mini")
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("levels2 was run with a different configuration"),
            "{err}"
        );
        assert!(err.contains(&points[0].config.hash()), "{err}");
        std::fs::write(dir.join("levels2").join(CONFIG_TOML), "[policy]\nfoo = 1\n").unwrap();
        let err = check_folder(&base, &points, &dir, "val-mini")
            .unwrap_err()
            .to_string();
        assert!(err.starts_with("cannot use "), "{err}");
        std::fs::remove_dir_all(dir).ok();
    }

    #[test]
    fn index_entries_count_only_the_points_config() {
        let mut config = Config::default();
        config.attributes.affordances = 2;
        let hash = config.hash();
        let mut recs = vec![
            record("a", &hash, true),
            record("b", &hash, false),
            record("c", &hash, false),
            record("d", "another-config", true),
        ];
        recs[0].metrics.spl = 0.6;
        recs[1].failure = Some(FailureType::Detection);
        recs[0].perception_ms_mean = Some(2.0);
        recs[1].perception_ms_mean = Some(4.0);
        let overrides = BTreeMap::from([("na".to_string(), serde_json::json!(2))]);
        let e = index_entry("na2", "na", overrides, None, &config, &recs);
        assert_eq!((e.n, e.sr.successes), (3, 1));
        assert!((e.sr.value - 1.0 / 3.0).abs() < 1e-12);
        // SPL 0.6, 0, 0.
        assert!((e.spl.mean - 0.2).abs() < 1e-12);
        assert_eq!(e.failures.detection.count, 1);
        assert_eq!(e.failures.exploration.count, 1);
        // Only records with timings count: mean of 2 and 4.
        let p = e.perception_ms.as_ref().unwrap();
        assert!((p.mean - 3.0).abs() < 1e-12);
        assert!(e.step_ms.is_none());
        assert_eq!((e.na, e.ng, e.method.as_str()), (2, 3, "gamap"));

        let index = SweepIndex {
            split: "val-mini".into(),
            base_config_hash: "h".into(),
            confidence: CONFIDENCE,
            groups: vec!["na".into()],
            points: vec![e],
        };
        let csv = index.to_csv();
        let lines: Vec<&str> = csv.lines().collect();
        assert_eq!(lines.len(), 2);
        let header: Vec<&str> = lines[0].split(',').collect();
        let row: Vec<&str> = lines[1].split(',').collect();
        assert_eq!(header.len(), row.len());
        let col = |name: &str| row[header.iter().position(|h| *h == name).unwrap()];
        assert_eq!(col("name"), "na2");
        assert_eq!(col("successes"), "1");
        assert_eq!(col("perception_ms"), "3");
        assert_eq!(col("step_ms"), "");
        assert_eq!(col("fusion"), "max");
        assert_eq!(col("detection"), "1");
        let md = index.to_markdown();
        assert!(md.contains("| na2 | na | gamap | 3 | 33.3 ["), "{md}");

        let empty = index_entry("x", "na", BTreeMap::new(), None, &config, &[]);
        assert_eq!((empty.n, empty.sr.value), (0, 0.0));
        assert!(empty.perception_ms.is_none());
    }
}
