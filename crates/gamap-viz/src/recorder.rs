//! [`RerunRecorder`]: a [`StepObserver`] that logs every stage of every step to Rerun.
//!
//! Map layers live in one 2D space, `map/`, in *grid pixel* coordinates, north up: cell
//! `(row, col)` covers `[col, col + 1] × [rows - 1 - row, rows - row]`. Each layer image is
//! cropped (to the explored box, or the FMM window) and placed by a translation, so the layers
//! and the frontier, goal and path overlays line up at every step while each frame stays small.
//! Scores use one fixed colour scale (0 → dark purple, 1 → yellow, viridis) so frames compare.

use crate::rerun;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use nalgebra::Point2;
use rerun::{
    Arrows2D, Boxes2D, ChannelDatatype, Clear, Color, DepthImage, EncodedImage, Image, ImageFormat,
    LineStrips2D, LineStrips3D, MediaType, Pinhole, Points2D, Points3D, Quaternion,
    RecordingStream, RecordingStreamBuilder, Scalars, SegmentationImage, SeriesPoints,
    TextDocument, TextLog, Transform3D, ViewCoordinates, blueprint::BlueprintActivation,
};

use crate::blueprint::{LayoutSpec, default_blueprint};
use crate::colour::score_color;
use crate::paths;
use crate::viewer::spawn_options;
use gamap_agent::agent::{Agent, StepTrace};
use gamap_agent::config::{Config, StoreyMode};
use gamap_agent::mapping::{CellBox, GridSpec, Maps};
use gamap_eval::failure::EpisodeFacts;
use gamap_eval::results::EpisodeRecord;
use gamap_eval::runner::StepObserver;
use gamap_perception::perception::{ScoreOutput, compare_scorer_name, scorer_name};
use gamap_sim::env::Privileged;
use gamap_task::observation::Observation;

/// Where a recording goes.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Sink {
    /// Save to an `.rrd` file (parent folders are created).
    File(PathBuf),
    /// Spawn the Rerun viewer (`.venv/bin/rerun`, else `rerun` on `PATH`) and stream to it.
    Spawn,
    /// Stream to a running viewer or server at this URL, e.g. `rerun+http://127.0.0.1:9876/proxy`.
    Connect(String),
}

/// What the recorder logs and how often.
#[derive(Clone, Debug, PartialEq)]
pub struct RecorderOptions {
    /// Log the map layers (obstacle, explored, GAMap channels, FMM) every this many steps
    /// (1 = every step); overlays (frontiers, goal, path, agent) are logged every step.
    pub map_every: usize,
    /// Per-pixel score images are downsampled by this factor (1 = full resolution).
    pub score_stride: usize,
    /// Every this many pixels (both directions) of the depth image become a 3D point.
    pub point_stride: usize,
    /// Log the privileged ground truth under `gt/`.
    pub ground_truth: bool,
    /// Cells around the explored box that the map images keep.
    pub map_margin_cells: usize,
    /// Distance that maps to the top of the FMM colour scale, metres.
    pub fmm_max_m: f32,
    /// Store RGB frames PNG-encoded (lossless, about half the size of the raw frame after
    /// Rerun's LZ4; costs a few ms per frame) instead of raw.
    pub rgb_png: bool,
    /// Log only the steps up to and including this one (`None`: all). The episode still runs to
    /// its end, and its outcome is logged at the last recorded step.
    pub last_step: Option<usize>,
}

impl Default for RecorderOptions {
    fn default() -> Self {
        Self {
            map_every: 1,
            score_stride: 4,
            point_stride: 8,
            ground_truth: true,
            map_margin_cells: 10,
            fmm_max_m: 20.0,
            rgb_png: true,
            last_step: None,
        }
    }
}

/// Why a recording could not be made.
#[derive(Debug, thiserror::Error)]
pub enum VizError {
    /// `--spawn` without a viewer on `PATH`.
    #[error(
        "no Rerun viewer found (.venv/bin/rerun or rerun on PATH): run scripts/venv.sh, or `pip install rerun-sdk==0.36.3` (the crate's version), or record to a file with --record FILE.rrd"
    )]
    ViewerNotFound,
    /// The output file or folder could not be created.
    #[error("cannot create the recording {path}: {source}; check that the folder is writable")]
    File {
        /// The path asked for.
        path: PathBuf,
        /// What the OS said.
        source: std::io::Error,
    },
    /// The Rerun SDK refused (bad URL, sink failure, a log call that failed).
    #[error("Rerun: {0}")]
    Rerun(String),
}

/// What recording cost, for reports and benchmarks.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RecorderStats {
    /// Steps logged.
    pub steps: usize,
    /// Wall time spent in the recorder's `on_step` calls (building and handing over the data;
    /// compression and writing happen on Rerun's threads).
    pub log_time: Duration,
}

