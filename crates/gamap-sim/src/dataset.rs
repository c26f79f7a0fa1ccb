//! Training data for the project's own image–text model: simulator views cut into the GAMap
//! patch pyramid, each patch saved as the square image the model sees, with the ground-truth
//! part and category fractions it shows.
//!
//! Captions are *not* made here: the Python training script turns the label fractions into
//! captions, so the caption rules live in one place and can change without re-rendering.
//!
//! Geometry, matching what perception does at inference:
//! - level k (1-based) cuts the frame into n × n patches, n = 2^(k-1); patch (r, c) covers
//!   x ∈ [⌊c·W/n⌋, ⌊(c+1)·W/n⌋), y likewise ([`patch_bounds`]),
//!   numbered row-major;
//! - each patch goes through CLIP's preprocessing geometry: resize the short side to S
//!   (long side `⌊S·long/short⌋`, torchvision's rule), centre crop S × S (offset
//!   `round_half_even((long' − S)/2)`). [`crop_region`] maps that crop back to a rectangle of
//!   source pixels (fractional bounds), and the saved S × S image is the exact area average
//!   (box filter) of the source over each output pixel's footprint in that rectangle;
//! - label fractions are computed with the same area weights (`parts`, `categories`: what
//!   the image shows; `object_parts`: the same per `category/part` pair) and, as integer pixel counts, over the whole patch (`patch_parts`,
//!   `patch_categories`: the region GAMap paints with the patch's score). Pixels showing no
//!   surface count in neither, so each set of fractions sums to at most 1.
//!
//! Deterministic: the same spec and seed give byte-identical JSONL and PNG files (houses are
//! rendered in parallel, each view from its own named random stream).

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;

use image::RgbImage;
use nalgebra::Point2;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::env::SimConfig;
use crate::house::{HOUSE_GENERATOR_VERSION, House, generate_house};
use crate::nav::NavGrid;
use crate::render::{Frame, PrimitiveRenderer, ViewRenderer};
use gamap_task::geometry::{Pose2, wrap_angle};
use gamap_task::rng::SimRng;
use gamap_task::task::Category;
use gamap_task::task::truth::PartKind;

/// House seeds the committed evaluation splits use (`val`: 1000–1049, `val-mini` inside it).
/// Training data must not come from them.
pub const EVAL_HOUSES: std::ops::Range<u64> = 1000..1050;

/// What to render and how to cut it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DatasetSpec {
    /// House seeds, in output order.
    pub houses: Vec<u64>,
    /// Views rendered per house.
    pub views_per_house: usize,
    /// Pyramid levels (level k has 4^(k-1) patches).
    pub levels: usize,
    /// Side of the saved square patch images (the model's input size).
    pub size: u32,
    /// Seed of every view's random stream.
    pub seed: u64,
    /// Share of views aimed at an object (the rest face a random direction).
    pub aimed_fraction: f64,
    /// Camera and agent settings (the simulator's standard ones by default).
    pub camera: SimConfig,
}

impl DatasetSpec {
    /// A spec with the simulator's standard camera and half of the views aimed at objects.
    pub fn new(
        houses: Vec<u64>,
        views_per_house: usize,
        levels: usize,
        size: u32,
        seed: u64,
    ) -> Self {
        Self {
            houses,
            views_per_house,
            levels,
            size,
            seed,
            aimed_fraction: 0.5,
            camera: SimConfig::default(),
        }
    }

    /// Patches per view: 1 + 4 + … + 4^(levels-1).
    pub fn patches_per_view(&self) -> usize {
        (0..self.levels).map(|k| 1usize << (2 * k)).sum()
    }
}

/// Why a dataset cannot be made.
#[derive(Debug, thiserror::Error)]
pub enum DatasetError {
    /// Bad numbers in the spec.
    #[error("invalid dataset spec: {0}")]
    Spec(String),
    /// A house of an evaluation split was asked for.
    #[error(
        "house {0} belongs to the evaluation splits (seeds {start}..{end}); train on other houses, or pass --allow-eval-houses for evaluation-only data",
        start = EVAL_HOUSES.start,
        end = EVAL_HOUSES.end
    )]
    EvalHouse(u64),
    /// File system trouble.
    #[error("{path}: {source}")]
    Io {
        /// The file or folder.
        path: String,
        /// The error.
        source: std::io::Error,
    },
    /// PNG encoding trouble.
    #[error("{path}: {source}")]
    Image {
        /// The file.
        path: String,
        /// The error.
        source: image::ImageError,
    },
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> DatasetError + '_ {
    move |source| DatasetError::Io {
        path: path.display().to_string(),
        source,
    }
}

