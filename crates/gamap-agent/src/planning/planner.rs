//! The local planner: goal cells → one Habitat action, replanned every step (SemExp / L3MVN).
//!
//! Each step: traversible = not(obstacles dilated by the agent radius + margin), minus the
//! collision patches the agent bumped into, plus the agent's own cells and the cells it has
//! visited; the goal set is dilated; the fast marching method gives the distance to the goal;
//! the waypoint is the lowest-distance cell within a ≈ 0.25 m disc around the agent that a
//! straight segment reaches; the action turns toward it when the heading error exceeds the
//! threshold, else moves forward. STOP is the caller's decision ([`PlanStatus::Reached`] is a
//! hint).
//!
//! Collisions are detected from odometry: a `MoveForward` that moved less than
//! `collision_threshold_m` marks a patch in front of the agent (wider with each consecutive
//! bump, as in SemExp), which blocks the straight segment and so turns the agent aside. When
//! the distance to the goal has not improved for `stuck_steps` steps, or after
//! `escape_after_collisions` consecutive bumps, a short escape manoeuvre (turn to the most open
//! heading, then up to two forwards) runs.

use std::collections::VecDeque;
use std::sync::Arc;

use serde::{Deserialize, Serialize};

use super::fmm::{DEFAULT_STOP_MARGIN_M, DistanceField, FmmError, FmmOptions, FmmSolver, Window};
use crate::mapping::grid::{Cell, CellBox, GridSpec};
use gamap_task::Action;
use gamap_task::geometry::{Pose2, wrap_angle};
use nalgebra::Point2;

/// Planner settings; the defaults are the peers' (SemExp / L3MVN) values at 5 cm cells.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct PlannerParams {
    /// Agent cylinder radius in metres (Habitat: 0.18).
    pub agent_radius_m: f64,
    /// Extra clearance added to the radius when dilating obstacles (covers half a cell of
    /// discretisation).
    pub obstacle_margin_m: f64,
    /// Radius by which the goal cells are dilated (an object goal is reached from ≈ 0.5 m).
    pub goal_dilation_m: f64,
    /// The agent counts as arrived when the field at its cell is below this.
    pub arrive_distance_m: f64,
    /// Radius of the disc around the agent where the next waypoint is chosen (one forward step).
    pub waypoint_radius_m: f64,
    /// Turn instead of moving forward when the heading error exceeds this.
    pub turn_threshold_deg: f64,
    /// A forward step that moved less than this was a collision.
    pub collision_threshold_m: f64,
    /// Distance ahead of the agent's centre where a collision patch starts.
    pub collision_patch_ahead_m: f64,
    /// Depth of a collision patch along the heading.
    pub collision_patch_depth_m: f64,
    /// Width of the first collision patch; each consecutive bump widens it by
    /// `collision_patch_growth_m`, up to `collision_patch_max_width_m`.
    pub collision_patch_width_m: f64,
    /// Widening per consecutive collision.
    pub collision_patch_growth_m: f64,
    /// Widest collision patch.
    pub collision_patch_max_width_m: f64,
    /// Consecutive collisions that trigger the escape manoeuvre.
    pub escape_after_collisions: usize,
    /// Steps without the distance to the goal improving by `progress_m` that trigger the
    /// escape manoeuvre.
    pub stuck_steps: usize,
    /// Improvement of the distance to the goal that counts as progress.
    pub progress_m: f64,
    /// Margin (metres) around the explored area, goals and agent within which the field is
    /// solved when an explored mask is given; everything beyond is treated as unreachable.
    pub window_margin_m: f64,
    /// Forward step length (Habitat: 0.25 m), used by the escape manoeuvre.
    pub forward_step_m: f64,
    /// Turn angle (Habitat: 30°), used by the escape manoeuvre.
    pub turn_angle_deg: f64,
    /// Reuse the previous step's distance field when its inputs (solve window, goal cells,
    /// traversible cells in the window) are unchanged and it already reaches far enough past
    /// the agent. The plan is bit-identical to a fresh solve either way; this only saves time.
    pub reuse_field: bool,
    /// Extra distance (metres) a fresh solve runs past the agent's own stop margin, so later
    /// steps that move away from the goal by up to this much can still reuse the field.
    pub reuse_slack_m: f64,
}

impl Default for PlannerParams {
    fn default() -> Self {
        Self {
            agent_radius_m: 0.18,
            obstacle_margin_m: 0.03,
            goal_dilation_m: 0.5,
            arrive_distance_m: 0.25,
            waypoint_radius_m: 0.25,
            turn_threshold_deg: 15.0,
            collision_threshold_m: 0.1,
            collision_patch_ahead_m: 0.2,
            collision_patch_depth_m: 0.1,
            collision_patch_width_m: 0.05,
            collision_patch_growth_m: 0.1,
            collision_patch_max_width_m: 0.45,
            escape_after_collisions: 4,
            stuck_steps: 20,
            progress_m: 0.1,
            window_margin_m: 1.0,
            forward_step_m: 0.25,
            turn_angle_deg: 30.0,
            reuse_field: true,
            reuse_slack_m: 1.0,
        }
    }
}

/// World ↔ cell conversions on tuple cells, through [`GridSpec`]'s own conversion (the one
/// pair in the crate), so the planner and the mapper always agree on which cell a point is in.
trait GridXy {
    /// The cell holding world point `(x, y)`, or `None` outside the grid.
    fn cell_at(&self, x: f64, y: f64) -> Option<(usize, usize)>;
    /// World `(x, y)` of a cell's centre.
    fn centre(&self, row: usize, col: usize) -> (f64, f64);
}

impl GridXy for GridSpec {
    fn cell_at(&self, x: f64, y: f64) -> Option<(usize, usize)> {
        self.world_to_cell(Point2::new(x, y))
            .map(|c| (c.row, c.col))
    }

    fn centre(&self, row: usize, col: usize) -> (f64, f64) {
        let p = self.cell_center(Cell::new(row, col));
        (p.x, p.y)
    }
}

/// What the plan says about the goal.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum PlanStatus {
    /// Heading for the goal.
    Moving,
    /// The distance to the goal is below `arrive_distance_m`; the caller may STOP or switch goal.
    Reached,
    /// No goal cell is reachable from the agent (the action just turns in place).
    NoPath,
    /// The escape manoeuvre is running after a collision streak or lack of progress.
    Recovering,
}

/// One step's plan.
#[derive(Clone, Debug)]
pub struct Plan {
    /// The action to take (never STOP).
    pub action: Action,
    /// The status (reason) of this plan.
    pub status: PlanStatus,
    /// Whether the previous forward step was detected as a collision.
    pub collided: bool,
    /// The next waypoint in world XY, when one exists.
    pub waypoint: Option<(f64, f64)>,
    /// The waypoint's cell.
    pub waypoint_cell: Option<(usize, usize)>,
    /// The distance field (metres from the dilated goal set), for visualisation.
    pub field: Arc<DistanceField>,
    /// Cells from the agent downhill to the goal set (8-connected, strictly decreasing field).
    pub path: Vec<(usize, usize)>,
    /// The field at the agent's cell: the geodesic distance to the dilated goal set, metres
    /// (infinity without a path).
    pub distance_m: f32,
    /// Whether the field came from the previous solve (see [`PlannerParams::reuse_field`]).
    pub reused_field: bool,
}

