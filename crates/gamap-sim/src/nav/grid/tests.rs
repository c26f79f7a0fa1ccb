//! Scene-level tests of navigability, geodesics and view points on hand-built scenes.

use std::sync::OnceLock;

use nalgebra::{Isometry3, Point2, Translation3, UnitQuaternion, Vector3};
use proptest::prelude::*;

use super::*;
use crate::scene::{InstanceId, Material, PartKind, Scene, Shape, Texture};
use gamap_task::rng::SimRng;
use gamap_task::task::Category;

fn mat() -> Material {
    Material::new(Texture::Plain, [0.5; 3], 7)
}

fn pose(c: [f64; 3], yaw: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(c[0], c[1], c[2]),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw),
    )
}

fn add_box(s: &mut Scene, id: InstanceId, c: [f64; 3], h: [f64; 3], yaw: f64) {
    s.add_primitive(
        id,
        PartKind::Body,
        Shape::Box {
            half_extents: Vector3::new(h[0], h[1], h[2]),
        },
        pose(c, yaw),
        mat(),
    );
}

/// A scene with bounds `[x0, x1] × [y0, y1]`, a floor slab with its top at z = 0 and a
/// ceiling slab at 2.5 m (neither may block).
fn base(x0: f64, y0: f64, x1: f64, y1: f64) -> Scene {
    let mut s = Scene::new(Point2::new(x0, y0), Point2::new(x1, y1), 2.5);
    let (cx, cy, hx, hy) = (
        (x0 + x1) / 2.0,
        (y0 + y1) / 2.0,
        (x1 - x0) / 2.0,
        (y1 - y0) / 2.0,
    );
    let floor = s.add_instance(Category::Floor, None, Point2::new(cx, cy), 0.0);
    add_box(&mut s, floor, [cx, cy, -0.05], [hx, hy, 0.05], 0.0);
    let ceiling = s.add_instance(Category::Ceiling, None, Point2::new(cx, cy), 0.0);
    add_box(&mut s, ceiling, [cx, cy, 2.55], [hx, hy, 0.05], 0.0);
    s
}

/// A wall box between two XY points (axis-aligned), 0.1 m thick, 2.5 m tall.
fn add_wall(s: &mut Scene, a: [f64; 2], b: [f64; 2]) {
    let id = s.add_instance(Category::Wall, None, Point2::new(a[0], a[1]), 0.0);
    let (cx, cy) = ((a[0] + b[0]) / 2.0, (a[1] + b[1]) / 2.0);
    let hx = ((b[0] - a[0]).abs() / 2.0).max(0.05);
    let hy = ((b[1] - a[1]).abs() / 2.0).max(0.05);
    add_box(s, id, [cx, cy, 1.25], [hx, hy, 1.25], 0.0);
}

/// Two rooms split by a wall at x = 0 with a doorway at y in [1, 2].
fn doorway_scene() -> Scene {
    let mut s = base(-3.0, -3.0, 3.0, 3.0);
    add_wall(&mut s, [0.0, -3.0], [0.0, 1.0]);
    add_wall(&mut s, [0.0, 2.0], [0.0, 3.0]);
    // Lintel over the doorway: above the agent, so it must not block.
    let l = s.add_instance(Category::DoorFrame, None, Point2::new(0.0, 1.5), 0.0);
    add_box(&mut s, l, [0.0, 1.5, 2.25], [0.05, 0.5, 0.25], 0.0);
    s
}

