//! [`RerunRecorder`]: a [`StepObserver`] that logs every stage of every step to Rerun.
//!
//! Map layers live in one 2D space, `map/`, in *grid pixel* coordinates, north up: cell
//! `(row, col)` covers `[col, col + 1] × [rows - 1 - row, rows - row]`. Each layer image is
//! cropped (to the explored box, or the FMM window) and placed by a translation, so the layers
//! and the frontier, goal and path overlays line up at every step while each frame stays small.
//! Scores use one fixed colour scale per model (viridis from the model's measured low end,
//! dark purple, to its high end, yellow: [`ScoreScale`]) so frames compare; `legend/ga_score`
//! shows it beside the maps.

use crate::rerun;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use nalgebra::Point2;
use rerun::{
    Arrows2D, Boxes2D, ChannelDatatype, Clear, Color, DepthImage, EncodedDepthImage, EncodedImage,
    Image, ImageFormat, LineStrips2D, LineStrips3D, MediaType, Pinhole, Points2D, Points3D,
    Quaternion, RecordingStream, RecordingStreamBuilder, Scalars, SegmentationImage, SeriesPoints,
    TextDocument, TextLog, Transform3D, ViewCoordinates, blueprint::BlueprintActivation,
};

use crate::blueprint::{LayoutSpec, default_blueprint};
use crate::colour::score_color;
use crate::paths;
use crate::pictures::{self, scale_color, score_legend_picture, scoring_legend_picture};
use crate::viewer::spawn_options;
use gamap_agent::agent::{Agent, StepTrace};
use gamap_agent::config::{Config, Method, StoreyMode};
use gamap_agent::mapping::{CellBox, GridSpec, Maps};
use gamap_eval::failure::EpisodeFacts;
use gamap_eval::results::EpisodeRecord;
use gamap_eval::runner::StepObserver;
use gamap_perception::perception::scale::{scale_for, scale_of_scorer};
use gamap_perception::perception::{ScoreOutput, ScoreScale, compare_scorer_name, scorer_name};
use gamap_sim::env::Privileged;
use gamap_task::observation::Observation;
use rerun::datatypes::Rgba32;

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
    /// The ground-truth masks keep every this many pixels (both directions; 1 = all): at full
    /// size the two masks were half of what the web viewer holds of a long recording in memory.
    pub gt_stride: usize,
    /// Cells around the explored box that the map images keep.
    pub map_margin_cells: usize,
    /// Distance that maps to the top of the FMM colour scale, metres.
    pub fmm_max_m: f32,
    /// How RGB frames are stored: JPEG by default (a tenth of a noisy render's PNG; a long
    /// recording has to fit the web viewer's memory), PNG when every pixel matters, or raw.
    pub rgb: FrameEncoding,
    /// Log only the steps up to and including this one (`None`: all). The episode still runs to
    /// its end, and its outcome is logged at the last recorded step.
    pub last_step: Option<usize>,
}

impl Default for RecorderOptions {
    fn default() -> Self {
        Self {
            map_every: 1,
            score_stride: 4,
            point_stride: 16,
            ground_truth: true,
            gt_stride: 2,
            map_margin_cells: 10,
            fmm_max_m: 20.0,
            rgb: FrameEncoding::Jpeg { quality: 80 },
            last_step: None,
        }
    }
}

