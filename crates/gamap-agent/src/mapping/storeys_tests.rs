//! The stair detector on hand-made depth frames (boxes ray-cast here, never the simulator's
//! renderer) and the storey tracker on hand-computed height sequences.

use nalgebra::{Isometry3, Point2, Point3, Vector3};

use super::*;
use gamap_task::geometry::{Intrinsics, Pose2, camera_from_agent};

const CAM_H: f64 = 0.88;

/// An axis-aligned solid box.
#[derive(Clone, Copy)]
struct Block {
    min: Point3<f64>,
    max: Point3<f64>,
}

fn block(min: [f64; 3], max: [f64; 3]) -> Block {
    Block {
        min: Point3::from(min),
        max: Point3::from(max),
    }
}

/// Ray parameter of the first hit with `b` (slab method), if any.
fn hit(o: &Vector3<f64>, d: &Vector3<f64>, b: &Block) -> Option<f64> {
    let (mut t0, mut t1) = (0.0f64, f64::INFINITY);
    for a in 0..3 {
        if d[a].abs() < 1e-12 {
            if o[a] < b.min[a] || o[a] > b.max[a] {
                return None;
            }
            continue;
        }
        let (mut near, mut far) = ((b.min[a] - o[a]) / d[a], (b.max[a] - o[a]) / d[a]);
        if near > far {
            std::mem::swap(&mut near, &mut far);
        }
        t0 = t0.max(near);
        t1 = t1.min(far);
        if t0 > t1 {
            return None;
        }
    }
    (t0 > 1e-9).then_some(t0)
}

/// z-depth image of a floor plane at `floor_z` (none when `None`) and boxes; outside 0.5–5 m
/// reads 0.
fn render(
    k: &Intrinsics,
    wfc: &Isometry3<f64>,
    floor_z: Option<f64>,
    blocks: &[Block],
) -> Vec<f32> {
    render_clipping(k, wfc, floor_z, blocks, false)
}

/// [`render`], or with `clip` as habitat's sensor: beyond 5 m (or nothing hit) reads 5,
/// nearer than 0.5 m reads 0.5.
fn render_clipping(
    k: &Intrinsics,
    wfc: &Isometry3<f64>,
    floor_z: Option<f64>,
    blocks: &[Block],
    clip: bool,
) -> Vec<f32> {
    let o = wfc.translation.vector;
    let mut depth = Vec::with_capacity(k.width as usize * k.height as usize);
    for v in 0..k.height {
        for u in 0..k.width {
            let dir_cam = Vector3::new(
                (f64::from(u) - k.cx) / k.fx,
                (f64::from(v) - k.cy) / k.fy,
                1.0,
            );
            let d = wfc.rotation * dir_cam;
            let mut t = blocks
                .iter()
                .filter_map(|b| hit(&o, &d, b))
                .fold(f64::INFINITY, f64::min);
            if let Some(fz) = floor_z
                && d.z < -1e-12
            {
                t = t.min((fz - o.z) / d.z);
            }
            depth.push(if (0.5..=5.0).contains(&t) {
                t as f32
            } else if !clip {
                0.0
            } else if t > 5.0 {
                5.0
            } else {
                0.5
            });
        }
    }
    depth
}

fn frame(pose: Pose2, camera_z: f64, floor_z: Option<f64>, blocks: &[Block]) -> Observation {
    let k = Intrinsics::habitat_default();
    let wfc = camera_from_agent(&pose, camera_z, 0.0);
    let depth = render(&k, &wfc, floor_z, blocks);
    Observation {
        step: 0,
        rgb: vec![0; k.width as usize * k.height as usize * 3],
        depth,
        depth_clip: None,
        intrinsics: k,
        pose,
        world_from_camera: wfc,
    }
}

/// [`frame`] from a sensor that clips as habitat's (see [`render_clipping`]).
fn clipped_frame(
    pose: Pose2,
    camera_z: f64,
    floor_z: Option<f64>,
    blocks: &[Block],
) -> Observation {
    let k = Intrinsics::habitat_default();
    let wfc = camera_from_agent(&pose, camera_z, 0.0);
    let depth = render_clipping(&k, &wfc, floor_z, blocks, true);
    Observation {
        depth,
        depth_clip: Some(gamap_task::task::embodiment::DepthClip {
            near: 0.5,
            far: 5.0,
        }),
        ..frame(pose, camera_z, floor_z, &[])
    }
}