/// How a view was chosen.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ViewRecord {
    /// House seed.
    pub house: u64,
    /// View index within the house.
    pub view: usize,
    /// Agent X, metres.
    pub x: f64,
    /// Agent Y, metres.
    pub y: f64,
    /// Heading, degrees counter-clockwise from +X.
    pub yaw_deg: f64,
    /// The instance the view was aimed at (`None` for a random heading).
    pub aimed_instance: Option<u16>,
    /// That instance's category.
    pub aimed_category: Option<String>,
    /// Share of the frame's pixels showing the aimed instance.
    pub aimed_fraction: Option<f64>,
}

/// One patch: its image file and ground truth.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PatchRecord {
    /// PNG path relative to the dataset folder.
    pub file: String,
    /// House seed.
    pub house: u64,
    /// View index within the house.
    pub view: usize,
    /// Pyramid level, 1-based.
    pub level: usize,
    /// Patch index within the level, row-major.
    pub patch: usize,
    /// Patch row.
    pub row: usize,
    /// Patch column.
    pub col: usize,
    /// Patch bounds in frame pixels `[x0, x1, y0, y1)`.
    pub bounds: [usize; 4],
    /// Source rectangle of the square image `[x0, x1, y0, y1)` (fractional frame pixels).
    pub crop: [f64; 4],
    /// Part name → area-weighted share of the square image showing it.
    pub parts: BTreeMap<String, f64>,
    /// Category name → area-weighted share of the square image showing it.
    pub categories: BTreeMap<String, f64>,
    /// `category/part` → area-weighted share of the square image showing that part of an
    /// object of that category (e.g. `chair/backrest`).
    pub object_parts: BTreeMap<String, f64>,
    /// Part name → share of the whole patch's pixels.
    pub patch_parts: BTreeMap<String, f64>,
    /// Category name → share of the whole patch's pixels.
    pub patch_categories: BTreeMap<String, f64>,
}

/// Counts written to `dataset.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DatasetSummary {
    /// Houses rendered.
    pub houses: usize,
    /// Views rendered.
    pub views: usize,
    /// Patches written.
    pub patches: usize,
    /// Views aimed at an object.
    pub aimed_views: usize,
    /// Patches in which each category covers at least 5 % of the image.
    pub patches_with_category: BTreeMap<String, usize>,
    /// Patches in which each part covers at least 5 % of the image.
    pub patches_with_part: BTreeMap<String, usize>,
}

/// The source rectangle `[x0, x1, y0, y1)` (patch-local, fractional pixels) that CLIP-style
/// preprocessing (short side → `size`, centre crop `size`²) keeps of a `w × h` patch.
pub fn crop_region(w: usize, h: usize, size: u32) -> [f64; 4] {
    let s = f64::from(size);
    let (wf, hf) = (w as f64, h as f64);
    // torchvision `Resize(size)`: short side = size, long side = int(size * long / short).
    let (rw, rh) = if w <= h {
        (s, (s * hf / wf).floor())
    } else {
        ((s * wf / hf).floor(), s)
    };
    // torchvision `CenterCrop(size)`: offset int(round((resized - size) / 2)), half to even.
    let left = ((rw - s) / 2.0).round_ties_even();
    let top = ((rh - s) / 2.0).round_ties_even();
    let (sx, sy) = (wf / rw, hf / rh);
    [left * sx, (left + s) * sx, top * sy, (top + s) * sy]
}

/// Per output pixel along one axis: the source indices it overlaps and their overlap lengths.
fn box_weights(lo: f64, hi: f64, out: usize, limit: usize) -> Vec<Vec<(usize, f64)>> {
    let step = (hi - lo) / out as f64;
    (0..out)
        .map(|i| {
            let a = lo + i as f64 * step;
            let b = lo + (i + 1) as f64 * step;
            let first = a.floor().max(0.0) as usize;
            let last = (b.ceil() as usize).min(limit);
            (first..last)
                .filter_map(|x| {
                    let w = b.min(x as f64 + 1.0) - a.max(x as f64);
                    (w > 1e-12).then_some((x, w))
                })
                .collect()
        })
        .collect()
}