/// A 6 × 6 m room with outer walls and furniture of every shape.
fn furnished_scene() -> Scene {
    let mut s = base(0.0, 0.0, 6.0, 6.0);
    add_wall(&mut s, [0.05, 0.0], [0.05, 6.0]);
    add_wall(&mut s, [5.95, 0.0], [5.95, 6.0]);
    add_wall(&mut s, [0.0, 0.05], [6.0, 0.05]);
    add_wall(&mut s, [0.0, 5.95], [6.0, 5.95]);
    let t = s.add_instance(Category::Table, Some(0), Point2::new(2.0, 2.0), 0.0);
    add_box(&mut s, t, [2.0, 2.0, 0.4], [0.6, 0.4, 0.4], 0.5);
    let p = s.add_instance(Category::Plant, Some(0), Point2::new(4.0, 1.5), 0.0);
    s.add_primitive(
        p,
        PartKind::Pot,
        Shape::Cylinder {
            radius_bottom: 0.2,
            radius_top: 0.3,
            half_height: 0.3,
        },
        pose([4.0, 1.5, 0.3], 0.0),
        mat(),
    );
    let c = s.add_instance(Category::Chair, Some(0), Point2::new(3.5, 4.0), 0.0);
    s.add_primitive(
        c,
        PartKind::SeatCushion,
        Shape::Ellipsoid {
            radii: Vector3::new(0.5, 0.3, 0.3),
        },
        pose([3.5, 4.0, 0.45], 0.3),
        mat(),
    );
    let r = s.add_instance(Category::Rug, Some(0), Point2::new(1.5, 4.5), 0.0);
    add_box(&mut s, r, [1.5, 4.5, 0.005], [0.8, 0.6, 0.005], 0.0);
    s
}

fn furnished() -> &'static (Scene, NavGrid) {
    static CELL: OnceLock<(Scene, NavGrid)> = OnceLock::new();
    CELL.get_or_init(|| {
        let s = furnished_scene();
        let g = NavGrid::build(&s, NavParams::default());
        (s, g)
    })
}

fn doorway() -> &'static (Scene, NavGrid) {
    static CELL: OnceLock<(Scene, NavGrid)> = OnceLock::new();
    CELL.get_or_init(|| {
        let s = doorway_scene();
        let g = NavGrid::build(&s, NavParams::default());
        (s, g)
    })
}

fn p2(x: f64, y: f64) -> Point2<f64> {
    Point2::new(x, y)
}

#[test]
fn disc_against_box_faces_corners_and_rotation() {
    let mut s = base(-5.0, -5.0, 5.0, 5.0);
    let id = s.add_instance(Category::Cabinet, None, Point2::origin(), 0.0);
    add_box(&mut s, id, [0.0, 0.0, 0.5], [0.5, 0.5, 0.5], 0.0);
    let rot = s.add_instance(Category::Cabinet, None, p2(3.0, 0.0), 0.0);
    add_box(
        &mut s,
        rot,
        [3.0, 0.0, 0.5],
        [0.5, 0.2, 0.5],
        std::f64::consts::FRAC_PI_6,
    );
    let rug = s.add_instance(Category::Rug, None, p2(-3.0, -3.0), 0.0);
    add_box(&mut s, rug, [-3.0, -3.0, 0.005], [1.0, 1.0, 0.005], 0.0);
    let g = NavGrid::build(&s, NavParams::default());
    // Faces: 0.17 m away overlaps the 0.18 m disc, 0.19 m does not.
    assert!(!g.is_navigable(p2(0.67, 0.0)));
    assert!(g.is_navigable(p2(0.69, 0.0)));
    assert!(!g.is_navigable(p2(0.0, -0.67)));
    assert!(g.is_navigable(p2(0.0, -0.69)));
    // Corner (0.5, 0.5): offsets (0.13, 0.13) are 0.184 m away (free) although each axis gap
    // is below the radius; (0.12, 0.12) is 0.170 m away (blocked).
    assert!(g.is_navigable(p2(0.63, 0.63)));
    assert!(!g.is_navigable(p2(0.62, 0.62)));
    // Rotated box (yaw 30°): along its local +y face normal, 0.2 + 0.17 vs 0.2 + 0.19.
    let n = Vector3::new(
        -(std::f64::consts::FRAC_PI_6).sin(),
        std::f64::consts::FRAC_PI_6.cos(),
        0.0,
    );
    let at = |d: f64| p2(3.0 + n.x * d, n.y * d);
    assert!(!g.is_navigable(at(0.37)));
    assert!(g.is_navigable(at(0.39)));
    // The rug, floor and ceiling never block; outside the bounds is never navigable.
    assert!(g.is_navigable(p2(-3.0, -3.0)));
    assert!(!g.is_navigable(p2(5.01, 2.0)));
    assert!(!g.is_navigable(p2(f64::NAN, 0.0)));
    // Occupancy: the box's centre cell is blocked, cells 0.1 m outside are not (but are too
    // close to be navigable).
    let (r, c) = g.cell_of(p2(0.0, 0.0)).expect("inside the grid");
    let i = r * g.cols() + c;
    assert!(g.blocked_cells()[i] && !g.navigable_cells()[i]);
    let (r, c) = g.cell_of(p2(0.61, 0.0)).expect("inside the grid");
    let i = r * g.cols() + c;
    assert!(!g.blocked_cells()[i] && !g.navigable_cells()[i]);
}

