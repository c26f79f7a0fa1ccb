//! Records a short episode to a real `.rrd` file and reads it back with Rerun's own decoder.

use crate::rerun;
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use nalgebra::Point2;
use rerun::StoreKind;
use rerun::external::re_log_encoding::DecoderApp;
use rerun::log::{Chunk, LogMsg};

use super::colour::score_color;
use super::paths;
use super::recorder::{
    LayerPixels, MapLayer, RecorderOptions, RerunRecorder, Sink, depth_mm, frontier_label,
    map_layers, map_point,
};
use gamap_agent::config::Config;
use gamap_agent::mapping::GridSpec;
use gamap_eval::runner::run_episode;
use gamap_perception::perception::ScoreScale;
use gamap_sim::episode::load_split;

/// What a recording holds per entity: rows per `step` value, and static rows.
#[derive(Default, Debug)]
struct Entity {
    steps: BTreeMap<i64, usize>,
    static_rows: usize,
}

/// Every message of an `.rrd` file, decoded with Rerun's own decoder.
fn messages(path: &Path) -> Vec<LogMsg> {
    let file = std::fs::File::open(path).expect("the recording was written");
    DecoderApp::decode_eager(std::io::BufReader::new(file))
        .expect("the file starts like an .rrd")
        .map(|msg| msg.expect("every message decodes"))
        .collect()
}

/// The recording store's entities (the blueprint store is read by [`read_blueprint`]).
fn read_back(path: &Path) -> BTreeMap<String, Entity> {
    let mut out: BTreeMap<String, Entity> = BTreeMap::new();
    for msg in messages(path) {
        let LogMsg::ArrowMsg(store, arrow) = msg else {
            continue;
        };
        if store.kind() != StoreKind::Recording {
            continue;
        }
        let chunk = Chunk::from_arrow_msg(&arrow).expect("every message is a chunk");
        // EntityPath prints with a leading `/`; the paths module writes them without.
        let name = chunk.entity_path().to_string();
        let entity = out
            .entry(name.trim_start_matches('/').to_string())
            .or_default();
        if chunk.is_static() {
            entity.static_rows += chunk.num_rows();
            continue;
        }
        let step = chunk
            .timelines()
            .iter()
            .find(|(name, _)| name.as_str() == paths::STEP_TIMELINE)
            .map(|(_, column)| column.times_raw().to_vec());
        if let Some(times) = step {
            for t in times {
                *entity.steps.entry(t).or_default() += 1;
            }
        }
    }
    out
}

/// One view of a blueprint as written to the file.
#[derive(Debug, Default)]
struct ViewSpec {
    class: String,
    name: String,
    origin: String,
    queries: Vec<String>,
}

/// What a file's blueprint store holds.
#[derive(Debug, Default)]
struct BlueprintDump {
    application_ids: BTreeSet<String>,
    activated: bool,
    views: Vec<ViewSpec>,
}

/// Reads the blueprint store: its application id, whether an activation command follows it,
/// and every view's class, name, origin and content queries.
fn read_blueprint(path: &Path) -> BlueprintDump {
    let mut dump = BlueprintDump::default();
    let mut views: BTreeMap<String, ViewSpec> = BTreeMap::new();
    let strings = |chunk: &Chunk, component: &'static str| -> Vec<String> {
        chunk
            .iter_slices::<String>(component.into())
            .flat_map(|batch| batch.into_iter().map(|s| s.to_string()))
            .collect()
    };
    for msg in messages(path) {
        match msg {
            LogMsg::BlueprintActivationCommand(cmd) => {
                dump.activated |=
                    cmd.make_active && cmd.blueprint_id.kind() == StoreKind::Blueprint;
            }
            LogMsg::ArrowMsg(store, arrow) if store.kind() == StoreKind::Blueprint => {
                dump.application_ids
                    .insert(store.application_id().to_string());
                let chunk = Chunk::from_arrow_msg(&arrow).expect("every message is a chunk");
                let entity = chunk.entity_path().to_string();
                let entity = entity.trim_start_matches('/');
                if let Some(view) = entity.strip_suffix("/ViewContents") {
                    let spec = views.entry(view.to_string()).or_default();
                    spec.queries.extend(strings(&chunk, "ViewContents:query"));
                } else if entity.starts_with("view/") && !entity["view/".len()..].contains('/') {
                    let spec = views.entry(entity.to_string()).or_default();
                    spec.class
                        .extend(strings(&chunk, "ViewBlueprint:class_identifier"));
                    spec.name
                        .extend(strings(&chunk, "ViewBlueprint:display_name"));
                    spec.origin
                        .extend(strings(&chunk, "ViewBlueprint:space_origin"));
                }
            }
            _ => {}
        }
    }
    dump.views = views.into_values().collect();
    dump
}

/// The entity paths a view's queries include (`+ a/b` or `+ a/b/**`), leading `/` dropped.
fn included(view: &ViewSpec) -> Vec<(String, bool)> {
    view.queries
        .iter()
        .flat_map(|q| q.lines())
        .filter_map(|line| line.trim().strip_prefix('+'))
        .map(|p| {
            let p = p.trim().trim_start_matches('/');
            match p.strip_suffix("/**") {
                Some(root) => (root.to_string(), true),
                None => (p.to_string(), false),
            }
        })
        .collect()
}

/// The `rerun` CLI of the matching version: the project's `.venv` (`pip install
/// rerun-sdk==0.36.3`), else `PATH`.
fn rerun_cli() -> Option<PathBuf> {
    let venv = gamap_task::checkout_dir().join(".venv/bin/rerun");
    if venv.is_file() {
        return Some(venv);
    }
    let path = std::env::var_os("PATH")?;
    std::env::split_paths(&path)
        .map(|d| d.join("rerun"))
        .find(|p| p.is_file())
}

