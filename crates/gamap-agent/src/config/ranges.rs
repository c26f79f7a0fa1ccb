//! The valid range of every numeric knob of a [`Config`], in one table, and the check that a
//! config keeps to it. It runs wherever a config comes from: a file or TOML text
//! ([`Config::from_toml`]), command-line overrides, sweep points and the panel's edits
//! ([`Config::validate`]), so `[perception] levels = 9` is refused with one sentence before any
//! work starts instead of grinding on 87,381 patches per frame.

use super::Config;

/// Where a knob's values may lie.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Bound {
    /// `lo ≤ v ≤ hi`.
    Closed(f64, f64),
    /// `lo < v ≤ hi`.
    OpenBelow(f64, f64),
}

impl Bound {
    fn contains(self, v: f64) -> bool {
        match self {
            Bound::Closed(lo, hi) => v >= lo && v <= hi,
            Bound::OpenBelow(lo, hi) => v > lo && v <= hi,
        }
    }

    /// The range's ends, `(lo, hi)`, for a control that keeps a value inside them (`f64::MAX`
    /// for "any").
    pub fn limits(self) -> (f64, f64) {
        match self {
            Bound::Closed(lo, hi) | Bound::OpenBelow(lo, hi) => (lo, hi),
        }
    }

    /// The range as a sentence fragment: "1 to 4", "more than 0 and at most 10".
    fn describe(self) -> String {
        let num = |v: f64| {
            if v == f64::MAX {
                "any".to_string()
            } else {
                format!("{v}")
            }
        };
        match self {
            Bound::Closed(lo, hi) if hi == f64::MAX => format!("at least {}", num(lo)),
            Bound::Closed(lo, hi) => format!("{} to {}", num(lo), num(hi)),
            Bound::OpenBelow(lo, hi) if hi == f64::MAX => format!("more than {}", num(lo)),
            Bound::OpenBelow(lo, hi) => format!("more than {} and at most {}", num(lo), num(hi)),
        }
    }
}

const ANY: f64 = f64::MAX;
/// Lengths in metres: at least 0.
const METRES: Bound = Bound::Closed(0.0, 1000.0);
/// Lengths that must be positive.
const POSITIVE_METRES: Bound = Bound::OpenBelow(0.0, 1000.0);
/// Angles of a turn or a threshold, degrees.
const TURN_DEG: Bound = Bound::OpenBelow(0.0, 180.0);
/// Pyramid levels the scorers support: level k has 4^(k-1) patches, so 4 is 85 patches a frame.
const LEVELS: Bound = Bound::Closed(1.0, 4.0);
/// Cosine-similarity thresholds (CLIP scores) and the oracle's label fractions alike.
const SCORE: Bound = Bound::Closed(-1.0, 1.0);

/// The valid range of the knob with TOML key `key` (`"attributes.geometric"`), `None` for a key
/// not in [`RANGES`].
pub fn bound(key: &str) -> Option<Bound> {
    RANGES.iter().find(|(k, _)| *k == key).map(|(_, b)| *b)
}

