//! The agent's maps: obstacles, explored area, and the GAMap of attribute scores.
//!
//! Everything here is built from what the robot has ([`Observation`] and a [`ScoreImage`]);
//! nothing reads the simulator. One [`Maps::update`] back-projects the depth image once and
//! updates every map in that pass; work is proportional to the points and the cells they touch,
//! never to the whole grid.

use nalgebra::{Point2, Vector2};
use serde::{Deserialize, Serialize};

use super::frontier::{Frontier, FrontierParams, detect_frontiers};
use super::grid::{Cell, CellBox, GridError, GridSpec};
use gamap_perception::perception::ScoreImage;
use gamap_task::Observation;
use gamap_task::geometry::{DepthStats, Pose2, ProjectionError, ProjectionParams, for_each_sample};
use gamap_task::task::named_enum;

named_enum! {
    /// How a cell's score from a new frame is combined with its stored score.
    TemporalFusion("temporal fusion") {
        /// `M = max(M_t, M)`: the paper's default (HM3D 50.25 SR in its ablation).
        Max => "max",
        /// Running mean over the frames that observed the cell (paper ablation: 48.30 SR).
        Average => "average" | "avg" | "mean",
        /// The latest observing frame wins (paper ablation: 47.78 SR).
        Replacement => "replacement" | "replace",
    }
}

// `named_enum!` derives no Default, so it cannot be derived here.
#[allow(clippy::derivable_impls)]
impl Default for TemporalFusion {
    fn default() -> Self {
        TemporalFusion::Max
    }
}

impl TemporalFusion {
    /// Fuses `new` into `old`, where `old` came from `count_before` earlier frames
    /// (`count_before == 0` means the cell was never scored and `old` is ignored).
    pub fn fuse(self, old: f32, count_before: u32, new: f32) -> f32 {
        if count_before == 0 {
            return new;
        }
        match self {
            TemporalFusion::Max => old.max(new),
            TemporalFusion::Average => old + (new - old) / (count_before as f32 + 1.0),
            TemporalFusion::Replacement => new,
        }
    }
}

/// Mapping parameters; defaults follow the paper and its peers (SemExp, L3MVN) on Habitat.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct MapParams {
    /// Cell side in metres (peers: 5 cm).
    pub resolution: f64,
    /// Side of the square map centred on the start pose, metres. The agent does not know the
    /// house, so 48 m leaves 24 m of room in every direction.
    pub size_m: f64,
    /// Accepted depth range and pixel stride.
    pub projection: ProjectionParams,
    /// World Z of the floor (the world frame puts the floor at 0).
    pub floor_z: f64,
    /// Points at least this high above the floor are obstacles (L3MVN uses 0.25 m; anything
    /// above ~0.1 m blocks a Habitat agent).
    pub obstacle_min_height: f64,
    /// Points at most this high above the floor are obstacles (the agent's height).
    pub obstacle_max_height: f64,
    /// Obstacle points a cell needs, summed over frames, before it counts as an obstacle
    /// (raise above 1 to ignore isolated spurious returns).
    pub min_obstacle_hits: u16,
    /// How new scores combine with stored ones.
    pub fusion: TemporalFusion,
    /// Only points at most this high above the floor paint scores; `None` paints all (the paper).
    pub score_max_height: Option<f64>,
    /// Agent radius, metres (Habitat: 0.18): where a collision patch starts ahead of the centre.
    pub agent_radius: f64,
    /// Width of the obstacle patch marked on a collision, metres (about the agent's diameter).
    pub collision_width: f64,
    /// Depth along the heading of the collision patch, metres.
    pub collision_depth: f64,
    /// Keep every n-th projected point in the update report for visualisation (0 = none).
    pub trace_point_every: usize,
    /// Floor within this radius of the agent counts as explored (metres; 0 = off). The camera
    /// at 0.88 m with a 63° vertical view cannot see the floor nearer than ~1.4 m, nor anything
    /// nearer than the 0.5 m minimum depth, so frontiers at the agent's feet would never
    /// dissolve; the agent's own surroundings are known to it by having stood there.
    pub visited_radius_m: f64,
    /// With a clipping depth sensor (habitat's convention), a pixel at its far bound ends its
    /// column's free-space ray there, as habitat agents' fog of war does: the floor up to 5 m is
    /// free where nothing nearer blocks the column. Off, such pixels add nothing, exactly as
    /// the default sensor's zeros (written only when on, so configs from before it hash as they
    /// did).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub far_is_free: bool,
}

