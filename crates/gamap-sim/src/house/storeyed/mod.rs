//! The second house generator: multi-storey houses shaped like HM3D's homes, built to run on
//! the scene-file path (baked into a [`MeshScene`], rendered by the textured mesh renderer,
//! walked on a Recast navmesh built with habitat's settings).
//!
//! [`generate_storeyed_house`] turns a seed into a [`StoreyedHouse`]: 1-3 storeys (median 2)
//! over one footprint, joined by straight flights in a stair hall along a long exterior wall
//! (risers at most [`layout::MAX_RISER`], under the navmesh's 0.2 m climb; goings 0.25-0.28 m,
//! about 34°, under its 45° slope); per storey 2-7 cells of its own subdivision (plus the hall
//! and the closets carved out of bedrooms), grouped into rooms with L-shapes and open plans; doorways 0.8-1.4 m wide; furniture by room kind
//! (the first generator's models and placement), then clutter (boxes on floors and surfaces)
//! that occludes. The top storey may leave a cell out (a roof below). The first generator
//! ([`super::generate_house`]) is untouched: its splits and results stay byte-identical.
//!
//! Frames: world Z up, metres; storey `s` has its floor top at `s · storey_height`.

mod build;
mod clutter;
mod layout;

#[cfg(test)]
mod tests;

use std::fmt::Write as _;

use nalgebra::{Isometry3, Point2, Point3, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use super::floorplan::{Rect, WALL_THICKNESS};
use super::furniture::Mats;
use super::{Doorway, Room, RoomKind};
use crate::render::{BakeParams, bake_scene};
use crate::scene::{InstanceId, MeshScene, Scene};
use gamap_task::rng::{SimRng, derive_seed};
use gamap_task::task::Category;

pub use layout::{MAX_RISER, SLAB};

/// Version of this generator's output; bump whenever the same seed would give another house.
pub const STOREYED_GENERATOR_VERSION: u32 = 1;

/// Half the narrowest passage furniture leaves: habitat's navmesh keeps about 0.22 m from
/// obstacles (REFERENCE.md), so 0.4 leaves a walkable strip of about 0.36 m between two pieces
/// (the first generator's 0.3, made for a 0.18 m grid, would leave 0.16 m).
const HALF_PASSAGE: f64 = 0.4;

/// One storey: where its floor is and how high its rooms are.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Storey {
    /// 0 for the ground floor.
    pub index: usize,
    /// World Z of the floor's top.
    pub floor_z: f64,
    /// Clear height from floor to ceiling.
    pub ceiling_height: f64,
}

/// A room of some storey: its kind and the interior rectangles (inside the walls) it is made
/// of — one for a rectangular room, more for an L-shaped one.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StoreyRoom {
    /// Position in `StoreyedHouse::rooms` (the mesh's region id).
    pub index: usize,
    /// The storey it is on.
    pub storey: usize,
    /// What it is.
    pub kind: RoomKind,
    /// Interior rectangles `[min, max]`, world XY; pieces of one room touch without a wall.
    pub pieces: Vec<[Point2<f64>; 2]>,
}

impl StoreyRoom {
    /// Interior area in m² (pieces do not overlap).
    pub fn area(&self) -> f64 {
        self.pieces
            .iter()
            .map(|[a, b]| (b.x - a.x) * (b.y - a.y))
            .sum()
    }
}

/// A doorway of some storey (`doorway.rooms` are indices into `StoreyedHouse::rooms`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StoreyDoorway {
    /// The storey it is on.
    pub storey: usize,
    /// The opening.
    pub doorway: Doorway,
}

/// A straight flight of stairs from storey `from_storey` to the next.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Stair {
    /// The storey at its foot.
    pub from_storey: usize,
    /// Centre of the foot of the flight, on the lower floor (world).
    pub foot: Point3<f64>,
    /// Centre of the head of the flight, on the upper floor (world).
    pub head: Point3<f64>,
    /// Clear width between the wall and the open side, metres.
    pub width: f64,
    /// Risers, the last one onto the upper floor.
    pub risers: usize,
    /// Height of each riser, metres.
    pub riser: f64,
    /// Depth of each tread, metres.
    pub going: f64,
}