/// Every numeric knob of the config (its TOML key) and its valid range. `valid_ranges_cover_
/// every_numeric_key` checks that none is missing.
pub const RANGES: &[(&str, Bound)] = &[
    ("seed", Bound::Closed(0.0, ANY)),
    ("sim.width", Bound::Closed(16.0, 4096.0)),
    ("sim.height", Bound::Closed(16.0, 4096.0)),
    ("sim.hfov_deg", Bound::OpenBelow(1.0, 170.0)),
    ("sim.camera_height", Bound::OpenBelow(0.0, 3.0)),
    ("sim.depth_min", Bound::Closed(0.0, 100.0)),
    ("sim.depth_max", Bound::OpenBelow(0.0, 100.0)),
    ("sim.forward_step", Bound::OpenBelow(0.0, 2.0)),
    ("sim.turn_angle_deg", TURN_DEG),
    ("sim.max_steps", Bound::Closed(1.0, 100_000.0)),
    ("sim.success_distance", Bound::Closed(0.0, 10.0)),
    ("sim.navmesh_radius", Bound::OpenBelow(0.0, 2.0)),
    ("sim.nav.cell_size", Bound::Closed(0.01, 1.0)),
    ("sim.nav.agent_radius", Bound::OpenBelow(0.0, 2.0)),
    ("sim.nav.agent_height", Bound::OpenBelow(0.0, 3.0)),
    ("sim.nav.floor_clearance", Bound::Closed(0.0, 1.0)),
    ("attributes.affordances", Bound::Closed(0.0, 16.0)),
    ("attributes.geometric", Bound::Closed(0.0, 16.0)),
    ("llm.timeout_s", Bound::OpenBelow(0.0, 3600.0)),
    ("llm.connect_timeout_s", Bound::OpenBelow(0.0, 3600.0)),
    ("llm.retries", Bound::Closed(0.0, 10.0)),
    ("llm.temperature", Bound::Closed(0.0, 2.0)),
    ("perception.threads", Bound::Closed(1.0, 256.0)),
    ("perception.levels", LEVELS),
    ("perception.categorical_levels", LEVELS),
    ("mapping.resolution", Bound::Closed(0.01, 1.0)),
    ("mapping.size_m", Bound::OpenBelow(1.0, 500.0)),
    ("mapping.floor_z", Bound::Closed(-100.0, 100.0)),
    ("mapping.obstacle_min_height", Bound::Closed(0.0, 10.0)),
    ("mapping.obstacle_max_height", Bound::OpenBelow(0.0, 10.0)),
    ("mapping.min_obstacle_hits", Bound::Closed(1.0, 1000.0)),
    ("mapping.agent_radius", METRES),
    ("mapping.collision_width", METRES),
    ("mapping.collision_depth", METRES),
    ("mapping.trace_point_every", Bound::Closed(0.0, ANY)),
    ("mapping.visited_radius_m", METRES),
    ("mapping.projection.min_depth", Bound::Closed(0.0, 100.0)),
    ("mapping.projection.max_depth", Bound::OpenBelow(0.0, 100.0)),
    ("mapping.projection.stride", Bound::Closed(1.0, 64.0)),
    ("frontier.min_length_m", METRES),
    ("planner.agent_radius_m", METRES),
    ("planner.obstacle_margin_m", METRES),
    ("planner.goal_dilation_m", METRES),
    ("planner.arrive_distance_m", METRES),
    ("planner.waypoint_radius_m", POSITIVE_METRES),
    ("planner.turn_threshold_deg", TURN_DEG),
    ("planner.collision_threshold_m", METRES),
    ("planner.collision_patch_ahead_m", METRES),
    ("planner.collision_patch_depth_m", METRES),
    ("planner.collision_patch_width_m", METRES),
    ("planner.collision_patch_growth_m", METRES),
    ("planner.collision_patch_max_width_m", METRES),
    (
        "planner.escape_after_collisions",
        Bound::Closed(1.0, 1000.0),
    ),
    ("planner.stuck_steps", Bound::Closed(1.0, 100_000.0)),
    ("planner.progress_m", METRES),
    ("planner.window_margin_m", METRES),
    ("planner.forward_step_m", POSITIVE_METRES),
    ("planner.turn_angle_deg", TURN_DEG),
    ("planner.reuse_slack_m", METRES),
    ("policy.window_m", METRES),
    ("policy.hysteresis", Bound::Closed(0.0, 10.0)),
    ("policy.distance_weight", Bound::Closed(0.0, 1000.0)),
    ("policy.inspect_distance_m", METRES),
    ("policy.random_forward", Bound::Closed(0.0, 1.0)),
    ("policy.initial_turns", Bound::Closed(0.0, 1000.0)),
    ("policy.frontier_goal_dilation_m", METRES),
    ("detector.min_pixels", Bound::Closed(1.0, 16_777_216.0)),
    ("detector.levels", LEVELS),
    ("detector.threshold", SCORE),
    ("detector.candidate_threshold", SCORE),
    ("detector.stop_distance_m", METRES),
    ("detector.drop_nearest_fraction", Bound::Closed(0.0, 0.9)),
];