/// Why a plan could not be made.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum PlanError {
    /// A mask does not have `rows × cols` cells.
    #[error(
        "{what} mask has {len} cells but the grid is {rows}x{cols}; pass row-major masks of rows*cols cells"
    )]
    SizeMismatch {
        /// Which mask.
        what: &'static str,
        /// Its length.
        len: usize,
        /// Grid rows.
        rows: usize,
        /// Grid columns.
        cols: usize,
    },
    /// The agent's position is outside the grid.
    #[error("agent at ({x:.2}, {y:.2}) is outside the planning grid; recentre or grow the map")]
    AgentOutsideGrid {
        /// World X.
        x: f64,
        /// World Y.
        y: f64,
    },
    /// The grid geometry is invalid.
    #[error("planning grid resolution {0} is not a positive finite number of metres")]
    BadResolution(f64),
    /// The distance field failed.
    #[error(transparent)]
    Fmm(#[from] FmmError),
}

/// Incrementally maintained obstacle dilation: a per-cell count of obstacle disks covering it,
/// updated only where the obstacle mask changed since the previous step.
#[derive(Debug, Default)]
struct Dilation {
    rows: usize,
    cols: usize,
    offsets: Vec<(isize, isize)>,
    prev: Vec<bool>,
    count: Vec<u16>,
}

impl Dilation {
    fn update(&mut self, obstacles: &[bool], rows: usize, cols: usize, radius_cells: f64) {
        let offsets = disk_offsets(radius_cells);
        if rows != self.rows || cols != self.cols || offsets != self.offsets {
            self.rows = rows;
            self.cols = cols;
            self.offsets = offsets;
            self.prev = vec![false; rows * cols];
            self.count = vec![0; rows * cols];
        }
        for (i, (&add, prev)) in obstacles.iter().zip(self.prev.iter_mut()).enumerate() {
            if add == *prev {
                continue;
            }
            *prev = add;
            let (r, c) = ((i / cols) as isize, (i % cols) as isize);
            for &(dr, dc) in &self.offsets {
                let (nr, nc) = (r + dr, c + dc);
                if nr < 0 || nc < 0 || nr >= rows as isize || nc >= cols as isize {
                    continue;
                }
                let k = nr as usize * cols + nc as usize;
                // Counts stay consistent because every add has a matching later remove.
                self.count[k] = if add {
                    self.count[k].saturating_add(1)
                } else {
                    self.count[k].saturating_sub(1)
                };
            }
        }
    }
}

/// Integer offsets within `radius` cells of the origin (centre distance), origin included.
fn disk_offsets(radius: f64) -> Vec<(isize, isize)> {
    let r = radius.max(0.0);
    let ri = r.floor() as isize;
    let mut out = Vec::new();
    for dr in -ri..=ri {
        for dc in -ri..=ri {
            if ((dr * dr + dc * dc) as f64) <= r * r + 1e-9 {
                out.push((dr, dc));
            }
        }
    }
    out
}

/// Whether the step from `last` (pose, action) to `pose` was a blocked forward step: the
/// one collision test from odometry, used by the planner and the agent's trace alike.
pub fn collided(last: Option<(Pose2, Action)>, pose: Pose2, threshold_m: f64) -> bool {
    matches!(last, Some((prev, Action::MoveForward))
        if (pose.x - prev.x).hypot(pose.y - prev.y) < threshold_m)
}

/// The planner; keep one per episode (it remembers collisions, visited cells and buffers).
#[derive(Debug)]
pub struct Planner {
    params: PlannerParams,
    solver: FmmSolver,
    dilation: Dilation,
    collision: Vec<bool>,
    visited: Vec<bool>,
    traversible: Vec<bool>,
    goal_mask: Vec<bool>,
    last_pose: Option<Pose2>,
    last_action: Option<Action>,
    consecutive_collisions: usize,
    best_distance: f32,
    steps_without_progress: usize,
    escape: VecDeque<Action>,
    cache: Option<FieldCache>,
}

/// The last fresh solve and its inputs, for [`PlannerParams::reuse_field`].
#[derive(Debug)]
struct FieldCache {
    field: DistanceField,
    goal_cells: Vec<(usize, usize)>,
    traversible: Vec<bool>,
}

impl FieldCache {
    /// Whether a solve with these inputs would accept exactly the same cells in the same order.
    fn same_inputs(
        &self,
        window: Window,
        goal_cells: &[(usize, usize)],
        traversible: &[bool],
    ) -> bool {
        let f = &self.field;
        if f.window() != window
            || self.goal_cells != goal_cells
            || self.traversible.len() != traversible.len()
        {
            return false;
        }
        let cols = f.cols();
        (window.row0..window.row0 + window.rows).all(|r| {
            let k = r * cols + window.col0;
            self.traversible[k..k + window.cols] == traversible[k..k + window.cols]
        })
    }
}

impl Planner {
    /// A planner with the given settings.
    pub fn new(params: PlannerParams) -> Self {
        Self {
            params,
            solver: FmmSolver::new(),
            dilation: Dilation::default(),
            collision: Vec::new(),
            visited: Vec::new(),
            traversible: Vec::new(),
            goal_mask: Vec::new(),
            last_pose: None,
            last_action: None,
            consecutive_collisions: 0,
            best_distance: f32::INFINITY,
            steps_without_progress: 0,
            escape: VecDeque::new(),
            cache: None,
        }
    }

    /// The settings.
    pub fn params(&self) -> &PlannerParams {
        &self.params
    }

    /// Forgets the collision patches and the motion history, but not the visited cells: the
    /// agent stood there, so they stay traversible however the widened obstacles cover them
    /// (forgetting them could wall in an agent that came through a tight gap).
    pub fn forget_collisions(&mut self) {
        self.collision.iter_mut().for_each(|c| *c = false);
        self.last_pose = None;
        self.last_action = None;
        self.consecutive_collisions = 0;
        self.best_distance = f32::INFINITY;
        self.steps_without_progress = 0;
        self.escape.clear();
        self.cache = None;
    }

    /// Forgets collisions, visited cells and motion history (call at episode start).
    pub fn reset(&mut self) {
        self.forget_collisions();
        self.collision.clear();
        self.visited.clear();
    }

    /// The traversible mask used by the last plan (row-major, full grid).
    pub fn traversible(&self) -> &[bool] {
        &self.traversible
    }