/// The stock viewer's loader accepts the file (`rerun rrd verify`), when the CLI is installed.
fn viewer_verifies(path: &Path) {
    let Some(cli) = rerun_cli() else {
        eprintln!(
            "skipping `rerun rrd verify`: no rerun CLI (python3 -m venv .venv && .venv/bin/pip install rerun-sdk==0.36.3)"
        );
        return;
    };
    let out = std::process::Command::new(&cli)
        .args(["rrd", "verify"])
        .arg(path)
        .env("RERUN_ANALYTICS", "0")
        .output()
        .expect("the rerun CLI runs");
    assert!(
        out.status.success(),
        "rerun rrd verify failed: {}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

fn temp_rrd(name: &str) -> PathBuf {
    std::env::temp_dir().join(format!("gamap-viz-{}-{name}.rrd", std::process::id()))
}

#[test]
fn short_episode_recording_holds_every_entity_per_step() {
    let set = load_split("val-mini").expect("val-mini is committed");
    let episode = set.episode("1004-0").expect("the demo episode exists");
    let mut config = Config::privileged_oracle();
    config.sim.max_steps = 15;
    let path = temp_rrd("short");
    let mut recorder = RerunRecorder::new(
        &Sink::File(path.clone()),
        &episode.episode_id,
        &config,
        RecorderOptions::default(),
    )
    .expect("a temp file can be created");
    assert_eq!(recorder.method(), "oracle");
    let run = run_episode(&config, &set, episode, Some(&mut recorder)).expect("the episode runs");
    let stats = recorder.finish().expect("no logging error");
    let n = stats.steps;
    assert!(n > 0 && n <= 15, "{n} steps logged");
    assert_eq!(n, run.record.metrics.steps, "one on_step per action");

    let entities = read_back(&path);
    let blueprint = read_blueprint(&path);
    viewer_verifies(&path);
    let _ = std::fs::remove_file(&path);
    let all_steps: BTreeSet<i64> = (0..n as i64).collect();
    let steps_of = |p: &str| -> BTreeSet<i64> {
        entities
            .get(p)
            .unwrap_or_else(|| panic!("{p} missing; entities: {:?}", entities.keys()))
            .steps
            .keys()
            .copied()
            .collect()
    };
    let rows_at = |p: &str, s: i64| entities.get(p).and_then(|e| e.steps.get(&s)).copied();

    let attributes = gamap_eval::runner::attributes_for(&config, episode).expect("curated");
    let segments = paths::attribute_segments(&attributes.channels());
    assert_eq!(
        segments.len(),
        config.attributes.affordances + config.attributes.geometric
    );

    // Logged once per step: exactly one row at each step.
    let mut once: Vec<String> = [
        paths::AGENT,
        paths::RGB,
        paths::DEPTH,
        paths::POINTS,
        paths::TRAJECTORY,
        paths::MAP_FRONTIERS,
        paths::MAP_GOAL,
        paths::MAP_PATH,
        paths::MAP_AGENT,
        paths::PLOT_STEP_TIME,
        paths::PLOT_STOREY,
        paths::PLOT_DISTANCE_TO_GOAL,
        paths::GT_INSTANCE,
        paths::GT_PART,
    ]
    .map(String::from)
    .to_vec();
    once.extend((0..3).map(paths::pyramid_level));
    for p in &once {
        assert_eq!(steps_of(p), all_steps, "{p}");
        for s in 0..n as i64 {
            assert_eq!(rows_at(p, s), Some(1), "{p} at {s}");
        }
    }
    // A transform and an image (or pinhole) per step.
    let mut twice: Vec<String> = [paths::CAMERA].map(String::from).to_vec();
    twice.extend(segments.iter().map(|s| paths::scoring("oracle", s)));
    for p in &twice {
        assert_eq!(steps_of(p), all_steps, "{p}");
        assert!((0..n as i64).all(|s| rows_at(p, s) == Some(2)), "{p}");
    }
    // Map layers: a transform and an image at the first step and wherever the layer changed
    // (which steps exactly: `map_layers_are_logged_when_they_change_...`); map/fmm also holds a
    // clear where a step has no plan.
    let mut layers: Vec<String> = [
        paths::MAP_OBSTACLE,
        paths::MAP_EXPLORED,
        paths::MAP_GAMAP_MEAN,
        paths::MAP_FMM,
    ]
    .map(String::from)
    .to_vec();
    layers.extend(segments.iter().map(|s| paths::map_gamap(s)));
    for p in &layers {
        let logged = steps_of(p);
        assert!(logged.contains(&0) && logged.is_subset(&all_steps), "{p}");
        for s in logged {
            assert!((1..=2).contains(&rows_at(p, s).unwrap_or(0)), "{p} at {s}");
        }
    }
    // Logged only where defined; the record-time plot starts at the second step.
    for p in [paths::PLOT_BEST_FRONTIER, paths::PLOT_RECORD_TIME] {
        let s = steps_of(p);
        assert!(!s.is_empty() && s.is_subset(&all_steps), "{p}: {s:?}");
    }
    assert_eq!(steps_of(paths::PLOT_RECORD_TIME).len(), n - 1);
    // Static, once.
    for p in [
        paths::EPISODE_CONFIG,
        paths::EPISODE_ATTRIBUTES,
        paths::GT_VIEW_POINTS,
    ] {
        assert_eq!(entities.get(p).map(|e| e.static_rows), Some(1), "{p}");
    }
    // The outcome, once, at the last step.
    let outcome = steps_of(paths::EPISODE_OUTCOME);
    assert_eq!(outcome, BTreeSet::from([n as i64 - 1]));
    // 15 steps are too few to find the goal: the steps that decided the failure are marked,
    // a log line and a plot point each, at those steps.
    assert!(!run.record.metrics.success);
    let decisive: BTreeSet<i64> = run.record.decisive.iter().map(|d| d.step as i64).collect();
    assert!(!decisive.is_empty(), "{:?}", run.record);
    assert_eq!(steps_of(paths::EPISODE_DECISIVE), decisive);
    assert_eq!(steps_of(paths::PLOT_DECISIVE), decisive);
    assert_eq!(
        entities[paths::PLOT_DECISIVE].static_rows,
        1,
        "its point style"
    );

    check_blueprint(&blueprint, &entities, &segments, true, &[]);
}

/// The blueprint is the gamap app's, activated, and every view shows entities the recording has:
/// the camera, each map layer with the overlays, each channel, each score image with the
/// pyramid, a 3D world, the plots and the texts; ground truth only in views that say so.
fn check_blueprint(
    blueprint: &BlueprintDump,
    entities: &BTreeMap<String, Entity>,
    segments: &[String],
    ground_truth: bool,
    logged_when_defined: &[&str],
) {
    assert_eq!(
        blueprint.application_ids,
        BTreeSet::from(["gamap".to_string()]),
        "one blueprint, for the recording's application"
    );
    assert!(blueprint.activated, "the blueprint is activated");
    assert!(blueprint.views.len() >= 10, "{:?}", blueprint.views);
    // Logged only for a failed episode.
    let failure_only = [paths::EPISODE_DECISIVE, paths::PLOT_DECISIVE];
    let exists = |p: &str, subtree: bool| {
        entities.contains_key(p)
            || logged_when_defined.contains(&p)
            || failure_only.contains(&p)
            || (subtree && entities.keys().any(|e| e.starts_with(&format!("{p}/"))))
    };
    let mut shown: BTreeSet<String> = BTreeSet::new();
    for view in &blueprint.views {
        assert!(
            ["2D", "3D", "TimeSeries", "TextDocument", "TextLog"].contains(&view.class.as_str()),
            "{view:?}"
        );
        let origin = view.origin.trim_start_matches('/');
        assert!(
            origin.is_empty() || exists(origin, true),
            "view {} has origin {origin}, which the recording does not have",
            view.name
        );
        let inc = included(view);
        assert!(!inc.is_empty(), "view {} shows nothing", view.name);
        for (p, subtree) in inc {
            assert!(
                exists(&p, subtree),
                "view {} includes {p}, which the recording does not have",
                view.name
            );
            if p.starts_with(&format!("{}/", paths::GT)) {
                assert!(view.name.contains("privileged"), "{view:?}");
            }
            if subtree {
                shown.extend(
                    entities
                        .keys()
                        .filter(|e| e.starts_with(&format!("{p}/")))
                        .cloned(),
                );
            } else {
                shown.insert(p);
            }
        }
    }
    let mut expected: Vec<String> = [
        paths::RGB,
        paths::DEPTH,
        paths::POINTS,
        paths::TRAJECTORY,
        paths::MAP_OBSTACLE,
        paths::MAP_EXPLORED,
        paths::MAP_GAMAP_MEAN,
        paths::MAP_FMM,
        paths::MAP_FRONTIERS,
        paths::MAP_GOAL,
        paths::MAP_PATH,
        paths::MAP_AGENT,
        paths::PLOT_BEST_FRONTIER,
        paths::PLOT_DISTANCE_TO_GOAL,
        paths::PLOT_STEP_TIME,
        paths::PLOT_STOREY,
        paths::PLOT_RECORD_TIME,
        paths::EPISODE_CONFIG,
        paths::EPISODE_ATTRIBUTES,
        paths::EPISODE_OUTCOME,
        paths::EPISODE_DECISIVE,
        paths::PLOT_DECISIVE,
    ]
    .map(String::from)
    .to_vec();
    expected.extend((0..3).map(paths::pyramid_level));
    expected.extend(segments.iter().map(|s| paths::map_gamap(s)));
    expected.extend(segments.iter().map(|s| paths::scoring("oracle", s)));
    if ground_truth {
        expected
            .extend([paths::GT_INSTANCE, paths::GT_PART, paths::GT_VIEW_POINTS].map(String::from));
    }
    for p in &expected {
        assert!(
            shown.contains(p) || logged_when_defined.contains(&p.as_str()),
            "no view shows {p}"
        );
    }
    // The 3D views leave out the depth image (the viewer would draw it as a second cloud).
    for view in blueprint.views.iter().filter(|v| v.class == "3D") {
        let excluded = view
            .queries
            .iter()
            .flat_map(|q| q.lines())
            .any(|l| l.trim() == format!("- {}", paths::DEPTH));
        assert!(excluded, "{view:?}");
    }
    let has_class = |c: &str| blueprint.views.iter().any(|v| v.class == c);
    assert!(has_class("3D") && has_class("TimeSeries") && has_class("TextDocument"));
    // Each map view draws the overlays on top of its layers.
    for view in blueprint
        .views
        .iter()
        .filter(|v| v.origin.trim_start_matches('/') == paths::MAP)
    {
        let inc: Vec<String> = included(view).into_iter().map(|(p, _)| p).collect();
        for overlay in [
            paths::MAP_FRONTIERS,
            paths::MAP_GOAL,
            paths::MAP_PATH,
            paths::MAP_AGENT,
        ] {
            assert!(
                inc.iter().any(|p| p == overlay),
                "{} lacks {overlay}",
                view.name
            );
        }
    }
}

#[test]
fn map_every_thins_only_the_map_layers() {
    let set = load_split("val-mini").expect("val-mini is committed");
    let episode = set.episode("1004-0").expect("the demo episode exists");
    let mut config = Config::privileged_oracle();
    config.sim.max_steps = 7;
    let path = temp_rrd("every3");
    let options = RecorderOptions {
        map_every: 3,
        ground_truth: false,
        ..RecorderOptions::default()
    };
    let mut recorder =
        RerunRecorder::new(&Sink::File(path.clone()), "every3", &config, options).expect("file");
    run_episode(&config, &set, episode, Some(&mut recorder)).expect("the episode runs");
    let n = recorder.finish().expect("no logging error").steps as i64;
    let entities = read_back(&path);
    let blueprint = read_blueprint(&path);
    let _ = std::fs::remove_file(&path);
    let attributes = gamap_eval::runner::attributes_for(&config, episode).expect("curated");
    let segments = paths::attribute_segments(&attributes.channels());
    // Seven steps are too few for a frontier to have a value.
    check_blueprint(
        &blueprint,
        &entities,
        &segments,
        false,
        &[paths::PLOT_BEST_FRONTIER],
    );
    let gt_views: Vec<&str> = blueprint
        .views
        .iter()
        .filter(|v| {
            included(v)
                .iter()
                .any(|(p, _)| p == paths::GT || p.starts_with(&format!("{}/", paths::GT)))
        })
        .map(|v| v.name.as_str())
        .collect();
    assert!(
        gt_views.is_empty(),
        "ground-truth views without ground truth: {gt_views:?}"
    );
    let steps = |p: &str| -> Vec<i64> {
        entities
            .get(p)
            .map(|e| e.steps.keys().copied().collect())
            .unwrap_or_default()
    };
    let expected: Vec<i64> = (0..n).filter(|s| s % 3 == 0).collect();
    assert_eq!(steps(paths::MAP_OBSTACLE), expected);
    assert_eq!(steps(paths::MAP_GAMAP_MEAN), expected);
    assert_eq!(steps(paths::MAP_FRONTIERS), (0..n).collect::<Vec<_>>());
    assert!(!entities.contains_key(paths::GT_INSTANCE));
    assert!(!entities.contains_key(paths::GT_VIEW_POINTS));
}

#[test]
fn spawn_without_viewer_says_what_to_install() {
    // Only meaningful where `rerun` is not on PATH; the message is checked either way.
    let msg = super::VizError::ViewerNotFound.to_string();
    assert!(msg.contains("pip install rerun-sdk==0.36.3"), "{msg}");
}

#[test]
fn score_colors_follow_the_fixed_scale() {
    assert_eq!(score_color(0.0), [68, 1, 84]);
    assert_eq!(score_color(1.0), [253, 231, 37]);
    assert_eq!(score_color(0.5), [33, 145, 140]);
    // Halfway between the first two stops.
    assert_eq!(score_color(0.125), [64, 42, 112]);
    // Clamped, and NaN is grey.
    assert_eq!(score_color(-3.0), score_color(0.0));
    assert_eq!(score_color(7.0), score_color(1.0));
    assert_eq!(score_color(f32::NAN), [128, 128, 128]);
}

#[test]
fn map_points_are_grid_pixels_north_up() {
    let grid = GridSpec::new(0.05, Point2::new(-1.0, 2.0), 100, 80).expect("valid grid");
    // The centre of cell (row 0, col 0) is the bottom-left pixel's centre.
    let c = grid.cell_center(gamap_agent::mapping::Cell::new(0, 0));
    let [x, y] = map_point(&grid, c);
    assert!((x - 0.5).abs() < 1e-5 && (y - 99.5).abs() < 1e-5, "{x} {y}");
    // The grid's top-right corner is pixel (cols, 0).
    let [x, y] = map_point(&grid, Point2::new(-1.0 + 80.0 * 0.05, 2.0 + 100.0 * 0.05));
    assert!((x - 80.0).abs() < 1e-4 && y.abs() < 1e-4, "{x} {y}");
}

#[test]
fn a_disabled_recorder_does_no_work() {
    let set = load_split("val-mini").expect("val-mini is committed");
    let episode = set.episode("1004-0").expect("the demo episode exists");
    let mut config = Config::privileged_oracle();
    config.sim.max_steps = 5;
    let mut off = RerunRecorder::from_stream(
        rerun::RecordingStream::disabled(),
        &config,
        RecorderOptions::default(),
    );
    assert!(!off.is_enabled());
    let run = run_episode(&config, &set, episode, Some(&mut off)).expect("the episode runs");
    assert!(run.record.metrics.steps > 0);
    // on_step returned before logging (and before timing) anything.
    let stats = off
        .finish()
        .expect("a disabled stream has nothing to flush");
    assert_eq!(stats.steps, 0);
    assert_eq!(stats.log_time, std::time::Duration::ZERO);
}

/// `scorer = "both"`: the gradient scores of every attribute are recorded beside the patch
/// scores at every step, and the blueprint puts each attribute's two views side by side.
#[test]
fn both_scorers_are_recorded_side_by_side() {
    use gamap_agent::config::DetectorKind;
    use gamap_perception::perception::{PerceptionBackend, ScorerKind};
    let set = load_split("val-mini").expect("val-mini is committed");
    let episode = set.episode("1004-0").expect("the demo episode exists");
    let mut config = Config::privileged_oracle();
    config.perception.backend = PerceptionBackend::Clip;
    config.perception.model = gamap_task::checkout_dir()
        .join("tests/fixtures/clip-tiny")
        .display()
        .to_string();
    config.perception.scorer = ScorerKind::Both;
    config.detector.kind = DetectorKind::ZeroShot;
    // Cosines never reach 2: nothing is detected and the agent keeps looking around.
    config.detector.threshold = Some(2.0);
    config.sim.max_steps = 3;
    let path = temp_rrd("both");
    let mut recorder = RerunRecorder::new(
        &Sink::File(path.clone()),
        &episode.episode_id,
        &config,
        RecorderOptions::default(),
    )
    .expect("a temp file can be created");
    assert_eq!(recorder.method(), "patch");
    run_episode(&config, &set, episode, Some(&mut recorder)).expect("the episode runs");
    let n = recorder.finish().expect("no logging error").steps as i64;
    assert_eq!(n, 3);
    let entities = read_back(&path);
    let blueprint = read_blueprint(&path);
    let _ = std::fs::remove_file(&path);

    let attributes = gamap_eval::runner::attributes_for(&config, episode).expect("curated");
    let segments = paths::attribute_segments(&attributes.channels());
    for segment in &segments {
        for method in ["patch", "gradient"] {
            let p = paths::scoring(method, segment);
            let e = entities
                .get(&p)
                .unwrap_or_else(|| panic!("{p} missing; entities: {:?}", entities.keys()));
            // A transform and an image at every step.
            let expected: BTreeMap<i64, usize> = (0..n).map(|s| (s, 2)).collect();
            assert_eq!(e.steps, expected, "{p}");
            let title = format!("{method}: {segment}");
            let view = blueprint
                .views
                .iter()
                .find(|v| v.name == title)
                .unwrap_or_else(|| panic!("no view '{title}'"));
            assert!(included(view).contains(&(p.clone(), false)), "{title}");
        }
    }
}

#[test]
fn frontier_labels_are_short_except_the_goal() {
    assert_eq!(frontier_label(Some(0.254), 3.0, false), "0.25");
    assert_eq!(frontier_label(None, 3.0, false), "?");
    assert_eq!(frontier_label(Some(0.5), 6.84, true), "goal 0.50, 6.8 m");
    assert_eq!(
        frontier_label(Some(0.5), f32::INFINITY, true),
        "goal 0.50, unreachable"
    );
}

#[test]
fn depth_goes_to_whole_millimetres() {
    assert_eq!(depth_mm(0.5), 500);
    assert_eq!(depth_mm(1.2344), 1234);
    assert_eq!(depth_mm(1.2346), 1235);
    assert_eq!(depth_mm(0.0), 0);
    assert_eq!(depth_mm(f32::NAN), 0);
    assert_eq!(depth_mm(-1.0), 0);
    assert_eq!(depth_mm(100.0), u16::MAX);
}

#[test]
fn last_step_cuts_the_recording_but_not_the_episode() {
    let set = load_split("val-mini").expect("val-mini is committed");
    let episode = set.episode("1004-0").expect("the demo episode exists");
    let mut config = Config::privileged_oracle();
    config.sim.max_steps = 9;
    let path = temp_rrd("until");
    let options = RecorderOptions {
        last_step: Some(4),
        ground_truth: false,
        ..RecorderOptions::default()
    };
    let mut recorder =
        RerunRecorder::new(&Sink::File(path.clone()), "until", &config, options).expect("file");
    let run = run_episode(&config, &set, episode, Some(&mut recorder)).expect("the episode runs");
    assert_eq!(run.record.metrics.steps, 9, "the episode ran to its end");
    assert_eq!(recorder.finish().expect("no logging error").steps, 5);
    let entities = read_back(&path);
    let _ = std::fs::remove_file(&path);
    let steps = |p: &str| -> Vec<i64> { entities[p].steps.keys().copied().collect() };
    assert_eq!(steps(paths::RGB), (0..=4).collect::<Vec<_>>());
    let obstacle = steps(paths::MAP_OBSTACLE);
    assert!(
        obstacle.first() == Some(&0) && obstacle.last() <= Some(&4),
        "{obstacle:?}"
    );
    // The outcome (of the whole episode) sits at the last recorded step.
    assert_eq!(steps(paths::EPISODE_OUTCOME), vec![4]);
}

/// An image as the recording holds it at one step: its placement (map space), size and pixels.
struct MapImage {
    at: [f32; 2],
    width: usize,
    height: usize,
    channels: usize,
    pixels: Vec<u8>,
}

impl MapImage {
    /// The first channel of the pixel under map-space point `p`, if inside.
    fn at_map(&self, p: [f32; 2]) -> Option<u8> {
        let (x, y) = (p[0] - self.at[0], p[1] - self.at[1]);
        if x < 0.0 || y < 0.0 || x >= self.width as f32 || y >= self.height as f32 {
            return None;
        }
        let i = (y as usize * self.width + x as usize) * self.channels;
        self.pixels.get(i).copied()
    }

    /// Mirrored top to bottom: what a map drawn upside down would hold.
    fn flipped(&self) -> Self {
        let row = self.width * self.channels;
        let pixels = self.pixels.chunks(row).rev().flatten().copied().collect();
        Self { pixels, ..*self }
    }

    fn save_png(&self, path: &Path) {
        let (w, h) = (self.width as u32, self.height as u32);
        let saved = match self.channels {
            1 => image::GrayImage::from_raw(w, h, self.pixels.clone()).map(|i| i.save(path)),
            _ => image::RgbaImage::from_raw(w, h, self.pixels.clone()).map(|i| i.save(path)),
        };
        saved.expect("size matches").expect("the PNG is written");
    }
}

/// The recording store's chunks of `entity`.
fn entity_chunks(path: &Path, entity: &str) -> Vec<Chunk> {
    messages(path)
        .into_iter()
        .filter_map(|msg| match msg {
            LogMsg::ArrowMsg(store, arrow) if store.kind() == StoreKind::Recording => {
                Some(Chunk::from_arrow_msg(&arrow).expect("a chunk"))
            }
            _ => None,
        })
        .filter(|c| c.entity_path().to_string().trim_start_matches('/') == entity)
        .collect()
}

/// What a viewer shows of `component` on `entity` at `step`: the latest row logged at or
/// before it (with its step), as the viewer's latest-at query does.
fn latest_at<C: rerun::Component>(
    chunks: &[Chunk],
    component: &'static str,
    step: i64,
) -> Option<(i64, Vec<C>)> {
    let mut best: Option<(i64, Vec<C>)> = None;
    for c in chunks.iter().filter(|c| !c.is_static()) {
        let times = c.iter_component_indices(paths::STEP_TIMELINE.into(), component.into());
        let values = c.iter_component::<C>(component.into());
        for ((t, _), batch) in times.zip(values) {
            let t = t.as_i64();
            if t <= step && best.as_ref().is_none_or(|(b, _)| t >= *b) {
                best = Some((t, batch.iter().cloned().collect()));
            }
        }
    }
    best
}

/// The map image a viewer shows on `entity` at `step`: a plain image (grey or RGBA) or a
/// score class image (one class a cell).
fn map_image_at(path: &Path, entity: &str, step: i64) -> MapImage {
    use rerun::components::{ImageBuffer, ImageFormat, Translation3D};
    let chunks = entity_chunks(path, entity);
    let (_, t) = latest_at::<Translation3D>(&chunks, "Transform3D:translation", step)
        .unwrap_or_else(|| panic!("no translation at {entity} step {step}"));
    let at = [t[0].x(), t[0].y()];
    let image = ["Image", "SegmentationImage"]
        .into_iter()
        .filter_map(|archetype| {
            let buffer: &'static str = if archetype == "Image" {
                "Image:buffer"
            } else {
                "SegmentationImage:buffer"
            };
            let format: &'static str = if archetype == "Image" {
                "Image:format"
            } else {
                "SegmentationImage:format"
            };
            latest_at::<ImageBuffer>(&chunks, buffer, step)
                .zip(latest_at::<ImageFormat>(&chunks, format, step))
        })
        .max_by_key(|((s, _), _)| *s);
    let ((_, b), (_, f)) = image.unwrap_or_else(|| panic!("no image at {entity} step {step}"));
    let pixels = b[0].0.0.to_vec();
    let (width, height) = (f[0].0.width as usize, f[0].0.height as usize);
    let channels = pixels.len() / (width * height);
    MapImage {
        at,
        width,
        height,
        channels,
        pixels,
    }
}

