//! CLIP's image preprocessing, bit-exact with the Python pipeline on RGB8 input.
//!
//! CLIP (OpenAI and open_clip alike) runs torchvision's `Resize(size, BICUBIC)` on a PIL image,
//! then `CenterCrop(size)`, `ToTensor()` and `Normalize(mean, std)`. The resize is Pillow's
//! fixed-point separable convolution (`libImaging/Resample.c`), reproduced here exactly: the
//! `image` crate's cubic filters differ from it by up to 16 grey levels, which moves CLIP's
//! scores. Only the output window that survives the centre crop is computed, which gives the same
//! pixels (every output pixel depends only on its own coefficients) for less work.

use std::collections::HashMap;
use std::sync::{Arc, Mutex};

/// Pillow's fixed-point precision for 8-bit images: 32 bits minus 8 for the value minus 2 for
/// the filter's overshoot and sign.
const PRECISION_BITS: u32 = 32 - 8 - 2;

/// Why an image cannot be preprocessed.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum PreprocessError {
    /// A width or height of zero.
    #[error(
        "cannot preprocess a {width}×{height} image: images and patches need at least one pixel in each direction"
    )]
    Empty {
        /// Width in pixels.
        width: usize,
        /// Height in pixels.
        height: usize,
    },
    /// The buffer does not hold `width × height` RGB pixels.
    #[error(
        "an RGB8 image of {width}×{height} needs {expected} bytes but the buffer has {actual}: pass tightly packed RGB rows"
    )]
    BufferSize {
        /// Width in pixels.
        width: usize,
        /// Height in pixels.
        height: usize,
        /// `width × height × 3`.
        expected: usize,
        /// Buffer length.
        actual: usize,
    },
    /// A crop that leaves the image.
    #[error(
        "the region {width}×{height} at ({x0}, {y0}) does not fit in the {image_width}×{image_height} image"
    )]
    OutOfBounds {
        /// Left column.
        x0: usize,
        /// Top row.
        y0: usize,
        /// Region width.
        width: usize,
        /// Region height.
        height: usize,
        /// Image width.
        image_width: usize,
        /// Image height.
        image_height: usize,
    },
}

/// A rectangle of a tightly packed RGB8 image, borrowed (patches are regions of the frame, so
/// nothing is copied before the resize reads them).
#[derive(Clone, Copy, Debug)]
pub struct RgbRegion<'a> {
    data: &'a [u8],
    image_width: usize,
    image_height: usize,
    x0: usize,
    y0: usize,
    width: usize,
    height: usize,
}

impl<'a> RgbRegion<'a> {
    /// The whole `width × height` image in `data` (row-major RGB, 3 bytes a pixel).
    pub fn full(data: &'a [u8], width: usize, height: usize) -> Result<Self, PreprocessError> {
        let expected = width * height * 3;
        if data.len() != expected {
            return Err(PreprocessError::BufferSize {
                width,
                height,
                expected,
                actual: data.len(),
            });
        }
        if width == 0 || height == 0 {
            return Err(PreprocessError::Empty { width, height });
        }
        Ok(Self {
            data,
            image_width: width,
            image_height: height,
            x0: 0,
            y0: 0,
            width,
            height,
        })
    }

    /// The `width × height` sub-rectangle at `(x0, y0)` of this region.
    pub fn crop(
        &self,
        x0: usize,
        y0: usize,
        width: usize,
        height: usize,
    ) -> Result<Self, PreprocessError> {
        if width == 0 || height == 0 {
            return Err(PreprocessError::Empty { width, height });
        }
        if x0 + width > self.width || y0 + height > self.height {
            return Err(PreprocessError::OutOfBounds {
                x0,
                y0,
                width,
                height,
                image_width: self.width,
                image_height: self.height,
            });
        }
        Ok(Self {
            x0: self.x0 + x0,
            y0: self.y0 + y0,
            width,
            height,
            ..*self
        })
    }

    /// Region width in pixels.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Region height in pixels.
    pub fn height(&self) -> usize {
        self.height
    }

    /// Row `y` of the region, `width × 3` bytes.
    fn row(&self, y: usize) -> &'a [u8] {
        let start = ((self.y0 + y) * self.image_width + self.x0) * 3;
        &self.data[start..start + self.width * 3]
    }

    /// The region's pixels, tightly packed.
    pub fn to_vec(&self) -> Vec<u8> {
        debug_assert!(self.y0 + self.height <= self.image_height);
        (0..self.height)
            .flat_map(|y| self.row(y))
            .copied()
            .collect()
    }
}

