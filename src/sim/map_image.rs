//! Top-down picture of an episode: the house plan, the navigable floor, the goal objects' view
//! points, and the start pose. For people (docs, debugging); the agent never sees it.

use image::RgbImage;
use nalgebra::Point2;

use crate::sim::episode::{Episode, EpisodeSet};
use crate::sim::house::House;
use crate::sim::nav::NavGrid;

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
                blend(&mut img, x, y, [120, 220, 120], 0.25);
            }
        }
    }
    for v in set.view_points(episode) {
        let p = map.world_to_pixel(v);
        disc(
            &mut img,
            p,
            (pixels_per_metre * 0.03).max(1.0),
            [230, 40, 200],
        );
    }
    let start = episode.start_pose();
    let p = map.world_to_pixel(start.position());
    let tip = map.world_to_pixel(start.position() + start.forward() * 0.6);
    line(
        &mut img,
        p,
        tip,
        (pixels_per_metre * 0.06).max(2.0),
        [20, 20, 20],
    );
    disc(
        &mut img,
        p,
        (pixels_per_metre * 0.15).max(3.0),
        [255, 140, 0],
    );
    disc(
        &mut img,
        p,
        (pixels_per_metre * 0.08).max(1.5),
        [20, 20, 20],
    );
    img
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
    let width = (pixels_per_metre * 0.05).max(1.5);
    for pair in path.windows(2) {
        line(
            &mut img,
            map.world_to_pixel(pair[0]),
            map.world_to_pixel(pair[1]),
            width,
            [30, 60, 230],
        );
    }
    if let Some(end) = path.last() {
        disc(
            &mut img,
            map.world_to_pixel(*end),
            (pixels_per_metre * 0.1).max(2.5),
            [30, 60, 230],
        );
    }
    img
}