impl Default for MapParams {
    fn default() -> Self {
        Self {
            resolution: 0.05,
            size_m: 48.0,
            projection: ProjectionParams {
                stride: 2,
                ..ProjectionParams::default()
            },
            floor_z: 0.0,
            obstacle_min_height: 0.1,
            obstacle_max_height: 0.88,
            min_obstacle_hits: 1,
            fusion: TemporalFusion::Max,
            score_max_height: None,
            agent_radius: 0.18,
            collision_width: 0.36,
            collision_depth: 0.15,
            trace_point_every: 0,
            visited_radius_m: 0.5,
            far_is_free: false,
        }
    }
}

/// Why the maps could not be built or updated.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MapError {
    /// A bad grid.
    #[error(transparent)]
    Grid(#[from] GridError),
    /// The depth image could not be projected.
    #[error(transparent)]
    Projection(#[from] ProjectionError),
    /// Inconsistent parameters.
    #[error("invalid map parameters: {0}")]
    Params(String),
    /// The score image does not match the depth image.
    #[error(
        "score image is {width}x{height} with {channels} channels and {len} values, but the depth image is {depth_width}x{depth_height}; scores must be registered with the depth image, one value per pixel per channel"
    )]
    ScoreShape {
        /// Score image width.
        width: usize,
        /// Score image height.
        height: usize,
        /// Score channels.
        channels: usize,
        /// Length of the score data.
        len: usize,
        /// Depth width.
        depth_width: u32,
        /// Depth height.
        depth_height: u32,
    },
    /// The number of attribute channels changed within an episode.
    #[error(
        "score image has {got} channels but this map holds {expected}; use one attribute list per episode (make a new Maps for a new target)"
    )]
    ChannelMismatch {
        /// Channels in the map.
        expected: usize,
        /// Channels in the new score image.
        got: usize,
    },
}

/// A projected point kept for visualisation.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct TracePoint {
    /// World position.
    pub world: [f32; 3],
    /// Mean over channels of the pixel's scores (NaN without scores).
    pub ga: f32,
}

/// What one update did, for the step trace.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct UpdateReport {
    /// Validity of the sampled depth pixels.
    pub depth: DepthStats,
    /// Points that landed inside the grid.
    pub points_in_grid: usize,
    /// Cells whose scores this frame fused.
    pub cells_scored: usize,
    /// Cells that became explored.
    pub newly_explored: usize,
    /// Cells that became obstacles.
    pub newly_obstacle: usize,
    /// Bounding box of every cell this update touched.
    pub touched: Option<CellBox>,
    /// Subsampled points (see [`MapParams::trace_point_every`]).
    pub trace_points: Vec<TracePoint>,
}

/// Per image column: the nearest obstacle point and the farthest point, horizontally.
#[derive(Clone, Copy, Debug)]
struct ColumnEnd {
    obstacle_d2: f64,
    obstacle: Point2<f64>,
    far_d2: f64,
    far: Point2<f64>,
}

const NO_COLUMN_END: ColumnEnd = ColumnEnd {
    obstacle_d2: f64::INFINITY,
    obstacle: Point2::new(0.0, 0.0),
    far_d2: -1.0,
    far: Point2::new(0.0, 0.0),
};