#[test]
fn grid_layout_matches_the_documented_convention() {
    let s = base(-1.0, 2.0, 1.0, 3.0);
    let g = NavGrid::build(&s, NavParams::default());
    assert_eq!((g.rows(), g.cols()), (20, 40));
    assert_eq!(g.origin(), p2(-1.0, 2.0));
    assert_eq!(g.cell_of(p2(-0.99, 2.01)), Some((0, 0)));
    assert_eq!(g.cell_of(p2(-0.99, 2.96)), Some((19, 0)));
    assert_eq!(g.cell_of(p2(0.99, 2.01)), Some((0, 39)));
    assert_eq!(g.cell_of(p2(1.01, 2.5)), None);
    let c = g.cell_center(3, 5);
    assert!((c.x - (-1.0 + 5.5 * 0.05)).abs() < 1e-12 && (c.y - (2.0 + 3.5 * 0.05)).abs() < 1e-12);
    assert_eq!(g.navigable_cells().len(), 800);
}

#[test]
fn walls_stop_moves_and_doorways_let_them_through() {
    let (_, g) = doorway();
    assert!(g.is_navigable(p2(-0.5, -1.0)) && g.is_navigable(p2(0.5, -1.0)));
    assert!(!g.move_is_free(p2(-0.5, -1.0), p2(0.5, -1.0)));
    // Through the middle of the doorway, under the lintel.
    assert!(g.move_is_free(p2(-0.5, 1.5), p2(0.5, 1.5)));
    // 0.25 m from the jamb corner passes, 0.15 m does not.
    assert!(g.move_is_free(p2(-0.5, 1.25), p2(0.5, 1.25)));
    assert!(!g.move_is_free(p2(-0.5, 1.15), p2(0.5, 1.15)));
    // A step that would end 0.17 m from the wall face (x = -0.05) is refused.
    assert!(!g.move_is_free(p2(-0.5, -1.0), p2(-0.22, -1.0)));
    assert!(g.move_is_free(p2(-0.5, -1.0), p2(-0.24, -1.0)));
    // Leaving the bounds is refused.
    assert!(!g.move_is_free(p2(2.9, 0.0), p2(3.1, 0.0)));
    // Both rooms are one component through the door.
    assert!(g.in_main_component(p2(-1.5, -1.0)) && g.in_main_component(p2(1.5, -1.0)));
}