    /// Path length (metres) from the agent at `pose` to the nearest cell of each goal set,
    /// `+∞` where unreachable: one full solve from the agent, bounded by the explored box
    /// (plus `window_margin_m`). It runs on the last plan's traversible mask (or the free cells
    /// while there was none), opened to the free cells within `step_reach_m` of the agent: the
    /// agent may stand inside the widened obstacles, needing only its true clearance.
    pub fn distances_to(
        &mut self,
        obstacles: &[bool],
        explored_box: Option<CellBox>,
        grid: &GridSpec,
        pose: Pose2,
        step_reach_m: f64,
        goals: &[&[Cell]],
    ) -> Vec<f32> {
        if goals.is_empty() {
            return Vec::new();
        }
        let Some(agent) = grid.world_to_cell(pose.position()) else {
            return vec![f32::INFINITY; goals.len()];
        };
        if obstacles.len() != grid.len() {
            return vec![f32::INFINITY; goals.len()];
        }
        let mut traversible: Vec<bool> = if self.traversible.len() == grid.len() {
            self.traversible.clone()
        } else {
            obstacles.iter().map(|o| !o).collect()
        };
        let reach = (step_reach_m / grid.resolution).ceil() as i64;
        for cell in grid.disc(agent, reach) {
            let i = grid.index(cell);
            traversible[i] |= !obstacles[i];
        }
        traversible[grid.index(agent)] = true;
        let margin = (self.params.window_margin_m / grid.resolution).ceil() as usize;
        let window = explored_box.map(|b| {
            Window::bounding(
                [
                    (b.row_min, b.col_min),
                    (b.row_max, b.col_max),
                    (agent.row, agent.col),
                ],
                margin,
                grid.rows,
                grid.cols,
            )
        });
        let opts = FmmOptions {
            window: window.flatten(),
            ..FmmOptions::default()
        };
        let Ok(field) = self.solver.solve(
            &traversible,
            grid.rows,
            grid.cols,
            &[(agent.row, agent.col)],
            grid.resolution,
            &opts,
        ) else {
            return vec![f32::INFINITY; goals.len()];
        };
        goals
            .iter()
            .map(|cells| {
                cells
                    .iter()
                    .map(|c| field.get(c.row, c.col))
                    .fold(f32::INFINITY, f32::min)
            })
            .collect()
    }

    /// Plans one step toward `goals` (cells of `grid`).
    ///
    /// `obstacles` is the mapper's obstacle mask; `explored`, when given, bounds the solve to
    /// the explored area (plus `window_margin_m`), which is what keeps a 480×480 step cheap.
    /// The planner assumes the returned action is executed: the next call compares poses to
    /// detect a blocked forward step.
    pub fn plan(
        &mut self,
        obstacles: &[bool],
        explored: Option<&[bool]>,
        grid: &GridSpec,
        pose: Pose2,
        goals: &[(usize, usize)],
    ) -> Result<Plan, PlanError> {
        let dilation = self.params.goal_dilation_m;
        self.plan_with_dilation(obstacles, explored, grid, pose, goals, dilation)
    }

    /// [`Planner::plan`] with this goal's own dilation radius (metres): an object seen on the
    /// map needs the default 0.5 m to reach free space around it, while a frontier, which lies
    /// in free space, wants little, or "reached" would fire before its far side can be seen.
    pub fn plan_with_dilation(
        &mut self,
        obstacles: &[bool],
        explored: Option<&[bool]>,
        grid: &GridSpec,
        pose: Pose2,
        goals: &[(usize, usize)],
        goal_dilation_m: f64,
    ) -> Result<Plan, PlanError> {
        let (rows, cols, res) = (grid.rows, grid.cols, grid.resolution);
        let n = grid.len();
        if !(res.is_finite() && res > 0.0) {
            return Err(PlanError::BadResolution(res));
        }
        for (what, len) in [("obstacle", obstacles.len())]
            .into_iter()
            .chain(explored.map(|e| ("explored", e.len())))
        {
            if len != n {
                return Err(PlanError::SizeMismatch {
                    what,
                    len,
                    rows,
                    cols,
                });
            }
        }
        if let Some(&(row, col)) = goals.iter().find(|&&(r, c)| r >= rows || c >= cols) {
            return Err(FmmError::OutOfGrid {
                row,
                col,
                rows,
                cols,
            }
            .into());
        }
        let agent = grid
            .cell_at(pose.x, pose.y)
            .ok_or(PlanError::AgentOutsideGrid {
                x: pose.x,
                y: pose.y,
            })?;
        if self.collision.len() != n {
            self.collision = vec![false; n];
            self.visited = vec![false; n];
        }

        // Collision detection from odometry.
        let last = self.last_pose.zip(self.last_action);
        let collided = collided(last, pose, self.params.collision_threshold_m);
        if collided {
            self.consecutive_collisions += 1;
            self.mark_collision(grid, pose);
            if !self.escape.is_empty() {
                // The escape ran into something too: give up on it and replan.
                self.escape.clear();
            }
        } else if self.last_action == Some(Action::MoveForward) {
            self.consecutive_collisions = 0;
        }
        self.visited[agent.0 * cols + agent.1] = true;

        // Traversible mask.
        let radius_cells = (self.params.agent_radius_m + self.params.obstacle_margin_m) / res;
        self.dilation.update(obstacles, rows, cols, radius_cells);
        self.traversible.clear();
        self.traversible.extend(
            self.dilation
                .count
                .iter()
                .zip(&self.visited)
                .zip(&self.collision)
                .map(|((&k, &v), &col)| (k == 0 || v) && !col),
        );
        for (dr, dc) in disk_offsets(1.5) {
            if let Some(k) = offset_cell(agent, dr, dc, rows, cols) {
                self.traversible[k.0 * cols + k.1] = true;
            }
        }

        // Goal set.
        self.goal_mask.clear();
        self.goal_mask.resize(n, false);
        let goal_offsets = disk_offsets(goal_dilation_m.max(0.0) / res);
        let mut goal_cells = Vec::new();
        for &g in goals {
            for &(dr, dc) in &goal_offsets {
                if let Some(k) = offset_cell(g, dr, dc, rows, cols)
                    && !self.goal_mask[k.0 * cols + k.1]
                {
                    self.goal_mask[k.0 * cols + k.1] = true;
                    goal_cells.push(k);
                }
            }
        }

        // Solve window: the explored area, the goals and the agent, plus a margin.
        let window = explored.and_then(|e| {
            let margin = (self.params.window_margin_m / res).ceil() as usize;
            let explored_cells = e
                .iter()
                .enumerate()
                .filter(|&(_, &x)| x)
                .map(|(i, _)| (i / cols, i % cols));
            Window::bounding(
                explored_cells
                    .chain(goal_cells.iter().copied())
                    .chain([agent]),
                margin,
                rows,
                cols,
            )
        });
        let window = window.unwrap_or(Window::full(rows, cols));
        let (field, reused_field) =
            self.distance_field((rows, cols), window, &goal_cells, agent, res)?;
        let distance = field.get(agent.0, agent.1);

        let waypoint = if distance.is_finite() {
            self.pick_waypoint(&field, grid, pose, agent)
        } else {
            None
        };
        let waypoint_cell = waypoint.and_then(|(x, y)| grid.cell_at(x, y));
        let path = if distance.is_finite() {
            downhill_path(&field, agent, rows, cols)
        } else {
            Vec::new()
        };

        // Progress bookkeeping for the stuck detector.
        if distance.is_finite() {
            if distance > self.best_distance + 1.0 || !self.best_distance.is_finite() {
                // A new (farther) goal: start measuring afresh.
                self.best_distance = distance;
                self.steps_without_progress = 0;
            } else if distance < self.best_distance - self.params.progress_m as f32 {
                self.best_distance = distance;
                self.steps_without_progress = 0;
            } else {
                self.steps_without_progress += 1;
            }
        }

        let reached = distance < self.params.arrive_distance_m as f32;
        let mut status = if !distance.is_finite() || waypoint_cell.is_none() {
            PlanStatus::NoPath
        } else if reached {
            PlanStatus::Reached
        } else {
            PlanStatus::Moving
        };

        let stuck = self.consecutive_collisions >= self.params.escape_after_collisions.max(1)
            || self.steps_without_progress >= self.params.stuck_steps.max(1);
        if self.escape.is_empty() && stuck && status != PlanStatus::Reached {
            self.start_escape(grid, pose);
            self.consecutive_collisions = 0;
            self.steps_without_progress = 0;
            self.best_distance = distance;
        }

        let action = if let Some(a) = self.escape.pop_front() {
            status = PlanStatus::Recovering;
            a
        } else if let Some((wx, wy)) = waypoint {
            let err = wrap_angle((wy - pose.y).atan2(wx - pose.x) - pose.yaw);
            let threshold = self.params.turn_threshold_deg.to_radians();
            // A waypoint in the agent's own cell (goal underfoot) gives no heading: go forward.
            if waypoint_cell == Some(agent) || err.abs() <= threshold {
                Action::MoveForward
            } else if err > 0.0 {
                Action::TurnLeft
            } else {
                Action::TurnRight
            }
        } else {
            // No way on: rotate in place, so the mapper sees more and the caller can re-goal.
            Action::TurnLeft
        };

        self.last_pose = Some(pose);
        self.last_action = Some(action);
        Ok(Plan {
            action,
            status,
            collided,
            waypoint,
            waypoint_cell,
            field: Arc::new(field),
            path,
            distance_m: distance,
            reused_field,
        })
    }

