//! The navigability grid: exact disc tests against footprints, a bucket index that keeps them
//! fast, the free-edge lattice and its largest connected component.

use std::sync::Arc;

use nalgebra::Point2;
use rayon::prelude::*;

use super::NavParams;
use super::footprint::Footprint;
use crate::scene::Scene;
use gamap_task::rng::SimRng;

/// Lattice directions `(drow, dcol)` of the 32-neighbourhood (all primitive vectors with
/// `max(|dr|, |dc|) <= 3`). The first 16 point into the upper half plane; `DIRS[k + 16]` is the
/// opposite of `DIRS[k]`.
pub(crate) const DIRS: [(i32, i32); 32] = {
    const HALF: [(i32, i32); 16] = [
        (0, 1),
        (1, 3),
        (1, 2),
        (2, 3),
        (1, 1),
        (3, 2),
        (2, 1),
        (3, 1),
        (1, 0),
        (3, -1),
        (2, -1),
        (3, -2),
        (1, -1),
        (2, -3),
        (1, -2),
        (1, -3),
    ];
    let mut out = [(0, 0); 32];
    let mut k = 0;
    while k < 16 {
        out[k] = HALF[k];
        out[k + 16] = (-HALF[k].0, -HALF[k].1);
        k += 1;
    }
    out
};

/// Half-width, in cells, of the window searched for a continuous point's anchor cells.
pub(crate) const ANCHOR_WINDOW: i64 = 2;
/// Largest lattice step (in cells): |(3, 2)| = √13.
const MAX_STEP_CELLS: f64 = 3.605_551_275_463_989;
/// Side of an index bucket in metres.
const BUCKET_SIZE: f64 = 0.5;
/// Most cells a grid may have (about 100 × 100 m at 5 cm), so a bad cell size cannot exhaust
/// memory.
const MAX_CELLS: usize = 4_000_000;

/// Why a navigability grid could not be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum NavError {
    /// A parameter is non-finite or out of range.
    #[error(
        "invalid navigation parameter {name} = {value}: use a finite value {expected} (defaults: cell 0.05, radius 0.18, height 0.88, clearance 0.1)"
    )]
    BadParam {
        /// The parameter's name.
        name: &'static str,
        /// The value given.
        value: f64,
        /// What it must be.
        expected: &'static str,
    },
    /// The scene bounds are non-finite or empty.
    #[error("scene bounds must be finite with bounds_min < bounds_max; fix the scene's bounds")]
    BadBounds,
    /// Too many cells.
    #[error(
        "the grid would have {cells} cells (limit {MAX_CELLS}); use a larger cell_size or smaller scene bounds"
    )]
    TooLarge {
        /// Cells requested.
        cells: usize,
    },
}

/// Footprints in square buckets; each footprint is listed in every bucket that has a point
/// within `expand` of it, so any disc or swept disc of radius <= `expand` only needs the
/// buckets its own points fall in.
#[derive(Debug)]
struct BucketIndex {
    origin: Point2<f64>,
    nx: usize,
    ny: usize,
    buckets: Vec<Vec<u32>>,
}

impl BucketIndex {
    fn new(lo: Point2<f64>, hi: Point2<f64>, footprints: &[Footprint], expand: f64) -> Self {
        let origin = Point2::new(lo.x - expand, lo.y - expand);
        let nx = (((hi.x - lo.x + 2.0 * expand) / BUCKET_SIZE).ceil() as usize).max(1);
        let ny = (((hi.y - lo.y + 2.0 * expand) / BUCKET_SIZE).ceil() as usize).max(1);
        let mut buckets = vec![Vec::new(); nx * ny];
        let half_diag = BUCKET_SIZE * std::f64::consts::FRAC_1_SQRT_2;
        for (i, f) in footprints.iter().enumerate() {
            let (a, b) = f.aabb();
            let (x0, y0) = Self::coords(origin, nx, ny, Point2::new(a.x - expand, a.y - expand));
            let (x1, y1) = Self::coords(origin, nx, ny, Point2::new(b.x + expand, b.y + expand));
            for by in y0..=y1 {
                for bx in x0..=x1 {
                    let c = Point2::new(
                        origin.x + (bx as f64 + 0.5) * BUCKET_SIZE,
                        origin.y + (by as f64 + 0.5) * BUCKET_SIZE,
                    );
                    if f.distance_to_point(c) <= expand + half_diag {
                        buckets[by * nx + bx].push(i as u32);
                    }
                }
            }
        }
        Self {
            origin,
            nx,
            ny,
            buckets,
        }
    }

