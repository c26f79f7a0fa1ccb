//! Records a short episode to a real `.rrd` file and reads it back with Rerun's own decoder.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use nalgebra::Point2;
use rerun::external::re_log_encoding::DecoderApp;
use rerun::log::{Chunk, LogMsg};

use super::paths;
use super::recorder::{RecorderOptions, RerunRecorder, Sink, map_point, score_color};
use crate::config::Config;
use crate::eval::runner::run_episode;
use crate::mapping::GridSpec;
use crate::sim::episode::load_split;

/// What a recording holds per entity: rows per `step` value, and static rows.
#[derive(Default, Debug)]
struct Entity {
    steps: BTreeMap<i64, usize>,
    static_rows: usize,
}

fn read_back(path: &Path) -> BTreeMap<String, Entity> {
    let file = std::fs::File::open(path).expect("the recording was written");
    let mut out: BTreeMap<String, Entity> = BTreeMap::new();
    let decoder = DecoderApp::decode_eager(std::io::BufReader::new(file))
        .expect("the file starts like an .rrd");
    for msg in decoder {
        let msg = msg.expect("every message decodes");
        let LogMsg::ArrowMsg(_, arrow) = msg else {
            continue;
        };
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

/// The `rerun` CLI of the matching version: the project's `.venv` (`pip install
/// rerun-sdk==0.36.3`), else `PATH`.
fn rerun_cli() -> Option<PathBuf> {
    let venv = Path::new(env!("CARGO_MANIFEST_DIR")).join(".venv/bin/rerun");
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
    let mut config = Config::default();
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
    assert_eq!(n, run.record.steps, "one on_step per action");

    let entities = read_back(&path);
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

    let attributes = crate::eval::runner::attributes_for(&config, episode).expect("curated");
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
        paths::MAP_FMM,
        paths::PLOT_STEP_TIME,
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
            // map/fmm holds a transform and an image when a plan exists, a clear otherwise.
            let expected = if p == paths::MAP_FMM { 1..=2 } else { 1..=1 };
            assert!(expected.contains(&rows_at(p, s).unwrap_or(0)), "{p} at {s}");
        }
    }
    // A transform and an image (or pinhole) per step.
    let mut twice: Vec<String> = [
        paths::CAMERA,
        paths::MAP_OBSTACLE,
        paths::MAP_EXPLORED,
        paths::MAP_GAMAP_MEAN,
    ]
    .map(String::from)
    .to_vec();
    twice.extend(segments.iter().map(|s| paths::map_gamap(s)));
    twice.extend(segments.iter().map(|s| paths::scoring("oracle", s)));
    for p in &twice {
        assert_eq!(steps_of(p), all_steps, "{p}");
        assert!((0..n as i64).all(|s| rows_at(p, s) == Some(2)), "{p}");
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
}

#[test]
fn map_every_thins_only_the_map_layers() {
    let set = load_split("val-mini").expect("val-mini is committed");
    let episode = set.episode("1004-0").expect("the demo episode exists");
    let mut config = Config::default();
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
    let _ = std::fs::remove_file(&path);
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
    let c = grid.cell_center(crate::mapping::Cell::new(0, 0));
    let [x, y] = map_point(&grid, c);
    assert!((x - 0.5).abs() < 1e-5 && (y - 99.5).abs() < 1e-5, "{x} {y}");
    // The grid's top-right corner is pixel (cols, 0).
    let [x, y] = map_point(&grid, Point2::new(-1.0 + 80.0 * 0.05, 2.0 + 100.0 * 0.05));
    assert!((x - 80.0).abs() < 1e-4 && y.abs() < 1e-4, "{x} {y}");
}
