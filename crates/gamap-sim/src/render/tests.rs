use std::f64::consts::{FRAC_PI_2, PI};

use nalgebra::{Isometry3, Point2, Point3, Translation3, UnitQuaternion, Vector3};
use proptest::prelude::*;

use super::*;
use crate::scene::{InstanceId, Material, PartKind, Primitive, Shape, Texture};
use gamap_task::geometry::{Pose2, camera_from_agent};
use gamap_task::rng::SimRng;
use gamap_task::task::Category;

fn mat(texture: Texture, seed: u32) -> Material {
    Material::new(texture, [0.7, 0.6, 0.5], seed)
}

fn pose(x: f64, y: f64, z: f64, yaw: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw),
    )
}

fn cuboid(hx: f64, hy: f64, hz: f64) -> Shape {
    Shape::Box {
        half_extents: Vector3::new(hx, hy, hz),
    }
}

/// A closed 6 × 5 m room: floor (top at z = 0), ceiling at 2.6 m, four 10 cm walls.
/// Returns the scene and the wall instance id.
fn room() -> (Scene, InstanceId) {
    let mut s = Scene::new(Point2::new(0.0, 0.0), Point2::new(6.0, 5.0), 2.6);
    let floor = s.add_instance(Category::Floor, Some(0), Point2::new(3.0, 2.5), 0.0);
    s.add_primitive(
        floor,
        PartKind::Floor,
        cuboid(3.2, 2.7, 0.05),
        pose(3.0, 2.5, -0.05, 0.0),
        mat(Texture::Planks, 1),
    );
    let ceil = s.add_instance(Category::Ceiling, Some(0), Point2::new(3.0, 2.5), 0.0);
    s.add_primitive(
        ceil,
        PartKind::Ceiling,
        cuboid(3.2, 2.7, 0.05),
        pose(3.0, 2.5, 2.65, 0.0),
        mat(Texture::Paint, 2),
    );
    let wall = s.add_instance(Category::Wall, Some(0), Point2::new(3.0, 2.5), 0.0);
    for (x, y, hx, hy) in [
        (-0.05, 2.5, 0.05, 2.6),
        (6.05, 2.5, 0.05, 2.6),
        (3.0, -0.05, 3.1, 0.05),
        (3.0, 5.05, 3.1, 0.05),
    ] {
        s.add_primitive(
            wall,
            PartKind::Wall,
            cuboid(hx, hy, 1.35),
            pose(x, y, 1.3, 0.0),
            mat(Texture::Paint, 3),
        );
    }
    (s, wall)
}

/// The room with furniture: rotated boxes, a cylinder, a cone and ellipsoids.
fn furnished() -> Scene {
    let (mut s, _) = room();
    let table = s.add_instance(Category::Table, Some(0), Point2::new(2.0, 2.0), 0.4);
    s.add_primitive(
        table,
        PartKind::Tabletop,
        cuboid(0.6, 0.4, 0.02),
        pose(2.0, 2.0, 0.74, 0.4),
        mat(Texture::Wood, 10),
    );
    for (dx, dy) in [(-0.5, -0.3), (0.5, -0.3), (-0.5, 0.3), (0.5, 0.3)] {
        let (sn, cs) = 0.4f64.sin_cos();
        s.add_primitive(
            table,
            PartKind::Leg,
            cuboid(0.03, 0.03, 0.36),
            pose(2.0 + cs * dx - sn * dy, 2.0 + sn * dx + cs * dy, 0.36, 0.4),
            mat(Texture::Wood, 11),
        );
    }
    let plant = s.add_instance(Category::Plant, Some(0), Point2::new(4.5, 1.0), 0.0);
    s.add_primitive(
        plant,
        PartKind::Pot,
        Shape::Cylinder {
            radius_bottom: 0.15,
            radius_top: 0.2,
            half_height: 0.2,
        },
        pose(4.5, 1.0, 0.2, 0.0),
        mat(Texture::Ceramic, 12),
    );
    s.add_primitive(
        plant,
        PartKind::Leaves,
        Shape::Ellipsoid {
            radii: Vector3::new(0.35, 0.25, 0.3),
        },
        pose(4.5, 1.0, 0.75, 0.7),
        mat(Texture::Leaf, 13),
    );
    let sofa = s.add_instance(Category::Sofa, Some(0), Point2::new(3.5, 4.2), 0.0);
    s.add_primitive(
        sofa,
        PartKind::SofaBase,
        cuboid(1.0, 0.4, 0.2),
        pose(3.5, 4.3, 0.2, -0.2),
        mat(Texture::Fabric, 14),
    );
    s.add_primitive(
        sofa,
        PartKind::BackCushion,
        Shape::Ellipsoid {
            radii: Vector3::new(0.9, 0.15, 0.3),
        },
        pose(3.5, 4.6, 0.6, -0.2),
        mat(Texture::Leather, 15),
    );
    let lamp = s.add_instance(Category::Lamp, Some(0), Point2::new(1.0, 4.0), 0.0);
    s.add_primitive(
        lamp,
        PartKind::Shade,
        Shape::Cylinder {
            radius_bottom: 0.25,
            radius_top: 0.0,
            half_height: 0.2,
        },
        pose(1.0, 4.0, 1.5, 0.0),
        mat(Texture::Plain, 16),
    );
    s
}

