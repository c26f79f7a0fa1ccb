//! The committed val results (`docs/results/val/<method>/`, made with the first default
//! model sim-clip, `docs/results/val-sim-clip-2/<method>/`, sim-clip-2 with whole-patch
//! detection, `docs/results/val-grad-cam/<method>/`, Grad-CAM keeping every detected pixel,
//! and `docs/results/val-drop-nearest/<method>/`, the default's, and points of the val sweep
//! `docs/results/sweep-val/<point>/`) reproduce: a
//! sample of their episodes, run again with the folder's own `config.toml`, gives the same
//! record field for field (wall-clock timings aside). Guards every change that must not alter behaviour.

use std::path::Path;

use gamap::config::Config;
use gamap::eval::failure::DecisiveKind;
use gamap::eval::runner::run_episode;
use gamap::sim::episode::load_split;
use serde_json::Value;

/// Fields that measure the machine, not the episode.
const TIMINGS: [&str; 3] = ["seconds", "perception_ms_mean", "step_ms_mean"];

/// Analysis fields added to records after the committed results were made (derived from the
/// same run; the agent's behaviour is unchanged): compared only where the committed line has
/// them.
const ADDED_LATER: [&str; 1] = ["decisive"];

/// Episodes chosen to cover each outcome: successes, missed detections and false stops,
/// planning failures; short and long (up to 79 steps), exploring and not.
const SAMPLE: [(&str, &[&str]); 3] = [
    ("gamap", &["1014-4", "1029-3", "1002-2", "1006-0", "1000-3"]),
    ("nearest-frontier", &["1006-0", "1011-3", "1010-0"]),
    ("categorical", &["1015-3", "1031-0", "1006-5", "1010-1"]),
];

fn without_timings(mut v: Value) -> Value {
    if let Value::Object(map) = &mut v {
        for key in TIMINGS {
            map.remove(key);
        }
    }
    v
}

/// sim-clip-2's val records with whole-patch detection: a success, a false stop, a planning
/// near miss and a missed detection (192 steps).
const SAMPLE_SIM_CLIP_2: [&str; 4] = ["1010-3", "1010-0", "1031-1", "1031-3"];

/// The previous default's val records (Grad-CAM localisation, every pixel kept): a success, a false stop on a sofa after
/// 4 steps, a sofa STOP 1.8 m short, and a missed toilet (192 steps).
const SAMPLE_GRAD_CAM: [&str; 4] = ["1010-3", "1036-2", "1043-4", "1031-3"];

/// The default's val records (Grad-CAM, the nearest 40 % of a detection's pixels left out of
/// the target): a sofa found in 18 steps (1.8 m short before), a false stop on a sofa after 4
/// steps, a sofa STOP short of its view points, and a missed toilet (192 steps).
const SAMPLE_DROP_NEAREST: [&str; 4] = ["1043-4", "1036-2", "1037-4", "1031-3"];

fn reproduce(method: &str, ids: &[&str]) {
    reproduce_in("docs/results/val", method, ids);
}

