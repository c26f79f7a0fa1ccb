//! Furniture placement per room kind.
//!
//! Every candidate pose is checked against the room rectangle, the doorway clearance zones, the
//! footprints already placed (chairs may tuck under tables and desks; objects standing on others
//! are exempt from their supporter) and a coarse free-space grid of agent-centre positions: a
//! placement that would cut a doorway off, or leave a walkable pocket that cannot be reached,
//! is rejected. Optional objects that find no valid pose are dropped.

use std::collections::VecDeque;
use std::f64::consts::{FRAC_PI_2, PI};

use nalgebra::{Isometry3, Point2, Translation3, UnitQuaternion, Vector2, Vector3};

use super::floorplan::{Rect, WALL_THICKNESS};
use super::furniture::{self as f, Mats, Model, palette, shape_aabb};
use super::{Doorway, Room, RoomKind};
use crate::scene::{Scene, Texture};
use gamap_task::rng::SimRng;
use gamap_task::task::Category;

/// Grid cell size for the free-space check, metres.
const CELL: f64 = 0.1;
/// Half the narrowest passage kept free: agent centres stay this far from obstacles (the
/// first generator's houses, made for the grid's 0.18 m clearance).
pub(crate) const HALF_PASSAGE: f64 = 0.3;
/// Largest unreachable walkable pocket tolerated, in cells (0.06 m²): grid artefacts only.
const MAX_POCKET: usize = 6;
/// Gap between furniture backs and walls, metres.
const WALL_GAP: f64 = 0.02;

/// Wall of a room an object can stand against.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Side {
    West,
    East,
    South,
    North,
}

const SIDES: [Side; 4] = [Side::West, Side::East, Side::South, Side::North];

impl Side {
    /// Yaw of an object with its back to this wall (facing into the room).
    fn yaw(self) -> f64 {
        match self {
            Side::West => 0.0,
            Side::East => PI,
            Side::South => FRAC_PI_2,
            Side::North => -FRAC_PI_2,
        }
    }
    fn opposite(self) -> Side {
        match self {
            Side::West => Side::East,
            Side::East => Side::West,
            Side::South => Side::North,
            Side::North => Side::South,
        }
    }
    /// True when the wall runs along Y.
    fn runs_along_y(self) -> bool {
        matches!(self, Side::West | Side::East)
    }
}

/// How a candidate relates to what is already there.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Mode {
    /// Stands on the floor and blocks walking.
    Floor,
    /// Lies flat on the floor (rugs): walkable, may lie under others.
    Flat,
    /// Stands on the placed object with this index.
    On(usize),
}

#[derive(Clone, Debug)]
struct Placed {
    category: Category,
    rect: Rect,
    flat: bool,
    position: Point2<f64>,
    yaw: f64,
    size: (f64, f64),
    top: f64,
}

/// Agent-centre free space of one room.
#[derive(Clone, Debug)]
struct Grid {
    origin: Point2<f64>,
    nx: usize,
    ny: usize,
    blocked: Vec<bool>,
    approach: Vec<usize>,
    half_passage: f64,
}

impl Grid {
    fn new(interior: &Rect, approach_points: &[Point2<f64>], half_passage: f64) -> Self {
        let nx = (interior.w() / CELL).floor().max(1.0) as usize;
        let ny = (interior.h() / CELL).floor().max(1.0) as usize;
        let origin = interior.min;
        let walkable = interior.inset(half_passage);
        let mut blocked = vec![true; nx * ny];
        for j in 0..ny {
            for i in 0..nx {
                let c = Point2::new(
                    origin.x + (i as f64 + 0.5) * CELL,
                    origin.y + (j as f64 + 0.5) * CELL,
                );
                blocked[j * nx + i] = walkable.distance(c) > 0.0;
            }
        }
        let mut g = Self {
            origin,
            nx,
            ny,
            blocked,
            approach: Vec::new(),
            half_passage,
        };
        g.approach = approach_points
            .iter()
            .filter_map(|p| g.cell_of(*p))
            .collect();
        g
    }

    fn cell_of(&self, p: Point2<f64>) -> Option<usize> {
        let i = ((p.x - self.origin.x) / CELL).floor();
        let j = ((p.y - self.origin.y) / CELL).floor();
        (i >= 0.0 && j >= 0.0 && (i as usize) < self.nx && (j as usize) < self.ny)
            .then(|| j as usize * self.nx + i as usize)
    }

