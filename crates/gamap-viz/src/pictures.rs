//! Still pictures of the maps for people: the demo's `gamap.png` and the panel's map preview
//! (one function draws both, [`ga_map_figure`]), the legend logged beside the recording's
//! maps ([`score_legend_picture`]), and the trajectory map's legend ([`with_legend`]).
//!
//! Scores are coloured on the model's measured [`ScoreScale`] (viridis from its low to its
//! high end), so that the differences that decide a frontier show and colours compare across
//! steps and episodes; every picture says what its colours mean.

use nalgebra::Point2;

use crate::colour::{score_color, viridis};
use crate::draw::{self, GLYPH};
use gamap_agent::agent::{Agent, StepTrace};
use gamap_agent::mapping::{Cell, CellBox, Frontier, Maps};
use gamap_perception::perception::{ScoreImage, ScoreScale};

/// Map colours: never seen.
pub const UNKNOWN: [u8; 3] = [0, 0, 0];
/// Seen, but no score projected there (floor the camera saw only below the scored band).
pub const EXPLORED_UNSCORED: [u8; 3] = [160, 160, 160];
/// An obstacle cell.
pub const OBSTACLE: [u8; 3] = [255, 255, 255];
/// Frontier cells.
pub const FRONTIER: [u8; 3] = [0, 255, 255];
/// The chosen frontier's cells.
pub const CHOSEN_FRONTIER: [u8; 3] = [255, 0, 255];
/// The agent: a disc.
pub const AGENT: [u8; 3] = [255, 40, 40];
/// The way the agent came (as it believes it moved).
pub const TRAJECTORY: [u8; 3] = [255, 150, 200];
/// The planned path to the goal.
pub const PLAN: [u8; 3] = [255, 150, 0];
/// The point the agent heads for (a frontier's goal cell or the detected target): azure, off
/// the viridis path (a yellow goal vanished over the high scores it usually stands on).
pub const GOAL: [u8; 3] = [0, 160, 255];
/// The outline of marks that must show on any colour.
const OUTLINE: [u8; 3] = [0, 0, 0];
/// Background and text of the figures.
const PAPER: [u8; 3] = [24, 24, 28];
const INK: [u8; 3] = [235, 235, 235];
const FAINT_INK: [u8; 3] = [170, 170, 175];

/// Space between the parts of a figure, pixels.
const GAP: u32 = 8;
/// Pixels per map cell of the fused map in a figure (its panels scale down from there).
const FUSED_PX: u32 = 2;
/// A map wider or taller than this many pixels at [`FUSED_PX`] is drawn at one pixel a cell
/// (a 30 m map at 5 cm would be 1,200 pixels at two).
const MAX_FUSED_SIDE: u32 = 640;

/// What is drawn over the fused map: the step's frontiers (`chosen` indexes them), the
/// agent, where it has been, its plan and its goal. Everything is the agent's own belief.
#[derive(Clone, Copy, Default)]
pub struct MapMarks<'a> {
    /// The step's frontiers.
    pub frontiers: &'a [&'a Frontier],
    /// Index into `frontiers` of the chosen one.
    pub chosen: Option<usize>,
    /// The agent's position.
    pub agent: Option<Point2<f64>>,
    /// The positions it has been at, in order.
    pub trajectory: &'a [Point2<f64>],
    /// The planned path, map cells `(row, col)` from the agent to the goal.
    pub plan: &'a [(usize, usize)],
    /// The point headed for.
    pub goal: Option<Point2<f64>>,
}

/// Steps of the colour scale in pictures: fine enough to look continuous, few enough that a
/// figure's colours fit a 256-colour palette ([`png_indexed`]).
pub const SCALE_STEPS: u32 = 200;

/// The colour of the place `t` (0 to 1) on the colour scale, in [`SCALE_STEPS`] steps.
fn stepped_color(t: f32) -> [u8; 3] {
    if t.is_nan() {
        return score_color(t);
    }
    let k = (t.clamp(0.0, 1.0) * (SCALE_STEPS - 1) as f32).round();
    viridis(k / (SCALE_STEPS - 1) as f32)
}

/// The colour of a score on `scale` (NaN: grey).
pub fn scale_color(scale: &ScoreScale, v: f32) -> [u8; 3] {
    stepped_color(scale.position(v))
}