/// Coverage of each source index by `[lo, hi)` (the sum of [`box_weights`] over outputs).
fn coverage(lo: f64, hi: f64, limit: usize) -> Vec<(usize, f64)> {
    let first = lo.floor().max(0.0) as usize;
    let last = (hi.ceil() as usize).min(limit);
    (first..last)
        .filter_map(|x| {
            let w = hi.min(x as f64 + 1.0) - lo.max(x as f64);
            (w > 1e-12).then_some((x, w))
        })
        .collect()
}

/// Area-average (box filter) of the frame's `[x0, x1) × [y0, y1)` rectangle into `size²`.
fn resample(frame: &Frame, rect: [f64; 4], size: u32) -> RgbImage {
    let (fw, fh) = (frame.width as usize, frame.height as usize);
    let s = size as usize;
    let wx = box_weights(rect[0], rect[1], s, fw);
    let wy = box_weights(rect[2], rect[3], s, fh);
    let mut out = RgbImage::new(size, size);
    for (i, ys) in wy.iter().enumerate() {
        for (j, xs) in wx.iter().enumerate() {
            let mut acc = [0.0f64; 3];
            let mut total = 0.0;
            for &(y, wyv) in ys {
                for &(x, wxv) in xs {
                    let w = wyv * wxv;
                    let p = 3 * (y * fw + x);
                    for (a, v) in acc.iter_mut().zip(&frame.rgb[p..p + 3]) {
                        *a += w * f64::from(*v);
                    }
                    total += w;
                }
            }
            let px = if total > 0.0 {
                acc.map(|a| (a / total).round().clamp(0.0, 255.0) as u8)
            } else {
                [0, 0, 0]
            };
            out.put_pixel(j as u32, i as u32, image::Rgb(px));
        }
    }
    out
}

/// Label shares of one frame region: parts, categories, and (category, part) pairs.
struct Fractions {
    parts: BTreeMap<String, f64>,
    categories: BTreeMap<String, f64>,
    object_parts: BTreeMap<String, f64>,
}

/// Label shares of a frame region under per-pixel weights `wx(x)·wy(y)`.
fn label_fractions(
    frame: &Frame,
    house: &House,
    xs: &[(usize, f64)],
    ys: &[(usize, f64)],
) -> Fractions {
    let fw = frame.width as usize;
    let n_parts = PartKind::ALL.len() + 1;
    // Weight per (category index, part id); part id 0 = none.
    let mut joint = vec![0.0f64; Category::ALL.len() * n_parts];
    let mut part_w = vec![0.0f64; n_parts];
    let mut cat_w = vec![0.0f64; Category::ALL.len()];
    let mut total = 0.0;
    let cat_index: Vec<Option<usize>> = std::iter::once(None)
        .chain(
            house
                .scene
                .instances
                .iter()
                .map(|inst| Category::ALL.iter().position(|c| *c == inst.category)),
        )
        .collect();
    for &(y, wyv) in ys {
        for &(x, wxv) in xs {
            let w = wyv * wxv;
            let i = y * fw + x;
            total += w;
            let part = usize::from(frame.part[i]);
            if part < n_parts {
                part_w[part] += w;
            }
            if let Some(Some(c)) = cat_index.get(usize::from(frame.instance[i])) {
                cat_w[*c] += w;
                if part < n_parts {
                    joint[c * n_parts + part] += w;
                }
            }
        }
    }
    let mut out = Fractions {
        parts: BTreeMap::new(),
        categories: BTreeMap::new(),
        object_parts: BTreeMap::new(),
    };
    if total > 0.0 {
        for (id, w) in part_w.iter().enumerate().skip(1) {
            if *w > 0.0
                && let Some(p) = PartKind::from_id(id as u16)
            {
                out.parts.insert(p.name().to_string(), w / total);
            }
        }
        for (ci, c) in Category::ALL.iter().enumerate() {
            if cat_w[ci] > 0.0 {
                out.categories
                    .insert(c.name().to_string(), cat_w[ci] / total);
            }
            for (id, w) in joint[ci * n_parts..(ci + 1) * n_parts]
                .iter()
                .enumerate()
                .skip(1)
            {
                if *w > 0.0
                    && let Some(p) = PartKind::from_id(id as u16)
                {
                    out.object_parts
                        .insert(format!("{}/{}", c.name(), p.name()), w / total);
                }
            }
        }
    }
    out
}

