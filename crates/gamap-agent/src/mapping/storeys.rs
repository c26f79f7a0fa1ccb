//! Storeys from the agent's own sensing: which floor it stands on (from its height alone) and
//! where the stairs are (from depth alone). Nothing here reads the simulator.
//!
//! - [`StoreyTracker`]: the agent's foot height (camera height minus its mounting height) is on
//!   a known storey when it is within [`STOREY_TOLERANCE_M`] of that storey's floor; a new storey
//!   begins when the agent has climbed or descended at least [`MIN_STOREY_GAP_M`] and walks level
//!   there.
//! - [`HeightMap`]: per coarse cell, the lowest and highest point seen, relative to the storey's
//!   floor. [`HeightMap::stairs`] finds flights in it: bands of cells, each as flat as a tread
//!   or two, that rise (or fall) from the floor in steps the agent can climb, to at least
//!   [`STAIR_MIN_RISE_M`]. A wall spans too much height in one cell, a table top or a bed is one
//!   step too high above the floor beside it, clutter never rises a metre: none is a stair.
//!   A ramp is a stair by this rule, as it is to a navmesh.
//!
//!   A flight down is seldom seen that way: a level camera's view (31.7° below the horizon at
//!   habitat's 640×480, 79°) is shallower than a flight (33° for 0.175 m on 0.27 m), so from
//!   the floor above no tread is ever in view. What is seen is the well: points far below the
//!   floor, seen through cells where the floor should have been. Such cells, next to the floor
//!   and never seen as floor themselves, are a flight down too ([`DROP_BELOW_M`]); the agent
//!   finds out by walking in (the navmesh lets it down a flight and stops it at an edge).

use std::collections::VecDeque;

use nalgebra::Point2;
use serde::Serialize;

use super::grid::{Cell, GridError, GridSpec, NEIGHBOURS_4};
use gamap_task::Observation;
use gamap_task::geometry::{ProjectionError, ProjectionParams, for_each_sample};

/// A foot height within this of a storey's floor stands on it, metres (a stair's first and
/// last risers, ≤ 0.2 m, stay within it; half a storey never does).
pub const STOREY_TOLERANCE_M: f64 = 0.25;
/// Floors closer than this are one storey, metres. Habitat's and HM3D's storeys are 2.4 m or
/// more floor to floor; a landing halfway up a flight (about 1.4 m) is not a storey.
pub const MIN_STOREY_GAP_M: f64 = 2.0;
/// Side of a height-map cell, metres: at least a tread's going (0.25–0.28 m in gamap's houses,
/// 0.22 m or more by building codes), so every cell of a flight seen from below holds a riser.
pub const STAIR_CELL_M: f64 = 0.3;
/// A cell one can stand on spans at most this much height (two risers), metres.
pub const MAX_CELL_SPREAD_M: f64 = 0.45;
/// Neighbouring cells of a flight differ by at most this (two risers of at most 0.2 m, which is
/// habitat's navmesh max climb), metres.
pub const MAX_STEP_M: f64 = 0.4;
/// A cell whose lowest point is within this of the floor is floor, metres.
pub const FLOOR_LEVEL_M: f64 = 0.1;
/// A climbable band that rises or falls this far from the floor is a stair, metres: more than
/// any furniture top reachable in climbable steps, less than any storey.
pub const STAIR_MIN_RISE_M: f64 = 1.0;
/// Points farther below the floor than this are not recorded (beyond the next storey's
/// floor), metres.
pub const HEIGHT_RANGE_M: f64 = 3.5;
/// Points higher above the floor than this are not recorded, metres: below any ceiling (rooms
/// are 2.1 m high or more), whose points would make every cell under it look like a wall. A
/// flight up is seen to this height; the agent climbs the rest.
pub const MAX_SURFACE_HEIGHT_M: f64 = 1.9;
/// A point this far below the floor was seen through a hole in it (a stairwell), metres.
pub const DROP_BELOW_M: f64 = 0.5;
/// A well this many cells (1.5 m) from the floor across cells never seen still meets it:
/// the strip a level camera at 0.88 m cannot see (1.43 m at habitat's 79° by 4:3).
const BLIND_STRIP_CELLS: usize = 5;
/// Points seen through a cell before it counts as a hole.
const DROP_EVIDENCE: u16 = 3;
/// Cells within this of a flight's highest level count as its top, metres.
const TOP_LEVEL_M: f64 = 0.1;
/// A forward step moves at least this far horizontally, metres (habitat's is 0.25).
const MOVED_M: f64 = 0.1;
/// A step that changes the foot height by less than this is level, metres (risers are 0.15 m
/// or more; the navmesh's own unevenness is a few centimetres). The start's floor is found
/// and confirmed by it: that floor may lie anywhere, so a looser rule would take a flight
/// climbed across its treads for one (0.097 m a step at 56° off its axis, `s20050-2`).
const LEVEL_M: f64 = 0.03;
/// A step that changes the foot height by less than this settles a new storey, which is
/// looked for only a storey's worth ([`MIN_STOREY_GAP_M`]) from every known floor, metres: a
/// forward step along a flight changes the height by 0.15 m or more, diagonally by 0.12,
/// while the navmesh's surface past a flight's foot runs on as a ramp and jitters by up to
/// 0.1 m (Recast's detail mesh), which [`LEVEL_M`] would never see settle.
const SETTLING_LEVEL_M: f64 = 0.1;
/// Level forward steps that settle the agent on a new storey.
const SETTLING_STEPS: usize = 2;
/// Level forward steps at the start's height that confirm it as a floor: about a metre, more
/// than a tread between railings allows, so that a start on a flight (HM3D v1 draws starts
/// anywhere navigable) is not taken for a floor.
const CONFIRMING_STEPS: usize = 4;
/// Settling this far from the unconfirmed start height moves the start's floor there, metres:
/// less than a riser (0.15 m or more), more than the navmesh's unevenness.
const REFLOOR_M: f64 = 0.1;