/// The agent's obstacle, explored and GAMap grids.
#[derive(Clone, Debug)]
pub struct Maps {
    grid: GridSpec,
    params: MapParams,
    explored: Vec<bool>,
    obstacle: Vec<bool>,
    hits: Vec<u16>,
    /// Channel-major `channels × cells`; NaN = never scored.
    scores: Vec<f32>,
    /// Channel-major count of frames that scored each cell.
    score_frames: Vec<u32>,
    /// Mean over the scored channels of each cell; NaN = never scored.
    ga: Vec<f32>,
    /// Squared horizontal distance from the camera to the cell over the frames in which a
    /// depth point landed in it, at its smallest; +∞ = no point ever did.
    nearest_view_d2: Vec<f32>,
    channels: usize,
    explored_box: Option<CellBox>,
    frames: u32,
    /// Heights above the floor outside which points are another storey's and left out
    /// (everything by default; the multi-storey agent narrows it).
    height_band: (f64, f64),
    // Scratch reused across frames, so an update allocates nothing in steady state.
    /// Frame in which a cell last got a score (stamps avoid clearing `frame_max`).
    stamp: Vec<u32>,
    /// Cell-major `cells × channels` per-frame maximum.
    frame_max: Vec<f32>,
    touched_cells: Vec<u32>,
    columns: Vec<ColumnEnd>,
    /// Scratch: the frame's far-bound pixels (column, floor-plane point), when they count.
    far_ends: Vec<(u32, Point2<f64>)>,
}

impl Maps {
    /// Empty maps on `grid`. Score channels are sized by the first score image.
    pub fn new(grid: GridSpec, params: MapParams) -> Result<Self, MapError> {
        let grid = GridSpec::new(grid.resolution, grid.origin, grid.rows, grid.cols)?;
        validate(&params)?;
        let n = grid.len();
        Ok(Self {
            grid,
            params,
            explored: vec![false; n],
            obstacle: vec![false; n],
            hits: vec![0; n],
            scores: Vec::new(),
            score_frames: Vec::new(),
            ga: vec![f32::NAN; n],
            nearest_view_d2: vec![f32::INFINITY; n],
            channels: 0,
            explored_box: None,
            frames: 0,
            height_band: (f64::NEG_INFINITY, f64::INFINITY),
            stamp: vec![0; n],
            frame_max: Vec::new(),
            touched_cells: Vec::new(),
            columns: Vec::new(),
            far_ends: Vec::new(),
        })
    }

    /// Empty maps of `params.size_m` × `params.size_m` centred on the start position.
    pub fn centered(start: Point2<f64>, params: MapParams) -> Result<Self, MapError> {
        let grid = GridSpec::centered(start, params.size_m, params.resolution)?;
        Self::new(grid, params)
    }

    /// The grid all maps share.
    pub fn grid(&self) -> &GridSpec {
        &self.grid
    }

    /// Moves the floor that heights are measured from (the agent's storey in a scene file).
    pub fn set_floor_z(&mut self, floor_z: f64) {
        self.params.floor_z = floor_z;
    }

    /// Leaves out points lower than `low` or higher than `high` above the floor: they belong
    /// to another storey (seen down or up a stairwell) and would smear it onto this one.
    pub fn set_height_band(&mut self, low: f64, high: f64) {
        self.height_band = (low, high);
    }

    /// The heights above the floor whose points this map takes (see [`Maps::set_height_band`]).
    pub fn height_band(&self) -> (f64, f64) {
        self.height_band
    }

    /// The parameters in use.
    pub fn params(&self) -> &MapParams {
        &self.params
    }

    /// Row-major explored mask: cells the camera has seen (never shrinks).
    pub fn explored(&self) -> &[bool] {
        &self.explored
    }

    /// Row-major obstacle mask.
    pub fn obstacles(&self) -> &[bool] {
        &self.obstacle
    }

    /// Row-major obstacle point counts, summed over frames (saturating).
    pub fn obstacle_hits(&self) -> &[u16] {
        &self.hits
    }

    /// Number of attribute channels (0 until the first score image).
    pub fn channels(&self) -> usize {
        self.channels
    }

    /// Row-major scores of channel `c`, NaN where never scored; `None` if `c` is out of range.
    pub fn channel(&self, c: usize) -> Option<&[f32]> {
        let n = self.grid.len();
        (c < self.channels).then(|| &self.scores[c * n..(c + 1) * n])
    }

    /// Row-major count of frames that scored channel `c` at each cell.
    pub fn channel_frames(&self, c: usize) -> Option<&[u32]> {
        let n = self.grid.len();
        (c < self.channels).then(|| &self.score_frames[c * n..(c + 1) * n])
    }

    /// Row-major GA score (mean over the scored channels), NaN where never scored.
    pub fn ga_scores(&self) -> &[f32] {
        &self.ga
    }

