//! Floor plans: recursive subdivision of a rectangle into rooms (optionally around a corridor),
//! room kinds by size, doorways along a spanning tree of the adjacency graph, and the walls,
//! floors, ceilings and lintels that realise them.

use std::f64::consts::FRAC_PI_2;

use nalgebra::{Isometry3, Point2, Vector3};

use super::furniture::{Mats, palette};
use super::{Doorway, Room, RoomKind};
use crate::scene::{PartKind, Scene, Shape, Texture};
use gamap_task::rng::SimRng;
use gamap_task::task::Category;

/// Wall thickness in metres; wall centre lines lie on the cell boundaries.
pub(crate) const WALL_THICKNESS: f64 = 0.1;
/// Smallest cell side (centre line to centre line) a split may leave.
pub(crate) const MIN_CELL: f64 = 2.4;
/// Grid the plan snaps to, metres.
pub(crate) const SNAP: f64 = 0.05;
/// Room interior area bounds the plan must respect (the issue asks for 40-150 m²).
const AREA_RANGE: (f64, f64) = (40.0, 150.0);
/// Narrowest doorway opening.
pub(crate) const MIN_DOOR_WIDTH: f64 = 0.9;
/// Wall kept on each side of a doorway opening (jamb), metres.
pub(crate) const JAMB: f64 = 0.12;

/// Axis-aligned rectangle in world XY.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Rect {
    pub min: Point2<f64>,
    pub max: Point2<f64>,
}

impl Rect {
    pub fn new(x0: f64, y0: f64, x1: f64, y1: f64) -> Self {
        Self {
            min: Point2::new(x0.min(x1), y0.min(y1)),
            max: Point2::new(x0.max(x1), y0.max(y1)),
        }
    }
    pub fn w(&self) -> f64 {
        self.max.x - self.min.x
    }
    pub fn h(&self) -> f64 {
        self.max.y - self.min.y
    }
    pub fn area(&self) -> f64 {
        self.w() * self.h()
    }
    pub fn center(&self) -> Point2<f64> {
        Point2::new(
            0.5 * (self.min.x + self.max.x),
            0.5 * (self.min.y + self.max.y),
        )
    }
    pub fn inset(&self, d: f64) -> Rect {
        Rect::new(
            self.min.x + d,
            self.min.y + d,
            self.max.x - d,
            self.max.y - d,
        )
    }
    /// True when the interiors overlap by more than `eps` on both axes.
    pub fn overlaps(&self, o: &Rect, eps: f64) -> bool {
        self.min.x < o.max.x - eps
            && o.min.x < self.max.x - eps
            && self.min.y < o.max.y - eps
            && o.min.y < self.max.y - eps
    }
    /// True when `o` lies inside `self` (with `eps` slack).
    pub fn contains_rect(&self, o: &Rect, eps: f64) -> bool {
        o.min.x >= self.min.x - eps
            && o.min.y >= self.min.y - eps
            && o.max.x <= self.max.x + eps
            && o.max.y <= self.max.y + eps
    }
    /// Euclidean distance from `p` to the rectangle (0 inside).
    pub fn distance(&self, p: Point2<f64>) -> f64 {
        let dx = (self.min.x - p.x).max(0.0).max(p.x - self.max.x);
        let dy = (self.min.y - p.y).max(0.0).max(p.y - self.max.y);
        (dx * dx + dy * dy).sqrt()
    }
}

/// A wall centre line: `coord` is x for a wall running along Y (`vertical`), else y.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Segment {
    pub vertical: bool,
    pub coord: f64,
    pub from: f64,
    pub to: f64,
    pub exterior: bool,
}

/// A floor plan before furniture.
#[derive(Clone, Debug)]
pub(crate) struct Plan {
    /// Outer wall centre lines.
    pub outer: Rect,
    /// Room cells between wall centre lines.
    pub cells: Vec<Rect>,
    /// Kind of each cell.
    pub kinds: Vec<RoomKind>,
    /// Interior walls (centre lines); exterior walls come from `outer`.
    pub segments: Vec<Segment>,
    /// Doorways.
    pub doorways: Vec<Doorway>,
}