#[test]
fn maps_are_north_up_like_the_world() {
    let set = load_split("val-mini").expect("val-mini is committed");
    let episode = set.episode("1004-0").expect("the demo episode exists");
    let mut config = Config::privileged_oracle();
    config.sim.max_steps = 12;
    let path = temp_rrd("orientation");
    let options = RecorderOptions {
        ground_truth: false,
        point_stride: 4,
        ..RecorderOptions::default()
    };
    let mut recorder =
        RerunRecorder::new(&Sink::File(path.clone()), "orientation", &config, options)
            .expect("file");
    run_episode(&config, &set, episode, Some(&mut recorder)).expect("the episode runs");
    let last = recorder.finish().expect("no logging error").steps as i64 - 1;

    use rerun::components::{Position2D, Position3D, Translation3D};
    let first = |entity: &str, component: &'static str| -> Vec<[f32; 3]> {
        let chunks = entity_chunks(&path, entity);
        match component {
            "Arrows2D:origins" => latest_at::<Position2D>(&chunks, component, last)
                .map(|(_, v)| v.iter().map(|p| [p.x(), p.y(), 0.0]).collect())
                .unwrap_or_default(),
            "Points3D:positions" => latest_at::<Position3D>(&chunks, component, last)
                .map(|(_, v)| v.iter().map(|p| [p.x(), p.y(), p.z()]).collect())
                .unwrap_or_default(),
            _ => latest_at::<Translation3D>(&chunks, component, last)
                .map(|(_, v)| v.iter().map(|p| [p.x(), p.y(), p.z()]).collect())
                .unwrap_or_default(),
        }
    };
    // The agent in both spaces, and the scale between them: that is all the mapping needs.
    let me_map = first(paths::MAP_AGENT, "Arrows2D:origins")[0];
    let me_world = first(paths::AGENT, "Transform3D:translation")[0];
    let res = config.mapping.resolution as f32;
    let to_map = |p: [f32; 3]| {
        [
            me_map[0] + (p[0] - me_world[0]) / res,
            me_map[1] - (p[1] - me_world[1]) / res,
        ]
    };
    let points = first(paths::POINTS, "Points3D:positions");
    let explored = map_image_at(&path, paths::MAP_EXPLORED, last);
    let obstacle = map_image_at(&path, paths::MAP_OBSTACLE, last);
    if let Ok(dir) = std::env::var("GAMAP_VIZ_DUMP") {
        let dir = Path::new(&dir);
        std::fs::create_dir_all(dir).expect("dump folder");
        explored.save_png(&dir.join("explored.png"));
        obstacle.save_png(&dir.join("obstacle.png"));
        map_image_at(&path, paths::MAP_GAMAP_MEAN, last).save_png(&dir.join("gamap_mean.png"));
    }
    let _ = std::fs::remove_file(&path);

    // The agent stands on explored ground.
    assert_eq!(explored.at_map(to_map(me_world)), Some(160));
    // Points of this frame at obstacle height land on obstacle cells, floor points on explored
    // cells; an upside-down map would not match.
    let fraction = |img: &MapImage, pts: &[[f32; 3]], want: u8| {
        let hits = pts
            .iter()
            .filter(|p| img.at_map(to_map(**p)) == Some(want))
            .count();
        hits as f64 / pts.len().max(1) as f64
    };
    let walls: Vec<[f32; 3]> = points
        .iter()
        .copied()
        .filter(|p| (0.2..0.7).contains(&p[2]))
        .collect();
    let floor: Vec<[f32; 3]> = points.iter().copied().filter(|p| p[2] < 0.03).collect();
    assert!(
        walls.len() > 50 && floor.len() > 50,
        "{} {}",
        walls.len(),
        floor.len()
    );
    // Obstacle cells are class 1 (white in the viewer).
    let on_walls = fraction(&obstacle, &walls, 1);
    let on_floor = fraction(&explored, &floor, 160);
    assert!(on_walls > 0.9, "{on_walls}");
    assert!(on_floor > 0.9, "{on_floor}");
    assert!(fraction(&obstacle.flipped(), &walls, 1) < 0.6);
    assert!(fraction(&explored.flipped(), &floor, 160) < on_floor);
}