/// Which way a flight goes from the storey it was seen on.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum StairDirection {
    /// To a storey above.
    Up,
    /// To a storey below.
    Down,
}

/// A flight found in a [`HeightMap`].
#[derive(Clone, Debug, PartialEq)]
pub struct StairRegion {
    /// Up or down from this storey.
    pub direction: StairDirection,
    /// Its farthest level seen, relative to this storey's floor (negative going down), metres.
    pub rise_m: f64,
    /// Height-map cells of the flight and of its top level seen.
    pub cells: Vec<Cell>,
    /// Where it leaves this storey's floor (world XY): the centre of its cells next to floor.
    pub foot: Point2<f64>,
    /// Where it arrives as far as it is seen (world XY): the top-level cell nearest the flight.
    pub exit: Point2<f64>,
}

/// Lowest and highest point seen per coarse cell, relative to a storey's floor.
#[derive(Clone, Debug)]
pub struct HeightMap {
    grid: GridSpec,
    floor_z: f64,
    low: Vec<f32>,
    high: Vec<f32>,
    /// Points at floor level seen in the cell.
    floor_points: Vec<u16>,
    /// Points far below the floor seen through the cell, and the lowest of them.
    drop: Vec<u16>,
    deepest: Vec<f32>,
    /// Sum of the camera positions (world XY) the cell was seen through from.
    seen_from: Vec<[f32; 2]>,
}

impl HeightMap {
    /// An empty height map covering `extent` (the storey's fine grid) in [`STAIR_CELL_M`] cells.
    pub fn covering(extent: &GridSpec, floor_z: f64) -> Result<Self, GridError> {
        let size_x = extent.cols as f64 * extent.resolution;
        let size_y = extent.rows as f64 * extent.resolution;
        let cols = (size_x / STAIR_CELL_M).ceil() as usize;
        let rows = (size_y / STAIR_CELL_M).ceil() as usize;
        let grid = GridSpec::new(STAIR_CELL_M, extent.origin, rows, cols)?;
        let n = grid.len();
        Ok(Self {
            grid,
            floor_z,
            low: vec![f32::INFINITY; n],
            high: vec![f32::NEG_INFINITY; n],
            floor_points: vec![0; n],
            drop: vec![0; n],
            deepest: vec![0.0; n],
            seen_from: vec![[0.0; 2]; n],
        })
    }

