//! Map tests on hand-built observations: depth images computed analytically from planes, never
//! from the simulator.

use nalgebra::{Isometry3, Point2, Point3, Vector3};
use proptest::prelude::*;

use super::*;
use gamap_perception::perception::ScoreImage;
use gamap_task::Observation;
use gamap_task::geometry::{
    Intrinsics, Pose2, ProjectionError, backproject_depth, camera_from_agent,
};

const CAM_H: f64 = 0.88;

fn observation(k: Intrinsics, pose: Pose2, pitch: f64, depth: Vec<f32>) -> Observation {
    Observation {
        step: 0,
        rgb: vec![0; k.width as usize * k.height as usize * 3],
        depth,
        depth_clip: None,
        intrinsics: k,
        pose,
        world_from_camera: camera_from_agent(&pose, CAM_H, pitch),
    }
}

/// A plane `n · p = offset` in world coordinates.
struct Plane {
    n: Vector3<f64>,
    offset: f64,
}

const FLOOR: Plane = Plane {
    n: Vector3::new(0.0, 0.0, 1.0),
    offset: 0.0,
};

/// z-depth image of a scene of infinite planes, by intersecting each pixel's ray; values outside
/// Habitat's 0.5–5 m range become 0 like the sensor's.
fn render(k: &Intrinsics, wfc: &Isometry3<f64>, planes: &[Plane]) -> Vec<f32> {
    let o = wfc.translation.vector;
    let mut depth = Vec::new();
    for v in 0..k.height {
        for u in 0..k.width {
            // Camera-frame ray with unit z, so the ray parameter is the z-depth.
            let dir_cam = Vector3::new(
                (f64::from(u) - k.cx) / k.fx,
                (f64::from(v) - k.cy) / k.fy,
                1.0,
            );
            let dir = wfc.rotation * dir_cam;
            let t = planes
                .iter()
                .filter_map(|pl| {
                    let den = pl.n.dot(&dir);
                    let t = (pl.offset - pl.n.dot(&o)) / den;
                    (den.abs() > 1e-12 && t > 0.0).then_some(t)
                })
                .fold(f64::INFINITY, f64::min);
            depth.push(if (0.5..=5.0).contains(&t) {
                t as f32
            } else {
                0.0
            });
        }
    }
    depth
}

fn cells_where(maps: &Maps, mask: &[bool]) -> Vec<Cell> {
    mask.iter()
        .enumerate()
        .filter(|&(_, &m)| m)
        .map(|(i, _)| maps.grid().cell_of(i))
        .collect()
}

fn explored_at(maps: &Maps, x: f64, y: f64) -> bool {
    let cell = maps.grid().world_to_cell(Point2::new(x, y)).unwrap();
    maps.explored()[maps.grid().index(cell)]
}

#[test]
fn wall_two_metres_ahead_lands_in_one_column_band() {
    // Camera at (1, 2) facing +X; wall plane x = 3.02; floor z = 0. Grid 10 m at 5 cm centred on
    // the camera: origin (−4, −3), so x = 3.02 is column floor(7.02 / 0.05) = 140.
    let k = Intrinsics::habitat_default();
    let pose = Pose2::new(1.0, 2.0, 0.0);
    // Depth by hand for a level camera facing +X: the wall is perpendicular to the optical axis,
    // so every pixel that hits it has z-depth 2.02; a pixel hits the floor first when its ray
    // drops 0.88 m within 2.02 m, i.e. when (v − cy)/fy > 0.88 / 2.02.
    let mut depth = Vec::new();
    for v in 0..k.height {
        for _u in 0..k.width {
            let b = (f64::from(v) - k.cy) / k.fy;
            let floor_t = if b > 0.0 { CAM_H / b } else { f64::INFINITY };
            depth.push(floor_t.min(2.02) as f32);
        }
    }
    let obs = observation(k, pose, 0.0, depth);
    let grid = GridSpec::centered(Point2::new(1.0, 2.0), 10.0, 0.05).unwrap();
    let mut maps = Maps::new(grid, projection_only()).unwrap();
    let report = maps.update(&obs, None).unwrap();
    assert_eq!(report.depth.valid, report.depth.sampled);

    // Wall spans y = 2 ∓ 2.02 · 319.5 / fx = [0.3375, 3.6625] → rows floor((y + 3) / 0.05) = 66..=133.
    let obstacles = cells_where(&maps, maps.obstacles());
    let want: Vec<Cell> = (66..=133).map(|r| Cell::new(r, 140)).collect();
    assert_eq!(obstacles, want);
    assert_eq!(report.newly_obstacle, want.len());

    // Seen: between camera and wall inside the 79° fan. Unseen: behind the wall, behind the
    // camera, outside the fan.
    assert!(explored_at(&maps, 2.5, 2.0));
    assert!(explored_at(&maps, 2.0, 2.6));
    assert!(
        explored_at(&maps, 1.0, 2.0),
        "the camera's own cell is on every ray"
    );
    assert!(!explored_at(&maps, 3.5, 2.0));
    assert!(!explored_at(&maps, 0.5, 2.0));
    assert!(!explored_at(&maps, 2.5, 3.9));
    let explored = cells_where(&maps, maps.explored());
    assert!(explored.iter().all(|c| (100..=140).contains(&c.col)));
    let b = maps.explored_box().unwrap();
    assert!(explored.iter().all(|&c| b.contains(c)));
    assert_eq!((b.col_min, b.col_max), (100, 140));
}