/// How far a world point is from a primitive's *tessellated* surface, as a pass/fail check
/// with `tol` metres of slack: exact for boxes; for curved shapes the inscribed tessellation
/// lies between the analytic surface and the surface shrunk by the chord error.
fn on_surface(p: &Primitive, w: &Point3<f64>, tol: f64) -> bool {
    let q = p.pose.inverse() * w;
    match p.shape {
        Shape::Box { half_extents: h } => {
            let d = q.coords.abs() - h;
            let outside = d.map(|v| v.max(0.0)).norm();
            let inside = d.max().min(0.0);
            (outside + inside).abs() <= tol
        }
        Shape::Cylinder {
            radius_bottom,
            radius_top,
            half_height,
        } => {
            if q.z.abs() > half_height + tol {
                return false;
            }
            let s = ((q.z + half_height) / (2.0 * half_height)).clamp(0.0, 1.0);
            let r = radius_bottom + (radius_top - radius_bottom) * s;
            let rho = q.x.hypot(q.y);
            let cap = (q.z.abs() - half_height).abs() <= tol && rho <= r + tol;
            let chord = (PI / 16.0).cos();
            let side = rho <= r + tol && rho >= r * chord - 2.0 * tol;
            cap || side
        }
        Shape::Ellipsoid { radii } => {
            let k = q.coords.component_div(&radii).norm();
            let rmin = radii.min();
            k <= 1.0 + tol / rmin && k >= 0.94 - tol / rmin
        }
    }
}

fn render(scene: &Scene, k: &Intrinsics, cam: &Isometry3<f64>, range: DepthRange) -> Frame {
    let r = PrimitiveRenderer::new(scene);
    let mut f = Frame::new(k.width, k.height);
    r.render(k, cam, range, &mut f);
    f
}

#[test]
fn backprojected_depth_lands_on_the_labelled_instance() {
    let scene = furnished();
    let k = Intrinsics::from_hfov(160, 120, 79f64.to_radians());
    let r = PrimitiveRenderer::new(&scene);
    let mut f = Frame::new(1, 1);
    let poses = [
        Pose2::new(0.8, 0.7, 0.6),
        Pose2::new(5.2, 2.5, PI),
        Pose2::new(3.0, 1.5, FRAC_PI_2 + 0.3),
        Pose2::new(1.5, 3.5, -0.9),
    ];
    for (pi, p) in poses.iter().enumerate() {
        let cam = camera_from_agent(p, 0.88, -0.3 + 0.2 * pi as f64);
        r.render(
            &k,
            &cam,
            DepthRange {
                min: 0.0,
                max: 100.0,
                ..DepthRange::default()
            },
            &mut f,
        );
        let mut valid = 0;
        for v in 0..k.height {
            for u in 0..k.width {
                let i = (v * k.width + u) as usize;
                let d = f.depth[i];
                assert!(d.is_finite());
                if d == 0.0 {
                    continue;
                }
                valid += 1;
                let w = cam * k.backproject(f64::from(u), f64::from(v), f64::from(d));
                let id = InstanceId(f.instance[i]);
                let ok = scene
                    .primitives_of(id)
                    .filter(|q| q.part.id() == f.part[i])
                    .any(|q| on_surface(q, &w, 0.005));
                assert!(
                    ok,
                    "pose {pi} pixel ({u},{v}) depth {d} -> {w} not on {id:?}"
                );
            }
        }
        assert_eq!(
            valid,
            (k.width * k.height) as usize,
            "closed room: all pixels hit"
        );
    }
}

