//! The structure of a multi-storey house: floors and ceilings (cut around the stairwells),
//! walls with door openings and lintels, open sides where rooms join without a wall, the
//! flights as solid steps, and railings round the stairwell on the upper floor.

use std::f64::consts::FRAC_PI_2;

use nalgebra::{Point2, Point3};

use super::super::floorplan::{self, Rect, WALL_THICKNESS, boxed};
use super::super::furniture::{Mats, palette};
use super::super::{Doorway, RoomKind};
use super::layout::{Flight, LANDING, Layout, StoreyPlan};
use super::{Stair, rect_minus};
use crate::scene::{PartKind, Scene, Texture};
use gamap_task::rng::SimRng;
use gamap_task::task::Category;

/// Height of the railing round a stairwell, metres.
const RAILING_HEIGHT: f64 = 0.95;
/// Thickness of the railing, metres.
const RAILING_THICKNESS: f64 = 0.05;

/// The stairwell hole a flight cuts in the floor above it (and the ceiling below): from the
/// exterior wall's inner face, so the slab still closes the wall's thickness between storeys
/// (the walls stop at the ceiling).
fn hole(layout: &Layout, f: &Flight) -> Rect {
    let (lo, hi) = f.span();
    let y0 = layout.outer.min.y + WALL_THICKNESS / 2.0;
    Rect::new(lo, y0, hi, layout.outer.min.y + layout.stair_band)
}

/// What furniture must keep clear of on a storey, as doorways `furnish` understands: the real
/// doors, every open side between cells (its whole length), and the stair band with its
/// landings in the hall.
pub(crate) fn furnishing_doorways(layout: &Layout, plan: &StoreyPlan) -> Vec<Doorway> {
    let mut out = plan.doors.clone();
    for s in floorplan::shared_walls(&plan.cells) {
        if plan.is_open(s.a, s.b) {
            // The middle of an open side stays clear for walking through; furniture may
            // stand along the rest, as in real open plans.
            let mid = 0.5 * (s.lo + s.hi);
            out.push(Doorway {
                rooms: [s.a.min(s.b), s.a.max(s.b)],
                center: if s.vertical {
                    Point2::new(s.coord, mid)
                } else {
                    Point2::new(mid, s.coord)
                },
                width: (s.hi - s.lo).min(1.6),
                normal_along_x: s.vertical,
            });
        }
    }
    if let (Some(hall), Some(first), Some(last)) =
        (plan.hall, layout.flights.first(), layout.flights.last())
    {
        let lo = first.span().0.min(last.span().0) - LANDING;
        let hi = first.span().1.max(last.span().1) + LANDING;
        out.push(Doorway {
            rooms: [hall, hall],
            center: Point2::new(
                0.5 * (lo + hi),
                layout.outer.min.y + layout.stair_band / 2.0,
            ),
            width: hi - lo,
            normal_along_x: false,
        });
    }
    out
}