    /// How close (horizontally, metres) the camera has been to each cell when a depth point
    /// landed in it; +∞ where none ever did (free space crossed by rays only, or unseen).
    /// Far views of an object are small in the frame, so this says which places were only
    /// glimpsed.
    pub fn nearest_view_m(&self, cell: Cell) -> Option<f32> {
        if cell.row >= self.grid.rows || cell.col >= self.grid.cols {
            return None;
        }
        Some(self.nearest_view_d2[self.grid.index(cell)].sqrt())
    }

    /// Row-major squared nearest-view distances (see [`Maps::nearest_view_m`]), m².
    pub fn nearest_view_d2(&self) -> &[f32] {
        &self.nearest_view_d2
    }

    /// The GA score of one cell, `None` if never scored or outside the grid.
    pub fn ga_at(&self, cell: Cell) -> Option<f32> {
        if cell.row >= self.grid.rows || cell.col >= self.grid.cols {
            return None;
        }
        let v = self.ga[self.grid.index(cell)];
        (!v.is_nan()).then_some(v)
    }

    /// Bounding box of all explored cells, `None` before anything was seen.
    pub fn explored_box(&self) -> Option<CellBox> {
        self.explored_box
    }

    /// Frames integrated so far.
    pub fn frames(&self) -> u32 {
        self.frames
    }

    /// Frontiers of the explored area (computed inside the explored bounding box only).
    pub fn frontiers(&self, params: &FrontierParams) -> Vec<Frontier> {
        detect_frontiers(
            &self.grid,
            &self.explored,
            &self.obstacle,
            self.explored_box,
            params,
        )
    }

    fn mark_explored(&mut self, idx: usize, cell: Cell, report: &mut UpdateReport) {
        if !self.explored[idx] {
            self.explored[idx] = true;
            report.newly_explored += 1;
            CellBox::include_opt(&mut self.explored_box, cell);
        }
    }