/// A generated multi-storey house.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StoreyedHouse {
    /// The seed it was generated from.
    pub seed: u64,
    /// Storeys, bottom first.
    pub storeys: Vec<Storey>,
    /// Rooms of every storey, `rooms[i].index == i`.
    pub rooms: Vec<StoreyRoom>,
    /// Doorways of every storey.
    pub doorways: Vec<StoreyDoorway>,
    /// Flights, bottom first.
    pub stairs: Vec<Stair>,
    /// Structure, stairs, furniture and clutter as labelled primitives.
    pub scene: Scene,
}

/// The scene id episodes call a multi-storey house by.
pub fn storeyed_scene_id(seed: u64) -> String {
    format!("gamap/storeyed-{seed}")
}

/// The seed of a multi-storey house's scene id, `None` for other scenes.
pub fn storeyed_seed(scene_id: &str) -> Option<u64> {
    scene_id.strip_prefix("gamap/storeyed-")?.parse().ok()
}

/// Generates the multi-storey house for `seed`. Deterministic: the same seed gives an
/// identical house.
pub fn generate_storeyed_house(seed: u64) -> StoreyedHouse {
    let layout = layout::make_layout(seed);
    let mut rng = SimRng::stream(seed, "storeyed/structure");
    let door_height = (rng.range(2.0, 2.1) * 100.0).round() / 100.0;
    let h = WALL_THICKNESS / 2.0;
    let o = layout.outer;
    let mut scene = Scene::new(
        Point2::new(o.min.x - h, o.min.y - h),
        Point2::new(o.max.x + h, o.max.y + h),
        layout.ceiling_height,
    );
    let mut mats = Mats::new(derive_seed(seed, "storeyed/materials"));

    // Global room numbering: storey by storey, each storey's rooms in order.
    let mut room_base = Vec::new();
    let mut n_rooms = 0;
    for plan in &layout.storeys {
        room_base.push(n_rooms);
        n_rooms += plan.kinds.len();
    }
    let mut kinds: Vec<Vec<RoomKind>> = layout.storeys.iter().map(|p| p.kinds.clone()).collect();

    // Furniture first (it may change a room's kind when its furniture does not fit), one
    // storey at a time in the storey's own frame, then lifted onto its floor.
    let mut furniture = Vec::new();
    for (s, plan) in layout.storeys.iter().enumerate() {
        let mut pieces: Vec<Room> = plan
            .cells
            .iter()
            .enumerate()
            .map(|(c, cell)| {
                let inner = cell.inset(WALL_THICKNESS / 2.0);
                let room = plan.room_of_cell[c];
                let main = plan.main_cell(room) == c && plan.hall != Some(c);
                Room {
                    index: c,
                    kind: if main {
                        plan.kinds[room]
                    } else {
                        RoomKind::Corridor
                    },
                    min: inner.min,
                    max: inner.max,
                }
            })
            .collect();
        let keep_clear = build::furnishing_doorways(&layout, plan);
        let storey_seed = derive_seed(seed, &format!("storeyed/furniture/{s}"));
        let mut local = super::placement::furnish_with(
            storey_seed,
            &mut pieces,
            &keep_clear,
            &mut mats,
            HALF_PASSAGE,
        );
        for (c, piece) in pieces.iter().enumerate() {
            let room = plan.room_of_cell[c];
            if plan.main_cell(room) == c && plan.hall != Some(c) {
                kinds[s][room] = piece.kind;
            }
        }
        let mut crng = SimRng::stream(seed, &format!("storeyed/clutter/{s}"));
        clutter::add_clutter(
            &mut crng,
            &mut local,
            plan,
            &keep_clear,
            HALF_PASSAGE,
            &mut mats,
        );
        furniture.push(local);
    }

    let rooms: Vec<StoreyRoom> = layout
        .storeys
        .iter()
        .enumerate()
        .flat_map(|(s, plan)| {
            let kinds = &kinds[s];
            let base = room_base[s];
            (0..plan.kinds.len()).map(move |r| StoreyRoom {
                index: base + r,
                storey: s,
                kind: kinds[r],
                pieces: plan
                    .cells
                    .iter()
                    .zip(&plan.room_of_cell)
                    .filter(|(_, rr)| **rr == r)
                    .map(|(cell, _)| {
                        let i = cell.inset(WALL_THICKNESS / 2.0);
                        [i.min, i.max]
                    })
                    .collect(),
            })
        })
        .collect();

    let stairs = build::build_structure(
        &mut rng,
        &mut scene,
        &layout,
        &room_base,
        &kinds,
        door_height,
        &mut mats,
    );
    for (s, local) in furniture.into_iter().enumerate() {
        let lift = Translation3::new(0.0, 0.0, layout.storey_height * s as f64);
        let offset = scene.instances.len() as u16;
        for inst in local.instances {
            let room = inst
                .room
                .map(|c| room_base[s] + layout.storeys[s].room_of_cell[c]);
            scene.add_instance(inst.category, room, inst.position, inst.yaw);
        }
        for p in local.primitives {
            let id = InstanceId(p.instance.0 + offset);
            scene.add_primitive(id, p.part, p.shape, lift * p.pose, p.material);
        }
    }

    let doorways = layout
        .storeys
        .iter()
        .enumerate()
        .flat_map(|(s, plan)| {
            let base = room_base[s];
            plan.doors.iter().map(move |d| {
                let [a, b] = d.rooms.map(|c| base + plan.room_of_cell[c]);
                StoreyDoorway {
                    storey: s,
                    doorway: Doorway {
                        rooms: [a.min(b), a.max(b)],
                        ..d.clone()
                    },
                }
            })
        })
        .collect();

    let mut house = StoreyedHouse {
        seed,
        storeys: (0..layout.storeys.len())
            .map(|s| Storey {
                index: s,
                floor_z: layout.storey_height * s as f64,
                ceiling_height: layout.ceiling_height,
            })
            .collect(),
        rooms,
        doorways,
        stairs,
        scene,
    };
    // Houses face every way, not only the canonical frame's.
    let quarter_turns = SimRng::stream(seed, "storeyed/turn").below(4);
    house.turn(quarter_turns, o.center());
    house
}