/// Runs `episode` of `set` with a recorder writing to a temporary `.rrd` named `name` and
/// `also` watching the same steps; reads the file back (entities, blueprint), has the stock
/// viewer verify it, and removes it.
fn record_and_read(
    name: &str,
    config: &Config,
    options: RecorderOptions,
    episode: (
        &gamap_sim::episode::EpisodeSet,
        &gamap_sim::episode::Episode,
    ),
    also: &mut dyn gamap_eval::runner::StepObserver,
) -> (
    gamap_eval::runner::EpisodeRun,
    BTreeMap<String, Entity>,
    BlueprintDump,
) {
    let (run, path) = record_and_keep(name, config, options, episode, also);
    let entities = read_back(&path);
    let blueprint = read_blueprint(&path);
    let _ = std::fs::remove_file(&path);
    (run, entities, blueprint)
}

/// [`record_and_read`]'s run and check by the stock viewer, leaving the file (the caller
/// removes it).
fn record_and_keep(
    name: &str,
    config: &Config,
    options: RecorderOptions,
    (set, episode): (
        &gamap_sim::episode::EpisodeSet,
        &gamap_sim::episode::Episode,
    ),
    also: &mut dyn gamap_eval::runner::StepObserver,
) -> (gamap_eval::runner::EpisodeRun, PathBuf) {
    let path = temp_rrd(name);
    let mut recorder = RerunRecorder::new(
        &Sink::File(path.clone()),
        &episode.episode_id,
        config,
        options,
    )
    .expect("a temp file can be created");
    let run = run_episode(
        config,
        set,
        episode,
        Some(&mut gamap_eval::runner::Fanout(vec![&mut recorder, also])),
    )
    .expect("the episode runs");
    recorder.finish().expect("no logging error");
    viewer_verifies(&path);
    (run, path)
}

