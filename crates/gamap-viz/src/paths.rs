//! Every Rerun entity path the recorder writes, defined once (docs/recording.md shows the layout).
//!
//! Fixed paths are constants; paths with a variable part (an attribute, a pyramid level, a
//! scoring method) are built by the functions below, which sanitise the variable part so that
//! attribute phrases such as `"a backrest (to lean on)"` become one path segment.

/// The step timeline (a sequence: step 0 is the observation after reset).
pub const STEP_TIMELINE: &str = "step";

/// The 3D world (Z up, metres): the agent, its camera, the points and the trajectory.
pub const WORLD: &str = "world";
/// The 2D map space (grid pixels, north up): every `map/` layer and overlay.
pub const MAP: &str = "map";
/// The camera-pixel space of the scoring images and the patch pyramid.
pub const SCORING: &str = "scoring";
/// Parent of the scalar plots.
pub const PLOTS: &str = "plots";
/// Parent of the privileged ground truth.
pub const GT: &str = "gt";

/// The agent's pose in the world (transform).
pub const AGENT: &str = "world/agent";
/// The camera: agent-from-camera transform and pinhole.
pub const CAMERA: &str = "world/agent/camera";
/// The RGB frame.
pub const RGB: &str = "world/agent/camera/rgb";
/// The depth frame (z-depth, metres).
pub const DEPTH: &str = "world/agent/camera/depth";
/// Back-projected points of this frame, coloured by GA score.
pub const POINTS: &str = "world/points";
/// The agent's path so far (3D line).
pub const TRAJECTORY: &str = "world/trajectory";

/// Obstacle grid image.
pub const MAP_OBSTACLE: &str = "map/obstacle";
/// Explored grid image.
pub const MAP_EXPLORED: &str = "map/explored";
/// Parent of the per-attribute GAMap channels.
pub const MAP_GAMAP: &str = "map/gamap";
/// GA score (mean over the channels).
pub const MAP_GAMAP_MEAN: &str = "map/gamap/mean";
/// Frontiers with their values and distances as labels.
pub const MAP_FRONTIERS: &str = "map/frontiers";
/// The chosen goal.
pub const MAP_GOAL: &str = "map/goal";
/// The planned path.
pub const MAP_PATH: &str = "map/path";
/// The planner's distance field (FMM), over its window.
pub const MAP_FMM: &str = "map/fmm";
/// The agent on the map (position and heading).
pub const MAP_AGENT: &str = "map/agent";

/// What the map colours mean: the GA score's colour bar with its values (the model's
/// measured range) and the map legend, as a picture (static).
pub const LEGEND_GA_SCORE: &str = "legend/ga_score";

/// The colour bar of one scorer's per-pixel score images (static).
pub fn legend_scoring(method: &str) -> String {
    format!("legend/scoring/{method}")
}

/// Parent of the patch-pyramid levels.
pub const SCORING_PYRAMID: &str = "scoring/pyramid";

/// Best frontier value per step.
pub const PLOT_BEST_FRONTIER: &str = "plots/best_frontier_value";
/// Geodesic distance to the goal (privileged), metres.
pub const PLOT_DISTANCE_TO_GOAL: &str = "plots/distance_to_goal";
/// Agent step wall time, milliseconds.
pub const PLOT_STEP_TIME: &str = "plots/step_time_ms";
/// The storey the agent is on, per step (0 = the start's; `[agent] storeys = "multi"`).
pub const PLOT_STOREY: &str = "plots/storey";
/// The recorder's own cost for the previous step, milliseconds.
pub const PLOT_RECORD_TIME: &str = "plots/record_time_ms";

/// The config as TOML (static).
pub const EPISODE_CONFIG: &str = "episode/config";
/// The attribute channels (static).
pub const EPISODE_ATTRIBUTES: &str = "episode/attributes";
/// The outcome (success, SPL, failure type), at the last step.
pub const EPISODE_OUTCOME: &str = "episode/outcome";
/// The steps that decided a failure: a text log entry at each (at the end of the episode).
pub const EPISODE_DECISIVE: &str = "episode/decisive";
/// The same steps as points on the step timeline, at the distance to the goal there.
pub const PLOT_DECISIVE: &str = "plots/decisive_step";

/// Ground-truth instance ids of the frame (privileged).
pub const GT_INSTANCE: &str = "gt/instance";
/// Ground-truth part ids of the frame (privileged).
pub const GT_PART: &str = "gt/part";
/// The goal view points (privileged, static).
pub const GT_VIEW_POINTS: &str = "gt/view_points";

/// One path segment from free text: lower case ASCII letters, digits and `_`, runs of anything
/// else collapsed to one `_`, no leading or trailing `_`; `"_"` for text with nothing usable.
fn sanitize(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    let mut gap = false;
    for ch in text.chars() {
        if ch.is_ascii_alphanumeric() {
            if gap && !out.is_empty() {
                out.push('_');
            }
            gap = false;
            out.push(ch.to_ascii_lowercase());
        } else {
            gap = true;
        }
    }
    if out.is_empty() { "_".into() } else { out }
}