/// Level camera at `(x, 2)` facing +X in front of the wall `x = 3.02` over the floor.
fn wall_view(x: f64) -> Observation {
    let k = Intrinsics::habitat_default();
    let pose = Pose2::new(x, 2.0, 0.0);
    let wfc = camera_from_agent(&pose, CAM_H, 0.0);
    let wall = Plane {
        n: Vector3::new(1.0, 0.0, 0.0),
        offset: 3.02,
    };
    observation(k, pose, 0.0, render(&k, &wfc, &[FLOOR, wall]))
}

#[test]
fn nearest_view_is_the_closest_camera_distance_over_frames() {
    let grid = GridSpec::centered(Point2::new(1.0, 2.0), 10.0, 0.05).unwrap();
    let mut maps = Maps::new(grid, projection_only()).unwrap();
    let wall_cell = grid.world_to_cell(Point2::new(3.03, 2.01)).unwrap();
    // Below the lowest ray the floor is first hit 0.88 / ((479 − 239.5) / fy) ≈ 1.43 m ahead:
    // the cell half a metre ahead is explored by the free-space ray but holds no depth point.
    let ray_only = grid.world_to_cell(Point2::new(1.5, 2.0)).unwrap();
    let behind = grid.world_to_cell(Point2::new(0.0, 2.0)).unwrap();

    maps.update(&wall_view(1.0), None).unwrap();
    // The cell spans x in [3.0, 3.05), y in [2.0, 2.05): its points are the wall's (x = 3.02)
    // and the floor's just before it, 2.0 m to 2.021 m from the camera at x = 1.
    let first = maps.nearest_view_m(wall_cell).unwrap();
    assert!((2.0..2.03).contains(&first), "{first}");
    assert!(maps.explored()[grid.index(ray_only)]);
    assert_eq!(maps.nearest_view_m(ray_only), Some(f32::INFINITY));
    assert_eq!(maps.nearest_view_m(behind), Some(f32::INFINITY));

    // One metre closer, then back: the smallest distance stays.
    maps.update(&wall_view(2.0), None).unwrap();
    let closer = maps.nearest_view_m(wall_cell).unwrap();
    assert!((1.0..1.03).contains(&closer), "{closer}");
    maps.update(&wall_view(1.0), None).unwrap();
    assert_eq!(maps.nearest_view_m(wall_cell), Some(closer));
    assert_eq!(maps.nearest_view_m(Cell::new(grid.rows, 0)), None);
}

/// Exploration from the camera's view alone (no disc around the agent's own position).
fn projection_only() -> MapParams {
    MapParams {
        visited_radius_m: 0.0,
        ..MapParams::default()
    }
}