#[test]
fn flat_wall_has_constant_z_depth() {
    for (d, yaw) in [(0.7, 0.0), (2.3, 0.0), (4.9, 0.0), (3.1, 0.6), (1.2, -2.5)] {
        let mut s = Scene::new(Point2::new(-10.0, -10.0), Point2::new(10.0, 10.0), 3.0);
        let wall = s.add_instance(Category::Wall, None, Point2::new(0.0, 0.0), 0.0);
        // Wall face at distance d along the camera's heading, spanning far past the view.
        let (sn, cs) = f64::sin_cos(yaw);
        s.add_primitive(
            wall,
            PartKind::Wall,
            cuboid(0.1, 20.0, 20.0),
            pose(cs * (d + 0.1), sn * (d + 0.1), 1.0, yaw),
            mat(Texture::Tiles, 1),
        );
        let k = Intrinsics::habitat_default();
        let cam = camera_from_agent(&Pose2::new(0.0, 0.0, yaw), 0.88, 0.0);
        let f = render(&s, &k, &cam, DepthRange::default());
        for (i, z) in f.depth.iter().enumerate() {
            assert!(
                (f64::from(*z) - d).abs() < 1e-4,
                "d {d} yaw {yaw}: pixel {i} depth {z}"
            );
            assert_eq!(f.instance[i], wall.0);
            assert_eq!(f.part[i], PartKind::Wall.id());
        }
    }
}

fn wall_at(d: f64) -> (Scene, InstanceId) {
    let mut s = Scene::new(Point2::new(-10.0, -10.0), Point2::new(10.0, 10.0), 3.0);
    let wall = s.add_instance(Category::Wall, None, Point2::new(0.0, 0.0), 0.0);
    s.add_primitive(
        wall,
        PartKind::Wall,
        cuboid(0.1, 30.0, 30.0),
        pose(d + 0.1, 0.0, 1.0, 0.0),
        mat(Texture::Paint, 1),
    );
    (s, wall)
}

#[test]
fn depth_range_blanks_depth_but_keeps_labels() {
    let k = Intrinsics::from_hfov(64, 48, 79f64.to_radians());
    let cam = camera_from_agent(&Pose2::new(0.0, 0.0, 0.0), 0.88, 0.0);
    for d in [6.0, 0.3] {
        let (s, wall) = wall_at(d);
        let f = render(&s, &k, &cam, DepthRange::default());
        assert!(f.depth.iter().all(|z| *z == 0.0), "d {d}");
        assert!(f.instance.iter().all(|i| *i == wall.0));
        assert!(f.part.iter().all(|p| *p == PartKind::Wall.id()));
        assert!(f.rgb.iter().any(|c| *c > 0), "still shaded");
        // A wider range accepts it.
        let f = render(
            &s,
            &k,
            &cam,
            DepthRange {
                min: 0.1,
                max: 10.0,
                ..DepthRange::default()
            },
        );
        assert!(f.depth.iter().all(|z| (f64::from(*z) - d).abs() < 1e-4));
    }
}

