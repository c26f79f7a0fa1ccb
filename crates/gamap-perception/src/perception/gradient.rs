//! The gradient-based (Grad-CAM) scorer the paper compares the patch pyramid against.
//!
//! The model's gradient graph takes the whole CLIP-preprocessed frame and all C attribute
//! embeddings at once and returns, per attribute, the frame's cosine and a G × G Grad-CAM map
//! (ReLU of the gradient-weighted activations at the input of the last transformer block).

use std::sync::Arc;

use crate::attributes::AttributeSet;
use crate::perception::ScoreImage;
use crate::perception::clip::{ClipModel, ModelError};
use crate::perception::preprocess::{CropGeometry, RgbRegion};
use crate::perception::scorer::{PerceptionError, ScoreOutput, Scorer, check_image};

/// Grad-CAM scoring: the per-pixel score of channel c is `cosine[c] · R_c / max(R_c)` (0 where
/// the map's max is 0), so the frame's agreement with the attribute is spread over where the
/// model looked. The map is placed back on the frame through the centre crop and upsampled
/// bilinearly (grid cell centres at their crop positions, as `align_corners = False`); pixels
/// outside the crop — the frame's left and right margins for a landscape frame — take the
/// nearest edge value, since the encoder never saw them and their nearest evidence is the edge.
pub struct GradientScorer {
    model: Arc<ClipModel>,
    texts: Vec<Vec<f32>>,
}

impl GradientScorer {
    /// A gradient scorer; the model must have a `[gradient]` section.
    pub fn new(model: Arc<ClipModel>) -> Result<Self, ModelError> {
        if !model.has_gradient() {
            return Err(ModelError::NoGradient {
                name: model.name().to_string(),
            });
        }
        Ok(Self {
            model,
            texts: Vec::new(),
        })
    }
}

/// For each output pixel index along one axis, the two grid cells and the weight of the second.
fn axis_weights(
    pixels: usize,
    resized: usize,
    offset: usize,
    size: usize,
    grid: usize,
) -> Vec<(usize, usize, f32)> {
    (0..pixels)
        .map(|p| {
            // Pixel centre → resized image → crop → grid coordinates (cell centres at i + ½).
            let crop = (p as f64 + 0.5) * resized as f64 / pixels as f64 - offset as f64;
            let g = (crop * grid as f64 / size as f64 - 0.5).clamp(0.0, (grid - 1) as f64);
            let i0 = g.floor() as usize;
            let i1 = (i0 + 1).min(grid - 1);
            (i0, i1, (g - i0 as f64) as f32)
        })
        .collect()
}

/// Places a `grid × grid` map on a `width × height` frame preprocessed with `geometry`.
pub fn upsample_to_frame(
    map: &[f32],
    grid: usize,
    geometry: &CropGeometry,
    width: usize,
    height: usize,
    out: &mut [f32],
) {
    let cols = axis_weights(
        width,
        geometry.resized_width,
        geometry.left,
        geometry.size,
        grid,
    );
    let rows = axis_weights(
        height,
        geometry.resized_height,
        geometry.top,
        geometry.size,
        grid,
    );
    for (v, &(r0, r1, tr)) in rows.iter().enumerate() {
        let (a, b) = (
            &map[r0 * grid..(r0 + 1) * grid],
            &map[r1 * grid..(r1 + 1) * grid],
        );
        for (u, &(c0, c1, tc)) in cols.iter().enumerate() {
            let top = a[c0] + (a[c1] - a[c0]) * tc;
            let bottom = b[c0] + (b[c1] - b[c0]) * tc;
            out[v * width + u] = top + (bottom - top) * tr;
        }
    }
}

impl Scorer for GradientScorer {
    fn name(&self) -> &str {
        "gradient"
    }

    fn set_attributes(&mut self, attributes: &AttributeSet) -> Result<(), PerceptionError> {
        let phrases = attributes.channels();
        if phrases.is_empty() {
            return Err(PerceptionError::NoAttributes);
        }
        self.texts = self
            .model
            .text_embeddings(&phrases)?
            .into_iter()
            .map(|e| e.to_vec())
            .collect();
        Ok(())
    }

    fn score_image(
        &mut self,
        rgb: &[u8],
        width: usize,
        height: usize,
    ) -> Result<ScoreOutput, PerceptionError> {
        check_image(rgb, width, height)?;
        self.score_rgb(rgb, width, height)
    }
}

impl GradientScorer {
    /// Scores one RGB8 frame (`w × h`, tightly packed): the panel's preview scores frames
    /// that are not observations.
    pub fn score_rgb(
        &self,
        rgb: &[u8],
        w: usize,
        h: usize,
    ) -> Result<ScoreOutput, PerceptionError> {
        if self.texts.is_empty() {
            return Err(PerceptionError::NoAttributes);
        }
        let frame =
            RgbRegion::full(rgb, w, h).map_err(|e| PerceptionError::BadFrame(e.to_string()))?;
        let pre = self.model.preprocessor();
        let mut pixels = vec![0f32; 3 * pre.size() * pre.size()];
        pre.preprocess_into(&frame, &mut pixels)
            .map_err(|e| PerceptionError::BadFrame(e.to_string()))?;
        let texts: Vec<&[f32]> = self.texts.iter().map(Vec::as_slice).collect();
        let cam = self.model.gradcam(&pixels, 1, &texts)?;
        let geometry = pre.geometry(w, h);
        let g = cam.grid;
        let mut image = ScoreImage::zeros(texts.len(), w, h);
        let mut scaled = vec![0f32; g * g];
        for c in 0..texts.len() {
            let rel = &cam.relevance[c * g * g..(c + 1) * g * g];
            let max = rel.iter().copied().fold(0f32, f32::max);
            let cos = cam.cosine[c];
            for (s, r) in scaled.iter_mut().zip(rel) {
                *s = if max > 0.0 { cos * r / max } else { 0.0 };
            }
            upsample_to_frame(&scaled, g, &geometry, w, h, image.channel_mut(c));
        }
        Ok(ScoreOutput {
            image,
            pyramid: None,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_grid_lands_on_the_centre_crop_and_extends_at_the_edges() {
        // A 448×224 frame preprocessed to 224: resized to 448×224, crop columns 112..336.
        let g = CropGeometry::new(448, 224, 224);
        assert_eq!((g.resized_width, g.left), (448, 112));
        // A 2×2 map: left column 0, right column 1.
        let map = [0.0, 1.0, 0.0, 1.0];
        let mut out = vec![0f32; 448 * 224];
        upsample_to_frame(&map, 2, &g, 448, 224, &mut out);
        // Cell centres sit at crop x = 56 and 168, i.e. frame x = 168 and 280 (pixel centres
        // 167.5 and 279.5 are the nearest); left of the first centre is 0, right of the last 1.
        assert_eq!(out[0], 0.0);
        assert_eq!(out[167], 0.0);
        assert_eq!(out[447], 1.0);
        assert_eq!(out[280], 1.0);
        // Half-way between the centres (frame x = 224, pixel centre 223.5 → crop 111.5,
        // grid 111.5/112 − ½): 0.4955.
        assert!((out[223] - (111.5 / 112.0 - 0.5) as f32).abs() < 1e-6);
        // Every row is the same (the map is constant down each column).
        assert_eq!(out[223], out[100 * 448 + 223]);
    }
}
