//! The HM3D-like benchmark: multi-storey houses on the scene-file path. The committed splits
//! regenerate from their seeds, follow HM3D v1's generator rules when measured independently
//! (navmesh paths, island radii, rendered coverage), run through the ordinary `World` path, and
//! an exported house loads back to the same frames and navmesh.

use std::path::PathBuf;

use gamap::config::Config;
use gamap::eval::runner::run_episode;
use gamap::geometry::Pose2;
use gamap::sim::env::SimConfig;
use gamap::sim::env::Simulator;
use gamap::sim::env::shortest_path::PrivilegedShortestPathAgent;
use gamap::sim::episode::objectnav_v1::{
    StoreyedSplitSpec, V1Params, draw_episodes, instance_bounds, island_radii, scene_goals,
    storeyed_scene_for_episodes,
};
use gamap::sim::episode::{EpisodeSet, goal_key, habitat_to_world, load_split};
use gamap::sim::export::{TextureFiles, export_split};
use gamap::sim::house::storeyed::{generate_storeyed_house, storeyed_seed};
use gamap::sim::nav::Navigability;
use gamap::sim::render::{BakeParams, Frame};
use gamap::sim::scene::SceneSource;
use gamap::sim::scene::file::{ReadOptions, load_scene};
use gamap::sim::world::{World, navmesh_params};

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("gamap-hm3d-like-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn scene_part(
    set: &EpisodeSet,
    scene_id: &str,
) -> (Vec<serde_json::Value>, Vec<serde_json::Value>) {
    let episodes = set
        .episodes
        .iter()
        .filter(|e| e.scene_id == scene_id)
        .map(|e| serde_json::to_value(e).unwrap())
        .collect();
    let base = scene_id.rsplit('/').next().unwrap();
    let goals = set
        .goals_by_category
        .iter()
        .filter(|(k, _)| k.starts_with(&format!("{base}_")))
        .map(|(k, v)| serde_json::json!({ k: v }))
        .collect();
    (episodes, goals)
}

#[test]
fn a_sample_of_the_committed_splits_regenerates_byte_for_byte_and_the_splits_nest() {
    let mini = load_split("hm3d-like-val-mini").unwrap();
    let val = load_split("hm3d-like-val").unwrap();
    let calib = load_split("hm3d-like-calib").unwrap();
    assert_eq!(mini.episodes.len(), 30);
    // A sample of houses, byte for byte (as JSON values: the file's own encoding): two of
    // val-mini's (so of val's) and one of calib's.
    let config = SimConfig::default();
    let (mini_spec, calib_spec) = (StoreyedSplitSpec::val_mini(), StoreyedSplitSpec::calib());
    let sample = [
        (&mini, &mini_spec, mini_spec.house_seeds[0]),
        (&mini, &mini_spec, mini_spec.house_seeds[7]),
        (&calib, &calib_spec, calib_spec.house_seeds[3]),
    ];
    for (committed, spec, seed) in sample {
        let scene = storeyed_scene_for_episodes(seed, &config).unwrap();
        let goals = scene_goals(&scene, &config, &V1Params::default()).unwrap();
        let fresh = draw_episodes(
            &scene,
            &goals,
            spec.episodes_per_house,
            spec.seed ^ seed.rotate_left(32),
            &format!("s{seed}"),
            &V1Params::default(),
        );
        let id = scene.scene_id.clone();
        assert!(
            !scene_part(committed, &id).0.is_empty(),
            "house {seed} has episodes"
        );
        assert_eq!(
            scene_part(&fresh, &id),
            scene_part(committed, &id),
            "house {seed}"
        );
    }
    // val-mini is the first three episodes of val's first ten houses.
    for e in &mini.episodes {
        let v = val.episode(&e.episode_id).unwrap();
        assert_eq!(
            serde_json::to_value(v).unwrap(),
            serde_json::to_value(e).unwrap()
        );
    }
    // Sizes the issue asks for; the splits' houses are disjoint.
    let houses = |s: &EpisodeSet| {
        s.episodes
            .iter()
            .map(|e| storeyed_seed(&e.scene_id).unwrap())
            .collect::<std::collections::BTreeSet<u64>>()
    };
    assert!(val.episodes.len() >= 1000 && houses(&val).len() >= 100);
    assert!(houses(&val).is_disjoint(&houses(&calib)));
    assert_eq!(calib.episodes.len(), 60);
}