#[test]
fn habitats_depth_clips_to_the_range_and_reads_no_return_as_the_near_bound() {
    use gamap_task::task::embodiment::DepthConvention;
    let k = Intrinsics::from_hfov(64, 48, 79f64.to_radians());
    let cam = camera_from_agent(&Pose2::new(0.0, 0.0, 0.0), 0.88, 0.0);
    let habitat = DepthRange {
        convention: DepthConvention::Habitat,
        ..DepthRange::default()
    };
    // habitat-lab clips: a wall at 6 m reads 5, one at 0.3 m reads 0.5, 2 m reads 2.
    for (d, want) in [(6.0, 5.0), (0.3, 0.5), (2.0, 2.0)] {
        let (s, wall) = wall_at(d);
        let f = render(&s, &k, &cam, habitat);
        assert!(
            f.depth.iter().all(|z| (z - want).abs() < 1e-4),
            "wall at {d}"
        );
        assert!(f.instance.iter().all(|i| *i == wall.0));
        assert_eq!(f.rgb, render(&s, &k, &cam, DepthRange::default()).rgb);
    }
    // No return (facing away from the only wall): raw 0, clipped to 0.5.
    let (s, _) = wall_at(2.0);
    let away = camera_from_agent(&Pose2::new(0.0, 0.0, PI), 0.88, 0.0);
    assert!(
        render(&s, &k, &away, DepthRange::default())
            .depth
            .iter()
            .all(|z| *z == 0.0)
    );
    assert!(
        render(&s, &k, &away, habitat)
            .depth
            .iter()
            .all(|z| *z == 0.5)
    );
}