/// A config value outside its range, or two values that contradict each other.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RangeError {
    /// One knob out of its range.
    #[error("{key} = {value} is out of range: use {range} (the default is {default})")]
    OutOfRange {
        /// The knob as written in a config file: `[perception] levels`.
        key: String,
        /// The value given.
        value: String,
        /// The valid range in words.
        range: String,
        /// The default value.
        default: String,
    },
    /// A number that is not a number.
    #[error("{key} = {value} is not a number: give a finite value (the default is {default})")]
    NotFinite {
        /// The knob.
        key: String,
        /// The value given.
        value: String,
        /// The default value.
        default: String,
    },
    /// Two knobs that must be ordered are not.
    #[error("{low} ({low_value}) must be below {high} ({high_value}): raise {high} or lower {low}")]
    Order {
        /// The knob that must be smaller.
        low: String,
        /// Its value.
        low_value: String,
        /// The knob that must be larger.
        high: String,
        /// Its value.
        high_value: String,
    },
}

/// `sim.nav.cell_size` as a config file writes it: `[sim.nav] cell_size`.
fn written(key: &str) -> String {
    match key.rsplit_once('.') {
        Some((section, name)) => format!("[{section}] {name}"),
        None => key.to_string(),
    }
}

/// The numeric leaves of a TOML table: `(dotted key, value)`.
fn leaves(v: &toml::Value) -> Vec<(String, f64)> {
    fn walk(prefix: &str, v: &toml::Value, out: &mut Vec<(String, f64)>) {
        let key = |k: &str| {
            if prefix.is_empty() {
                k.to_string()
            } else {
                format!("{prefix}.{k}")
            }
        };
        if let toml::Value::Table(t) = v {
            for (k, child) in t {
                match child {
                    toml::Value::Integer(i) => out.push((key(k), *i as f64)),
                    toml::Value::Float(f) => out.push((key(k), *f)),
                    toml::Value::Table(_) => walk(&key(k), child, out),
                    _ => {}
                }
            }
        }
    }
    let mut out = Vec::new();
    walk("", v, &mut out);
    out
}

/// The numeric knobs of a config, as its TOML form names them.
pub(crate) fn numeric_leaves(config: &Config) -> Vec<(String, f64)> {
    toml::Value::try_from(config).map_or_else(|_| Vec::new(), |v| leaves(&v))
}

fn show(v: f64) -> String {
    format!("{v}")
}

/// Checks the numeric knobs a TOML document sets against [`RANGES`] (before it is read into a
/// [`Config`], so a negative count gets the range sentence rather than a type error).
pub(crate) fn check_toml(document: &toml::Value) -> Result<(), RangeError> {
    // Only an error needs the default, so the default config is serialised only then.
    let default_of = |key: &str| {
        numeric_leaves(&Config::default())
            .into_iter()
            .find(|(k, _)| k == key)
            .map_or_else(|| "unset".to_string(), |(_, v)| show(v))
    };
    for (key, value) in leaves(document) {
        if !value.is_finite() {
            return Err(RangeError::NotFinite {
                key: written(&key),
                value: show(value),
                default: default_of(&key),
            });
        }
        let Some((_, bound)) = RANGES.iter().find(|(k, _)| *k == key) else {
            continue;
        };
        if !bound.contains(value) {
            return Err(RangeError::OutOfRange {
                key: written(&key),
                value: show(value),
                range: bound.describe(),
                default: default_of(&key),
            });
        }
    }
    Ok(())
}

/// Checks every numeric knob of `config` against [`RANGES`] and the orderings between knobs.
pub(crate) fn check(config: &Config) -> Result<(), RangeError> {
    if let Ok(document) = toml::Value::try_from(config) {
        check_toml(&document)?;
    }
    check_order(config)
}