impl RecorderStats {
    /// Mean recorder time per step, milliseconds.
    pub fn ms_per_step(&self) -> f64 {
        if self.steps == 0 {
            0.0
        } else {
            self.log_time.as_secs_f64() * 1000.0 / self.steps as f64
        }
    }
}

/// Logs each [`StepTrace`] (and the episode's outcome) to Rerun on the `step` timeline.
/// Create one only when recording: without it a run pays nothing.
pub struct RerunRecorder {
    rec: RecordingStream,
    enabled: bool,
    options: RecorderOptions,
    method: String,
    /// The comparison scorer's name (`scorer = "both"`), logged beside `method`.
    compare_method: Option<String>,
    pyramid_levels: usize,
    segments: Vec<String>,
    trajectory: Vec<[f32; 3]>,
    started: bool,
    stats: RecorderStats,
    last_step_ms: Option<f64>,
    /// The (privileged) distance to the goal logged at each step, for the decisive markers.
    distances: Vec<(usize, f64)>,
    /// The agent keeps a map per storey (`[agent] storeys = "multi"`): each storey's layers
    /// also go to its own tree, `map/storey_<k>`.
    per_storey: bool,
    /// The storey of the step being logged.
    storey: usize,
    /// Storeys whose tree is set up (styles logged, a view in the layout).
    storeys_set_up: usize,
    error: Option<String>,
}