    /// Blocks every cell whose centre is closer than the half passage to `r`.
    fn mark(&mut self, r: &Rect) {
        let i0 = (((r.min.x - self.half_passage - self.origin.x) / CELL)
            .floor()
            .max(0.0)) as usize;
        let j0 = (((r.min.y - self.half_passage - self.origin.y) / CELL)
            .floor()
            .max(0.0)) as usize;
        let i1 =
            ((((r.max.x + self.half_passage - self.origin.x) / CELL).ceil()) as usize).min(self.nx);
        let j1 =
            ((((r.max.y + self.half_passage - self.origin.y) / CELL).ceil()) as usize).min(self.ny);
        for j in j0..j1 {
            for i in i0..i1 {
                let c = Point2::new(
                    self.origin.x + (i as f64 + 0.5) * CELL,
                    self.origin.y + (j as f64 + 0.5) * CELL,
                );
                if r.distance(c) < self.half_passage {
                    self.blocked[j * self.nx + i] = true;
                }
            }
        }
    }

    /// All doorway approaches reachable from each other and no large unreachable pocket.
    fn connected(&self) -> bool {
        let Some(&start) = self.approach.first() else {
            return true;
        };
        if self.approach.iter().any(|&a| self.blocked[a]) {
            return false;
        }
        let mut seen = vec![false; self.blocked.len()];
        let mut queue = VecDeque::new();
        seen[start] = true;
        queue.push_back(start);
        let mut reached = 0usize;
        while let Some(c) = queue.pop_front() {
            reached += 1;
            let (i, j) = (c % self.nx, c / self.nx);
            let mut visit = |n: usize| {
                if !self.blocked[n] && !seen[n] {
                    seen[n] = true;
                    queue.push_back(n);
                }
            };
            if i > 0 {
                visit(c - 1);
            }
            if i + 1 < self.nx {
                visit(c + 1);
            }
            if j > 0 {
                visit(c - self.nx);
            }
            if j + 1 < self.ny {
                visit(c + self.nx);
            }
        }
        if self.approach.iter().any(|&a| !seen[a]) {
            return false;
        }
        let free = self.blocked.iter().filter(|b| !**b).count();
        free - reached <= MAX_POCKET
    }
}

/// One room being furnished.
struct Ctx<'a> {
    scene: &'a mut Scene,
    mats: &'a mut Mats,
    rng: SimRng,
    room: usize,
    interior: Rect,
    clear: Vec<Rect>,
    placed: Vec<Placed>,
    grid: Grid,
}

fn rotation(yaw: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw)
}

fn chair_tucks(a: Category, b: Category) -> bool {
    matches!(
        (a, b),
        (Category::Chair, Category::Table | Category::Desk)
            | (Category::Table | Category::Desk, Category::Chair)
    )
}