impl StoreyedHouse {
    /// Turns the whole house by `quarter_turns` × 90° about `centre` (an isometry, so every
    /// primitive keeps its shape).
    fn turn(&mut self, quarter_turns: usize, centre: Point2<f64>) {
        let k = quarter_turns % 4;
        if k == 0 {
            return;
        }
        let angle = std::f64::consts::FRAC_PI_2 * k as f64;
        let c = Vector3::new(centre.x, centre.y, 0.0);
        let iso = Isometry3::from_parts(
            Translation3::from(c),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), angle),
        ) * Isometry3::from_parts(Translation3::from(-c), UnitQuaternion::identity());
        let p2 = |p: Point2<f64>| (iso * Point3::new(p.x, p.y, 0.0)).xy();
        let rect = |r: [Point2<f64>; 2]| {
            let (a, b) = (p2(r[0]), p2(r[1]));
            [a.inf(&b), a.sup(&b)]
        };
        for prim in &mut self.scene.primitives {
            prim.pose = iso * prim.pose;
        }
        for inst in &mut self.scene.instances {
            inst.position = p2(inst.position);
            inst.yaw = gamap_task::geometry::wrap_angle(inst.yaw + angle);
        }
        let [bmin, bmax] = rect([self.scene.bounds_min, self.scene.bounds_max]);
        self.scene.bounds_min = bmin;
        self.scene.bounds_max = bmax;
        for room in &mut self.rooms {
            for piece in &mut room.pieces {
                *piece = rect(*piece);
            }
        }
        for d in &mut self.doorways {
            d.doorway.center = p2(d.doorway.center);
            if k % 2 == 1 {
                d.doorway.normal_along_x = !d.doorway.normal_along_x;
            }
        }
        for s in &mut self.stairs {
            s.foot = iso * s.foot;
            s.head = iso * s.head;
        }
    }

    /// The scene id episodes call this house by.
    pub fn scene_id(&self) -> String {
        storeyed_scene_id(self.seed)
    }

    /// Sum of the rooms' interior areas in m².
    pub fn floor_area(&self) -> f64 {
        self.rooms.iter().map(StoreyRoom::area).sum()
    }

    /// The storey whose floor band holds height `z` (a point on the stairs belongs to the
    /// storey below until it is within half a storey of the next floor).
    pub fn storey_at(&self, z: f64) -> usize {
        let h = self
            .storeys
            .get(1)
            .map_or(f64::INFINITY, |s| s.floor_z - self.storeys[0].floor_z);
        ((z / h + 0.5).floor().max(0.0) as usize).min(self.storeys.len() - 1)
    }

    /// Furniture, stairs and clutter (everything but walls, floors, ceilings and door frames).
    pub fn objects(&self) -> impl Iterator<Item = &crate::scene::Instance> {
        self.scene
            .instances
            .iter()
            .filter(|i| !i.category.is_structure())
    }

    /// The house as a scene file would give it: triangles with baked textures, instance ids
    /// per triangle, each object's category and room (region).
    pub fn mesh_scene(&self, params: &BakeParams) -> MeshScene {
        bake_scene(&self.scene, &format!("storeyed-{}", self.seed), params)
    }

    /// Human-readable description: storeys, stairs, and every room with its objects.
    pub fn summary(&self) -> String {
        let mut out = String::new();
        let _ = writeln!(
            out,
            "multi-storey house seed {} (generator v{}): {} storeys, {} rooms, {:.1} m², {} doorways, {} objects, {} primitives, ceiling {:.2} m",
            self.seed,
            STOREYED_GENERATOR_VERSION,
            self.storeys.len(),
            self.rooms.len(),
            self.floor_area(),
            self.doorways.len(),
            self.objects().count(),
            self.scene.primitives.len(),
            self.storeys[0].ceiling_height,
        );
        for s in &self.stairs {
            let _ = writeln!(
                out,
                "  stairs {} -> {}: {} risers of {:.3} m, going {:.2} m, {:.2} m wide, foot ({:.2}, {:.2}, {:.2}) head ({:.2}, {:.2}, {:.2})",
                s.from_storey,
                s.from_storey + 1,
                s.risers,
                s.riser,
                s.going,
                s.width,
                s.foot.x,
                s.foot.y,
                s.foot.z,
                s.head.x,
                s.head.y,
                s.head.z
            );
        }
        for room in &self.rooms {
            let mut counts: std::collections::BTreeMap<&str, usize> = Default::default();
            for inst in self.objects().filter(|i| i.room == Some(room.index)) {
                *counts.entry(inst.category.name()).or_default() += 1;
            }
            let list: Vec<String> = counts
                .iter()
                .map(|(n, c)| {
                    if *c > 1 {
                        format!("{c} x {n}")
                    } else {
                        n.to_string()
                    }
                })
                .collect();
            let _ = writeln!(
                out,
                "  storey {} room {} {}: {:.1} m² in {} piece(s): {}",
                room.storey,
                room.index,
                room.kind,
                room.area(),
                room.pieces.len(),
                if list.is_empty() {
                    "empty".to_string()
                } else {
                    list.join(", ")
                }
            );
        }
        out
    }

    /// Instances of a goal category, in id order.
    pub fn goal_instances(&self, category: Category) -> Vec<InstanceId> {
        self.scene.instances_of(category)
    }
}

/// Rectangle helpers the structure and clutter share.
pub(crate) fn rect_minus(r: &Rect, hole: &Rect) -> Vec<Rect> {
    let lo_x = hole.min.x.max(r.min.x);
    let hi_x = hole.max.x.min(r.max.x);
    let lo_y = hole.min.y.max(r.min.y);
    let hi_y = hole.max.y.min(r.max.y);
    if lo_x >= hi_x - 1e-9 || lo_y >= hi_y - 1e-9 {
        return vec![*r];
    }
    let mut out = Vec::new();
    let mut push = |a: Rect| {
        if a.w() > 1e-9 && a.h() > 1e-9 {
            out.push(a);
        }
    };
    push(Rect::new(r.min.x, r.min.y, r.max.x, lo_y));
    push(Rect::new(r.min.x, hi_y, r.max.x, r.max.y));
    push(Rect::new(r.min.x, lo_y, lo_x, hi_y));
    push(Rect::new(hi_x, lo_y, r.max.x, hi_y));
    out
}