#[test]
fn the_floor_the_agent_stands_on_counts_as_explored() {
    // A frame with no valid depth at all still explores the disc around the agent.
    let k = Intrinsics::habitat_default();
    let pose = Pose2::new(0.0, 0.0, 0.0);
    let obs = observation(k, pose, 0.0, vec![0.0; (k.width * k.height) as usize]);
    let mut maps = Maps::centered(Point2::origin(), MapParams::default()).unwrap();
    let report = maps.update(&obs, None).unwrap();
    let g = *maps.grid();
    for (i, &e) in maps.explored().iter().enumerate() {
        let d = g.cell_center(g.cell_of(i)).coords.norm();
        assert_eq!(e, d <= 0.5, "cell {d:.3} m from the agent");
    }
    // π r² / cell² ≈ 314 cells for r = 0.5 m at 5 cm.
    assert!(
        (300..330).contains(&report.newly_explored),
        "{}",
        report.newly_explored
    );
    assert!(maps.obstacles().iter().all(|o| !o));
}

#[test]
fn floor_only_view_explores_the_expected_wedge_and_marks_no_obstacle() {
    // Camera at the origin facing +Y; only the floor, visible up to z-depth 5 m.
    let k = Intrinsics::habitat_default();
    let pose = Pose2::new(0.0, 0.0, std::f64::consts::FRAC_PI_2);
    let obs = observation(k, pose, 0.0, {
        let wfc = camera_from_agent(&pose, CAM_H, 0.0);
        render(&k, &wfc, &[FLOOR])
    });
    let mut maps = Maps::centered(Point2::origin(), projection_only()).unwrap();
    let report = maps.update(&obs, None).unwrap();
    assert!(report.depth.valid > 10_000);
    assert!(maps.obstacles().iter().all(|&o| !o));
    assert_eq!(report.newly_obstacle, 0);
    let half = 39.5f64.to_radians().tan();
    let g = *maps.grid();
    for (i, &e) in maps.explored().iter().enumerate() {
        let p = g.cell_center(g.cell_of(i));
        // forward = +Y, lateral = X.
        let (f, l) = (p.y, p.x);
        let inside = f > 0.1 && f < 4.7 && l.abs() < 0.9 * f * half;
        let outside = !(-0.1..=5.1).contains(&f) || l.abs() > f * half + 0.1;
        if inside {
            assert!(e, "cell at ({l:.2}, {f:.2}) should be explored");
        }
        if outside {
            assert!(!e, "cell at ({l:.2}, {f:.2}) should be unexplored");
        }
    }
}

#[test]
fn pitched_camera_still_puts_the_floor_at_height_zero() {
    let k = Intrinsics::habitat_default();
    let pose = Pose2::new(0.3, -0.4, 2.0);
    let pitch = -30f64.to_radians();
    let wfc = camera_from_agent(&pose, CAM_H, pitch);
    let obs = observation(k, pose, pitch, render(&k, &wfc, &[FLOOR]));
    let cloud = backproject_depth(
        &obs.depth,
        &k,
        &wfc,
        &gamap_task::geometry::ProjectionParams::default(),
    )
    .unwrap();
    assert!(cloud.points.len() > 100_000);
    assert!(cloud.points.iter().all(|p| p.z.abs() < 1e-4));
    let mut maps = Maps::centered(Point2::origin(), MapParams::default()).unwrap();
    maps.update(&obs, None).unwrap();
    assert!(maps.obstacles().iter().all(|&o| !o));
    // 2 m ahead along the heading is seen.
    let ahead = pose.position() + pose.forward() * 2.0;
    assert!(explored_at(&maps, ahead.x, ahead.y));
}

/// Depth with just two neighbouring valid pixels at 2.02 m, scores only there.
fn two_pixel_frame(a: [f32; 2], b: [f32; 2]) -> (Observation, ScoreImage) {
    let k = Intrinsics::habitat_default();
    let (w, h) = (640usize, 480usize);
    let mut depth = vec![0.0f32; w * h];
    let (ia, ib) = (240 * w + 320, 240 * w + 321);
    depth[ia] = 2.02;
    depth[ib] = 2.02;
    let mut s = ScoreImage::zeros(2, w, h);
    for c in 0..2 {
        s.channel_mut(c)[ia] = a[c];
        s.channel_mut(c)[ib] = b[c];
    }
    (observation(k, Pose2::new(1.0, 2.0, 0.0), 0.0, depth), s)
}