impl Ctx<'_> {
    /// Places `model` at `pos` facing `yaw` if every rule allows; returns its placed index.
    fn try_place(
        &mut self,
        model: &Model,
        pos: Point2<f64>,
        yaw: f64,
        mode: Mode,
    ) -> Option<usize> {
        let iso = Isometry3::from_parts(Translation3::new(pos.x, pos.y, 0.0), rotation(yaw));
        let mut rect = Rect::new(
            f64::INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NEG_INFINITY,
        );
        rect.min = Point2::new(f64::INFINITY, f64::INFINITY);
        rect.max = Point2::new(f64::NEG_INFINITY, f64::NEG_INFINITY);
        for p in &model.parts {
            let (lo, hi) = shape_aabb(&p.shape, &(iso * p.pose));
            rect.min = Point2::new(rect.min.x.min(lo.x), rect.min.y.min(lo.y));
            rect.max = Point2::new(rect.max.x.max(hi.x), rect.max.y.max(hi.y));
        }
        if !self.interior.contains_rect(&rect, -1e-9) {
            return None;
        }
        if self.clear.iter().any(|z| z.overlaps(&rect, 1e-9)) {
            return None;
        }
        let support = match mode {
            Mode::On(s) => Some(s),
            _ => None,
        };
        if mode != Mode::Flat {
            for (k, p) in self.placed.iter().enumerate() {
                if p.flat || Some(k) == support || chair_tucks(model.category, p.category) {
                    continue;
                }
                if p.rect.overlaps(&rect, 1e-9) {
                    return None;
                }
            }
        }
        if mode == Mode::Floor {
            let mut g = self.grid.clone();
            g.mark(&rect);
            if !g.connected() {
                return None;
            }
            self.grid = g;
        }
        let id = self
            .scene
            .add_instance(model.category, Some(self.room), pos, yaw);
        for p in &model.parts {
            self.scene
                .add_primitive(id, p.kind, p.shape, iso * p.pose, p.material);
        }
        self.placed.push(Placed {
            category: model.category,
            rect,
            flat: mode == Mode::Flat,
            position: pos,
            yaw,
            size: model.size(),
            top: model.top(),
        });
        Some(self.placed.len() - 1)
    }

    /// Range of footprint-centre coordinates along `side` for an object `width` wide.
    fn along_range(&self, side: Side, width: f64) -> (f64, f64) {
        let r = &self.interior;
        if side.runs_along_y() {
            (r.min.y + width / 2.0, r.max.y - width / 2.0)
        } else {
            (r.min.x + width / 2.0, r.max.x - width / 2.0)
        }
    }

    /// Footprint centre of an object `depth` deep with its back to `side` at `along`.
    fn wall_pos(&self, side: Side, depth: f64, along: f64) -> Point2<f64> {
        let r = &self.interior;
        let off = WALL_GAP + depth / 2.0;
        match side {
            Side::West => Point2::new(r.min.x + off, along),
            Side::East => Point2::new(r.max.x - off, along),
            Side::South => Point2::new(along, r.min.y + off),
            Side::North => Point2::new(along, r.max.y - off),
        }
    }

    fn try_wall_at(&mut self, model: &Model, side: Side, along: f64) -> Option<usize> {
        let (d, w) = model.size();
        let (lo, hi) = self.along_range(side, w);
        if hi < lo {
            return None;
        }
        let pos = self.wall_pos(side, d, along.clamp(lo, hi));
        self.try_place(model, pos, side.yaw(), Mode::Floor)
    }

    /// Back to a wall from `sides`, at random positions (corners favoured).
    fn place_wall(
        &mut self,
        model: &Model,
        sides: &[Side],
        attempts: usize,
    ) -> Option<(usize, Side)> {
        if sides.is_empty() {
            return None;
        }
        let (_, w) = model.size();
        for _ in 0..attempts {
            let side = sides[self.rng.below(sides.len())];
            let (lo, hi) = self.along_range(side, w);
            if hi < lo {
                continue;
            }
            let along = match self.rng.below(5) {
                0 => lo,
                1 => hi,
                2 => 0.5 * (lo + hi),
                _ => self.rng.range(lo, hi),
            };
            if let Some(k) = self.try_wall_at(model, side, along) {
                return Some((k, side));
            }
        }
        None
    }

    /// In a room corner, facing into the room.
    fn place_corner(&mut self, model: &Model) -> Option<usize> {
        let mut order = [0usize, 1, 2, 3];
        self.rng.shuffle(&mut order);
        for c in order {
            let side = [Side::West, Side::East, Side::South, Side::North][c];
            let (d, w) = model.size();
            let (lo, hi) = self.along_range(side, w);
            if hi < lo {
                continue;
            }
            let along = if self.rng.chance(0.5) {
                lo + 0.02
            } else {
                hi - 0.02
            };
            let pos = self.wall_pos(side, d + 0.02, along);
            if let Some(k) = self.try_place(model, pos, side.yaw(), Mode::Floor) {
                return Some(k);
            }
        }
        None
    }

    /// Sides ordered with door-free walls first (shuffled within each group).
    fn sides_by_doors(&mut self) -> Vec<Side> {
        let mut sides = SIDES.to_vec();
        self.rng.shuffle(&mut sides);
        let r = self.interior;
        let touches = |s: Side, z: &Rect| match s {
            Side::West => z.min.x < r.min.x + 0.5,
            Side::East => z.max.x > r.max.x - 0.5,
            Side::South => z.min.y < r.min.y + 0.5,
            Side::North => z.max.y > r.max.y - 0.5,
        };
        let zones: Vec<Rect> = self
            .clear
            .iter()
            .filter(|z| z.overlaps(&r, 0.0))
            .copied()
            .collect();
        sides.sort_by_key(|s| zones.iter().filter(|z| touches(*s, z)).count());
        sides
    }

    /// A plant in a corner (or against a wall when no corner is free).
    fn add_plant(&mut self) -> Option<usize> {
        let m = f::plant(&mut self.rng, self.mats, 1.0, 0.0);
        self.place_corner(&m)
            .or_else(|| self.place_wall(&m, &SIDES, 6).map(|x| x.0))
    }

    fn add_floor_lamp(&mut self) -> Option<usize> {
        let m = f::lamp(&mut self.rng, self.mats, true, 0.0);
        self.place_corner(&m)
    }

    /// A small object on top of placed object `support`, facing its yaw.
    fn place_on(&mut self, model: &Model, support: usize, forward_offset: f64) -> Option<usize> {
        let s = self.placed[support].clone();
        let dir = Vector2::new(s.yaw.cos(), s.yaw.sin());
        self.try_place(
            model,
            s.position + dir * forward_offset,
            s.yaw,
            Mode::On(support),
        )
    }

    /// Chairs around the table `table`, facing it; each is optional.
    fn chairs_around(&mut self, table: usize, max: usize) -> usize {
        let t = self.placed[table].clone();
        let (tx, ty) = (t.rect.w(), t.rect.h());
        let c = t.rect.center();
        // (position on the table edge, outward direction)
        let mut slots: Vec<(Point2<f64>, Vector2<f64>)> = Vec::new();
        let (long, long_is_x) = if tx >= ty { (tx, true) } else { (ty, false) };
        let per_side = ((long / 0.62).floor() as usize).clamp(1, 3);
        for k in 0..per_side {
            let a = -long / 2.0 + long * (k as f64 + 0.5) / per_side as f64;
            for s in [-1.0, 1.0] {
                if long_is_x {
                    slots.push((
                        Point2::new(c.x + a, c.y + s * ty / 2.0),
                        Vector2::new(0.0, s),
                    ));
                } else {
                    slots.push((
                        Point2::new(c.x + s * tx / 2.0, c.y + a),
                        Vector2::new(s, 0.0),
                    ));
                }
            }
        }
        for s in [-1.0, 1.0] {
            if long_is_x {
                slots.push((Point2::new(c.x + s * tx / 2.0, c.y), Vector2::new(s, 0.0)));
            } else {
                slots.push((Point2::new(c.x, c.y + s * ty / 2.0), Vector2::new(0.0, s)));
            }
        }
        let mut placed = 0;
        for (edge, out) in slots {
            if placed >= max {
                break;
            }
            let chair = f::chair(&mut self.rng, self.mats);
            let (d, _) = chair.size();
            let yaw = (-out.y).atan2(-out.x) + self.rng.range(-0.15, 0.15);
            for tuck in [0.15, 0.08, 0.0, -0.08] {
                let pos = edge + out * (d / 2.0 - tuck);
                if self.try_place(&chair, pos, yaw, Mode::Floor).is_some() {
                    placed += 1;
                    break;
                }
            }
        }
        placed
    }

    /// Desk against a wall with a chair in front and optionally a monitor on it.
    fn desk_set(&mut self, monitor: bool) -> Option<usize> {
        let desk = f::desk(&mut self.rng, self.mats);
        let sides = self.sides_by_doors();
        let (k, _) = self.place_wall(&desk, &sides, 20)?;
        let d = self.placed[k].clone();
        let dir = Vector2::new(d.yaw.cos(), d.yaw.sin());
        if monitor {
            let sw = self.rng.range(0.45, 0.7);
            let cz = d.top + self.rng.range(0.25, 0.35);
            let m = f::tv_monitor(&mut self.rng, self.mats, sw, d.top, cz);
            let (md, _) = m.size();
            let off = -d.size.0 / 2.0 + md / 2.0 + 0.04;
            self.place_on(&m, k, off);
        }
        let chair = f::chair(&mut self.rng, self.mats);
        let (cd, _) = chair.size();
        let yaw = d.yaw + PI + self.rng.range(-0.2, 0.2);
        for tuck in [0.12, 0.05, -0.05, -0.15] {
            let pos = d.position + dir * (d.size.0 / 2.0 + cd / 2.0 - tuck);
            if self.try_place(&chair, pos, yaw, Mode::Floor).is_some() {
                break;
            }
        }
        Some(k)
    }

    fn optional_wall(&mut self, category: Category, p: f64) {
        if self.rng.chance(p) {
            let m = match category {
                Category::Shelf => f::shelf(&mut self.rng, self.mats),
                _ => f::cabinet_like(&mut self.rng, self.mats, category),
            };
            self.place_wall(&m, &SIDES, 12);
        }
    }

    fn plants(&mut self, probabilities: &[f64]) {
        for &p in probabilities {
            if self.rng.chance(p) {
                self.add_plant();
            }
        }
    }

    fn bedroom(&mut self) -> bool {
        let sides = self.sides_by_doors();
        let mut bed_at = None;
        let wide = self.rng.range(1.4, 2.0);
        'outer: for width in [wide, 1.4, 0.9] {
            let bed = f::bed(&mut self.rng, self.mats, width);
            let (_, w) = bed.size();
            for &side in &sides {
                let (lo, hi) = self.along_range(side, w);
                let mid = 0.5 * (lo + hi);
                let jitter = self.rng.range(-0.3, 0.3);
                for along in [mid + jitter, mid, lo, hi] {
                    if let Some(k) = self.try_wall_at(&bed, side, along) {
                        bed_at = Some((k, side));
                        break 'outer;
                    }
                }
            }
            if let Some(found) = self.place_wall(&bed, &sides, 20) {
                bed_at = Some(found);
                break;
            }
        }
        let Some((bed, side)) = bed_at else {
            return false;
        };
        let b = self.placed[bed].clone();
        let along_bed = if side.runs_along_y() {
            b.position.y
        } else {
            b.position.x
        };
        for s in [-1.0, 1.0] {
            if !self.rng.chance(0.8) {
                continue;
            }
            let ns = f::cabinet_like(&mut self.rng, self.mats, Category::Nightstand);
            let (_, nw) = ns.size();
            let along = along_bed + s * (b.size.1 / 2.0 + nw / 2.0 + 0.03);
            let (lo, hi) = self.along_range(side, nw);
            if along < lo || along > hi {
                continue;
            }
            if let Some(k) = self.try_wall_at(&ns, side, along) {
                if self.rng.chance(0.5) {
                    let top = self.placed[k].top;
                    let lamp = f::lamp(&mut self.rng, self.mats, false, top);
                    self.place_on(&lamp, k, 0.0);
                } else if self.rng.chance(0.3) {
                    let top = self.placed[k].top;
                    let p = f::plant(&mut self.rng, self.mats, 0.35, top);
                    self.place_on(&p, k, 0.0);
                }
            }
        }
        if self.rng.chance(0.85) {
            let w = f::cabinet_like(&mut self.rng, self.mats, Category::Wardrobe);
            let others: Vec<Side> = SIDES.iter().copied().filter(|s| *s != side).collect();
            self.place_wall(&w, &others, 16);
        }
        if self.rng.chance(0.3) {
            let monitor = self.rng.chance(0.5);
            self.desk_set(monitor);
        }
        if self.rng.chance(0.35) {
            // A rug at the foot of the bed.
            let dir = Vector2::new(b.yaw.cos(), b.yaw.sin());
            let rd = self.rng.range(0.6, 1.0);
            let rw = self.rng.range(1.2, 2.0);
            let rug = f::rug(&mut self.rng, self.mats, rd, rw);
            let pos = b.position + dir * (b.size.0 / 2.0 + rd / 2.0 + 0.05);
            self.try_place(&rug, pos, b.yaw, Mode::Flat);
        }
        self.optional_wall(Category::Shelf, 0.25);
        self.plants(&[0.5, 0.2]);
        if self.rng.chance(0.3) {
            self.add_floor_lamp();
        }
        true
    }

    fn bathroom(&mut self) -> bool {
        let sides = SIDES.to_vec();
        // Tub first: it needs the longest free stretch of wall.
        if self.rng.chance(0.75) {
            let len = self.rng.range(1.5, 1.7);
            for length in [len, 1.4] {
                let tub = f::bathtub(&mut self.rng, self.mats, length);
                let (_, w) = tub.size();
                let mut done = false;
                for &side in &sides {
                    let (lo, hi) = self.along_range(side, w);
                    if hi < lo {
                        continue;
                    }
                    for along in [lo, hi] {
                        if self.try_wall_at(&tub, side, along).is_some() {
                            done = true;
                            break;
                        }
                    }
                    if done {
                        break;
                    }
                }
                if done || self.place_wall(&tub, &sides, 8).is_some() {
                    break;
                }
            }
        }
        let toilet = f::toilet(&mut self.rng, self.mats);
        if self.place_wall(&toilet, &sides, 40).is_none() {
            return false;
        }
        let sink = f::bathroom_sink(&mut self.rng, self.mats);
        self.place_wall(&sink, &sides, 20);
        self.optional_wall(Category::Cabinet, 0.5);
        self.plants(&[0.3]);
        true
    }

    fn living_room(&mut self) {
        let sides = self.sides_by_doors();
        let seats = if self.interior.w().min(self.interior.h()) > 3.4 && self.rng.chance(0.6) {
            3
        } else {
            2
        };
        let mut sofa = None;
        for n in [seats, 2] {
            let m = f::sofa(&mut self.rng, self.mats, n);
            if let Some(found) = self.place_wall(&m, &sides, 24) {
                sofa = Some(found);
                break;
            }
        }
        if let Some((k, side)) = sofa {
            let s = self.placed[k].clone();
            let along = if side.runs_along_y() {
                s.position.y
            } else {
                s.position.x
            };
            let stand = f::cabinet_like(&mut self.rng, self.mats, Category::TvStand);
            let opp = side.opposite();
            let placed_stand = self
                .try_wall_at(&stand, opp, along)
                .or_else(|| self.place_wall(&stand, &[opp], 10).map(|x| x.0))
                .or_else(|| {
                    // Never on the sofa's own wall: the screen must face the sofa.
                    let others: Vec<Side> = SIDES.iter().copied().filter(|s| *s != side).collect();
                    self.place_wall(&stand, &others, 16).map(|x| x.0)
                });
            if let Some(st) = placed_stand {
                let sd = self.placed[st].clone();
                let sw = self.rng.range(0.8, 1.4).min(sd.size.1);
                let cz = self.rng.range(0.9, 1.2);
                let tv = f::tv_monitor(&mut self.rng, self.mats, sw, sd.top, cz);
                self.place_on(&tv, st, 0.0);
            }
            // Coffee table in front of the sofa, a rug under it.
            let dir = Vector2::new(s.yaw.cos(), s.yaw.sin());
            let cd = self.rng.range(0.45, 0.65);
            let cw = self.rng.range(0.8, 1.2).min(s.size.1);
            let ch = self.rng.range(0.38, 0.46);
            let ct = f::table(&mut self.rng, self.mats, cd, cw, ch);
            let gap = self.rng.range(0.35, 0.5);
            let pos = s.position + dir * (s.size.0 / 2.0 + gap + ct.size().0 / 2.0);
            let table = self.try_place(&ct, pos, s.yaw, Mode::Floor);
            if let Some(t) = table {
                if self.rng.chance(0.6) {
                    let rd = ct.size().0 + self.rng.range(0.6, 1.0);
                    let rw = ct.size().1 + self.rng.range(0.6, 1.2);
                    let rug = f::rug(&mut self.rng, self.mats, rd, rw);
                    let p = self.placed[t].position;
                    self.try_place(&rug, p, s.yaw, Mode::Flat);
                }
                if self.rng.chance(0.5) {
                    // Armchair beside the coffee table, facing it.
                    let chair = f::chair(&mut self.rng, self.mats);
                    let (d, _) = chair.size();
                    let side_dir =
                        Vector2::new(-dir.y, dir.x) * if self.rng.chance(0.5) { 1.0 } else { -1.0 };
                    let tp = self.placed[t].position;
                    let pos = tp + side_dir * (cw / 2.0 + 0.35 + d / 2.0);
                    let yaw = (-side_dir.y).atan2(-side_dir.x) + self.rng.range(-0.15, 0.15);
                    self.try_place(&chair, pos, yaw, Mode::Floor);
                }
            }
        } else {
            let stand = f::cabinet_like(&mut self.rng, self.mats, Category::TvStand);
            if let Some((st, _)) = self.place_wall(&stand, &SIDES, 16) {
                let sd = self.placed[st].clone();
                let sw = self.rng.range(0.8, 1.4).min(sd.size.1);
                let tv = f::tv_monitor(&mut self.rng, self.mats, sw, sd.top, 1.0);
                self.place_on(&tv, st, 0.0);
            }
        }
        if self.rng.chance(0.6) {
            self.add_floor_lamp();
        }
        self.optional_wall(Category::Shelf, 0.6);
        self.optional_wall(Category::Cabinet, 0.3);
        self.plants(&[0.75, 0.45, 0.2]);
    }

    fn kitchen(&mut self) {
        let body = match self.rng.below(3) {
            0 => self.mats.make(Texture::Wood, palette::wood(&mut self.rng)),
            _ => self
                .mats
                .make(Texture::Plastic, palette::plastic(&mut self.rng)),
        };
        let top = self
            .mats
            .make(Texture::Ceramic, palette::tile(&mut self.rng));
        #[derive(Clone, Copy, PartialEq)]
        enum Item {
            Fridge,
            Counter,
            Sink,
            Stove,
        }
        let mut queue = vec![
            Item::Fridge,
            Item::Counter,
            Item::Sink,
            Item::Counter,
            Item::Stove,
            Item::Counter,
            Item::Counter,
        ];
        if self.rng.chance(0.5) {
            queue.reverse();
        }
        let mut sides = self.sides_by_doors();
        sides.truncate(2);
        for side in sides {
            if queue.is_empty() {
                break;
            }
            let (edge_lo, edge_hi) = self.along_range(side, 0.0);
            let mut cursor = edge_lo + 0.01;
            let mut left = Vec::new();
            for item in queue.drain(..) {
                let model = match item {
                    Item::Fridge => f::refrigerator(&mut self.rng, self.mats),
                    Item::Counter => {
                        let w = self.rng.range(0.6, 1.2);
                        f::counter(&mut self.rng, self.mats, w, body, top)
                    }
                    Item::Sink => {
                        let w = self.rng.range(0.8, 1.0);
                        f::kitchen_sink(&mut self.rng, self.mats, w, body, top)
                    }
                    Item::Stove => f::stove(&mut self.rng, self.mats),
                };
                let (_, w) = model.size();
                let mut ok = false;
                while cursor + w <= edge_hi {
                    let along = cursor + w / 2.0;
                    if self.try_wall_at(&model, side, along).is_some() {
                        cursor = along + w / 2.0 + 0.005;
                        ok = true;
                        break;
                    }
                    cursor += 0.1;
                }
                if !ok && item != Item::Counter {
                    left.push(item);
                }
            }
            queue = left;
        }
        if self.rng.chance(0.7) {
            let d = self.rng.range(0.7, 0.9);
            let w = self.rng.range(0.7, 1.3);
            let h = self.rng.range(0.72, 0.76);
            let t = f::table(&mut self.rng, self.mats, d, w, h);
            if let Some(k) = self.place_center(&t) {
                let max = 2 + self.rng.below(3);
                self.chairs_around(k, max);
            }
        }
        self.plants(&[0.3]);
    }

    /// Near the middle of the room, long side along the room's long side.
    fn place_center(&mut self, model: &Model) -> Option<usize> {
        let c = self.interior.center();
        let (d, w) = model.size();
        let room_long_x = self.interior.w() >= self.interior.h();
        let yaw = if (w >= d) == room_long_x {
            FRAC_PI_2
        } else {
            0.0
        };
        for k in 0..10 {
            let spread = 0.1 * k as f64;
            let pos = Point2::new(
                c.x + self.rng.range(-spread, spread),
                c.y + self.rng.range(-spread, spread),
            );
            if let Some(i) = self.try_place(model, pos, yaw, Mode::Floor) {
                return Some(i);
            }
        }
        None
    }

    fn dining_room(&mut self) {
        let r = self.interior;
        let long = (r.w().max(r.h()) - 2.0).clamp(0.9, 2.0);
        let len = self.rng.range(1.0, long.max(1.01));
        let d = self.rng.range(0.8, 1.0);
        let h = self.rng.range(0.72, 0.76);
        for scale in [1.0f64, 0.8, 0.65] {
            let t = f::table(
                &mut self.rng,
                self.mats,
                d * scale.max(0.85),
                len * scale,
                h,
            );
            if let Some(k) = self.place_center(&t) {
                let max = 4 + self.rng.below(3);
                self.chairs_around(k, max);
                break;
            }
        }
        self.optional_wall(Category::Cabinet, 0.5);
        self.optional_wall(Category::Shelf, 0.3);
        self.plants(&[0.6, 0.3]);
        if self.rng.chance(0.2) {
            self.add_floor_lamp();
        }
    }

    fn office(&mut self) -> bool {
        if self.desk_set(true).is_none() {
            return false;
        }
        self.optional_wall(Category::Shelf, 0.7);
        self.optional_wall(Category::Cabinet, 0.4);
        self.plants(&[0.6]);
        if self.rng.chance(0.3) {
            self.add_floor_lamp();
        }
        true
    }

    /// Storage along the walls; the middle stays free (a closet is walked into).
    fn closet(&mut self) {
        self.optional_wall(Category::Shelf, 0.6);
        self.optional_wall(Category::Cabinet, 0.3);
    }

    fn corridor(&mut self) {
        self.plants(&[0.4]);
        if self.interior.w().min(self.interior.h()) > 1.8 {
            self.optional_wall(Category::Shelf, 0.3);
        }
    }
}