/// Pillow's bicubic kernel (a = −0.5), support 2.
fn bicubic(x: f64) -> f64 {
    const A: f64 = -0.5;
    let x = x.abs();
    if x < 1.0 {
        ((A + 2.0) * x - (A + 3.0)) * x * x + 1.0
    } else if x < 2.0 {
        (((x - 5.0) * x + 8.0) * x - 4.0) * A
    } else {
        0.0
    }
}

/// Fixed-point filter taps for one resize direction (Pillow's `precompute_coeffs` followed by
/// `normalize_coeffs_8bpc`).
#[derive(Debug)]
struct Coefficients {
    /// Taps per output sample (the stride of `taps`).
    ksize: usize,
    /// Per output sample: first input index and number of taps used.
    bounds: Vec<(usize, usize)>,
    /// `ksize` fixed-point taps per output sample.
    taps: Vec<i32>,
}

impl Coefficients {
    fn new(in_size: usize, out_size: usize) -> Self {
        // Pillow computes the scale from float box edges; integer sizes are exact in f32.
        let scale = in_size as f64 / out_size as f64;
        let filterscale = scale.max(1.0);
        let support = 2.0 * filterscale;
        let ksize = support.ceil() as usize * 2 + 1;
        let mut bounds = Vec::with_capacity(out_size);
        let mut taps = vec![0i32; out_size * ksize];
        let mut weights = vec![0f64; ksize];
        for xx in 0..out_size {
            let center = (xx as f64 + 0.5) * scale;
            let ss = 1.0 / filterscale;
            // C's (int) casts truncate toward zero, as Rust's `as` does.
            let xmin = ((center - support + 0.5) as i64).max(0) as usize;
            let xmax = ((center + support + 0.5) as i64).min(in_size as i64) as usize;
            let count = xmax.saturating_sub(xmin).min(ksize);
            let mut ww = 0.0;
            for (x, w) in weights.iter_mut().enumerate().take(count) {
                *w = bicubic(((x + xmin) as f64 - center + 0.5) * ss);
                ww += *w;
            }
            for (x, w) in weights.iter().enumerate().take(count) {
                let k = if ww != 0.0 { w / ww } else { *w };
                let fixed = k * f64::from(1u32 << PRECISION_BITS);
                taps[xx * ksize + x] = if k < 0.0 {
                    (-0.5 + fixed) as i32
                } else {
                    (0.5 + fixed) as i32
                };
            }
            bounds.push((xmin, count));
        }
        Self {
            ksize,
            bounds,
            taps,
        }
    }

    fn taps(&self, i: usize) -> &[i32] {
        &self.taps[i * self.ksize..i * self.ksize + self.bounds[i].1]
    }
}

/// Pillow's `clip8`: drop the fraction (arithmetic shift = floor) and saturate.
#[inline]
fn clip8(acc: i32) -> u8 {
    (acc >> PRECISION_BITS).clamp(0, 255) as u8
}

/// Rounding bias added before the shift: Pillow starts every sum at one half.
const HALF: i32 = 1 << (PRECISION_BITS - 1);

/// Where a frame lands in the encoder input: resized so its short side is `size`, then
/// centre-cropped to `size × size`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct CropGeometry {
    /// Width after the resize.
    pub resized_width: usize,
    /// Height after the resize.
    pub resized_height: usize,
    /// First resized column kept by the crop.
    pub left: usize,
    /// First resized row kept by the crop.
    pub top: usize,
    /// Crop side (the encoder's input size).
    pub size: usize,
}

/// Python's `round` (half to even) of a non-negative half-integer or integer `n / 2`.
fn round_half_even_half(n: usize) -> usize {
    let (q, r) = (n / 2, n % 2);
    if r == 1 && q % 2 == 1 { q + 1 } else { q }
}