impl RerunRecorder {
    /// A recorder writing to `sink`, named `recording_name` (e.g. the episode id); logs the
    /// config under `episode/config`. The scoring method's name comes from the configured scorer.
    pub fn new(
        sink: &Sink,
        recording_name: &str,
        config: &Config,
        options: RecorderOptions,
    ) -> Result<Self, VizError> {
        let builder = RecordingStreamBuilder::new("gamap").recording_name(recording_name);
        let rerun_err = |e: rerun::RecordingStreamError| VizError::Rerun(e.to_string());
        let rec = match sink {
            Sink::File(path) => {
                if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
                    std::fs::create_dir_all(dir).map_err(|source| VizError::File {
                        path: path.clone(),
                        source,
                    })?;
                }
                // Fail here with the OS's reason rather than later inside the file sink.
                std::fs::File::create(path).map_err(|source| VizError::File {
                    path: path.clone(),
                    source,
                })?;
                let rec = builder.save(path).map_err(rerun_err)?;
                if !rec.is_enabled() {
                    // Disabled (RERUN=off): leave no empty file that looks like a recording.
                    std::fs::remove_file(path).ok();
                }
                rec
            }
            Sink::Spawn => {
                let options = spawn_options().ok_or(VizError::ViewerNotFound)?;
                builder.spawn_opts(&options).map_err(rerun_err)?
            }
            Sink::Connect(url) => builder.connect_grpc_opts(url.clone()).map_err(rerun_err)?,
        };
        Ok(Self::from_stream(rec, config, options))
    }

    /// A recorder on a stream made elsewhere (a memory sink, or [`RecordingStream::disabled`]).
    /// On a disabled stream every call returns at once: nothing is encoded or coloured.
    pub fn from_stream(rec: RecordingStream, config: &Config, options: RecorderOptions) -> Self {
        let enabled = rec.is_enabled();
        let method = scorer_name(&config.perception).to_string();
        let compare_method = compare_scorer_name(&config.perception).map(str::to_string);
        let mut recorder = Self {
            rec,
            enabled,
            options: RecorderOptions {
                map_every: options.map_every.max(1),
                score_stride: options.score_stride.max(1),
                point_stride: options.point_stride.max(1),
                ..options
            },
            method,
            compare_method,
            pyramid_levels: config.perception.levels,
            segments: Vec::new(),
            trajectory: Vec::new(),
            started: false,
            stats: RecorderStats::default(),
            last_step_ms: None,
            distances: Vec::new(),
            per_storey: config.agent.storeys == StoreyMode::Multi,
            storey: 0,
            storeys_set_up: 0,
            error: None,
        };
        if enabled {
            recorder.log_static_setup(config);
        }
        recorder
    }

    /// Whether this recorder logs anything (false on a disabled stream).
    pub fn is_enabled(&self) -> bool {
        self.enabled
    }

    /// The scoring method's name used under `scoring/<method>/`.
    pub fn method(&self) -> &str {
        &self.method
    }

    /// Costs so far.
    pub fn stats(&self) -> RecorderStats {
        self.stats
    }

    /// Flushes everything to the sink and reports the first logging error, if any.
    pub fn finish(self) -> Result<RecorderStats, VizError> {
        self.rec
            .flush_blocking()
            .map_err(|e| VizError::Rerun(format!("could not flush the recording: {e}")))?;
        match self.error {
            Some(e) => Err(VizError::Rerun(e)),
            None => Ok(self.stats),
        }
    }

    fn note<E: std::fmt::Display>(&mut self, r: Result<(), E>) {
        if let Err(e) = r
            && self.error.is_none()
        {
            self.error = Some(e.to_string());
        }
    }

    fn log(&mut self, path: impl Into<String>, data: &impl rerun::AsComponents) {
        let r = self.rec.log(path.into(), data);
        self.note(r);
    }

    /// What never changes: the config text, the world's up axis, the depth colour scale, and the
    /// map layers' stacking (explored at the bottom, score layers above it, obstacles on top; all
    /// opaque where drawn, since the viewer would otherwise halve the opacity of stacked images).
    fn log_static_setup(&mut self, config: &Config) {
        let text = format!("```toml\n{}```\n", config.to_toml());
        let r = self.rec.log_static(
            paths::EPISODE_CONFIG,
            &TextDocument::new(text).with_media_type(MediaType::markdown()),
        );
        self.note(r);
        let r = self
            .rec
            .log_static(paths::WORLD, &ViewCoordinates::RIGHT_HAND_Z_UP());
        self.note(r);
        // One depth colour scale for every frame: the sensor's range, not each frame's own.
        let range = config.sim.depth_range();
        let r = self.rec.log_static(
            paths::DEPTH,
            &DepthImage::update_fields()
                .with_depth_range(rerun::components::ValueRange::new(
                    f64::from(depth_mm(range.min)),
                    f64::from(depth_mm(range.max)),
                ))
                .with_colormap(rerun::components::Colormap::Turbo),
        );
        self.note(r);
        for (path, order) in [
            (paths::MAP_EXPLORED, MAP_DRAW_ORDER_EXPLORED),
            (paths::MAP_FMM, MAP_DRAW_ORDER_SCORES),
            (paths::MAP_GAMAP_MEAN, MAP_DRAW_ORDER_SCORES),
            (paths::MAP_OBSTACLE, MAP_DRAW_ORDER_OBSTACLE),
        ] {
            self.log_layer_style(path.to_string(), order);
        }
    }

    fn log_layer_style(&mut self, path: String, order: f32) {
        let r = self.rec.log_static(
            path,
            &Image::update_fields()
                .with_opacity(1.0)
                .with_draw_order(order),
        );
        self.note(r);
    }

    fn log_first_step(&mut self, agent: &Agent, truth: &Privileged<'_>) {
        let channels = agent.attributes().channels();
        self.segments = paths::attribute_segments(&channels);
        for s in self.segments.clone() {
            self.log_layer_style(paths::map_gamap(&s), MAP_DRAW_ORDER_SCORES);
        }
        self.send_blueprint();
        let mut text = String::from("| channel | attribute | path |\n|---|---|---|\n");
        for (c, (a, s)) in channels.iter().zip(&self.segments).enumerate() {
            text.push_str(&format!("| {c} | {a} | {} |\n", paths::map_gamap(s)));
        }
        let r = self.rec.log_static(
            paths::EPISODE_ATTRIBUTES,
            &TextDocument::new(text).with_media_type(MediaType::markdown()),
        );
        self.note(r);
        if self.options.ground_truth {
            let pts: Vec<[f32; 3]> = truth
                .view_points()
                .iter()
                .map(|p| [p.x as f32, p.y as f32, 0.02])
                .collect();
            let r = self.rec.log_static(
                paths::GT_VIEW_POINTS,
                &Points3D::new(pts)
                    .with_colors([Color::from_rgb(0, 200, 80)])
                    .with_radii([0.05]),
            );
            self.note(r);
        }
    }

    /// The layout for the channels and the storeys set up so far (sent again when a storey
    /// is added: the last one sent is the one a viewer opens the recording with).
    fn send_blueprint(&mut self) {
        let blueprint = default_blueprint(&LayoutSpec {
            method: &self.method,
            compare_method: self.compare_method.as_deref(),
            segments: &self.segments,
            ground_truth: self.options.ground_truth,
            pyramid_levels: self.pyramid_levels,
            storeys: self.storeys_set_up,
        });
        let r = blueprint.send(&self.rec, BlueprintActivation::default());
        self.note(r);
    }

    /// Gives the storeys up to `storey` their own tree: the layers' stacking, and a view each.
    fn set_up_storeys(&mut self, storey: usize) {
        if !self.per_storey || storey < self.storeys_set_up {
            return;
        }
        for k in self.storeys_set_up..=storey {
            for (path, order) in [
                (paths::MAP_EXPLORED, MAP_DRAW_ORDER_EXPLORED),
                (paths::MAP_GAMAP_MEAN, MAP_DRAW_ORDER_SCORES),
                (paths::MAP_OBSTACLE, MAP_DRAW_ORDER_OBSTACLE),
            ] {
                self.log_layer_style(paths::on_storey(path, k), order);
            }
        }
        self.storeys_set_up = storey + 1;
        self.send_blueprint();
    }

    /// Where a map layer or overlay is also logged: the current storey's tree, when there is
    /// one and it keeps that layer.
    fn storey_copy(&self, path: &str) -> Option<String> {
        (self.per_storey && paths::STOREY_LAYERS.contains(&path))
            .then(|| paths::on_storey(path, self.storey))
    }

    /// Logs a map overlay under `map/` and in the current storey's tree.
    fn log_map(&mut self, path: &str, data: &impl rerun::AsComponents) {
        if let Some(copy) = self.storey_copy(path) {
            self.log(copy, data);
        }
        self.log(path, data);
    }

    fn log_camera(&mut self, obs: &Observation, trace: &StepTrace) {
        let pose = obs.pose;
        let half = (pose.yaw / 2.0) as f32;
        self.log(
            paths::AGENT,
            &Transform3D::from_translation_rotation(
                [pose.x as f32, pose.y as f32, 0.0],
                Quaternion::from_xyzw([0.0, 0.0, half.sin(), half.cos()]),
            ),
        );
        // agent_from_camera = world_from_agent⁻¹ · world_from_camera.
        let world_from_agent = nalgebra::Isometry3::new(
            nalgebra::Vector3::new(pose.x, pose.y, 0.0),
            nalgebra::Vector3::z() * pose.yaw,
        );
        let a_c = world_from_agent.inverse() * obs.world_from_camera;
        let q = a_c.rotation.coords;
        let t = a_c.translation.vector;
        self.log(
            paths::CAMERA,
            &Transform3D::from_translation_rotation(
                [t.x as f32, t.y as f32, t.z as f32],
                Quaternion::from_xyzw([q.x as f32, q.y as f32, q.z as f32, q.w as f32]),
            ),
        );
        let k = &obs.intrinsics;
        let (w, h) = (k.width, k.height);
        // Rerun puts pixel centres at +0.5; ours are at the integer coordinates.
        self.log(
            paths::CAMERA,
            &Pinhole::from_focal_length_and_resolution(
                [k.fx as f32, k.fy as f32],
                [w as f32, h as f32],
            )
            .with_principal_point([k.cx as f32 + 0.5, k.cy as f32 + 0.5])
            .with_image_plane_distance(0.5),
        );
        match self
            .options
            .rgb_png
            .then(|| png_rgb(&obs.rgb, w, h))
            .flatten()
        {
            Some(png) => self.log(
                paths::RGB,
                &EncodedImage::new(png).with_media_type(MediaType::png()),
            ),
            None => self.log(paths::RGB, &Image::from_rgb24(obs.rgb.clone(), [w, h])),
        }
        // Millimetres in 16 bits: half the size of f32 metres, finer than the sensor's noise.
        let bytes: Vec<u8> = obs
            .depth
            .iter()
            .flat_map(|&d| depth_mm(d).to_le_bytes())
            .collect();
        self.log(
            paths::DEPTH,
            &DepthImage::from_data_type_and_bytes(bytes, [w, h], ChannelDatatype::U16)
                .with_meter(1000.0),
        );

        // Back-projected points, coloured by this frame's GA score (mean over channels), or by
        // their RGB before anything is scored.
        let s = self.options.point_stride;
        let mut positions = Vec::new();
        let mut colors = Vec::new();
        for v in (s / 2..h as usize).step_by(s) {
            for u in (s / 2..w as usize).step_by(s) {
                let i = v * w as usize + u;
                let Some(p) = obs.world_point(i) else {
                    continue;
                };
                positions.push([p.x as f32, p.y as f32, p.z as f32]);
                let color = match &trace.scores {
                    Some(out)
                        if out.image.channels > 0 && i < out.image.width * out.image.height =>
                    {
                        let img = &out.image;
                        let mean = (0..img.channels).map(|c| img.at(c, i)).sum::<f32>()
                            / img.channels as f32;
                        score_color(mean)
                    }
                    _ => [
                        obs.rgb.get(3 * i).copied().unwrap_or(0),
                        obs.rgb.get(3 * i + 1).copied().unwrap_or(0),
                        obs.rgb.get(3 * i + 2).copied().unwrap_or(0),
                    ],
                };
                colors.push(Color::from_rgb(color[0], color[1], color[2]));
            }
        }
        self.log(
            paths::POINTS,
            &Points3D::new(positions)
                .with_colors(colors)
                .with_radii([0.02]),
        );
        self.trajectory.push([pose.x as f32, pose.y as f32, 0.05]);
        self.log(
            paths::TRAJECTORY,
            &LineStrips3D::new([self.trajectory.clone()])
                .with_colors([Color::from_rgb(255, 120, 0)])
                .with_radii([0.02]),
        );
    }

    fn log_scores(&mut self, trace: &StepTrace, width: u32, height: u32) {
        if let Some(compare) = &trace.compare_scores {
            self.log_score_images(&compare.scorer, &compare.output);
        }
        let Some(out) = &trace.scores else { return };
        let method = self.method.clone();
        self.log_score_images(&method, out);
        let Some(pyramid) = &out.pyramid else { return };
        for (k, level) in pyramid.iter().enumerate() {
            let n = 1usize << k;
            let mut mins = Vec::with_capacity(level.len());
            let mut sizes = Vec::with_capacity(level.len());
            let mut labels = Vec::with_capacity(level.len());
            let mut colors = Vec::with_capacity(level.len());
            for (p, scores) in level.iter().enumerate() {
                let (row, col) = (p / n, p % n);
                let (r0, r1, c0, c1) = gamap_task::geometry::patch_bounds(
                    width as usize,
                    height as usize,
                    n,
                    row,
                    col,
                );
                mins.push([c0 as f32, r0 as f32]);
                sizes.push([(c1 - c0) as f32, (r1 - r0) as f32]);
                let label: Vec<String> = scores.iter().map(|v| format!("{v:.2}")).collect();
                labels.push(label.join(" "));
                let mean = if scores.is_empty() {
                    f32::NAN
                } else {
                    scores.iter().sum::<f32>() / scores.len() as f32
                };
                let [r, g, b] = score_color(mean);
                colors.push(Color::from_rgb(r, g, b));
            }
            self.log(
                paths::pyramid_level(k),
                &Boxes2D::from_mins_and_sizes(mins, sizes)
                    .with_labels(labels)
                    .with_colors(colors),
            );
        }
    }

    /// Per-attribute score images of one scoring method under `scoring/<method>/<attribute>`.
    fn log_score_images(&mut self, method: &str, out: &ScoreOutput) {
        let img = &out.image;
        let s = self.options.score_stride;
        for c in 0..img.channels {
            let (rgb, sw, sh) = crate::pictures::score_channel_rgb(img, c, s);
            let segment = self.segment(c);
            let path = paths::scoring(method, &segment);
            // Scaled back to the camera's pixel size, so hovering reads camera pixels and the
            // pyramid boxes line up.
            self.log(
                path.clone(),
                &Transform3D::from_scale([s as f32, s as f32, 1.0]),
            );
            self.log(path, &Image::from_rgb24(rgb, [sw as u32, sh as u32]));
        }
    }

    fn segment(&self, c: usize) -> String {
        self.segments
            .get(c)
            .cloned()
            .unwrap_or_else(|| format!("channel_{c}"))
    }

    /// One map layer: its placement and its pixels (`rgba`, else grey levels). Raw, not PNG:
    /// the viewer sizes a 2D view from its images' sizes, which it does not know for encoded
    /// images before decoding them (a PNG map then sits in a corner of an oversized view).
    fn log_map_image(
        &mut self,
        path: String,
        at: [f32; 3],
        data: Vec<u8>,
        size: [u32; 2],
        rgba: bool,
    ) {
        let image = if rgba {
            Image::from_rgba32(data, size)
        } else {
            Image::new(data, ImageFormat::l8(size))
        };
        let placement = Transform3D::from_translation(at);
        if let Some(copy) = self.storey_copy(&path) {
            self.log(copy.clone(), &placement);
            self.log(copy, &image);
        }
        self.log(path.clone(), &placement);
        self.log(path, &image);
    }

    fn log_map_layers(&mut self, trace: &StepTrace, maps: &Maps) {
        let grid = *maps.grid();
        if let Some(b) = maps.explored_box() {
            let b = grow(b, self.options.map_margin_cells, &grid);
            let (w, h) = (b.width(), b.height());
            let at = map_translation(&grid, b.row_max, b.col_min);
            // Explored: grey on black (the bottom layer). Obstacles: white, transparent
            // elsewhere, so they stay visible on top of any score layer.
            let mut explored = Vec::with_capacity(w * h);
            let mut obstacle = Vec::with_capacity(w * h * 4);
            for row in (b.row_min..=b.row_max).rev() {
                let cells = row * grid.cols + b.col_min..=row * grid.cols + b.col_max;
                explored.extend(
                    maps.explored()[cells.clone()]
                        .iter()
                        .map(|&e| if e { 160 } else { 0 }),
                );
                for &o in &maps.obstacles()[cells] {
                    obstacle.extend_from_slice(if o { &[255; 4] } else { &[0; 4] });
                }
            }
            let size = [w as u32, h as u32];
            self.log_map_image(paths::MAP_EXPLORED.into(), at, explored, size, false);
            self.log_map_image(paths::MAP_OBSTACLE.into(), at, obstacle, size, true);
            let score_image = |values: &[f32]| -> Vec<u8> {
                let mut out = Vec::with_capacity(w * h * 4);
                for row in (b.row_min..=b.row_max).rev() {
                    for &v in &values[row * grid.cols + b.col_min..=row * grid.cols + b.col_max] {
                        // Never scored: transparent, so the layers beneath show through.
                        if v.is_finite() {
                            let [cr, cg, cb] = score_color(v);
                            out.extend_from_slice(&[cr, cg, cb, 255]);
                        } else {
                            out.extend_from_slice(&[0, 0, 0, 0]);
                        }
                    }
                }
                out
            };
            for c in 0..maps.channels() {
                let Some(values) = maps.channel(c) else {
                    continue;
                };
                let data = score_image(values);
                let path = paths::map_gamap(&self.segment(c));
                self.log_map_image(path, at, data, size, true);
            }
            let data = score_image(maps.ga_scores());
            self.log_map_image(paths::MAP_GAMAP_MEAN.into(), at, data, size, true);
        }
        match &trace.plan {
            Some(plan) => {
                let field = &plan.field;
                let win = field.window();
                let values = field.values();
                let max = self.options.fmm_max_m;
                let mut data = Vec::with_capacity(win.rows * win.cols * 4);
                for r in (0..win.rows).rev() {
                    for &v in values.get(r * win.cols..(r + 1) * win.cols).unwrap_or(&[]) {
                        if v.is_finite() {
                            // Near the goal is bright, far is dark.
                            let [cr, cg, cb] = score_color(1.0 - (v / max).clamp(0.0, 1.0));
                            data.extend_from_slice(&[cr, cg, cb, 255]);
                        } else {
                            data.extend_from_slice(&[0, 0, 0, 0]);
                        }
                    }
                }
                if data.len() == win.rows * win.cols * 4 && !data.is_empty() {
                    let at = map_translation(&grid, win.row0 + win.rows - 1, win.col0);
                    let size = [win.cols as u32, win.rows as u32];
                    self.log_map_image(paths::MAP_FMM.into(), at, data, size, true);
                }
            }
            None => self.log(paths::MAP_FMM, &Clear::flat()),
        }
    }

    fn log_overlays(&mut self, obs: &Observation, trace: &StepTrace, grid: &GridSpec) {
        let mut positions = Vec::with_capacity(trace.frontiers.len());
        let mut labels = Vec::with_capacity(trace.frontiers.len());
        let mut colors = Vec::with_capacity(trace.frontiers.len());
        let mut radii = Vec::with_capacity(trace.frontiers.len());
        for (i, f) in trace.frontiers.iter().enumerate() {
            positions.push(map_point(grid, f.frontier.goal));
            labels.push(frontier_label(
                f.value,
                f.distance_m,
                Some(i) == trace.chosen_frontier,
            ));
            let [r, g, b] = f.value.map_or([200, 200, 200], score_color);
            colors.push(Color::from_rgb(r, g, b));
            // Map pixels (5 cm): big enough to see against the black unknown area.
            radii.push(if Some(i) == trace.chosen_frontier {
                5.0
            } else {
                3.0
            });
        }
        self.log_map(
            paths::MAP_FRONTIERS,
            &Points2D::new(positions)
                .with_labels(labels)
                .with_colors(colors)
                .with_radii(radii),
        );
        let goal: Vec<[f32; 2]> = trace.goal.iter().map(|&g| map_point(grid, g)).collect();
        // Labelled with the mode, so a goal that is not a frontier says why it was chosen.
        let goal_label: Vec<&str> = trace.goal.iter().map(|_| trace.mode.name()).collect();
        self.log_map(
            paths::MAP_GOAL,
            &Points2D::new(goal)
                .with_labels(goal_label)
                .with_colors([Color::from_rgb(255, 0, 255)])
                .with_radii([5.0]),
        );
        let path: Vec<[f32; 2]> = trace
            .plan
            .iter()
            .flat_map(|p| p.path.iter())
            .map(|&(r, c)| [c as f32 + 0.5, (grid.rows - r) as f32 - 0.5])
            .collect();
        let strips: Vec<Vec<[f32; 2]>> = if path.len() >= 2 {
            vec![path]
        } else {
            Vec::new()
        };
        self.log_map(
            paths::MAP_PATH,
            &LineStrips2D::new(strips)
                .with_colors([Color::from_rgb(255, 0, 255)])
                .with_radii([0.6]),
        );
        let me = map_point(grid, obs.pose.position());
        // 0.6 m long, pointing along the heading (north up: +y world is -y on the map).
        let heading = [
            (obs.pose.yaw.cos() * 12.0) as f32,
            -(obs.pose.yaw.sin() * 12.0) as f32,
        ];
        self.log_map(
            paths::MAP_AGENT,
            &Arrows2D::from_vectors([heading])
                .with_origins([me])
                .with_radii([1.5])
                .with_colors([Color::from_rgb(255, 120, 0)]),
        );
    }

    fn log_ground_truth(&mut self, obs: &Observation, truth: &Privileged<'_>) {
        let size = [obs.intrinsics.width, obs.intrinsics.height];
        for (path, mask) in [
            (paths::GT_INSTANCE, truth.instance_mask()),
            (paths::GT_PART, truth.part_mask()),
        ] {
            if mask.len() != (size[0] * size[1]) as usize {
                continue;
            }
            // One byte per pixel when every id fits (usual for parts, often for instances).
            let (bytes, datatype) = if mask.iter().all(|&v| v <= u16::from(u8::MAX)) {
                let bytes: Vec<u8> = mask.iter().map(|&v| v as u8).collect();
                (bytes, ChannelDatatype::U8)
            } else {
                let bytes: Vec<u8> = mask.iter().flat_map(|v| v.to_le_bytes()).collect();
                (bytes, ChannelDatatype::U16)
            };
            self.log(
                path,
                &SegmentationImage::new(bytes, ImageFormat::segmentation(size, datatype)),
            );
        }
    }
}