/// Segments for a list of attribute phrases, unique even where two phrases sanitise alike
/// (the later ones get `_2`, `_3`, ...), so no channel overwrites another.
pub fn attribute_segments<S: AsRef<str>>(attributes: &[S]) -> Vec<String> {
    let mut out: Vec<String> = Vec::with_capacity(attributes.len());
    for a in attributes {
        let base = sanitize(a.as_ref());
        let mut name = base.clone();
        let mut k = 2;
        while out.contains(&name) || name == "mean" {
            name = format!("{base}_{k}");
            k += 1;
        }
        out.push(name);
    }
    out
}

/// `map/gamap/<attribute>` for a sanitised attribute segment.
pub fn map_gamap(segment: &str) -> String {
    format!("{MAP_GAMAP}/{segment}")
}

/// Storey `k`'s own map tree (`[agent] storeys = "multi"`): `map/storey_<k>`, holding
/// [`STOREY_LAYERS`] under the leaf names they have under [`MAP`], as of the agent's last step
/// on that storey. `map/…` itself always shows the current storey.
pub fn map_storey(k: usize) -> String {
    format!("{MAP}/storey_{k}")
}

/// The layers and overlays each storey's tree keeps (the GA score as the mean of the
/// channels; the channels and the FMM field stay under [`MAP`], for the current storey).
pub const STOREY_LAYERS: [&str; 7] = [
    MAP_EXPLORED,
    MAP_OBSTACLE,
    MAP_GAMAP_MEAN,
    MAP_FRONTIERS,
    MAP_GOAL,
    MAP_PATH,
    MAP_AGENT,
];

/// `path` (a layer or overlay under [`MAP`]) in storey `k`'s tree: `map/obstacle` becomes
/// `map/storey_<k>/obstacle`; a path outside [`MAP`] is returned as it is.
pub fn on_storey(path: &str, k: usize) -> String {
    match path
        .strip_prefix(MAP)
        .and_then(|rest| rest.strip_prefix('/'))
    {
        Some(leaf) => format!("{}/{leaf}", map_storey(k)),
        None => path.to_string(),
    }
}

/// `scoring/pyramid/level_<k>`.
pub fn pyramid_level(k: usize) -> String {
    format!("{SCORING_PYRAMID}/level_{k}")
}

/// `scoring/<method>/<attribute>` for a scorer name and a sanitised attribute segment.
pub fn scoring(method: &str, segment: &str) -> String {
    format!("{SCORING}/{}/{segment}", sanitize(method))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sanitize_makes_one_lowercase_segment() {
        assert_eq!(sanitize("a backrest (to lean on)"), "a_backrest_to_lean_on");
        assert_eq!(sanitize("  Sit-on / Chair!! "), "sit_on_chair");
        assert_eq!(sanitize("four legs"), "four_legs");
        assert_eq!(sanitize("///"), "_");
        assert_eq!(sanitize("é"), "_");
    }

    #[test]
    fn attribute_segments_are_unique_and_never_mean() {
        let s = attribute_segments(&["legs", "Legs!", "legs", "mean"]);
        assert_eq!(s, ["legs", "legs_2", "legs_3", "mean_2"]);
    }

    #[test]
    fn every_path_lies_under_its_space() {
        for p in [AGENT, CAMERA, RGB, DEPTH, POINTS, TRAJECTORY] {
            assert!(p.starts_with(&format!("{WORLD}/")), "{p}");
        }
        for p in [
            MAP_OBSTACLE,
            MAP_EXPLORED,
            MAP_GAMAP,
            MAP_FRONTIERS,
            MAP_GOAL,
            MAP_PATH,
            MAP_FMM,
            MAP_AGENT,
        ] {
            assert!(p.starts_with(&format!("{MAP}/")), "{p}");
        }
        assert!(SCORING_PYRAMID.starts_with(&format!("{SCORING}/")));
        for p in [
            PLOT_BEST_FRONTIER,
            PLOT_DISTANCE_TO_GOAL,
            PLOT_STEP_TIME,
            PLOT_STOREY,
            PLOT_RECORD_TIME,
        ] {
            assert!(p.starts_with(&format!("{PLOTS}/")), "{p}");
        }
        for p in [GT_INSTANCE, GT_PART, GT_VIEW_POINTS] {
            assert!(p.starts_with(&format!("{GT}/")), "{p}");
        }
    }

    #[test]
    fn variable_paths() {
        assert_eq!(map_gamap("legs"), "map/gamap/legs");
        assert_eq!(pyramid_level(2), "scoring/pyramid/level_2");
        assert_eq!(scoring("Oracle", "legs"), "scoring/oracle/legs");
    }
}