#[test]
fn episodes_follow_the_v1_generator_when_measured_independently() {
    let set = load_split("hm3d-like-val-mini").unwrap();
    let params = V1Params::default();
    let mut scenes: Vec<&str> = set.episodes.iter().map(|e| e.scene_id.as_str()).collect();
    scenes.dedup();
    let mut cross_storey = 0;
    for scene_id in scenes.iter().take(4) {
        let seed = storeyed_seed(scene_id).unwrap();
        // The world the evaluation runs in (the fine bake), loaded by its scene id.
        let world = World::load(&SceneSource::BuiltIn, scene_id, &SimConfig::default()).unwrap();
        let Navigability::Mesh(navmesh) = world.navigability() else {
            panic!("{scene_id} runs on a navmesh")
        };
        let radii = island_radii(navmesh);
        let house = generate_storeyed_house(seed);
        let bounds = instance_bounds(&house.mesh_scene(&BakeParams {
            texel_m: 0.25,
            page_size: 1024,
            ..BakeParams::default()
        }))
        .unwrap();
        for e in set.episodes.iter().filter(|e| e.scene_id == *scene_id) {
            let start = habitat_to_world(e.start_position);
            let island = navmesh
                .island_at(&start)
                .expect("the start is on the navmesh");
            assert!(
                radii[island] >= params.island_radius,
                "{}: island radius {}",
                e.episode_id,
                radii[island]
            );
            let goals = set.goals(e);
            assert!(!goals.is_empty());
            // Every goal of the category is reachable; the nearest is the episode's distance.
            let mut nearest = (f64::INFINITY, 0);
            for g in goals {
                let points: Vec<_> = g
                    .view_points
                    .iter()
                    .map(|v| habitat_to_world(v.agent_state.position))
                    .collect();
                let d = navmesh
                    .geodesic_distance(&start, &points)
                    .unwrap_or_else(|| {
                        panic!("{}: goal {} unreachable", e.episode_id, g.object_id)
                    });
                if d < nearest.0 {
                    nearest = (d, g.object_id);
                }
            }
            assert!(
                (nearest.0 - e.info.geodesic_distance).abs() < 2e-3,
                "{}: {} vs {}",
                e.episode_id,
                nearest.0,
                e.info.geodesic_distance
            );
            assert!((params.near..=params.far).contains(&e.info.geodesic_distance));
            assert_eq!(e.info.closest_goal_object_id, Some(nearest.1));
            let closest = goals.iter().find(|g| g.object_id == nearest.1).unwrap();
            let euclid = (habitat_to_world(closest.position) - start).norm();
            assert!((euclid - e.info.euclidean_distance).abs() < 2e-3);
            let goal_z = habitat_to_world(closest.view_points[0].agent_state.position).z;
            cross_storey += usize::from(house.storey_at(start.z) != house.storey_at(goal_z));
            // View points: within 1 m of the object's box, and the object is seen from them
            // (a few per goal, rendered at full resolution here).
            for g in goals {
                let (lo, hi) = bounds[&(g.object_id as u16)];
                for v in g
                    .view_points
                    .iter()
                    .step_by((g.view_points.len() / 3).max(1))
                {
                    let p = habitat_to_world(v.agent_state.position);
                    let d = |a: f64, b: f64, x: f64| (a - x).max(0.0).max(x - b);
                    let (dx, dy) = (d(lo.x, hi.x, p.x), d(lo.y, hi.y, p.y));
                    assert!(
                        (dx * dx + dy * dy).sqrt() <= params.view_max_distance + 0.06,
                        "{}: view point {p:?} far from {}",
                        e.episode_id,
                        g.object_id
                    );
                    let yaw = gamap::sim::episode::habitat_rotation_to_yaw(v.agent_state.rotation);
                    let config = SimConfig::default();
                    let mut frame = Frame::new(config.width, config.height);
                    world.render(&config, &Pose2::new(p.x, p.y, yaw), p.z, &mut frame);
                    let seen = frame
                        .instance
                        .iter()
                        .filter(|&&id| u64::from(id) == g.object_id)
                        .count();
                    assert!(
                        seen > 0,
                        "{}: object {} not seen from {p:?}",
                        e.episode_id,
                        g.object_id
                    );
                }
            }
        }
    }
    // v1 has no same-storey check: some episodes start on another storey than their goal.
    assert!(cross_storey > 0);
}

