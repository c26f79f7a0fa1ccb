//! The simulator end to end: determinism, collisions, reachability, solvability, depth geometry.

use std::sync::Arc;

use gamap::Action;
use gamap::geometry::{Pose2, camera_from_agent};
use gamap::rng::SimRng;
use gamap::sim::env::shortest_path::PrivilegedShortestPathAgent;
use gamap::sim::env::{SimConfig, Simulator};
use gamap::sim::episode::generate::{SplitSpec, generate_split};
use gamap::sim::episode::{EpisodeSet, load_split};
use gamap::sim::house::generate_house;
use gamap::sim::nav::{NavGrid, NavParams, ray_cast};
use gamap::sim::render::{Frame, PrimitiveRenderer};
use gamap::sim::scene::{Primitive, Shape};
use nalgebra::{Point2, Point3, Vector3};

fn small_spec() -> SplitSpec {
    SplitSpec {
        name: "test".into(),
        house_seeds: vec![11, 12],
        episodes_per_house: 3,
        seed: 5,
    }
}

#[test]
fn same_seed_gives_byte_identical_frames_and_episodes() {
    let a = generate_split(&small_spec());
    let b = generate_split(&small_spec());
    assert_eq!(
        serde_json::to_vec(&a).unwrap(),
        serde_json::to_vec(&b).unwrap()
    );
    assert!(!a.episodes.is_empty());

    let render = || {
        let house = generate_house(11);
        let renderer = PrimitiveRenderer::new(&house.scene);
        let nav = NavGrid::build(&house.scene, NavParams::default());
        let p = nav.sample_navigable(&mut SimRng::new(3)).unwrap();
        let config = SimConfig::default();
        let mut f = Frame::new(640, 480);
        renderer.render(
            &config.intrinsics(),
            &camera_from_agent(&Pose2::new(p.x, p.y, 0.7), 0.88, 0.0),
            config.depth_range(),
            &mut f,
        );
        f
    };
    let (f1, f2) = (render(), render());
    assert_eq!(f1.rgb, f2.rgb);
    assert_eq!(f1.instance, f2.instance);
    assert_eq!(f1.part, f2.part);
    assert!(
        f1.depth
            .iter()
            .zip(&f2.depth)
            .all(|(x, y)| x.to_bits() == y.to_bits())
    );
}

#[test]
fn committed_val_mini_is_what_the_generator_makes() {
    let committed = load_split("val-mini").expect("val-mini is committed");
    assert_eq!(committed.episodes.len(), 30);
    let fresh = generate_split(&SplitSpec::val_mini());
    assert_eq!(
        committed, fresh,
        "regenerate with `gamap sim split --name val-mini`"
    );
}

#[test]
fn committed_val_has_300_episodes_over_50_houses() {
    let val = load_split("val").expect("val is committed");
    assert_eq!(val.episodes.len(), 300);
    let scenes: std::collections::BTreeSet<_> = val.episodes.iter().map(|e| &e.scene_id).collect();
    assert_eq!(scenes.len(), 50);
    // val-mini is a prefix-subset of val, as Habitat's val_mini is of val.
    let mini = load_split("val-mini").unwrap();
    for e in &mini.episodes {
        assert_eq!(val.episode(&e.episode_id).unwrap(), e);
    }
}

/// Distance from point `p` to the footprint of an upright box primitive (independent of the nav code).
fn distance_to_box_footprint(prim: &Primitive, p: Point2<f64>) -> Option<f64> {
    let Shape::Box { half_extents } = prim.shape else {
        return None;
    };
    let local = prim.pose.inverse() * Point3::new(p.x, p.y, prim.pose.translation.z);
    let dx = (local.x.abs() - half_extents.x).max(0.0);
    let dy = (local.y.abs() - half_extents.y).max(0.0);
    Some((dx * dx + dy * dy).sqrt())
}

#[test]
fn agent_never_overlaps_walls_or_furniture() {
    let set = generate_split(&small_spec());
    let config = SimConfig::default();
    let mut rng = SimRng::new(99);
    for episode in set.episodes.iter().take(3) {
        let mut sim = Simulator::for_scene(&episode.scene_id, config.clone()).unwrap();
        sim.reset(&set, episode).unwrap();
        let mut blocked = 0;
        for _ in 0..300 {
            if sim.is_done() {
                break;
            }
            let before = sim.privileged().pose().unwrap();
            let action = match rng.below(10) {
                0..=5 => Action::MoveForward,
                6 | 7 => Action::TurnLeft,
                _ => Action::TurnRight,
            };
            sim.step(action).unwrap();
            let truth = sim.privileged();
            let pose = truth.pose().unwrap();
            let moved = (pose.position() - before.position()).norm();
            // No sliding: a forward move goes the full 0.25 m or not at all.
            assert!(moved < 1e-9 || (moved - 0.25).abs() < 1e-9, "moved {moved}");
            if action == Action::MoveForward && moved < 1e-9 {
                blocked += 1;
            }
            // Independent check: the agent disc is clear of every upright box that blocks.
            for prim in &truth.house().unwrap().scene.primitives {
                let (lo, hi) = prim.world_aabb();
                if hi.z < 0.1 || lo.z > 0.88 {
                    continue;
                }
                let up = prim.pose.rotation * Vector3::z();
                if up.z < 0.999 {
                    continue;
                }
                if let Some(d) = distance_to_box_footprint(prim, pose.position()) {
                    assert!(
                        d >= 0.18 - 1e-6,
                        "agent at {:?} is {d:.3} m from {:?}",
                        pose,
                        prim.part
                    );
                }
            }
        }
        assert!(
            blocked > 0,
            "a 300-step random walk should bump into something"
        );
    }
}