    /// The field a fresh solve stopped at the agent would give: the cached one truncated when
    /// its inputs are unchanged and it reaches far enough, else a new solve (run
    /// `reuse_slack_m` further than needed, then truncated, so later steps can reuse it).
    fn distance_field(
        &mut self,
        (rows, cols): (usize, usize),
        window: Window,
        goal_cells: &[(usize, usize)],
        agent: (usize, usize),
        res: f64,
    ) -> Result<(DistanceField, bool), PlanError> {
        let margin = DEFAULT_STOP_MARGIN_M;
        // What a fresh solve with `stop_at: agent` keeps: everything up to the agent's value
        // plus the margin, or the whole field when the agent is unreachable.
        let limit = |f: &DistanceField| {
            let d = f.get(agent.0, agent.1);
            if d.is_finite() {
                d + margin as f32
            } else {
                f32::INFINITY
            }
        };
        if self.params.reuse_field
            && let Some(c) = &self.cache
            && c.same_inputs(window, goal_cells, &self.traversible)
            && let Some(f) = c.field.truncated(limit(&c.field))
        {
            return Ok((f, true));
        }
        let mut opts = FmmOptions {
            stop_at: Some(agent),
            window: Some(window),
            stop_margin_m: margin,
        };
        if !self.params.reuse_field {
            let f = self
                .solver
                .solve(&self.traversible, rows, cols, goal_cells, res, &opts)?;
            return Ok((f, false));
        }
        opts.stop_margin_m = margin + self.params.reuse_slack_m.max(0.0);
        let big = self
            .solver
            .solve(&self.traversible, rows, cols, goal_cells, res, &opts)?;
        let Some(field) = big.truncated(limit(&big)) else {
            // Float rounding made the front non-monotone (never seen): solve plainly.
            self.cache = None;
            opts.stop_margin_m = margin;
            let f = self
                .solver
                .solve(&self.traversible, rows, cols, goal_cells, res, &opts)?;
            return Ok((f, false));
        };
        match &mut self.cache {
            Some(c) => {
                c.field = big;
                c.goal_cells.clear();
                c.goal_cells.extend_from_slice(goal_cells);
                c.traversible.clone_from(&self.traversible);
            }
            None => {
                self.cache = Some(FieldCache {
                    field: big,
                    goal_cells: goal_cells.to_vec(),
                    traversible: self.traversible.clone(),
                })
            }
        }
        Ok((field, false))
    }

    /// Marks a patch ahead of the agent as blocked, wider with each consecutive collision.
    fn mark_collision(&mut self, grid: &GridSpec, pose: Pose2) {
        let p = &self.params;
        let width = (p.collision_patch_width_m
            + p.collision_patch_growth_m * (self.consecutive_collisions.saturating_sub(1)) as f64)
            .min(p.collision_patch_max_width_m.max(p.collision_patch_width_m));
        let (fx, fy) = (pose.yaw.cos(), pose.yaw.sin());
        let (lx, ly) = (-fy, fx);
        let step = grid.resolution * 0.5;
        let along = (p.collision_patch_depth_m / step).ceil().max(1.0) as usize;
        let across = (width / step).ceil().max(1.0) as usize;
        for i in 0..=along {
            let a = p.collision_patch_ahead_m + p.collision_patch_depth_m * i as f64 / along as f64;
            for j in 0..=across {
                let s = -0.5 * width + width * j as f64 / across as f64;
                if let Some((r, c)) =
                    grid.cell_at(pose.x + a * fx + s * lx, pose.y + a * fy + s * ly)
                {
                    self.collision[r * grid.cols + c] = true;
                }
            }
        }
    }

    /// The next waypoint (world XY): the point `waypoint_radius_m` down the field's gradient
    /// when that straight segment is traversible (sub-cell heading accuracy in the open), else
    /// the centre of the lowest-field cell within the disc that a straight traversible segment
    /// reaches, else the lowest 8-neighbour.
    fn pick_waypoint(
        &self,
        field: &DistanceField,
        grid: &GridSpec,
        pose: Pose2,
        agent: (usize, usize),
    ) -> Option<(f64, f64)> {
        let res = grid.resolution;
        let radius = self.params.waypoint_radius_m.max(res);
        let here = (pose.x, pose.y);
        if let Some((gx, gy)) = descent_direction(field, agent) {
            let p = (pose.x + radius * gx, pose.y + radius * gy);
            // Only when it actually leads downhill (it may not at a ridge of the field).
            let downhill = grid
                .cell_at(p.0, p.1)
                .is_some_and(|(r, c)| field.get(r, c) < field.get(agent.0, agent.1));
            if downhill && self.segment_traversible(grid, here, p) {
                return Some(p);
            }
        }
        let mut best: Option<((usize, usize), f32)> = None;
        for (dr, dc) in disk_offsets(radius / res) {
            let Some(cell) = offset_cell(agent, dr, dc, grid.rows, grid.cols) else {
                continue;
            };
            let v = field.get(cell.0, cell.1);
            if !v.is_finite() || best.is_some_and(|(_, b)| b <= v) {
                continue;
            }
            if self.segment_traversible(grid, here, grid.centre(cell.0, cell.1)) {
                best = Some((cell, v));
            }
        }
        if best.is_none() {
            for (dr, dc) in disk_offsets(1.5) {
                if let Some(cell) = offset_cell(agent, dr, dc, grid.rows, grid.cols) {
                    let v = field.get(cell.0, cell.1);
                    if v.is_finite() && best.is_none_or(|(_, b)| v < b) {
                        best = Some((cell, v));
                    }
                }
            }
        }
        best.map(|((r, c), _)| grid.centre(r, c))
    }