impl Plan {
    /// Scene bounds: the outer faces of the exterior walls.
    pub fn bounds(&self) -> (Point2<f64>, Point2<f64>) {
        let h = WALL_THICKNESS / 2.0;
        (
            Point2::new(self.outer.min.x - h, self.outer.min.y - h),
            Point2::new(self.outer.max.x + h, self.outer.max.y + h),
        )
    }

    /// All wall centre lines, exterior first.
    pub fn all_segments(&self) -> Vec<Segment> {
        let o = self.outer;
        let mut out = vec![
            Segment {
                vertical: false,
                coord: o.min.y,
                from: o.min.x,
                to: o.max.x,
                exterior: true,
            },
            Segment {
                vertical: false,
                coord: o.max.y,
                from: o.min.x,
                to: o.max.x,
                exterior: true,
            },
            Segment {
                vertical: true,
                coord: o.min.x,
                from: o.min.y,
                to: o.max.y,
                exterior: true,
            },
            Segment {
                vertical: true,
                coord: o.max.x,
                from: o.min.y,
                to: o.max.y,
                exterior: true,
            },
        ];
        out.extend(self.segments.iter().copied());
        out
    }
}

pub(crate) fn snap(v: f64) -> f64 {
    (v / SNAP).round() * SNAP
}

/// The plan for `seed`: retries sub-streams until a plan meets every constraint.
pub(crate) fn make_plan(seed: u64) -> Plan {
    for attempt in 0..200 {
        let mut rng = SimRng::stream(seed, &format!("house/plan/{attempt}"));
        if let Some(plan) = try_plan(&mut rng) {
            return plan;
        }
    }
    // Practically unreachable; a fixed 2x2 plan always satisfies the constraints.
    let mut rng = SimRng::stream(seed, "house/plan/fallback");
    fallback_plan(&mut rng)
}

fn fallback_plan(rng: &mut SimRng) -> Plan {
    let outer = Rect::new(0.0, 0.0, 8.0, 7.0);
    let cells = vec![
        Rect::new(0.0, 0.0, 4.0, 3.5),
        Rect::new(4.0, 0.0, 8.0, 3.5),
        Rect::new(0.0, 3.5, 4.0, 7.0),
        Rect::new(4.0, 3.5, 8.0, 7.0),
    ];
    let segments = vec![
        Segment {
            vertical: false,
            coord: 3.5,
            from: 0.0,
            to: 8.0,
            exterior: false,
        },
        Segment {
            vertical: true,
            coord: 4.0,
            from: 0.0,
            to: 3.5,
            exterior: false,
        },
        Segment {
            vertical: true,
            coord: 4.0,
            from: 3.5,
            to: 7.0,
            exterior: false,
        },
    ];
    let kinds = vec![
        RoomKind::LivingRoom,
        RoomKind::Kitchen,
        RoomKind::Bedroom,
        RoomKind::Bathroom,
    ];
    let doorways = make_doorways(rng, &cells, &kinds).unwrap_or_default();
    Plan {
        outer,
        cells,
        kinds,
        segments,
        doorways,
    }
}

