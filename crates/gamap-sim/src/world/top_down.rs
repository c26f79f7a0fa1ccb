//! Top-down picture of an episode: the house plan, the navigable floor, the goal objects' view
//! points, and the start pose. For people (docs, debugging); the agent never sees it.

use image::RgbImage;
use nalgebra::Point2;

use crate::episode::{Episode, EpisodeSet, habitat_to_world};
use crate::house::{House, category_color};
use crate::nav::{NavGrid, NavMesh};
use gamap_task::task::Category;

/// Goal view points.
const VIEW_POINT: [u8; 3] = [230, 40, 200];
/// The start pose's disc (its centre and heading line are [`START_MARK`]).
const START: [u8; 3] = [255, 140, 0];
const START_MARK: [u8; 3] = [20, 20, 20];
/// The trajectory and the dot where it ended.
const TRAJECTORY: [u8; 3] = [30, 60, 230];
/// The tint of the navigable floor of a built-in house, and how strongly it is laid on.
const NAVIGABLE_TINT: [u8; 3] = [120, 220, 120];
const NAVIGABLE_ALPHA: f32 = 0.25;
/// A navmesh's polygons: on the start's island, on another, and the background.
const NAV_START_ISLAND: [u8; 3] = [190, 230, 190];
const NAV_OTHER_ISLAND: [u8; 3] = [140, 140, 140];
const NAV_OUTSIDE: [u8; 3] = [60, 60, 60];

/// The colours of an episode map and what they mean, for its legend: a built-in house's plan
/// (`house_plan`) or a navmesh; `target` names the goal category.
pub fn episode_map_legend(house_plan: bool, target: Category) -> Vec<([u8; 3], String)> {
    let mut entries = vec![
        (START, "start (black line: heading)".to_string()),
        (TRAJECTORY, "trajectory (dot: where it ended)".to_string()),
        (VIEW_POINT, format!("{} goal view points", target.name())),
    ];
    if house_plan {
        let tinted = [255u8, 255, 255].map(|c| c as f32);
        let tinted = [0, 1, 2].map(|k| {
            (tinted[k] * (1.0 - NAVIGABLE_ALPHA) + f32::from(NAVIGABLE_TINT[k]) * NAVIGABLE_ALPHA)
                .round() as u8
        });
        entries.extend([
            (
                category_color(target),
                format!("{} (goal objects)", target.name()),
            ),
            (tinted, "navigable floor (green tint)".to_string()),
            (category_color(Category::Wall), "wall".to_string()),
        ]);
    } else {
        entries.extend([
            (NAV_START_ISLAND, "navmesh: the start's island".to_string()),
            (NAV_OTHER_ISLAND, "navmesh: other islands".to_string()),
            (NAV_OUTSIDE, "not navigable / other storeys".to_string()),
        ]);
    }
    entries
}

fn blend(img: &mut RgbImage, x: u32, y: u32, color: [u8; 3], alpha: f32) {
    if x >= img.width() || y >= img.height() {
        return;
    }
    let p = img.get_pixel_mut(x, y);
    for (channel, target) in p.0.iter_mut().zip(color) {
        *channel = (f32::from(*channel) * (1.0 - alpha) + f32::from(target) * alpha).round() as u8;
    }
}

fn disc(img: &mut RgbImage, center: Point2<f64>, radius: f64, color: [u8; 3]) {
    let r = radius.ceil() as i64;
    for dy in -r..=r {
        for dx in -r..=r {
            if ((dx * dx + dy * dy) as f64) <= radius * radius {
                let (x, y) = (center.x.round() as i64 + dx, center.y.round() as i64 + dy);
                if x >= 0 && y >= 0 {
                    blend(img, x as u32, y as u32, color, 1.0);
                }
            }
        }
    }
}

fn line(img: &mut RgbImage, a: Point2<f64>, b: Point2<f64>, width: f64, color: [u8; 3]) {
    let n = ((b - a).norm().ceil() as usize).max(1);
    for i in 0..=n {
        disc(img, a + (b - a) * (i as f64 / n as f64), width / 2.0, color);
    }
}

/// The house plan with the navigable floor tinted, every goal view point of the episode's target,
/// and the start pose as a dot with a heading line.
pub fn episode_map(
    house: &House,
    nav: &NavGrid,
    set: &EpisodeSet,
    episode: &Episode,
    pixels_per_metre: f64,
) -> RgbImage {
    let map = house.top_down_map(pixels_per_metre);
    let mut img = house.top_down_image(pixels_per_metre);
    let navigable = nav.navigable_cells();
    // Tint the navigable floor pale green so the agent's free space reads at a glance.
    for y in 0..img.height() {
        for x in 0..img.width() {
            let w = map.pixel_to_world(Point2::new(f64::from(x), f64::from(y)));
            if let Some((r, c)) = nav.cell_of(w)
                && navigable[r * nav.cols() + c]
            {
                blend(&mut img, x, y, NAVIGABLE_TINT, NAVIGABLE_ALPHA);
            }
        }
    }
    draw_goals_and_start(
        &mut img,
        |p| map.world_to_pixel(p),
        pixels_per_metre,
        set,
        episode,
    );
    img
}

/// Every goal view point of the episode's target, and the start pose as a dot with a heading
/// line, at `pixels_per_metre` through `to_pixel`.
fn draw_goals_and_start(
    img: &mut RgbImage,
    to_pixel: impl Fn(Point2<f64>) -> Point2<f64>,
    pixels_per_metre: f64,
    set: &EpisodeSet,
    episode: &Episode,
) {
    for v in set.view_points(episode) {
        disc(
            img,
            to_pixel(v),
            (pixels_per_metre * 0.03).max(1.0),
            VIEW_POINT,
        );
    }
    let start = episode.start_pose();
    let p = to_pixel(start.position());
    let tip = to_pixel(start.position() + start.forward() * 0.6);
    line(img, p, tip, (pixels_per_metre * 0.06).max(2.0), START_MARK);
    disc(img, p, (pixels_per_metre * 0.15).max(3.0), START);
    disc(img, p, (pixels_per_metre * 0.08).max(1.5), START_MARK);
}