impl CropGeometry {
    /// torchvision's arithmetic: short side → `size`, long side `int(size · long / short)`
    /// (float division, truncated); crop offsets `int(round((resized − size) / 2))`.
    pub fn new(width: usize, height: usize, size: usize) -> Self {
        let (short, long) = if width <= height {
            (width, height)
        } else {
            (height, width)
        };
        let new_long = ((size * long) as f64 / short.max(1) as f64) as usize;
        let (resized_width, resized_height) = if width <= height {
            (size, new_long)
        } else {
            (new_long, size)
        };
        Self {
            resized_width,
            resized_height,
            left: round_half_even_half(resized_width.saturating_sub(size)),
            top: round_half_even_half(resized_height.saturating_sub(size)),
            size,
        }
    }
}

/// Bicubic resize of `src` to `out_w × out_h` exactly as Pillow does it, computing only the
/// output columns `cols` and rows `rows` (the others are not needed after a crop).
fn resample(
    src: &RgbRegion<'_>,
    out_w: usize,
    out_h: usize,
    cols: std::ops::Range<usize>,
    rows: std::ops::Range<usize>,
    horizontal: Option<&Coefficients>,
    vertical: Option<&Coefficients>,
) -> Vec<u8> {
    let win_w = cols.len();
    let win_h = rows.len();
    // Pillow skips a pass whose size does not change; such a pass would be the identity anyway.
    let need_h = out_w != src.width;
    let need_v = out_h != src.height;
    // Source rows the vertical pass reads, for the output rows wanted.
    let (y_first, y_last) = match (need_v, vertical) {
        (true, Some(v)) => {
            let first = v.bounds[rows.start].0;
            let last = (rows.clone())
                .map(|y| v.bounds[y].0 + v.bounds[y].1)
                .max()
                .unwrap_or(first);
            (first, last)
        }
        _ => (rows.start, rows.end),
    };
    // Horizontal pass into a u8 intermediate (clipped, as Pillow's intermediate image is).
    let tmp_rows = y_last - y_first;
    let mut tmp = vec![0u8; tmp_rows * win_w * 3];
    match (need_h, horizontal) {
        (true, Some(hc)) => {
            for (t, y) in (y_first..y_last).enumerate() {
                let line = src.row(y);
                let out = &mut tmp[t * win_w * 3..(t + 1) * win_w * 3];
                for (o, xx) in cols.clone().enumerate() {
                    let (xmin, _) = hc.bounds[xx];
                    let k = hc.taps(xx);
                    let px = &line[xmin * 3..(xmin + k.len()) * 3];
                    let (mut r, mut g, mut b) = (HALF, HALF, HALF);
                    for (w, p) in k.iter().zip(px.chunks_exact(3)) {
                        r += i32::from(p[0]) * w;
                        g += i32::from(p[1]) * w;
                        b += i32::from(p[2]) * w;
                    }
                    out[o * 3] = clip8(r);
                    out[o * 3 + 1] = clip8(g);
                    out[o * 3 + 2] = clip8(b);
                }
            }
        }
        _ => {
            for (t, y) in (y_first..y_last).enumerate() {
                let line = src.row(y);
                tmp[t * win_w * 3..(t + 1) * win_w * 3]
                    .copy_from_slice(&line[cols.start * 3..cols.end * 3]);
            }
        }
    }
    if !need_v {
        return tmp;
    }
    let vc = vertical.expect("a vertical pass always has its coefficients");
    let row_len = win_w * 3;
    let mut out = vec![0u8; win_h * row_len];
    let mut acc = vec![0i32; row_len];
    for (o, yy) in rows.enumerate() {
        let (ymin, _) = vc.bounds[yy];
        acc.fill(HALF);
        for (t, w) in vc.taps(yy).iter().enumerate() {
            let r = ymin + t - y_first;
            let line = &tmp[r * row_len..(r + 1) * row_len];
            for (a, p) in acc.iter_mut().zip(line) {
                *a += i32::from(*p) * w;
            }
        }
        for (d, a) in out[o * row_len..(o + 1) * row_len].iter_mut().zip(&acc) {
            *d = clip8(*a);
        }
    }
    out
}

/// Pillow's `Image.resize((out_w, out_h), Image.BICUBIC)` of an RGB image, tightly packed: the
/// whole-image form of the crop-and-resize above, kept for the tests that pin it to Pillow.
#[cfg(test)]
fn resize_bicubic(
    src: &RgbRegion<'_>,
    out_w: usize,
    out_h: usize,
) -> Result<Vec<u8>, PreprocessError> {
    if out_w == 0 || out_h == 0 {
        return Err(PreprocessError::Empty {
            width: out_w,
            height: out_h,
        });
    }
    let h = Coefficients::new(src.width, out_w);
    let v = Coefficients::new(src.height, out_h);
    Ok(resample(
        src,
        out_w,
        out_h,
        0..out_w,
        0..out_h,
        Some(&h),
        Some(&v),
    ))
}