/// Cuts a frame into every pyramid patch: the square image the model sees and its labels.
/// `file` of each record is left empty.
pub fn cut_patches(
    frame: &Frame,
    house: &House,
    levels: usize,
    size: u32,
) -> Vec<(RgbImage, PatchRecord)> {
    let (w, h) = (frame.width as usize, frame.height as usize);
    let mut out = Vec::new();
    for level in 1..=levels {
        let n = 1usize << (level - 1);
        for row in 0..n {
            for col in 0..n {
                let (r0, r1, c0, c1) = patch_bounds(w, h, n, row, col);
                let local = crop_region(c1 - c0, r1 - r0, size);
                let crop = [
                    c0 as f64 + local[0],
                    c0 as f64 + local[1],
                    r0 as f64 + local[2],
                    r0 as f64 + local[3],
                ];
                let image = resample(frame, crop, size);
                let seen = label_fractions(
                    frame,
                    house,
                    &coverage(crop[0], crop[1], w),
                    &coverage(crop[2], crop[3], h),
                );
                let full_x: Vec<(usize, f64)> = (c0..c1).map(|x| (x, 1.0)).collect();
                let full_y: Vec<(usize, f64)> = (r0..r1).map(|y| (y, 1.0)).collect();
                let whole = label_fractions(frame, house, &full_x, &full_y);
                out.push((
                    image,
                    PatchRecord {
                        file: String::new(),
                        house: house.seed,
                        view: 0,
                        level,
                        patch: row * n + col,
                        row,
                        col,
                        bounds: [c0, c1, r0, r1],
                        crop,
                        parts: seen.parts,
                        categories: seen.categories,
                        object_parts: seen.object_parts,
                        patch_parts: whole.parts,
                        patch_categories: whole.categories,
                    },
                ));
            }
        }
    }
    out
}

/// Renders the standard agent camera at `pose` into `frame`.
fn render_view(renderer: &PrimitiveRenderer, config: &SimConfig, pose: Pose2, frame: &mut Frame) {
    renderer.render_agent_view(config, &pose, 0.0, frame);
}

/// Attempts at a view aimed at an object before settling for the last one.
const AIM_ATTEMPTS: usize = 4;
/// Share of the frame the aimed object must cover for an attempt to count.
const AIM_MIN_SHARE: f64 = 0.01;
/// Probability that an aimed view targets one of the six goal categories (when present).
const AIM_GOAL_PROBABILITY: f64 = 0.75;

/// Draws the pose of view `view` of `house` and renders it.
pub fn make_view(
    spec: &DatasetSpec,
    house: &House,
    renderer: &PrimitiveRenderer,
    nav: &NavGrid,
    view: usize,
    frame: &mut Frame,
) -> ViewRecord {
    let mut rng = SimRng::stream(
        spec.seed,
        &format!("sim-dataset/house-{}/view-{view}", house.seed),
    );
    let config = &spec.camera;
    let random_pose = |rng: &mut SimRng| {
        let p = nav
            .sample_navigable(rng)
            .unwrap_or_else(|| nalgebra::center(&house.scene.bounds_min, &house.scene.bounds_max));
        Pose2::new(
            p.x,
            p.y,
            rng.range(-std::f64::consts::PI, std::f64::consts::PI),
        )
    };
    let objects: Vec<_> = house.objects().collect();
    let goals: Vec<_> = objects
        .iter()
        .filter(|i| i.category.is_goal())
        .copied()
        .collect();
    if rng.chance(spec.aimed_fraction) && !objects.is_empty() {
        let target = if !goals.is_empty() && rng.chance(AIM_GOAL_PROBABILITY) {
            goals[rng.below(goals.len())]
        } else {
            objects[rng.below(objects.len())]
        };
        let mut best: Option<(Pose2, f64)> = None;
        for _ in 0..AIM_ATTEMPTS {
            let mut pose = None;
            for _ in 0..200 {
                let Some(p) = nav.sample_navigable(&mut rng) else {
                    break;
                };
                let d = (p - target.position).norm();
                if (1.0..=3.0).contains(&d) {
                    pose = Some(p);
                    break;
                }
            }
            let Some(p) = pose else { continue };
            let to: Point2<f64> = target.position;
            let yaw =
                wrap_angle((to.y - p.y).atan2(to.x - p.x) + rng.normal(0.0, 10f64.to_radians()));
            let pose = Pose2::new(p.x, p.y, yaw);
            render_view(renderer, config, pose, frame);
            let share = frame
                .instance
                .iter()
                .filter(|id| **id == target.id.0)
                .count() as f64
                / frame.instance.len().max(1) as f64;
            if best.is_none_or(|(_, s)| share > s) {
                best = Some((pose, share));
            }
            if share >= AIM_MIN_SHARE {
                break;
            }
        }
        if let Some((pose, share)) = best {
            render_view(renderer, config, pose, frame);
            return ViewRecord {
                house: house.seed,
                view,
                x: pose.x,
                y: pose.y,
                yaw_deg: pose.yaw.to_degrees(),
                aimed_instance: Some(target.id.0),
                aimed_category: Some(target.category.name().to_string()),
                aimed_fraction: Some(share),
            };
        }
    }
    let pose = random_pose(&mut rng);
    render_view(renderer, config, pose, frame);
    ViewRecord {
        house: house.seed,
        view,
        x: pose.x,
        y: pose.y,
        yaw_deg: pose.yaw.to_degrees(),
        aimed_instance: None,
        aimed_category: None,
        aimed_fraction: None,
    }
}