/// `img` as an indexed-colour PNG (a third of the RGB bytes, and it compresses better: the
/// panel keeps one figure a step), or as an RGB PNG if it has more than 256 colours.
pub fn png_indexed(img: &image::RgbImage) -> Option<Vec<u8>> {
    let mut palette: Vec<[u8; 3]> = Vec::new();
    let mut index = std::collections::HashMap::new();
    let mut indices = Vec::with_capacity((img.width() * img.height()) as usize);
    // Runs of one colour are the rule (paper, map areas): look the colour up once a run.
    let mut last: Option<([u8; 3], u8)> = None;
    for p in img.pixels() {
        if let Some((colour, i)) = last
            && colour == p.0
        {
            indices.push(i);
            continue;
        }
        let next = palette.len();
        let i = *index.entry(p.0).or_insert_with(|| {
            palette.push(p.0);
            next
        });
        if i > 255 {
            return crate::recorder::png_rgb(img.as_raw(), img.width(), img.height());
        }
        last = Some((p.0, i as u8));
        indices.push(i as u8);
    }
    let mut out = Vec::new();
    let mut encoder = png::Encoder::new(&mut out, img.width(), img.height());
    encoder.set_color(png::ColorType::Indexed);
    encoder.set_depth(png::BitDepth::Eight);
    encoder.set_palette(palette.concat());
    // fdeflate: a fifth larger than zlib's default here, in two thirds of the time.
    encoder.set_compression(png::Compression::Fast);
    let mut writer = encoder.write_header().ok()?;
    writer.write_image_data(&indices).ok()?;
    writer.finish().ok()?;
    Some(out)
}

/// Channel `channel` of a score image on `scale`, every `stride`-th pixel in both directions:
/// the RGB8 bytes and their width and height (the recorder's score images and the panel's heat
/// maps).
pub fn score_channel_rgb(
    image: &ScoreImage,
    channel: usize,
    stride: usize,
    scale: &ScoreScale,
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
            rgb.extend_from_slice(&scale_color(scale, v));
        }
    }
    (rgb, w, h)
}

/// One map layer over the explored box, one pixel per cell, north up: obstacles white,
/// unknown black, explored cells coloured by `values` on `scale` (grey where not scored).
pub(crate) fn layer_image(
    maps: &Maps,
    b: CellBox,
    values: &[f32],
    scale: &ScoreScale,
) -> image::RgbImage {
    let grid = maps.grid();
    let (h, w) = (
        (b.row_max - b.row_min + 1) as u32,
        (b.col_max - b.col_min + 1) as u32,
    );
    let mut img = image::RgbImage::new(w, h);
    for (x, y, px) in img.enumerate_pixels_mut() {
        let i = grid.index(Cell::new(b.row_max - y as usize, b.col_min + x as usize));
        px.0 = if maps.obstacles()[i] {
            OBSTACLE
        } else if !maps.explored()[i] {
            UNKNOWN
        } else if values[i].is_finite() {
            scale_color(scale, values[i])
        } else {
            EXPLORED_UNSCORED
        };
    }
    img
}

/// The fused GA score (mean over channels) over the explored area, north up, two pixels per
/// cell, with `marks` drawn over it: the panel's and the demo's map "as of that step".
pub fn ga_map_picture(maps: &Maps, marks: &MapMarks<'_>, scale: &ScoreScale) -> image::RgbImage {
    let Some(b) = maps.explored_box() else {
        return image::RgbImage::new(1, 1);
    };
    let px = fused_px(b);
    let plain = layer_image(maps, b, maps.ga_scores(), scale);
    let (w, h) = (plain.width(), plain.height());
    let mut img =
        image::imageops::resize(&plain, w * px, h * px, image::imageops::FilterType::Nearest);
    draw_marks(&mut img, maps, b, px, marks);
    img
}

/// Pixels per cell of the fused map: [`FUSED_PX`], fewer for a map that would be too large.
pub(crate) fn fused_px(b: CellBox) -> u32 {
    let side = (b.row_max - b.row_min + 1).max(b.col_max - b.col_min + 1) as u32;
    FUSED_PX.min(MAX_FUSED_SIDE / side.max(1)).max(1)
}