fn heights_of(frames: &[Observation], floor_z: f64) -> HeightMap {
    let extent = GridSpec::centered(Point2::new(0.0, 0.0), 24.0, 0.05).unwrap();
    let mut map = HeightMap::covering(&extent, floor_z).unwrap();
    for f in frames {
        map.update(f, &ProjectionParams::default()).unwrap();
    }
    map
}

/// A straight flight along +x starting at `x0`: `risers` solid steps of `riser` × `going`,
/// 1 m wide, ending in a landing 1.2 m deep at the top.
fn flight(x0: f64, risers: usize, riser: f64, going: f64) -> Vec<Block> {
    let end = x0 + risers as f64 * going + 1.2;
    (0..risers)
        .map(|i| {
            block(
                [x0 + i as f64 * going, -0.5, 0.0],
                [end, 0.5, (i + 1) as f64 * riser],
            )
        })
        .collect()
}

/// Frames from the foot of `blocks`, looking along +x from a few places, as an agent that
/// walks up to it.
fn approach(blocks: &[Block]) -> Vec<Observation> {
    [-1.5, -0.5, 0.5]
        .iter()
        .flat_map(|&x| {
            [-0.3, 0.0, 0.3]
                .iter()
                .map(move |&yaw| frame(Pose2::new(x, 0.0, yaw), CAM_H, Some(0.0), blocks))
        })
        .collect()
}

#[test]
fn a_flight_of_steps_is_a_stair_up_from_its_foot_to_its_top() {
    // 16 risers of 0.175 m, going 0.27 m (a storeyed house's flight): rises 2.8 m from x = 1.
    let blocks = flight(1.0, 16, 0.175, 0.27);
    let map = heights_of(&approach(&blocks), 0.0);
    let stairs = map.stairs();
    assert_eq!(stairs.len(), 1, "{stairs:?}");
    let s = &stairs[0];
    assert_eq!(s.direction, StairDirection::Up);
    assert!(s.rise_m >= STAIR_MIN_RISE_M, "rise {}", s.rise_m);
    // Its foot is at the first riser (x = 1) within a cell and a half, on the flight's axis.
    assert!(
        (s.foot.x - 1.0).abs() <= 1.5 * STAIR_CELL_M,
        "foot {:?}",
        s.foot
    );
    assert!(s.foot.y.abs() <= 0.5, "foot {:?}", s.foot);
    // Its exit is up the flight, where its highest level seen starts: the height of the floor
    // there is the flight's rise as far as seen.
    assert!(s.exit.x > s.foot.x + 1.0, "exit {:?}", s.exit);
    let run_seen = (s.rise_m / 0.175).floor() * 0.27;
    assert!(
        (s.exit.x - (1.0 + run_seen)).abs() <= 2.0 * STAIR_CELL_M,
        "exit {:?} for a rise of {}",
        s.exit,
        s.rise_m
    );
}

#[test]
fn a_ramp_is_a_stair_and_a_wall_is_not() {
    // A 20° ramp as thin slabs of 2 cm: rises 1.6 m over 4.4 m.
    let slope = 20f64.to_radians().tan();
    let ramp: Vec<Block> = (0..220)
        .map(|i| {
            let x = 1.0 + i as f64 * 0.02;
            block([x, -0.6, 0.0], [x + 0.02, 0.6, (x - 1.0 + 0.02) * slope])
        })
        .collect();
    let stairs = heights_of(&approach(&ramp), 0.0).stairs();
    assert_eq!(stairs.len(), 1, "{stairs:?}");
    assert_eq!(stairs[0].direction, StairDirection::Up);
    assert!(stairs[0].rise_m >= STAIR_MIN_RISE_M);

    let wall = [block([2.0, -3.0, 0.0], [2.2, 3.0, 2.6])];
    assert_eq!(heights_of(&approach(&wall), 0.0).stairs(), vec![]);
}

