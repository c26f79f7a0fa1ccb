//! North-up plan images of a house, for debugging and for overlaying trajectories.

use image::{Rgb, RgbImage};
use nalgebra::Point2;

use super::{House, RoomKind};
use gamap_task::task::Category;

/// The mapping between world XY and plan-image pixels. Integer pixel coordinates are pixel
/// centres (as everywhere in this crate); row 0 is the northern edge (max world Y).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TopDownMap {
    /// World point at the image's south-west corner (the outer corner of pixel (0, height-1)).
    pub min: Point2<f64>,
    /// World point at the image's north-east corner.
    pub max: Point2<f64>,
    /// Resolution.
    pub pixels_per_metre: f64,
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
}

impl TopDownMap {
    /// A map covering `min..max` at `pixels_per_metre` (clamped into 1-500; 20 when not finite).
    pub fn new(min: Point2<f64>, max: Point2<f64>, pixels_per_metre: f64) -> Self {
        let ppm = if pixels_per_metre.is_finite() {
            pixels_per_metre.clamp(1.0, 500.0)
        } else {
            20.0
        };
        let width = (((max.x - min.x) * ppm).ceil().max(1.0)) as u32;
        let height = (((max.y - min.y) * ppm).ceil().max(1.0)) as u32;
        Self {
            min,
            max: Point2::new(min.x + width as f64 / ppm, max.y),
            pixels_per_metre: ppm,
            width,
            height,
        }
    }

    /// Continuous pixel coordinates `(u, v)` of a world point (integers = pixel centres).
    pub fn world_to_pixel(&self, p: Point2<f64>) -> Point2<f64> {
        Point2::new(
            (p.x - self.min.x) * self.pixels_per_metre - 0.5,
            (self.max.y - p.y) * self.pixels_per_metre - 0.5,
        )
    }

    /// World point at continuous pixel coordinates `(u, v)`.
    pub fn pixel_to_world(&self, uv: Point2<f64>) -> Point2<f64> {
        Point2::new(
            self.min.x + (uv.x + 0.5) / self.pixels_per_metre,
            self.max.y - (uv.y + 0.5) / self.pixels_per_metre,
        )
    }

    /// The pixel containing a world point, if inside the image.
    pub fn pixel_of(&self, p: Point2<f64>) -> Option<(u32, u32)> {
        let uv = self.world_to_pixel(p);
        let (u, v) = ((uv.x + 0.5).floor(), (uv.y + 0.5).floor());
        (u >= 0.0 && v >= 0.0 && u < self.width as f64 && v < self.height as f64)
            .then_some((u as u32, v as u32))
    }
}

/// Floor colour of a room kind.
pub fn room_color(kind: RoomKind) -> [u8; 3] {
    match kind {
        RoomKind::Bedroom => [200, 215, 240],
        RoomKind::LivingRoom => [235, 225, 190],
        RoomKind::Kitchen => [210, 240, 210],
        RoomKind::Bathroom => [195, 235, 240],
        RoomKind::DiningRoom => [240, 210, 200],
        RoomKind::Corridor => [225, 225, 225],
        RoomKind::Office => [225, 205, 235],
        RoomKind::Closet => [215, 205, 190],
    }
}

/// Footprint colour of an object category (goal categories saturated).
pub fn category_color(c: Category) -> [u8; 3] {
    match c {
        Category::Chair => [230, 40, 40],
        Category::Bed => [40, 90, 230],
        Category::Plant => [20, 170, 40],
        Category::Toilet => [240, 140, 0],
        Category::TvMonitor => [150, 0, 200],
        Category::Sofa => [200, 0, 120],
        Category::Rug => [205, 190, 170],
        Category::Table | Category::Desk => [140, 100, 60],
        Category::Counter | Category::Stove | Category::Sink => [120, 120, 110],
        Category::Refrigerator => [90, 110, 130],
        Category::Bathtub => [110, 160, 190],
        Category::Lamp => [230, 210, 60],
        Category::Wall => [40, 40, 40],
        Category::DoorFrame => [120, 90, 60],
        Category::Floor | Category::Ceiling => [255, 255, 255],
        _ => [160, 130, 100],
    }
}

fn fill(img: &mut RgbImage, map: &TopDownMap, lo: Point2<f64>, hi: Point2<f64>, c: [u8; 3]) {
    let a = map.world_to_pixel(Point2::new(lo.x, hi.y));
    let b = map.world_to_pixel(Point2::new(hi.x, lo.y));
    // Pixels whose centres fall inside the rectangle (at least one pixel for tiny objects).
    let u0 = (a.x.ceil().max(0.0)) as u32;
    let v0 = (a.y.ceil().max(0.0)) as u32;
    let u1 = (b.x.floor().min(map.width as f64 - 1.0)).max(u0 as f64) as u32;
    let v1 = (b.y.floor().min(map.height as f64 - 1.0)).max(v0 as f64) as u32;
    if u0 >= map.width || v0 >= map.height {
        return;
    }
    for v in v0..=v1 {
        for u in u0..=u1 {
            img.put_pixel(u, v, Rgb(c));
        }
    }
}

pub(super) fn render(house: &House, map: &TopDownMap) -> RgbImage {
    let mut img = RgbImage::from_pixel(map.width, map.height, Rgb([255, 255, 255]));
    for room in &house.rooms {
        fill(&mut img, map, room.min, room.max, room_color(room.kind));
    }
    // Door openings read as floor.
    for d in &house.doorways {
        let h = super::floorplan::WALL_THICKNESS / 2.0 + 0.01;
        let (hx, hy) = if d.normal_along_x {
            (h, d.width / 2.0)
        } else {
            (d.width / 2.0, h)
        };
        let c = d.center;
        fill(
            &mut img,
            map,
            Point2::new(c.x - hx, c.y - hy),
            Point2::new(c.x + hx, c.y + hy),
            [235, 235, 235],
        );
    }
    let scene = &house.scene;
    let mut footprints: Vec<(f64, Category, Point2<f64>, Point2<f64>)> = Vec::new();
    for inst in &scene.instances {
        if matches!(
            inst.category,
            Category::Floor | Category::Ceiling | Category::DoorFrame
        ) {
            continue;
        }
        let mut lo = Point2::new(f64::INFINITY, f64::INFINITY);
        let mut hi = Point2::new(f64::NEG_INFINITY, f64::NEG_INFINITY);
        let mut zmin = f64::INFINITY;
        if inst.category == Category::Wall {
            // Each wall piece separately, so openings stay open.
            for p in scene.primitives_of(inst.id) {
                let (a, b) = p.world_aabb();
                footprints.push((f64::MAX, inst.category, a.xy(), b.xy()));
            }
            continue;
        }
        for p in scene.primitives_of(inst.id) {
            let (a, b) = p.world_aabb();
            lo = Point2::new(lo.x.min(a.x), lo.y.min(a.y));
            hi = Point2::new(hi.x.max(b.x), hi.y.max(b.y));
            zmin = zmin.min(a.z);
        }
        if lo.x.is_finite() {
            footprints.push((zmin, inst.category, lo, hi));
        }
    }
    // Lower objects first so things standing on others (TVs, lamps) stay visible.
    footprints.sort_by(|a, b| a.0.total_cmp(&b.0));
    for (_, c, lo, hi) in footprints {
        fill(&mut img, map, lo, hi, category_color(c));
    }
    img
}