#[test]
fn nearer_box_hides_farther_one_with_projected_silhouettes() {
    let (mut s, wall) = wall_at(4.0);
    let far = s.add_instance(Category::Cabinet, None, Point2::new(3.0, 0.3), 0.0);
    // Far box: x in [3, 3.4], y in [-0.1, 0.8], z in [0.5, 1.5].
    s.add_primitive(
        far,
        PartKind::Body,
        cuboid(0.2, 0.45, 0.5),
        pose(3.2, 0.35, 1.0, 0.0),
        mat(Texture::Wood, 2),
    );
    let near = s.add_instance(Category::Chair, None, Point2::new(1.6, 0.0), 0.0);
    // Near box: x in [1.5, 1.7], y in [-0.3, 0.2], z in [0.7, 1.2].
    s.add_primitive(
        near,
        PartKind::Seat,
        cuboid(0.1, 0.25, 0.25),
        pose(1.6, -0.05, 0.95, 0.0),
        mat(Texture::Fabric, 3),
    );
    let k = Intrinsics::habitat_default();
    let cam = camera_from_agent(&Pose2::new(0.0, 0.0, 0.0), 0.88, 0.0);
    let f = render(&s, &k, &cam, DepthRange::default());
    // The camera's line of sight pierces both front faces, so each silhouette is exactly the
    // projection of its front face: an axis-aligned rectangle in the image.
    let rect = |x: f64, y0: f64, y1: f64, z0: f64, z1: f64| {
        let inv = cam.inverse();
        let (mut u0, mut u1, mut v0, mut v1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
        for (y, z) in [(y0, z0), (y0, z1), (y1, z0), (y1, z1)] {
            let (u, v) = k.project(&(inv * Point3::new(x, y, z))).expect("in front");
            u0 = u0.min(u);
            u1 = u1.max(u);
            v0 = v0.min(v);
            v1 = v1.max(v);
        }
        (u0, u1, v0, v1)
    };
    let near_r = rect(1.5, -0.3, 0.2, 0.7, 1.2);
    let far_r = rect(3.0, -0.1, 0.8, 0.5, 1.5);
    let inside = |r: (f64, f64, f64, f64), u: f64, v: f64| {
        let m = 1e-3;
        if u > r.0 + m && u < r.1 - m && v > r.2 + m && v < r.3 - m {
            Some(true)
        } else if u < r.0 - m || u > r.1 + m || v < r.2 - m || v > r.3 + m {
            Some(false)
        } else {
            None // on the boundary within rounding: either answer is right
        }
    };
    let (mut n_near, mut n_far) = (0, 0);
    for v in 0..k.height {
        for u in 0..k.width {
            let i = (v * k.width + u) as usize;
            let (uf, vf) = (f64::from(u), f64::from(v));
            let (Some(in_near), Some(in_far)) = (inside(near_r, uf, vf), inside(far_r, uf, vf))
            else {
                continue;
            };
            let want = if in_near {
                n_near += 1;
                near
            } else if in_far {
                n_far += 1;
                far
            } else {
                wall
            };
            assert_eq!(f.instance[i], want.0, "pixel ({u},{v})");
        }
    }
    assert!(n_near > 1000 && n_far > 1000, "{n_near} {n_far}");
}

#[test]
fn same_inputs_give_identical_frames() {
    let scene = furnished();
    let k = Intrinsics::from_hfov(200, 150, 79f64.to_radians());
    let cam = camera_from_agent(&Pose2::new(1.0, 1.0, 0.7), 0.88, -0.2);
    let r = PrimitiveRenderer::new(&scene);
    let mut a = Frame::new(200, 150);
    r.render(&k, &cam, DepthRange::default(), &mut a);
    // Re-render into a used frame after another view, and with a fresh renderer.
    let mut b = a.clone();
    r.render(
        &k,
        &camera_from_agent(&Pose2::new(4.0, 3.0, 2.0), 0.88, 0.0),
        DepthRange::default(),
        &mut b,
    );
    assert_ne!(a, b);
    r.render(&k, &cam, DepthRange::default(), &mut b);
    assert!(a == b);
    let c = render(&scene, &k, &cam, DepthRange::default());
    assert!(a == c);
    assert_eq!(a.rgb, c.rgb);
}

#[test]
fn part_and_instance_ids_match_primitives() {
    let scene = furnished();
    let k = Intrinsics::from_hfov(320, 240, 90f64.to_radians());
    let cam = camera_from_agent(&Pose2::new(0.4, 0.4, 0.55), 1.2, -0.25);
    let f = render(&scene, &k, &cam, DepthRange::default());
    let mut seen = std::collections::BTreeSet::new();
    for (inst, part) in f.instance.iter().zip(&f.part) {
        assert!(
            scene
                .primitives
                .iter()
                .any(|p| p.instance.0 == *inst && p.part.id() == *part),
            "label pair ({inst}, {part}) matches no primitive"
        );
        seen.insert((*inst, *part));
    }
    // Every primitive's centre seen head on must carry its own labels at its projection,
    // unless something nearer covers it: check the tabletop's top-face centre explicitly.
    let top = &scene.primitives[6];
    assert_eq!(top.part, PartKind::Tabletop);
    let c = cam.inverse() * Point3::new(2.0, 2.0, 0.76);
    let (u, v) = k.project(&c).expect("table in view");
    let i = (v.round() as u32 * k.width + u.round() as u32) as usize;
    assert_eq!(
        (f.instance[i], f.part[i]),
        (top.instance.0, PartKind::Tabletop.id())
    );
    for part in [
        PartKind::Floor,
        PartKind::Wall,
        PartKind::Tabletop,
        PartKind::Leg,
        PartKind::Pot,
        PartKind::Leaves,
    ] {
        assert!(
            seen.iter().any(|(_, p)| *p == part.id()),
            "{part} not visible"
        );
    }
}

#[test]
fn camera_touching_walls_renders_without_nan() {
    let (scene, wall) = room();
    let k = Intrinsics::habitat_default();
    let r = PrimitiveRenderer::new(&scene);
    let mut f = Frame::new(640, 480);
    // 1 cm from the +X wall facing it; into a corner; looking steeply down at the floor.
    for (p, h, pitch, facing_wall) in [
        (Pose2::new(5.99, 2.5, 0.0), 0.88, 0.0, true),
        (Pose2::new(5.99, 4.99, PI / 4.0), 1.3, 0.2, true),
        (Pose2::new(0.01, 0.01, -3.0 * PI / 4.0), 0.5, -0.3, false),
        (Pose2::new(3.0, 2.5, 1.0), 0.01, -1.2, false),
    ] {
        r.render(
            &k,
            &camera_from_agent(&p, h, pitch),
            DepthRange::default(),
            &mut f,
        );
        assert!(f.depth.iter().all(|d| d.is_finite() && *d >= 0.0));
        assert!(
            f.instance.iter().all(|i| *i != 0),
            "closed room: no holes at {p:?}"
        );
        if facing_wall {
            assert!(f.depth.iter().all(|d| *d == 0.0));
            assert!(f.instance.iter().all(|i| *i == wall.0));
        }
    }
}

#[test]
fn any_resolution_and_fov_works() {
    let (s, wall) = wall_at(2.0);
    let cam = camera_from_agent(&Pose2::new(0.0, 0.0, 0.0), 0.88, 0.0);
    let r = PrimitiveRenderer::new(&s);
    let mut f = Frame::new(640, 480);
    for (w, h, fov) in [
        (200u32, 100u32, 100.0f64),
        (33, 7, 30.0),
        (1, 1, 60.0),
        (0, 0, 79.0),
    ] {
        let k = Intrinsics::from_hfov(w, h, fov.to_radians());
        r.render(&k, &cam, DepthRange::default(), &mut f);
        assert_eq!((f.width, f.height), (w, h));
        let n = (w * h) as usize;
        assert_eq!(
            (f.rgb.len(), f.depth.len(), f.instance.len()),
            (3 * n, n, n)
        );
        assert!(f.depth.iter().all(|d| (d - 2.0).abs() < 1e-4));
        assert!(f.instance.iter().all(|i| *i == wall.0));
        assert_eq!(f.rgb_image().dimensions(), (w, h));
        assert_eq!(
            f.depth_mm_image()
                .as_raw()
                .iter()
                .filter(|d| **d == 2000)
                .count(),
            n
        );
    }
    // Non-square pixels and an off-centre principal point.
    let k = Intrinsics {
        width: 120,
        height: 90,
        fx: 80.0,
        fy: 120.0,
        cx: 30.0,
        cy: 70.0,
    };
    r.render(&k, &cam, DepthRange::default(), &mut f);
    assert!(f.depth.iter().all(|d| (d - 2.0).abs() < 1e-4));
    // Invalid intrinsics give a blank frame instead of a panic.
    let bad = Intrinsics { fx: 0.0, ..k };
    r.render(&bad, &cam, DepthRange::default(), &mut f);
    assert!(f.instance.iter().all(|i| *i == 0));
}

#[test]
fn ellipsoid_has_no_cracks() {
    let mut s = Scene::new(Point2::new(-10.0, -10.0), Point2::new(10.0, 10.0), 3.0);
    let ball = s.add_instance(Category::Plant, None, Point2::new(2.0, 0.0), 0.0);
    let radius = 0.5;
    let centre = Point3::new(2.0, 0.1, 1.0);
    s.add_primitive(
        ball,
        PartKind::Leaves,
        Shape::Ellipsoid {
            radii: Vector3::new(radius, radius, radius),
        },
        Isometry3::from_parts(
            Translation3::from(centre.coords),
            UnitQuaternion::from_euler_angles(0.3, 0.7, 0.2),
        ),
        mat(Texture::Leaf, 4),
    );
    let k = Intrinsics::habitat_default();
    let cam = camera_from_agent(&Pose2::new(0.0, 0.0, 0.05), 0.88, 0.0);
    let f = render(&s, &k, &cam, DepthRange::default());
    let c = cam.inverse() * centre;
    let mut inner = 0;
    for v in 0..k.height {
        for u in 0..k.width {
            let ray = k
                .backproject(f64::from(u), f64::from(v), 1.0)
                .coords
                .normalize();
            let dist = (c.coords - ray * c.coords.dot(&ray)).norm();
            let i = (v * k.width + u) as usize;
            // Rays through the inscribed ball certainly hit; rays missing the sphere cannot.
            if dist < 0.9 * radius {
                inner += 1;
                assert_eq!(f.instance[i], ball.0, "hole at ({u},{v})");
            } else if dist > radius * 1.0001 {
                assert_eq!(f.instance[i], 0, "spill at ({u},{v})");
            }
        }
    }
    assert!(inner > 10_000);
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, .. ProptestConfig::default() })]
    /// A closed room seen from anywhere inside has a surface at every pixel: no cracks
    /// between triangles, no holes from clipping.
    #[test]
    fn closed_room_has_no_holes(x in 0.2f64..5.8, y in 0.2f64..4.8, yaw in -PI..PI,
                                h in 0.05f64..2.5, pitch in -1.2f64..1.2) {
        let scene = furnished();
        let k = Intrinsics::from_hfov(96, 72, 79f64.to_radians());
        let f = render(&scene, &k, &camera_from_agent(&Pose2::new(x, y, yaw), h, pitch), DepthRange::default());
        prop_assert!(f.instance.iter().all(|i| *i != 0));
        prop_assert!(f.depth.iter().all(|d| d.is_finite()));
    }
}