fn try_plan(rng: &mut SimRng) -> Option<Plan> {
    let area = rng.range(46.0, 140.0);
    let aspect = rng.range(1.0, 1.7);
    let (mut w, mut h) = ((area * aspect).sqrt(), (area / aspect).sqrt());
    if rng.chance(0.5) {
        std::mem::swap(&mut w, &mut h);
    }
    let (w, h) = (snap(w), snap(h));
    let n_target = ((area / rng.range(11.0, 17.0)).round() as usize).clamp(4, 9);
    let outer = Rect::new(0.0, 0.0, w, h);
    let mut cells = Vec::new();
    let mut segments = Vec::new();
    let mut corridor = None;
    let (long, short) = if w >= h { (w, h) } else { (h, w) };
    if n_target >= 5 && rng.chance(0.4) && short >= 2.0 * MIN_CELL + 1.2 {
        // A corridor along the long axis with rooms on both sides.
        let cw = snap(rng.range(1.2, 1.5));
        let lo = MIN_CELL;
        let hi = short - MIN_CELL - cw;
        let a = snap((short * rng.range(0.35, 0.65) - cw / 2.0).min(hi).max(lo));
        if a < lo - 1e-9 || a > hi + 1e-9 {
            return None;
        }
        let b = a + cw;
        let horizontal = w >= h; // corridor strip spans X when the house is wide
        let (side_a, strip, side_b) = if horizontal {
            (
                Rect::new(0.0, 0.0, w, a),
                Rect::new(0.0, a, w, b),
                Rect::new(0.0, b, w, h),
            )
        } else {
            (
                Rect::new(0.0, 0.0, a, h),
                Rect::new(a, 0.0, b, h),
                Rect::new(b, 0.0, w, h),
            )
        };
        for c in [a, b] {
            segments.push(Segment {
                vertical: !horizontal,
                coord: c,
                from: 0.0,
                to: long,
                exterior: false,
            });
        }
        let rest = n_target - 1;
        let ka = rest / 2 + rng.below(rest % 2 + 1);
        subdivide(rng, side_a, ka.max(1), &mut cells, &mut segments);
        corridor = Some(cells.len());
        cells.push(strip);
        subdivide(rng, side_b, (rest - ka).max(1), &mut cells, &mut segments);
    } else {
        subdivide(rng, outer, n_target, &mut cells, &mut segments);
    }
    let rooms_without_corridor = cells.len() - usize::from(corridor.is_some());
    if rooms_without_corridor < 4 {
        return None;
    }
    let interior: f64 = cells
        .iter()
        .map(|c| c.inset(WALL_THICKNESS / 2.0).area())
        .sum();
    if !(AREA_RANGE.0 + 2.0..=AREA_RANGE.1 - 2.0).contains(&interior) {
        return None;
    }
    let kinds = assign_kinds(rng, &cells, corridor);
    let doorways = make_doorways(rng, &cells, &kinds)?;
    Some(Plan {
        outer,
        cells,
        kinds,
        segments,
        doorways,
    })
}

pub(crate) fn subdivide(
    rng: &mut SimRng,
    r: Rect,
    k: usize,
    cells: &mut Vec<Rect>,
    segments: &mut Vec<Segment>,
) {
    let can_x = r.w() >= 2.0 * MIN_CELL - 1e-9;
    let can_y = r.h() >= 2.0 * MIN_CELL - 1e-9;
    if k <= 1 || (!can_x && !can_y) {
        cells.push(r);
        return;
    }
    // Cutting across the longer side keeps rooms compact.
    let split_x = if can_x && can_y {
        if r.w() >= r.h() {
            rng.chance(0.85)
        } else {
            rng.chance(0.15)
        }
    } else {
        can_x
    };
    let k1 = k / 2 + if k % 2 == 1 { rng.below(2) } else { 0 };
    let (lo, hi) = if split_x {
        (r.min.x, r.max.x)
    } else {
        (r.min.y, r.max.y)
    };
    let frac = (k1 as f64 / k as f64) * rng.range(0.85, 1.15);
    let c = snap(lo + frac * (hi - lo))
        .min(hi - MIN_CELL)
        .max(lo + MIN_CELL);
    let (a, b) = if split_x {
        segments.push(Segment {
            vertical: true,
            coord: c,
            from: r.min.y,
            to: r.max.y,
            exterior: false,
        });
        (
            Rect::new(r.min.x, r.min.y, c, r.max.y),
            Rect::new(c, r.min.y, r.max.x, r.max.y),
        )
    } else {
        segments.push(Segment {
            vertical: false,
            coord: c,
            from: r.min.x,
            to: r.max.x,
            exterior: false,
        });
        (
            Rect::new(r.min.x, r.min.y, r.max.x, c),
            Rect::new(r.min.x, c, r.max.x, r.max.y),
        )
    };
    subdivide(rng, a, k1, cells, segments);
    subdivide(rng, b, k - k1, cells, segments);
}