    fn segment_traversible(&self, grid: &GridSpec, from: (f64, f64), to: (f64, f64)) -> bool {
        let len = (to.0 - from.0).hypot(to.1 - from.1);
        let steps = (len / (grid.resolution * 0.5)).ceil().max(1.0) as usize;
        (0..=steps).all(|i| {
            let t = i as f64 / steps as f64;
            grid.cell_at(from.0 + t * (to.0 - from.0), from.1 + t * (to.1 - from.1))
                .is_some_and(|(r, c)| self.traversible[r * grid.cols + c])
        })
    }

    /// Queues turns toward the most open heading (the longest traversible straight run, the
    /// current heading excluded after a collision), then up to two forward steps.
    fn start_escape(&mut self, grid: &GridSpec, pose: Pose2) {
        let turn = self.params.turn_angle_deg.to_radians();
        let turns = ((std::f64::consts::TAU / turn).round() as usize).max(1);
        let step = self.params.forward_step_m;
        let mut best: Option<(usize, usize, f64)> = None; // (k, free steps, penalty)
        for k in 0..turns {
            let rel = k.min(turns - k); // turns needed
            let yaw = pose.yaw + turn * k as f64;
            let (fx, fy) = (yaw.cos(), yaw.sin());
            let mut free = 0;
            while free < 4 {
                let d = step * (free + 1) as f64;
                if !self.segment_traversible(
                    grid,
                    (pose.x, pose.y),
                    (pose.x + d * fx, pose.y + d * fy),
                ) {
                    break;
                }
                free += 1;
            }
            if k == 0 && self.consecutive_collisions > 0 {
                continue;
            }
            let better = match best {
                None => true,
                Some((_, bf, bp)) => free > bf || (free == bf && (rel as f64) < bp),
            };
            if better {
                best = Some((k, free, rel as f64));
            }
        }
        let Some((k, free, _)) = best else {
            return;
        };
        let (action, count) = if k <= turns / 2 {
            (Action::TurnLeft, k)
        } else {
            (Action::TurnRight, turns - k)
        };
        self.escape.extend(std::iter::repeat_n(action, count));
        self.escape
            .extend(std::iter::repeat_n(Action::MoveForward, free.clamp(1, 2)));
    }
}

fn offset_cell(
    (r, c): (usize, usize),
    dr: isize,
    dc: isize,
    rows: usize,
    cols: usize,
) -> Option<(usize, usize)> {
    let (nr, nc) = (r as isize + dr, c as isize + dc);
    (nr >= 0 && nc >= 0 && nr < rows as isize && nc < cols as isize)
        .then_some((nr as usize, nc as usize))
}

/// Unit vector (world x, y) of steepest descent of the field at `cell`: central differences
/// where both neighbours are finite, one-sided toward the finite one otherwise; `None` at a
/// flat spot (inside the goal set) or where the gradient is undefined.
fn descent_direction(field: &DistanceField, (r, c): (usize, usize)) -> Option<(f64, f64)> {
    let v = field.get(r, c) as f64;
    let at = |dr: isize, dc: isize| {
        let (nr, nc) = (r as isize + dr, c as isize + dc);
        if nr < 0 || nc < 0 {
            f64::INFINITY
        } else {
            field.get(nr as usize, nc as usize) as f64
        }
    };
    let diff = |lo: f64, hi: f64| match (lo.is_finite(), hi.is_finite()) {
        (true, true) => 0.5 * (hi - lo),
        (true, false) => v - lo,
        (false, true) => hi - v,
        (false, false) => 0.0,
    };
    // +x is +col, +y is +row.
    let gx = diff(at(0, -1), at(0, 1));
    let gy = diff(at(-1, 0), at(1, 0));
    let norm = gx.hypot(gy);
    (v.is_finite() && v > 0.0 && norm > 1e-9).then(|| (-gx / norm, -gy / norm))
}

/// Follows the field downhill (8-connected, steepest descent per metre) from `start` until a
/// goal cell (value 0) or a cell with no lower neighbour.
fn downhill_path(
    field: &DistanceField,
    start: (usize, usize),
    rows: usize,
    cols: usize,
) -> Vec<(usize, usize)> {
    let mut path = vec![start];
    let mut cur = start;
    let mut v = field.get(cur.0, cur.1);
    while v > 0.0 && path.len() <= rows * cols {
        let mut next: Option<((usize, usize), f32, f32)> = None;
        for (dr, dc) in crate::mapping::grid::NEIGHBOURS_8 {
            let Some(k) = offset_cell(cur, dr as isize, dc as isize, rows, cols) else {
                continue;
            };
            let nv = field.get(k.0, k.1);
            if nv >= v {
                continue;
            }
            let slope = (v - nv)
                / if dr != 0 && dc != 0 {
                    std::f32::consts::SQRT_2
                } else {
                    1.0
                };
            if next.is_none_or(|(_, _, s)| slope > s) {
                next = Some((k, nv, slope));
            }
        }
        let Some((k, nv, _)) = next else { break };
        path.push(k);
        cur = k;
        v = nv;
    }
    path
}

#[cfg(test)]
mod tests {
    use super::*;
    use gamap_task::rng::SimRng;
    use proptest::prelude::*;

    const RES: f64 = 0.05;

    fn grid(rows: usize, cols: usize) -> GridSpec {
        GridSpec::new(RES, Point2::origin(), rows, cols).expect("valid grid")
    }

    /// The agent at a cell centre facing `yaw_deg`.
    fn pose_at(g: &GridSpec, (r, c): (usize, usize), yaw_deg: f64) -> Pose2 {
        let (x, y) = g.centre(r, c);
        Pose2::new(x, y, yaw_deg.to_radians())
    }

    fn plan_once(
        obstacles: &[bool],
        g: &GridSpec,
        pose: Pose2,
        goal: (usize, usize),
        params: PlannerParams,
    ) -> Plan {
        Planner::new(params)
            .plan(obstacles, None, g, pose, &[goal])
            .expect("valid input")
    }

