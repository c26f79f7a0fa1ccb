//! Procedural houses: floor plans, rooms, doorways and furniture made of named parts.
//!
//! [`generate_house`] turns a seed into a [`House`]: a rectangle split recursively into 4-9
//! rooms (sometimes with a corridor), joined by doorways along a spanning tree of the room
//! adjacency graph (plus a few extra doors), closed by exterior walls, and furnished by room
//! kind. Every object is a set of primitives labelled with [`PartKind`]s so part-level perception
//! has ground truth. Everything is drawn from [`SimRng`] sub-streams of the seed, so the same
//! seed always rebuilds the same house, bit for bit.
//!
//! Frames: world Z up, metres, floor top at `z = 0`. An object's front faces
//! `(cos yaw, sin yaw)`; `Instance::position` is the centre of its footprint.

mod floorplan;
mod furniture;
mod placement;
pub mod storeyed;
mod topdown;

#[cfg(test)]
mod tests;

use std::fmt;
use std::fmt::Write as _;
use std::str::FromStr;

use nalgebra::Point2;
use serde::{Deserialize, Serialize};

use crate::scene::Scene;
use gamap_task::rng::SimRng;
use gamap_task::task::Category;

pub use topdown::{TopDownMap, category_color, room_color};

/// Version of the generator's output; bump whenever the same seed would give a different house.
pub const HOUSE_GENERATOR_VERSION: u32 = 1;

/// A room-kind name that matches none of [`RoomKind::ALL`].
#[derive(Debug, Clone, thiserror::Error)]
#[error(
    "unknown room kind '{0}': use one of bedroom, living_room, kitchen, bathroom, dining_room, corridor, office, closet"
)]
pub struct UnknownRoomKind(String);

/// What a room is used for; decides its furniture and floor.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(into = "String", try_from = "String")]
pub enum RoomKind {
    /// Bed, nightstands, wardrobe.
    Bedroom,
    /// Sofa, TV, coffee table.
    LivingRoom,
    /// Counters, refrigerator, stove, sink.
    Kitchen,
    /// Toilet, sink, bathtub.
    Bathroom,
    /// Table with chairs.
    DiningRoom,
    /// Narrow hall joining rooms.
    Corridor,
    /// Desk, chair, monitor.
    Office,
    /// Walk-in storage off a bedroom or hall (multi-storey houses only).
    Closet,
}

impl RoomKind {
    /// Every value, in declaration order.
    pub const ALL: &'static [RoomKind] = &[
        RoomKind::Bedroom,
        RoomKind::LivingRoom,
        RoomKind::Kitchen,
        RoomKind::Bathroom,
        RoomKind::DiningRoom,
        RoomKind::Corridor,
        RoomKind::Office,
        RoomKind::Closet,
    ];

    /// The stable text name used in files and summaries.
    pub fn name(self) -> &'static str {
        match self {
            RoomKind::Bedroom => "bedroom",
            RoomKind::LivingRoom => "living_room",
            RoomKind::Kitchen => "kitchen",
            RoomKind::Bathroom => "bathroom",
            RoomKind::DiningRoom => "dining_room",
            RoomKind::Corridor => "corridor",
            RoomKind::Office => "office",
            RoomKind::Closet => "closet",
        }
    }
}

impl fmt::Display for RoomKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for RoomKind {
    type Err = UnknownRoomKind;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let wanted = s.trim().to_ascii_lowercase().replace([' ', '-'], "_");
        RoomKind::ALL
            .iter()
            .copied()
            .find(|k| k.name() == wanted)
            .ok_or_else(|| UnknownRoomKind(s.to_string()))
    }
}

impl From<RoomKind> for String {
    fn from(k: RoomKind) -> String {
        k.name().to_string()
    }
}

impl TryFrom<String> for RoomKind {
    type Error = UnknownRoomKind;
    fn try_from(s: String) -> Result<Self, Self::Error> {
        s.parse()
    }
}

/// One room: its kind and its interior rectangle (inside the walls), world XY metres.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Room {
    /// Position in `House::rooms`.
    pub index: usize,
    /// What the room is.
    pub kind: RoomKind,
    /// Lower-left corner of the interior.
    pub min: Point2<f64>,
    /// Upper-right corner of the interior.
    pub max: Point2<f64>,
}

impl Room {
    /// Interior area in m².
    pub fn area(&self) -> f64 {
        (self.max.x - self.min.x) * (self.max.y - self.min.y)
    }

    /// True when `p` lies inside the interior (boundary included).
    pub fn contains(&self, p: Point2<f64>) -> bool {
        p.x >= self.min.x && p.x <= self.max.x && p.y >= self.min.y && p.y <= self.max.y
    }
}

/// An opening in a wall between two rooms.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Doorway {
    /// The two rooms it joins (indices into `House::rooms`, smaller first).
    pub rooms: [usize; 2],
    /// Centre of the opening on the wall's centre line.
    pub center: Point2<f64>,
    /// Clear width of the opening in metres.
    pub width: f64,
    /// True when one walks through it along X (the wall runs along Y).
    pub normal_along_x: bool,
}

impl Doorway {
    /// Depth of the furniture-free zone on each side of a doorway, metres from the wall face.
    pub const CLEARANCE_DEPTH: f64 = 0.9;

    /// The furniture-free zone `(min, max)`: the opening's width, through the wall and
    /// [`Self::CLEARANCE_DEPTH`] into both rooms.
    pub fn clearance_zone(&self) -> (Point2<f64>, Point2<f64>) {
        let half_through = floorplan::WALL_THICKNESS / 2.0 + Self::CLEARANCE_DEPTH;
        let half_across = self.width / 2.0;
        let (hx, hy) = if self.normal_along_x {
            (half_through, half_across)
        } else {
            (half_across, half_through)
        };
        (
            Point2::new(self.center.x - hx, self.center.y - hy),
            Point2::new(self.center.x + hx, self.center.y + hy),
        )
    }
}