fn stride_one(fusion: TemporalFusion) -> MapParams {
    let mut p = MapParams {
        fusion,
        ..MapParams::default()
    };
    p.projection.stride = 1;
    p
}

#[test]
fn per_frame_max_over_points_in_a_cell_then_temporal_fusion() {
    // Pixels (320, 240) and (321, 240) at 2.02 m land at y = 2 − 2.02·(0.5, 1.5)/fx
    // = 1.9974, 1.9922: both in row 99, column 140 of the grid centred on (1, 2).
    for (fusion, after2) in [
        (TemporalFusion::Max, [0.7, 0.9]),
        (TemporalFusion::Average, [0.6, 0.7]),
        (TemporalFusion::Replacement, [0.5, 0.5]),
    ] {
        let grid = GridSpec::centered(Point2::new(1.0, 2.0), 10.0, 0.05).unwrap();
        let mut maps = Maps::new(grid, stride_one(fusion)).unwrap();
        let (obs, s) = two_pixel_frame([0.2, 0.9], [0.7, 0.1]);
        let r = maps.update(&obs, Some(&s)).unwrap();
        assert_eq!(r.points_in_grid, 2);
        assert_eq!(r.cells_scored, 1);
        let cell = Cell::new(99, 140);
        let i = grid.index(cell);
        assert_eq!(maps.channels(), 2);
        assert_eq!(maps.channel(0).unwrap()[i], 0.7);
        assert_eq!(maps.channel(1).unwrap()[i], 0.9);
        assert!((maps.ga_at(cell).unwrap() - 0.8).abs() < 1e-6);
        // Cells the free-space rays crossed were seen but never scored.
        let cam = grid.world_to_cell(Point2::new(1.0, 2.0)).unwrap();
        assert!(maps.explored()[grid.index(cam)]);
        assert_eq!(maps.ga_at(cam), None);
        assert!(maps.channel(0).unwrap()[grid.index(cam)].is_nan());
        assert_eq!(maps.ga_scores().iter().filter(|v| !v.is_nan()).count(), 1);

        let (obs2, s2) = two_pixel_frame([0.5, 0.5], [0.5, 0.5]);
        maps.update(&obs2, Some(&s2)).unwrap();
        for (c, want) in after2.iter().enumerate() {
            let got = maps.channel(c).unwrap()[i];
            assert!(
                (got - want).abs() < 1e-6,
                "{fusion:?} ch{c}: {got} vs {want}"
            );
        }
        assert_eq!(maps.channel_frames(0).unwrap()[i], 2);
    }
}

#[test]
fn invalid_depth_is_skipped_by_update() {
    let k = Intrinsics::habitat_default();
    let w = 640;
    let mut depth = vec![0.0f32; 640 * 480];
    depth[300 * w + 100] = f32::NAN;
    depth[300 * w + 102] = f32::INFINITY;
    depth[300 * w + 104] = 0.3;
    depth[300 * w + 106] = 6.0;
    depth[300 * w + 108] = -2.0;
    depth[300 * w + 110] = 2.02;
    let obs = observation(k, Pose2::new(1.0, 2.0, 0.0), 0.0, depth);
    let grid = GridSpec::centered(Point2::new(1.0, 2.0), 10.0, 0.05).unwrap();
    let mut maps = Maps::new(grid, stride_one(TemporalFusion::Max)).unwrap();
    let r = maps.update(&obs, None).unwrap();
    let d = r.depth;
    assert_eq!(
        (d.valid, d.nan, d.infinite, d.out_of_range, d.negative),
        (1, 1, 1, 2, 1)
    );
    assert_eq!(d.zero, 640 * 480 - 6);
    assert_eq!(r.points_in_grid, 1);
    // The one valid pixel (110, 300) at 2.02 m sits 0.88 − 2.02·60.5/fy ≈ 0.565 m high: one
    // obstacle point, in the cell at x = 3.02, y = 2 + 2.02·209.5/fx ≈ 3.090.
    let hits: Vec<usize> = (0..grid.len())
        .filter(|&i| maps.obstacle_hits()[i] > 0)
        .collect();
    let want = grid
        .world_to_cell(Point2::new(3.02, 2.0 + 2.02 * 209.5 / k.fx))
        .unwrap();
    assert_eq!(hits, vec![grid.index(want)]);
    assert_eq!(maps.obstacle_hits()[hits[0]], 1);
}