    #[test]
    fn open_grid_actions_follow_the_heading_error() {
        let g = grid(200, 200);
        let free = vec![false; 200 * 200];
        let agent = (100, 100);
        let p = PlannerParams::default();
        // Goal 2.5 m straight ahead (+X).
        let plan = plan_once(&free, &g, pose_at(&g, agent, 0.0), (100, 150), p.clone());
        assert_eq!(plan.action, Action::MoveForward);
        assert_eq!(plan.status, PlanStatus::Moving);
        let (wx, wy) = plan.waypoint.expect("waypoint");
        let (ax, ay) = g.centre(agent.0, agent.1);
        assert!((wx - ax - 0.25).abs() < 0.02 && (wy - ay).abs() < 0.02);
        // Goal 2 m behind and 1 m to the left (+Y is left when facing +X).
        let plan = plan_once(&free, &g, pose_at(&g, agent, 0.0), (120, 60), p.clone());
        assert_eq!(plan.action, Action::TurnLeft);
        let plan = plan_once(&free, &g, pose_at(&g, agent, 0.0), (80, 60), p.clone());
        assert_eq!(plan.action, Action::TurnRight);
        // Heading error 10° → forward; 20° either side → turn toward the goal.
        for (yaw, expect) in [
            (-10.0, Action::MoveForward),
            (10.0, Action::MoveForward),
            (-20.0, Action::TurnLeft),
            (20.0, Action::TurnRight),
        ] {
            let plan = plan_once(&free, &g, pose_at(&g, agent, yaw), (100, 160), p.clone());
            assert_eq!(plan.action, expect, "yaw {yaw}");
        }
        // Distance: 3 m to the goal centre minus the 0.5 m goal dilation.
        let plan = plan_once(&free, &g, pose_at(&g, agent, 0.0), (100, 160), p);
        assert!((plan.distance_m - 2.5).abs() < 0.03, "{}", plan.distance_m);
    }

    #[test]
    fn arrives_inside_the_dilated_goal() {
        let g = grid(100, 100);
        let free = vec![false; 100 * 100];
        let agent = (50, 50);
        // 0.6 m away with a 0.5 m dilation: 0.1 m from the goal set.
        let plan = plan_once(
            &free,
            &g,
            pose_at(&g, agent, 0.0),
            (50, 62),
            PlannerParams::default(),
        );
        assert_eq!(plan.status, PlanStatus::Reached);
        // 1 m away: not yet.
        let plan = plan_once(
            &free,
            &g,
            pose_at(&g, agent, 0.0),
            (50, 70),
            PlannerParams::default(),
        );
        assert_eq!(plan.status, PlanStatus::Moving);
    }

    /// A 6 m × 6 m grid with a wall across rows 60..63 except a doorway at cols 90..110.
    fn wall_with_door() -> Vec<bool> {
        let n = 120;
        let mut o = vec![false; n * n];
        for r in 60..63 {
            for c in 0..n {
                if !(90..110).contains(&c) {
                    o[r * n + c] = true;
                }
            }
        }
        o
    }

    #[test]
    fn path_goes_around_the_wall_through_the_door() {
        let g = grid(120, 120);
        let o = wall_with_door();
        let params = PlannerParams {
            goal_dilation_m: 0.0,
            ..PlannerParams::default()
        };
        let mut planner = Planner::new(params);
        let (agent, goal) = ((20, 60), (100, 60));
        let plan = planner
            .plan(&o, None, &g, pose_at(&g, agent, 90.0), &[goal])
            .expect("valid");
        assert_eq!(plan.path.first(), Some(&agent));
        assert_eq!(plan.path.last(), Some(&goal));
        let t = planner.traversible();
        assert!(
            plan.path.iter().all(|&(r, c)| t[r * 120 + c]),
            "path leaves free space"
        );
        // It crosses the wall rows only inside the doorway, clear of the dilated jambs
        // (obstacle cols ≤ 89 and ≥ 110, dilated by 0.21 m = 4.2 cells).
        let crossing: Vec<_> = plan
            .path
            .iter()
            .filter(|&&(r, _)| (60..63).contains(&r))
            .collect();
        assert!(!crossing.is_empty());
        assert!(
            crossing.iter().all(|&&(_, c)| (94..=105).contains(&c)),
            "{crossing:?}"
        );
        for w in plan.path.windows(2) {
            assert!(plan.field.get(w[1].0, w[1].1) < plan.field.get(w[0].0, w[0].1));
        }
        // Hand-computed detour (cells): the taut string from A = (20, 60) around the dilated
        // jamb (a 4.2-cell disc around obstacle cells (60, 89) and (62, 89)) to B = (100, 60):
        // tangents sqrt(|AC1|² − ρ²) + sqrt(|BC2|² − ρ²), the 2-cell side, and an arc ρ·θ with
        // θ = the 73.3° between the legs + the tangent offsets asin(ρ/|·|). The straight line
        // would be 4.0 m.
        let rho = 4.2f64;
        let (ac1, bc2) = (40f64.hypot(29.0), 38f64.hypot(29.0));
        let theta =
            (29f64 / 40.0).atan() + (29f64 / 38.0).atan() + (rho / ac1).asin() + (rho / bc2).asin();
        let tangents = (ac1 * ac1 - rho * rho).sqrt() + (bc2 * bc2 - rho * rho).sqrt();
        let detour = (tangents + 2.0 + rho * theta) * RES;
        assert!((detour - 5.248).abs() < 0.005, "hand value {detour}");
        let d = plan.distance_m as f64;
        // Measured: the field is 4.2 % longer (first-order FMM around the staircase corner).
        assert!(
            d >= detour * 0.99 && d <= detour * 1.05,
            "field {d} vs detour {detour}"
        );
    }

    #[test]
    fn unreachable_goal_reports_no_path() {
        let g = grid(100, 100);
        let mut o = vec![false; 100 * 100];
        // A closed box around the goal.
        for k in 60..=90 {
            for (r, c) in [(60, k), (90, k), (k, 60), (k, 90)] {
                o[r * 100 + c] = true;
            }
        }
        let plan = plan_once(
            &o,
            &g,
            pose_at(&g, (20, 20), 0.0),
            (75, 75),
            PlannerParams::default(),
        );
        assert_eq!(plan.status, PlanStatus::NoPath);
        assert!(plan.distance_m.is_infinite());
        assert!(plan.path.is_empty());
        assert!(plan.waypoint.is_none());
    }

    #[test]
    fn bad_input_is_an_error() {
        let g = grid(10, 10);
        let mut p = Planner::new(PlannerParams::default());
        let pose = pose_at(&g, (5, 5), 0.0);
        assert!(matches!(
            p.plan(&[false; 99], None, &g, pose, &[(1, 1)]),
            Err(PlanError::SizeMismatch {
                what: "obstacle",
                ..
            })
        ));
        assert!(matches!(
            p.plan(&[false; 100], Some(&[false; 3]), &g, pose, &[(1, 1)]),
            Err(PlanError::SizeMismatch {
                what: "explored",
                ..
            })
        ));
        assert!(matches!(
            p.plan(
                &[false; 100],
                None,
                &g,
                Pose2::new(-1.0, 0.2, 0.0),
                &[(1, 1)]
            ),
            Err(PlanError::AgentOutsideGrid { .. })
        ));
        assert!(matches!(
            p.plan(&[false; 100], None, &g, pose, &[(10, 1)]),
            Err(PlanError::Fmm(FmmError::OutOfGrid { .. }))
        ));
    }