/// Draws `marks` on a picture of box `b` at `px` pixels per cell.
fn draw_marks(img: &mut image::RgbImage, maps: &Maps, b: CellBox, px: u32, marks: &MapMarks<'_>) {
    let grid = *maps.grid();
    let p = f64::from(px);
    // A cell's top-left pixel, if it lies in the picture.
    let cell_pixel = |c: Cell| -> Option<(i64, i64)> {
        (b.row_min..=b.row_max).contains(&c.row).then_some(())?;
        (b.col_min..=b.col_max).contains(&c.col).then_some(())?;
        Some((
            (c.col - b.col_min) as i64 * i64::from(px),
            (b.row_max - c.row) as i64 * i64::from(px),
        ))
    };
    // A world point's position in the picture (the centre of its cell).
    let point_pixel = |q: Point2<f64>| -> (f64, f64) {
        let (row, col) = grid.world_to_cell_signed(q);
        (
            (col - b.col_min as i64) as f64 * p + p / 2.0,
            (b.row_max as i64 - row) as f64 * p + p / 2.0,
        )
    };
    for pair in marks.trajectory.windows(2) {
        draw::line(
            img,
            point_pixel(pair[0]),
            point_pixel(pair[1]),
            p,
            TRAJECTORY,
        );
    }
    let plan: Vec<(f64, f64)> = marks
        .plan
        .iter()
        .filter_map(|&(row, col)| cell_pixel(Cell::new(row, col)))
        .map(|(x, y)| (x as f64 + p / 2.0, y as f64 + p / 2.0))
        .collect();
    for pair in plan.windows(2) {
        draw::line(img, pair[0], pair[1], p, PLAN);
    }
    for (k, f) in marks.frontiers.iter().enumerate() {
        let colour = if Some(k) == marks.chosen {
            CHOSEN_FRONTIER
        } else {
            FRONTIER
        };
        for &c in &f.cells {
            if let Some((x, y)) = cell_pixel(c) {
                draw::fill_rect(img, x, y, px, px, colour);
            }
        }
    }
    if let Some(goal) = marks.goal {
        let (x, y) = point_pixel(goal);
        let r = 3.0 * p;
        for (colour, width) in [(OUTLINE, p.max(2.0) + 2.0), (GOAL, p.max(2.0))] {
            draw::line(img, (x - r, y - r), (x + r, y + r), width, colour);
            draw::line(img, (x - r, y + r), (x + r, y - r), width, colour);
        }
    }
    if let Some(agent) = marks.agent {
        let (x, y) = point_pixel(agent);
        draw::disc(img, x, y, 2.5 * p, AGENT);
    }
}

/// The values at the five ticks of a colour bar of `scale`, low end first: its ends and
/// quarters.
fn tick_labels(scale: &ScoreScale) -> [String; 5] {
    [0.0, 0.25, 0.5, 0.75, 1.0].map(|t| format!("{:.2}", scale.value_at(t)))
}

/// A vertical colour bar `height` pixels tall for `scale`, with five labelled ticks (high end
/// at the top), the labels to its right.
fn colour_bar(scale: &ScoreScale, height: u32) -> image::RgbImage {
    const BAR: u32 = 14;
    let labels = tick_labels(scale);
    let label_w = labels
        .iter()
        .map(|l| draw::text_width(l, 1))
        .max()
        .unwrap_or(0);
    let height = height.max(5 * GLYPH + 8);
    let mut img = image::RgbImage::from_pixel(BAR + 7 + label_w, height + GLYPH, image::Rgb(PAPER));
    let top = GLYPH / 2;
    for y in 0..height {
        let t = 1.0 - y as f32 / (height - 1).max(1) as f32;
        draw::fill_rect(&mut img, 0, i64::from(top + y), BAR, 1, stepped_color(t));
    }
    for (k, label) in labels.iter().enumerate() {
        let y = top + (height - 1) - (k as u32 * (height - 1)) / 4;
        draw::fill_rect(&mut img, i64::from(BAR), i64::from(y), 3, 1, INK);
        // A gap between the tick and its value, so that the tick does not read as a minus.
        draw::text(
            &mut img,
            i64::from(BAR + 7),
            i64::from(y) - i64::from(GLYPH / 2),
            label,
            INK,
            1,
        );
    }
    img
}