#[test]
fn furniture_and_clutter_are_not_stairs() {
    // A table top on legs, a bed, a sofa (seat and backrest), a pile of boxes that rises in
    // climbable steps but only to 0.9 m, a dresser.
    let scene = [
        block([1.5, -1.5, 0.70], [2.5, -0.5, 0.75]),
        block([1.5, -1.5, 0.0], [1.55, -1.45, 0.70]),
        block([2.45, -0.55, 0.0], [2.5, -0.5, 0.70]),
        block([1.5, 0.2, 0.0], [3.5, 1.8, 0.55]),
        block([3.0, -0.3, 0.0], [3.8, 0.3, 0.45]),
        block([3.6, -0.3, 0.45], [3.8, 0.3, 0.9]),
        block([1.2, 2.0, 0.0], [1.6, 2.4, 0.3]),
        block([1.6, 2.0, 0.0], [2.0, 2.4, 0.6]),
        block([2.0, 2.0, 0.0], [2.4, 2.4, 0.9]),
        block([1.5, -3.0, 0.0], [2.0, -2.2, 1.1]),
    ];
    let frames: Vec<Observation> = [-0.8, 0.0, 0.8]
        .iter()
        .flat_map(|&yaw| {
            [-1.0, 0.0].map(|x| frame(Pose2::new(x, 0.0, yaw), CAM_H, Some(0.0), &scene))
        })
        .collect();
    let stairs = heights_of(&frames, 0.0).stairs();
    assert_eq!(stairs, vec![], "furniture taken for a stair");
}

/// The first test's flight under an upper floor at 2.8 m with its well open at the top: an
/// exterior wall along one side, a railing (0.95 m, above the camera) along the other and
/// across the foot end. Returns the blocks and the x of the flight's head.
fn stairwell() -> (Vec<Block>, f64) {
    let mut blocks = flight(1.0, 16, 0.175, 0.27);
    // The last riser, where the landing at the upper floor's height begins.
    let top_x = 1.0 + 15.0 * 0.27;
    blocks.push(block([-3.0, -0.7, 0.0], [top_x + 4.0, -0.5, 5.6]));
    blocks.push(block([top_x, -0.5, 2.6], [top_x + 4.0, 3.0, 2.8]));
    blocks.push(block([-3.0, 0.5, 2.6], [top_x, 3.0, 2.8]));
    blocks.push(block([-3.0, -0.5, 2.6], [1.0, 0.5, 2.8]));
    blocks.push(block([1.0, 0.5, 2.8], [top_x, 0.55, 3.75]));
    blocks.push(block([0.95, -0.5, 2.8], [1.0, 0.5, 3.75]));
    (blocks, top_x)
}

#[test]
fn a_stairwell_seen_from_the_floor_above_is_a_stair_down() {
    // The stairwell seen from 1–2 m back on the landing. No tread is in a level camera's
    // view from up here; the well's wall, seen far below the floor, is.
    let (mut blocks, top_x) = stairwell();
    let frames: Vec<Observation> = [top_x + 1.0, top_x + 1.5, top_x + 2.0]
        .iter()
        .flat_map(|&x| {
            [
                std::f64::consts::PI - 0.25,
                std::f64::consts::PI,
                std::f64::consts::PI + 0.25,
            ]
            .map(|yaw| frame(Pose2::new(x, 0.0, yaw), 2.8 + CAM_H, Some(0.0), &blocks))
        })
        .collect();
    let stairs = heights_of(&frames, 2.8).stairs();
    assert!(!stairs.is_empty(), "no flight down found");
    assert!(
        stairs.iter().all(|s| s.direction == StairDirection::Down),
        "{stairs:?}"
    );
    let s = &stairs[0];
    assert!(s.rise_m <= -STAIR_MIN_RISE_M, "rise {}", s.rise_m);
    // It leaves this floor at the well's open end and goes along the well, toward −x, inside it.
    assert!(
        (s.foot.x - top_x).abs() <= 2.0 * STAIR_CELL_M,
        "foot {:?}",
        s.foot
    );
    assert!(s.exit.x < s.foot.x - 1.0, "exit {:?}", s.exit);
    assert!(
        s.exit.x > 1.0 - STAIR_CELL_M && s.exit.y.abs() < 0.5 + STAIR_CELL_M,
        "exit {:?}",
        s.exit
    );

    // The same floor without the well (covered over): nothing.
    blocks.push(block([1.0, -0.5, 2.6], [top_x, 0.5, 2.8]));
    let frames: Vec<Observation> = [top_x + 1.0, top_x + 2.0]
        .iter()
        .map(|&x| {
            frame(
                Pose2::new(x, 0.0, std::f64::consts::PI),
                2.8 + CAM_H,
                Some(0.0),
                &blocks,
            )
        })
        .collect();
    assert_eq!(heights_of(&frames, 2.8).stairs(), vec![]);
}