#[test]
fn all_nan_frames_and_mismatched_inputs_are_errors() {
    let k = Intrinsics::habitat_default();
    let grid = GridSpec::centered(Point2::origin(), 10.0, 0.05).unwrap();
    let mut maps = Maps::new(grid, MapParams::default()).unwrap();
    let nan = observation(k, Pose2::new(0.0, 0.0, 0.0), 0.0, vec![f32::NAN; 640 * 480]);
    assert!(matches!(
        maps.update(&nan, None),
        Err(MapError::Projection(ProjectionError::NonFiniteFrame { .. }))
    ));
    assert!(maps.explored().iter().all(|&e| !e));
    let short = observation(k, Pose2::new(0.0, 0.0, 0.0), 0.0, vec![1.0; 10]);
    assert!(matches!(
        maps.update(&short, None),
        Err(MapError::Projection(ProjectionError::DepthSize { .. }))
    ));
    let ok = observation(k, Pose2::new(0.0, 0.0, 0.0), 0.0, vec![0.0; 640 * 480]);
    let small = ScoreImage::zeros(2, 320, 240);
    assert!(matches!(
        maps.update(&ok, Some(&small)),
        Err(MapError::ScoreShape { .. })
    ));
    maps.update(&ok, Some(&ScoreImage::zeros(2, 640, 480)))
        .unwrap();
    assert!(matches!(
        maps.update(&ok, Some(&ScoreImage::zeros(3, 640, 480))),
        Err(MapError::ChannelMismatch {
            expected: 2,
            got: 3
        })
    ));
    let bad = MapParams {
        obstacle_min_height: 1.0,
        obstacle_max_height: 0.5,
        ..MapParams::default()
    };
    assert!(matches!(Maps::new(grid, bad), Err(MapError::Params(_))));
}

#[test]
fn collision_marks_a_patch_ahead_of_the_agent() {
    let grid = GridSpec::centered(Point2::new(1.0, 2.0), 10.0, 0.05).unwrap();
    let mut maps = Maps::new(grid, MapParams::default()).unwrap();
    let pose = Pose2::new(1.0, 2.0, 0.0);
    let n = maps.mark_collision(&pose, 0.25);
    let cells = cells_where(&maps, maps.obstacles());
    assert_eq!(n, cells.len());
    // Patch: x ∈ [1.18, 1.33], y ∈ [1.82, 2.18] → cell centres x ∈ {1.225, 1.275, 1.325},
    // y ∈ {1.825 … 2.175} (8 rows): 24 cells.
    assert_eq!(cells.len(), 24);
    for c in &cells {
        let p = grid.cell_center(*c);
        assert!(
            (1.18..=1.33).contains(&p.x) && (p.y - 2.0).abs() <= 0.18,
            "{p}"
        );
        assert!(maps.explored()[grid.index(*c)]);
    }
    let agent = grid.world_to_cell(pose.position()).unwrap();
    assert!(!maps.obstacles()[grid.index(agent)]);
    // Facing −Y the patch is below the agent.
    let n2 = maps.mark_collision(&Pose2::new(1.0, 2.0, -std::f64::consts::FRAC_PI_2), 0.25);
    assert_eq!(n2, 24);
    assert_eq!(maps.mark_collision(&pose, 0.0), 0);
    assert_eq!(maps.mark_collision(&pose, 0.25), 0, "already marked");
}