#[test]
fn doorway_detour_matches_the_hand_computed_shortest_path() {
    let (_, g) = doorway();
    let (a, b) = (p2(-1.5, -1.0), p2(1.5, -1.0));
    // The inflated jamb corners are circles of radius r around (∓0.05, 1). The shortest path:
    // tangent from A to the left circle, arc over its top, 0.1 m straight along y = 1 + r,
    // the mirror image down to B.
    let r: f64 = 0.18;
    let c1 = p2(-0.05, 1.0);
    let d = (a - c1).norm();
    let tangent = (d * d - r * r).sqrt();
    let phi = (a.y - c1.y).atan2(a.x - c1.x); // direction from the corner to A
    let touch = phi - (r / d).acos() + std::f64::consts::TAU; // tangent point, upper left
    let arc = r * (touch - std::f64::consts::FRAC_PI_2);
    let expected = 2.0 * (tangent + arc) + 0.1;
    assert!((expected - 5.3936).abs() < 1e-3, "hand value {expected}");
    let geo = g.geodesic_distance(a, b).expect("connected");
    assert!(
        geo >= expected - 1e-9,
        "{geo} < {expected}: shorter than any free path"
    );
    assert!(geo <= expected * 1.03, "{geo} vs {expected}");
    // Distances are symmetric and agree with the field.
    let back = g.geodesic_distance(b, a).expect("connected");
    assert!((geo - back).abs() < 1e-9);
    let f = g.distance_field(&[b]).distance(a).expect("connected");
    assert!((geo - f).abs() < 1e-12);
}

#[test]
fn empty_room_geodesics_are_within_3_percent_of_euclidean() {
    let s = base(0.0, 0.0, 8.0, 8.0);
    let g = NavGrid::build(&s, NavParams::default());
    let mut rng = SimRng::new(11);
    let mut worst: f64 = 1.0;
    for _ in 0..40 {
        let a = g.sample_navigable(&mut rng).expect("room is navigable");
        let b = g.sample_navigable(&mut rng).expect("room is navigable");
        let e = (a - b).norm();
        if e < 1.0 {
            continue;
        }
        let geo = g.geodesic_distance(a, b).expect("one room");
        assert!(geo >= e - 1e-9);
        worst = worst.max(geo / e);
    }
    assert!(worst <= 1.03, "worst ratio {worst}");
    // Along a lattice axis the distance is exact.
    let geo = g
        .geodesic_distance(p2(1.025, 4.025), p2(6.025, 4.025))
        .expect("one room");
    assert!((geo - 5.0).abs() < 1e-9, "{geo}");
    // Within DIRECT_RADIUS with a clear line, exact too.
    let geo = g
        .geodesic_distance(p2(2.0, 2.0), p2(2.3, 2.4))
        .expect("one room");
    assert!((geo - 0.5).abs() < 1e-12, "{geo}");
}

#[test]
fn unreachable_or_blocked_points_have_no_distance() {
    // A closed wall at x = 1 splits a 1 m pocket from the 4 m main room.
    let mut s = base(0.0, 0.0, 5.0, 3.0);
    add_wall(&mut s, [1.0, 0.0], [1.0, 3.0]);
    let id = s.add_instance(Category::Cabinet, None, p2(3.0, 1.5), 0.0);
    add_box(&mut s, id, [3.0, 1.5, 0.5], [0.3, 0.3, 0.5], 0.0);
    let g = NavGrid::build(&s, NavParams::default());
    let pocket = p2(0.5, 1.5);
    let main = p2(4.0, 1.5);
    assert!(g.is_navigable(pocket) && !g.in_main_component(pocket));
    assert!(g.in_main_component(main));
    assert_eq!(g.geodesic_distance(pocket, main), None);
    assert_eq!(g.geodesic_distance(main, pocket), None);
    assert_eq!(
        g.geodesic_distance(p2(3.0, 1.5), main),
        None,
        "inside the cabinet"
    );
    assert_eq!(
        g.geodesic_distance(p2(-1.0, 1.5), main),
        None,
        "outside the bounds"
    );
    let f = g.distance_field(&[main]);
    assert_eq!(f.distance(pocket), None);
    let (r, c) = g.cell_of(pocket).expect("in grid");
    assert!(f.cell_distances()[r * g.cols() + c].is_infinite());
    assert!(!g.navigable_cells()[r * g.cols() + c]);
    // Sampling never lands in the pocket.
    let mut rng = SimRng::new(3);
    for _ in 0..200 {
        let p = g.sample_navigable(&mut rng).expect("main room");
        assert!(p.x > 1.05 + 0.18 && g.is_navigable(p) && g.in_main_component(p));
    }
    // A field from a source off the navigable set is empty.
    let f = g.distance_field(&[pocket]);
    assert!(f.cell_distances().iter().all(|d| d.is_infinite()));
    assert_eq!(f.distance(main), None);
}

