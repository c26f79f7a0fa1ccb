//! The one colour map of scores, everywhere gamap draws them (recordings, map pictures, the
//! panel, `gamap score`'s pictures): viridis, so that frames and pictures compare. Where on it
//! a score falls is the model's measured range (`ScoreScale`, [`crate::pictures::scale_color`])
//! for runs, and `--scale` for `gamap score`.

/// Viridis sampled at 0, ¼, ½, ¾ and 1 (sRGB), interpolated linearly between the stops.
const VIRIDIS: [[f32; 3]; 5] = [
    [68.0, 1.0, 84.0],
    [59.0, 82.0, 139.0],
    [33.0, 145.0, 140.0],
    [94.0, 201.0, 98.0],
    [253.0, 231.0, 37.0],
];

/// Grey for a value that has no colour (NaN).
const NO_VALUE: [u8; 3] = [128, 128, 128];

/// The viridis colour of `t` in `[0, 1]` (clamped); NaN is mid grey.
pub fn viridis(t: f32) -> [u8; 3] {
    if t.is_nan() {
        return NO_VALUE;
    }
    let t = t.clamp(0.0, 1.0) * 4.0;
    let i = (t.floor() as usize).min(3);
    let f = t - i as f32;
    let (a, b) = (VIRIDIS[i], VIRIDIS[i + 1]);
    [0, 1, 2].map(|k| (a[k] + (b[k] - a[k]) * f).round() as u8)
}

/// Viridis of a place `t` on a score scale (0 to 1, clamped, so an infinite one is an end of
/// the scale); NaN is mid grey.
pub fn score_color(v: f32) -> [u8; 3] {
    viridis(v)
}

/// The heat-map colour of `value` on the fixed scale `[lo, hi]` (clamped); grey for NaN and
/// infinities (`gamap score`'s pictures).
pub fn heat_color(value: f32, lo: f32, hi: f32) -> [u8; 3] {
    if !value.is_finite() {
        return NO_VALUE;
    }
    viridis((value - lo) / (hi - lo).max(f32::EPSILON))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_scale_runs_through_viridis_stops_and_grey_marks_no_value() {
        assert_eq!(viridis(0.0), [68, 1, 84]);
        assert_eq!(viridis(0.5), [33, 145, 140]);
        assert_eq!(viridis(1.0), [253, 231, 37]);
        // Halfway between the stops at 3/4 and 1, rounded per channel.
        assert_eq!(viridis(0.875), [174, 216, 68]);
        assert_eq!(viridis(-3.0), viridis(0.0));
        assert_eq!(score_color(f32::INFINITY), viridis(1.0));
        assert_eq!(score_color(f32::NAN), [128, 128, 128]);
        assert_eq!(heat_color(f32::INFINITY, 0.0, 1.0), [128, 128, 128]);
        // The same value on a scale twice as wide sits halfway.
        assert_eq!(heat_color(0.5, -1.0, 2.0), viridis(0.5));
    }
}
