//! The paper's patch pyramid: its geometry and the per-pixel combination of patch scores.
//!
//! Level k (0-based here, the paper's k + 1) cuts the frame into n × n patches, n = 2^k; patch
//! (row, col) covers x ∈ [⌊col·W/n⌋, ⌊(col+1)·W/n⌋), y ∈ [⌊row·H/n⌋, ⌊(row+1)·H/n⌋). Patches are
//! numbered row-major within a level and levels follow each other, so a frame with L levels has
//! (4^L − 1) / 3 patches (21 for L = 3). Every pyramid scorer uses this module, so the patches a
//! recorder draws are the patches that were scored.

use crate::perception::LevelAggregation;
use crate::perception::ScoreImage;
use gamap_task::geometry::patch_bounds;

/// One patch of the pyramid.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Patch {
    /// Level index, 0 = the whole frame.
    pub level: usize,
    /// Row within the level.
    pub row: usize,
    /// Column within the level.
    pub col: usize,
    /// First pixel column.
    pub x0: usize,
    /// One past the last pixel column.
    pub x1: usize,
    /// First pixel row.
    pub y0: usize,
    /// One past the last pixel row.
    pub y1: usize,
}

impl Patch {
    /// Width in pixels.
    pub fn width(&self) -> usize {
        self.x1 - self.x0
    }

    /// Height in pixels.
    pub fn height(&self) -> usize {
        self.y1 - self.y0
    }
}

/// The pyramid of a `width × height` frame with `levels` levels.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Pyramid {
    width: usize,
    height: usize,
    levels: usize,
}

impl Pyramid {
    /// A pyramid over a `width × height` frame; `levels` is at least 1.
    pub fn new(width: usize, height: usize, levels: usize) -> Self {
        Self {
            width,
            height,
            levels: levels.max(1),
        }
    }

    /// Number of levels.
    pub fn levels(&self) -> usize {
        self.levels
    }

    /// Patches at level `k` (`4^k`).
    pub fn level_len(k: usize) -> usize {
        1 << (2 * k)
    }

    /// Total number of patches over all levels.
    pub fn len(&self) -> usize {
        (0..self.levels).map(Self::level_len).sum()
    }

    /// Always false: a pyramid has at least the whole frame.
    pub fn is_empty(&self) -> bool {
        false
    }

    /// Every patch, level by level, row-major within a level.
    pub fn patches(&self) -> Vec<Patch> {
        let mut out = Vec::with_capacity(self.len());
        for level in 0..self.levels {
            let n = 1usize << level;
            for row in 0..n {
                for col in 0..n {
                    let (y0, y1, x0, x1) = patch_bounds(self.width, self.height, n, row, col);
                    out.push(Patch {
                        level,
                        row,
                        col,
                        x0,
                        x1,
                        y0,
                        y1,
                    });
                }
            }
        }
        out
    }

    /// Splits flat per-patch scores (`patches()` order, `channels` values each) into
    /// `levels[k][patch][channel]`.
    pub fn split_levels(&self, flat: &[f32], channels: usize) -> Vec<Vec<Vec<f32>>> {
        let mut out = Vec::with_capacity(self.levels);
        let mut i = 0;
        for k in 0..self.levels {
            let level = (0..Self::level_len(k))
                .map(|_| {
                    let s = flat[i * channels..(i + 1) * channels].to_vec();
                    i += 1;
                    s
                })
                .collect();
            out.push(level);
        }
        out
    }