/// Patch `(row, col)` bounds at a level with `n × n` patches: `[r0, r1) × [c0, c1)`, the
/// perception pyramid's own geometry, so training patches are cut exactly as scored patches.
use gamap_task::geometry::patch_bounds;

/// Relative PNG path of a patch.
fn patch_file(house: u64, view: usize, level: usize, patch: usize) -> String {
    format!("patches/{house:05}/v{view:02}_l{level}_p{patch:02}.png")
}

/// Renders one house's views, writes its patch images under `out`, and returns its records.
fn house_records(
    spec: &DatasetSpec,
    seed: u64,
    out: &Path,
) -> Result<(Vec<ViewRecord>, Vec<PatchRecord>), DatasetError> {
    let house = generate_house(seed);
    let renderer = PrimitiveRenderer::new(&house.scene);
    let nav = NavGrid::build(&house.scene, spec.camera.nav);
    let dir = out.join(format!("patches/{seed:05}"));
    std::fs::create_dir_all(&dir).map_err(io_err(&dir))?;
    let mut frame = Frame::new(spec.camera.width, spec.camera.height);
    let mut views = Vec::with_capacity(spec.views_per_house);
    let mut patches = Vec::with_capacity(spec.views_per_house * spec.patches_per_view());
    for view in 0..spec.views_per_house {
        views.push(make_view(spec, &house, &renderer, &nav, view, &mut frame));
        for (image, mut record) in cut_patches(&frame, &house, spec.levels, spec.size) {
            record.view = view;
            record.file = patch_file(seed, view, record.level, record.patch);
            let path = out.join(&record.file);
            image.save(&path).map_err(|source| DatasetError::Image {
                path: path.display().to_string(),
                source,
            })?;
            patches.push(record);
        }
    }
    Ok((views, patches))
}

/// Checks a spec; `allow_eval_houses` lets houses of the evaluation splits through.
pub fn validate(spec: &DatasetSpec, allow_eval_houses: bool) -> Result<(), DatasetError> {
    if spec.houses.is_empty() || spec.views_per_house == 0 {
        return Err(DatasetError::Spec(
            "need at least one house and one view".into(),
        ));
    }
    if !(1..=5).contains(&spec.levels) {
        return Err(DatasetError::Spec(format!(
            "levels must be 1..=5, got {}",
            spec.levels
        )));
    }
    if !(8..=512).contains(&spec.size) {
        return Err(DatasetError::Spec(format!(
            "size must be 8..=512, got {}",
            spec.size
        )));
    }
    if !(0.0..=1.0).contains(&spec.aimed_fraction) {
        return Err(DatasetError::Spec(
            "aimed fraction must be in [0, 1]".into(),
        ));
    }
    let n = 1u32 << (spec.levels - 1);
    if spec.camera.width / n < 1 || spec.camera.height / n < 1 {
        return Err(DatasetError::Spec(
            "the frame is too small for that many levels".into(),
        ));
    }
    if !allow_eval_houses && let Some(h) = spec.houses.iter().find(|h| EVAL_HOUSES.contains(*h)) {
        return Err(DatasetError::EvalHouse(*h));
    }
    Ok(())
}