/// Furnishes every room; rooms whose defining furniture does not fit change kind (a bedroom
/// without room for a bed becomes an office, and so on) so the kind always matches the contents.
/// Returns a scene holding only the furniture (instance ids start at 1).
pub(crate) fn furnish(
    seed: u64,
    rooms: &mut [Room],
    doorways: &[Doorway],
    mats: &mut Mats,
) -> Scene {
    furnish_with(seed, rooms, doorways, mats, HALF_PASSAGE)
}

/// [`furnish`] keeping passages at least `2 · half_passage` wide.
pub(crate) fn furnish_with(
    seed: u64,
    rooms: &mut [Room],
    doorways: &[Doorway],
    mats: &mut Mats,
    half_passage: f64,
) -> Scene {
    let mut scene = Scene::new(Point2::origin(), Point2::origin(), 0.0);
    for (i, room) in rooms.iter_mut().enumerate() {
        let interior = Rect {
            min: room.min,
            max: room.max,
        };
        let mut approach = Vec::new();
        let mut clear = Vec::new();
        for d in doorways.iter().filter(|d| d.rooms.contains(&i)) {
            let (lo, hi) = d.clearance_zone();
            clear.push(Rect { min: lo, max: hi });
            // Just inside the passage the free-space grid keeps (0.45 m for the first
            // generator's 0.3 m half passage).
            let inset = WALL_THICKNESS / 2.0 + (half_passage + 0.1);
            let p = if d.normal_along_x {
                let s = if interior.center().x > d.center.x {
                    1.0
                } else {
                    -1.0
                };
                Point2::new(d.center.x + s * inset, d.center.y)
            } else {
                let s = if interior.center().y > d.center.y {
                    1.0
                } else {
                    -1.0
                };
                Point2::new(d.center.x, d.center.y + s * inset)
            };
            approach.push(p);
        }
        let grid = Grid::new(&interior, &approach, half_passage);
        let mut kind = room.kind;
        // Each try starts from the same empty room so a failed kind leaves nothing behind.
        let start_prims = scene.primitives.len();
        let start_insts = scene.instances.len();
        for attempt in 0..3 {
            scene.primitives.truncate(start_prims);
            scene.instances.truncate(start_insts);
            let mut ctx = Ctx {
                scene: &mut scene,
                mats,
                rng: SimRng::stream(seed, &format!("house/room/{i}/{attempt}")),
                room: i,
                interior,
                clear: clear.clone(),
                placed: Vec::new(),
                grid: grid.clone(),
            };
            let ok = match kind {
                RoomKind::Bedroom => ctx.bedroom(),
                RoomKind::Bathroom => ctx.bathroom(),
                RoomKind::Office => ctx.office(),
                RoomKind::LivingRoom => {
                    ctx.living_room();
                    true
                }
                RoomKind::Kitchen => {
                    ctx.kitchen();
                    true
                }
                RoomKind::DiningRoom => {
                    ctx.dining_room();
                    true
                }
                RoomKind::Corridor => {
                    ctx.corridor();
                    true
                }
                RoomKind::Closet => {
                    ctx.closet();
                    true
                }
            };
            if ok {
                break;
            }
            kind = match kind {
                RoomKind::Bedroom => RoomKind::Office,
                _ => RoomKind::Corridor,
            };
        }
        room.kind = kind;
    }
    scene
}
