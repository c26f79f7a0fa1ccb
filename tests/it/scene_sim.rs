//! The simulator on scene files: built-in houses exported as an HM3D-shaped dataset run their
//! episodes through `--episodes/--scenes-dir` as they run natively (start distances, the
//! privileged shortest path, GAMap with oracle perception), the agent measures heights from the
//! floor it stands on (a scene lifted by a storey gives the same episode), and bad episodes
//! are one sentence.

use std::path::PathBuf;
use std::sync::Arc;

use gamap::Action;
use gamap::agent::Agent;
use gamap::config::Config;
use gamap::eval::runner::{attributes_for, run_episode};
use gamap::sim::env::shortest_path::PrivilegedShortestPathAgent;
use gamap::sim::env::{SimConfig, Simulator};
use gamap::sim::episode::{EpisodeSet, load_split};
use gamap::sim::export::{ExportedSplit, TextureFiles, export_split};
use gamap::sim::render::BakeParams;
use gamap::sim::scene::SceneSource;
use gamap::sim::scene::file::{ReadOptions, load_scene};
use gamap::sim::scene::mesh::{InstanceSource, MeshScene};
use gamap::sim::world::{World, navmesh_params};

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("gamap-scene-sim-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// val-mini's house `seed` exported (coarse texels: these tests do not compare colours) and its
/// episodes read back from the official layout, with the scenes folder attached.
fn exported(name: &str, seed: u64) -> (PathBuf, ExportedSplit, EpisodeSet) {
    let dir = temp_dir(name);
    let coarse = BakeParams {
        texel_m: 0.05,
        ..BakeParams::default()
    };
    let set = load_split("val-mini").unwrap();
    let written =
        export_split(&set, "val-mini", &[seed], &dir, &coarse, &TextureFiles::Png).unwrap();
    let mut back = EpisodeSet::load_dataset(&written.split_file).unwrap();
    back.scenes = SceneSource::files(&written.scenes_dir, None);
    (dir, written, back)
}

/// The built-in episode an exported one came from (`house-1004/1004-2` → `1004-2`).
fn native_id(exported_id: &str) -> &str {
    exported_id
        .split_once('/')
        .map_or(exported_id, |(_, id)| id)
}

#[test]
fn exported_episodes_run_from_scene_files_as_in_the_built_in_house() {
    let (dir, written, files) = exported("run", 1004);
    assert_eq!(written.episodes, 3);
    let native = load_split("val-mini").unwrap();
    // The exported episodes were sampled for the built-in agent's 0.18 m clearance, which
    // Recast keeps with radius 0.15 (docs/scene-files.md).
    let mut config = Config::privileged_oracle();
    config.sim.navmesh_radius = Some(0.15);
    for episode in &files.episodes {
        let original = native.episode(native_id(&episode.episode_id)).unwrap();
        // Habitat's geodesic start distance on the navmesh against the built-in grid's: the
        // issue's 2 % + 5 cm.
        let mut sim =
            Simulator::for_episode_scene(&files.scenes, &episode.scene_id, config.sim.clone())
                .unwrap();
        sim.reset(&files, episode).unwrap();
        let on_mesh = sim.privileged().distance_to_goal().unwrap();
        let on_grid = original.info.geodesic_distance;
        assert!(
            (on_mesh - on_grid).abs() <= 0.02 * on_grid + 0.05,
            "{}: navmesh {on_mesh:.3} m, grid {on_grid:.3} m",
            episode.episode_id
        );
        // The privileged shortest path reaches the goal through the navmesh's moves (one
        // episode: its search asks the navmesh for thousands of paths).
        if episode.episode_id.ends_with("1004-1") {
            let mut follower = PrivilegedShortestPathAgent::new();
            while !sim.is_done() {
                let action = follower.act(&sim.privileged());
                sim.step(action).unwrap();
            }
            let m = sim.privileged().metrics().unwrap();
            assert!(m.success, "{}: shortest path failed", episode.episode_id);
            assert!(m.spl > 0.85, "{}: SPL {:.3}", episode.episode_id, m.spl);
        }

        // GAMap with oracle perception and detection: the same outcome as in the built-in
        // house, with the file's instance ids feeding the oracle and the failure analysis.
        let file_run = run_episode(&config, &files, episode, None).unwrap().record;
        let native_run = run_episode(&config, &native, original, None)
            .unwrap()
            .record;
        assert_eq!(
            file_run.metrics.success, native_run.metrics.success,
            "{}: scene file {file_run:?}\nbuilt-in {native_run:?}",
            episode.episode_id
        );
        assert_eq!(file_run.scene_id, episode.scene_id);
        if file_run.metrics.success {
            assert!(
                file_run.metrics.spl > 0.3,
                "{}: SPL {}",
                episode.episode_id,
                file_run.metrics.spl
            );
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// `scene` and `set`'s episodes lifted by `dz` metres.
fn lifted(mut scene: MeshScene, set: &EpisodeSet, dz: f32) -> (MeshScene, EpisodeSet) {
    for p in &mut scene.render.positions {
        p[2] += dz;
    }
    if let InstanceSource::SemanticMesh { mesh, .. } = &mut scene.instances {
        for p in &mut mesh.positions {
            p[2] += dz;
        }
    }
    let mut set = set.clone();
    // Habitat's frame is Y-up: a lift is +y.
    for e in &mut set.episodes {
        e.start_position[1] += f64::from(dz);
    }
    for goals in set.goals_by_category.values_mut() {
        for g in goals {
            g.position[1] += f64::from(dz);
            for v in &mut g.view_points {
                v.agent_state.position[1] += f64::from(dz);
            }
        }
    }
    (scene, set)
}

/// The first `steps` actions and positions of the oracle-perception agent in `world`.
fn drive(world: Arc<World>, set: &EpisodeSet, steps: usize) -> Vec<(Action, f64, f64, f64)> {
    let config = Config::privileged_oracle();
    let episode = &set.episodes[0];
    let mut sim = Simulator::in_world(world, config.sim.clone());
    let mut o = sim.reset(set, episode).unwrap();
    let attributes = attributes_for(&config, episode).unwrap();
    let mut agent = Agent::new(&config, episode.category().unwrap(), attributes, o.pose).unwrap();
    let mut out = Vec::new();
    for _ in 0..steps {
        let t = agent
            .step(&o, Some(&sim.privileged().frame_truth()))
            .unwrap();
        let z = sim.privileged().floor_z().unwrap();
        out.push((t.action, o.pose.x, o.pose.y, z));
        if t.action == Action::Stop {
            break;
        }
        o = sim.step(t.action).unwrap();
    }
    out
}

#[test]
fn a_scene_lifted_by_a_storey_gives_the_same_episode() {
    let (dir, written, files) = exported("lift", 1004);
    let path = &written.scenes[0].1.render;
    let scene = load_scene(path, ReadOptions::default()).unwrap();
    let params = navmesh_params(&SimConfig::default());
    let id = files.episodes[0].scene_id.clone();
    let (high_scene, high_set) = lifted(scene.clone(), &files, 3.0);
    let ground = Arc::new(World::mesh(&id, scene, &params).unwrap());
    let upstairs = Arc::new(World::mesh(&id, high_scene, &params).unwrap());
    let a = drive(ground, &files, 40);
    let b = drive(upstairs, &high_set, 40);
    assert_eq!(a.len(), b.len());
    for (k, (x, y)) in a.iter().zip(&b).enumerate() {
        // The agent stands on the lifted floor ...
        assert!(
            (y.3 - x.3 - 3.0).abs() < 0.05,
            "step {k}: floors {} and {}",
            x.3,
            y.3
        );
        // ... and, measuring heights from it, sees the same obstacles and acts the same.
        assert_eq!(x.0, y.0, "step {k}: actions differ");
        assert!(
            (x.1 - y.1).abs() < 1e-3 && (x.2 - y.2).abs() < 1e-3,
            "step {k}: positions ({:.3}, {:.3}) and ({:.3}, {:.3})",
            x.1,
            x.2,
            y.1,
            y.2
        );
    }
    assert!(
        a.iter().any(|s| s.0 == Action::MoveForward),
        "the agent moved"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_episodes_on_scene_files_are_one_sentence() {
    let (dir, _written, files) = exported("bad", 1004);
    // A start off the navmesh (20 m outside the house).
    let mut off = files.clone();
    off.episodes[0].start_position[0] += 20.0;
    let episode = &off.episodes[0];
    let mut sim =
        Simulator::for_episode_scene(&off.scenes, &episode.scene_id, SimConfig::default()).unwrap();
    let e = sim.reset(&off, episode).unwrap_err().to_string();
    assert!(e.contains("is not on the navigable floor of scene"), "{e}");
    assert!(e.contains(&episode.episode_id) && !e.contains('\n'), "{e}");
    // A start 5 cm above the floor, a few centimetres across: moved onto the navmesh.
    let mut near = files.clone();
    near.episodes[0].start_position[1] += 0.05;
    let mut sim =
        Simulator::for_episode_scene(&near.scenes, &episode.scene_id, SimConfig::default())
            .unwrap();
    let o = sim.reset(&near, &near.episodes[0]).unwrap();
    assert!(sim.privileged().floor_z().unwrap().abs() < 0.25);
    assert!(o.depth.iter().any(|d| *d > 0.0));
    // A scene that is not under the scenes folder.
    let elsewhere = SceneSource::files(&dir.join("nowhere"), None);
    let e = Simulator::for_episode_scene(&elsewhere, &episode.scene_id, SimConfig::default())
        .err()
        .unwrap()
        .to_string();
    assert!(
        e.contains(&episode.scene_id) && e.contains("nowhere"),
        "{e}"
    );
    // A built-in scene id without a scenes folder says how to give one.
    let e = Simulator::for_scene(&episode.scene_id, SimConfig::default())
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("--scenes-dir"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// The ramp of the parity scenes (`support::step_scenes::ramp_floors`) as a scene file's mesh
/// scene: two floors 1 m apart, x ∈ [0, 4] at z = 0 and x ∈ [8, 12] at z = 1, 2 m wide.
fn two_storeys() -> MeshScene {
    let render = crate::support::step_scenes::ramp_floors();
    let n = render.triangles.len();
    MeshScene {
        name: "two-storeys".into(),
        render,
        instances: InstanceSource::Triangles(vec![0; n]),
        objects: vec![],
    }
}

fn habitat(x: f64, y: f64, z: f64) -> [f64; 3] {
    gamap::sim::episode::world_to_habitat(&nalgebra::Point3::new(x, y, z))
}

/// The ramp scene's world and its one episode: start at (1, 1) on the lower floor facing +x,
/// a chair on the upper floor with a view point at (10.5, 1).
fn ramp_world_and_episode() -> (Arc<World>, EpisodeSet) {
    use gamap::sim::episode::{AgentState, Episode, EpisodeInfo, ObjectGoal, ViewPoint};
    let world = Arc::new(
        World::mesh(
            "two-storeys.glb",
            two_storeys(),
            &navmesh_params(&SimConfig::default()),
        )
        .unwrap(),
    );
    let facing_x = gamap::sim::episode::yaw_to_habitat_rotation(0.0);
    let mut set = EpisodeSet::default();
    set.episodes.push(Episode {
        episode_id: "up".into(),
        scene_id: "two-storeys.glb".into(),
        start_position: habitat(1.0, 1.0, 0.0),
        start_rotation: facing_x,
        object_category: "chair".into(),
        info: EpisodeInfo::default(),
    });
    set.goals_by_category.insert(
        "two-storeys.glb_chair".into(),
        vec![ObjectGoal {
            object_id: 1,
            object_category: "chair".into(),
            position: habitat(11.0, 1.0, 1.5),
            object_name: None,
            view_points: vec![ViewPoint {
                agent_state: AgentState {
                    position: habitat(10.5, 1.0, 1.0),
                    rotation: facing_x,
                },
                iou: None,
            }],
        }],
    );
    (world, set)
}

#[test]
fn scene_file_frames_read_the_configured_depth_convention() {
    use gamap::sim::env::DepthConvention;
    let (world, set) = ramp_world_and_episode();
    let frame = |convention| {
        let config = SimConfig {
            depth_convention: convention,
            ..SimConfig::default()
        };
        let mut sim = Simulator::in_world(world.clone(), config);
        sim.reset(&set, &set.episodes[0]).unwrap()
    };
    let zeros = frame(DepthConvention::ZeroOutside);
    let clipped = frame(DepthConvention::Habitat);
    assert_eq!(zeros.depth_clip, None);
    let clip = clipped.depth_clip.expect("habitat's sensor clips");
    assert_eq!((clip.near, clip.far), (0.5, 5.0));
    assert_eq!(zeros.rgb, clipped.rgb);
    // Facing down the 12 m ramp corridor: surfaces beyond 5 m (and, above the open corridor,
    // no return at all) are in view, and in-range pixels read the same under both.
    let (mut far, mut near) = (0, 0);
    for (&z, &c) in zeros.depth.iter().zip(&clipped.depth) {
        if z != 0.0 {
            assert_eq!(z, c);
        } else if c == 5.0 {
            far += 1;
        } else {
            assert_eq!(c, 0.5, "outside the range reads a bound");
            near += 1;
        }
    }
    assert!(far > 1000 && near > 1000, "far {far}, near {near}");
}

#[test]
fn the_agent_walks_up_a_ramp_to_the_next_storey() {
    let (world, set) = ramp_world_and_episode();
    let mut sim = Simulator::in_world(world.clone(), SimConfig::default());
    let first = sim.reset(&set, &set.episodes[0]).unwrap();
    // Detour's straight path has corners only where the path turns, so on this straight
    // corridor the geodesic is the 3D chord from start to view point, as habitat measures it
    // (not the 9.62 m along the surface).
    let chord = (9.5f64.powi(2) + 1.0).sqrt();
    let d0 = sim.privileged().distance_to_goal().unwrap();
    assert!(
        (d0 - chord).abs() < 0.02,
        "geodesic {d0:.3} m, chord {chord:.3} m"
    );
    // The agent stands on the navmesh, as in habitat: Recast keeps heights in 0.2 m cells, so
    // the navmesh lies up to a cell (plus the detail mesh's error) above the floor.
    let z0 = sim.privileged().floor_z().unwrap();
    assert!((0.0..0.25).contains(&z0), "start floor at {z0:.3} m");
    assert!((first.world_from_camera.translation.z - z0 - 0.88).abs() < 1e-9);
    // The true floor under x.
    let floor = |x: f64| ((x - 4.0) / 4.0).clamp(0.0, 1.0);
    let mut track = vec![(first.pose.x, z0)];
    let mut last = first;
    for _ in 0..40 {
        if sim.privileged().distance_to_goal().unwrap() < 0.2 {
            break;
        }
        last = sim.step(Action::MoveForward).unwrap();
        track.push((last.pose.x, sim.privileged().floor_z().unwrap()));
    }
    // The agent's feet follow the navmesh surface up the ramp, and the camera rides 0.88 m
    // above them. That surface is Recast's: heights in 0.2 m cells, then a detail mesh within
    // one cell of them (habitat's settings), so it lies up to ~0.4 m above the true floor
    // (0.23–0.39 m here: on large flat polygons the agent's camera is that much higher than
    // 0.88 m above the floor, as it would be in habitat-sim).
    for &(x, z) in &track {
        let above = z - floor(x);
        assert!(
            (0.0..0.45).contains(&above),
            "at x = {x:.2}: {above:.3} m above the floor; {track:?}"
        );
    }
    let (x_end, top) = *track.last().unwrap();
    assert!(x_end > 8.0 && top > 1.0, "ends a storey up: {track:?}");
    assert!((last.world_from_camera.translation.z - top - 0.88).abs() < 1e-9);
    assert!(sim.privileged().distance_to_goal().unwrap() < 0.2);

    // Starts beside the navmesh, as habitat-lab runs them: the agent is put where the episode
    // says when that projects onto the navmesh within habitat's box (2 m across, 4 m up or
    // down), its distance measured from there, and its first move projects it; farther off,
    // the episode is refused with a sentence that says how far.
    let edge_y = (0..=100)
        .map(|k| 0.5 - f64::from(k) * 0.005)
        .take_while(|y| world.is_navigable(&nalgebra::Point3::new(1.0, *y, z0)))
        .last()
        .unwrap();
    for (off, accepted) in [(0.06, true), (1.5, true), (2.5, false)] {
        let mut moved = set.clone();
        moved.episodes[0].start_position = habitat(1.0, edge_y - off, 0.0);
        let mut sim = Simulator::in_world(world.clone(), SimConfig::default());
        let result = sim.reset(&moved, &moved.episodes[0]);
        assert_eq!(
            result.is_ok(),
            accepted,
            "{off} m off the edge at y = {edge_y:.3}"
        );
        match result {
            Ok(first) => {
                // Where the episode put it, and farther from the goal than from the edge.
                assert!((first.pose.y - (edge_y - off)).abs() < 1e-9);
                let d = sim.privileged().distance_to_goal().unwrap();
                assert!(d > chord, "{off} m off: {d:.3} m");
                // The first move projects it onto the navmesh.
                sim.step(Action::MoveForward).unwrap();
                let p = sim.privileged().pose().unwrap();
                let on = nalgebra::Point3::new(p.x, p.y, sim.privileged().floor_z().unwrap());
                assert!(
                    world.is_navigable(&on),
                    "{off} m off: after one step at {on}"
                );
            }
            Err(e) => {
                let e = e.to_string();
                assert!(e.contains("not on the navigable floor"), "{e}");
                let away: f64 = e
                    .split("nearest navigable point is ")
                    .nth(1)
                    .and_then(|r| r.split(" m away").next())
                    .and_then(|d| d.parse().ok())
                    .unwrap_or_else(|| panic!("no distance in: {e}"));
                assert!((away - off).abs() < 0.3, "{off} m off, said {away} m: {e}");
            }
        }
    }
}