/// Largest cell is the living room, smallest the bathroom; the rest by size preference.
fn assign_kinds(rng: &mut SimRng, cells: &[Rect], corridor: Option<usize>) -> Vec<RoomKind> {
    let mut kinds = vec![RoomKind::Corridor; cells.len()];
    let mut order: Vec<usize> = (0..cells.len()).filter(|i| Some(*i) != corridor).collect();
    // Stable sort with index tiebreak: deterministic.
    order.sort_by(|&a, &b| cells[b].area().total_cmp(&cells[a].area()).then(a.cmp(&b)));
    let n = order.len();
    kinds[order[0]] = RoomKind::LivingRoom;
    kinds[order[n - 1]] = RoomKind::Bathroom;
    let middle = &order[1..n - 1];
    let mut wanted = vec![RoomKind::Kitchen, RoomKind::Bedroom];
    while wanted.len() < middle.len() {
        let pool: &[(RoomKind, f64)] = if n >= 7 {
            &[
                (RoomKind::Bedroom, 3.0),
                (RoomKind::DiningRoom, 2.0),
                (RoomKind::Office, 2.0),
                (RoomKind::Bathroom, 1.5),
            ]
        } else {
            &[
                (RoomKind::Bedroom, 3.0),
                (RoomKind::DiningRoom, 2.0),
                (RoomKind::Office, 2.0),
            ]
        };
        let total: f64 = pool.iter().map(|p| p.1).sum();
        let mut x = rng.range(0.0, total);
        let mut pick = pool[0].0;
        for (k, wgt) in pool {
            if x < *wgt {
                pick = *k;
                break;
            }
            x -= wgt;
        }
        wanted.push(pick);
    }
    wanted.truncate(middle.len());
    let mut ranked: Vec<(f64, RoomKind)> = wanted
        .into_iter()
        .map(|k| {
            let base = match k {
                RoomKind::Bedroom => 3.0,
                RoomKind::DiningRoom => 2.6,
                RoomKind::Kitchen => 2.4,
                RoomKind::Office => 2.0,
                _ => 1.0,
            };
            (base + rng.range(0.0, 1.2), k)
        })
        .collect();
    ranked.sort_by(|a, b| b.0.total_cmp(&a.0));
    for (&cell, (_, k)) in middle.iter().zip(ranked) {
        kinds[cell] = k;
    }
    kinds
}

/// A wall shared by two cells: the line and the overlap interval on it (centre-line coords).
pub(crate) struct Shared {
    pub a: usize,
    pub b: usize,
    pub vertical: bool,
    pub coord: f64,
    pub lo: f64,
    pub hi: f64,
}

pub(crate) fn shared_walls(cells: &[Rect]) -> Vec<Shared> {
    let mut out = Vec::new();
    for a in 0..cells.len() {
        for b in a + 1..cells.len() {
            let (ca, cb) = (cells[a], cells[b]);
            let vx = if (ca.max.x - cb.min.x).abs() < 1e-6 {
                Some(ca.max.x)
            } else if (cb.max.x - ca.min.x).abs() < 1e-6 {
                Some(ca.min.x)
            } else {
                None
            };
            if let Some(coord) = vx {
                let (lo, hi) = (ca.min.y.max(cb.min.y), ca.max.y.min(cb.max.y));
                if hi > lo {
                    out.push(Shared {
                        a,
                        b,
                        vertical: true,
                        coord,
                        lo,
                        hi,
                    });
                }
            }
            let hy = if (ca.max.y - cb.min.y).abs() < 1e-6 {
                Some(ca.max.y)
            } else if (cb.max.y - ca.min.y).abs() < 1e-6 {
                Some(ca.min.y)
            } else {
                None
            };
            if let Some(coord) = hy {
                let (lo, hi) = (ca.min.x.max(cb.min.x), ca.max.x.min(cb.max.x));
                if hi > lo {
                    out.push(Shared {
                        a,
                        b,
                        vertical: false,
                        coord,
                        lo,
                        hi,
                    });
                }
            }
        }
    }
    out
}

fn find(parent: &mut [usize], mut x: usize) -> usize {
    while parent[x] != x {
        parent[x] = parent[parent[x]];
        x = parent[x];
    }
    x
}