    #[test]
    fn blocked_forward_is_not_repeated_forever() {
        // The map shows nothing ahead, but every forward step is blocked (an unmapped
        // obstacle): the planner must switch to a different action within a few steps.
        let g = grid(120, 120);
        let free = vec![false; 120 * 120];
        let mut planner = Planner::new(PlannerParams::default());
        let pose = pose_at(&g, (60, 30), 0.0);
        let mut actions = Vec::new();
        let mut collided = false;
        for _ in 0..4 {
            let plan = planner
                .plan(&free, None, &g, pose, &[(60, 100)])
                .expect("valid");
            collided |= plan.collided;
            actions.push(plan.action);
            if plan.action != Action::MoveForward {
                break;
            }
            // The pose stays put: a collision.
        }
        assert!(collided, "collision not detected: {actions:?}");
        assert!(
            actions.iter().any(|&a| a != Action::MoveForward),
            "{actions:?}"
        );
    }

    #[test]
    fn collision_streak_starts_an_escape() {
        // A planner whose patches cannot steer it (zero-width patches): after
        // `escape_after_collisions` bumps it must run the escape manoeuvre.
        let g = grid(120, 120);
        let free = vec![false; 120 * 120];
        let params = PlannerParams {
            collision_patch_width_m: 0.0,
            collision_patch_growth_m: 0.0,
            collision_patch_depth_m: 0.0,
            collision_patch_ahead_m: 5.0, // far away: no influence on the waypoint
            ..PlannerParams::default()
        };
        let mut planner = Planner::new(params.clone());
        let pose = pose_at(&g, (60, 30), 0.0);
        let mut statuses = Vec::new();
        for _ in 0..(params.escape_after_collisions + 2) {
            let plan = planner
                .plan(&free, None, &g, pose, &[(60, 100)])
                .expect("valid");
            statuses.push((plan.status, plan.action));
        }
        let first_recovery = statuses
            .iter()
            .position(|&(s, _)| s == PlanStatus::Recovering)
            .expect("no escape started");
        assert_eq!(
            first_recovery, params.escape_after_collisions,
            "{statuses:?}"
        );
        assert_ne!(
            statuses[first_recovery].1,
            Action::MoveForward,
            "escape turns first"
        );
    }

    /// Habitat-like point agent: forward 0.25 m unless the 0.18 m disc would touch an obstacle
    /// cell somewhere along the move (then it stays put); turns of 30°.
    fn step(o: &[bool], g: &GridSpec, pose: Pose2, action: Action) -> Pose2 {
        match action {
            Action::TurnLeft => Pose2::new(pose.x, pose.y, pose.yaw + 30f64.to_radians()),
            Action::TurnRight => Pose2::new(pose.x, pose.y, pose.yaw - 30f64.to_radians()),
            Action::Stop => pose,
            Action::MoveForward => {
                let (nx, ny) = (
                    pose.x + 0.25 * pose.yaw.cos(),
                    pose.y + 0.25 * pose.yaw.sin(),
                );
                let blocked = (0..=5).any(|i| {
                    let t = i as f64 / 5.0;
                    disc_hits(o, g, pose.x + t * (nx - pose.x), pose.y + t * (ny - pose.y))
                });
                if blocked {
                    pose
                } else {
                    Pose2::new(nx, ny, pose.yaw)
                }
            }
        }
    }

    fn disc_hits(o: &[bool], g: &GridSpec, x: f64, y: f64) -> bool {
        let r = 0.18;
        let (c0, c1) = (
            ((x - r) / RES).floor() as isize,
            ((x + r) / RES).floor() as isize,
        );
        let (r0, r1) = (
            ((y - r) / RES).floor() as isize,
            ((y + r) / RES).floor() as isize,
        );
        for row in r0..=r1 {
            for col in c0..=c1 {
                if row < 0 || col < 0 || row >= g.rows as isize || col >= g.cols as isize {
                    return true; // leaving the map counts as a wall
                }
                if !o[row as usize * g.cols + col as usize] {
                    continue;
                }
                // Distance from the disc centre to the cell's square.
                let dx = (x - x.clamp(col as f64 * RES, (col + 1) as f64 * RES)).abs();
                let dy = (y - y.clamp(row as f64 * RES, (row + 1) as f64 * RES)).abs();
                if dx.hypot(dy) < r {
                    return true;
                }
            }
        }
        false
    }

    /// Drives from `start` to `goal`; returns the steps taken to reach, or `None`. (Measured:
    /// 50, 38, 77 and 36 steps on the four maps below; budgets are about twice that.)
    fn drive(
        o: &[bool],
        g: &GridSpec,
        start: Pose2,
        goal: (usize, usize),
        budget: usize,
    ) -> Option<usize> {
        let mut planner = Planner::new(PlannerParams::default());
        let mut pose = start;
        for k in 0..budget {
            let plan = planner.plan(o, None, g, pose, &[goal]).expect("valid");
            if plan.status == PlanStatus::Reached {
                let (gx, gy) = g.centre(goal.0, goal.1);
                assert!(
                    (pose.x - gx).hypot(pose.y - gy) < 0.8,
                    "reached too far away"
                );
                return Some(k);
            }
            assert!(!disc_hits(o, g, pose.x, pose.y), "agent inside an obstacle");
            pose = step(o, g, pose, plan.action);
        }
        None
    }

    fn room_walls(n: usize) -> Vec<bool> {
        let mut o = vec![false; n * n];
        for k in 0..n {
            for w in 0..2 {
                for (r, c) in [(w, k), (n - 1 - w, k), (k, w), (k, n - 1 - w)] {
                    o[r * n + c] = true;
                }
            }
        }
        o
    }