    /// Integrates one frame: back-projects the depth image and updates obstacles, the explored
    /// area and (with `scores`) the GAMap, in a single pass over the sampled pixels.
    ///
    /// Fails, changing no map, when the depth or score image does not match the intrinsics,
    /// the score channel count changes, or every sampled depth pixel is NaN or infinite.
    pub fn update(
        &mut self,
        obs: &Observation,
        scores: Option<&ScoreImage>,
    ) -> Result<UpdateReport, MapError> {
        let k = obs.intrinsics;
        if let Some(s) = scores {
            self.prepare_scores(s, k.width, k.height)?;
        }
        self.frames = self.frames.wrapping_add(1).max(1);
        let frame = self.frames;
        // Indexed by pixel column (unsampled columns stay empty), so no division per point.
        self.columns.clear();
        self.columns.resize(k.width as usize, NO_COLUMN_END);
        self.touched_cells.clear();

        let cam = obs.world_from_camera.translation.vector;
        let cam_xy = Point2::new(cam.x, cam.y);
        let p = &self.params;
        let (h_min, h_max) = (p.obstacle_min_height, p.obstacle_max_height);
        let floor_z = p.floor_z;
        let (band_low, band_high) = self.height_band;
        let score_max = p.score_max_height.unwrap_or(f64::INFINITY);
        let min_hits = p.min_obstacle_hits.max(1);
        let every = p.trace_point_every;
        let grid = self.grid;
        let locator = grid.locator();
        let ch = self.channels;
        let npix = k.width as usize * k.height as usize;

        let mut report = UpdateReport::default();
        let mut touched: Option<CellBox> = None;
        let mut sampled_valid = 0usize;
        // Split borrows so the per-point closure can write every map.
        let Self {
            explored,
            obstacle,
            hits,
            nearest_view_d2,
            explored_box,
            stamp,
            frame_max,
            touched_cells,
            columns,
            far_ends,
            ..
        } = self;
        let far_is_free = p.far_is_free;
        far_ends.clear();
        let stats = for_each_sample(
            &obs.depth,
            &k,
            &obs.world_from_camera,
            &p.projection,
            obs.depth_clip,
            |i, u, _v, w| {
                let height = w.z - floor_z;
                if height < band_low || height > band_high {
                    return;
                }
                sampled_valid += 1;
                let is_obstacle = height >= h_min && height <= h_max;
                let xy = Point2::new(w.x, w.y);
                let d2 = (xy - cam_xy).norm_squared();
                let col = &mut columns[u];
                if is_obstacle && d2 < col.obstacle_d2 {
                    col.obstacle_d2 = d2;
                    col.obstacle = xy;
                }
                if d2 > col.far_d2 {
                    col.far_d2 = d2;
                    col.far = xy;
                }
                if every > 0 && sampled_valid.is_multiple_of(every) {
                    let ga = match scores {
                        Some(s) if ch > 0 => {
                            (0..ch).map(|c| s.data[c * npix + i]).sum::<f32>() / ch as f32
                        }
                        _ => f32::NAN,
                    };
                    report.trace_points.push(TracePoint {
                        world: [w.x as f32, w.y as f32, w.z as f32],
                        ga,
                    });
                }
                let Some(cell) = locator.world_to_cell(xy) else {
                    return;
                };
                report.points_in_grid += 1;
                let idx = grid.index(cell);
                CellBox::include_opt(&mut touched, cell);
                let view = &mut nearest_view_d2[idx];
                *view = view.min(d2 as f32);
                if !explored[idx] {
                    explored[idx] = true;
                    report.newly_explored += 1;
                    CellBox::include_opt(explored_box, cell);
                }
                if is_obstacle {
                    let h = hits[idx].saturating_add(1);
                    hits[idx] = h;
                    if h >= min_hits && !obstacle[idx] {
                        obstacle[idx] = true;
                        report.newly_obstacle += 1;
                    }
                }
                if let Some(s) = scores
                    && height <= score_max
                {
                    let slot = &mut frame_max[idx * ch..(idx + 1) * ch];
                    if stamp[idx] != frame {
                        stamp[idx] = frame;
                        touched_cells.push(idx as u32);
                        slot.fill(f32::NEG_INFINITY);
                    }
                    for (c, m) in slot.iter_mut().enumerate() {
                        // f32::max ignores a NaN pixel score.
                        *m = m.max(s.data[c * npix + i]);
                    }
                }
            },
            |_, u, _v, w| {
                let height = w.z - floor_z;
                if far_is_free && height >= band_low && height <= band_high {
                    far_ends.push((u as u32, Point2::new(w.x, w.y)));
                }
            },
        )?;
        // A pixel at the far bound reaches at least as far as its point: its column's ray may
        // end there (an obstacle nearer in the column still ends it first).
        for &(u, xy) in far_ends.iter() {
            let col = &mut columns[u as usize];
            let d2 = (xy - cam_xy).norm_squared();
            if d2 > col.far_d2 {
                col.far_d2 = d2;
                col.far = xy;
            }
        }
        // A frame of nothing but NaN/∞ is a sensor or renderer fault, not a scene: say so once
        // (no map changed, since no point was valid).
        stats.check_usable()?;
        report.depth = stats;

        // Free space: each column's ground ray, from the camera to its first obstacle point or,
        // without one, its farthest valid (or far-bound) point.
        for slot in 0..self.columns.len() {
            let end = self.columns[slot];
            let target = if end.obstacle_d2.is_finite() {
                end.obstacle
            } else if end.far_d2 >= 0.0 {
                end.far
            } else {
                continue;
            };
            self.cast_ray(cam_xy, target, &mut touched, &mut report);
        }

        report.cells_scored = self.fuse_frame();
        let visited = self.mark_explored_disc(obs.pose.position(), self.params.visited_radius_m);
        report.newly_explored += visited;
        report.touched = touched;
        Ok(report)
    }