/// Doorways along a random spanning tree (bathrooms preferably leaves) plus a few extra doors;
/// `None` when the rooms cannot all be connected.
fn make_doorways(rng: &mut SimRng, cells: &[Rect], kinds: &[RoomKind]) -> Option<Vec<Doorway>> {
    let half = WALL_THICKNESS / 2.0;
    let mut edges: Vec<(f64, Shared)> = shared_walls(cells)
        .into_iter()
        .filter(|s| s.hi - s.lo - 2.0 * (half + JAMB) >= MIN_DOOR_WIDTH)
        .map(|s| {
            let bath = kinds[s.a] == RoomKind::Bathroom || kinds[s.b] == RoomKind::Bathroom;
            let hub = [s.a, s.b]
                .iter()
                .any(|&i| matches!(kinds[i], RoomKind::Corridor | RoomKind::LivingRoom));
            let w = rng.unit() + if bath { 1.0 } else { 0.0 } - if hub { 0.5 } else { 0.0 };
            (w, s)
        })
        .collect();
    edges.sort_by(|x, y| x.0.total_cmp(&y.0));
    let mut parent: Vec<usize> = (0..cells.len()).collect();
    let mut doors = Vec::new();
    let mut joined = 0;
    for (_, s) in &edges {
        let (ra, rb) = (find(&mut parent, s.a), find(&mut parent, s.b));
        let extra = ra == rb;
        if extra {
            let bath = kinds[s.a] == RoomKind::Bathroom || kinds[s.b] == RoomKind::Bathroom;
            if bath || !rng.chance(0.15) {
                continue;
            }
        } else {
            parent[ra] = rb;
            joined += 1;
        }
        let wide = [s.a, s.b]
            .iter()
            .any(|&i| matches!(kinds[i], RoomKind::Corridor | RoomKind::LivingRoom));
        let room_for = s.hi - s.lo - 2.0 * (half + JAMB);
        let max_w = room_for.min(if wide { 1.2 } else { 1.0 });
        let width = ((rng.range(MIN_DOOR_WIDTH, max_w.max(MIN_DOOR_WIDTH)) * 100.0).floor()
            / 100.0)
            .max(MIN_DOOR_WIDTH);
        let c_lo = s.lo + half + JAMB + width / 2.0;
        let c_hi = s.hi - half - JAMB - width / 2.0;
        // Doors near a corner leave long walls for furniture.
        let t = match rng.below(3) {
            0 => 0.0,
            1 => 1.0,
            _ => rng.unit(),
        };
        let along = ((c_lo + t * (c_hi - c_lo).max(0.0)) * 100.0).round() / 100.0;
        let along = along.clamp(c_lo, c_hi.max(c_lo));
        let center = if s.vertical {
            Point2::new(s.coord, along)
        } else {
            Point2::new(along, s.coord)
        };
        doors.push(Doorway {
            rooms: [s.a, s.b],
            center,
            width,
            normal_along_x: s.vertical,
        });
    }
    (joined + 1 == cells.len()).then_some(doors)
}

pub(crate) fn floor_material(
    rng: &mut SimRng,
    mats: &mut Mats,
    kind: RoomKind,
) -> crate::scene::Material {
    match kind {
        RoomKind::Bathroom | RoomKind::Kitchen => {
            let c = palette::tile(rng);
            let mut m = mats.make(Texture::Tiles, c);
            m.scale = rng.range(0.15, 0.6) as f32;
            m.accent = if rng.chance(0.5) {
                palette::shade(c, 0.75)
            } else {
                palette::shade(c, 1.15)
            };
            m
        }
        RoomKind::Bedroom if rng.chance(0.4) => {
            let c = palette::fabric(rng);
            mats.make(Texture::Carpet, c)
        }
        RoomKind::Corridor if rng.chance(0.3) => {
            let c = palette::tile(rng);
            let mut m = mats.make(Texture::Tiles, c);
            m.scale = rng.range(0.3, 0.6) as f32;
            m
        }
        _ => {
            let c = palette::wood(rng);
            let mut m = mats.make(Texture::Planks, c);
            m.scale = rng.range(0.1, 0.25) as f32;
            m
        }
    }
}

pub(crate) fn boxed(
    cx: f64,
    cy: f64,
    cz: f64,
    hx: f64,
    hy: f64,
    hz: f64,
) -> (Shape, Isometry3<f64>) {
    (
        Shape::Box {
            half_extents: Vector3::new(hx, hy, hz),
        },
        Isometry3::translation(cx, cy, cz),
    )
}