/// CLIP's preprocessing for one encoder: resize, centre crop, normalise, CHW.
///
/// Filter taps are cached per (input size, output size), so the many same-size patches of a
/// pyramid reuse them.
#[derive(Debug)]
pub struct ClipPreprocessor {
    size: usize,
    /// `(v / 255 − mean) / std` per channel and byte value, in f32 as torchvision computes it.
    lut: [[f32; 256]; 3],
    coefficients: Mutex<HashMap<(usize, usize), Arc<Coefficients>>>,
}

impl ClipPreprocessor {
    /// A preprocessor for a `size × size` encoder input with these per-channel statistics.
    pub fn new(size: usize, mean: [f32; 3], std: [f32; 3]) -> Self {
        let mut lut = [[0f32; 256]; 3];
        for (c, table) in lut.iter_mut().enumerate() {
            for (v, x) in table.iter_mut().enumerate() {
                // ToTensor divides by 255 in f32; Normalize subtracts and divides in f32.
                *x = (v as f32 / 255.0 - mean[c]) / std[c];
            }
        }
        Self {
            size,
            lut,
            coefficients: Mutex::new(HashMap::new()),
        }
    }

    /// The encoder's input side.
    pub fn size(&self) -> usize {
        self.size
    }

    /// Where an image of this size lands in the encoder input.
    pub fn geometry(&self, width: usize, height: usize) -> CropGeometry {
        CropGeometry::new(width, height, self.size)
    }

    fn coefficients(&self, in_size: usize, out_size: usize) -> Arc<Coefficients> {
        let mut cache = self
            .coefficients
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        cache
            .entry((in_size, out_size))
            .or_insert_with(|| Arc::new(Coefficients::new(in_size, out_size)))
            .clone()
    }

    /// The resized and centre-cropped RGB8 pixels (`size × size × 3`): what torchvision hands
    /// to `ToTensor`.
    pub fn resize_crop(&self, src: &RgbRegion<'_>) -> Result<Vec<u8>, PreprocessError> {
        if src.width == 0 || src.height == 0 {
            return Err(PreprocessError::Empty {
                width: src.width,
                height: src.height,
            });
        }
        let g = self.geometry(src.width, src.height);
        let h = self.coefficients(src.width, g.resized_width);
        let v = self.coefficients(src.height, g.resized_height);
        Ok(resample(
            src,
            g.resized_width,
            g.resized_height,
            g.left..g.left + self.size,
            g.top..g.top + self.size,
            Some(&h),
            Some(&v),
        ))
    }

    /// Writes the normalised encoder input (CHW, `3 × size × size` floats) into `out`.
    pub fn preprocess_into(
        &self,
        src: &RgbRegion<'_>,
        out: &mut [f32],
    ) -> Result<(), PreprocessError> {
        let pixels = self.resize_crop(src)?;
        self.normalise_into(&pixels, out);
        Ok(())
    }