    fn coords(origin: Point2<f64>, nx: usize, ny: usize, p: Point2<f64>) -> (usize, usize) {
        let fx = ((p.x - origin.x) / BUCKET_SIZE).floor();
        let fy = ((p.y - origin.y) / BUCKET_SIZE).floor();
        let cx = if fx.is_nan() {
            0.0
        } else {
            fx.clamp(0.0, (nx - 1) as f64)
        };
        let cy = if fy.is_nan() {
            0.0
        } else {
            fy.clamp(0.0, (ny - 1) as f64)
        };
        (cx as usize, cy as usize)
    }

    fn at(&self, p: Point2<f64>) -> &[u32] {
        let (x, y) = Self::coords(self.origin, self.nx, self.ny, p);
        &self.buckets[y * self.nx + x]
    }

    fn range(&self, a: Point2<f64>, b: Point2<f64>) -> impl Iterator<Item = &[u32]> {
        let (x0, y0) = Self::coords(self.origin, self.nx, self.ny, a.inf(&b));
        let (x1, y1) = Self::coords(self.origin, self.nx, self.ny, a.sup(&b));
        (y0..=y1)
            .flat_map(move |y| (x0..=x1).map(move |x| self.buckets[y * self.nx + x].as_slice()))
    }
}

#[derive(Debug)]
pub(crate) struct Inner {
    pub(crate) params: NavParams,
    pub(crate) bounds_min: Point2<f64>,
    pub(crate) bounds_max: Point2<f64>,
    pub(crate) rows: usize,
    pub(crate) cols: usize,
    footprints: Vec<Footprint>,
    aabbs: Vec<(Point2<f64>, Point2<f64>)>,
    index: BucketIndex,
    /// Largest radius (metres) the bucket index answers exactly.
    expand: f64,
    navigable: Vec<bool>,
    blocked: Vec<bool>,
    /// Bit k: the straight move to the neighbour at `DIRS[k]` is free (main component only).
    pub(crate) edges: Vec<u32>,
    /// Step length per direction, metres.
    pub(crate) step_len: [f64; 32],
    /// Index offsets per direction.
    pub(crate) step_offset: [isize; 32],
    main_cells: Vec<u32>,
}

/// Ground-truth navigability of a scene for Habitat's cylinder agent.
///
/// Grid layout: cell `(row, col)` covers world `x in [ox + col·s, ox + (col+1)·s)` and
/// `y in [oy + row·s, oy + (row+1)·s)` where `(ox, oy) = origin()` (the scene's `bounds_min`)
/// and `s = cell_size`; rows grow with +Y and columns with +X; per-cell slices are row-major
/// (`index = row · cols + col`).
///
/// The navigable set is the set of cells whose centre passes [`NavGrid::is_navigable`] and
/// that belong to the largest connected component of the free-move lattice (two cells are
/// adjacent when the straight move between their centres along one of the 32 lattice
/// directions of the 7×7 neighbourhood is free for the swept disc; this contains the free
/// 8-neighbour moves and also counts a free knight-like move that squeezes past a corner).
///
/// Cloning is cheap (shared data).
#[derive(Clone, Debug)]
pub struct NavGrid {
    pub(crate) inner: Arc<Inner>,
}

impl NavGrid {
    /// Builds the grid. Invalid parameters or bounds give an empty grid on which nothing is
    /// navigable; use [`NavGrid::try_build`] to get the reason instead.
    pub fn build(scene: &Scene, params: NavParams) -> NavGrid {
        Self::try_build(scene, params).unwrap_or_else(|_| Self::empty(params))
    }