/// Renders the dataset into `out`: `patches/HOUSE/*.png`, `patches.jsonl` (one
/// [`PatchRecord`] per line, ordered by house, view, level, patch), `views.jsonl` (one
/// [`ViewRecord`] per view) and `dataset.json` (spec, command, counts). `progress` is called
/// with the number of houses done.
pub fn write_dataset(
    spec: &DatasetSpec,
    out: &Path,
    command: &str,
    allow_eval_houses: bool,
    progress: &(dyn Fn(usize) + Sync),
) -> Result<DatasetSummary, DatasetError> {
    validate(spec, allow_eval_houses)?;
    std::fs::create_dir_all(out).map_err(io_err(out))?;
    let done = std::sync::atomic::AtomicUsize::new(0);
    let per_house: Vec<_> = spec
        .houses
        .par_iter()
        .with_max_len(1)
        .map(|&seed| {
            let r = house_records(spec, seed, out);
            progress(done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1);
            r
        })
        .collect();
    let mut summary = DatasetSummary {
        houses: spec.houses.len(),
        views: 0,
        patches: 0,
        aimed_views: 0,
        patches_with_category: BTreeMap::new(),
        patches_with_part: BTreeMap::new(),
    };
    let write_lines = |name: &str| -> Result<(BufWriter<File>, std::path::PathBuf), DatasetError> {
        let path = out.join(name);
        Ok((
            BufWriter::new(File::create(&path).map_err(io_err(&path))?),
            path,
        ))
    };
    let (mut patch_w, patch_path) = write_lines("patches.jsonl")?;
    let (mut view_w, view_path) = write_lines("views.jsonl")?;
    for r in per_house {
        let (views, patches) = r?;
        for v in &views {
            summary.views += 1;
            summary.aimed_views += usize::from(v.aimed_instance.is_some());
            let line = serde_json::to_string(v).expect("view records serialise");
            writeln!(view_w, "{line}").map_err(io_err(&view_path))?;
        }
        for p in &patches {
            summary.patches += 1;
            for (name, f) in &p.categories {
                if *f >= 0.05 {
                    *summary
                        .patches_with_category
                        .entry(name.clone())
                        .or_default() += 1;
                }
            }
            for (name, f) in &p.parts {
                if *f >= 0.05 {
                    *summary.patches_with_part.entry(name.clone()).or_default() += 1;
                }
            }
            let line = serde_json::to_string(p).expect("patch records serialise");
            writeln!(patch_w, "{line}").map_err(io_err(&patch_path))?;
        }
    }
    patch_w.flush().map_err(io_err(&patch_path))?;
    view_w.flush().map_err(io_err(&view_path))?;
    let meta = serde_json::json!({
        "command": command,
        "spec": spec,
        "house_generator_version": HOUSE_GENERATOR_VERSION,
        "patches_per_view": spec.patches_per_view(),
        "geometry": "level k: n = 2^(k-1), patch (r, c) = x in [floor(c*W/n), floor((c+1)*W/n)), y likewise, row-major; \
                     image = area average of the CLIP resize-short-side + centre-crop square (crop, frame pixels)",
        "fractions": "parts/categories: area-weighted over the square image; patch_parts/patch_categories: over the whole patch; \
                      pixels with no surface count in neither",
        "part_names": PartKind::ALL.iter().map(|p| p.name()).collect::<Vec<_>>(),
        "category_names": Category::ALL.iter().map(|c| c.name()).collect::<Vec<_>>(),
        "counts": summary,
    });
    let meta_path = out.join("dataset.json");
    std::fs::write(
        &meta_path,
        serde_json::to_string_pretty(&meta).expect("metadata serialises") + "\n",
    )
    .map_err(io_err(&meta_path))?;
    Ok(summary)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crop_matches_torchvision_geometry() {
        // 640×480 → resize to 85×64 (int(64·640/480) = 85), crop left round(10.5) = 10.
        let r = crop_region(640, 480, 64);
        let sx = 640.0 / 85.0;
        assert_eq!(r, [10.0 * sx, 74.0 * sx, 0.0, 480.0]);
        // Square patches are kept whole.
        assert_eq!(crop_region(100, 100, 64), [0.0, 100.0, 0.0, 100.0]);
        // Portrait: 120 wide, 160 tall → 64×85, top 10.
        let r = crop_region(120, 160, 64);
        assert_eq!(r[0..2], [0.0, 120.0]);
        assert!((r[2] - 10.0 * 160.0 / 85.0).abs() < 1e-12);
    }

    #[test]
    fn box_weights_tile_the_interval() {
        let w = box_weights(2.5, 9.0, 4, 20);
        let total: f64 = w.iter().flatten().map(|(_, v)| v).sum();
        assert!((total - 6.5).abs() < 1e-12);
        let cov: f64 = coverage(2.5, 9.0, 20).iter().map(|(_, v)| v).sum();
        assert!((cov - 6.5).abs() < 1e-12);
        assert_eq!(w[0][0], (2, 0.5));
    }
}