impl StepObserver for RerunRecorder {
    fn on_step(
        &mut self,
        observation: &Observation,
        trace: &StepTrace,
        agent: &Agent,
        truth: &Privileged<'_>,
    ) {
        if !self.enabled || self.options.last_step.is_some_and(|last| trace.step > last) {
            return;
        }
        let t0 = Instant::now();
        self.rec
            .set_time_sequence(paths::STEP_TIMELINE, trace.step as i64);
        if !self.started {
            self.started = true;
            self.log_first_step(agent, truth);
        }
        self.storey = trace.storey;
        self.set_up_storeys(trace.storey);
        self.log_camera(observation, trace);
        self.log_scores(
            trace,
            observation.intrinsics.width,
            observation.intrinsics.height,
        );
        let maps = agent.maps();
        if self.stats.steps.is_multiple_of(self.options.map_every) {
            self.log_map_layers(trace, maps);
        }
        self.log_overlays(observation, trace, maps.grid());
        if self.options.ground_truth {
            self.log_ground_truth(observation, truth);
        }
        let best = trace
            .frontiers
            .iter()
            .filter_map(|f| f.value)
            .fold(f32::NEG_INFINITY, f32::max);
        if best.is_finite() {
            self.log(paths::PLOT_BEST_FRONTIER, &Scalars::single(f64::from(best)));
        }
        if let Some(d) = truth.distance_to_goal().filter(|d| d.is_finite()) {
            self.log(paths::PLOT_DISTANCE_TO_GOAL, &Scalars::single(d));
            self.distances.push((trace.step, d));
        }
        self.log(
            paths::PLOT_STEP_TIME,
            &Scalars::single(trace.timings.total_s * 1000.0),
        );
        self.log(paths::PLOT_STOREY, &Scalars::single(trace.storey as f64));
        if let Some(ms) = self.last_step_ms {
            self.log(paths::PLOT_RECORD_TIME, &Scalars::single(ms));
        }
        let spent = t0.elapsed();
        self.stats.steps += 1;
        self.stats.log_time += spent;
        self.last_step_ms = Some(spent.as_secs_f64() * 1000.0);
    }