/// The map layers of every step, rendered from the agent's maps as the recorder renders them.
struct LayersOfStep {
    options: RecorderOptions,
    steps: Vec<Vec<MapLayer>>,
}

impl gamap_eval::runner::StepObserver for LayersOfStep {
    fn on_step(
        &mut self,
        _o: &gamap_task::observation::Observation,
        trace: &gamap_agent::agent::StepTrace,
        agent: &gamap_agent::agent::Agent,
        _truth: &gamap_sim::env::Privileged<'_>,
    ) {
        let segments = paths::attribute_segments(&agent.attributes().channels());
        self.steps.push(map_layers(
            agent.maps(),
            trace,
            &segments,
            &self.options,
            &ScoreScale::unit("test"),
        ));
    }
}

#[test]
fn map_layers_are_logged_when_they_change_and_show_every_steps_map() {
    let set = load_split("val-mini").expect("val-mini is committed");
    let episode = set.episode("1004-0").expect("the demo episode exists");
    let mut config = Config::privileged_oracle();
    config.sim.max_steps = 40;
    let options = RecorderOptions {
        ground_truth: false,
        point_stride: 32,
        ..RecorderOptions::default()
    };
    let mut layers = LayersOfStep {
        options: options.clone(),
        steps: Vec::new(),
    };
    let (run, path) = record_and_keep("changes", &config, options, (&set, episode), &mut layers);
    let n = run.record.metrics.steps;
    assert_eq!(layers.steps.len(), n);
    let entities = read_back(&path);
    // What the viewer shows at each step (the latest image logged) is that step's map, to the
    // pixel and placement.
    for (s, step_layers) in layers.steps.iter().enumerate() {
        for layer in step_layers {
            let shown = map_image_at(&path, &layer.path, s as i64);
            let want = match &layer.pixels {
                LayerPixels::Grey(p) | LayerPixels::Classes(p) => p,
            };
            assert_eq!(
                (shown.at, shown.width as u32, shown.height as u32),
                (
                    [layer.at[0] as f32, layer.at[1] as f32],
                    layer.size[0],
                    layer.size[1]
                ),
                "{} at {s}",
                layer.path
            );
            assert!(shown.pixels == *want, "{} at {s}: other pixels", layer.path);
        }
    }
    let _ = std::fs::remove_file(&path);
    // Logged exactly where the layer differs from the step before (map/fmm: also cleared
    // where a step has no plan after one that had).
    let layer_of = |s: usize, p: &str| layers.steps[s].iter().find(|l| l.path == p);
    let mut saved = 0;
    for path in layers.steps[0].iter().map(|l| l.path.clone()) {
        let expected: BTreeSet<i64> = (0..n)
            .filter(|&s| {
                let now = layer_of(s, &path);
                let before = s.checked_sub(1).and_then(|b| layer_of(b, &path));
                match now {
                    Some(l) => before != Some(l),
                    None => s == 0 || before.is_some(),
                }
            })
            .map(|s| s as i64)
            .collect();
        let logged: BTreeSet<i64> = entities[&path].steps.keys().copied().collect();
        assert_eq!(logged, expected, "{path}");
        saved += n - logged.len();
    }
    // Some layer stays unchanged over some steps (turning in explored space, STOP).
    assert!(saved > 0, "every layer changed at every step");
}