#[test]
fn multi_source_field_is_the_min_of_single_source_fields() {
    let (_, g) = furnished();
    let sources = [p2(1.0, 1.0), p2(5.0, 5.0), p2(3.0, 2.8), p2(1.2, 5.2)];
    let multi = g.distance_field(&sources);
    let singles: Vec<DistanceField> = sources.iter().map(|s| g.distance_field(&[*s])).collect();
    for (i, d) in multi.cell_distances().iter().enumerate() {
        let m = singles
            .iter()
            .map(|f| f.cell_distances()[i])
            .fold(f64::INFINITY, f64::min);
        assert!(d == &m || (d - m).abs() < 1e-9, "cell {i}: {d} vs {m}");
    }
    let mut rng = SimRng::new(5);
    for _ in 0..50 {
        let p = g.sample_navigable(&mut rng).expect("navigable");
        let m = singles
            .iter()
            .filter_map(|f| f.distance(p))
            .fold(f64::INFINITY, f64::min);
        let d = multi.distance(p).expect("connected");
        assert!((d - m).abs() < 1e-9, "{d} vs {m}");
    }
    // Each source is at distance 0 from itself.
    for s in &sources {
        assert_eq!(multi.distance(*s), Some(0.0));
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]
    #[test]
    fn geodesic_is_never_shorter_than_euclidean(ax in 0.0f64..6.0, ay in 0.0f64..6.0, bx in 0.0f64..6.0, by in 0.0f64..6.0) {
        let (_, g) = furnished();
        let (a, b) = (p2(ax, ay), p2(bx, by));
        let geo = g.geodesic_distance(a, b);
        prop_assert_eq!(geo.is_some(), g.in_main_component(a) && g.in_main_component(b));
        if let Some(d) = geo {
            prop_assert!(d >= (a - b).norm() - 1e-9, "{} < {}", d, (a - b).norm());
            let back = g.geodesic_distance(b, a).expect("symmetric reachability");
            prop_assert!((d - back).abs() < 1e-9);
        }
    }
}

#[test]
fn furnished_room_blocks_each_shape_and_keeps_one_component() {
    let (_, g) = furnished();
    // Cylinder pot: radius 0.3 at the top (z = 0.6 inside the band): 0.47 blocked, 0.49 free.
    assert!(!g.is_navigable(p2(4.0 + 0.47, 1.5)));
    assert!(g.is_navigable(p2(4.0 + 0.49, 1.5)));
    // Ellipsoid cushion (centre z 0.45, semi-axis z 0.3): the widest section is at its centre;
    // along its yawed x axis 0.5 + 0.17 is blocked, 0.5·1.005 + 0.19 free.
    let u = Vector3::new(0.3f64.cos(), 0.3f64.sin(), 0.0);
    assert!(!g.is_navigable(p2(3.5 + u.x * 0.67, 4.0 + u.y * 0.67)));
    assert!(g.is_navigable(p2(3.5 + u.x * 0.70, 4.0 + u.y * 0.70)));
    // The rug does not block.
    assert!(g.is_navigable(p2(1.5, 4.5)));
    // Every navigable cell is reachable from every other.
    let f = g.distance_field(&[p2(1.0, 1.0)]);
    for (nav, d) in g.navigable_cells().iter().zip(f.cell_distances()) {
        assert_eq!(*nav, d.is_finite());
    }
}

/// Distance from `p` to the axis-aligned rectangle `[x0, x1] × [y0, y1]`.
fn rect_distance(p: Point2<f64>, x0: f64, y0: f64, x1: f64, y1: f64) -> f64 {
    let dx = (x0 - p.x).max(p.x - x1).max(0.0);
    let dy = (y0 - p.y).max(p.y - y1).max(0.0);
    dx.hypot(dy)
}