    /// Builds the grid, or says which parameter or bound is unusable.
    pub fn try_build(scene: &Scene, params: NavParams) -> Result<NavGrid, NavError> {
        check_param("cell_size", params.cell_size, params.cell_size > 0.0, "> 0")?;
        check_param(
            "agent_radius",
            params.agent_radius,
            params.agent_radius >= 0.0,
            ">= 0",
        )?;
        check_param(
            "floor_clearance",
            params.floor_clearance,
            true,
            "(any finite value)",
        )?;
        check_param(
            "agent_height",
            params.agent_height,
            params.agent_height > params.floor_clearance,
            "> floor_clearance",
        )?;
        let (lo, hi) = (scene.bounds_min, scene.bounds_max);
        let finite = lo.iter().chain(hi.iter()).all(|v| v.is_finite());
        if !(finite && lo.x < hi.x && lo.y < hi.y) {
            return Err(NavError::BadBounds);
        }
        let s = params.cell_size;
        let cols_f = ((hi.x - lo.x) / s).ceil();
        let rows_f = ((hi.y - lo.y) / s).ceil();
        if cols_f * rows_f > MAX_CELLS as f64 {
            return Err(NavError::TooLarge {
                cells: (cols_f * rows_f).min(usize::MAX as f64) as usize,
            });
        }
        let (rows, cols) = (rows_f as usize, cols_f as usize);

        let footprints: Vec<Footprint> = scene
            .primitives
            .iter()
            .filter_map(|p| Footprint::of_primitive(p, params.floor_clearance, params.agent_height))
            .collect();
        let aabbs = footprints.iter().map(Footprint::aabb).collect();
        // The index must answer discs up to the radius plus the longest lattice step and the
        // anchor search reach, used by the clearance shortcuts below.
        let expand = params.agent_radius + (MAX_STEP_CELLS + 1.0) * s;
        let index = BucketIndex::new(lo, hi, &footprints, expand);
        let mut step_len = [0.0; 32];
        let mut step_offset = [0isize; 32];
        for (k, &(dr, dc)) in DIRS.iter().enumerate() {
            step_len[k] = s * f64::from(dr * dr + dc * dc).sqrt();
            step_offset[k] = dr as isize * cols as isize + dc as isize;
        }
        let mut inner = Inner {
            params,
            bounds_min: lo,
            bounds_max: hi,
            rows,
            cols,
            footprints,
            aabbs,
            index,
            expand,
            navigable: Vec::new(),
            blocked: Vec::new(),
            edges: Vec::new(),
            step_len,
            step_offset,
            main_cells: Vec::new(),
        };

        let n = rows * cols;
        let r = params.agent_radius;
        let wide_r = r + MAX_STEP_CELLS * s;
        // Per cell: (blocked, free centre, clearance >= radius + longest step).
        let class: Vec<(bool, bool, bool)> = (0..n)
            .into_par_iter()
            .map(|i| {
                let c = inner.center(i / cols, i % cols);
                let blocked = inner.min_distance_below(c, f64::MIN_POSITIVE);
                let free = !blocked && inner.is_navigable(c);
                let wide = free && !inner.min_distance_below(c, wide_r);
                (blocked, free, wide)
            })
            .collect();
        let half_edges: Vec<u16> = (0..n)
            .into_par_iter()
            .map(|i| {
                let (row, col) = ((i / cols) as i64, (i % cols) as i64);
                if !class[i].1 {
                    return 0;
                }
                let a = inner.center(row as usize, col as usize);
                let mut bits = 0u16;
                for (k, &(dr, dc)) in DIRS[..16].iter().enumerate() {
                    let (nr, nc) = (row + i64::from(dr), col + i64::from(dc));
                    if nr < 0 || nc < 0 || nr >= rows as i64 || nc >= cols as i64 {
                        continue;
                    }
                    let j = nr as usize * cols + nc as usize;
                    if !class[j].1 {
                        continue;
                    }
                    let free = class[i].2
                        || class[j].2
                        || inner.segment_clear(a, inner.center(nr as usize, nc as usize));
                    if free {
                        bits |= 1 << k;
                    }
                }
                bits
            })
            .collect();
        let mut edges = vec![0u32; n];
        for i in 0..n {
            for (k, off) in step_offset[..16].iter().enumerate() {
                if half_edges[i] & (1 << k) != 0 {
                    let j = (i as isize + off) as usize;
                    edges[i] |= 1 << k;
                    edges[j] |= 1 << (k + 16);
                }
            }
        }

        // Largest connected component (ties: the one containing the lowest cell index).
        let mut label = vec![u32::MAX; n];
        let mut best: (usize, u32) = (0, u32::MAX);
        let mut stack = Vec::new();
        let mut next_label = 0u32;
        for start in 0..n {
            if !class[start].1 || label[start] != u32::MAX {
                continue;
            }
            let mut size = 0usize;
            label[start] = next_label;
            stack.push(start);
            while let Some(u) = stack.pop() {
                size += 1;
                let bits = edges[u];
                for (k, off) in step_offset.iter().enumerate() {
                    if bits & (1 << k) != 0 {
                        let v = (u as isize + off) as usize;
                        if label[v] == u32::MAX {
                            label[v] = next_label;
                            stack.push(v);
                        }
                    }
                }
            }
            if size > best.0 {
                best = (size, next_label);
            }
            next_label += 1;
        }
        let navigable: Vec<bool> = (0..n).map(|i| class[i].1 && label[i] == best.1).collect();
        for (e, nav) in edges.iter_mut().zip(&navigable) {
            if !nav {
                *e = 0;
            }
        }
        inner.main_cells = (0..n as u32).filter(|&i| navigable[i as usize]).collect();
        inner.blocked = class.iter().map(|c| c.0).collect();
        inner.navigable = navigable;
        inner.edges = edges;
        Ok(NavGrid {
            inner: Arc::new(inner),
        })
    }