/// Each step's storey, as the agent said it.
#[derive(Default)]
struct StoreyOfStep(Vec<usize>);

impl gamap_eval::runner::StepObserver for StoreyOfStep {
    fn on_step(
        &mut self,
        _o: &gamap_task::observation::Observation,
        trace: &gamap_agent::agent::StepTrace,
        _agent: &gamap_agent::agent::Agent,
        _truth: &gamap_sim::env::Privileged<'_>,
    ) {
        self.0.push(trace.storey);
    }
}

#[test]
fn a_multi_storey_recording_keeps_each_storeys_maps_in_a_tree_of_its_own() {
    use gamap_agent::config::{Method, StoreyMode};
    // s20001-2: the bed is a storey up; nearest-frontier takes the stairs (tests/it/storeys.rs).
    let set = load_split("hm3d-like-val-mini").expect("committed");
    let episode = set.episode("s20001-2").expect("in the split");
    let mut config = Config::privileged_oracle();
    config.policy.method = Method::NearestFrontier;
    config.agent.storeys = StoreyMode::Multi;
    let options = RecorderOptions {
        ground_truth: false,
        point_stride: 32,
        score_stride: 16,
        ..RecorderOptions::default()
    };
    let mut storeys = StoreyOfStep::default();
    let (run, entities, blueprint) =
        record_and_read("storeys", &config, options, (&set, episode), &mut storeys);
    assert!(run.record.metrics.success, "{:?}", run.record.metrics);
    let steps_on = |k: usize| -> BTreeSet<i64> {
        storeys
            .0
            .iter()
            .enumerate()
            .filter(|(_, s)| **s == k)
            .map(|(i, _)| i as i64)
            .collect()
    };
    assert!(
        !steps_on(1).is_empty(),
        "the agent reached the second storey"
    );
    let steps_of = |p: &str| -> BTreeSet<i64> {
        entities
            .get(p)
            .map(|e| e.steps.keys().copied().collect())
            .unwrap_or_default()
    };
    // Each storey's tree holds its overlays at exactly the steps spent on it, and its map
    // layers at some of those (where they changed).
    let images = [
        paths::MAP_EXPLORED,
        paths::MAP_OBSTACLE,
        paths::MAP_GAMAP_MEAN,
    ];
    for k in 0..2 {
        for layer in paths::STOREY_LAYERS {
            let logged = steps_of(&paths::on_storey(layer, k));
            if images.contains(&layer) {
                assert!(
                    !logged.is_empty() && logged.is_subset(&steps_on(k)),
                    "{layer} of storey {k}"
                );
            } else {
                assert_eq!(logged, steps_on(k), "{layer} of storey {k}");
            }
        }
    }
    assert!(!entities.keys().any(|e| e.starts_with("map/storey_2")));
    // `map/` follows the agent: its layers change with the storey.
    let changes: BTreeSet<i64> = (1..storeys.0.len())
        .filter(|&s| storeys.0[s] != storeys.0[s - 1])
        .map(|s| s as i64)
        .collect();
    assert!(!changes.is_empty());
    for layer in images {
        assert!(changes.is_subset(&steps_of(layer)), "{layer}");
    }
    // The layout's last blueprint has a view per storey, each on its own tree.
    for k in 0..2 {
        let name = format!("Storey {k}: GA score map");
        let view = blueprint
            .views
            .iter()
            .find(|v| v.name == name)
            .unwrap_or_else(|| panic!("no view {name}: {:?}", blueprint.views));
        assert_eq!(view.origin.trim_start_matches('/'), paths::map_storey(k));
        let shown: Vec<String> = included(view).into_iter().map(|(p, _)| p).collect();
        for layer in paths::STOREY_LAYERS {
            assert!(
                shown.contains(&paths::on_storey(layer, k)),
                "{name}: {layer}"
            );
        }
    }
}