    /// The coarse grid.
    pub fn grid(&self) -> &GridSpec {
        &self.grid
    }

    /// World Z heights are measured from.
    pub fn floor_z(&self) -> f64 {
        self.floor_z
    }

    /// Lowest and highest point seen in `cell` above the floor, `None` where nothing was seen.
    pub fn range_at(&self, cell: Cell) -> Option<(f32, f32)> {
        if cell.row >= self.grid.rows || cell.col >= self.grid.cols {
            return None;
        }
        let i = self.grid.index(cell);
        self.low[i].is_finite().then(|| (self.low[i], self.high[i]))
    }

    /// Points seen far below the floor through `cell` (a hole in it), and the lowest of them
    /// relative to the floor; `(0, 0.0)` outside the grid.
    pub fn seen_through(&self, cell: Cell) -> (u16, f32) {
        if cell.row >= self.grid.rows || cell.col >= self.grid.cols {
            return (0, 0.0);
        }
        let i = self.grid.index(cell);
        (self.drop[i], self.deepest[i])
    }

    /// Adds one frame's depth points (the same pixels and validity as the maps use).
    pub fn update(
        &mut self,
        obs: &Observation,
        projection: &ProjectionParams,
    ) -> Result<(), ProjectionError> {
        let locator = self.grid.locator();
        let (grid, floor_z) = (self.grid, self.floor_z);
        let camera = obs.world_from_camera.translation.vector;
        let Self {
            low,
            high,
            floor_points,
            drop,
            deepest,
            seen_from,
            ..
        } = self;
        let eye = [camera.x as f32, camera.y as f32];
        // Seen through the floor plane: no floor where the ray crossed it.
        let see_through = |w: nalgebra::Point3<f64>,
                           drop: &mut [u16],
                           deepest: &mut [f32],
                           seen_from: &mut [[f32; 2]]| {
            let h = w.z - floor_z;
            if h >= -DROP_BELOW_M || camera.z <= floor_z {
                return;
            }
            let s = (floor_z - camera.z) / (w.z - camera.z);
            let crossing = Point2::new(
                camera.x + s * (w.x - camera.x),
                camera.y + s * (w.y - camera.y),
            );
            if let Some(cell) = locator.world_to_cell(crossing) {
                let i = grid.index(cell);
                if drop[i] < u16::MAX {
                    drop[i] += 1;
                    seen_from[i][0] += eye[0];
                    seen_from[i][1] += eye[1];
                }
                deepest[i] = deepest[i].min(h.max(-HEIGHT_RANGE_M) as f32);
            }
        };
        let mut beyond_range = Vec::new();
        for_each_sample(
            &obs.depth,
            &obs.intrinsics,
            &obs.world_from_camera,
            projection,
            obs.depth_clip,
            |_, _, _, w| {
                let h = w.z - floor_z;
                if !(-HEIGHT_RANGE_M..=MAX_SURFACE_HEIGHT_M).contains(&h) {
                    return;
                }
                if let Some(cell) = locator.world_to_cell(Point2::new(w.x, w.y)) {
                    let i = grid.index(cell);
                    low[i] = low[i].min(h as f32);
                    high[i] = high[i].max(h as f32);
                    if h.abs() <= FLOOR_LEVEL_M {
                        floor_points[i] = floor_points[i].saturating_add(1);
                    }
                }
                see_through(w, drop, deepest, seen_from);
            },
            // A ray that met nothing within the sensor's range went through the floor plane
            // where it crossed it, if it was below it by then. From a flight's head that is
            // nearly every ray into the well: the flight's far end is beyond the range (a
            // 2.8 m flight seen from 1.5 m back ends 6 m away, habitat's range is 5 m).
            |_, _, _, w| beyond_range.push(w),
        )?;
        for w in beyond_range {
            see_through(w, drop, deepest, seen_from);
        }
        Ok(())
    }