    fn empty(params: NavParams) -> NavGrid {
        let origin = Point2::origin();
        NavGrid {
            inner: Arc::new(Inner {
                params,
                bounds_min: origin,
                bounds_max: origin,
                rows: 0,
                cols: 0,
                footprints: Vec::new(),
                aabbs: Vec::new(),
                index: BucketIndex::new(origin, origin, &[], 0.0),
                expand: 0.0,
                navigable: Vec::new(),
                blocked: Vec::new(),
                edges: Vec::new(),
                step_len: [0.0; 32],
                step_offset: [0; 32],
                main_cells: Vec::new(),
            }),
        }
    }

    /// The parameters the grid was built with.
    pub fn params(&self) -> &NavParams {
        &self.inner.params
    }

    /// Number of rows (along +Y).
    pub fn rows(&self) -> usize {
        self.inner.rows
    }

    /// Number of columns (along +X).
    pub fn cols(&self) -> usize {
        self.inner.cols
    }

    /// World XY of the lower-left corner of cell `(0, 0)`: the scene's `bounds_min`.
    pub fn origin(&self) -> Point2<f64> {
        self.inner.bounds_min
    }

    /// The cell containing `p`, or `None` outside the grid.
    pub fn cell_of(&self, p: Point2<f64>) -> Option<(usize, usize)> {
        let (r, c) = self.inner.cell_coords(p)?;
        (r >= 0 && c >= 0 && (r as usize) < self.rows() && (c as usize) < self.cols())
            .then_some((r as usize, c as usize))
    }

    /// World XY of the centre of cell `(row, col)` (defined for any indices).
    pub fn cell_center(&self, row: usize, col: usize) -> Point2<f64> {
        self.inner.center(row, col)
    }

    /// Exact test: `p` is inside the scene bounds and the agent disc at `p` overlaps no
    /// blocking footprint (touching is allowed).
    pub fn is_navigable(&self, p: Point2<f64>) -> bool {
        self.inner.is_navigable(p)
    }

    /// True when the agent disc swept along the segment `from`–`to` hits nothing and stays in
    /// the scene bounds. Habitat does not slide: on `false` the caller keeps the agent in place.
    pub fn move_is_free(&self, from: Point2<f64>, to: Point2<f64>) -> bool {
        self.inner.move_is_free(from, to)
    }

    /// Per cell (row-major): the centre is navigable and in the largest connected component.
    pub fn navigable_cells(&self) -> &[bool] {
        &self.inner.navigable
    }

    /// Per cell (row-major): the centre lies inside a blocking footprint (occupancy for maps).
    pub fn blocked_cells(&self) -> &[bool] {
        &self.inner.blocked
    }

    /// True when `p` is navigable and joins the main component by a free straight move to a
    /// nearby navigable cell centre.
    pub fn in_main_component(&self, p: Point2<f64>) -> bool {
        !self.inner.anchors(p).is_empty()
    }

    /// A position drawn uniformly over the main component (uniform cell, uniform point inside
    /// it, rejected until it is in the main component; falls back to the cell centre). `None`
    /// when nothing is navigable.
    pub fn sample_navigable(&self, rng: &mut SimRng) -> Option<Point2<f64>> {
        let cells = &self.inner.main_cells;
        if cells.is_empty() {
            return None;
        }
        let s = self.inner.params.cell_size;
        let mut last = 0usize;
        for _ in 0..64 {
            let i = cells[rng.below(cells.len())] as usize;
            last = i;
            let c = self.inner.center(i / self.cols(), i % self.cols());
            let p = Point2::new(c.x + (rng.unit() - 0.5) * s, c.y + (rng.unit() - 0.5) * s);
            if self.in_main_component(p) {
                return Some(p);
            }
        }
        Some(self.inner.center(last / self.cols(), last % self.cols()))
    }
}