#[test]
fn a_stairwell_seen_from_its_head_is_a_stair_down_that_starts_there() {
    // The agent came along the landing from the side and stands at the flight's head: it saw
    // the landing's floor up to the well's edge from the side, and looks down the well from
    // its very edge, where neither the first treads nor the floor at its feet are in view
    // (nothing nearer than 1.43 m is), and where every ray into the well ends beyond the
    // sensor's 5 m. As habitat's sensor, those read its far bound.
    let (blocks, top_x) = stairwell();
    let frames = |see: fn(Pose2, f64, Option<f64>, &[Block]) -> Observation| -> Vec<Observation> {
        let mut frames = vec![see(
            Pose2::new(top_x + 0.3, 1.6, -std::f64::consts::FRAC_PI_2),
            2.8 + CAM_H,
            Some(0.0),
            &blocks,
        )];
        for yaw in [-0.25, 0.0, 0.25] {
            frames.push(see(
                Pose2::new(top_x + 0.2, 0.0, std::f64::consts::PI + yaw),
                2.8 + CAM_H,
                Some(0.0),
                &blocks,
            ));
        }
        frames
    };
    let clipped = heights_of(&frames(clipped_frame), 2.8);
    let stairs = clipped.stairs();
    assert!(!stairs.is_empty(), "no flight down found from its head");
    let s = &stairs[0];
    assert_eq!(s.direction, StairDirection::Down);
    // It leaves this floor at the head and runs along the well, toward −x.
    assert!(
        (s.foot.x - top_x).abs() <= 2.0 * STAIR_CELL_M && s.foot.y.abs() < 0.5,
        "foot {:?}, head at x = {top_x}",
        s.foot
    );
    assert!(s.exit.x < s.foot.x - 1.0, "exit {:?}", s.exit);
    // Without the far bound's readings (a sensor that reads 0 beyond its range) the well is
    // seen through in fewer cells: those rays are most of what the head shows of it.
    let holes = |m: &HeightMap| {
        let g = *m.grid();
        (0..g.rows)
            .flat_map(|r| (0..g.cols).map(move |c| Cell::new(r, c)))
            .filter(|&c| m.seen_through(c).0 >= 3)
            .count()
    };
    let unclipped = heights_of(&frames(frame), 2.8);
    assert!(
        holes(&clipped) > 2 * holes(&unclipped),
        "seen through {} cells with the far bound, {} without",
        holes(&clipped),
        holes(&unclipped)
    );
}

