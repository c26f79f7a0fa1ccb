//! Clutter: boxes, bins and stacks on floors along the walls and on the tops of tables,
//! counters, desks, nightstands, cabinets and stands — the small things that fill real homes,
//! hide parts of the furniture behind them and are never a goal.

use nalgebra::{Isometry3, Point3, UnitQuaternion, Vector3};

use super::super::Doorway;
use super::super::floorplan::{Rect, WALL_THICKNESS};
use super::super::furniture::{Mats, palette};
use super::layout::StoreyPlan;
use crate::scene::{InstanceId, Material, PartKind, Scene, Shape, Texture};
use gamap_task::rng::SimRng;
use gamap_task::task::Category;

/// Categories whose top is a surface things stand on.
const SURFACES: [Category; 7] = [
    Category::Table,
    Category::Desk,
    Category::Counter,
    Category::Nightstand,
    Category::Cabinet,
    Category::TvStand,
    Category::Shelf,
];

fn material(rng: &mut SimRng, mats: &mut Mats) -> Material {
    match rng.below(4) {
        0 => mats.make(Texture::Plain, palette::wood(rng)),
        1 => mats.make(Texture::Fabric, palette::fabric(rng)),
        2 => mats.make(Texture::Plastic, palette::plastic(rng)),
        _ => mats.make(Texture::Paint, palette::paint(rng)),
    }
}

type Aabb = (Point3<f64>, Point3<f64>);

fn overlaps(a: &Aabb, b: &Aabb) -> bool {
    a.0.x < b.1.x
        && b.0.x < a.1.x
        && a.0.y < b.1.y
        && b.0.y < a.1.y
        && a.0.z < b.1.z
        && b.0.z < a.1.z
}

fn instance_aabbs(scene: &Scene) -> Vec<(InstanceId, Aabb)> {
    scene
        .instances
        .iter()
        .filter_map(|inst| {
            let mut lo = Point3::new(f64::INFINITY, f64::INFINITY, f64::INFINITY);
            let mut hi = -lo;
            for p in scene.primitives_of(inst.id) {
                let (a, b) = p.world_aabb();
                lo = lo.inf(&a);
                hi = hi.sup(&b);
            }
            lo.x.is_finite().then_some((inst.id, (lo, hi)))
        })
        .collect()
}

/// Adds one axis-aligned box as its own instance when it hits nothing already there.
#[allow(clippy::too_many_arguments)]
fn try_box(
    scene: &mut Scene,
    taken: &mut Vec<Aabb>,
    room: Option<usize>,
    centre: Point3<f64>,
    half: Vector3<f64>,
    yaw: f64,
    m: Material,
) -> bool {
    // The yawed box's axis-aligned bounds.
    let (c, s) = (yaw.cos().abs(), yaw.sin().abs());
    let ext = Vector3::new(c * half.x + s * half.y, s * half.x + c * half.y, half.z);
    let aabb = (centre - ext, centre + ext);
    if taken.iter().any(|t| overlaps(t, &aabb)) {
        return false;
    }
    taken.push(aabb);
    let id = scene.add_instance(Category::Box, room, centre.xy(), yaw);
    let pose = Isometry3::from_parts(
        centre.coords.into(),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw),
    );
    scene.add_primitive(
        id,
        PartKind::Body,
        Shape::Box { half_extents: half },
        pose,
        m,
    );
    true
}