    fn on_end(&mut self, record: &EpisodeRecord, facts: &EpisodeFacts) {
        if !self.enabled {
            return;
        }
        let text = format!(
            "## Episode {} ({} in {})\n\n| | |\n|---|---|\n| method | {} |\n| success | {} |\n| SPL | {:.3} |\n| SoftSPL | {:.3} |\n| DTS | {:.2} m |\n| steps | {} |\n| path length | {:.2} m |\n| failure | {} |\n| target ever visible | {} |\n| target ever detected | {} |\n| called STOP | {} |\n",
            record.episode_id,
            record.category,
            record.scene_id,
            record.method,
            record.metrics.success,
            record.metrics.spl,
            record.metrics.soft_spl,
            record.metrics.dts,
            record.metrics.steps,
            record.metrics.path_length,
            record
                .failure
                .map_or_else(|| "none".to_string(), |f| f.to_string()),
            facts.target_ever_visible,
            facts.target_ever_detected,
            record.metrics.called_stop,
        );
        self.log(
            paths::EPISODE_OUTCOME,
            &TextDocument::new(text).with_media_type(MediaType::markdown()),
        );
        self.log_decisive(record);
    }
}

impl RerunRecorder {
    /// The steps that decided a failure, at those steps: a warning in the text log and a point
    /// on the distance-to-goal plot (where the distance is known; else at 0).
    fn log_decisive(&mut self, record: &EpisodeRecord) {
        if record.decisive.is_empty() {
            return;
        }
        let r = self.rec.log_static(
            paths::PLOT_DECISIVE,
            &SeriesPoints::new()
                .with_colors([Color::from_rgb(230, 40, 40)])
                .with_names(["decisive step"])
                .with_marker_sizes([6.0]),
        );
        self.note(r);
        let failure = record
            .failure
            .map_or_else(|| "unknown".to_string(), |f| f.to_string());
        for d in &record.decisive {
            self.rec
                .set_time_sequence(paths::STEP_TIMELINE, d.step as i64);
            let text = format!(
                "decisive step {} of this {failure} failure: {}",
                d.step,
                d.kind.describe()
            );
            self.log(
                paths::EPISODE_DECISIVE,
                &TextLog::new(text).with_level(rerun::components::TextLogLevel::WARN),
            );
            let at = self
                .distances
                .iter()
                .find(|(s, _)| *s == d.step)
                .map_or(0.0, |(_, v)| *v);
            self.log(paths::PLOT_DECISIVE, &Scalars::single(at));
        }
    }
}