#[test]
fn a_one_storey_recording_has_no_storey_trees() {
    let set = load_split("val-mini").expect("val-mini is committed");
    let episode = set.episode("1004-0").expect("exists");
    let mut config = Config::privileged_oracle();
    config.sim.max_steps = 5;
    let (_, entities, blueprint) = record_and_read(
        "one-storey",
        &config,
        RecorderOptions::default(),
        (&set, episode),
        &mut StoreyOfStep::default(),
    );
    assert!(!entities.keys().any(|e| e.starts_with("map/storey_")));
    assert!(
        !blueprint
            .views
            .iter()
            .any(|v| v.name.starts_with("Storey "))
    );
}

#[test]
fn score_classes_cover_the_scale_in_254_steps_with_never_scored_transparent() {
    use super::recorder::score_class;
    assert_eq!(score_class(f32::NAN), 0);
    assert_eq!(score_class(f32::NEG_INFINITY), 0);
    assert_eq!(score_class(0.0), 1);
    assert_eq!(score_class(-0.3), 1, "clamped like the colour scale");
    assert_eq!(score_class(1.0), 255);
    assert_eq!(score_class(7.0), 255);
    // 0.5 · 254 = 127 steps above class 1.
    assert_eq!(score_class(0.5), 128);
    // A class stands for its score to within half a step.
    for i in 0..=1000 {
        let v = i as f32 / 1000.0;
        let back = f32::from(score_class(v) - 1) / 254.0;
        assert!((back - v).abs() <= 0.5 / 254.0 + 1e-6, "{v} -> {back}");
    }
}