/// The agent's trajectory and where it ended.
fn draw_path(
    img: &mut RgbImage,
    to_pixel: impl Fn(Point2<f64>) -> Point2<f64>,
    pixels_per_metre: f64,
    path: &[Point2<f64>],
) {
    let width = (pixels_per_metre * 0.05).max(1.5);
    for pair in path.windows(2) {
        line(img, to_pixel(pair[0]), to_pixel(pair[1]), width, TRAJECTORY);
    }
    if let Some(end) = path.last() {
        disc(
            img,
            to_pixel(*end),
            (pixels_per_metre * 0.1).max(2.5),
            TRAJECTORY,
        );
    }
}

/// [`episode_map`] with the agent's trajectory drawn over it.
pub fn episode_map_with_path(
    house: &House,
    nav: &NavGrid,
    set: &EpisodeSet,
    episode: &Episode,
    path: &[Point2<f64>],
    pixels_per_metre: f64,
) -> RgbImage {
    let mut img = episode_map(house, nav, set, episode, pixels_per_metre);
    let map = house.top_down_map(pixels_per_metre);
    draw_path(&mut img, |p| map.world_to_pixel(p), pixels_per_metre, path);
    img
}

/// Polygons this far above or below the start belong to another storey and are not drawn.
const STOREY_M: f64 = 1.0;
/// Empty border around the drawn navmesh, metres.
const MARGIN_M: f64 = 0.5;
/// The largest picture drawn, pixels per side (a 100 m scan at 40 px/m would be 4,000).
const MAX_SIDE_PX: f64 = 4096.0;

/// The navmesh of the start's storey (pale green, islands the start is not on grey), the goal
/// view points, the start pose and the trajectory, north (+Y) up.
pub fn navmesh_episode_map(
    navmesh: &NavMesh,
    set: &EpisodeSet,
    episode: &Episode,
    path: &[Point2<f64>],
    pixels_per_metre: f64,
) -> RgbImage {
    let start3 = habitat_to_world(episode.start_position);
    let start_island = navmesh.island_at(&start3);
    let storey: Vec<_> = navmesh
        .polygons()
        .iter()
        .filter(|p| p.vertices.iter().any(|v| (v.z - start3.z).abs() < STOREY_M))
        .collect();
    let mut lo = Point2::new(start3.x, start3.y);
    let mut hi = lo;
    let points = storey
        .iter()
        .flat_map(|p| p.vertices.iter().map(|v| v.xy()))
        .chain(set.view_points(episode))
        .chain(path.iter().copied());
    for q in points {
        lo = Point2::new(lo.x.min(q.x), lo.y.min(q.y));
        hi = Point2::new(hi.x.max(q.x), hi.y.max(q.y));
    }
    lo -= nalgebra::Vector2::repeat(MARGIN_M);
    hi += nalgebra::Vector2::repeat(MARGIN_M);
    let ppm = pixels_per_metre.min(MAX_SIDE_PX / (hi - lo).max());
    let (w, h) = (
        ((hi.x - lo.x) * ppm).ceil().max(1.0) as u32,
        ((hi.y - lo.y) * ppm).ceil().max(1.0) as u32,
    );
    let to_pixel = |p: Point2<f64>| Point2::new((p.x - lo.x) * ppm, (hi.y - p.y) * ppm);
    let mut img = RgbImage::from_pixel(w, h, image::Rgb(NAV_OUTSIDE));
    for poly in &storey {
        let corners: Vec<Point2<f64>> = poly.vertices.iter().map(|v| to_pixel(v.xy())).collect();
        let color = if Some(poly.island) == start_island {
            NAV_START_ISLAND
        } else {
            NAV_OTHER_ISLAND
        };
        fill_convex(&mut img, &corners, color);
    }
    draw_goals_and_start(&mut img, to_pixel, ppm, set, episode);
    draw_path(&mut img, to_pixel, ppm, path);
    img
}

/// Fills a convex polygon (pixel coordinates): pixel centres on the inner side of every edge.
fn fill_convex(img: &mut RgbImage, corners: &[Point2<f64>], color: [u8; 3]) {
    if corners.len() < 3 {
        return;
    }
    let (mut lo, mut hi) = (corners[0], corners[0]);
    for c in corners {
        lo = Point2::new(lo.x.min(c.x), lo.y.min(c.y));
        hi = Point2::new(hi.x.max(c.x), hi.y.max(c.y));
    }
    let n = corners.len();
    let area: f64 = (0..n)
        .map(|i| {
            let (a, b) = (corners[i], corners[(i + 1) % n]);
            a.x * b.y - b.x * a.y
        })
        .sum();
    let y0 = lo.y.floor().max(0.0) as u32;
    let y1 = (hi.y.ceil() as u32).min(img.height());
    let x0 = lo.x.floor().max(0.0) as u32;
    let x1 = (hi.x.ceil() as u32).min(img.width());
    for y in y0..y1 {
        for x in x0..x1 {
            let q = Point2::new(f64::from(x) + 0.5, f64::from(y) + 0.5);
            let inside = (0..n).all(|i| {
                let (a, b) = (corners[i], corners[(i + 1) % n]);
                let cross = (b.x - a.x) * (q.y - a.y) - (b.y - a.y) * (q.x - a.x);
                cross * area.signum() >= 0.0
            });
            if inside {
                blend(img, x, y, color, 1.0);
            }
        }
    }
}