    /// The flights seen so far (see the module's rule), largest rise first.
    pub fn stairs(&self) -> Vec<StairRegion> {
        let g = self.grid;
        let n = g.len();
        let walkable = |i: usize| {
            self.low[i].is_finite() && self.high[i] - self.low[i] <= MAX_CELL_SPREAD_M as f32
        };
        let is_floor = |i: usize| walkable(i) && self.low[i].abs() <= FLOOR_LEVEL_M as f32;
        let climbable = |a: usize, b: usize| (self.low[a] - self.low[b]).abs() <= MAX_STEP_M as f32;
        let neighbours = |i: usize| neighbours_4(g, i);
        let mut label = vec![u32::MAX; n];
        let mut regions = Vec::new();
        let mut queue = VecDeque::new();
        for seed in 0..n {
            if label[seed] != u32::MAX || !walkable(seed) || is_floor(seed) {
                continue;
            }
            // One component of off-floor walkable cells joined by climbable steps.
            let id = regions.len() as u32;
            label[seed] = id;
            queue.push_back(seed);
            let mut cells = Vec::new();
            let mut attached = Vec::new();
            while let Some(i) = queue.pop_front() {
                cells.push(i);
                let mut touches_floor = false;
                for j in neighbours(i) {
                    if !walkable(j) || !climbable(i, j) {
                        continue;
                    }
                    if is_floor(j) {
                        touches_floor = true;
                    } else if label[j] == u32::MAX {
                        label[j] = id;
                        queue.push_back(j);
                    }
                }
                if touches_floor {
                    attached.push(i);
                }
            }
            regions.push(self.region(&cells, &attached));
        }
        let mut stairs: Vec<StairRegion> = regions.into_iter().flatten().collect();
        stairs.extend(self.wells(&is_floor));
        stairs.sort_by(|a, b| b.rise_m.abs().total_cmp(&a.rise_m.abs()));
        stairs
    }