    #[test]
    fn drives_a_point_agent_to_the_goal_on_synthetic_maps() {
        let n = 120;
        let g = grid(n, n);
        // Empty room, start facing away from the goal.
        let room = room_walls(n);
        let steps = drive(&room, &g, pose_at(&g, (15, 15), 180.0), (105, 105), 120);
        assert!(steps.is_some(), "empty room");
        // Wall with a doorway.
        let mut door = wall_with_door();
        for (i, v) in room.iter().enumerate() {
            door[i] |= v;
        }
        let steps = drive(&door, &g, pose_at(&g, (20, 30), 0.0), (100, 30), 100);
        assert!(steps.is_some(), "doorway");
        // Serpentine: two staggered walls.
        let mut serp = room.clone();
        for c in 0..85 {
            for r in 40..43 {
                serp[r * n + c] = true;
            }
        }
        for c in 35..n {
            for r in 80..83 {
                serp[r * n + c] = true;
            }
        }
        let steps = drive(&serp, &g, pose_at(&g, (15, 15), 90.0), (105, 105), 180);
        assert!(steps.is_some(), "serpentine");
        // Clutter: random boxes, start and goal cleared.
        let mut rng = SimRng::new(11);
        let mut clutter = room.clone();
        for _ in 0..14 {
            let (h, w) = (rng.below(10) + 4, rng.below(10) + 4);
            let (r, c) = (rng.below(n - h - 30) + 15, rng.below(n - w - 30) + 15);
            for rr in r..r + h {
                for cc in c..c + w {
                    clutter[rr * n + cc] = true;
                }
            }
        }
        for (cr, cc) in [(10usize, 10usize), (108, 108)] {
            for r in cr - 8..cr + 8 {
                for c in cc - 8..cc + 8 {
                    clutter[r * n + c] = false;
                }
            }
            for k in 0..n {
                for w in 0..2 {
                    for (r, c) in [(w, k), (n - 1 - w, k), (k, w), (k, n - 1 - w)] {
                        clutter[r * n + c] = true;
                    }
                }
            }
        }
        let steps = drive(&clutter, &g, pose_at(&g, (10, 10), 45.0), (108, 108), 120);
        assert!(steps.is_some(), "clutter");
    }

    #[test]
    fn explored_window_gives_the_same_plan_inside_it() {
        let g = grid(200, 200);
        let o = vec![false; 200 * 200];
        let mut explored = vec![false; 200 * 200];
        for r in 40..80 {
            for c in 40..80 {
                explored[r * 200 + c] = true;
            }
        }
        let pose = pose_at(&g, (50, 50), 0.0);
        let full = Planner::new(PlannerParams::default())
            .plan(&o, None, &g, pose, &[(60, 75)])
            .expect("valid");
        let win = Planner::new(PlannerParams::default())
            .plan(&o, Some(&explored), &g, pose, &[(60, 75)])
            .expect("valid");
        assert_eq!(full.action, win.action);
        assert_eq!(full.distance_m, win.distance_m);
        // Bounding box of the explored cells (40..80)², the dilated goal (rows 50..71,
        // cols 65..86) and the agent, grown by the 1 m = 20-cell margin.
        assert_eq!(
            win.field.window(),
            Window {
                row0: 20,
                col0: 20,
                rows: 80,
                cols: 86
            }
        );
        assert!(win.field.get(19, 50).is_infinite());
    }

    #[test]
    fn reused_fields_give_exactly_the_fresh_plan() {
        // Two planners in lockstep on the same inputs, one reusing fields, one always solving
        // afresh: every plan must agree bit for bit while the map, goals and pose change.
        let n = 120;
        let g = grid(n, n);
        let mut o = wall_with_door();
        for (i, v) in room_walls(n).iter().enumerate() {
            o[i] |= v;
        }
        let mut explored = vec![false; n * n];
        for r in 5..115 {
            for c in 5..70 {
                explored[r * n + c] = true;
            }
        }
        let fresh_params = PlannerParams {
            reuse_field: false,
            ..PlannerParams::default()
        };
        let mut cached = Planner::new(PlannerParams::default());
        let mut fresh = Planner::new(fresh_params);
        let mut pose = pose_at(&g, (20, 30), 0.0);
        let mut goal = (100, 30);
        let (mut reused, mut steps) = (0, 0);
        for k in 0..90 {
            if k == 25 {
                // A new obstacle inside the window invalidates the cache.
                for r in 30..34 {
                    for c in 40..44 {
                        o[r * n + c] = true;
                    }
                }
            }
            if k == 45 {
                goal = (25, 100); // a new goal
            }
            if k == 60 {
                // Exploring grows the window.
                for r in 5..115 {
                    for c in 70..110 {
                        explored[r * n + c] = true;
                    }
                }
            }
            let e = (k % 2 == 0).then_some(&explored[..]);
            let a = cached.plan(&o, e, &g, pose, &[goal]).expect("valid");
            let b = fresh.plan(&o, e, &g, pose, &[goal]).expect("valid");
            assert!(!b.reused_field);
            assert_eq!(a.action, b.action, "step {k}");
            assert_eq!(a.status, b.status, "step {k}");
            assert_eq!(a.waypoint, b.waypoint, "step {k}");
            assert_eq!(a.path, b.path, "step {k}");
            assert_eq!(a.distance_m.to_bits(), b.distance_m.to_bits(), "step {k}");
            assert_eq!(a.field.window(), b.field.window(), "step {k}");
            assert_eq!(a.field.accepted(), b.field.accepted(), "step {k}");
            assert!(
                a.field
                    .values()
                    .iter()
                    .zip(b.field.values())
                    .all(|(x, y)| x.to_bits() == y.to_bits()),
                "step {k}: fields differ"
            );
            reused += a.reused_field as usize;
            steps += 1;
            // Alternate between walking (the agent moves, usually toward the goal) and turning
            // in place away from it (pose unchanged cell-wise: the cache should serve).
            let action = if k % 3 == 2 {
                Action::TurnLeft
            } else {
                a.action
            };
            pose = step(&o, &g, pose, action);
        }
        assert!(
            reused >= 10,
            "only {reused} of {steps} steps reused the field"
        );
        assert!(
            reused < steps,
            "every step reused: the invalidations never fired"
        );
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(24))]
        #[test]
        fn path_is_monotone_and_traversible(seed in any::<u64>()) {
            let n = 60;
            let g = grid(n, n);
            let mut rng = SimRng::new(seed);
            let mut o = vec![false; n * n];
            for _ in 0..6 {
                let (h, w) = (rng.below(8) + 2, rng.below(8) + 2);
                let (r, c) = (rng.below(n - h), rng.below(n - w));
                for rr in r..r + h {
                    for cc in c..c + w {
                        o[rr * n + cc] = true;
                    }
                }
            }
            let agent = (rng.below(n), rng.below(n));
            let goal = (rng.below(n), rng.below(n));
            let mut planner = Planner::new(PlannerParams::default());
            let plan = planner.plan(&o, None, &g, pose_at(&g, agent, 0.0), &[goal]).expect("valid");
            if plan.distance_m.is_finite() {
                prop_assert_eq!(plan.path[0], agent);
                let end = *plan.path.last().expect("non-empty");
                prop_assert_eq!(plan.field.get(end.0, end.1), 0.0);
                let t = planner.traversible();
                for w in plan.path.windows(2) {
                    prop_assert!(plan.field.get(w[1].0, w[1].1) < plan.field.get(w[0].0, w[0].1));
                    prop_assert!(t[w[1].0 * n + w[1].1] || plan.field.get(w[1].0, w[1].1) == 0.0);
                    prop_assert!(w[0].0.abs_diff(w[1].0) <= 1 && w[0].1.abs_diff(w[1].1) <= 1);
                }
            } else {
                prop_assert_eq!(plan.status, PlanStatus::NoPath);
            }
        }
    }
}