#[test]
fn a_start_on_a_flight_moves_the_start_floor_to_where_the_agent_first_walks_level() {
    let at = |x: f64| Point2::new(x, 0.0);
    // Started on the 7th riser (1.2 m) and walked down: the floor below is the start's storey.
    let mut t = StoreyTracker::new(1.2);
    assert_eq!(t.observe(at(0.0), 1.2), None);
    for i in 1..=6 {
        assert_eq!(
            t.observe(at(0.27 * f64::from(i)), 1.2 - 0.2 * f64::from(i)),
            None
        );
    }
    assert_eq!(t.observe(at(1.9), 0.0), None);
    let moved = Some(StoreyChange {
        from: 0,
        to: 0,
        is_new: true,
    });
    assert_eq!(t.observe(at(2.15), 0.01), moved);
    assert_eq!((t.current(), t.floors()), (0, &[0.01][..]));
    // Walked on, the floor is confirmed: a landing later is not a floor.
    for x in 0..4 {
        assert_eq!(t.observe(at(2.4 + 0.25 * f64::from(x)), 0.01), None);
    }
    for x in 0..6 {
        assert_eq!(t.observe(at(4.0 + 0.25 * f64::from(x)), 1.4), None);
    }
    assert_eq!(t.floors(), &[0.01]);
    // Started on a flight and walked up to the floor above (within a storey's gap of the start).
    let mut t = StoreyTracker::new(1.6);
    for i in 1..=6 {
        assert_eq!(
            t.observe(at(0.27 * f64::from(i)), 1.6 + 0.2 * f64::from(i)),
            None
        );
    }
    assert_eq!(t.observe(at(1.9), 2.8), None);
    assert_eq!(t.observe(at(2.15), 2.8), moved);
    assert_eq!(t.floors(), &[2.8]);
    // Started on a level floor: walking on with the navmesh's few centimetres changes nothing.
    let mut t = StoreyTracker::new(0.0);
    for x in 0..12 {
        let z = [0.0, 0.02, 0.04, 0.05][x % 4];
        assert_eq!(t.observe(at(0.25 * x as f64), z), None);
    }
    assert_eq!(t.floors(), &[0.0]);
}

#[test]
fn the_tracker_follows_a_climb_and_ignores_a_landing() {
    let mut t = StoreyTracker::new(0.0);
    let at = |x: f64| Point2::new(x, 0.0);
    // Walking on the floor, with a little navmesh unevenness: same storey.
    assert_eq!(t.observe(at(0.0), 0.0), None);
    assert_eq!(t.observe(at(0.25), 0.02), None);
    // Up a flight: 0.175 m a step, never level, so no storey until the top.
    for i in 1..=16 {
        assert_eq!(
            t.observe(at(0.25 + 0.27 * i as f64), 0.175 * i as f64),
            None
        );
    }
    // Level steps at 2.8 m: the second settles a new storey.
    assert_eq!(t.observe(at(5.0), 2.8), None);
    assert_eq!(
        t.observe(at(5.25), 2.81),
        Some(StoreyChange {
            from: 0,
            to: 1,
            is_new: true
        })
    );
    assert_eq!(t.current(), 1);
    assert_eq!(t.floors(), &[0.0, 2.81]);
    // The band of heights of each storey.
    assert_eq!(t.storey_of_height(1.0), Some(0));
    assert_eq!(t.storey_of_height(2.7), Some(1));
    assert_eq!(t.storey_of_height(4.0), Some(1));
    assert_eq!(t.storey_of_height(5.0), None);
    // Back down: the known floor is recognised as soon as the foot is within tolerance.
    assert_eq!(t.observe(at(4.0), 1.4), None);
    assert_eq!(
        t.observe(at(3.0), 0.17),
        Some(StoreyChange {
            from: 1,
            to: 0,
            is_new: false
        })
    );
    // A landing halfway (1.4 m), walked level after a metre on the floor: not a storey.
    let mut t = StoreyTracker::new(0.0);
    for x in 0..5 {
        assert_eq!(t.observe(at(f64::from(x) * 0.25), 0.0), None);
    }
    for x in 5..11 {
        assert_eq!(t.observe(at(f64::from(x) * 0.25), 1.4), None);
    }
    assert_eq!(t.floors(), &[0.0]);
    // Turning in place on a high step (no horizontal move) does not settle, nor does one
    // level step along a tread; two level steps do.
    let mut t = StoreyTracker::new(0.0);
    assert_eq!(t.observe(at(0.0), 2.45), None);
    assert_eq!(t.observe(at(0.0), 2.45), None);
    assert_eq!(t.observe(at(0.0), 2.45), None);
    assert_eq!(t.observe(at(0.25), 2.625), None);
    assert_eq!(t.observe(at(0.5), 2.63), None);
    assert_eq!(
        t.observe(at(0.75), 2.63),
        Some(StoreyChange {
            from: 0,
            to: 1,
            is_new: true
        })
    );
    // Heights that are not numbers change nothing.
    assert_eq!(t.observe(at(0.0), f64::NAN), None);
    assert_eq!(t.current(), 1);
}