    /// Flights down seen as wells: groups of cells seen through to far below the floor, never
    /// seen as floor, next to floor.
    fn wells(&self, is_floor: &dyn Fn(usize) -> bool) -> Vec<StairRegion> {
        let g = self.grid;
        let n = g.len();
        // Treads seen in it (below the floor) are no reason to doubt it.
        let is_hole = |i: usize| self.drop[i] >= DROP_EVIDENCE && self.floor_points[i] == 0;
        let neighbours = |i: usize| neighbours_4(g, i);
        let centre = |i: usize| g.cell_center(g.cell_of(i));
        let mut seen = vec![false; n];
        let mut out = Vec::new();
        let mut queue = VecDeque::new();
        for seed in 0..n {
            if seen[seed] || !is_hole(seed) {
                continue;
            }
            seen[seed] = true;
            queue.push_back(seed);
            let (mut cells, mut attached) = (Vec::new(), Vec::new());
            while let Some(i) = queue.pop_front() {
                cells.push(i);
                let mut edge = false;
                for j in neighbours(i) {
                    if is_floor(j) {
                        edge = true;
                    } else if !seen[j] && is_hole(j) {
                        seen[j] = true;
                        queue.push_back(j);
                    }
                }
                if edge {
                    attached.push(i);
                }
            }
            // A flight's well is at least two cells; one cell is a glimpse through a gap.
            if cells.len() < 2 {
                continue;
            }
            // Where it meets the floor: the cells next to floor, else the floor across a blind
            // strip (an agent standing at a flight's head sees neither its first treads nor the
            // floor at its feet: nothing nearer than 1.43 m at habitat's camera is in view).
            let contact: Vec<usize> = if attached.is_empty() {
                self.floor_across_blind_strip(&cells, is_floor)
            } else {
                attached
            };
            if contact.is_empty() {
                continue;
            }
            // The well's axis (its cells' principal direction, through their centroid), from
            // the end it was seen into to the far end: the flight runs along it. Only its open
            // end lets a level camera see in (its sides and far end have railings above the
            // camera), so where it was seen from says which end that is; the floor it meets
            // may lie at either end (beyond the far end's railing too).
            let edge = contact
                .iter()
                .fold(nalgebra::Vector2::zeros(), |s, &i| s + centre(i).coords)
                / contact.len() as f64;
            let (eyes, looks) = cells.iter().fold(([0.0f64; 2], 0.0f64), |(e, n), &i| {
                let [x, y] = self.seen_from[i];
                (
                    [e[0] + f64::from(x), e[1] + f64::from(y)],
                    n + f64::from(self.drop[i]),
                )
            });
            let eye = nalgebra::Vector2::new(eyes[0], eyes[1]) / looks.max(1.0);
            let n = cells.len() as f64;
            let mean = cells
                .iter()
                .fold(nalgebra::Vector2::zeros(), |s, &i| s + centre(i).coords)
                / n;
            let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
            for &i in &cells {
                let d = centre(i).coords - mean;
                sxx += d.x * d.x;
                sxy += d.x * d.y;
                syy += d.y * d.y;
            }
            let angle = 0.5 * (2.0 * sxy).atan2(sxx - syy);
            let mut axis = nalgebra::Vector2::new(angle.cos(), angle.sin());
            if (eye - mean).dot(&axis) > 0.0 {
                axis = -axis;
            }
            let (lo, hi) = cells
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &i| {
                    let p = (centre(i).coords - mean).dot(&axis);
                    (a.min(p), b.max(p))
                });
            // Across a blind strip the foot is where the floor was seen, on the axis, when
            // that is on the open end's side.
            let lo = lo.min((edge - mean).dot(&axis));
            let foot = Point2::from(mean + axis * lo);
            let exit = Point2::from(mean + axis * hi);
            let deepest = cells
                .iter()
                .map(|&i| self.deepest[i])
                .fold(0.0f32, f32::min);
            out.push(StairRegion {
                direction: StairDirection::Down,
                rise_m: f64::from(deepest).min(-STAIR_MIN_RISE_M),
                cells: cells.iter().map(|&i| g.cell_of(i)).collect(),
                foot,
                exit,
            });
        }
        out
    }

    /// Floor cells within [`BLIND_STRIP_CELLS`] of the well `cells` through cells where
    /// nothing was seen, or points below the floor (the flight's first treads, glimpsed at
    /// the well's edge), in 4-neighbour steps; empty when there is none.
    fn floor_across_blind_strip(
        &self,
        cells: &[usize],
        is_floor: &dyn Fn(usize) -> bool,
    ) -> Vec<usize> {
        let g = self.grid;
        let unseen = |i: usize| {
            let below = self.low[i] < -(FLOOR_LEVEL_M as f32);
            (!self.low[i].is_finite() || below) && self.drop[i] < DROP_EVIDENCE
        };
        let mut depth = std::collections::HashMap::new();
        let mut queue: VecDeque<usize> = cells.iter().copied().collect();
        for &i in cells {
            depth.insert(i, 0usize);
        }
        let mut floor = Vec::new();
        while let Some(i) = queue.pop_front() {
            let d = depth[&i];
            for j in neighbours_4(g, i) {
                if depth.contains_key(&j) {
                    continue;
                }
                if is_floor(j) && d > 0 {
                    depth.insert(j, d + 1);
                    floor.push(j);
                } else if unseen(j) && d < BLIND_STRIP_CELLS {
                    depth.insert(j, d + 1);
                    queue.push_back(j);
                }
            }
        }
        floor
    }

    /// The component as a flight, when it leaves the floor and rises (or falls) far enough.
    fn region(&self, cells: &[usize], attached: &[usize]) -> Option<StairRegion> {
        if attached.is_empty() {
            return None;
        }
        let g = self.grid;
        let extreme = cells
            .iter()
            .map(|&i| self.low[i])
            .max_by(|a, b| a.abs().total_cmp(&b.abs()))?;
        if f64::from(extreme.abs()) < STAIR_MIN_RISE_M {
            return None;
        }
        let top = f64::from(extreme.abs()) - TOP_LEVEL_M;
        let centre = |i: usize| g.cell_center(g.cell_of(i));
        let level = |i: usize| f64::from(self.low[i].abs());
        // The flight below its top level, and the way it rises: the least-squares plane of
        // its cells' heights. (Its open side touches the floor all along, so the cells next to
        // the floor do not say where it starts; the slope does.)
        let flight: Vec<usize> = cells.iter().copied().filter(|&i| level(i) < top).collect();
        let (along, slope) = rising_direction(&flight, &centre, &level)?;
        let projection = |i: usize| centre(i).coords.dot(&along);
        let (lo, hi) = flight
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &i| {
                (a.min(projection(i)), b.max(projection(i)))
            });
        let end_mean = |near: &dyn Fn(f64) -> bool| {
            let end: Vec<usize> = flight
                .iter()
                .copied()
                .filter(|&i| near(projection(i)))
                .collect();
            let n = end.len() as f64;
            let (sum, height) = end
                .iter()
                .fold((nalgebra::Vector2::zeros(), 0.0), |(s, h), &i| {
                    (s + centre(i).coords, h + level(i))
                });
            (Point2::from(sum / n), height / n)
        };
        let (low_end, low_height) = end_mean(&|p| p <= lo + STAIR_CELL_M);
        let (high_end, _) = end_mean(&|p| p >= hi - STAIR_CELL_M);
        // Back down the slope to the floor, and one cell on past the highest step seen.
        let foot = low_end - along * (low_height / slope).min(1.0);
        let exit = high_end + along * 1.5 * STAIR_CELL_M;
        Some(StairRegion {
            direction: if extreme > 0.0 {
                StairDirection::Up
            } else {
                StairDirection::Down
            },
            rise_m: f64::from(extreme),
            cells: cells.iter().map(|&i| g.cell_of(i)).collect(),
            foot,
            exit,
        })
    }
}