/// The committed records of `folder/method`, one JSON value per line of its `episodes.jsonl`.
fn committed_records(folder: &str, method: &str) -> Vec<Value> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join(folder)
        .join(method);
    std::fs::read_to_string(dir.join("episodes.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

fn reproduce_in(folder: &str, method: &str, ids: &[&str]) {
    reproduce_split(folder, "val", method, ids);
}

fn reproduce_split(folder: &str, split: &str, method: &str, ids: &[&str]) {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join(folder)
        .join(method);
    let config = Config::load(&dir.join("config.toml")).expect("the committed config loads");
    let committed = committed_records(folder, method);
    let set = load_split(split).unwrap();
    for id in ids {
        let old = committed
            .iter()
            .find(|r| r["episode_id"] == *id)
            .unwrap_or_else(|| panic!("{method}: {id} is not in the committed results"));
        let episode = set.episode(id).unwrap();
        let run = run_episode(&config, &set, episode, None).unwrap();
        // Through the same text form as the committed line (serde_json's float parsing may be
        // one unit in the last place off, the same way for the same text).
        let mut new: Value =
            serde_json::from_str(&serde_json::to_string(&run.record).unwrap()).unwrap();
        for key in ADDED_LATER {
            if old.get(key).is_none()
                && let Value::Object(map) = &mut new
            {
                map.remove(key);
            }
        }
        assert_eq!(
            without_timings(new),
            without_timings(old.clone()),
            "{method} episode {id} no longer reproduces its committed record"
        );
        // Every failure names the steps that decided it, of the kinds its detail implies.
        let r = &run.record;
        assert_eq!(
            r.metrics.success,
            r.decisive.is_empty(),
            "{method} {id}: {:?}",
            r.decisive
        );
        let kinds: Vec<DecisiveKind> = r.decisive.iter().map(|d| d.kind).collect();
        match r.extra.get("failure_detail").and_then(Value::as_str) {
            Some("missed") => assert_eq!(kinds[0], DecisiveKind::GoalFirstInView, "{id}"),
            Some("false-stop") => assert_eq!(kinds.last(), Some(&DecisiveKind::Stopped), "{id}"),
            _ => {}
        }
        assert!(
            r.decisive.iter().all(|d| d.step < r.metrics.steps),
            "{id}: {:?}",
            r.decisive
        );
    }
}

#[test]
fn committed_gamap_val_records_reproduce() {
    reproduce(SAMPLE[0].0, SAMPLE[0].1);
}

#[test]
fn committed_fbe_val_records_reproduce() {
    reproduce(SAMPLE[1].0, SAMPLE[1].1);
}

#[test]
fn committed_cow_val_records_reproduce() {
    reproduce(SAMPLE[2].0, SAMPLE[2].1);
}

#[test]
fn committed_gamap_val_records_of_the_default_model_reproduce() {
    reproduce_in("docs/results/val-sim-clip-2", "gamap", &SAMPLE_SIM_CLIP_2);
}

#[test]
fn committed_gamap_val_records_of_grad_cam_keeping_every_pixel_reproduce() {
    reproduce_in("docs/results/val-grad-cam", "gamap", &SAMPLE_GRAD_CAM);
}

#[test]
fn committed_gamap_val_records_of_the_default_config_reproduce() {
    reproduce_in(
        "docs/results/val-drop-nearest",
        "gamap",
        &SAMPLE_DROP_NEAREST,
    );
}

/// Points of the committed val sweep (`docs/results/sweep-val`), one episode each that the point
/// and the default decide differently, so the override is seen to act: the level maximum and
/// temporal averaging solve what the default does not (1007-4, 1037-4), replacement fails where
/// it succeeds (1049-4), Grad-CAM scoring solves 1012-3 in 36 steps, the GA map from the whole
/// frame alone solves 1009-1, and two levels fail 1046-3.
const SAMPLE_SWEEP: [(&str, &str); 6] = [
    ("agg_max", "1007-4"),
    ("fusion_average", "1037-4"),
    ("fusion_replacement", "1049-4"),
    ("scorer_gradient", "1012-3"),
    ("levels1", "1009-1"),
    ("levels2", "1046-3"),
];

#[test]
fn committed_val_sweep_points_reproduce() {
    let committed_success = |point: &str, id: &str| -> bool {
        committed_records("docs/results/sweep-val", point)
            .into_iter()
            .find(|r| r["episode_id"] == id)
            .unwrap_or_else(|| panic!("{point}: {id} is not in the committed results"))["success"]
            .as_bool()
            .unwrap()
    };
    for (point, id) in SAMPLE_SWEEP {
        assert_ne!(
            committed_success(point, id),
            committed_success("guidance_gamap", id),
            "{point} and the default decide {id} alike"
        );
        reproduce_in("docs/results/sweep-val", point, &[id]);
    }
}

/// The default config is the one the newest committed results (`docs/results/val-drop-nearest`)
/// were made with; `docs/results/val-grad-cam` holds the previous default's (every detected
/// pixel in the target, config `26d7b36a3d0394cf`), `docs/results/val-sim-clip-2` the one
/// before (whole-patch localisation, `c9737763cd919eef`) and `docs/results/val` the first
/// (sim-clip, `0681289f862b9ce6`), each reproduced through its own `config.toml`.
#[test]
fn the_default_config_is_the_one_the_committed_results_were_made_with() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/results");
    let load = |folder: &str| Config::load(&root.join(folder).join("config.toml")).unwrap();
    assert_eq!(load("val-drop-nearest/gamap"), Config::default());
    assert_eq!(Config::default().hash(), "e489ccbe861a190a");
    let grad_cam = load("val-grad-cam/gamap");
    assert_eq!(grad_cam.hash(), "26d7b36a3d0394cf");
    assert_eq!(grad_cam.detector.drop_nearest_fraction, 0.0);
    let previous = load("val-sim-clip-2/gamap");
    assert_eq!(previous.hash(), "c9737763cd919eef");
    assert!(previous.detector.localisation.is_patch());
    let first = load("val/gamap");
    assert_eq!(first.hash(), "0681289f862b9ce6");
    assert_eq!(first.perception.model, "sim-clip");
}

/// habitat's clipped depth changes nothing by itself: the readings it adds (5 m for "farther",
/// 0.5 m for "nearer or no return") are not surfaces to the agent, so with `far_is_free` off the
/// default's committed records come out again (only the config's hash differs).
#[test]
fn committed_default_records_reproduce_under_habitats_depth_convention() {
    let folder = "docs/results/val-drop-nearest";
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join(folder)
        .join("gamap");
    let mut config = Config::load(&dir.join("config.toml")).unwrap();
    config.sim.depth_convention = gamap::sim::env::DepthConvention::Habitat;
    let committed = committed_records(folder, "gamap");
    let set = load_split("val").unwrap();
    for id in ["1043-4", "1036-2"] {
        let old = committed.iter().find(|r| r["episode_id"] == id).unwrap();
        let run = run_episode(&config, &set, set.episode(id).unwrap(), None).unwrap();
        let mut new: Value =
            serde_json::from_str(&serde_json::to_string(&run.record).unwrap()).unwrap();
        let mut old = without_timings(old.clone());
        assert_ne!(new["config_hash"], old["config_hash"]);
        for v in [&mut new, &mut old] {
            v.as_object_mut().unwrap().remove("config_hash");
        }
        assert_eq!(without_timings(new), old, "{id}");
    }
}

/// The habitat-depth run (`docs/results/val-habitat-depth/gamap`): an episode the far bound's
/// free space changed (105 steps against the default's 212).
#[test]
fn committed_habitat_depth_val_records_reproduce() {
    reproduce_in("docs/results/val-habitat-depth", "gamap", &["1024-2"]);
}

/// The HM3D-like val-mini runs with oracle perception: one-storey agents (a same-storey
/// success, a goal downstairs out of reach) and the agent on every storey (`[agent] storeys =
/// "multi"`: goals up and down the stairs found, a failure, GAMap's stair episodes).
#[test]
fn committed_hm3d_like_val_mini_oracle_records_reproduce() {
    let split = "hm3d-like-val-mini";
    let single = "docs/results/hm3d-like-val-mini-oracle";
    reproduce_split(single, split, "nearest-frontier", &["s20003-0", "s20000-0"]);
    let multi = "docs/results/hm3d-like-val-mini-oracle-multi";
    reproduce_split(
        multi,
        split,
        "nearest-frontier",
        &["s20001-2", "s20000-0", "s20005-2"],
    );
    reproduce_split(multi, split, "gamap", &["s20004-1"]);
    // VLFM-style, and a flight down refused at its foot (`s20005-0`, docs/storeys.md).
    reproduce_split(multi, split, "value-map", &["s20001-2", "s20005-0"]);
}

#[test]
fn committed_hm3d_like_val_oracle_records_reproduce() {
    // The whole split with and without the agent on every storey (nearest-frontier, oracle):
    // a same-storey success, a start on a flight, a goal upstairs found, one downstairs (the
    // flight followed on its axis to the floor below), an early give-up.
    let folder = "docs/results/hm3d-like-val-oracle";
    reproduce_split(
        folder,
        "hm3d-like-val",
        "nearest-frontier",
        &["s20000-3", "s20003-3"],
    );
    reproduce_split(
        folder,
        "hm3d-like-val",
        "nearest-frontier-multi",
        &["s20003-3", "s20016-1", "s20050-1", "s20087-8"],
    );
}