/// Paint's broad mottling is interpolated between pixels a few apart; the result must stay
/// within a couple of grey levels of evaluating it at every pixel, with identical labels.
#[test]
fn interpolated_paint_matches_per_pixel_paint() {
    let (scene, _) = room();
    let r = PrimitiveRenderer::new(&scene);
    let k = Intrinsics::habitat_default();
    let mut worst = 0u8;
    let mut total = 0u64;
    let mut compared = 0u64;
    for (x, y, yaw, pitch) in [
        (0.4, 0.4, 0.6, 0.3),
        (3.0, 2.5, 2.0, -0.2),
        (5.5, 4.5, -2.4, 0.6),
    ] {
        let cam = camera_from_agent(&Pose2::new(x, y, yaw), 0.88, pitch);
        let fast = render(&scene, &k, &cam, DepthRange::default());
        let mut slow = Frame::new(k.width, k.height);
        let view = super::camera_view(&k, &cam).expect("valid camera");
        raster::rasterize(
            &r.mesh,
            &view,
            &mut slow.verts,
            &mut slow.depth,
            &mut slow.tri,
        );
        r.shade_pass(&view, &cam, DepthRange::default(), false, &mut slow);
        assert_eq!(fast.instance, slow.instance);
        assert!(
            fast.depth
                .iter()
                .zip(&slow.depth)
                .all(|(a, b)| a.to_bits() == b.to_bits())
        );
        for (a, b) in fast.rgb.iter().zip(&slow.rgb) {
            let d = a.abs_diff(*b);
            worst = worst.max(d);
            total += u64::from(d);
            compared += 1;
        }
    }
    let mean = total as f64 / compared as f64;
    assert!(worst <= 4, "largest difference {worst}");
    assert!(mean < 0.1, "mean difference {mean}");
}