/// The horizontal unit direction in which `level` rises over `cells` and the rise per metre,
/// from the least-squares plane `level = a + b·x + c·y`; `None` for fewer than three cells or
/// a slope under 0.2 (no flight is that flat; a ramp for wheelchairs is 0.08, and is walked as
/// floor).
fn rising_direction(
    cells: &[usize],
    centre: &dyn Fn(usize) -> Point2<f64>,
    level: &dyn Fn(usize) -> f64,
) -> Option<(nalgebra::Vector2<f64>, f64)> {
    if cells.len() < 3 {
        return None;
    }
    let n = cells.len() as f64;
    let mean = cells.iter().fold(nalgebra::Vector3::zeros(), |s, &i| {
        let p = centre(i);
        s + nalgebra::Vector3::new(p.x, p.y, level(i))
    }) / n;
    let (mut sxx, mut sxy, mut syy, mut sxz, mut syz) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for &i in cells {
        let p = centre(i);
        let (x, y, z) = (p.x - mean.x, p.y - mean.y, level(i) - mean.z);
        sxx += x * x;
        sxy += x * y;
        syy += y * y;
        sxz += x * z;
        syz += y * z;
    }
    // A little ridge, so a flight seen one cell wide (all cells in a row) still has a slope.
    let (sxx, syy) = (sxx + 1e-3, syy + 1e-3);
    let det = sxx * syy - sxy * sxy;
    let b = (sxz * syy - syz * sxy) / det;
    let c = (syz * sxx - sxz * sxy) / det;
    let slope = b.hypot(c);
    (slope >= 0.2).then(|| (nalgebra::Vector2::new(b, c) / slope, slope))
}