fn check_param(
    name: &'static str,
    value: f64,
    ok: bool,
    expected: &'static str,
) -> Result<(), NavError> {
    if value.is_finite() && ok {
        Ok(())
    } else {
        Err(NavError::BadParam {
            name,
            value,
            expected,
        })
    }
}

impl Inner {
    pub(crate) fn center(&self, row: usize, col: usize) -> Point2<f64> {
        let s = self.params.cell_size;
        Point2::new(
            self.bounds_min.x + (col as f64 + 0.5) * s,
            self.bounds_min.y + (row as f64 + 0.5) * s,
        )
    }

    /// Signed cell coordinates of `p` (may lie outside the grid); `None` for non-finite input.
    pub(crate) fn cell_coords(&self, p: Point2<f64>) -> Option<(i64, i64)> {
        if !(p.x.is_finite() && p.y.is_finite()) || self.rows == 0 {
            return None;
        }
        let s = self.params.cell_size;
        let c = ((p.x - self.bounds_min.x) / s).floor();
        let r = ((p.y - self.bounds_min.y) / s).floor();
        Some((r as i64, c as i64))
    }

    fn in_bounds(&self, p: Point2<f64>) -> bool {
        p.x >= self.bounds_min.x
            && p.x <= self.bounds_max.x
            && p.y >= self.bounds_min.y
            && p.y <= self.bounds_max.y
    }

    /// True when some blocking footprint is closer than `d` to `p` (`d <= expand`).
    fn min_distance_below(&self, p: Point2<f64>, d: f64) -> bool {
        debug_assert!(d <= self.expand + 1e-12);
        self.index.at(p).iter().any(|&i| {
            let (a, b) = self.aabbs[i as usize];
            let dx = (a.x - p.x).max(p.x - b.x).max(0.0);
            let dy = (a.y - p.y).max(p.y - b.y).max(0.0);
            // Chebyshev gap <= Euclidean distance, and no squaring to underflow tiny `d`.
            dx.max(dy) < d && self.footprints[i as usize].distance_to_point(p) < d
        })
    }

    pub(crate) fn is_navigable(&self, p: Point2<f64>) -> bool {
        p.x.is_finite()
            && p.y.is_finite()
            && self.rows > 0
            && self.in_bounds(p)
            && !self.min_distance_below(p, self.params.agent_radius)
    }

    /// The swept disc along `a`–`b` misses every footprint (bounds not checked).
    fn segment_clear(&self, a: Point2<f64>, b: Point2<f64>) -> bool {
        let r = self.params.agent_radius;
        let (lo, hi) = (a.inf(&b), a.sup(&b));
        self.index.range(a, b).all(|bucket| {
            bucket.iter().all(|&i| {
                let (fa, fb) = self.aabbs[i as usize];
                let far =
                    fa.x - hi.x >= r || lo.x - fb.x >= r || fa.y - hi.y >= r || lo.y - fb.y >= r;
                far || self.footprints[i as usize].distance_to_segment(a, b) >= r
            })
        })
    }

    pub(crate) fn move_is_free(&self, a: Point2<f64>, b: Point2<f64>) -> bool {
        self.is_navigable(a) && self.is_navigable(b) && self.segment_clear(a, b)
    }

    /// Main-component cells near `p` reachable by a free straight move, with the move's length.
    /// Empty when `p` is not navigable.
    pub(crate) fn anchors(&self, p: Point2<f64>) -> Vec<(usize, f64)> {
        let mut out = Vec::new();
        if !self.is_navigable(p) {
            return out;
        }
        let Some((r0, c0)) = self.cell_coords(p) else {
            return out;
        };
        let s = self.params.cell_size;
        // Every window centre is within this distance of p, so a clearance this large makes
        // every move free without testing it.
        let reach = (ANCHOR_WINDOW as f64 + 1.0) * s * std::f64::consts::SQRT_2;
        let all_free = !self.min_distance_below(p, self.params.agent_radius + reach);
        for r in (r0 - ANCHOR_WINDOW)..=(r0 + ANCHOR_WINDOW) {
            for c in (c0 - ANCHOR_WINDOW)..=(c0 + ANCHOR_WINDOW) {
                if r < 0 || c < 0 || r >= self.rows as i64 || c >= self.cols as i64 {
                    continue;
                }
                let i = r as usize * self.cols + c as usize;
                if !self.navigable[i] {
                    continue;
                }
                let q = self.center(r as usize, c as usize);
                if all_free || self.segment_clear(p, q) {
                    out.push((i, (q - p).norm()));
                }
            }
        }
        out
    }
}