/// The static rows of `component` on `entity`.
fn static_component<C: rerun::Component>(
    path: &Path,
    entity: &str,
    component: &'static str,
) -> Vec<C> {
    entity_chunks(path, entity)
        .iter()
        .filter(|c| c.is_static())
        .flat_map(|c| {
            c.iter_component::<C>(component.into())
                .flat_map(|batch| batch.iter().cloned().collect::<Vec<_>>())
                .collect::<Vec<_>>()
        })
        .collect()
}

#[test]
fn score_layers_are_labelled_on_the_models_range_and_the_legend_is_logged() {
    use rerun::components::{AnnotationContext, ImageBuffer, ImageFormat};
    let config = Config::default();
    let scale = gamap_perception::perception::score_scale(&config.perception)
        .expect("the default model is committed");
    // The default model's measured range, not 0 to 1 (its cosines are mostly below 0.4).
    assert!(scale.lo < -0.1 && scale.hi < 0.6, "{scale:?}");
    let path = temp_rrd("scale");
    let recorder = RerunRecorder::new(
        &Sink::File(path.clone()),
        "scale",
        &config,
        RecorderOptions::default(),
    )
    .expect("a temp file can be created");
    recorder.finish().expect("no logging error");
    let contexts: Vec<AnnotationContext> =
        static_component(&path, paths::MAP, "AnnotationContext:context");
    let classes = &contexts.first().expect("map/ has its annotation context").0;
    let label = |id: u16| -> String {
        let c = classes
            .iter()
            .find(|c| c.class_id.0 == id)
            .unwrap_or_else(|| panic!("class {id}"));
        c.class_description
            .info
            .label
            .as_ref()
            .map(|l| l.as_str().to_string())
            .unwrap_or_default()
    };
    // Class 1 is the low end, 255 the high end, 128 the middle: each says its score.
    // The ends also hold the scores clamped to them.
    assert_eq!(label(1), format!("score <= {:.3}", scale.lo));
    assert_eq!(label(255), format!("score >= {:.3}", scale.hi));
    assert_eq!(
        label(128),
        format!("score {:.3}", (scale.lo + scale.hi) / 2.0)
    );
    assert_eq!(label(0), "never scored");
    // A score a recording maps to a class is labelled with that score, to the class's width.
    let v = scale.lo + 0.37 * (scale.hi - scale.lo);
    assert_eq!(
        label(10),
        format!(
            "score {:.3}",
            scale.lo + 9.0 / 254.0 * (scale.hi - scale.lo)
        )
    );
    let class = super::recorder::score_class(scale.position(v));
    let shown: f32 = label(u16::from(class))
        .trim_start_matches("score ")
        .parse()
        .unwrap();
    assert!(
        (shown - v).abs() <= (scale.hi - scale.lo) / 254.0,
        "{shown} for {v}"
    );
    // The legend is the picture of this scale, logged once.
    let want = crate::pictures::score_legend_picture(&scale);
    let buffers: Vec<ImageBuffer> = static_component(&path, paths::LEGEND_GA_SCORE, "Image:buffer");
    let formats: Vec<ImageFormat> = static_component(&path, paths::LEGEND_GA_SCORE, "Image:format");
    assert_eq!(buffers.len(), 1);
    assert_eq!(
        (formats[0].0.width, formats[0].0.height),
        (want.width(), want.height())
    );
    assert!(buffers[0].0.0.to_vec() == *want.as_raw());
    let _ = std::fs::remove_file(&path);
}

/// Whether `small` appears in `big` pixel for pixel, somewhere.
fn contains_picture(big: &image::RgbImage, small: &image::RgbImage) -> bool {
    let (bw, bh, sw, sh) = (big.width(), big.height(), small.width(), small.height());
    if sw > bw || sh > bh {
        return false;
    }
    (0..=bh - sh).any(|y| {
        (0..=bw - sw).any(|x| {
            (0..sh).all(|dy| {
                (0..sw).all(|dx| big.get_pixel(x + dx, y + dy) == small.get_pixel(dx, dy))
            })
        })
    })
}

/// The step figure of a step partway through an episode, and what it is drawn from.
struct FigureAt {
    step: usize,
    scale: ScoreScale,
    seen: Option<(image::RgbImage, Vec<image::RgbImage>)>,
    trails: crate::pictures::StoreyTrails,
}

impl gamap_eval::runner::StepObserver for FigureAt {
    fn on_step(
        &mut self,
        _o: &gamap_task::observation::Observation,
        trace: &gamap_agent::agent::StepTrace,
        agent: &gamap_agent::agent::Agent,
        _truth: &gamap_sim::env::Privileged<'_>,
    ) {
        let trail = self.trails.push(trace).to_vec();
        if trace.step != self.step {
            return;
        }
        let maps = agent.maps();
        let b = maps.explored_box().expect("explored by now");
        let px = (crate::pictures::fused_px(b) / 2).max(1);
        let channels = (0..maps.channels())
            .map(|c| {
                let img =
                    crate::pictures::layer_image(maps, b, maps.channel(c).unwrap(), &self.scale);
                let (w, h) = (img.width() * px, img.height() * px);
                image::imageops::resize(&img, w, h, image::imageops::FilterType::Nearest)
            })
            .collect();
        let figure = crate::pictures::step_figure(trace, agent, &trail, &self.scale);
        self.seen = Some((figure, channels));
    }
}

#[test]
fn the_step_figure_holds_each_channels_map_and_the_fused_map_on_one_scale() {
    let set = load_split("val-mini").expect("val-mini is committed");
    let episode = set.episode("1004-0").expect("the demo episode exists");
    let mut config = Config::privileged_oracle();
    config.sim.max_steps = 30;
    let mut at = FigureAt {
        step: 20,
        // Not the oracle's 0-1, so that a figure that ignored its scale would differ.
        scale: ScoreScale {
            lo: 0.2,
            hi: 0.6,
            source: "test".into(),
        },
        seen: None,
        trails: Default::default(),
    };
    run_episode(&config, &set, episode, Some(&mut at)).expect("the episode runs");
    let (figure, channels) = at.seen.expect("step 20 was reached");
    assert!(channels.len() >= 2, "GAMap has several channels");
    // Each channel's own map, drawn on the scale, is in the figure whole (its panel).
    for (c, panel) in channels.iter().enumerate() {
        assert!(
            contains_picture(&figure, panel),
            "channel {c}'s map is not in the figure"
        );
    }
    // The colour bar runs through viridis' ends.
    assert!(figure.pixels().any(|p| p.0 == crate::colour::viridis(1.0)));
    assert!(figure.pixels().any(|p| p.0 == crate::colour::viridis(0.0)));
}