/// Checks the orderings between knobs (an empty depth range, say); [`check_toml`] checks each
/// knob's own range.
pub(crate) fn check_order(config: &Config) -> Result<(), RangeError> {
    let ordered = [
        (
            "sim.depth_min",
            f64::from(config.sim.depth_min),
            "sim.depth_max",
            f64::from(config.sim.depth_max),
        ),
        (
            "mapping.projection.min_depth",
            config.mapping.projection.min_depth,
            "mapping.projection.max_depth",
            config.mapping.projection.max_depth,
        ),
        (
            "mapping.obstacle_min_height",
            config.mapping.obstacle_min_height,
            "mapping.obstacle_max_height",
            config.mapping.obstacle_max_height,
        ),
    ];
    for (low, lo, high, hi) in ordered {
        if lo >= hi {
            return Err(RangeError::Order {
                low: written(low),
                low_value: show(lo),
                high: written(high),
                high_value: show(hi),
            });
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `gamap config`'s keys plus the optional ones it leaves out when unset.
    fn every_numeric_key() -> Vec<(String, f64)> {
        let mut config = Config::default();
        config.detector.threshold = Some(0.3);
        config.detector.candidate_threshold = Some(0.2);
        config.sim.navmesh_radius = Some(0.15);
        numeric_leaves(&config)
    }

    #[test]
    fn valid_ranges_cover_every_numeric_key_and_the_defaults_keep_to_them() {
        let keys = every_numeric_key();
        assert!(keys.len() >= 60, "only {} numeric keys found", keys.len());
        for (key, value) in &keys {
            let (_, bound) = RANGES
                .iter()
                .find(|(k, _)| k == key)
                .unwrap_or_else(|| panic!("{key} has no documented range in RANGES"));
            assert!(
                bound.contains(*value),
                "the default {key} = {value} is out of its range"
            );
        }
        for (key, _) in RANGES {
            assert!(
                keys.iter().any(|(k, _)| k == key),
                "RANGES names {key}, which the config does not have"
            );
        }
        assert_eq!(check(&Config::default()), Ok(()));
    }

    /// Sets the knob `key` of a default config (through its TOML form, as a file would).
    fn with(key: &str, value: f64) -> Result<Config, String> {
        let mut config = Config::default();
        config.detector.threshold = Some(0.3);
        config.detector.candidate_threshold = Some(0.2);
        let mut v = toml::Value::try_from(&config).unwrap();
        let mut table = v.as_table_mut().unwrap();
        let parts: Vec<&str> = key.split('.').collect();
        for p in &parts[..parts.len() - 1] {
            table = table.get_mut(*p).unwrap().as_table_mut().unwrap();
        }
        let leaf = parts[parts.len() - 1];
        let integer = matches!(table.get(leaf), Some(toml::Value::Integer(_)));
        table.insert(
            leaf.to_string(),
            if integer {
                toml::Value::Integer(value as i64)
            } else {
                toml::Value::Float(value)
            },
        );
        Config::from_toml(&toml::to_string(&v).unwrap())
    }

    #[test]
    fn every_key_refuses_a_value_out_of_its_range_with_one_sentence() {
        for (key, bound) in RANGES {
            let (lo, hi) = match *bound {
                Bound::Closed(lo, hi) | Bound::OpenBelow(lo, hi) => (lo, hi),
            };
            // Below the range (for an open lower bound, the bound itself), and above it.
            let below = match bound {
                Bound::Closed(..) => lo - 1.0,
                Bound::OpenBelow(..) => lo,
            };
            let mut tried = 0;
            for bad in [below, hi * 2.0 + 1.0] {
                if bad < 0.0 && *key == "seed" || bad > 1e15 {
                    continue; // not representable in the config's integer or float form
                }
                tried += 1;
                let err = with(key, bad).expect_err(&format!("{key} = {bad} was accepted"));
                let name = written(key);
                assert!(
                    err.contains(&name) && err.contains("out of range") && !err.contains('\n'),
                    "{key} = {bad}: {err}"
                );
            }
            assert!(tried > 0 || *key == "seed", "{key}: no value tried");
        }
    }

    #[test]
    fn the_issues_examples_are_refused_before_any_work() {
        let err = Config::from_toml("[perception]\nlevels = 9\n").unwrap_err();
        assert_eq!(
            err,
            "[perception] levels = 9 is out of range: use 1 to 4 (the default is 3)"
        );
        let err = Config::from_toml("[policy]\ninspect_distance_m = -3\n").unwrap_err();
        assert_eq!(
            err,
            "[policy] inspect_distance_m = -3 is out of range: use 0 to 1000 (the default is 1.5)"
        );
        let err = Config::from_toml("[sim]\ndepth_min = 6.0\n").unwrap_err();
        assert!(
            err.contains("[sim] depth_min (6) must be below [sim] depth_max (5)"),
            "{err}"
        );
        let err = Config::from_toml("[policy]\nwindow_m = nan\n").unwrap_err();
        assert!(
            err.contains("[policy] window_m = NaN is not a number"),
            "{err}"
        );
        // In range: accepted.
        assert_eq!(
            Config::from_toml("[perception]\nlevels = 4\n")
                .unwrap()
                .perception
                .levels,
            4
        );
    }
}