/// Adds floors, ceilings, walls (with door openings) and lintels.
pub(crate) fn build_structure(
    rng: &mut SimRng,
    scene: &mut Scene,
    plan: &Plan,
    rooms: &[Room],
    door_height: f64,
    mats: &mut Mats,
) {
    let height = scene.ceiling_height;
    let half_t = WALL_THICKNESS / 2.0;
    for (cell, room) in plan.cells.iter().zip(rooms) {
        let c = cell.center();
        let id = scene.add_instance(Category::Floor, Some(room.index), c, 0.0);
        let m = floor_material(rng, mats, room.kind);
        let (s, p) = boxed(c.x, c.y, -0.05, cell.w() / 2.0, cell.h() / 2.0, 0.05);
        scene.add_primitive(id, PartKind::Floor, s, p, m);
    }
    let ceiling_color = palette::shade(palette::paint(rng), 1.08);
    for (cell, room) in plan.cells.iter().zip(rooms) {
        let c = cell.center();
        let id = scene.add_instance(Category::Ceiling, Some(room.index), c, 0.0);
        let m = mats.make(Texture::Paint, ceiling_color);
        let (s, p) = boxed(
            c.x,
            c.y,
            height + 0.05,
            cell.w() / 2.0,
            cell.h() / 2.0,
            0.05,
        );
        scene.add_primitive(id, PartKind::Ceiling, s, p, m);
    }
    // A house-wide exterior colour and a small palette for interior walls.
    let exterior_paint = palette::paint(rng);
    let interior_paints: Vec<[f32; 3]> = (0..rng.int_inclusive(2, 3))
        .map(|_| palette::paint(rng))
        .collect();
    for seg in plan.all_segments() {
        let mut openings: Vec<(f64, f64)> = plan
            .doorways
            .iter()
            .filter(|d| d.normal_along_x == seg.vertical)
            .filter_map(|d| {
                let (coord, along) = if seg.vertical {
                    (d.center.x, d.center.y)
                } else {
                    (d.center.y, d.center.x)
                };
                ((coord - seg.coord).abs() < 1e-6 && along > seg.from && along < seg.to)
                    .then_some((along - d.width / 2.0, along + d.width / 2.0))
            })
            .collect();
        openings.sort_by(|a, b| a.0.total_cmp(&b.0));
        let ext = if seg.exterior { half_t } else { 0.0 };
        let (from, to) = (seg.from - ext, seg.to + ext);
        let mid = 0.5 * (from + to);
        let pos = if seg.vertical {
            Point2::new(seg.coord, mid)
        } else {
            Point2::new(mid, seg.coord)
        };
        let id = scene.add_instance(
            Category::Wall,
            None,
            pos,
            if seg.vertical { 0.0 } else { FRAC_PI_2 },
        );
        let color = if seg.exterior {
            exterior_paint
        } else {
            *rng.pick(&interior_paints).unwrap_or(&exterior_paint)
        };
        let mut cursor = from;
        let mut pieces = Vec::new();
        for (a, b) in &openings {
            pieces.push((cursor, *a));
            cursor = *b;
        }
        pieces.push((cursor, to));
        for (a, b) in pieces {
            if b - a < 1e-6 {
                continue;
            }
            let m = mats.make(Texture::Paint, color);
            let c = 0.5 * (a + b);
            let (s, p) = if seg.vertical {
                boxed(
                    seg.coord,
                    c,
                    height / 2.0,
                    half_t,
                    (b - a) / 2.0,
                    height / 2.0,
                )
            } else {
                boxed(
                    c,
                    seg.coord,
                    height / 2.0,
                    (b - a) / 2.0,
                    half_t,
                    height / 2.0,
                )
            };
            scene.add_primitive(id, PartKind::Wall, s, p, m);
        }
    }
    let trim = palette::shade(palette::paint(rng), 0.95);
    for d in &plan.doorways {
        let yaw = if d.normal_along_x { 0.0 } else { FRAC_PI_2 };
        let id = scene.add_instance(Category::DoorFrame, None, d.center, yaw);
        let hz = (height - door_height) / 2.0;
        let cz = door_height + hz;
        let (s, p) = if d.normal_along_x {
            boxed(d.center.x, d.center.y, cz, half_t, d.width / 2.0, hz)
        } else {
            boxed(d.center.x, d.center.y, cz, d.width / 2.0, half_t, hz)
        };
        let m = mats.make(Texture::Paint, trim);
        scene.add_primitive(id, PartKind::Lintel, s, p, m);
    }
}