    /// Per-pixel scores from per-level patch scores (`levels[k][patch][channel]`): the average
    /// over levels of the score of the patch containing the pixel (the paper), or the max.
    pub fn aggregate(
        &self,
        scores: &[Vec<Vec<f32>>],
        channels: usize,
        mode: LevelAggregation,
    ) -> ScoreImage {
        let (w, h) = (self.width, self.height);
        let levels = scores.len().min(self.levels);
        let mut image = ScoreImage::zeros(channels, w, h);
        if levels == 0 {
            return image;
        }
        // Patch edges nest (⌊r·H/n⌋ = ⌊2r·H/2n⌋), so all pixel rows inside one row band of the
        // finest level are identical: compute each band's first row, copy it down the band.
        let finest = levels - 1;
        let bands = 1usize << finest;
        for c in 0..channels {
            let channel = image.channel_mut(c);
            for band in 0..bands {
                let (r0, r1, _, _) = patch_bounds(w, h, bands, band, 0);
                if r0 == r1 {
                    continue;
                }
                let (done, rest) = channel.split_at_mut((r0 + 1) * w);
                let row = &mut done[r0 * w..];
                row.fill(match mode {
                    LevelAggregation::Average => 0.0,
                    LevelAggregation::Max => f32::NEG_INFINITY,
                });
                for (k, level) in scores.iter().enumerate().take(levels) {
                    let n = 1usize << k;
                    let prow = band >> (finest - k);
                    for col in 0..n {
                        let (_, _, c0, c1) = patch_bounds(w, h, n, prow, col);
                        let s = level[prow * n + col][c];
                        for px in &mut row[c0..c1] {
                            *px = match mode {
                                LevelAggregation::Average => *px + s,
                                LevelAggregation::Max => px.max(s),
                            };
                        }
                    }
                }
                if mode == LevelAggregation::Average {
                    let inv = levels as f32;
                    row.iter_mut().for_each(|px| *px /= inv);
                }
                for dst in rest[..(r1 - r0 - 1) * w].chunks_exact_mut(w) {
                    dst.copy_from_slice(row);
                }
            }
        }
        image
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn patches_tile_the_frame_in_level_then_row_major_order() {
        let p = Pyramid::new(13, 7, 3);
        let patches = p.patches();
        assert_eq!(patches.len(), 21);
        assert_eq!(p.len(), 21);
        // Level 2 (4 × 4) of 13 × 7: columns cut at 3, 6, 9; rows at 1, 3, 5.
        let l2: Vec<_> = patches.iter().filter(|q| q.level == 2).collect();
        assert_eq!(
            l2.iter().map(|q| (q.x0, q.x1)).take(4).collect::<Vec<_>>(),
            vec![(0, 3), (3, 6), (6, 9), (9, 13)]
        );
        assert_eq!(
            l2.iter()
                .step_by(4)
                .map(|q| (q.y0, q.y1))
                .collect::<Vec<_>>(),
            vec![(0, 1), (1, 3), (3, 5), (5, 7)]
        );
        // Each level covers every pixel exactly once.
        for k in 0..3 {
            let mut hits = vec![0; 13 * 7];
            for q in patches.iter().filter(|q| q.level == k) {
                for y in q.y0..q.y1 {
                    for x in q.x0..q.x1 {
                        hits[y * 13 + x] += 1;
                    }
                }
            }
            assert!(hits.iter().all(|&n| n == 1), "level {k}");
        }
        assert_eq!(
            patches[5],
            Patch {
                level: 2,
                row: 0,
                col: 0,
                x0: 0,
                x1: 3,
                y0: 0,
                y1: 1
            }
        );
    }

    #[test]
    fn aggregation_averages_or_maxes_the_containing_patches() {
        let p = Pyramid::new(4, 4, 2);
        // One channel: level 0 scores 0.2; level 1 patches 0.0, 0.4, 0.8, -0.2.
        let flat = [0.2, 0.0, 0.4, 0.8, -0.2];
        let levels = p.split_levels(&flat, 1);
        assert_eq!(levels[1][2], vec![0.8]);
        let avg = p.aggregate(&levels, 1, LevelAggregation::Average);
        // Pixel (u=3, v=0) is in level-1 patch 1 (top right); (u=0, v=3) in patch 2.
        assert!((avg.at(0, 3) - 0.3).abs() < 1e-7);
        assert!((avg.at(0, 12) - 0.5).abs() < 1e-7);
        assert!((avg.at(0, 15) - 0.0).abs() < 1e-7);
        let max = p.aggregate(&levels, 1, LevelAggregation::Max);
        assert_eq!(max.at(0, 0), 0.2);
        assert_eq!(max.at(0, 12), 0.8);
        assert_eq!(max.at(0, 15), 0.2);
    }
}