/// The floor's height in `obs`, world Z: the most common height (2 cm bins) of the points on
/// level surfaces (a sample and the one [`ProjectionParams::stride`] rows below it with a slope
/// between them of a few degrees) from [`STOREY_TOLERANCE_M`] below the feet at `feet_z` to
/// [`FLOOR_ABOVE_FEET_M`] above them; `None` with fewer than [`FLOOR_POINTS`] of them (a frame
/// that shows no floor). The agent's own height comes from a navmesh that lies a few
/// centimetres above the floor it covers, never below it (so the treads of a flight ahead are
/// not the floor); the floor it sees is what its obstacles are measured from.
pub fn floor_height_seen(
    obs: &Observation,
    feet_z: f64,
    projection: &ProjectionParams,
) -> Option<f64> {
    const BIN_M: f64 = 0.02;
    /// Rise over run of a level pair (about 6°).
    const LEVEL_SLOPE: f64 = 0.1;
    let bins = ((STOREY_TOLERANCE_M + FLOOR_ABOVE_FEET_M) / BIN_M).ceil() as usize;
    let mut counts = vec![0usize; bins];
    let lo = feet_z - STOREY_TOLERANCE_M;
    let (w, h) = (
        obs.intrinsics.width as usize,
        obs.intrinsics.height as usize,
    );
    let s = projection.effective_stride();
    let depth_ok = |i: usize| {
        obs.measured_depth(i)
            .is_some_and(|d| (projection.min_depth..=projection.max_depth).contains(&f64::from(d)))
    };
    for v in (0..h.saturating_sub(s)).step_by(s) {
        for u in (0..w).step_by(s) {
            let (i, below) = (v * w + u, (v + s) * w + u);
            if !(depth_ok(i) && depth_ok(below)) {
                continue;
            }
            let (Some(p), Some(q)) = (obs.world_point(i), obs.world_point(below)) else {
                continue;
            };
            // Level: flat along the ground between the two. A height difference alone would
            // take a far wall for a floor (two rows apart on it differ by a centimetre or less
            // at two metres).
            if (p.z - q.z).abs() > LEVEL_SLOPE * (p.xy() - q.xy()).norm() {
                continue;
            }
            let k = ((p.z - lo) / BIN_M).floor();
            if k >= 0.0 && (k as usize) < bins {
                counts[k as usize] += 1;
            }
        }
    }
    let (best, &n) = counts
        .iter()
        .enumerate()
        .max_by_key(|&(k, &c)| (c, std::cmp::Reverse(k)))?;
    (n >= FLOOR_POINTS).then_some(lo + (best as f64 + 0.5) * BIN_M)
}

/// The floor seen may lie this far above the feet (the navmesh's own unevenness), metres.
pub const FLOOR_ABOVE_FEET_M: f64 = 0.04;

/// Points a frame needs at one height before [`floor_height_seen`] calls it the floor.
pub const FLOOR_POINTS: usize = 300;

/// Indices of the 4-neighbours of cell index `i` that lie inside `g`.
fn neighbours_4(g: GridSpec, i: usize) -> impl Iterator<Item = usize> {
    let c = g.cell_of(i);
    NEIGHBOURS_4.into_iter().filter_map(move |(dr, dc)| {
        let (r, k) = (c.row as i64 + dr, c.col as i64 + dc);
        g.contains_signed(r, k)
            .then(|| g.index(Cell::new(r as usize, k as usize)))
    })
}

/// A change of storey the tracker noticed.
///
/// `from == to` (with `is_new`): the start's storey, not yet confirmed as a floor, was found at
/// another height — the agent started on a flight and has walked off it —, and its floor moved
/// there; what was mapped from the flight belongs to no floor.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StoreyChange {
    /// The storey left.
    pub from: usize,
    /// The storey entered.
    pub to: usize,
    /// Whether `to` was seen for the first time.
    pub is_new: bool,
}

/// The storeys the agent has stood on, from its foot height alone.
#[derive(Clone, Debug)]
pub struct StoreyTracker {
    floors: Vec<f64>,
    current: usize,
    last: Option<(Point2<f64>, f64)>,
    /// Level forward steps in a row, by [`LEVEL_M`] and by [`SETTLING_LEVEL_M`].
    level_steps: usize,
    settling_steps: usize,
    /// The start's height was walked on level: it is a floor, not a point on a flight.
    start_confirmed: bool,
    /// The feet's height the start's floor was set from (its floor may since have been moved
    /// to the floor seen in depth, a few centimetres lower).
    start_feet_z: f64,
}

impl StoreyTracker {
    /// Starting at foot height `floor_z`: a storey's floor until the agent walks level
    /// elsewhere before it has walked level there (then the floor moves, see
    /// [`StoreyChange`]).
    pub fn new(floor_z: f64) -> Self {
        Self {
            floors: vec![floor_z],
            current: 0,
            last: None,
            level_steps: 0,
            settling_steps: 0,
            start_confirmed: false,
            start_feet_z: floor_z,
        }
    }