#[test]
fn every_episode_is_reachable_and_geodesic_exceeds_euclidean() {
    let val = load_split("val-mini").unwrap();
    for e in &val.episodes {
        let house = generate_house(gamap::sim::episode::house_seed(&e.scene_id).unwrap());
        let nav = NavGrid::build(&house.scene, NavParams::default());
        let start = e.start_pose().position();
        assert!(
            nav.is_navigable(start),
            "{} starts off the floor",
            e.episode_id
        );
        let vps = val.view_points(e);
        assert!(!vps.is_empty());
        let field = nav.distance_field(&vps);
        let d = field
            .distance(start)
            .expect("goal reachable from the start");
        assert!((d - e.info.geodesic_distance).abs() < 1e-3 + 1e-6 * d);
        let straight = vps
            .iter()
            .map(|v| (v - start).norm())
            .fold(f64::INFINITY, f64::min);
        assert!(d >= straight - 1e-9, "geodesic {d} < euclidean {straight}");
        assert!((1.0..=30.0).contains(&d));
    }
}

#[test]
fn shortest_path_agent_solves_val_mini() {
    let set = load_split("val-mini").unwrap();
    let (mut success, mut spl) = (0, 0.0);
    for episode in &set.episodes {
        let mut sim = Simulator::for_scene(&episode.scene_id, SimConfig::default()).unwrap();
        sim.reset(&set, episode).unwrap();
        let mut agent = PrivilegedShortestPathAgent::new();
        while !sim.is_done() {
            let a = agent.act(&sim.privileged());
            sim.step(a).unwrap();
        }
        let m = sim.privileged().metrics().unwrap();
        success += usize::from(m.success);
        spl += m.spl;
        // Walking can never beat the geodesic by more than the success radius allows.
        assert!(m.path_length >= m.start_distance - 0.1 - 1e-6);
    }
    let n = set.episodes.len() as f64;
    assert!(success as f64 / n >= 0.95, "SR {}", success as f64 / n);
    assert!(spl / n >= 0.8, "SPL {}", spl / n);
}

#[test]
fn depth_pixels_back_project_onto_the_labelled_surface() {
    // Cross-check two independent implementations: the rasterizer's depth and instance buffers
    // against exact ray casting through the same pixels.
    let house = generate_house(13);
    let nav = NavGrid::build(&house.scene, NavParams::default());
    let renderer = PrimitiveRenderer::new(&house.scene);
    let config = SimConfig::default();
    let k = config.intrinsics();
    let mut rng = SimRng::new(8);
    let mut checked = 0;
    for _ in 0..4 {
        let p = nav.sample_navigable(&mut rng).unwrap();
        let pose = Pose2::new(p.x, p.y, rng.range(-3.1, 3.1));
        let cam = camera_from_agent(&pose, 0.88, 0.0);
        let mut f = Frame::new(k.width, k.height);
        renderer.render(&k, &cam, config.depth_range(), &mut f);
        for v in (5..k.height).step_by(23) {
            for u in (3..k.width).step_by(29) {
                let i = (v * k.width + u) as usize;
                let z = f64::from(f.depth[i]);
                if z == 0.0 {
                    continue;
                }
                let world = cam * k.backproject(f64::from(u), f64::from(v), z);
                let origin = cam * Point3::origin();
                let dir = (world - origin).normalize();
                let Some(hit) = ray_cast(&house.scene, origin, dir, 10.0) else {
                    continue;
                };
                let along = (world - origin).norm();
                // Curved shapes are tessellated for drawing; only trust flat boxes tightly.
                let prim = &house.scene.primitives[hit.primitive];
                if !matches!(prim.shape, Shape::Box { .. }) || hit.instance.0 != f.instance[i] {
                    continue;
                }
                assert!(
                    (hit.t - along).abs() < 0.005,
                    "pixel ({u},{v}): depth ray {along:.4} vs cast {:.4}",
                    hit.t
                );
                checked += 1;
            }
        }
    }
    assert!(checked > 500, "only {checked} pixels checked");
}

#[test]
fn simulator_rejects_bad_requests_with_sentences() {
    let set = generate_split(&small_spec());
    let mut episode = set.episodes[0].clone();
    let mut sim = Simulator::for_scene(&episode.scene_id, SimConfig::default()).unwrap();
    assert!(
        sim.step(Action::MoveForward)
            .unwrap_err()
            .to_string()
            .contains("call reset first")
    );
    episode.start_position = [500.0, 0.0, 500.0];
    let err = sim.reset(&set, &episode).unwrap_err().to_string();
    assert!(
        err.contains("is not on the navigable floor of scene gamap/house-"),
        "{err}"
    );
    episode.object_category = "unicorn".into();
    let err = sim.reset(&set, &episode).unwrap_err().to_string();
    assert!(err.contains("unknown category 'unicorn'"), "{err}");
    assert!(Simulator::for_scene("hm3d/val/x.glb", SimConfig::default()).is_err());
    let _ = Arc::new(EpisodeSet::default());
}

#[test]
fn episode_ends_at_the_step_limit() {
    let set = generate_split(&small_spec());
    let config = SimConfig {
        max_steps: 5,
        ..SimConfig::default()
    };
    let mut sim = Simulator::for_scene(&set.episodes[0].scene_id, config).unwrap();
    sim.reset(&set, &set.episodes[0]).unwrap();
    for _ in 0..5 {
        assert!(!sim.is_done());
        sim.step(Action::TurnLeft).unwrap();
    }
    assert!(sim.is_done());
    let m = sim.privileged().metrics().unwrap();
    assert!(!m.called_stop && !m.success && m.steps == 5 && m.path_length == 0.0);
    assert!(sim.step(Action::TurnLeft).is_err());
}