#[test]
fn view_points_are_the_visible_navigable_ring_and_walls_hide_the_back() {
    // Box object (table) at (3, 3), 0.6 × 0.6 × 0.8 m; a wall at x = 2 with a gap at the top.
    let mut s = base(0.0, 0.0, 6.0, 6.0);
    add_wall(&mut s, [2.0, 0.0], [2.0, 4.5]);
    let t = s.add_instance(Category::Table, Some(0), p2(3.0, 3.0), 0.0);
    add_box(&mut s, t, [3.0, 3.0, 0.4], [0.3, 0.3, 0.4], 0.0);
    let g = NavGrid::build(&s, NavParams::default());
    let params = ViewPointParams::default();
    let vps = view_points(&s, &g, t, &params);
    // Behind the wall, within 1 m, navigable and connected through the gap, but hidden.
    let hidden = p2(1.75, 3.05);
    assert!(rect_distance(hidden, 2.7, 2.7, 3.3, 3.3) <= 1.0);
    assert!(g.in_main_component(hidden));
    assert!(!vps.iter().any(|p| (p - hidden).norm() < 1e-9));
    // Independent expectation: on the object's side of the wall nothing occludes, so the view
    // points are exactly the grid points at least r and at most 1 m from the box (and clear
    // of the wall face at x = 2.05).
    let mut expected = Vec::new();
    for j in 0..60 {
        for i in 0..60 {
            let p = p2(0.05 + 0.1 * i as f64, 0.05 + 0.1 * j as f64);
            let d = rect_distance(p, 2.7, 2.7, 3.3, 3.3);
            if (0.18..=1.0).contains(&d) && p.x > 2.05 + 0.18 {
                expected.push(p);
            }
        }
    }
    assert_eq!(vps.len(), expected.len());
    for (a, b) in vps.iter().zip(&expected) {
        assert!((a - b).norm() < 1e-9, "{a:?} vs {b:?}");
    }
    for p in &vps {
        assert!(rect_distance(*p, 2.7, 2.7, 3.3, 3.3) <= params.max_distance + params.spacing);
        assert!(g.is_navigable(*p) && g.in_main_component(*p));
    }
    // Unknown instance: none.
    assert!(view_points(&s, &g, InstanceId(999), &params).is_empty());
}

#[test]
fn view_points_see_past_other_objects_only_when_unoccluded() {
    // A tall cabinet between the goal and points on its far side hides the goal from them.
    let mut s = base(0.0, 0.0, 6.0, 6.0);
    let goal = s.add_instance(Category::Toilet, Some(0), p2(3.0, 3.0), 0.0);
    s.add_primitive(
        goal,
        PartKind::Bowl,
        Shape::Ellipsoid {
            radii: Vector3::new(0.2, 0.25, 0.2),
        },
        pose([3.0, 3.0, 0.3], 0.0),
        mat(),
    );
    let wall = s.add_instance(Category::Cabinet, Some(0), p2(3.0, 3.6), 0.0);
    add_box(&mut s, wall, [3.0, 3.6, 1.0], [1.5, 0.05, 1.0], 0.0);
    let g = NavGrid::build(&s, NavParams::default());
    let vps = view_points(&s, &g, goal, &ViewPointParams::default());
    assert!(!vps.is_empty());
    // Behind the panel (y > 3.65 + r, within its x span) nothing may be a view point.
    assert!(
        vps.iter()
            .all(|p| !(p.y > 3.65 && (1.5..=4.5).contains(&p.x))),
        "{vps:?}"
    );
    // In front (y < 3) the whole ring is visible, e.g. straight below the goal.
    assert!(vps.iter().any(|p| (p - p2(3.05, 2.35)).norm() < 1e-9));
}