/// Adds every storey's floors, ceilings, walls, door lintels, flights and railings; returns
/// the flights as [`Stair`]s.
pub(crate) fn build_structure(
    rng: &mut SimRng,
    scene: &mut Scene,
    layout: &Layout,
    room_base: &[usize],
    kinds: &[Vec<RoomKind>],
    door_height: f64,
    mats: &mut Mats,
) -> Vec<Stair> {
    let c = layout.ceiling_height;
    let half_t = WALL_THICKNESS / 2.0;
    let exterior_paint = palette::paint(rng);
    let ceiling_color = palette::shade(palette::paint(rng), 1.08);
    let trim = palette::shade(palette::paint(rng), 0.95);
    let n = layout.storeys.len();
    for (s, plan) in layout.storeys.iter().enumerate() {
        let floor_z = layout.storey_height * s as f64;
        let room_of = |cell: usize| room_base[s] + plan.room_of_cell[cell];
        // Floors, without the holes of flights arriving here; ceilings, without the holes of
        // flights leaving from here.
        let arriving: Vec<Rect> = layout
            .flights
            .iter()
            .filter(|f| f.from + 1 == s)
            .map(|f| hole(layout, f))
            .collect();
        let leaving: Vec<Rect> = layout
            .flights
            .iter()
            .filter(|f| f.from == s)
            .map(|f| hole(layout, f))
            .collect();
        for (cell_i, cell) in plan.cells.iter().enumerate() {
            let kind = kinds[s][plan.room_of_cell[cell_i]];
            let m = floorplan::floor_material(rng, mats, kind);
            let pos = cell.center();
            let id = scene.add_instance(Category::Floor, Some(room_of(cell_i)), pos, 0.0);
            for piece in cut(cell, &arriving) {
                let cp = piece.center();
                let (sh, p) = boxed(
                    cp.x,
                    cp.y,
                    floor_z - 0.05,
                    piece.w() / 2.0,
                    piece.h() / 2.0,
                    0.05,
                );
                scene.add_primitive(id, PartKind::Floor, sh, p, m);
            }
        }
        for (cell_i, cell) in plan.cells.iter().enumerate() {
            let id =
                scene.add_instance(Category::Ceiling, Some(room_of(cell_i)), cell.center(), 0.0);
            let m = mats.make(Texture::Paint, ceiling_color);
            for piece in cut(cell, &leaving) {
                let cp = piece.center();
                let (sh, p) = boxed(
                    cp.x,
                    cp.y,
                    floor_z + c + 0.05,
                    piece.w() / 2.0,
                    piece.h() / 2.0,
                    0.05,
                );
                scene.add_primitive(id, PartKind::Ceiling, sh, p, m);
            }
        }
        let interior_paints: Vec<[f32; 3]> = (0..rng.int_inclusive(2, 3))
            .map(|_| palette::paint(rng))
            .collect();
        // Interior walls: between cells of different rooms that are not open to each other.
        for sw in floorplan::shared_walls(&plan.cells) {
            if plan.room_of_cell[sw.a] == plan.room_of_cell[sw.b] || plan.is_open(sw.a, sw.b) {
                continue;
            }
            let openings: Vec<(f64, f64)> = plan
                .doors
                .iter()
                .filter(|d| d.normal_along_x == sw.vertical)
                .filter_map(|d| {
                    let (coord, along) = if sw.vertical {
                        (d.center.x, d.center.y)
                    } else {
                        (d.center.y, d.center.x)
                    };
                    ((coord - sw.coord).abs() < 1e-6 && along > sw.lo && along < sw.hi)
                        .then_some((along - d.width / 2.0, along + d.width / 2.0))
                })
                .collect();
            let color = *rng.pick(&interior_paints).unwrap_or(&exterior_paint);
            wall(
                scene,
                mats,
                sw.vertical,
                sw.coord,
                sw.lo,
                sw.hi,
                &openings,
                floor_z,
                c,
                color,
            );
        }
        // Exterior walls: every cell side not shared with another cell of this storey.
        for (vertical, coord, lo, hi) in exterior_runs(plan) {
            wall(
                scene,
                mats,
                vertical,
                coord,
                lo - half_t,
                hi + half_t,
                &[],
                floor_z,
                c,
                exterior_paint,
            );
        }
        for d in &plan.doors {
            let yaw = if d.normal_along_x { 0.0 } else { FRAC_PI_2 };
            let id = scene.add_instance(Category::DoorFrame, None, d.center, yaw);
            let hz = (c - door_height) / 2.0;
            let cz = floor_z + door_height + hz;
            let (sh, p) = if d.normal_along_x {
                boxed(d.center.x, d.center.y, cz, half_t, d.width / 2.0, hz)
            } else {
                boxed(d.center.x, d.center.y, cz, d.width / 2.0, half_t, hz)
            };
            let m = mats.make(Texture::Paint, trim);
            scene.add_primitive(id, PartKind::Lintel, sh, p, m);
        }
    }
    let mut stairs = Vec::new();
    for f in &layout.flights {
        debug_assert!(f.from + 1 < n);
        stairs.push(flight(rng, scene, layout, room_base, f, mats));
    }
    stairs
}

/// `r` without the parts under any of `holes`.
fn cut(r: &Rect, holes: &[Rect]) -> Vec<Rect> {
    let mut pieces = vec![*r];
    for h in holes {
        pieces = pieces.iter().flat_map(|p| rect_minus(p, h)).collect();
    }
    pieces
}

/// Cell sides with no other cell of the storey behind them, merged into runs along each line:
/// `(vertical, coord, from, to)` on wall centre lines.
fn exterior_runs(plan: &StoreyPlan) -> Vec<(bool, f64, f64, f64)> {
    let shared = floorplan::shared_walls(&plan.cells);
    let mut runs: Vec<(bool, f64, f64, f64)> = Vec::new();
    for (i, r) in plan.cells.iter().enumerate() {
        let sides = [
            (true, r.min.x, r.min.y, r.max.y),
            (true, r.max.x, r.min.y, r.max.y),
            (false, r.min.y, r.min.x, r.max.x),
            (false, r.max.y, r.min.x, r.max.x),
        ];
        for (vertical, coord, lo, hi) in sides {
            let mut covered: Vec<(f64, f64)> = shared
                .iter()
                .filter(|s| {
                    (s.a == i || s.b == i)
                        && s.vertical == vertical
                        && (s.coord - coord).abs() < 1e-6
                })
                .map(|s| (s.lo, s.hi))
                .collect();
            covered.sort_by(|a, b| a.0.total_cmp(&b.0));
            let mut cursor = lo;
            for (a, b) in covered {
                if a > cursor + 1e-6 {
                    runs.push((vertical, coord, cursor, a));
                }
                cursor = cursor.max(b);
            }
            if hi > cursor + 1e-6 {
                runs.push((vertical, coord, cursor, hi));
            }
        }
    }
    // Merge touching runs on one line, so no two wall boxes share a face.
    runs.sort_by(|a, b| {
        a.0.cmp(&b.0)
            .then(a.1.total_cmp(&b.1))
            .then(a.2.total_cmp(&b.2))
    });
    let mut merged: Vec<(bool, f64, f64, f64)> = Vec::new();
    for r in runs {
        match merged.last_mut() {
            Some(m) if m.0 == r.0 && (m.1 - r.1).abs() < 1e-6 && r.2 <= m.3 + 1e-6 => {
                m.3 = m.3.max(r.3);
            }
            _ => merged.push(r),
        }
    }
    merged
}