#[test]
fn hm3d_like_episodes_run_and_the_shortest_path_climbs_the_stairs() {
    let set = load_split("hm3d-like-val-mini").unwrap();
    let config = Config::privileged_oracle();
    for e in set.episodes.iter().take(2) {
        let run = run_episode(&config, &set, e, None).unwrap().record;
        assert_eq!(run.scene_id, e.scene_id);
        assert!(run.metrics.steps > 0);
    }
    // An episode whose goal is a storey above its start.
    let upstairs = set
        .episodes
        .iter()
        .find(|e| {
            let start = habitat_to_world(e.start_position);
            let g = &set.goals_by_category[&goal_key(&e.scene_id, &e.object_category)];
            g.iter()
                .all(|g| habitat_to_world(g.view_points[0].agent_state.position).z > start.z + 2.0)
        })
        .expect("val-mini has an episode with every goal upstairs");
    let mut sim =
        Simulator::for_episode_scene(&set.scenes, &upstairs.scene_id, config.sim.clone()).unwrap();
    sim.reset(&set, upstairs).unwrap();
    let mut follower = PrivilegedShortestPathAgent::new();
    let mut top = f64::MIN;
    while !sim.is_done() {
        let action = follower.act(&sim.privileged());
        sim.step(action).unwrap();
        top = top.max(sim.privileged().floor_z().unwrap());
    }
    let m = sim.privileged().metrics().unwrap();
    assert!(m.success, "{}: {m:?}", upstairs.episode_id);
    assert!(
        top > 2.5,
        "{}: the agent never went upstairs ({top} m)",
        upstairs.episode_id
    );
}

#[test]
fn an_exported_storeyed_house_loads_back_to_the_same_frames_and_navmesh() {
    let dir = temp_dir("export");
    let set = load_split("hm3d-like-val-mini").unwrap();
    let coarse = BakeParams {
        texel_m: 0.05,
        ..BakeParams::default()
    };
    let written = export_split(
        &set,
        "hm3d-like-val-mini",
        &[20_001],
        &dir,
        &coarse,
        &TextureFiles::Png,
    )
    .unwrap();
    assert_eq!(written.episodes, 3);
    let loaded = load_scene(&written.scenes[0].1.render, ReadOptions::default()).unwrap();
    let house = generate_storeyed_house(20_001);
    let config = SimConfig::default();
    let params = navmesh_params(&config);
    let from_file = World::mesh("file", loaded, &params).unwrap();
    let native = World::mesh("native", house.mesh_scene(&coarse), &params).unwrap();
    let (Navigability::Mesh(a), Navigability::Mesh(b)) =
        (from_file.navigability(), native.navigability())
    else {
        panic!("navmeshes")
    };
    assert_eq!(a.polygons().len(), b.polygons().len());
    assert!(
        (a.area() - b.area()).abs() < 1e-6,
        "{} vs {}",
        a.area(),
        b.area()
    );
    // The exported episodes keep their starts (they were drawn on this navmesh) and render
    // the same view there.
    let mut back = EpisodeSet::load_dataset(&written.split_file).unwrap();
    back.scenes = SceneSource::files(&written.scenes_dir, None);
    for (e, original) in back.episodes.iter().zip(
        set.episodes
            .iter()
            .filter(|e| e.scene_id == "gamap/storeyed-20001"),
    ) {
        assert_eq!(e.start_position, original.start_position);
        let p = habitat_to_world(e.start_position);
        let pose = Pose2::new(
            p.x,
            p.y,
            gamap::sim::episode::habitat_rotation_to_yaw(e.start_rotation),
        );
        let (mut fa, mut fb) = (
            Frame::new(config.width, config.height),
            Frame::new(config.width, config.height),
        );
        from_file.render(&config, &pose, p.z, &mut fa);
        native.render(&config, &pose, p.z, &mut fb);
        let n = fa.depth.len();
        let depth_same = fa
            .depth
            .iter()
            .zip(&fb.depth)
            .filter(|(x, y)| (*x - *y).abs() < 1e-4)
            .count();
        let id_same = fa
            .instance
            .iter()
            .zip(&fb.instance)
            .filter(|(x, y)| x == y)
            .count();
        let rgb_same = fa
            .rgb
            .chunks(3)
            .zip(fb.rgb.chunks(3))
            .filter(|(x, y)| x.iter().zip(y.iter()).all(|(a, b)| a.abs_diff(*b) <= 2))
            .count();
        assert_eq!(depth_same, n, "{}", e.episode_id);
        assert!(
            id_same as f64 >= 0.995 * n as f64,
            "{}: {id_same} of {n} ids",
            e.episode_id
        );
        assert!(
            rgb_same as f64 >= 0.99 * n as f64,
            "{}: {rgb_same} of {n} colours",
            e.episode_id
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}