    /// Normalised CHW floats of resized-and-cropped RGB8 pixels.
    pub fn normalise_into(&self, pixels: &[u8], out: &mut [f32]) {
        let plane = self.size * self.size;
        debug_assert_eq!(out.len(), 3 * plane);
        let (r, rest) = out.split_at_mut(plane);
        let (g, b) = rest.split_at_mut(plane);
        for (i, p) in pixels.chunks_exact(3).enumerate() {
            r[i] = self.lut[0][usize::from(p[0])];
            g[i] = self.lut[1][usize::from(p[1])];
            b[i] = self.lut[2][usize::from(p[2])];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crop_geometry_follows_torchvision() {
        // 640×480: short 480 → 224, long int(224·640/480) = int(298.67) = 298; left round(37.0).
        let g = CropGeometry::new(640, 480, 224);
        assert_eq!(
            (g.resized_width, g.resized_height, g.left, g.top),
            (298, 224, 37, 0)
        );
        // 213×160 (a level-3 patch of 853 px): int(224·213/160) = int(298.2) = 298.
        assert_eq!(CropGeometry::new(213, 160, 224).resized_width, 298);
        // Portrait: width is the short side.
        let g = CropGeometry::new(100, 301, 224);
        assert_eq!((g.resized_width, g.resized_height), (224, 674));
        // (674 − 224) / 2 = 225 exactly.
        assert_eq!(g.top, 225);
        // Half-way offsets round to even: 75 / 2 = 37.5 → 38, 73 / 2 = 36.5 → 36.
        assert_eq!(round_half_even_half(75), 38);
        assert_eq!(round_half_even_half(73), 36);
        assert_eq!(round_half_even_half(0), 0);
    }

    #[test]
    fn bicubic_taps_are_normalised_and_same_size_passes_are_identity() {
        for (i, o) in [(640, 298), (120, 224), (7, 3), (224, 224)] {
            let c = Coefficients::new(i, o);
            for x in 0..o {
                let sum: i64 = c.taps(x).iter().map(|&k| i64::from(k)).sum();
                // Each tap rounds by at most one half unit.
                assert!(
                    (sum - (1 << PRECISION_BITS)).abs() <= c.taps(x).len() as i64,
                    "{i}->{o} at {x}: {sum}"
                );
            }
        }
        let c = Coefficients::new(5, 5);
        for x in 0..5 {
            let (xmin, _) = c.bounds[x];
            let taps = c.taps(x);
            let one = taps
                .iter()
                .enumerate()
                .find(|(_, k)| **k != 0)
                .map(|(t, _)| xmin + t);
            assert_eq!(one, Some(x));
            assert_eq!(taps.iter().filter(|k| **k != 0).count(), 1);
        }
    }

    #[test]
    fn a_flat_image_stays_flat_and_a_hand_computed_upsample_matches() {
        let data = vec![77u8; 6 * 4 * 3];
        let img = RgbRegion::full(&data, 6, 4).unwrap();
        let out = resize_bicubic(&img, 11, 9).unwrap();
        assert!(out.iter().all(|&v| v == 77));
        // 2 → 4 pixels in one row, values 0 and 255 (Pillow gives 0, 53, 202, 255). Output
        // x = 1: centre 0.75, taps at input centres 0.5 and 1.5: bicubic(−0.25) = 0.8672 and
        // bicubic(0.75) = 0.2266, normalised 0.7928 / 0.2072: 255 · 0.2072 = 52.8 → 53. Output
        // x = 0 has a negative lobe on the bright pixel and clips to 0.
        let data = [0u8, 0, 0, 255, 255, 255];
        let img = RgbRegion::full(&data, 2, 1).unwrap();
        let out = resize_bicubic(&img, 4, 1).unwrap();
        let reds: Vec<u8> = out.chunks(3).map(|p| p[0]).collect();
        assert_eq!(reds, vec![0, 53, 202, 255]);
    }

    #[test]
    fn bad_regions_are_refused_with_a_reason() {
        let data = vec![0u8; 4 * 3 * 3];
        let err = RgbRegion::full(&data, 4, 4).unwrap_err();
        assert!(err.to_string().contains("needs 48 bytes"), "{err}");
        let err = RgbRegion::full(&[], 0, 5).unwrap_err();
        assert!(err.to_string().contains("0×5"), "{err}");
        let img = RgbRegion::full(&data, 4, 3).unwrap();
        assert!(img.crop(3, 0, 2, 1).is_err());
        let sub = img.crop(1, 1, 2, 2).unwrap();
        assert_eq!((sub.width(), sub.height()), (2, 2));
    }

    #[test]
    fn windowed_crops_equal_a_full_resize_then_crop() {
        let (w, h) = (37usize, 23usize);
        let data: Vec<u8> = (0..w * h * 3).map(|i| ((i * 7919) % 251) as u8).collect();
        let img = RgbRegion::full(&data, w, h).unwrap();
        let pre = ClipPreprocessor::new(16, [0.0; 3], [1.0; 3]);
        let g = pre.geometry(w, h);
        let full = resize_bicubic(&img, g.resized_width, g.resized_height).unwrap();
        let crop = pre.resize_crop(&img).unwrap();
        for y in 0..16 {
            for x in 0..16 {
                for c in 0..3 {
                    assert_eq!(
                        crop[(y * 16 + x) * 3 + c],
                        full[((y + g.top) * g.resized_width + x + g.left) * 3 + c]
                    );
                }
            }
        }
    }
}