/// Draw order of the explored layer (the viewer's default for images is -10).
const MAP_DRAW_ORDER_EXPLORED: f32 = -12.0;
/// Draw order of the score layers (GAMap channels, their mean, the FMM field).
const MAP_DRAW_ORDER_SCORES: f32 = -11.0;
/// Draw order of the obstacle layer, above the scores.
const MAP_DRAW_ORDER_OBSTACLE: f32 = -10.0;

/// A frontier's label: its value, and for the chosen one also its path distance (labels of
/// every frontier with distances overlap into an unreadable pile on a small map).
pub fn frontier_label(value: Option<f32>, distance_m: f32, chosen: bool) -> String {
    let v = value.map_or_else(|| "?".to_string(), |v| format!("{v:.2}"));
    if !chosen {
        return v;
    }
    if distance_m.is_finite() {
        format!("goal {v}, {distance_m:.1} m")
    } else {
        format!("goal {v}, unreachable")
    }
}

/// A depth in metres as whole millimetres (0 for invalid, saturating at 65.535 m).
pub fn depth_mm(d: f32) -> u16 {
    if d.is_finite() && d > 0.0 {
        (d * 1000.0).round().min(f32::from(u16::MAX)) as u16
    } else {
        0
    }
}

/// Map-space position (grid pixels, north up) of a world point.
pub fn map_point(grid: &GridSpec, p: Point2<f64>) -> [f32; 2] {
    [
        ((p.x - grid.origin.x) / grid.resolution) as f32,
        (grid.rows as f64 - (p.y - grid.origin.y) / grid.resolution) as f32,
    ]
}