#[test]
fn everything_is_deterministic() {
    let s = furnished_scene();
    let a = NavGrid::build(&s, NavParams::default());
    let b = NavGrid::build(&s, NavParams::default());
    assert_eq!(a.navigable_cells(), b.navigable_cells());
    assert_eq!(a.blocked_cells(), b.blocked_cells());
    let mut r1 = SimRng::new(9);
    let mut r2 = SimRng::new(9);
    for _ in 0..20 {
        assert_eq!(a.sample_navigable(&mut r1), b.sample_navigable(&mut r2));
    }
    let id = s.instances_of(Category::Chair)[0];
    let v1 = view_points(&s, &a, id, &ViewPointParams::default());
    let v2 = view_points(&s, &b, id, &ViewPointParams::default());
    assert!(!v1.is_empty());
    assert_eq!(v1, v2);
    let f1 = a.distance_field(&v1);
    let f2 = b.distance_field(&v2);
    assert_eq!(f1.cell_distances(), f2.cell_distances());
}

#[test]
fn bad_parameters_are_reported_and_build_degrades_to_nothing_navigable() {
    let s = base(0.0, 0.0, 2.0, 2.0);
    let bad = NavParams {
        cell_size: 0.0,
        ..NavParams::default()
    };
    let err = NavGrid::try_build(&s, bad).expect_err("zero cell size");
    assert!(err.to_string().contains("cell_size"), "{err}");
    let g = NavGrid::build(&s, bad);
    assert_eq!(g.rows() * g.cols(), 0);
    assert!(!g.is_navigable(p2(1.0, 1.0)));
    assert!(g.sample_navigable(&mut SimRng::new(1)).is_none());
    assert_eq!(g.geodesic_distance(p2(1.0, 1.0), p2(1.5, 1.0)), None);
    let inverted = Scene::new(p2(1.0, 1.0), p2(0.0, 0.0), 2.5);
    assert_eq!(
        NavGrid::try_build(&inverted, NavParams::default()).err(),
        Some(NavError::BadBounds)
    );
}

/// A 12 × 12 m house-like scene with about 400 primitives, for timing by hand:
/// `cargo test --release nav::tests::house_timing -- --ignored --nocapture`.
#[test]
#[ignore = "timing report, run by hand"]
fn house_timing() {
    let mut s = base(0.0, 0.0, 12.0, 12.0);
    // A 4 × 4 grid of 3 m rooms; inner walls have a 1 m door in the middle of every room side.
    for k in 0..=4 {
        let x = 3.0 * k as f64;
        if k == 0 || k == 4 {
            add_wall(&mut s, [x, 0.0], [x, 12.0]);
            add_wall(&mut s, [0.0, x], [12.0, x]);
            continue;
        }
        for m in 0..4 {
            let y = 3.0 * m as f64;
            add_wall(&mut s, [x, y], [x, y + 1.0]);
            add_wall(&mut s, [x, y + 2.0], [x, y + 3.0]);
            add_wall(&mut s, [y, x], [y + 1.0, x]);
            add_wall(&mut s, [y + 2.0, x], [y + 3.0, x]);
        }
    }
    let mut rng = SimRng::new(1);
    while s.primitives.len() < 400 {
        let id = s.add_instance(Category::Chair, Some(0), p2(0.0, 0.0), 0.0);
        let c = [
            rng.range(0.5, 11.5),
            rng.range(0.5, 11.5),
            rng.range(0.1, 1.0),
        ];
        add_box(&mut s, id, c, [0.1, 0.1, 0.1], rng.range(0.0, 3.0));
    }
    let t = std::time::Instant::now();
    let g = NavGrid::build(&s, NavParams::default());
    let build = t.elapsed();
    let p = g.sample_navigable(&mut rng).expect("navigable");
    let t = std::time::Instant::now();
    let f = g.distance_field(&[p]);
    let field = t.elapsed();
    let reach = f.cell_distances().iter().filter(|d| d.is_finite()).count();
    let id = s.instances.last().expect("has instances").id;
    let t = std::time::Instant::now();
    let v = view_points(&s, &g, id, &ViewPointParams::default());
    let vp = t.elapsed();
    println!(
        "build {build:?}, field {field:?} ({reach} cells), view points {vp:?} ({})",
        v.len()
    );
}
