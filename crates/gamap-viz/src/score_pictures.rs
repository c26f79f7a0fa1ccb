//! Pictures and files of one frame's scores, for looking at a scorer outside an episode
//! (`gamap score`), in the recordings' colour scale ([`crate::colour`]).

use std::path::{Path, PathBuf};

use serde::Serialize;

use gamap_perception::perception::ScoreOutput;
use gamap_perception::perception::pyramid::Pyramid;

use crate::colour::heat_color;

/// An RGB8 heat map of one channel.
fn heat_map(scores: &[f32], lo: f32, hi: f32) -> Vec<u8> {
    scores.iter().flat_map(|&s| heat_color(s, lo, hi)).collect()
}

/// `alpha · heat + (1 − alpha) · rgb`, per byte.
pub fn blend(rgb: &[u8], heat: &[u8], alpha: f32) -> Vec<u8> {
    rgb.iter()
        .zip(heat)
        .map(|(&a, &b)| (f32::from(b) * alpha + f32::from(a) * (1.0 - alpha)).round() as u8)
        .collect()
}

/// The pyramid's patch scores of one channel as images of the frame, levels side by side,
/// each patch filled with its colour and outlined in black.
fn pyramid_grid(
    levels: &[Vec<Vec<f32>>],
    width: usize,
    height: usize,
    channel: usize,
    lo: f32,
    hi: f32,
) -> (Vec<u8>, usize, usize) {
    let pyramid = Pyramid::new(width, height, levels.len());
    let gap = 8;
    let total_w = levels.len() * width + (levels.len().saturating_sub(1)) * gap;
    let mut out = vec![255u8; total_w * height * 3];
    for (i, p) in pyramid.patches().into_iter().enumerate() {
        let colour = heat_color(levels[p.level][i - first_of(p.level)][channel], lo, hi);
        let ox = p.level * (width + gap);
        for y in p.y0..p.y1 {
            for x in p.x0..p.x1 {
                let edge = y == p.y0 || x == p.x0 || y + 1 == p.y1 || x + 1 == p.x1;
                let px = if edge { [0, 0, 0] } else { colour };
                let o = (y * total_w + ox + x) * 3;
                out[o..o + 3].copy_from_slice(&px);
            }
        }
    }
    (out, total_w, height)
}

/// Index of a level's first patch in the flat pyramid order.
fn first_of(level: usize) -> usize {
    (0..level).map(Pyramid::level_len).sum()
}

/// One patch in `pyramid.json`.
#[derive(Debug, Serialize)]
pub struct PatchRecord {
    /// Level, 1 = the whole frame (the paper's numbering).
    pub level: usize,
    /// Row within the level.
    pub row: usize,
    /// Column within the level.
    pub col: usize,
    /// `[x0, y0, x1, y1)` in frame pixels.
    pub bbox: [usize; 4],
    /// One score per channel.
    pub scores: Vec<f32>,
}

/// `pyramid.json`: the channel names and every patch's scores.
#[derive(Debug, Serialize)]
pub struct PyramidRecord {
    /// The scorer.
    pub scorer: String,
    /// Frame `[width, height]`.
    pub size: [usize; 2],
    /// Channel names, in score order.
    pub channels: Vec<String>,
    /// Patches, level by level, row-major.
    pub patches: Vec<PatchRecord>,
}

/// Something went wrong writing the pictures.
#[derive(Debug, thiserror::Error)]
#[error("cannot write {path}: {message}")]
pub struct WriteError {
    /// The file.
    pub path: PathBuf,
    /// Why.
    pub message: String,
}

fn save_rgb(path: &Path, rgb: Vec<u8>, w: usize, h: usize) -> Result<(), WriteError> {
    let err = |message: String| WriteError {
        path: path.to_path_buf(),
        message,
    };
    let img = image::RgbImage::from_raw(w as u32, h as u32, rgb)
        .ok_or_else(|| err("the image buffer has the wrong size".into()))?;
    img.save(path).map_err(|e| err(e.to_string()))
}

/// A file-name-safe form of an attribute phrase.
fn slug(phrase: &str) -> String {
    let s: String = phrase
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() {
                c.to_ascii_lowercase()
            } else {
                '_'
            }
        })
        .collect();
    s.split('_')
        .filter(|w| !w.is_empty())
        .collect::<Vec<_>>()
        .join("_")
}