/// Translation placing an image whose top row is grid row `top_row` and whose left column is
/// grid column `left_col`.
fn map_translation(grid: &GridSpec, top_row: usize, left_col: usize) -> [f32; 3] {
    [left_col as f32, (grid.rows - 1 - top_row) as f32, 0.0]
}

fn grow(b: CellBox, margin: usize, grid: &GridSpec) -> CellBox {
    CellBox {
        row_min: b.row_min.saturating_sub(margin),
        row_max: (b.row_max + margin).min(grid.rows - 1),
        col_min: b.col_min.saturating_sub(margin),
        col_max: (b.col_max + margin).min(grid.cols - 1),
    }
}

/// The frame as a PNG (fast compression: the recorder runs every step); `None` if the buffer does
/// not match the size, which then goes raw.
pub fn png_rgb(rgb: &[u8], w: u32, h: u32) -> Option<Vec<u8>> {
    encode_png(rgb, w, h, image::ExtendedColorType::Rgb8)
}

/// `data` (rows top to bottom, `w × h` pixels of `color`) as a PNG with fast compression;
/// `None` if the buffer does not match the size.
fn encode_png(data: &[u8], w: u32, h: u32, color: image::ExtendedColorType) -> Option<Vec<u8>> {
    use image::ImageEncoder as _;
    use image::codecs::png::{CompressionType, FilterType, PngEncoder};
    let bytes_per_pixel = usize::from(color.bits_per_pixel() / 8);
    if w == 0 || h == 0 || data.len() != w as usize * h as usize * bytes_per_pixel {
        return None;
    }
    let mut out = Vec::with_capacity(data.len() / 8);
    PngEncoder::new_with_quality(&mut out, CompressionType::Fast, FilterType::Adaptive)
        .write_image(data, w, h, color)
        .ok()?;
    Some(out)
}