/// One wall along a centre line from `from` to `to`, full storey height, with openings.
#[allow(clippy::too_many_arguments)]
fn wall(
    scene: &mut Scene,
    mats: &mut Mats,
    vertical: bool,
    coord: f64,
    from: f64,
    to: f64,
    openings: &[(f64, f64)],
    floor_z: f64,
    height: f64,
    color: [f32; 3],
) {
    let half_t = WALL_THICKNESS / 2.0;
    let mid = 0.5 * (from + to);
    let pos = if vertical {
        Point2::new(coord, mid)
    } else {
        Point2::new(mid, coord)
    };
    let id = scene.add_instance(
        Category::Wall,
        None,
        pos,
        if vertical { 0.0 } else { FRAC_PI_2 },
    );
    let mut sorted = openings.to_vec();
    sorted.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut pieces = Vec::new();
    let mut cursor = from;
    for (a, b) in sorted {
        pieces.push((cursor, a));
        cursor = b;
    }
    pieces.push((cursor, to));
    let cz = floor_z + height / 2.0;
    for (a, b) in pieces {
        if b - a < 1e-6 {
            continue;
        }
        let m = mats.make(Texture::Paint, color);
        let c = 0.5 * (a + b);
        let (s, p) = if vertical {
            boxed(coord, c, cz, half_t, (b - a) / 2.0, height / 2.0)
        } else {
            boxed(c, coord, cz, (b - a) / 2.0, half_t, height / 2.0)
        };
        scene.add_primitive(id, PartKind::Wall, s, p, m);
    }
}

/// One flight: solid steps against the exterior wall of the hall, and a railing round its
/// stairwell on the floor above (along the open side and across the foot).
fn flight(
    rng: &mut SimRng,
    scene: &mut Scene,
    layout: &Layout,
    room_base: &[usize],
    f: &Flight,
    mats: &mut Mats,
) -> Stair {
    let half_t = WALL_THICKNESS / 2.0;
    let y_wall = layout.outer.min.y + half_t;
    let y_open = layout.outer.min.y + layout.stair_band;
    let y_mid = 0.5 * (y_wall + y_open);
    let floor_z = layout.storey_height * f.from as f64;
    let dir = f.dir();
    let hall_room = |s: usize| {
        layout.storeys[s]
            .hall
            .map(|h| room_base[s] + layout.storeys[s].room_of_cell[h])
    };
    let (lo, hi) = f.span();
    let id = scene.add_instance(
        Category::Stairs,
        hall_room(f.from),
        Point2::new(0.5 * (lo + hi), y_mid),
        if dir > 0.0 { 0.0 } else { std::f64::consts::PI },
    );
    let tread = if rng.chance(0.5) {
        let mut m = mats.make(Texture::Wood, palette::wood(rng));
        m.scale = 0.05;
        m
    } else {
        mats.make(Texture::Carpet, palette::fabric(rng))
    };
    for k in 1..f.risers {
        let x0 = f.low_x + dir * (k - 1) as f64 * f.going;
        let x1 = f.low_x + dir * k as f64 * f.going;
        let top = k as f64 * f.riser;
        let (s, p) = boxed(
            0.5 * (x0 + x1),
            y_mid,
            floor_z + top / 2.0,
            (x1 - x0).abs() / 2.0,
            (y_open - y_wall) / 2.0,
            top / 2.0,
        );
        scene.add_primitive(id, PartKind::Step, s, p, tread);
    }
    let upper = floor_z + layout.storey_height;
    let rail = mats.make(Texture::Paint, palette::shade(palette::paint(rng), 0.9));
    let hz = RAILING_HEIGHT / 2.0;
    let (s, p) = boxed(
        0.5 * (lo + hi),
        y_open + RAILING_THICKNESS / 2.0,
        upper + hz,
        (hi - lo) / 2.0,
        RAILING_THICKNESS / 2.0,
        hz,
    );
    scene.add_primitive(id, PartKind::Railing, s, p, rail);
    let foot_x = f.low_x - dir * RAILING_THICKNESS / 2.0;
    let (s, p) = boxed(
        foot_x,
        0.5 * (y_wall + y_open + RAILING_THICKNESS),
        upper + hz,
        RAILING_THICKNESS / 2.0,
        (y_open + RAILING_THICKNESS - y_wall) / 2.0,
        hz,
    );
    scene.add_primitive(id, PartKind::Railing, s, p, rail);
    Stair {
        from_storey: f.from,
        foot: Point3::new(f.low_x - dir * 0.3, y_mid, floor_z),
        head: Point3::new(f.high_x + dir * 0.3, y_mid, upper),
        width: y_open - y_wall,
        risers: f.risers,
        riser: f.riser,
        going: f.going,
    }
}