/// Writes `<scorer>_<attribute>.png` (heat map on the fixed scale `[lo, hi]`) and
/// `<scorer>_<attribute>_blend.png` per channel, and for pyramid scorers
/// `<scorer>_pyramid.json` and `<scorer>_pyramid_<attribute>.png`. Returns the files written.
#[allow(clippy::too_many_arguments)]
pub fn write_scores(
    dir: &Path,
    scorer: &str,
    channels: &[&str],
    rgb: &[u8],
    width: usize,
    height: usize,
    out: &ScoreOutput,
    (lo, hi): (f32, f32),
) -> Result<Vec<PathBuf>, WriteError> {
    let mut written = Vec::new();
    for (c, name) in channels.iter().enumerate() {
        let heat = heat_map(out.image.channel(c), lo, hi);
        let path = dir.join(format!("{scorer}_{}.png", slug(name)));
        save_rgb(&path, heat.clone(), width, height)?;
        written.push(path);
        let path = dir.join(format!("{scorer}_{}_blend.png", slug(name)));
        save_rgb(&path, blend(rgb, &heat, 0.6), width, height)?;
        written.push(path);
    }
    if let Some(levels) = &out.pyramid {
        let pyramid = Pyramid::new(width, height, levels.len());
        let record = PyramidRecord {
            scorer: scorer.to_string(),
            size: [width, height],
            channels: channels.iter().map(|s| s.to_string()).collect(),
            patches: pyramid
                .patches()
                .into_iter()
                .enumerate()
                .map(|(i, p)| PatchRecord {
                    level: p.level + 1,
                    row: p.row,
                    col: p.col,
                    bbox: [p.x0, p.y0, p.x1, p.y1],
                    scores: levels[p.level][i - first_of(p.level)].clone(),
                })
                .collect(),
        };
        let path = dir.join(format!("{scorer}_pyramid.json"));
        let json = serde_json::to_string_pretty(&record).map_err(|e| WriteError {
            path: path.clone(),
            message: e.to_string(),
        })?;
        std::fs::write(&path, json).map_err(|e| WriteError {
            path: path.clone(),
            message: e.to_string(),
        })?;
        written.push(path);
        for (c, name) in channels.iter().enumerate() {
            let (img, w, h) = pyramid_grid(levels, width, height, c, lo, hi);
            let path = dir.join(format!("{scorer}_pyramid_{}.png", slug(name)));
            save_rgb(&path, img, w, h)?;
            written.push(path);
        }
    }
    Ok(written)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_scale_is_fixed_and_clamped() {
        assert_eq!(heat_color(0.1, 0.1, 0.3), [68, 1, 84]);
        assert_eq!(heat_color(0.3, 0.1, 0.3), [253, 231, 37]);
        assert_eq!(heat_color(5.0, 0.1, 0.3), [253, 231, 37]);
        assert_eq!(heat_color(0.2, 0.1, 0.3), [33, 145, 140]);
        assert_eq!(heat_color(f32::NAN, 0.1, 0.3), [128, 128, 128]);
        assert_eq!(slug("working at a desk"), "working_at_a_desk");
        assert_eq!(blend(&[0, 100], &[200, 100], 0.5), vec![100, 100]);
    }

    #[test]
    fn the_pyramid_grid_paints_each_patch_its_score() {
        let levels = vec![
            vec![vec![0.0]],
            vec![vec![0.0], vec![1.0], vec![0.0], vec![0.0]],
        ];
        let (img, w, h) = pyramid_grid(&levels, 8, 6, 0, 0.0, 1.0);
        assert_eq!((w, h), (8 * 2 + 8, 6));
        let at = |x: usize, y: usize| {
            [
                img[(y * w + x) * 3],
                img[(y * w + x) * 3 + 1],
                img[(y * w + x) * 3 + 2],
            ]
        };
        // Level 2's top-right patch (x 4..8, y 0..3) is inside at (22, 1) and scores 1.
        assert_eq!(at(16 + 6, 1), [253, 231, 37]);
        assert_eq!(at(16 + 1, 1), [68, 1, 84]);
        assert_eq!(at(16 + 4, 1), [0, 0, 0]);
        assert_eq!(at(10, 2), [255, 255, 255]);
    }
}