/// A generated house: rooms, doorways and the full scene.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct House {
    /// The seed it was generated from.
    pub seed: u64,
    /// Rooms, `rooms[i].index == i`.
    pub rooms: Vec<Room>,
    /// Doorways; together they connect every room to every other.
    pub doorways: Vec<Doorway>,
    /// Structure and furniture.
    pub scene: Scene,
}

/// Generates the house for `seed`. Deterministic: the same seed gives an identical house.
pub fn generate_house(seed: u64) -> House {
    let plan = floorplan::make_plan(seed);
    let mut rng = SimRng::stream(seed, "house/structure");
    let ceiling_height = (rng.range(2.5, 2.8) * 100.0).round() / 100.0;
    let door_height = (rng.range(2.0, 2.1) * 100.0).round() / 100.0;
    let (bmin, bmax) = plan.bounds();
    let mut scene = Scene::new(bmin, bmax, ceiling_height);
    let mut mats = furniture::Mats::new(seed);
    let mut rooms: Vec<Room> = plan
        .cells
        .iter()
        .zip(&plan.kinds)
        .enumerate()
        .map(|(index, (cell, kind))| {
            let inner = cell.inset(floorplan::WALL_THICKNESS / 2.0);
            Room {
                index,
                kind: *kind,
                min: inner.min,
                max: inner.max,
            }
        })
        .collect();
    // Furniture first fixes the final room kinds (a bedroom too small for a bed becomes an
    // office), then structure picks floors by kind.
    let furniture_scene = placement::furnish(seed, &mut rooms, &plan.doorways, &mut mats);
    floorplan::build_structure(&mut rng, &mut scene, &plan, &rooms, door_height, &mut mats);
    // Append furniture after structure, renumbering its instance ids.
    let offset = scene.instances.len() as u16;
    for inst in furniture_scene.instances {
        scene.add_instance(inst.category, inst.room, inst.position, inst.yaw);
    }
    for p in furniture_scene.primitives {
        let id = crate::scene::InstanceId(p.instance.0 + offset);
        scene.add_primitive(id, p.part, p.shape, p.pose, p.material);
    }
    House {
        seed,
        rooms,
        doorways: plan.doorways,
        scene,
    }
}

impl House {
    /// The room whose interior contains `p`, if any (walls and door openings belong to none).
    pub fn room_at(&self, p: Point2<f64>) -> Option<usize> {
        self.rooms.iter().position(|r| r.contains(p))
    }

    /// Sum of the rooms' interior areas in m².
    pub fn floor_area(&self) -> f64 {
        self.rooms.iter().map(Room::area).sum()
    }

    /// Furniture instances (everything that is not walls, floors, ceilings or door frames).
    pub fn objects(&self) -> impl Iterator<Item = &crate::scene::Instance> {
        self.scene
            .instances
            .iter()
            .filter(|i| !i.category.is_structure())
    }

    /// Human-readable description: every room with its size and the objects in it.
    pub fn summary(&self) -> String {
        let mut out = String::new();
        let _ = writeln!(
            out,
            "house seed {} (generator v{}): {} rooms, {:.1} m², {} doorways, {} objects, {} primitives, ceiling {:.2} m",
            self.seed,
            HOUSE_GENERATOR_VERSION,
            self.rooms.len(),
            self.floor_area(),
            self.doorways.len(),
            self.objects().count(),
            self.scene.primitives.len(),
            self.scene.ceiling_height,
        );
        for room in &self.rooms {
            let mut names: Vec<&str> = Vec::new();
            let mut counts: Vec<usize> = Vec::new();
            for inst in self.objects().filter(|i| i.room == Some(room.index)) {
                let n = inst.category.name();
                match names.iter().position(|x| *x == n) {
                    Some(k) => counts[k] += 1,
                    None => {
                        names.push(n);
                        counts.push(1);
                    }
                }
            }
            let list: Vec<String> = names
                .iter()
                .zip(&counts)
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
                "  room {} {}: {:.2} x {:.2} m ({:.1} m²) at ({:.2}, {:.2}): {}",
                room.index,
                room.kind,
                room.max.x - room.min.x,
                room.max.y - room.min.y,
                room.area(),
                room.min.x,
                room.min.y,
                if list.is_empty() {
                    "empty".to_string()
                } else {
                    list.join(", ")
                }
            );
        }
        out
    }

    /// The world-to-pixel mapping [`Self::top_down_image`] uses at this resolution.
    pub fn top_down_map(&self, pixels_per_metre: f64) -> TopDownMap {
        TopDownMap::new(
            self.scene.bounds_min,
            self.scene.bounds_max,
            pixels_per_metre,
        )
    }

    /// A north-up plan view: floors coloured by room kind, walls dark, every object's footprint
    /// coloured by category (row 0 = max world Y). Use [`Self::top_down_map`] to overlay points.
    /// A resolution outside 1-500 px/m (or not finite) is clamped into that range.
    pub fn top_down_image(&self, pixels_per_metre: f64) -> image::RgbImage {
        topdown::render(self, &self.top_down_map(pixels_per_metre))
    }

    /// Instances of a category that stand in room `room`.
    pub fn objects_in_room(&self, room: usize, category: Category) -> usize {
        self.objects()
            .filter(|i| i.room == Some(room) && i.category == category)
            .count()
    }
}