/// How the recorder stores camera RGB frames.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FrameEncoding {
    /// Lossy JPEG at this quality (1–100).
    Jpeg {
        /// JPEG quality, 1–100.
        quality: u8,
    },
    /// Lossless PNG (fast compression).
    Png,
    /// Raw RGB bytes (Rerun's LZ4 only).
    Raw,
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
    /// Digest of what each map layer path shows now (see [`Self::log_map_layer`]).
    last_layer: std::collections::HashMap<String, u64>,
    /// `map/fmm` is cleared (the last step had no plan).
    fmm_cleared: bool,
    /// The range GA scores are coloured on (the model's, for the configured scorer).
    score_scale: ScoreScale,
    /// The compared scorer's own range (`scorer = "both"`).
    compare_scale: Option<ScoreScale>,
    /// The range frontier values are coloured on: GAMap's are GA scores (`score_scale`);
    /// the value-map's are its own target scores, drawn on 0 to 1.
    frontier_scale: ScoreScale,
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
                // Bigger chunks than a live stream needs: each chunk carries its Arrow schema
                // (about 2 kB), which at the default 200 ms tick was a seventh of a long
                // recording. A file is read once it is finished, so latency does not matter.
                let rec = builder
                    .batcher_config(rerun::log::ChunkBatcherConfig {
                        flush_tick: Duration::from_secs(5),
                        flush_num_bytes: 16 * 1024 * 1024,
                        ..rerun::log::ChunkBatcherConfig::DEFAULT
                    })
                    .save(path)
                    .map_err(rerun_err)?;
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
        let score_scale = scale_for(&config.perception);
        let compare_scale = compare_method
            .as_deref()
            .map(|m| scale_of_scorer(&config.perception, m));
        let frontier_scale = if config.policy.method == Method::Gamap {
            score_scale.clone()
        } else {
            ScoreScale::unit("policy values (0 to 1)")
        };
        let mut recorder = Self {
            rec,
            enabled,
            options: RecorderOptions {
                map_every: options.map_every.max(1),
                score_stride: options.score_stride.max(1),
                point_stride: options.point_stride.max(1),
                gt_stride: options.gt_stride.max(1),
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
            last_layer: std::collections::HashMap::new(),
            fmm_cleared: false,
            score_scale,
            compare_scale,
            frontier_scale,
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
        let depth_range = rerun::components::ValueRange::new(
            f64::from(depth_mm(range.min)),
            f64::from(depth_mm(range.max)),
        );
        // The frames are PNG-encoded (the raw archetype only where encoding fails); the style
        // is logged for both, since each archetype reads its own components.
        let r = self.rec.log_static(
            paths::DEPTH,
            &DepthImage::update_fields()
                .with_depth_range(depth_range)
                .with_colormap(rerun::components::Colormap::Turbo),
        );
        self.note(r);
        let r = self.rec.log_static(
            paths::DEPTH,
            &EncodedDepthImage::update_fields()
                .with_depth_range(depth_range)
                .with_colormap(rerun::components::Colormap::Turbo),
        );
        self.note(r);
        // Score layers are 8-bit classes (1 byte a cell, where RGBA took 4): coloured on the
        // fixed scale by the map's annotation context, and the FMM field by its own (distance
        // to the goal).
        let scale = self.score_scale.clone();
        // The end classes also hold the clamped scores beyond the ends.
        let r = self.rec.log_static(
            paths::MAP,
            &score_classes(|t| {
                let v = scale.value_at(t);
                match t {
                    0.0 => format!("score <= {v:.3}"),
                    1.0 => format!("score >= {v:.3}"),
                    _ => format!("score {v:.3}"),
                }
            }),
        );
        self.note(r);
        // Each scorer's per-pixel images (Scoring tab) on its own scale, said beside them.
        let scorers: Vec<(String, ScoreScale)> =
            std::iter::once((self.method.clone(), scale.clone()))
                .chain(self.compare_method.clone().zip(self.compare_scale.clone()))
                .collect();
        for (method, s) in scorers {
            self.log_static_picture(
                paths::legend_scoring(&method),
                &scoring_legend_picture(&method, &s),
            );
        }
        // What the colours mean, in a view beside the maps.
        self.log_static_picture(paths::LEGEND_GA_SCORE.into(), &score_legend_picture(&scale));
        let r = self
            .rec
            .log_static(paths::MAP_OBSTACLE, &obstacle_classes());
        self.note(r);
        let max = self.options.fmm_max_m;
        let r = self.rec.log_static(
            paths::MAP_FMM,
            &score_classes(|v| format!("{:.2} m to the goal", (1.0 - v) * max)),
        );
        self.note(r);
        for (path, order) in [
            (paths::MAP_EXPLORED, MAP_DRAW_ORDER_EXPLORED),
            (paths::MAP_FMM, MAP_DRAW_ORDER_SCORES),
            (paths::MAP_GAMAP_MEAN, MAP_DRAW_ORDER_SCORES),
            (paths::MAP_OBSTACLE, MAP_DRAW_ORDER_OBSTACLE),
        ] {
            self.log_layer_style(path.to_string(), order, is_image_layer(path));
        }
    }

    /// A still picture (a legend), logged once.
    fn log_static_picture(&mut self, path: String, picture: &image::RgbImage) {
        let r = self.rec.log_static(
            path,
            &Image::from_rgb24(
                picture.as_raw().clone(),
                [picture.width(), picture.height()],
            ),
        );
        self.note(r);
    }

    /// A layer's stacking, logged for the archetype the layer is stored as (explored as an
    /// image, obstacles and scores as class images): components of an archetype an entity
    /// never logs would only make the viewer run that visualizer on it too.
    fn log_layer_style(&mut self, path: String, order: f32, image: bool) {
        let r = if image {
            self.rec.log_static(
                path,
                &Image::update_fields()
                    .with_opacity(1.0)
                    .with_draw_order(order),
            )
        } else {
            self.rec.log_static(
                path,
                &SegmentationImage::update_fields()
                    .with_opacity(1.0)
                    .with_draw_order(order),
            )
        };
        self.note(r);
    }

    fn log_first_step(&mut self, agent: &Agent, truth: &Privileged<'_>) {
        let channels = agent.attributes().channels();
        self.segments = paths::attribute_segments(&channels);
        for s in self.segments.clone() {
            self.log_layer_style(paths::map_gamap(&s), MAP_DRAW_ORDER_SCORES, false);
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
            // Scaled back to the camera's pixel size, so hovering reads camera pixels.
            let s = self.options.gt_stride as f32;
            for path in [paths::GT_INSTANCE, paths::GT_PART] {
                let r = self
                    .rec
                    .log_static(path, &Transform3D::from_scale([s, s, 1.0]));
                self.note(r);
            }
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
                self.log_layer_style(paths::on_storey(path, k), order, is_image_layer(path));
            }
            let r = self.rec.log_static(
                paths::on_storey(paths::MAP_OBSTACLE, k),
                &obstacle_classes(),
            );
            self.note(r);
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
        let encoded = match self.options.rgb {
            FrameEncoding::Jpeg { quality } => {
                jpeg_rgb(&obs.rgb, w, h, quality).map(|b| (b, MediaType::jpeg()))
            }
            FrameEncoding::Png => png_rgb(&obs.rgb, w, h).map(|b| (b, MediaType::png())),
            FrameEncoding::Raw => None,
        };
        match encoded {
            Some((bytes, media)) => {
                self.log(paths::RGB, &EncodedImage::new(bytes).with_media_type(media))
            }
            None => self.log(paths::RGB, &Image::from_rgb24(obs.rgb.clone(), [w, h])),
        }
        // Millimetres in 16 bits (finer than the sensor's noise), as a 16-bit PNG: a fifth of
        // the raw frame.
        let mm: Vec<u16> = obs.depth.iter().map(|&d| depth_mm(d)).collect();
        match png_depth_mm(&mm, w, h) {
            Some(png) => self.log(
                paths::DEPTH,
                &EncodedDepthImage::new(png).with_media_type(MediaType::png()),
            ),
            None => {
                let bytes: Vec<u8> = mm.iter().flat_map(|v| v.to_le_bytes()).collect();
                self.log(
                    paths::DEPTH,
                    &DepthImage::from_data_type_and_bytes(bytes, [w, h], ChannelDatatype::U16)
                        .with_meter(1000.0),
                );
            }
        }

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
                        scale_color(&self.score_scale, mean)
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
                let [r, g, b] = scale_color(&self.score_scale, mean);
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
        let scale = match &self.compare_scale {
            Some(compare) if method != self.method => compare.clone(),
            _ => self.score_scale.clone(),
        };
        for c in 0..img.channels {
            let (rgb, sw, sh) = crate::pictures::score_channel_rgb(img, c, s, &scale);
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

    /// Logs one map layer (and its storey copy) unless it shows exactly what the same path
    /// showed last: a map layer changes only where the agent sees something new, and the
    /// viewer shows the latest image at any step, so an unchanged layer costs nothing.
    fn log_map_layer(&mut self, layer: &MapLayer) {
        let digest = layer.digest();
        let mut targets = vec![layer.path.clone()];
        targets.extend(self.storey_copy(&layer.path));
        for path in targets {
            if self.last_layer.get(&path) == Some(&digest) {
                continue;
            }
            self.last_layer.insert(path.clone(), digest);
            self.log(
                path.clone(),
                &Transform3D::from_translation([layer.at[0] as f32, layer.at[1] as f32, 0.0]),
            );
            // Raw images, not PNG: a 2D view with an encoded image in it is sized far larger
            // than its content (the map a small patch in a corner: tried with the web viewer
            // 0.36.3). Score layers are 8-bit classes that the annotation context colours.
            match &layer.pixels {
                LayerPixels::Grey(data) => {
                    self.log(path, &Image::new(data.clone(), ImageFormat::l8(layer.size)))
                }
                LayerPixels::Classes(data) => self.log(
                    path,
                    &SegmentationImage::new(
                        data.clone(),
                        ImageFormat::segmentation(layer.size, ChannelDatatype::U8),
                    ),
                ),
            }
        }
    }

    fn log_map_layers(&mut self, trace: &StepTrace, maps: &Maps) {
        let segments: Vec<String> = (0..maps.channels()).map(|c| self.segment(c)).collect();
        let layers = map_layers(maps, trace, &segments, &self.options, &self.score_scale);
        for layer in &layers {
            self.log_map_layer(layer);
        }
        if trace.plan.is_none() {
            self.last_layer.remove(paths::MAP_FMM);
            if !self.fmm_cleared {
                self.log(paths::MAP_FMM, &Clear::flat());
            }
        }
        self.fmm_cleared = trace.plan.is_none();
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
            // The chosen one in the pictures' colour; the others in their value's.
            let [r, g, b] = if Some(i) == trace.chosen_frontier {
                pictures::CHOSEN_FRONTIER
            } else {
                f.value
                    .map_or([200, 200, 200], |v| scale_color(&self.frontier_scale, v))
            };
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
                .with_colors([rgb(pictures::GOAL)])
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
                .with_colors([rgb(pictures::PLAN)])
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
                .with_colors([rgb(pictures::AGENT)]),
        );
    }

    fn log_ground_truth(&mut self, obs: &Observation, truth: &Privileged<'_>) {
        let (w, h) = (
            obs.intrinsics.width as usize,
            obs.intrinsics.height as usize,
        );
        let s = self.options.gt_stride;
        let (sw, sh) = (w.div_ceil(s), h.div_ceil(s));
        for (path, mask) in [
            (paths::GT_INSTANCE, truth.instance_mask()),
            (paths::GT_PART, truth.part_mask()),
        ] {
            if mask.len() != w * h {
                continue;
            }
            let kept: Vec<u16> = (0..sh)
                .flat_map(|v| (0..sw).map(move |u| mask[v * s * w + u * s]))
                .collect();
            // One byte per pixel when every id fits (usual for parts, often for instances).
            let (bytes, datatype) = if kept.iter().all(|&v| v <= u16::from(u8::MAX)) {
                let bytes: Vec<u8> = kept.iter().map(|&v| v as u8).collect();
                (bytes, ChannelDatatype::U8)
            } else {
                let bytes: Vec<u8> = kept.iter().flat_map(|v| v.to_le_bytes()).collect();
                (bytes, ChannelDatatype::U16)
            };
            self.log(
                path,
                &SegmentationImage::new(
                    bytes,
                    ImageFormat::segmentation([sw as u32, sh as u32], datatype),
                ),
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

/// A map layer's pixels: grey levels, or RGBA with transparency where nothing is drawn.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub(crate) enum LayerPixels {
    /// One byte per cell.
    Grey(Vec<u8>),
    /// A class per cell (a score class, [`score_class`], or obstacle / none), coloured by the
    /// layer's annotation context.
    Classes(Vec<u8>),
}

/// One map layer as the recorder logs it: its entity path, placement (map pixels) and pixels
/// (rows north to south).
#[derive(Clone, Debug, PartialEq, Eq)]
pub(crate) struct MapLayer {
    pub path: String,
    pub at: [u32; 2],
    pub size: [u32; 2],
    pub pixels: LayerPixels,
}

impl MapLayer {
    fn digest(&self) -> u64 {
        use std::hash::{Hash, Hasher};
        let mut h = std::collections::hash_map::DefaultHasher::new();
        (self.at, self.size, &self.pixels).hash(&mut h);
        h.finish()
    }
}

/// The map layers of a step (explored, obstacles, each GAMap channel, their mean, the FMM
/// field when there is a plan), cropped to the explored box (the FMM field to its window);
/// scores as classes of their place on `scale`.
pub(crate) fn map_layers(
    maps: &Maps,
    trace: &StepTrace,
    segments: &[String],
    options: &RecorderOptions,
    scale: &ScoreScale,
) -> Vec<MapLayer> {
    let grid = *maps.grid();
    let mut layers = Vec::new();
    if let Some(b) = maps.explored_box() {
        let b = grow(b, options.map_margin_cells, &grid);
        let (w, h) = (b.width(), b.height());
        let at = map_translation(&grid, b.row_max, b.col_min);
        let size = [w as u32, h as u32];
        // Explored: grey on black (the bottom layer). Obstacles: class 1 (white) where there is
        // one, class 0 (transparent) elsewhere, so they stay visible on top of any score layer.
        let mut explored = Vec::with_capacity(w * h);
        let mut obstacle = Vec::with_capacity(w * h);
        for row in (b.row_min..=b.row_max).rev() {
            let cells = row * grid.cols + b.col_min..=row * grid.cols + b.col_max;
            explored.extend(
                maps.explored()[cells.clone()]
                    .iter()
                    .map(|&e| if e { 160 } else { 0 }),
            );
            for &o in &maps.obstacles()[cells] {
                obstacle.push(u8::from(o));
            }
        }
        let layer = |path: String, pixels: LayerPixels| MapLayer {
            path,
            at,
            size,
            pixels,
        };
        layers.push(layer(
            paths::MAP_EXPLORED.into(),
            LayerPixels::Grey(explored),
        ));
        layers.push(layer(
            paths::MAP_OBSTACLE.into(),
            LayerPixels::Classes(obstacle),
        ));
        let score_image = |values: &[f32]| -> Vec<u8> {
            let mut out = Vec::with_capacity(w * h);
            for row in (b.row_min..=b.row_max).rev() {
                out.extend(
                    values[row * grid.cols + b.col_min..=row * grid.cols + b.col_max]
                        .iter()
                        .map(|&v| score_class(scale.position(v))),
                );
            }
            out
        };
        for (c, segment) in segments.iter().enumerate() {
            let Some(values) = maps.channel(c) else {
                continue;
            };
            layers.push(layer(
                paths::map_gamap(segment),
                LayerPixels::Classes(score_image(values)),
            ));
        }
        layers.push(layer(
            paths::MAP_GAMAP_MEAN.into(),
            LayerPixels::Classes(score_image(maps.ga_scores())),
        ));
    }
    if let Some(plan) = &trace.plan {
        let field = &plan.field;
        let win = field.window();
        let values = field.values();
        let max = options.fmm_max_m;
        let mut data = Vec::with_capacity(win.rows * win.cols);
        for r in (0..win.rows).rev() {
            for &v in values.get(r * win.cols..(r + 1) * win.cols).unwrap_or(&[]) {
                // Near the goal is bright, far is dark (its own annotation context says how
                // far each class is).
                data.push(score_class(1.0 - (v / max).clamp(0.0, 1.0)));
            }
        }
        if data.len() == win.rows * win.cols && !data.is_empty() {
            layers.push(MapLayer {
                path: paths::MAP_FMM.into(),
                at: map_translation(&grid, win.row0 + win.rows - 1, win.col0),
                size: [win.cols as u32, win.rows as u32],
                pixels: LayerPixels::Classes(data),
            });
        }
    }
    layers
}

/// Whether a `map/` layer is stored as a plain image (explored) rather than a class image.
fn is_image_layer(path: &str) -> bool {
    path == paths::MAP_EXPLORED
}

/// The obstacle layer's classes: 1 is an obstacle (white), 0 none (transparent).
fn obstacle_classes() -> rerun::AnnotationContext {
    rerun::AnnotationContext::new([
        (0u16, "free or unknown", Rgba32::TRANSPARENT),
        (
            1u16,
            "obstacle",
            Rgba32::from_unmultiplied_rgba(255, 255, 255, 255),
        ),
    ])
}

/// A picture colour as a Rerun colour.
fn rgb([r, g, b]: [u8; 3]) -> Color {
    Color::from_rgb(r, g, b)
}

/// Score classes of the map layers: 0 for a cell never scored (transparent), else
/// 1 + its place on the colour scale ([`ScoreScale::position`], 0 to 1) in 254 steps.
pub(crate) fn score_class(v: f32) -> u8 {
    if v.is_finite() {
        1 + (v.clamp(0.0, 1.0) * 254.0).round() as u8
    } else {
        0
    }
}

/// The place on the colour scale (0 to 1) a class stands for (the middle of its step).
fn class_score(class: u8) -> f32 {
    f32::from(class.saturating_sub(1)) / 254.0
}

/// Colours and labels of the score classes: the fixed colour scale, each class labelled with
/// the value shown on hover (`label` of its place on the scale, 0 to 1).
fn score_classes(label: impl Fn(f32) -> String) -> rerun::AnnotationContext {
    let mut classes = vec![(0u16, "never scored".to_string(), Rgba32::TRANSPARENT)];
    for class in 1..=u8::MAX {
        let v = class_score(class);
        let [r, g, b] = score_color(v);
        classes.push((
            u16::from(class),
            label(v),
            Rgba32::from_unmultiplied_rgba(r, g, b, 255),
        ));
    }
    rerun::AnnotationContext::new(
        classes
            .iter()
            .map(|(id, l, c)| (*id, l.as_str(), *c))
            .collect::<Vec<_>>(),
    )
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

/// Placement (map pixels) of an image whose top row is grid row `top_row` and whose left
/// column is grid column `left_col`.
fn map_translation(grid: &GridSpec, top_row: usize, left_col: usize) -> [u32; 2] {
    [left_col as u32, (grid.rows - 1 - top_row) as u32]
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

/// The frame as a baseline JPEG at `quality` (1–100); `None` if the buffer does not match the
/// size.
pub fn jpeg_rgb(rgb: &[u8], w: u32, h: u32, quality: u8) -> Option<Vec<u8>> {
    use image::ImageEncoder as _;
    if w == 0 || h == 0 || rgb.len() != w as usize * h as usize * 3 {
        return None;
    }
    let mut out = Vec::with_capacity(rgb.len() / 10);
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut out, quality.clamp(1, 100))
        .write_image(rgb, w, h, image::ExtendedColorType::Rgb8)
        .ok()?;
    Some(out)
}

/// A depth frame in millimetres as a 16-bit grey PNG (what Rerun's encoded depth image reads,
/// integer units being millimetres); `None` if the buffer does not match the size.
pub fn png_depth_mm(mm: &[u16], w: u32, h: u32) -> Option<Vec<u8>> {
    // The encoder takes 16-bit samples in native byte order.
    let bytes: Vec<u8> = mm.iter().flat_map(|v| v.to_ne_bytes()).collect();
    encode_png(&bytes, w, h, image::ExtendedColorType::L16)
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
