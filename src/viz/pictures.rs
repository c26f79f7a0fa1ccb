//! Still pictures of the maps (the demo's `gamap.png`), drawn as the recorder draws its map
//! layers: explored grey on black, GA scores in [`score_color`]'s fixed scale, obstacles white.

use crate::mapping::{Cell, Maps};
use crate::viz::recorder::score_color;

/// The GA score (mean over channels) over the explored area, north up, two pixels per cell:
/// black = unknown, grey = explored but never scored, white = obstacle.
pub fn ga_map_image(maps: &Maps) -> image::RgbImage {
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
    image::imageops::resize(&img, w * 2, h * 2, image::imageops::FilterType::Nearest)
}