    /// Marks the cells whose centres lie within `radius` of `center` as explored; returns how
    /// many were new. Obstacles are untouched (explored only ever grows).
    pub fn mark_explored_disc(&mut self, center: Point2<f64>, radius: f64) -> usize {
        if !(radius > 0.0 && center.x.is_finite() && center.y.is_finite()) {
            return 0;
        }
        let g = self.grid;
        let (lo_r, lo_c) = g.world_to_cell_signed(center - Vector2::new(radius, radius));
        let (hi_r, hi_c) = g.world_to_cell_signed(center + Vector2::new(radius, radius));
        let mut new = 0;
        for r in lo_r.max(0)..=hi_r.min(g.rows as i64 - 1) {
            for c in lo_c.max(0)..=hi_c.min(g.cols as i64 - 1) {
                if (g.cell_center_signed(r, c) - center).norm() > radius {
                    continue;
                }
                let cell = Cell::new(r as usize, c as usize);
                let idx = g.index(cell);
                if !self.explored[idx] {
                    self.explored[idx] = true;
                    CellBox::include_opt(&mut self.explored_box, cell);
                    new += 1;
                }
            }
        }
        new
    }

    fn prepare_scores(&mut self, s: &ScoreImage, width: u32, height: u32) -> Result<(), MapError> {
        if s.width != width as usize
            || s.height != height as usize
            || s.channels == 0
            || s.data.len() != s.channels * s.width * s.height
        {
            return Err(MapError::ScoreShape {
                width: s.width,
                height: s.height,
                channels: s.channels,
                len: s.data.len(),
                depth_width: width,
                depth_height: height,
            });
        }
        if self.channels == 0 {
            let n = self.grid.len();
            self.channels = s.channels;
            self.scores = vec![f32::NAN; n * s.channels];
            self.score_frames = vec![0; n * s.channels];
            self.frame_max = vec![f32::NEG_INFINITY; n * s.channels];
        } else if self.channels != s.channels {
            return Err(MapError::ChannelMismatch {
                expected: self.channels,
                got: s.channels,
            });
        }
        Ok(())
    }

    /// Fuses this frame's per-cell maxima into the GAMap; returns the cells fused.
    fn fuse_frame(&mut self) -> usize {
        let n = self.grid.len();
        let ch = self.channels;
        let fusion = self.params.fusion;
        for &idx in &self.touched_cells {
            let idx = idx as usize;
            let mut sum = 0.0f32;
            let mut scored = 0usize;
            for c in 0..ch {
                let new = self.frame_max[idx * ch + c];
                let at = c * n + idx;
                // −∞ means every pixel score for this channel was NaN: nothing to fuse.
                if new != f32::NEG_INFINITY {
                    let count = self.score_frames[at];
                    self.scores[at] = fusion.fuse(self.scores[at], count, new);
                    self.score_frames[at] = count.saturating_add(1);
                }
                let v = self.scores[at];
                if !v.is_nan() {
                    sum += v;
                    scored += 1;
                }
            }
            self.ga[idx] = if scored > 0 {
                sum / scored as f32
            } else {
                f32::NAN
            };
        }
        self.touched_cells.len()
    }

    /// Marks explored every cell a 2D ray from `from` to `to` passes through (Amanatides–Woo).
    fn cast_ray(
        &mut self,
        from: Point2<f64>,
        to: Point2<f64>,
        touched: &mut Option<CellBox>,
        report: &mut UpdateReport,
    ) {
        let g = self.grid;
        let (mut r, mut c) = g.world_to_cell_signed(from);
        let (r1, c1) = g.world_to_cell_signed(to);
        let d = to - from;
        let step_c: i64 = if d.x > 0.0 { 1 } else { -1 };
        let step_r: i64 = if d.y > 0.0 { 1 } else { -1 };
        // Parametric distance (t ∈ [0, 1]) to the next vertical / horizontal cell boundary.
        let next_boundary = |start: f64, origin: f64, cell: i64, step: i64| {
            origin + (cell + i64::from(step > 0)) as f64 * g.resolution - start
        };
        let (mut t_c, dt_c) = if d.x != 0.0 {
            (
                next_boundary(from.x, g.origin.x, c, step_c) / d.x,
                g.resolution / d.x.abs(),
            )
        } else {
            (f64::INFINITY, f64::INFINITY)
        };
        let (mut t_r, dt_r) = if d.y != 0.0 {
            (
                next_boundary(from.y, g.origin.y, r, step_r) / d.y,
                g.resolution / d.y.abs(),
            )
        } else {
            (f64::INFINITY, f64::INFINITY)
        };
        let steps = (r1 - r).unsigned_abs() + (c1 - c).unsigned_abs();
        for _ in 0..=steps {
            if g.contains_signed(r, c) {
                let cell = Cell::new(r as usize, c as usize);
                CellBox::include_opt(touched, cell);
                self.mark_explored(g.index(cell), cell, report);
            }
            if r == r1 && c == c1 {
                break;
            }
            if t_c < t_r {
                t_c += dt_c;
                c += step_c;
            } else {
                t_r += dt_r;
                r += step_r;
            }
        }
    }