/// The legend's entries for a map picture: colour and meaning.
pub fn map_legend_entries() -> [([u8; 3], &'static str); 9] {
    [
        (UNKNOWN, "not seen yet"),
        (EXPLORED_UNSCORED, "seen, not scored"),
        (OBSTACLE, "obstacle"),
        (FRONTIER, "frontier"),
        (CHOSEN_FRONTIER, "chosen frontier"),
        (AGENT, "agent"),
        (TRAJECTORY, "where it went"),
        (PLAN, "planned path"),
        (GOAL, "goal it heads for"),
    ]
}

/// The legend's entries for the recording's map views (its overlays: frontier dots in their
/// value's colour, the agent an arrow; no trajectory, which the 3D view shows).
pub fn recording_legend_entries() -> [([u8; 3], &'static str); 8] {
    [
        (UNKNOWN, "not seen yet"),
        (EXPLORED_UNSCORED, "seen, not scored"),
        (OBSTACLE, "obstacle"),
        (viridis(0.5), "frontier: dot in its value's colour"),
        (CHOSEN_FRONTIER, "chosen frontier"),
        (AGENT, "agent (arrow: heading)"),
        (PLAN, "planned path"),
        (GOAL, "goal it heads for"),
    ]
}

/// A column of legend swatches with their meanings, `GLYPH + 4` pixels a row.
fn legend_column(entries: &[([u8; 3], &str)]) -> image::RgbImage {
    let row = GLYPH + 4;
    let w = entries
        .iter()
        .map(|(_, l)| draw::text_width(l, 1))
        .max()
        .unwrap_or(0)
        + GLYPH
        + 6;
    let mut img = image::RgbImage::from_pixel(w, row * entries.len() as u32, image::Rgb(PAPER));
    for (k, (colour, label)) in entries.iter().enumerate() {
        let y = i64::from(k as u32 * row);
        draw::fill_rect(&mut img, 0, y, GLYPH, GLYPH, *colour);
        draw::outline_rect(&mut img, 0, y, GLYPH, GLYPH, FAINT_INK);
        draw::text(&mut img, i64::from(GLYPH + 6), y, label, INK, 1);
    }
    img
}

/// Stacks pictures left to right (`horizontal`) or top to bottom, `GAP` apart, on the paper
/// colour, aligned at the top or left.
fn stack(parts: &[image::RgbImage], horizontal: bool) -> image::RgbImage {
    let along = |p: &image::RgbImage| if horizontal { p.width() } else { p.height() };
    let across = |p: &image::RgbImage| if horizontal { p.height() } else { p.width() };
    let length = parts.iter().map(along).sum::<u32>() + GAP * parts.len().saturating_sub(1) as u32;
    let breadth = parts.iter().map(across).max().unwrap_or(1);
    let (w, h) = if horizontal {
        (length, breadth)
    } else {
        (breadth, length)
    };
    let mut img = image::RgbImage::from_pixel(w.max(1), h.max(1), image::Rgb(PAPER));
    let mut at = 0i64;
    for p in parts {
        let (x, y) = if horizontal { (at, 0) } else { (0, at) };
        draw::blit(&mut img, p, x, y);
        at += i64::from(along(p) + GAP);
    }
    img
}

/// `items` in rows left to right (each row [`stack`]ed), a new row when the next item, `gap`
/// after the last, would pass `width`.
fn flow(items: Vec<image::RgbImage>, width: u32, gap: u32) -> Vec<image::RgbImage> {
    let mut rows = Vec::new();
    let mut row: Vec<image::RgbImage> = Vec::new();
    let mut used = 0;
    for item in items {
        if !row.is_empty() && used + gap + item.width() > width {
            rows.push(stack(&row, true));
            row.clear();
            used = 0;
        }
        used += item.width() + if row.is_empty() { 0 } else { gap };
        row.push(item);
    }
    if !row.is_empty() {
        rows.push(stack(&row, true));
    }
    rows
}

/// A picture with its title above it, wrapped to the picture's width (at least
/// [`MIN_TITLE_WIDTH`], so that a narrow map's name stays readable).
fn titled(picture: image::RgbImage, title: &str, colour: [u8; 3]) -> image::RgbImage {
    let w = picture.width().max(MIN_TITLE_WIDTH);
    stack_tight(&caption(title, w, colour), &picture)
}

/// The narrowest a titled picture is drawn, pixels (15 characters).
const MIN_TITLE_WIDTH: u32 = 120;

/// `top` above `bottom`, two pixels apart (a title and what it names).
fn stack_tight(top: &image::RgbImage, bottom: &image::RgbImage) -> image::RgbImage {
    let w = top.width().max(bottom.width());
    let mut img =
        image::RgbImage::from_pixel(w, top.height() + 2 + bottom.height(), image::Rgb(PAPER));
    draw::blit(&mut img, top, 0, 0);
    draw::blit(&mut img, bottom, 0, i64::from(top.height() + 2));
    img
}

/// Lines of text, `width` pixels across (wrapped).
fn caption(text: &str, width: u32, colour: [u8; 3]) -> image::RgbImage {
    let lines = draw::wrap_text(text, width, 1);
    let mut img = image::RgbImage::from_pixel(
        width.max(1),
        (lines.len() as u32 * (GLYPH + 2)).max(1),
        image::Rgb(PAPER),
    );
    for (k, line) in lines.iter().enumerate() {
        draw::text(
            &mut img,
            0,
            i64::from(k as u32 * (GLYPH + 2)),
            line,
            colour,
            1,
        );
    }
    img
}

/// The GA map for people, as the demo writes it (`gamap.png`) and the panel's preview shows it
/// each step: the fused score with `marks` over it, the colour bar of `scale` with its values
/// and what it was measured on, the legend, and below, each channel's map on the same scale,
/// named (`channels`, in the map's channel order). `step` names the step in the title.
pub fn ga_map_figure(
    maps: &Maps,
    channels: &[&str],
    marks: &MapMarks<'_>,
    scale: &ScoreScale,
    step: Option<usize>,
) -> image::RgbImage {
    let Some(b) = maps.explored_box() else {
        return caption("nothing mapped yet", 160, INK);
    };
    let fused = ga_map_picture(maps, marks, scale);
    let fused_h = fused.height();
    let fused = titled(
        fused,
        &match step {
            Some(n) => format!("GA score at step {n}: mean of {} channels", maps.channels()),
            None => format!("GA score: mean of {} channels", maps.channels()),
        },
        INK,
    );
    let bar = titled(colour_bar(scale, fused_h.clamp(96, 240)), "score", INK);
    let side = stack(&[bar, legend_column(&map_legend_entries())], false);
    let top = stack(&[fused, side], true);
    let scale_note = caption(
        &format!(
            "Colours: viridis from {:.2} (dark) to {:.2} (yellow), clamped; {}.",
            scale.lo, scale.hi, scale.source
        ),
        top.width(),
        FAINT_INK,
    );
    // The channels at half the fused map's resolution, as many to a row as fit its width.
    let mut panels = Vec::new();
    for c in 0..maps.channels() {
        let Some(values) = maps.channel(c) else {
            continue;
        };
        let img = layer_image(maps, b, values, scale);
        let px = (fused_px(b) / 2).max(1);
        let (w, h) = (img.width() * px, img.height() * px);
        let img = image::imageops::resize(&img, w, h, image::imageops::FilterType::Nearest);
        let name = channels.get(c).copied().unwrap_or("?");
        panels.push(titled(img, &format!("{c}: {name}"), INK));
    }
    let rows = flow(panels, top.width(), GAP);
    let mut parts = vec![top, scale_note];
    parts.extend(rows);
    with_margin(&stack(&parts, false))
}

/// Where the agent has been on each storey, as it believes: the trajectories of its step
/// figures.
#[derive(Clone, Debug, Default)]
pub struct StoreyTrails(Vec<Vec<Point2<f64>>>);

impl StoreyTrails {
    /// Adds the step's position to its storey's trail; that trail so far.
    pub fn push(&mut self, trace: &StepTrace) -> &[Point2<f64>] {
        if self.0.len() <= trace.storey {
            self.0.resize(trace.storey + 1, Vec::new());
        }
        let trail = &mut self.0[trace.storey];
        trail.push(trace.pose.position());
        trail
    }
}

/// [`ga_map_figure`] of the agent's map at a step: its frontiers (the chosen one marked), its
/// position, `trajectory` (where it has been on this storey), its planned path and goal.
pub fn step_figure(
    trace: &StepTrace,
    agent: &Agent,
    trajectory: &[Point2<f64>],
    scale: &ScoreScale,
) -> image::RgbImage {
    let frontiers: Vec<&Frontier> = trace.frontiers.iter().map(|f| &f.frontier).collect();
    let marks = MapMarks {
        frontiers: &frontiers,
        chosen: trace.chosen_frontier,
        agent: Some(trace.pose.position()),
        trajectory,
        plan: trace.plan.as_ref().map_or(&[], |p| p.path.as_slice()),
        goal: trace.goal,
    };
    ga_map_figure(
        agent.maps(),
        &agent.attributes().channels(),
        &marks,
        scale,
        Some(trace.step),
    )
}

/// A colour bar of `scale` laid across under `title`, its five values below it and where the
/// range comes from: the top of the recording's legends.
fn scale_strip(scale: &ScoreScale, title: &str) -> image::RgbImage {
    const WIDTH: u32 = 360;
    const BAR_H: u32 = 14;
    let mut bar = image::RgbImage::from_pixel(WIDTH, BAR_H + 4 + GLYPH, image::Rgb(PAPER));
    for x in 0..WIDTH {
        draw::fill_rect(
            &mut bar,
            i64::from(x),
            0,
            1,
            BAR_H,
            stepped_color(x as f32 / (WIDTH - 1) as f32),
        );
    }
    for (k, label) in (0u32..).zip(tick_labels(scale)) {
        let x = (k * (WIDTH - 1)) / 4;
        draw::fill_rect(&mut bar, i64::from(x), i64::from(BAR_H), 1, 3, INK);
        let room = i64::from(WIDTH.saturating_sub(draw::text_width(&label, 1)));
        let lx = (i64::from(x) - i64::from(draw::text_width(&label, 1) / 2)).clamp(0, room);
        draw::text(&mut bar, lx, i64::from(BAR_H + 4), &label, INK, 1);
    }
    stack(
        &[
            caption(title, WIDTH, INK),
            bar,
            caption(&scale.source, WIDTH, FAINT_INK),
        ],
        false,
    )
}

/// `body` on the paper colour with a margin all round.
fn with_margin(body: &image::RgbImage) -> image::RgbImage {
    let mut out = image::RgbImage::from_pixel(
        body.width() + 2 * GAP,
        body.height() + 2 * GAP,
        image::Rgb(PAPER),
    );
    draw::blit(&mut out, body, i64::from(GAP), i64::from(GAP));
    out
}

/// The legend logged beside the recording's maps: the colour bar of `scale` laid across, its
/// values, what it was measured on, and the map colours.
pub fn score_legend_picture(scale: &ScoreScale) -> image::RgbImage {
    let strip = scale_strip(scale, "GA score (viridis, clamped to this range)");
    let entries = recording_legend_entries();
    let (left, right) = entries.split_at(entries.len().div_ceil(2));
    let legend = stack(&[legend_column(left), legend_column(right)], true);
    with_margin(&stack(&[strip, legend], false))
}

/// The legend of one scorer's per-pixel score images (the Scoring tab): its colour bar.
pub fn scoring_legend_picture(scorer: &str, scale: &ScoreScale) -> image::RgbImage {
    with_margin(&scale_strip(
        scale,
        &format!("{scorer} scores per pixel (viridis, clamped)"),
    ))
}

/// `picture` with a legend strip below it: a swatch and a meaning per entry, as many to a line
/// as fit (the demo's trajectory map).
pub fn with_legend(picture: &image::RgbImage, entries: &[([u8; 3], String)]) -> image::RgbImage {
    let width = picture.width().max(200);
    let items: Vec<image::RgbImage> = entries
        .iter()
        .map(|(c, l)| legend_column(&[(*c, l.as_str())]))
        .collect();
    // Room between entries, so that a swatch reads with its own label.
    let legend = stack(&flow(items, width - 2 * GAP, 2 * GAP), false);
    let mut out = image::RgbImage::from_pixel(
        width,
        picture.height() + legend.height() + 2 * GAP,
        image::Rgb(PAPER),
    );
    draw::blit(&mut out, picture, 0, 0);
    draw::blit(
        &mut out,
        &legend,
        i64::from(GAP),
        i64::from(picture.height() + GAP),
    );
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use gamap_agent::mapping::MapParams;

    fn unit() -> ScoreScale {
        ScoreScale::unit("test")
    }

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
        let refs: Vec<&Frontier> = frontiers.iter().collect();
        let marks = MapMarks {
            frontiers: &refs,
            chosen: Some(1),
            agent: Some(start),
            ..MapMarks::default()
        };
        let img = ga_map_picture(&maps, &marks, &unit());
        let plain = ga_map_picture(&maps, &MapMarks::default(), &unit());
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
        // Everything else is the plain picture: two frontier cells (4 pixels each) and the
        // agent's disc of radius 5 px about its cell's centre.
        let changed = img
            .pixels()
            .zip(plain.pixels())
            .filter(|(a, b)| a != b)
            .count();
        let disc = (-6i32..=6)
            .flat_map(|dy| (-6i32..=6).map(move |dx| (dx, dy)))
            .filter(|(dx, dy)| {
                let (fx, fy) = (f64::from(*dx) - 0.0, f64::from(*dy) - 0.0);
                fx * fx + fy * fy <= 25.0
            })
            .count();
        assert_eq!(changed, 2 * 4 + disc);
    }

    #[test]
    fn scores_take_the_whole_colour_scale_between_the_models_ends() {
        let s = ScoreScale {
            lo: -0.3,
            hi: 0.25,
            source: String::new(),
        };
        assert_eq!(scale_color(&s, -0.3), viridis(0.0));
        assert_eq!(scale_color(&s, 0.25), viridis(1.0));
        // The middle, to one of the scale's steps (the figures' palette).
        assert_eq!(scale_color(&s, -0.025), stepped_color(0.5));
        let (m, want) = (stepped_color(0.5), viridis(0.5));
        assert!(
            (0..3).all(|k| m[k].abs_diff(want[k]) <= 2),
            "{m:?} vs {want:?}"
        );
        // Two frontier values a few hundredths apart: one colour on 0-1, two here.
        assert_eq!(score_color(-0.05), score_color(-0.11));
        assert_ne!(scale_color(&s, -0.05), scale_color(&s, -0.11));
        assert_eq!(scale_color(&s, f32::NAN), [128, 128, 128]);
    }

    #[test]
    fn the_figure_shows_the_fused_map_its_colour_bar_and_legend() {
        let start = Point2::new(0.0, 0.0);
        let mut maps = Maps::centered(start, MapParams::default()).unwrap();
        maps.mark_explored_disc(start, 1.5);
        let names = ["sitting", "backrest", "seat"];
        let scale = ScoreScale {
            lo: -0.3,
            hi: 0.25,
            source: "measured".into(),
        };
        let fig = ga_map_figure(&maps, &names, &MapMarks::default(), &scale, None);
        let fused = ga_map_picture(&maps, &MapMarks::default(), &scale);
        // Larger than the fused map: it holds the bar, the legend and the channel panels.
        assert!(fig.width() > fused.width() + 50);
        assert!(fig.height() > fused.height() + 40);
        // The fused map is drawn whole at the left margin, below its title's lines.
        let at = |oy: u32| {
            fused
                .enumerate_pixels()
                .all(|(x, y, p)| fig.get_pixel(GAP + x, oy + y) == p)
        };
        let lines = draw::wrap_text("GA score: mean of 0 channels", fused.width().max(120), 1);
        assert!(at(GAP + lines.len() as u32 * (GLYPH + 2) + 2));
        // The bar's ends are viridis' ends.
        let has = |c: [u8; 3]| fig.pixels().any(|p| p.0 == c);
        assert!(has(viridis(0.0)) && has(viridis(1.0)));
        // The legend's swatches are there.
        for (c, _) in map_legend_entries() {
            assert!(has(c), "legend colour {c:?}");
        }
        assert_eq!(maps.channels(), 0);
        // Its colours fit a palette: the indexed PNG decodes to the same pixels, smaller than
        // the RGB one.
        let indexed = png_indexed(&fig).unwrap();
        let back = image::load_from_memory(&indexed).unwrap().to_rgb8();
        assert!(back == fig);
        let rgb = crate::recorder::png_rgb(fig.as_raw(), fig.width(), fig.height()).unwrap();
        assert!(
            indexed.len() < rgb.len(),
            "{} vs {}",
            indexed.len(),
            rgb.len()
        );
    }

    #[test]
    fn a_legend_strip_keeps_the_picture_and_adds_one_swatch_per_entry() {
        let pic = image::RgbImage::from_pixel(300, 100, image::Rgb([10, 200, 30]));
        let entries = vec![
            ([255, 0, 0], "start".to_string()),
            ([0, 0, 255], "trajectory".to_string()),
        ];
        let out = with_legend(&pic, &entries);
        assert_eq!(out.width(), 300);
        assert!(out.height() > 100 + GLYPH);
        for (x, y, p) in pic.enumerate_pixels() {
            assert_eq!(out.get_pixel(x, y), p);
        }
        for (c, _) in &entries {
            let n = out.pixels().filter(|p| p.0 == *c).count() as u32;
            // The 8×8 swatch less its outline: 6×6.
            assert_eq!(n, 36, "swatch {c:?}");
        }
    }
}