#[test]
fn frontiers_after_one_frame_lie_on_the_seen_fan() {
    let k = Intrinsics::habitat_default();
    let pose = Pose2::new(0.0, 0.0, 0.0);
    let wfc = camera_from_agent(&pose, CAM_H, 0.0);
    // Floor plus a wall at x = 3.02.
    let wall = Plane {
        n: Vector3::new(1.0, 0.0, 0.0),
        offset: 3.02,
    };
    let obs = observation(k, pose, 0.0, render(&k, &wfc, &[FLOOR, wall]));
    let mut maps = Maps::centered(Point2::origin(), MapParams::default()).unwrap();
    maps.update(&obs, None).unwrap();
    let fronts = maps.frontiers(&FrontierParams::default());
    assert!(!fronts.is_empty());
    let g = *maps.grid();
    for f in &fronts {
        assert!(f.len() >= 5);
        assert_eq!(g.cell_center(f.goal_cell), f.goal);
        for &c in &f.cells {
            let i = g.index(c);
            assert!(maps.explored()[i] && !maps.obstacles()[i]);
            // Frontier cells are on the fan's edge: none lies behind the wall.
            assert!(g.cell_center(c).x < 3.02);
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn fusion_rules_match_their_definitions(values in proptest::collection::vec(-1.0f32..1.0, 1..20)) {
        let run = |f: TemporalFusion| {
            values.iter().enumerate().fold(f32::NAN, |acc, (i, &v)| f.fuse(acc, i as u32, v))
        };
        let max = values.iter().copied().fold(f32::NEG_INFINITY, f32::max);
        let min = values.iter().copied().fold(f32::INFINITY, f32::min);
        let mean = values.iter().sum::<f32>() / values.len() as f32;
        prop_assert_eq!(run(TemporalFusion::Max), max);
        prop_assert_eq!(run(TemporalFusion::Replacement), *values.last().unwrap());
        let avg = run(TemporalFusion::Average);
        prop_assert!((avg - mean).abs() < 1e-5);
        prop_assert!(avg >= min - 1e-6 && avg <= max + 1e-6);
    }

    #[test]
    fn fused_cells_follow_the_frame_sequence(
        frames in proptest::collection::vec(0.0f32..1.0, 1..8),
        kind in 0u8..3,
    ) {
        // Same view every frame, every pixel scoring x_t: each scored cell's per-frame max is x_t,
        // so its fused value is the fusion of the sequence.
        let fusion = [TemporalFusion::Max, TemporalFusion::Average, TemporalFusion::Replacement][kind as usize];
        let k = Intrinsics::from_hfov(32, 24, 79f64.to_radians());
        let pose = Pose2::new(0.2, 0.1, 0.7);
        let wfc = camera_from_agent(&pose, CAM_H, 0.0);
        let wall = Plane { n: Vector3::new(0.6, 0.8, 0.0), offset: 2.5 };
        let obs = observation(k, pose, 0.0, render(&k, &wfc, &[FLOOR, wall]));
        let grid = GridSpec::centered(Point2::origin(), 12.0, 0.05).unwrap();
        let mut maps = Maps::new(grid, MapParams { fusion, ..MapParams::default() }).unwrap();
        for &x in &frames {
            let mut s = ScoreImage::zeros(1, 32, 24);
            s.data.fill(x);
            maps.update(&obs, Some(&s)).unwrap();
        }
        let max = frames.iter().copied().fold(f32::NEG_INFINITY, f32::max);
        let min = frames.iter().copied().fold(f32::INFINITY, f32::min);
        let mean = frames.iter().sum::<f32>() / frames.len() as f32;
        let ch = maps.channel(0).unwrap();
        let scored: Vec<f32> = ch.iter().copied().filter(|v| !v.is_nan()).collect();
        prop_assert!(!scored.is_empty());
        for v in scored {
            match fusion {
                TemporalFusion::Max => prop_assert_eq!(v, max),
                TemporalFusion::Replacement => prop_assert_eq!(v, *frames.last().unwrap()),
                TemporalFusion::Average => {
                    prop_assert!((v - mean).abs() < 1e-5);
                    prop_assert!(v >= min - 1e-6 && v <= max + 1e-6);
                }
            }
        }
    }

    #[test]
    fn maps_only_grow_and_max_scores_never_fall(
        steps in proptest::collection::vec(
            (-1.5f64..1.5, -1.5f64..1.5, -3.2f64..3.2, any::<u64>()),
            1..6,
        ),
    ) {
        let k = Intrinsics::from_hfov(24, 18, 79f64.to_radians());
        let n_pix = 24 * 18;
        let grid = GridSpec::centered(Point2::origin(), 12.0, 0.05).unwrap();
        let mut maps = Maps::new(grid, MapParams::default()).unwrap();
        for (x, y, yaw, seed) in steps {
            // Cheap deterministic per-pixel depth and scores from the seed: a mix of valid
            // depths, zeros and NaNs.
            let mut state = seed | 1;
            let mut next = || {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                (state >> 11) as f64 / (1u64 << 53) as f64
            };
            let depth: Vec<f32> = (0..n_pix)
                .map(|_| {
                    let r = next();
                    if r < 0.1 { 0.0 } else if r < 0.15 { f32::NAN } else { (0.3 + 5.0 * next()) as f32 }
                })
                .collect();
            let mut s = ScoreImage::zeros(2, 24, 18);
            for v in s.data.iter_mut() {
                *v = next() as f32;
            }
            let before_explored = maps.explored().to_vec();
            let before_obstacle = maps.obstacles().to_vec();
            let before_scores: Vec<f32> = (0..maps.channels())
                .flat_map(|c| maps.channel(c).unwrap().to_vec())
                .collect();
            let obs = observation(k, Pose2::new(x, y, yaw), 0.0, depth);
            maps.update(&obs, Some(&s)).unwrap();
            for (i, &e) in before_explored.iter().enumerate() {
                prop_assert!(!e || maps.explored()[i]);
                prop_assert!(!before_obstacle[i] || maps.obstacles()[i]);
            }
            let now: Vec<f32> = (0..2).flat_map(|c| maps.channel(c).unwrap().to_vec()).collect();
            for (i, &b) in before_scores.iter().enumerate() {
                prop_assert!(b.is_nan() || now[i] >= b);
            }
            // Scored cells received points, so they are explored; and everything explored is
            // inside the tracked box.
            let g = *maps.grid();
            let bbox = maps.explored_box();
            for (i, &ga) in maps.ga_scores().iter().enumerate() {
                prop_assert!(ga.is_nan() || maps.explored()[i]);
                if maps.explored()[i] {
                    prop_assert!(bbox.is_some_and(|b| b.contains(g.cell_of(i))));
                }
            }
        }
    }
}

#[test]
fn trace_points_are_subsampled_and_carry_the_ga_mean() {
    let (obs, s) = two_pixel_frame([0.2, 0.4], [0.6, 1.0]);
    let grid = GridSpec::centered(Point2::new(1.0, 2.0), 10.0, 0.05).unwrap();
    let mut p = stride_one(TemporalFusion::Max);
    p.trace_point_every = 1;
    let mut maps = Maps::new(grid, p).unwrap();
    let r = maps.update(&obs, Some(&s)).unwrap();
    assert_eq!(r.trace_points.len(), 2);
    assert!((r.trace_points[0].ga - 0.3).abs() < 1e-6);
    assert!((r.trace_points[1].ga - 0.8).abs() < 1e-6);
    let w = Point3::new(
        3.02,
        2.0 - 2.02 * 0.5 / obs.intrinsics.fx,
        0.88 - 2.02 * 0.5 / obs.intrinsics.fy,
    );
    let got = Point3::from(r.trace_points[0].world).cast::<f64>();
    assert!((got - w).norm() < 1e-5, "{got}");
}

#[test]
fn min_obstacle_hits_filters_single_returns() {
    // One obstacle-height point per frame in the same cell: with a threshold of 2 hits the
    // first frame leaves the cell free, the second makes it an obstacle.
    let (obs, _) = two_pixel_frame([0.0; 2], [0.0; 2]);
    let mut depth = vec![0.0f32; 640 * 480];
    depth[240 * 640 + 320] = 2.02;
    let obs = Observation { depth, ..obs };
    let grid = GridSpec::centered(Point2::new(1.0, 2.0), 10.0, 0.05).unwrap();
    let mut p = stride_one(TemporalFusion::Max);
    p.min_obstacle_hits = 2;
    let mut maps = Maps::new(grid, p).unwrap();
    let i = grid.index(Cell::new(99, 140));
    assert_eq!(maps.update(&obs, None).unwrap().newly_obstacle, 0);
    assert_eq!((maps.obstacle_hits()[i], maps.obstacles()[i]), (1, false));
    assert_eq!(maps.update(&obs, None).unwrap().newly_obstacle, 1);
    assert_eq!((maps.obstacle_hits()[i], maps.obstacles()[i]), (2, true));
    assert_eq!(maps.obstacles().iter().filter(|&&o| o).count(), 1);
}

/// A level camera at (1, 2) facing +X at a wall 10 m away with no floor in view: beyond the
/// sensor's 5 m everywhere. `habitat` = clipped readings (5.0), else the default zeros.
fn beyond_range_view(habitat: bool) -> Observation {
    let k = Intrinsics::habitat_default();
    let pose = Pose2::new(1.0, 2.0, 0.0);
    let reading = if habitat { 5.0 } else { 0.0 };
    let mut obs = observation(k, pose, 0.0, vec![reading; (k.width * k.height) as usize]);
    if habitat {
        obs.depth_clip = Some(gamap_task::task::embodiment::DepthClip {
            near: 0.5,
            far: 5.0,
        });
    }
    obs
}

#[test]
fn far_bound_pixels_free_the_floor_up_to_the_bound_only_when_asked() {
    let grid = GridSpec::centered(Point2::new(1.0, 2.0), 16.0, 0.05).unwrap();
    let run = |habitat: bool, far_is_free: bool| {
        let params = MapParams {
            far_is_free,
            ..projection_only()
        };
        let mut maps = Maps::new(grid, params).unwrap();
        let report = maps.update(&beyond_range_view(habitat), None).unwrap();
        (maps, report)
    };
    // The default sensor's zeros and habitat's clipped 5 m without the option: nothing seen.
    for (habitat, far) in [(false, false), (false, true), (true, false)] {
        let (maps, report) = run(habitat, far);
        assert_eq!(report.depth.valid, 0);
        assert!(maps.explored().iter().all(|&e| !e), "{habitat} {far}");
        assert!(maps.obstacles().iter().all(|&o| !o));
    }
    // With it, every column's ray runs to z-depth 5 m: x = 6 on the axis, and at the image's
    // edge (a = 319.5 / fx = tan 39.5° · 319.5 / 320) y = 2 + 5a.
    let (maps, report) = run(true, true);
    assert_eq!(report.depth.far, report.depth.sampled);
    assert!(
        maps.obstacles().iter().all(|&o| !o),
        "a far bound is no obstacle"
    );
    assert!(explored_at(&maps, 1.0, 2.0) && explored_at(&maps, 5.9, 2.0));
    assert!(!explored_at(&maps, 6.1, 2.0));
    let a = (39.5f64.to_radians().tan() * 319.5 / 320.0) * 0.95;
    assert!(explored_at(&maps, 5.9, 2.0 + 4.9 * a));
    assert!(
        !explored_at(&maps, 3.0, 2.0 + 2.0 * a * 1.2),
        "outside the fan"
    );
    assert!(!explored_at(&maps, 0.5, 2.0), "behind the camera");
}

#[test]
fn clipped_readings_off_give_the_default_sensors_maps() {
    // Floor and a wall 6 m ahead, read by habitat's sensor (everything beyond 5 m reads 5):
    // with the option off, the same maps as the default sensor's zeros give.
    let k = Intrinsics::habitat_default();
    let pose = Pose2::new(1.0, 2.0, 0.0);
    let wfc = camera_from_agent(&pose, CAM_H, 0.0);
    let wall = Plane {
        n: Vector3::new(1.0, 0.0, 0.0),
        offset: 7.02,
    };
    let zeros = observation(k, pose, 0.0, render(&k, &wfc, &[FLOOR, wall]));
    assert!(zeros.depth.iter().filter(|&&d| d == 0.0).count() > 1000);
    let mut clipped = zeros.clone();
    for d in &mut clipped.depth {
        *d = if *d == 0.0 { 5.0 } else { *d };
    }
    clipped.depth_clip = Some(gamap_task::task::embodiment::DepthClip {
        near: 0.5,
        far: 5.0,
    });
    let grid = GridSpec::centered(Point2::new(1.0, 2.0), 16.0, 0.05).unwrap();
    let mut a = Maps::new(grid, projection_only()).unwrap();
    let mut b = Maps::new(grid, projection_only()).unwrap();
    a.update(&zeros, None).unwrap();
    b.update(&clipped, None).unwrap();
    assert!(a.explored().iter().any(|&e| e));
    assert_eq!(a.explored(), b.explored());
    assert_eq!(a.obstacles(), b.obstacles());
    assert!(
        a.obstacles().iter().all(|&o| !o),
        "the wall is out of range"
    );
}
