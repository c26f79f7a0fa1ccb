//! Still pictures of the maps (the demo's `gamap.png`), drawn as the recorder draws its map
//! layers: explored grey on black, GA scores in [`score_color`]'s fixed scale, obstacles white.

use nalgebra::Point2;

use crate::colour::score_color;
use gamap_agent::mapping::{Cell, Frontier, Maps};
use gamap_perception::perception::ScoreImage;

/// The GA score (mean over channels) over the explored area, north up, two pixels per cell:
/// black = unknown, grey = explored but never scored, white = obstacle.
pub fn ga_map_image(maps: &Maps) -> image::RgbImage {
    ga_map_picture(maps, std::iter::empty(), None, None)
}

/// Channel `channel` of a score image in [`score_color`]'s fixed scale, every `stride`-th pixel
/// in both directions: the RGB8 bytes and their width and height (the recorder's score images
/// and the panel's heat maps).
pub fn score_channel_rgb(
    image: &ScoreImage,
    channel: usize,
    stride: usize,
) -> (Vec<u8>, usize, usize) {
    let s = stride.max(1);
    let (w, h) = (image.width.div_ceil(s), image.height.div_ceil(s));
    let values = image.channel(channel);
    let mut rgb = Vec::with_capacity(w * h * 3);
    for y in 0..h {
        for x in 0..w {
            let v = values
                .get(y * s * image.width + x * s)
                .copied()
                .unwrap_or(f32::NAN);
            rgb.extend_from_slice(&score_color(v));
        }
    }
    (rgb, w, h)
}

/// Frontier cells in the map pictures: cyan, the chosen frontier's magenta.
const FRONTIER: [u8; 3] = [0, 255, 255];
const CHOSEN_FRONTIER: [u8; 3] = [255, 0, 255];
/// The agent: a red disc.
const AGENT: [u8; 3] = [255, 40, 40];

/// [`ga_map_image`] with a step's frontiers (`chosen` indexes `frontiers`) and the agent's
/// position drawn on it: the panel's GA map "as of that step".
pub fn ga_map_picture<'a>(
    maps: &Maps,
    frontiers: impl IntoIterator<Item = &'a Frontier>,
    chosen: Option<usize>,
    agent: Option<Point2<f64>>,
) -> image::RgbImage {
    let grid = maps.grid();
    let Some(b) = maps.explored_box() else {
        return image::RgbImage::new(1, 1);
    };
    let (h, w) = (
        (b.row_max - b.row_min + 1) as u32,
        (b.col_max - b.col_min + 1) as u32,
    );
    let ga = maps.ga_scores();
    let mut img = image::RgbImage::new(w, h);
    for (x, y, px) in img.enumerate_pixels_mut() {
        let i = grid.index(Cell::new(b.row_max - y as usize, b.col_min + x as usize));
        px.0 = if maps.obstacles()[i] {
            [255, 255, 255]
        } else if !maps.explored()[i] {
            [0, 0, 0]
        } else if ga[i].is_finite() {
            score_color(ga[i])
        } else {
            [160, 160, 160]
        };
    }
    // Image coordinates of a cell, if it lies in the picture.
    let pixel = |c: Cell| -> Option<(u32, u32)> {
        (b.row_min..=b.row_max).contains(&c.row).then_some(())?;
        (b.col_min..=b.col_max).contains(&c.col).then_some(())?;
        Some(((c.col - b.col_min) as u32, (b.row_max - c.row) as u32))
    };
    for (k, f) in frontiers.into_iter().enumerate() {
        let colour = if Some(k) == chosen {
            CHOSEN_FRONTIER
        } else {
            FRONTIER
        };
        for &c in &f.cells {
            if let Some((x, y)) = pixel(c) {
                img.put_pixel(x, y, image::Rgb(colour));
            }
        }
    }
    if let Some(at) = agent.and_then(|p| grid.world_to_cell(p)).and_then(pixel) {
        let (ax, ay) = (i64::from(at.0), i64::from(at.1));
        for dy in -2i64..=2 {
            for dx in -2i64..=2 {
                let (x, y) = (ax + dx, ay + dy);
                if dx * dx + dy * dy <= 5
                    && (0..i64::from(w)).contains(&x)
                    && (0..i64::from(h)).contains(&y)
                {
                    img.put_pixel(x as u32, y as u32, image::Rgb(AGENT));
                }
            }
        }
    }
    image::imageops::resize(&img, w * 2, h * 2, image::imageops::FilterType::Nearest)
}

#[cfg(test)]
mod tests {
    use super::*;
    use gamap_agent::mapping::MapParams;

    #[test]
    fn a_step_picture_marks_the_frontiers_the_chosen_one_and_the_agent() {
        let start = Point2::new(0.0, 0.0);
        let mut maps = Maps::centered(start, MapParams::default()).unwrap();
        maps.mark_explored_disc(start, 1.0);
        let grid = *maps.grid();
        let b = maps.explored_box().unwrap();
        // Two one-cell frontiers on the explored disc's rim, left and right of the agent.
        let frontier = |p: Point2<f64>| {
            let c = grid.world_to_cell(p).unwrap();
            Frontier {
                cells: vec![c],
                centroid: p,
                goal_cell: c,
                goal: p,
            }
        };
        let (left, right) = (Point2::new(-0.9, 0.0), Point2::new(0.9, 0.0));
        let frontiers = [frontier(left), frontier(right)];
        let img = ga_map_picture(&maps, &frontiers, Some(1), Some(start));
        let plain = ga_map_image(&maps);
        assert_eq!(img.dimensions(), plain.dimensions());
        // The picture's pixel (two per cell, north up) of a world point.
        let at = |p: Point2<f64>| {
            let c = grid.world_to_cell(p).unwrap();
            let (x, y) = ((c.col - b.col_min) as u32, (b.row_max - c.row) as u32);
            img.get_pixel(2 * x, 2 * y).0
        };
        assert_eq!(at(left), FRONTIER);
        assert_eq!(at(right), CHOSEN_FRONTIER);
        assert_eq!(at(start), AGENT);
        // Everything else is the plain GA picture.
        let changed = img
            .pixels()
            .zip(plain.pixels())
            .filter(|(a, b)| a != b)
            .count();
        // Two frontier cells and the agent's 21-cell disc, 4 pixels each.
        assert_eq!(changed, 4 * (2 + 21));
    }
}