/// Clutter on one storey's furniture scene (storey frame, floor at z = 0): `keep_clear` are
/// the doorways, open sides and the stair band furniture keeps clear of; floor clutter keeps
/// `half_passage` from furniture on the floor.
pub(crate) fn add_clutter(
    rng: &mut SimRng,
    scene: &mut Scene,
    plan: &StoreyPlan,
    keep_clear: &[Doorway],
    half_passage: f64,
    mats: &mut Mats,
) {
    let existing = instance_aabbs(scene);
    // Footprints of what stands on the floor (rugs lie flat and are walked on).
    let furniture_feet: Vec<Rect> = existing
        .iter()
        .filter(|(id, (lo, _))| {
            lo.z < 0.05
                && scene
                    .instance(*id)
                    .is_some_and(|i| i.category != Category::Rug)
        })
        .map(|(_, (lo, hi))| Rect::new(lo.x, lo.y, hi.x, hi.y))
        .collect();
    let mut taken: Vec<Aabb> = existing.iter().map(|(_, a)| *a).collect();
    // On surfaces: one to three small things on most tops.
    let surfaces: Vec<(Option<usize>, Aabb)> = existing
        .iter()
        .filter_map(|(id, a)| {
            let inst = scene.instance(*id)?;
            SURFACES.contains(&inst.category).then_some((inst.room, *a))
        })
        .collect();
    for (room, (lo, hi)) in surfaces {
        if !rng.chance(0.65) || hi.x - lo.x < 0.3 || hi.y - lo.y < 0.25 {
            continue;
        }
        for _ in 0..rng.int_inclusive(1, 3) {
            let half = Vector3::new(
                rng.range(0.04, 0.16),
                rng.range(0.04, 0.16),
                rng.range(0.03, 0.15),
            );
            let x = rng.range(
                lo.x + half.x + 0.02,
                (hi.x - half.x - 0.02).max(lo.x + half.x + 0.021),
            );
            let y = rng.range(
                lo.y + half.y + 0.02,
                (hi.y - half.y - 0.02).max(lo.y + half.y + 0.021),
            );
            let yaw = rng.range(-0.4, 0.4);
            let centre = Point3::new(x, y, hi.z + half.z + 1e-3);
            try_box(
                scene,
                &mut taken,
                room,
                centre,
                half,
                yaw,
                material(rng, mats),
            );
        }
    }
    // On floors: boxes and bins along the walls, away from doors, open sides and stairs;
    // sometimes a smaller one stacked on top.
    let clear: Vec<Rect> = keep_clear
        .iter()
        .map(|d| {
            let (min, max) = d.clearance_zone();
            Rect { min, max }
        })
        .collect();
    for (c, cell) in plan.cells.iter().enumerate() {
        let inner = cell.inset(WALL_THICKNESS / 2.0);
        let closet = plan.kinds[plan.room_of_cell[c]] == super::super::RoomKind::Closet;
        // Halls and the narrow arms of L-shaped rooms stay passable; closets get small boxes
        // (their doorway's clearance keeps the way in free).
        if plan.hall == Some(c) || (!closet && inner.w().min(inner.h()) < 1.8) {
            continue;
        }
        let (count, size) = if closet {
            (rng.int_inclusive(1, 3) as usize, (0.08, 0.18))
        } else {
            (
                rng.below(((inner.area() / 6.0).round() as usize).clamp(1, 4) + 1),
                (0.12, 0.3),
            )
        };
        for _ in 0..count {
            let half = Vector3::new(
                rng.range(size.0, size.1),
                rng.range(size.0, size.1),
                rng.range(0.1, 0.3),
            );
            // Back against one of the four walls, anywhere along it.
            let side = rng.below(4);
            let gap = rng.range(0.01, 0.08);
            let (x, y) = match side {
                0 => (
                    inner.min.x + half.x + gap,
                    rng.range(
                        inner.min.y + half.y,
                        (inner.max.y - half.y).max(inner.min.y + half.y + 1e-3),
                    ),
                ),
                1 => (
                    inner.max.x - half.x - gap,
                    rng.range(
                        inner.min.y + half.y,
                        (inner.max.y - half.y).max(inner.min.y + half.y + 1e-3),
                    ),
                ),
                2 => (
                    rng.range(
                        inner.min.x + half.x,
                        (inner.max.x - half.x).max(inner.min.x + half.x + 1e-3),
                    ),
                    inner.min.y + half.y + gap,
                ),
                _ => (
                    rng.range(
                        inner.min.x + half.x,
                        (inner.max.x - half.x).max(inner.min.x + half.x + 1e-3),
                    ),
                    inner.max.y - half.y - gap,
                ),
            };
            let foot = Rect::new(x - half.x, y - half.y, x + half.x, y + half.y);
            if clear.iter().any(|z| z.overlaps(&foot, 0.0)) || !inner.contains_rect(&foot, 1e-9) {
                continue;
            }
            // Furniture placement kept passages of 2 · half_passage; a box keeps that far from
            // any furniture standing on the floor, so it never closes one.
            let grown = foot.inset(-half_passage);
            if furniture_feet.iter().any(|f| f.overlaps(&grown, 0.0)) {
                continue;
            }
            let room = Some(c);
            let centre = Point3::new(x, y, half.z);
            if try_box(
                scene,
                &mut taken,
                room,
                centre,
                half,
                0.0,
                material(rng, mats),
            ) && rng.chance(0.3)
            {
                let top = Vector3::new(
                    half.x * rng.range(0.5, 0.9),
                    half.y * rng.range(0.5, 0.9),
                    rng.range(0.06, 0.2),
                );
                let centre = Point3::new(x, y, 2.0 * half.z + top.z + 1e-3);
                try_box(
                    scene,
                    &mut taken,
                    room,
                    centre,
                    top,
                    rng.range(-0.3, 0.3),
                    material(rng, mats),
                );
            }
        }
    }
}
