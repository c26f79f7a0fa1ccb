//! Drawing on still pictures: rectangles, lines, discs and 8×8 bitmap text (font8x8's
//! public-domain glyphs), for the titles, legends and colour bars of [`crate::pictures`].

use image::{Rgb, RgbImage};

/// Side of a glyph, pixels (at scale 1).
pub const GLYPH: u32 = 8;

/// Pixels a text takes across at `scale` (one glyph per character).
pub fn text_width(text: &str, scale: u32) -> u32 {
    text.chars().count() as u32 * GLYPH * scale
}

/// `text` broken into lines of at most `max_px` across at `scale`, at spaces where it can be.
pub fn wrap_text(text: &str, max_px: u32, scale: u32) -> Vec<String> {
    let room = ((max_px / (GLYPH * scale)) as usize).max(1);
    let mut lines = Vec::new();
    let mut line = String::new();
    for word in text.split(' ') {
        let extra = usize::from(!line.is_empty());
        if line.chars().count() + extra + word.chars().count() > room && !line.is_empty() {
            lines.push(std::mem::take(&mut line));
        }
        if !line.is_empty() {
            line.push(' ');
        }
        line.push_str(word);
        while line.chars().count() > room {
            let rest: String = line.chars().skip(room).collect();
            lines.push(line.chars().take(room).collect());
            line = rest;
        }
    }
    if !line.is_empty() {
        lines.push(line);
    }
    lines
}

/// Draws `text` with its top-left corner at `(x, y)`, each glyph pixel a `scale`×`scale`
/// square; characters outside ASCII are drawn as their nearest ASCII ("–" as "-") or "?".
pub fn text(img: &mut RgbImage, x: i64, y: i64, text: &str, colour: [u8; 3], scale: u32) {
    let s = i64::from(scale.max(1));
    for (k, c) in text.chars().enumerate() {
        let c = match c {
            '–' | '—' | '−' => '-',
            '×' => 'x',
            c if c.is_ascii() => c,
            _ => '?',
        };
        let glyph = font8x8::legacy::BASIC_LEGACY[c as usize];
        let gx = x + k as i64 * 8 * s;
        for (row, bits) in glyph.iter().enumerate() {
            for col in 0..8 {
                // Bit 0 is the glyph's leftmost pixel.
                if bits & (1 << col) != 0 {
                    fill_rect(
                        img,
                        gx + col * s,
                        y + row as i64 * s,
                        scale.max(1),
                        scale.max(1),
                        colour,
                    );
                }
            }
        }
    }
}

/// Fills the `w`×`h` rectangle at `(x, y)`, clipped to the picture.
pub fn fill_rect(img: &mut RgbImage, x: i64, y: i64, w: u32, h: u32, colour: [u8; 3]) {
    let (iw, ih) = (i64::from(img.width()), i64::from(img.height()));
    for yy in y.max(0)..(y + i64::from(h)).min(ih) {
        for xx in x.max(0)..(x + i64::from(w)).min(iw) {
            img.put_pixel(xx as u32, yy as u32, Rgb(colour));
        }
    }
}

/// The outline of the `w`×`h` rectangle at `(x, y)`, one pixel wide.
pub fn outline_rect(img: &mut RgbImage, x: i64, y: i64, w: u32, h: u32, colour: [u8; 3]) {
    fill_rect(img, x, y, w, 1, colour);
    fill_rect(img, x, y + i64::from(h) - 1, w, 1, colour);
    fill_rect(img, x, y, 1, h, colour);
    fill_rect(img, x + i64::from(w) - 1, y, 1, h, colour);
}

/// A filled disc of radius `r` pixels centred on `(cx, cy)`.
pub fn disc(img: &mut RgbImage, cx: f64, cy: f64, r: f64, colour: [u8; 3]) {
    let reach = r.ceil() as i64;
    let (x0, y0) = (cx.round() as i64, cy.round() as i64);
    for dy in -reach..=reach {
        for dx in -reach..=reach {
            let (px, py) = (x0 + dx, y0 + dy);
            let (fx, fy) = (px as f64 - cx, py as f64 - cy);
            if fx * fx + fy * fy <= r * r {
                fill_rect(img, px, py, 1, 1, colour);
            }
        }
    }
}

/// A line `width` pixels wide from `a` to `b`.
pub fn line(img: &mut RgbImage, a: (f64, f64), b: (f64, f64), width: f64, colour: [u8; 3]) {
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let n = (dx.hypot(dy).ceil() as usize).max(1);
    for i in 0..=n {
        let t = i as f64 / n as f64;
        disc(img, a.0 + dx * t, a.1 + dy * t, width / 2.0, colour);
    }
}

/// Copies `src` into `dst` with its top-left corner at `(x, y)`, clipped.
pub fn blit(dst: &mut RgbImage, src: &RgbImage, x: i64, y: i64) {
    for (sx, sy, p) in src.enumerate_pixels() {
        let (dx, dy) = (x + i64::from(sx), y + i64::from(sy));
        if dx >= 0 && dy >= 0 && (dx as u32) < dst.width() && (dy as u32) < dst.height() {
            dst.put_pixel(dx as u32, dy as u32, *p);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn text_draws_the_glyphs_bits_left_to_right_at_scale() {
        let mut img = RgbImage::new(40, 20);
        text(&mut img, 0, 0, "I", [255, 0, 0], 2);
        // font8x8's "I": rows 0x1E (bits 1-4), 0x0C (bits 2, 3), …; at scale 2 each bit is a
        // 2×2 square.
        let glyph = font8x8::legacy::BASIC_LEGACY['I' as usize];
        for (row, bits) in glyph.iter().enumerate() {
            for col in 0..8u32 {
                let on = bits & (1 << col) != 0;
                for (x, y) in [(2 * col, 2 * row as u32), (2 * col + 1, 2 * row as u32 + 1)] {
                    assert_eq!(img.get_pixel(x, y).0 == [255, 0, 0], on, "({x}, {y})");
                }
            }
        }
        // Nothing beyond the glyph's 16 pixels.
        assert!((16..40).all(|x| (0..20).all(|y| img.get_pixel(x, y).0 == [0, 0, 0])));
        // Off-picture text is clipped, not a panic.
        text(&mut img, -100, 15, "clipped", [255, 255, 255], 3);
    }

    #[test]
    fn long_texts_are_wrapped_to_the_room_they_have() {
        assert_eq!(text_width("abc", 2), 48);
        let lines = wrap_text("the model's range on calib", 80, 1);
        // Ten characters a line: "the model's" (11) does not fit.
        assert_eq!(lines, ["the", "model's", "range on", "calib"]);
        assert!(lines.iter().all(|l| text_width(l, 1) <= 80));
        assert_eq!(wrap_text("abcdefghijkl", 40, 1), ["abcde", "fghij", "kl"]);
    }
}