/// ~300 random primitives (half boxes, 30 % cylinders, 20 % ellipsoids, some rotated) in the
/// 6 × 5 m room, every texture represented.
fn perf_scene() -> Scene {
    let (mut s, _) = room();
    let mut rng = SimRng::new(42);
    let textures = [
        Texture::Plain,
        Texture::Paint,
        Texture::Wood,
        Texture::Fabric,
        Texture::Leather,
        Texture::Tiles,
        Texture::Planks,
        Texture::Carpet,
        Texture::Ceramic,
        Texture::Metal,
        Texture::Plastic,
        Texture::Screen,
        Texture::Leaf,
        Texture::Soil,
    ];
    for n in 0..300 {
        let id = s.add_instance(Category::Cabinet, Some(0), Point2::new(0.0, 0.0), 0.0);
        let kind = rng.unit();
        let shape = if kind < 0.5 {
            cuboid(
                rng.range(0.02, 0.5),
                rng.range(0.02, 0.4),
                rng.range(0.02, 0.4),
            )
        } else if kind < 0.8 {
            Shape::Cylinder {
                radius_bottom: rng.range(0.02, 0.25),
                radius_top: rng.range(0.0, 0.25),
                half_height: rng.range(0.05, 0.5),
            }
        } else {
            Shape::Ellipsoid {
                radii: Vector3::new(
                    rng.range(0.05, 0.3),
                    rng.range(0.05, 0.3),
                    rng.range(0.05, 0.3),
                ),
            }
        };
        let color = [rng.unit() as f32, rng.unit() as f32, rng.unit() as f32];
        let texture = textures[n % textures.len()];
        let mut m = Material::new(texture, color, n as u32);
        m.scale = rng.range(0.05, 0.3) as f32;
        let p = Isometry3::from_parts(
            Translation3::new(
                rng.range(0.3, 5.7),
                rng.range(0.3, 4.7),
                rng.range(0.0, 2.2),
            ),
            UnitQuaternion::from_euler_angles(
                rng.range(-0.3, 0.3),
                rng.range(-0.3, 0.3),
                rng.range(-PI, PI),
            ),
        );
        s.add_primitive(id, PartKind::Body, shape, p, m);
    }
    s
}