    /// Moves the floor of `storey` (the agent saw it at another height than its feet said).
    pub fn set_floor(&mut self, storey: usize, floor_z: f64) {
        if let Some(f) = self.floors.get_mut(storey)
            && floor_z.is_finite()
        {
            *f = floor_z;
        }
    }

    /// Whether the start's height is still unconfirmed as a floor: the agent has not walked
    /// level there, nor found another storey.
    pub fn start_unconfirmed(&self) -> bool {
        !self.start_confirmed && self.floors.len() == 1
    }

    /// The storey stood on (0 = the start's; later ones numbered as found, not by height).
    pub fn current(&self) -> usize {
        self.current
    }

    /// Floor heights (world Z) of the storeys found, by number.
    pub fn floors(&self) -> &[f64] {
        &self.floors
    }

    /// The known storey whose floor band holds world height `z` (from its floor minus the
    /// tolerance to the next storey's, or [`MIN_STOREY_GAP_M`] above it for the top one).
    pub fn storey_of_height(&self, z: f64) -> Option<usize> {
        let mut order: Vec<usize> = (0..self.floors.len()).collect();
        order.sort_by(|&a, &b| self.floors[a].total_cmp(&self.floors[b]));
        order.iter().enumerate().find_map(|(k, &s)| {
            let lo = self.floors[s] - STOREY_TOLERANCE_M;
            let hi = order
                .get(k + 1)
                .map_or(self.floors[s] + MIN_STOREY_GAP_M, |&up| {
                    self.floors[up] - STOREY_TOLERANCE_M
                });
            (lo..hi).contains(&z).then_some(s)
        })
    }

    /// Takes the agent's foot height at `position` after a step. Returns the change, if any.
    pub fn observe(&mut self, position: Point2<f64>, foot_z: f64) -> Option<StoreyChange> {
        if !(foot_z.is_finite() && position.x.is_finite() && position.y.is_finite()) {
            return None;
        }
        if let Some((p, z)) = self.last {
            let moved = (position - p).norm() >= MOVED_M;
            let count = |steps: &mut usize, level_m: f64| {
                if (foot_z - z).abs() >= level_m {
                    *steps = 0;
                } else if moved {
                    *steps += 1;
                }
            };
            count(&mut self.level_steps, LEVEL_M);
            count(&mut self.settling_steps, SETTLING_LEVEL_M);
        }
        self.last = Some((position, foot_z));
        let here = self.floors[self.current];
        if !self.start_confirmed && self.floors.len() == 1 {
            let off = (foot_z - self.start_feet_z).abs();
            if off <= REFLOOR_M && self.level_steps >= CONFIRMING_STEPS {
                self.start_confirmed = true;
            } else if off > REFLOOR_M
                && off < MIN_STOREY_GAP_M
                && self.level_steps >= SETTLING_STEPS
            {
                self.floors[0] = foot_z;
                self.start_feet_z = foot_z;
                return Some(StoreyChange {
                    from: 0,
                    to: 0,
                    is_new: true,
                });
            }
        }
        if (foot_z - here).abs() <= STOREY_TOLERANCE_M {
            return None;
        }
        let from = self.current;
        if let Some(known) =
            (0..self.floors.len()).find(|&s| (foot_z - self.floors[s]).abs() <= STOREY_TOLERANCE_M)
        {
            self.current = known;
            return Some(StoreyChange {
                from,
                to: known,
                is_new: false,
            });
        }
        let far_enough = self
            .floors
            .iter()
            .all(|f| (foot_z - f).abs() >= MIN_STOREY_GAP_M);
        // Two level steps: one can be along a tread (the last riser is not the floor).
        if far_enough && self.settling_steps >= SETTLING_STEPS {
            self.floors.push(foot_z);
            self.current = self.floors.len() - 1;
            return Some(StoreyChange {
                from,
                to: self.current,
                is_new: true,
            });
        }
        None
    }
}

#[cfg(test)]
#[path = "storeys_tests.rs"]
mod tests;