    /// Marks an obstacle patch ahead of an agent whose MOVE_FORWARD of `forward_step` metres
    /// was blocked (the caller detects it: the pose moved less than ~0.1 m). The patch starts at
    /// the agent's rim (`agent_radius` ahead of its centre), is `collision_width` wide and
    /// `min(collision_depth, forward_step)` deep: whatever blocked the step lies there. The
    /// cells also become explored. Returns the number of cells newly marked as obstacles.
    pub fn mark_collision(&mut self, pose: &Pose2, forward_step: f64) -> usize {
        let p = &self.params;
        let depth = p.collision_depth.min(forward_step);
        if !(depth > 0.0 && pose.x.is_finite() && pose.y.is_finite() && pose.yaw.is_finite()) {
            return 0;
        }
        let fwd = pose.forward();
        let left = Vector2::new(-fwd.y, fwd.x);
        let (near, far, half_w) = (
            p.agent_radius,
            p.agent_radius + depth,
            p.collision_width / 2.0,
        );
        let centre = pose.position();
        // Bounding box of the patch's corners, then an exact inside test on cell centres.
        let corners = [
            centre + fwd * near + left * half_w,
            centre + fwd * near - left * half_w,
            centre + fwd * far + left * half_w,
            centre + fwd * far - left * half_w,
        ];
        let g = self.grid;
        let (mut r0, mut c0, mut r1, mut c1) = (i64::MAX, i64::MAX, i64::MIN, i64::MIN);
        for q in corners {
            let (r, c) = g.world_to_cell_signed(q);
            (r0, c0, r1, c1) = (r0.min(r), c0.min(c), r1.max(r), c1.max(c));
        }
        let mut cells = Vec::new();
        for r in r0.max(0)..=r1.min(g.rows as i64 - 1) {
            for c in c0.max(0)..=c1.min(g.cols as i64 - 1) {
                let off = g.cell_center_signed(r, c) - centre;
                let (a, b) = (off.dot(&fwd), off.dot(&left));
                if a >= near && a <= far && b.abs() <= half_w {
                    cells.push(Cell::new(r as usize, c as usize));
                }
            }
        }
        // A patch thinner than a cell may contain no cell centre: mark the cell at its middle.
        if cells.is_empty()
            && let Some(cell) = g.world_to_cell(centre + fwd * ((near + far) / 2.0))
        {
            cells.push(cell);
        }
        let mut report = UpdateReport::default();
        let mut newly = 0;
        for cell in cells {
            let idx = g.index(cell);
            self.mark_explored(idx, cell, &mut report);
            if !self.obstacle[idx] {
                self.obstacle[idx] = true;
                newly += 1;
            }
        }
        newly
    }
}

fn validate(p: &MapParams) -> Result<(), MapError> {
    let bad = |m: &str| Err(MapError::Params(m.to_string()));
    let pr = &p.projection;
    if !(pr.min_depth.is_finite() && pr.max_depth.is_finite() && pr.min_depth <= pr.max_depth) {
        return bad("projection.min_depth must not exceed projection.max_depth (both finite)");
    }
    if !(p.obstacle_min_height.is_finite()
        && p.obstacle_max_height.is_finite()
        && p.obstacle_min_height <= p.obstacle_max_height)
    {
        return bad("obstacle_min_height must not exceed obstacle_max_height (both finite)");
    }
    if !p.floor_z.is_finite() {
        return bad("floor_z must be finite");
    }
    if p.score_max_height.is_some_and(f64::is_nan) {
        return bad("score_max_height must be a number or absent");
    }
    if !(p.agent_radius >= 0.0 && p.collision_width >= 0.0 && p.collision_depth >= 0.0) {
        return bad("agent_radius, collision_width and collision_depth must be non-negative");
    }
    Ok(())
}