#[test]
fn a_storey_is_entered_where_the_navmesh_ramps_and_jitters_past_a_flights_foot() {
    let at = |x: f64| Point2::new(x, 0.0);
    let mut t = StoreyTracker::new(2.84);
    for x in 0..5 {
        assert_eq!(t.observe(at(0.25 * f64::from(x)), 2.84), None);
    }
    // Down a flight: 0.164 m a step is never level.
    for i in 1..=15 {
        let x = 1.25 + 0.25 * f64::from(i);
        assert_eq!(
            t.observe(at(x), 2.84 - 0.164 * f64::from(i)),
            None,
            "step {i}"
        );
    }
    // Past the foot (0.38 m by then) the navmesh's surface runs on above the floor and
    // jitters: 0.307, 0.285, 0.382 m on three forward steps (Recast's detail mesh at
    // s20005-2's flight in hm3d-like-val). Two steps within 0.1 m settle the storey.
    assert_eq!(t.observe(at(5.25), 0.307), None);
    assert_eq!(
        t.observe(at(5.5), 0.285),
        Some(StoreyChange {
            from: 0,
            to: 1,
            is_new: true
        })
    );
    assert_eq!(t.floors(), &[2.84, 0.285]);
    // A start on a flight climbed across its treads (0.097 and 0.099 m on two steps,
    // `s20050-2`) is still no floor: the start's floor may lie at any height, so it keeps the
    // strict rule.
    let mut t = StoreyTracker::new(1.693);
    assert_eq!(t.observe(at(0.0), 1.693), None);
    assert_eq!(t.observe(at(0.25), 1.790), None);
    assert_eq!(t.observe(at(0.5), 1.889), None);
    assert_eq!(t.floors(), &[1.693]);
}

#[test]
fn the_floor_is_where_the_depth_sees_it_not_where_the_feet_say() {
    // A camera 0.88 m above feet that a navmesh put 0.16 m above the floor, in a room.
    let room = [
        block([3.0, -3.0, 0.0], [3.2, 3.0, 2.6]),
        block([1.0, 1.0, 0.0], [2.0, 2.0, 0.45]),
    ];
    let obs = frame(Pose2::new(0.0, 0.0, 0.3), 0.16 + CAM_H, Some(0.0), &room);
    let seen = floor_height_seen(&obs, 0.16, &ProjectionParams::default()).unwrap();
    assert!(seen.abs() <= 0.01, "floor seen at {seen}");
    // At the foot of a flight between the walls of its hall, its treads fill the view and
    // the first lies within a riser of the feet: the floor is never above the feet, so a tread
    // is never the floor.
    let mut hall = flight(0.6, 8, 0.18, 0.27);
    hall.push(block([-2.0, -0.55, 0.0], [5.0, -0.5, 3.0]));
    hall.push(block([-2.0, 0.5, 0.0], [5.0, 0.55, 3.0]));
    let obs = frame(Pose2::new(-0.6, 0.0, 0.0), 0.1 + CAM_H, Some(0.0), &hall);
    let seen = floor_height_seen(&obs, 0.1, &ProjectionParams::default());
    assert!(
        seen.is_none_or(|z| z.abs() <= 0.01),
        "floor seen at {seen:?} before a flight"
    );
    // A wall 1.8 m ahead with the floor before it hidden: rows two apart on the wall differ
    // by less than a centimetre in height, yet it is no floor.
    let wall = [block([1.8, -3.0, 0.0], [2.0, 3.0, 2.6])];
    let obs = frame(Pose2::new(0.0, 0.0, 0.0), 0.1 + CAM_H, None, &wall);
    let seen = floor_height_seen(&obs, 0.1, &ProjectionParams::default());
    assert_eq!(seen, None, "a wall seen as a floor at {seen:?}");
    // Nothing within reach of the feet's height: no answer rather than a wall's.
    let obs = frame(Pose2::new(0.0, 0.0, 0.0), 3.0 + CAM_H, None, &room);
    assert_eq!(
        floor_height_seen(&obs, 3.0, &ProjectionParams::default()),
        None
    );
}
