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

use super::fmm::{DistanceField, FmmError, FmmOptions, FmmSolver, Window};
use crate::Action;
use crate::geometry::{Pose2, wrap_angle};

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
        }
    }
}

/// Geometry of the planning grid: row-major `rows × cols` square cells of `resolution`
/// metres; cell `(row, col)` covers world `x ∈ [origin_x + col·res, origin_x + (col+1)·res)`
/// and `y ∈ [origin_y + row·res, …)`, so rows grow with +Y and columns with +X.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct PlanGrid {
    /// Number of rows (along +Y).
    pub rows: usize,
    /// Number of columns (along +X).
    pub cols: usize,
    /// Cell size in metres.
    pub resolution: f64,
    /// World X of the grid's min-X edge.
    pub origin_x: f64,
    /// World Y of the grid's min-Y edge.
    pub origin_y: f64,
}

impl PlanGrid {
    /// The cell holding world point `(x, y)`, or `None` outside the grid.
    pub fn cell_of(&self, x: f64, y: f64) -> Option<(usize, usize)> {
        let c = ((x - self.origin_x) / self.resolution).floor();
        let r = ((y - self.origin_y) / self.resolution).floor();
        (r >= 0.0 && c >= 0.0 && r < self.rows as f64 && c < self.cols as f64)
            .then_some((r as usize, c as usize))
    }

    /// World `(x, y)` of a cell's centre.
    pub fn centre(&self, row: usize, col: usize) -> (f64, f64) {
        (
            self.origin_x + (col as f64 + 0.5) * self.resolution,
            self.origin_y + (row as f64 + 0.5) * self.resolution,
        )
    }

    fn cells(&self) -> usize {
        self.rows * self.cols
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
        for i in 0..obstacles.len() {
            if obstacles[i] == self.prev[i] {
                continue;
            }
            let add = obstacles[i];
            self.prev[i] = add;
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
        }
    }

    /// The settings.
    pub fn params(&self) -> &PlannerParams {
        &self.params
    }

    /// Forgets collisions, visited cells and motion history (call at episode start).
    pub fn reset(&mut self) {
        self.collision.clear();
        self.visited.clear();
        self.last_pose = None;
        self.last_action = None;
        self.consecutive_collisions = 0;
        self.best_distance = f32::INFINITY;
        self.steps_without_progress = 0;
        self.escape.clear();
    }

    /// The traversible mask used by the last plan (row-major, full grid).
    pub fn traversible(&self) -> &[bool] {
        &self.traversible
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
        grid: &PlanGrid,
        pose: Pose2,
        goals: &[(usize, usize)],
    ) -> Result<Plan, PlanError> {
        let (rows, cols, res) = (grid.rows, grid.cols, grid.resolution);
        let n = grid.cells();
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
            .cell_of(pose.x, pose.y)
            .ok_or(PlanError::AgentOutsideGrid {
                x: pose.x,
                y: pose.y,
            })?;
        if self.collision.len() != n {
            self.collision = vec![false; n];
            self.visited = vec![false; n];
        }

        // Collision detection from odometry.
        let collided = match (self.last_action, self.last_pose) {
            (Some(Action::MoveForward), Some(prev)) => {
                (pose.x - prev.x).hypot(pose.y - prev.y) < self.params.collision_threshold_m
            }
            _ => false,
        };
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
        let goal_offsets = disk_offsets(self.params.goal_dilation_m / res);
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
        let field = self.solver.solve(
            &self.traversible,
            rows,
            cols,
            &goal_cells,
            res,
            &FmmOptions {
                stop_at: Some(agent),
                window,
                ..FmmOptions::default()
            },
        )?;
        let distance = field.get(agent.0, agent.1);

        let waypoint_cell = if distance.is_finite() {
            self.pick_waypoint(&field, grid, pose, agent)
        } else {
            None
        };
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
        } else if let Some((wr, wc)) = waypoint_cell {
            let (wx, wy) = grid.centre(wr, wc);
            let err = wrap_angle((wy - pose.y).atan2(wx - pose.x) - pose.yaw);
            let threshold = self.params.turn_threshold_deg.to_radians();
            // A waypoint in the agent's own cell (goal underfoot) gives no heading: go forward.
            if (wr, wc) == agent || err.abs() <= threshold {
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
            waypoint: waypoint_cell.map(|(r, c)| grid.centre(r, c)),
            waypoint_cell,
            field: Arc::new(field),
            path,
            distance_m: distance,
        })
    }

    /// Marks a patch ahead of the agent as blocked, wider with each consecutive collision.
    fn mark_collision(&mut self, grid: &PlanGrid, pose: Pose2) {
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
                    grid.cell_of(pose.x + a * fx + s * lx, pose.y + a * fy + s * ly)
                {
                    self.collision[r * grid.cols + c] = true;
                }
            }
        }
    }

    /// The lowest-field cell within the waypoint disc that a straight traversible segment
    /// reaches; falls back to the lowest 8-neighbour when every segment is blocked.
    fn pick_waypoint(
        &self,
        field: &DistanceField,
        grid: &PlanGrid,
        pose: Pose2,
        agent: (usize, usize),
    ) -> Option<(usize, usize)> {
        let res = grid.resolution;
        let radius = self.params.waypoint_radius_m.max(res);
        let mut best: Option<((usize, usize), f32)> = None;
        for (dr, dc) in disk_offsets(radius / res) {
            let Some(cell) = offset_cell(agent, dr, dc, grid.rows, grid.cols) else {
                continue;
            };
            let v = field.get(cell.0, cell.1);
            if !v.is_finite() || best.is_some_and(|(_, b)| b <= v) {
                continue;
            }
            let (x, y) = grid.centre(cell.0, cell.1);
            if self.segment_traversible(grid, (pose.x, pose.y), (x, y)) {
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
        best.map(|(c, _)| c)
    }

    fn segment_traversible(&self, grid: &PlanGrid, from: (f64, f64), to: (f64, f64)) -> bool {
        let len = (to.0 - from.0).hypot(to.1 - from.1);
        let steps = (len / (grid.resolution * 0.5)).ceil().max(1.0) as usize;
        (0..=steps).all(|i| {
            let t = i as f64 / steps as f64;
            grid.cell_of(from.0 + t * (to.0 - from.0), from.1 + t * (to.1 - from.1))
                .is_some_and(|(r, c)| self.traversible[r * grid.cols + c])
        })
    }

    /// Queues turns toward the most open heading (the longest traversible straight run, the
    /// current heading excluded after a collision), then up to two forward steps.
    fn start_escape(&mut self, grid: &PlanGrid, pose: Pose2) {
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
        for (dr, dc) in [
            (-1, -1),
            (-1, 0),
            (-1, 1),
            (0, -1),
            (0, 1),
            (1, -1),
            (1, 0),
            (1, 1),
        ] {
            let Some(k) = offset_cell(cur, dr, dc, rows, cols) else {
                continue;
            };
            let nv = field.get(k.0, k.1);
            if nv >= v {
                continue;
            }
            let slope = (v - nv) / if dr != 0 && dc != 0 { 1.414_213_5 } else { 1.0 };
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