/// Throughput on the perf scene: `cargo test --release perf_frames_per_second -- --ignored
/// --nocapture`. Prints frames/s; no assertion on time.
#[test]
#[ignore]
fn perf_frames_per_second() {
    let scene = perf_scene();
    let r = PrimitiveRenderer::new(&scene);
    let k = Intrinsics::habitat_default();
    let mut f = Frame::new(640, 480);
    let frames: usize = std::env::var("GAMAP_PERF_FRAMES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(240);
    let mut views = Vec::new();
    for i in 0..frames {
        let a = i as f64 / frames as f64 * 2.0 * PI;
        let p = Pose2::new(3.0 + 1.5 * a.cos(), 2.5 + 1.2 * a.sin(), a * 3.0);
        views.push(camera_from_agent(&p, 0.88, 0.0));
    }
    // Warm up.
    r.render(&k, &views[0], DepthRange::default(), &mut f);
    // Best single frame as well as the mean: the build machine is shared, and the minimum is
    // the least disturbed by other processes.
    let mut best = f64::MAX;
    let t = std::time::Instant::now();
    for v in &views {
        let t1 = std::time::Instant::now();
        r.render(&k, v, DepthRange::default(), &mut f);
        best = best.min(t1.elapsed().as_secs_f64());
    }
    let dt = t.elapsed().as_secs_f64();
    println!(
        "best frame {:.2} ms ({:.1} frames/s)",
        best * 1000.0,
        1.0 / best
    );
    let (mut best_raster, mut best_shade) = (f64::MAX, f64::MAX);
    for v in &views {
        let t1 = std::time::Instant::now();
        let view = super::camera_view(&k, v).expect("valid camera");
        f.clear();
        raster::rasterize(&r.mesh, &view, &mut f.verts, &mut f.depth, &mut f.tri);
        let t2 = std::time::Instant::now();
        r.shade_pass(&view, v, DepthRange::default(), true, &mut f);
        best_raster = best_raster.min((t2 - t1).as_secs_f64());
        best_shade = best_shade.min(t2.elapsed().as_secs_f64());
    }
    println!(
        "best clear+raster {:.2} ms, best shading {:.2} ms",
        best_raster * 1e3,
        best_shade * 1e3
    );
    println!(
        "perf scene: {} primitives, {} triangles, 640x480: {:.1} frames/s ({:.2} ms/frame)",
        scene.primitives.len(),
        r.triangle_count(),
        frames as f64 / dt,
        dt * 1000.0 / frames as f64
    );
}

/// Writes sample images to `$GAMAP_RENDER_OUT` (default /tmp) for eyeballing.
#[test]
#[ignore]
fn dump_sample_images() {
    let dir = std::env::var("GAMAP_RENDER_OUT").unwrap_or_else(|_| "/tmp".into());
    let k = Intrinsics::habitat_default();
    for (name, scene, pose) in [
        ("furnished", furnished(), Pose2::new(0.5, 0.5, 0.6)),
        ("perf", perf_scene(), Pose2::new(0.5, 2.5, 0.0)),
    ] {
        let f = render(
            &scene,
            &k,
            &camera_from_agent(&pose, 0.88, -0.1),
            DepthRange::default(),
        );
        f.rgb_image()
            .save(format!("{dir}/render_{name}_rgb.png"))
            .expect("write");
        f.depth_colormap_image()
            .save(format!("{dir}/render_{name}_depth.png"))
            .expect("write");
        Frame::label_colormap_image(&f.instance, f.width, f.height)
            .save(format!("{dir}/render_{name}_instance.png"))
            .expect("write");
    }
}
