//! First-order fast marching method (FMM) on the 5 cm planning grid.
//!
//! Solves `|∇T| = 1` (T in metres) from a set of goal cells over the traversible cells, the way
//! SemExp and L3MVN do with scikit-fmm, so the planner can walk the field downhill.
//!
//! Why our own solver rather than the `eikonal` crate (0.1.0, measured on this machine against
//! the scikit-fmm fixtures in `tests/fixtures/fmm/`): its FMM is the same first-order upwind
//! scheme and just as accurate (max 1.9e-6 m from skfmm `order=1` in f64, ours 1.3e-4 m in
//! f32; both 0.13–0.19 m from skfmm's default second order), and it has multi-source starts
//! and impassable cells, but (1) early termination exists only for a single source
//! (`solve_to`), while our goal sets are always multi-cell (dilated goals, frontiers); (2) it
//! allocates a fresh `f64` field, a `Vec<Option<usize>>` of predecessors and a state vector per
//! call and cannot be restricted to a window: on the 120×160 fixtures it took 3.0–4.0 ms per
//! solve against 1.1–1.2 ms here (same machine, same period); (3) it errors on a goal cell that
//! is an obstacle, which SemExp-style goal masks routinely contain; and (4) it would pull in
//! `ndarray`. This solver is ~250 lines.
//!
//! Scheme: Dijkstra-like front propagation over an untidy bucket queue (Yatziv, Bartesaghi &
//! Sapiro 2006): 16 buckets per cell size, each holding cell indices only and popped last in
//! first out, so within a bucket cells are accepted in no particular order. A cell's value is
//! its tentative value when popped; a cell improved within its bucket is not pushed again, one
//! improved into a lower bucket is and its older entry pops as stale. Accepting a cell before a
//! neighbour less than one bucket width (h/16) below it shifts values by a small fraction of
//! that width: measured at most 1.4e-4 of the distance on the fixtures (2.3e-4 on the random
//! property-test grids) against the exact-order binary-heap solver kept as the tests' reference
//! (`fmm_reference.rs`), i.e. ≤ 9.7e-4 m from skfmm `order=1` on the fixtures (≤ 0.02 cell,
//! against the 1-cell bound). 32 buckets per cell gave 3.1e-5 of the distance but were
//! 7 % slower (more bucket changes, so more pushes); 8 gave 9.4e-4, which over a 40 m path in a
//! large house approaches a cell. One sign-coded `f32` per cell holds both the final value (≥
//! 0) and minus the tentative value (< 0), so one comparison both rejects accepted/blocked
//! neighbours and tests for an improvement, and the working set is one array. Relaxing a
//! just-accepted cell loads its 3×3 neighbourhood as three 4-wide rows plus the four cells two
//! steps away, and solves the four upwind updates, the improvement tests and the bucket changes
//! in SSE2 vectors (one sqrt, masks instead of per-neighbour branches). The window is padded by
//! two cells so the hot loop has no bounds checks. The accepted value and the neighbours' new
//! states go back as the same three 4-wide rows, not as five scalar stores: a wide load
//! overlapping a pending narrower store cannot be forwarded from it and waits for the store to
//! reach the cache, and the next cells relaxed are usually next to this one (8 % faster on the
//! fixtures). A cell's value comes only from accepted 4-neighbours, using the standard
//! two-direction upwind quadratic `(a + b + sqrt(2h² − (a − b)²)) / 2` when `|a − b| < h`, else
//! `min(a, b) + h`. Goal cells start accepted at 0. Cells outside the grid (or the solve
//! window) and non-traversible cells are never entered. Measured (callgrind, one warm solve
//! each of the four 160×120 fixtures and the 480×480 house): 3.1–3.5 M and 40.7 M instructions,
//! 13–18 k and 97 k branch mispredictions (3.3–3.7 M, 41.5 M, 14–21 k and 108 k with 32
//! buckets), against 5.5–6.2 M, 70.3 M, 40–60 k and 886 k for the previous exact-order bucket
//! queue (256 buckets per cell, keys `(value bits << 32) | cell`, current bucket scanned for
//! its minimum), which nearly every pop had to refill from the next bucket.

/// Default extra distance (metres) accepted past the `stop_at` cell's own value before the
/// front stops, so the ring of candidate waypoints (≈ 0.25 m) and the cells the path follows
/// downhill all have final values. 0.5 m = 10 cells covers the ring with room for the
/// first-order scheme's anisotropy.
pub const DEFAULT_STOP_MARGIN_M: f64 = 0.5;

/// A rectangular sub-grid `[row0, row0 + rows) × [col0, col0 + cols)` of the full grid.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Window {
    /// First row of the window.
    pub row0: usize,
    /// First column of the window.
    pub col0: usize,
    /// Number of rows.
    pub rows: usize,
    /// Number of columns.
    pub cols: usize,
}

impl Window {
    /// The window covering a whole `rows × cols` grid.
    pub fn full(rows: usize, cols: usize) -> Self {
        Self {
            row0: 0,
            col0: 0,
            rows,
            cols,
        }
    }

    /// Whether the cell lies inside the window.
    pub fn contains(&self, row: usize, col: usize) -> bool {
        row >= self.row0
            && col >= self.col0
            && row < self.row0 + self.rows
            && col < self.col0 + self.cols
    }

    /// The smallest window holding every cell of `cells`, grown by `margin` cells on each side
    /// and clipped to a `rows × cols` grid; `None` when `cells` yields nothing.
    pub fn bounding(
        cells: impl IntoIterator<Item = (usize, usize)>,
        margin: usize,
        rows: usize,
        cols: usize,
    ) -> Option<Self> {
        let mut it = cells.into_iter();
        let (r, c) = it.next()?;
        let (mut r0, mut r1, mut c0, mut c1) = (r, r, c, c);
        for (r, c) in it {
            r0 = r0.min(r);
            r1 = r1.max(r);
            c0 = c0.min(c);
            c1 = c1.max(c);
        }
        let row0 = r0.saturating_sub(margin);
        let col0 = c0.saturating_sub(margin);
        let row1 = (r1 + margin + 1).min(rows);
        let col1 = (c1 + margin + 1).min(cols);
        (row1 > row0 && col1 > col0).then_some(Self {
            row0,
            col0,
            rows: row1 - row0,
            cols: col1 - col0,
        })
    }
}

/// Geodesic distance (metres) from the goal set, over one window of the grid.
#[derive(Clone, Debug)]
pub struct DistanceField {
    grid_rows: usize,
    grid_cols: usize,
    window: Window,
    cell_size: f64,
    values: Vec<f32>,
    accepted: usize,
    /// Every cell whose full-solve value is at most this is final in `values` (the rest are
    /// infinite): the early-termination threshold, or infinity for a complete solve.
    complete_up_to: f32,
    /// Whether the front popped values in nondecreasing order (always, barring float rounding).
    monotone: bool,
}

impl DistanceField {
    /// The distance at a cell of the full grid; `f32::INFINITY` where unreachable, outside the
    /// solved window, not reached before early termination, or outside the grid.
    pub fn get(&self, row: usize, col: usize) -> f32 {
        if !self.window.contains(row, col) {
            return f32::INFINITY;
        }
        self.values[(row - self.window.row0) * self.window.cols + (col - self.window.col0)]
    }

    /// Rows of the full grid.
    pub fn rows(&self) -> usize {
        self.grid_rows
    }

    /// Columns of the full grid.
    pub fn cols(&self) -> usize {
        self.grid_cols
    }

    /// Cell size in metres.
    pub fn cell_size(&self) -> f64 {
        self.cell_size
    }

    /// The window the values cover.
    pub fn window(&self) -> Window {
        self.window
    }

    /// The window's values, row-major `window.rows × window.cols`.
    pub fn values(&self) -> &[f32] {
        &self.values
    }

    /// How many cells the front accepted (goal cells included): the work the solve did.
    pub fn accepted(&self) -> usize {
        self.accepted
    }

    /// Values up to which the field is complete: every cell whose exact (unterminated) value
    /// is at most this holds it; infinity when the solve ran to the end.
    pub fn complete_up_to(&self) -> f32 {
        self.complete_up_to
    }

    /// The field a solve stopped at `limit` would give (values above it become infinite),
    /// when this one is complete that far and its front was monotone; else `None`.
    pub fn truncated(&self, limit: f32) -> Option<DistanceField> {
        if !self.monotone || limit > self.complete_up_to {
            return None;
        }
        let mut accepted = 0;
        let values = self
            .values
            .iter()
            .map(|&v| {
                if v <= limit {
                    accepted += v.is_finite() as usize;
                    v
                } else {
                    f32::INFINITY
                }
            })
            .collect();
        Some(DistanceField {
            values,
            accepted,
            complete_up_to: limit,
            ..*self
        })
    }

    /// The field expanded to the full grid (row-major, infinity outside the window).
    pub fn to_full_grid(&self) -> Vec<f32> {
        let mut out = vec![f32::INFINITY; self.grid_rows * self.grid_cols];
        let w = self.window;
        for r in 0..w.rows {
            let dst = (w.row0 + r) * self.grid_cols + w.col0;
            out[dst..dst + w.cols].copy_from_slice(&self.values[r * w.cols..(r + 1) * w.cols]);
        }
        out
    }
}

/// Why a distance field could not be computed.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum FmmError {
    /// The traversible mask does not have `rows × cols` cells.
    #[error(
        "traversible mask has {len} cells but the grid is {rows}x{cols}; pass a row-major mask of rows*cols cells"
    )]
    SizeMismatch {
        /// Mask length.
        len: usize,
        /// Grid rows.
        rows: usize,
        /// Grid columns.
        cols: usize,
    },
    /// The cell size is not a positive finite number.
    #[error("cell size {0} is not a positive finite number of metres; pass the grid resolution")]
    BadCellSize(f64),
    /// A goal (or `stop_at`) cell lies outside the grid.
    #[error("cell ({row}, {col}) lies outside the {rows}x{cols} grid; clip goal cells to the grid")]
    OutOfGrid {
        /// Row of the offending cell.
        row: usize,
        /// Column of the offending cell.
        col: usize,
        /// Grid rows.
        rows: usize,
        /// Grid columns.
        cols: usize,
    },
    /// The solve window does not fit inside the grid.
    #[error("solve window {0:?} does not fit inside the grid; clip it with Window::bounding")]
    BadWindow(Window),
    /// The grid is larger than the solver's 32-bit cell indices allow.
    #[error("grid of {0} cells is too large for the FMM solver (limit 2^32 - 1 cells)")]
    TooLarge(usize),
}

/// Options beyond the goal set.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FmmOptions {
    /// Stop once this cell, and every cell within `stop_margin_m` of its value, is accepted.
    pub stop_at: Option<(usize, usize)>,
    /// Extra distance (metres) accepted past the `stop_at` cell's value.
    pub stop_margin_m: f64,
    /// Solve only inside this window (everything outside is treated as unreachable).
    pub window: Option<Window>,
}

impl Default for FmmOptions {
    fn default() -> Self {
        Self {
            stop_at: None,
            stop_margin_m: DEFAULT_STOP_MARGIN_M,
            window: None,
        }
    }
}

/// Buckets per cell size in [`UntidyQueue`]. The queue is untidy (cells of one bucket pop in
/// no particular value order), so this trades accuracy against work: a cell can be accepted
/// before a neighbour up to one bucket width below it, which perturbs values by a fraction of
/// a bucket width; narrower buckets mean more bucket changes and more re-pushes.
const BUCKETS_PER_CELL: f32 = 16.0;
/// Ring length of [`UntidyQueue`] (64, so one `u64` is its occupancy bitmap): a push is at
/// most one cell size (plus rounding) above the value just accepted, i.e. at most
/// `BUCKETS_PER_CELL + 1` buckets ahead of the current one.
const RING: usize = 64;
/// Largest bucket number (values are clamped to it; `+∞` maps here): far beyond any reachable
/// distance (2^31 / 8 buckets ≈ 268 million cells), and exactly representable in `f32`.
const MAX_BUCKET: f32 = 2_147_483_520.0;

/// Untidy bucket queue for the FMM front (Yatziv, Bartesaghi & Sapiro 2006, "O(N)
/// implementation of the fast marching algorithm"): bucket `⌊value / width⌋` holds cell
/// indices only, the value being the cell's current tentative value in the solver's state;
/// a bucket pops last-in first-out. A cell improved within its bucket is not pushed again; one
/// improved into a lower bucket is, and its older entry pops later as stale (the solver skips
/// cells already accepted).
///
/// Pushes are mathematically never below the current bucket; one that float rounding puts
/// there goes into the current bucket and [`UntidyQueue::underflowed`] records it. A push
/// beyond the ring (impossible for the FMM's bounded steps, handled anyway) waits in
/// `overflow`.
#[derive(Debug, Default)]
struct UntidyQueue {
    inv_width: f32,
    /// Absolute number of the bucket `current` holds.
    cur: u32,
    /// The bucket being drained.
    current: Vec<u32>,
    ring: Vec<Vec<u32>>,
    /// Bit `s` set when ring slot `s` may be non-empty.
    occupied: u64,
    /// `(bucket, cell)` pushes beyond the ring.
    overflow: Vec<(u32, u32)>,
    underflowed: bool,
}

impl UntidyQueue {
    fn reset(&mut self, cell_size: f32) {
        self.inv_width = BUCKETS_PER_CELL / cell_size;
        self.cur = 0;
        self.current.clear();
        self.ring.resize_with(RING, Vec::new);
        for b in &mut self.ring {
            b.clear();
        }
        self.occupied = 0;
        self.overflow.clear();
        self.underflowed = false;
    }

    /// The bucket of value `v` (non-negative; `+∞` and huge values clamp to `MAX_BUCKET`).
    #[inline(always)]
    fn bucket_of(&self, v: f32) -> u32 {
        let x = fmin(v * self.inv_width, MAX_BUCKET);
        // SAFETY: x is non-negative, not NaN (v is neither) and at most MAX_BUCKET < 2^31.
        unsafe { x.to_int_unchecked::<u32>() }
    }

    /// Pushes `cell` into bucket `b`.
    #[inline(always)]
    fn push(&mut self, cell: u32, b: u32) {
        let ahead = b.wrapping_sub(self.cur).wrapping_sub(1);
        if ahead < (RING - 1) as u32 {
            let slot = b as usize % RING;
            // SAFETY: slot < RING == ring.len() (set by reset).
            unsafe { self.ring.get_unchecked_mut(slot) }.push(cell);
            self.occupied |= 1 << slot;
        } else {
            self.push_slow(cell, b);
        }
    }

    /// A push into the current bucket (or below it: rounding) or beyond the ring.
    #[cold]
    #[inline(never)]
    fn push_slow(&mut self, cell: u32, b: u32) {
        if b <= self.cur {
            self.underflowed |= b < self.cur;
            self.current.push(cell);
        } else {
            self.overflow.push((b, cell));
        }
    }

    /// The next cell (possibly stale), moving on to the next non-empty bucket as needed.
    #[inline(always)]
    fn pop(&mut self) -> Option<u32> {
        loop {
            if let Some(c) = self.current.pop() {
                return Some(c);
            }
            if !self.refill() {
                return None;
            }
        }
    }

    /// Moves to the next bucket that may be non-empty; false when the queue is empty.
    #[inline(never)]
    fn refill(&mut self) -> bool {
        if self.occupied == 0 {
            // Only overflow cells remain (or nothing): jump to the first of them.
            let Some(b) = self.overflow.iter().map(|&(b, _)| b).min() else {
                return false;
            };
            self.cur = b;
        } else {
            // Slot (cur + 1) % RING rotated to bit 0: the distance to the next occupied slot.
            let rot = self
                .occupied
                .rotate_right(self.cur.wrapping_add(1) % RING as u32);
            self.cur += rot.trailing_zeros() + 1;
            let slot = self.cur as usize % RING;
            self.occupied &= !(1 << slot);
            // `current` is empty: swap buffers so both keep their capacity.
            std::mem::swap(&mut self.current, &mut self.ring[slot]);
        }
        if !self.overflow.is_empty() {
            self.drain_overflow();
        }
        true
    }

    /// Moves overflow cells that now fall in the current bucket or the ring to them.
    #[cold]
    fn drain_overflow(&mut self) {
        let pending = std::mem::take(&mut self.overflow);
        for &(b, cell) in &pending {
            if b == self.cur {
                self.current.push(cell);
            } else {
                self.push(cell, b);
            }
        }
        // Pushes still beyond the ring went back into `self.overflow`.
    }
}

/// Padding (cells) around the solve window: the front never enters it, and the neighbours of
/// its inner ring are still in the buffers, so the hot loop needs no bounds checks.
const PAD: usize = 2;

/// Reusable FMM workspace: keeps its buffers (state and queue buckets) between solves so a
/// per-step replan allocates only the output field once warmed up.
#[derive(Debug, Default)]
pub struct FmmSolver {
    /// One value per cell of the window padded by [`PAD`], sign-coded so one buffer (half
    /// the cache footprint of separate final and tentative arrays) serves both uses: the
    /// final value (≥ 0) on accepted cells, `+∞` on blocked and padding cells, and minus the
    /// best tentative value on the rest (`−∞` where not reached yet). So "is a final
    /// neighbour value" is `≥ 0` (negative reads as `+∞`), and "does `t` improve cell `n`"
    /// is the one comparison `state[n] < −t`, false on accepted and blocked cells.
    state: Vec<f32>,
    heap: UntidyQueue,
}

impl FmmSolver {
    /// An empty workspace.
    pub fn new() -> Self {
        Self::default()
    }

    /// Distance (metres) from `goals` over the `traversible` cells of a row-major
    /// `rows × cols` grid with square cells of `cell_size` metres.
    ///
    /// Goal cells are sources at 0 even when not traversible (as with SemExp's goal masks,
    /// where the goal is often an object's footprint); goals outside `opts.window` are ignored.
    pub fn solve(
        &mut self,
        traversible: &[bool],
        rows: usize,
        cols: usize,
        goals: &[(usize, usize)],
        cell_size: f64,
        opts: &FmmOptions,
    ) -> Result<DistanceField, FmmError> {
        if traversible.len() != rows * cols {
            return Err(FmmError::SizeMismatch {
                len: traversible.len(),
                rows,
                cols,
            });
        }
        if !(cell_size.is_finite() && cell_size > 0.0) {
            return Err(FmmError::BadCellSize(cell_size));
        }
        let out_of_grid = |&(row, col): &(usize, usize)| row >= rows || col >= cols;
        if let Some(&(row, col)) = goals
            .iter()
            .chain(opts.stop_at.iter())
            .find(|c| out_of_grid(c))
        {
            return Err(FmmError::OutOfGrid {
                row,
                col,
                rows,
                cols,
            });
        }
        let win = opts.window.unwrap_or(Window::full(rows, cols));
        if win.row0 + win.rows > rows || win.col0 + win.cols > cols {
            return Err(FmmError::BadWindow(win));
        }
        let pw = win.cols + 2 * PAD;
        let ph = win.rows + 2 * PAD;
        let padded = pw * ph;
        if padded > u32::MAX as usize {
            return Err(FmmError::TooLarge(padded));
        }

        self.state.clear();
        self.state.resize(padded, f32::INFINITY);
        for r in 0..win.rows {
            let src = &traversible[(win.row0 + r) * cols + win.col0..][..win.cols];
            let dst = &mut self.state[(r + PAD) * pw + PAD..][..win.cols];
            for (d, &t) in dst.iter_mut().zip(src) {
                *d = if t { f32::NEG_INFINITY } else { f32::INFINITY };
            }
        }
        self.heap.reset(cell_size as f32);
        let pidx = |row: usize, col: usize| (row - win.row0 + PAD) * pw + (col - win.col0 + PAD);

        let h = cell_size as f32;
        let mut accepted = 0usize;
        let mut sources = Vec::with_capacity(goals.len());
        for &(row, col) in goals {
            if !win.contains(row, col) {
                continue;
            }
            let i = pidx(row, col);
            if self.state[i] != 0.0 {
                self.state[i] = 0.0;
                accepted += 1;
                sources.push(i);
            }
        }
        let stop = opts
            .stop_at
            .filter(|&(r, c)| win.contains(r, c))
            .map(|(r, c)| pidx(r, c));
        let margin = opts.stop_margin_m.max(0.0) as f32;
        let mut threshold = f32::INFINITY;
        if let Some(s) = stop
            && self.state[s] == 0.0
        {
            threshold = margin;
        }
        let (marched, stopped_early, threshold) = march(
            &mut self.state,
            &mut self.heap,
            &sources,
            stop,
            threshold,
            margin,
            pw,
            h,
        );
        accepted += marched;

        let mut values = Vec::with_capacity(win.rows * win.cols);
        for r in 0..win.rows {
            let row = &self.state[(r + PAD) * pw + PAD..][..win.cols];
            values.extend(row.iter().map(|&x| final_value(x)));
        }
        Ok(DistanceField {
            grid_rows: rows,
            grid_cols: cols,
            window: win,
            cell_size,
            values,
            accepted,
            complete_up_to: if stopped_early {
                threshold
            } else {
                f32::INFINITY
            },
            monotone: !self.heap.underflowed,
        })
    }

    /// Accepts `i` at `v` (stores it) and recomputes the tentative value of each of its
    /// 4-neighbours, stores the improvements and pushes the neighbours whose bucket changed;
    /// accepted and blocked neighbours hold values `≥ 0` and so are never updated.
    ///
    /// The four neighbours need only eight loads besides `v`: each one's far cell along the
    /// axis towards `i`, and the four diagonal cells of `i`, each shared by two neighbours
    /// (e.g. the up-left cell is the left neighbour's upper and the upper neighbour's left
    /// cell). The four solves run side by side (one vector sqrt).
    #[inline(always)]
    fn accept_and_relax(
        state: &mut [f32],
        heap: &mut UntidyQueue,
        i: usize,
        v: f32,
        pw: usize,
        h: f32,
    ) {
        // `i` is a window cell (a goal inside the window, or a popped cell: only cells whose
        // state is negative are ever pushed, and only traversible window cells start
        // negative), so it lies at least PAD = 2 cells from the buffer edge and every cell
        // within two rows / columns of it lies inside the buffer.
        debug_assert!(i >= 2 * pw + 2 && i + 2 * pw + 2 < state.len());
        let p = state.as_mut_ptr();
        #[cfg(target_arch = "x86_64")]
        // SAFETY: `relax` touches only cells within two rows / columns of `i` (see above).
        let (buckets, mut push) = unsafe { sse::relax(p, i, pw, v, h, heap.inv_width) };
        #[cfg(not(target_arch = "x86_64"))]
        let (buckets, mut push) = {
            // SAFETY: every index below is within two rows / columns of `i` (see above).
            let k = |j: usize| unsafe { *p.add(j) };
            let (ul, ur, dl, dr) = (k(i - pw - 1), k(i - pw + 1), k(i + pw - 1), k(i + pw + 1));
            let along = [k(i - 2), k(i + 2), k(i - 2 * pw), k(i + 2 * pw)];
            let old = [i - 1, i + 1, i - pw, i + pw].map(k);
            let across = ([ul, ur, ul, dl], [dl, dr, ur, dr]);
            let (new, buckets, push) = relax4(v, along, across, old, h, heap.inv_width);
            // SAFETY: `i` is a window cell (see above).
            unsafe { *p.add(i) = v };
            for (j, n) in [i - 1, i + 1, i - pw, i + pw].into_iter().enumerate() {
                // SAFETY: a 4-neighbour of `i` (see above). Unchanged cells get their old
                // state back, which is cheaper than a branch per neighbour.
                unsafe { *p.add(n) = new[j] };
            }
            (buckets, push)
        };
        let nbrs = [i - 1, i + 1, i - pw, i + pw];
        while push != 0 {
            let j = push.trailing_zeros() as usize;
            push &= push - 1;
            heap.push(nbrs[j] as u32, buckets[j]);
        }
    }
}

/// The front propagation from the `sources` (already accepted at 0): pops cells bucket by
/// bucket, accepts them and relaxes their neighbours, up to `threshold` (lowered to the stop
/// cell's value plus `margin` when `stop` is accepted). Returns the number of cells accepted,
/// whether the front stopped early and the final threshold. A free function so that the state
/// and the queue are separate borrows, which lets the compiler keep the state pointer in a
/// register across pushes.
#[allow(clippy::too_many_arguments)]
#[inline(never)]
fn march(
    state: &mut [f32],
    heap: &mut UntidyQueue,
    sources: &[usize],
    stop: Option<usize>,
    mut threshold: f32,
    margin: f32,
    pw: usize,
    h: f32,
) -> (usize, bool, f32) {
    let mut threshold_bucket = if threshold.is_finite() {
        heap.bucket_of(threshold)
    } else {
        u32::MAX
    };
    let mut stopped_early = false;
    let mut accepted = 0;
    for &i in sources {
        FmmSolver::accept_and_relax(state, heap, i, 0.0, pw, h);
    }
    // Cells of the threshold's bucket above the threshold are left trial (reported as
    // infinity): accepting them could only give their neighbours values above the threshold
    // too, and leaving them keeps an early-stopped solve identical to a longer one cut at its
    // threshold (`DistanceField::truncated`).
    while let Some(c) = heap.pop() {
        let i = c as usize;
        let s = state[i];
        if s >= 0.0 {
            continue; // stale entry: accepted from a lower bucket already
        }
        let v = -s;
        if v > threshold {
            stopped_early = true;
            if heap.cur > threshold_bucket {
                break;
            }
            continue;
        }
        accepted += 1;
        if Some(i) == stop {
            threshold = v + margin;
            threshold_bucket = heap.bucket_of(threshold);
        }
        FmmSolver::accept_and_relax(state, heap, i, v, pw, h);
    }
    (accepted, stopped_early, threshold)
}

/// The final value a [`FmmSolver::state`] entry stands for: itself when accepted (≥ 0),
/// infinity on trial, unreached and blocked cells.
#[inline(always)]
fn final_value(x: f32) -> f32 {
    if x < 0.0 { f32::INFINITY } else { x }
}

/// `min` for values that are never NaN (field values): one instruction, where `f32::min`'s
/// NaN handling costs several.
#[inline(always)]
fn fmin(a: f32, b: f32) -> f32 {
    if a < b { a } else { b }
}

/// The first-order upwind solution of `((T − a)⁺)² + ((T − b)⁺)² = h²` given the smallest
/// accepted neighbour values along each axis (infinity where none). Both branches are computed
/// and one is selected, so the hot loop has no data-dependent branch here; the selected
/// branch's arithmetic is the reference's, so results are bit-identical.
#[cfg(any(test, not(target_arch = "x86_64")))]
#[inline(always)]
fn upwind(a: f32, b: f32, h: f32) -> f32 {
    let lo = fmin(a, b);
    let hi = if a < b { b } else { a };
    let diff = hi - lo;
    let quad = 0.5 * (lo + hi + (2.0 * h * h - diff * diff).sqrt());
    // `diff >= h` also covers hi = ∞: only one axis has an accepted neighbour. Selected with a
    // bit mask: as a branch it is mispredicted about once per accepted cell.
    let one_sided = 0u32.wrapping_sub((diff >= h) as u32);
    f32::from_bits(((lo + h).to_bits() & one_sided) | (quad.to_bits() & !one_sided))
}

/// [`upwind`] for four neighbours at once, given the just-accepted value `v` and the raw
/// states ([`final_value`] is applied here) of each neighbour's far cell along the axis
/// towards it and of its two cells across that axis:
/// `upwind(fmin(v, along), fmin(across0, across1), h)` lane by lane, bit for bit.
#[cfg(any(test, not(target_arch = "x86_64")))]
#[inline(always)]
fn upwind4(v: f32, along: [f32; 4], across0: [f32; 4], across1: [f32; 4], h: f32) -> [f32; 4] {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::*;
        let mut out = [0f32; 4];
        // SAFETY: SSE2 is part of the x86-64 baseline; the store is to a local [f32; 4].
        unsafe {
            _mm_storeu_ps(
                out.as_mut_ptr(),
                sse::upwind4(v, along, across0, across1, h),
            )
        };
        out
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        let f = final_value;
        std::array::from_fn(|j| upwind(fmin(v, f(along[j])), fmin(f(across0[j]), f(across1[j])), h))
    }
}

/// The per-neighbour outcome of relaxing one accepted cell: each neighbour's new state, its
/// new bucket and which neighbours to push, given their old states `old`.
///
/// A neighbour improves when `old < −t` (true only for trial and unreached cells); it is
/// pushed when it improved into a different bucket than its old value's (an unreached cell's
/// `+∞` maps to the largest bucket, so it is always pushed).
#[cfg(not(target_arch = "x86_64"))]
#[inline(always)]
fn relax4(
    v: f32,
    along: [f32; 4],
    across: ([f32; 4], [f32; 4]),
    old: [f32; 4],
    h: f32,
    inv_width: f32,
) -> ([f32; 4], [u32; 4], u32) {
    let t = upwind4(v, along, across.0, across.1, h);
    let bucket = |x: f32| {
        let x = fmin(x * inv_width, MAX_BUCKET);
        // SAFETY: x is non-negative (t is), not NaN and at most MAX_BUCKET < 2^31.
        unsafe { x.to_int_unchecked::<u32>() }
    };
    let (mut s, mut b, mut mask) = (old, [0u32; 4], 0);
    for j in 0..4 {
        if old[j] < -t[j] {
            s[j] = -t[j];
            b[j] = bucket(t[j]);
            mask |= ((b[j] != bucket(-old[j])) as u32) << j;
        }
    }
    (s, b, mask)
}

/// SSE2 kernels (always present on x86-64): the compiler's own vectorisation turns the
/// one-sided/two-sided select back into per-lane branches, about one misprediction per
/// accepted cell.
#[cfg(target_arch = "x86_64")]
mod sse {
    use std::arch::x86_64::*;

    /// `final_value` as a NaN: states that are not final (negative) get all bits set, which
    /// `minps` then never returns when it is the first operand (it returns the second operand
    /// when either is NaN).
    #[inline(always)]
    unsafe fn nan_if_open(x: __m128) -> __m128 {
        // SAFETY: register-only SSE2 operations.
        unsafe { _mm_or_ps(x, _mm_castsi128_ps(_mm_srai_epi32(_mm_castps_si128(x), 31))) }
    }

    /// [`super::upwind4`] on arrays.
    #[cfg(test)]
    #[inline(always)]
    pub(super) unsafe fn upwind4(
        v: f32,
        along: [f32; 4],
        across0: [f32; 4],
        across1: [f32; 4],
        h: f32,
    ) -> __m128 {
        // SAFETY: loads of local [f32; 4] arrays (unaligned intrinsics).
        unsafe {
            let load = |x: [f32; 4]| _mm_loadu_ps(x.as_ptr());
            upwind4_v(v, load(along), load(across0), load(across1), h)
        }
    }

    /// [`super::upwind4`] on vectors.
    #[inline(always)]
    unsafe fn upwind4_v(v: f32, along: __m128, across0: __m128, across1: __m128, h: f32) -> __m128 {
        // SAFETY (whole body): register-only SSE2 operations.
        unsafe {
            let inf = _mm_set1_ps(f32::INFINITY);
            // a = min(v, final(along)): a NaN first operand yields v.
            let a = _mm_min_ps(nan_if_open(along), _mm_set1_ps(v));
            // b = min(final(x0), final(x1)): min(NaN-or-x1, ∞) is final(x1); then a NaN x0
            // yields it.
            let b = _mm_min_ps(nan_if_open(across0), _mm_min_ps(nan_if_open(across1), inf));
            // Operands ordered as in `fmin` (`if x < y { x } else { y }` is `minps(x, y)` for
            // non-NaN values; equal values have equal bits as no value is −0).
            let lo = _mm_min_ps(a, b);
            let hi = _mm_max_ps(a, b);
            let diff = _mm_sub_ps(hi, lo);
            let hv = _mm_set1_ps(h);
            let two_h2 = _mm_set1_ps(2.0 * h * h);
            let root = _mm_sqrt_ps(_mm_sub_ps(two_h2, _mm_mul_ps(diff, diff)));
            let quad = _mm_mul_ps(_mm_set1_ps(0.5), _mm_add_ps(_mm_add_ps(lo, hi), root));
            let one_sided = _mm_cmpge_ps(diff, hv);
            _mm_or_ps(
                _mm_and_ps(one_sided, _mm_add_ps(lo, hv)),
                _mm_andnot_ps(one_sided, quad),
            )
        }
    }

    /// Accepts cell `i` of the state buffer at `p` (row pitch `pw`) at `v` and relaxes its
    /// four neighbours (left, right, up, down): stores `v` and each neighbour's new state
    /// (unchanged cells get their old state back, cheaper than a branch per neighbour) and
    /// returns their new buckets and the mask of those to push.
    ///
    /// A neighbour improves when `old < −t` (true only for trial and unreached cells); it is
    /// pushed when it improved into a different bucket than its old value's (an unreached
    /// cell's `+∞` maps to the largest bucket, so it is always pushed).
    ///
    /// # Safety
    /// Every cell within two rows and columns of `i`, and the cells up to `i − pw + 2`,
    /// `i + 2` and `i + pw + 2` (the four-wide row loads and stores), lie inside the buffer.
    #[inline(always)]
    pub(super) unsafe fn relax(
        p: *mut f32,
        i: usize,
        pw: usize,
        v: f32,
        h: f32,
        inv_width: f32,
    ) -> ([u32; 4], u32) {
        // SAFETY (whole body): the loads and stores are within the cells the caller vouches
        // for (unaligned intrinsics); the rest is register-only.
        unsafe {
            // Rows above and below from one column left: [ul, U, ur, _] and [dl, D, dr, _];
            // this row from one column left: [L, C, R, _].
            let up = _mm_loadu_ps(p.add(i - pw - 1));
            let down = _mm_loadu_ps(p.add(i + pw - 1));
            let mid = _mm_loadu_ps(p.add(i - 1));
            let lo_ud = _mm_unpacklo_ps(up, down); // [ul, dl, U, D]
            let hi_ud = _mm_unpackhi_ps(up, down); // [ur, dr, _, _]
            // [ul, ur, ul, dl] and [dl, dr, ur, dr].
            let across0 = _mm_shuffle_ps::<0b01_00_10_00>(up, lo_ud);
            let across1 = _mm_shuffle_ps::<0b01_00_10_00>(down, hi_ud);
            // [L, R, U, D].
            let old = _mm_shuffle_ps::<0b11_10_10_00>(mid, lo_ud);
            let along = _mm_set_ps(
                *p.add(i + 2 * pw),
                *p.add(i - 2 * pw),
                *p.add(i + 2),
                *p.add(i - 2),
            );
            let t = upwind4_v(v, along, across0, across1, h);
            let neg_t = _mm_xor_ps(t, _mm_set1_ps(-0.0));
            let improved = _mm_cmplt_ps(old, neg_t);
            let state = _mm_or_ps(_mm_and_ps(improved, neg_t), _mm_andnot_ps(improved, old));
            let inv = _mm_set1_ps(inv_width);
            let max = _mm_set1_ps(super::MAX_BUCKET);
            // Buckets as in `UntidyQueue::bucket_of` (truncation of a non-negative value);
            // lanes that did not improve may hold garbage, and are masked.
            let b_new = _mm_cvttps_epi32(_mm_min_ps(_mm_mul_ps(t, inv), max));
            let old_val = _mm_xor_ps(old, _mm_set1_ps(-0.0));
            let b_old = _mm_cvttps_epi32(_mm_min_ps(_mm_mul_ps(old_val, inv), max));
            let same = _mm_castsi128_ps(_mm_cmpeq_epi32(b_new, b_old));
            let push = _mm_andnot_ps(same, improved);
            // Written back as the three rows loaded above, with `v` at the centre (why: the
            // module docs, store forwarding).
            let vv = _mm_set1_ps(v);
            // [L', v, R', mid3]: [L', v, R', v] with its last lane from [R', R', mid3, mid3].
            let l_v = _mm_unpacklo_ps(state, vv);
            let r_m = _mm_shuffle_ps::<0b11_11_01_01>(state, mid);
            _mm_storeu_ps(p.add(i - 1), _mm_shuffle_ps::<0b10_00_01_00>(l_v, r_m));
            // [ul, U', ur, up3] and [dl, D', dr, down3].
            let u_d = _mm_movehl_ps(state, state); // [U', D', U', D']
            let ul_u = _mm_unpacklo_ps(up, u_d); // [ul, U', U, D']
            _mm_storeu_ps(p.add(i - pw - 1), _mm_shuffle_ps::<0b11_10_01_00>(ul_u, up));
            let dl_d = _mm_unpacklo_ps(down, _mm_shuffle_ps::<0b11_11_11_11>(state, state));
            _mm_storeu_ps(
                p.add(i + pw - 1),
                _mm_shuffle_ps::<0b11_10_01_00>(dl_d, down),
            );
            let mut b = [0u32; 4];
            _mm_storeu_si128(b.as_mut_ptr().cast(), b_new);
            (b, _mm_movemask_ps(push) as u32)
        }
    }
}

/// Distance (metres) from `goals` over the `traversible` cells of a row-major `rows × cols`
/// grid, `f32::INFINITY` where unreachable.
///
/// With `stop_at` (the agent's cell), the front stops once that cell and every cell up to
/// [`DEFAULT_STOP_MARGIN_M`] beyond its value are accepted; cells farther from the goals are
/// left at infinity. Allocates a fresh workspace; per-step callers should keep an
/// [`FmmSolver`].
pub fn distance_field(
    traversible: &[bool],
    rows: usize,
    cols: usize,
    goals: &[(usize, usize)],
    cell_size: f64,
    stop_at: Option<(usize, usize)>,
) -> Result<DistanceField, FmmError> {
    FmmSolver::new().solve(
        traversible,
        rows,
        cols,
        goals,
        cell_size,
        &FmmOptions {
            stop_at,
            ..FmmOptions::default()
        },
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planning::fixture::FmmCase;
    use proptest::prelude::*;

    const H: f64 = 0.05;

    fn full(rows: usize, cols: usize, goals: &[(usize, usize)]) -> DistanceField {
        distance_field(&vec![true; rows * cols], rows, cols, goals, H, None).expect("valid input")
    }

    /// Max |FMM − Euclidean| (in cells) from a point source in the middle of an empty
    /// 201×201 grid.
    fn point_source_error() -> f64 {
        let f = full(201, 201, &[(100, 100)]);
        let mut worst = 0.0f64;
        for r in 0..201 {
            for c in 0..201 {
                let e = ((r as f64 - 100.0).hypot(c as f64 - 100.0)) * H;
                worst = worst.max((f.get(r, c) as f64 - e).abs() / H);
            }
        }
        worst
    }

    #[test]
    fn point_source_matches_euclidean_within_first_order_bound() {
        // Measured: 1.55 cells worst, at the grid corners (r ≈ 141 cells, the diagonals, where
        // first-order FMM overestimates most; the error grows like log r). Within 50 cells of
        // the source it is 1.20 cells.
        let worst = point_source_error();
        assert!(worst <= 1.6, "worst error {worst} cells");
        let f = full(201, 201, &[(100, 100)]);
        let mut near = 0.0f64;
        for r in 50..=150 {
            for c in 50..=150 {
                let e = ((r as f64 - 100.0).hypot(c as f64 - 100.0)) * H;
                if e <= 50.0 * H {
                    near = near.max((f.get(r, c) as f64 - e).abs() / H);
                }
            }
        }
        assert!(near <= 1.25, "worst error within 50 cells: {near} cells");
        // Along the axes the scheme is exact.
        for k in 0..=100 {
            assert!((f.get(100, 100 + k) as f64 - k as f64 * H).abs() < 1e-4);
            assert!((f.get(100 - k, 100) as f64 - k as f64 * H).abs() < 1e-4);
        }
    }

    #[test]
    fn line_source_is_exact() {
        let goals: Vec<_> = (0..80).map(|r| (r, 30)).collect();
        let f = full(80, 120, &goals);
        for r in 0..80 {
            for c in 0..120 {
                let e = (c as f64 - 30.0).abs() * H;
                assert!((f.get(r, c) as f64 - e).abs() < 1e-4, "({r},{c})");
            }
        }
        // A diagonal line source (every cell with r == c) is a plane wave at 45°; first-order
        // FMM gets it to within a fraction of a cell.
        let goals: Vec<_> = (0..100).map(|k| (k, k)).collect();
        let f = full(100, 100, &goals);
        for r in 0..100 {
            for c in 0..100 {
                let e = (r as f64 - c as f64).abs() / 2f64.sqrt() * H;
                assert!((f.get(r, c) as f64 - e).abs() <= 0.5 * H, "({r},{c})");
            }
        }
    }

    /// Max |ours − reference| and max |ours − reference| − `rel`·reference over the cells
    /// skfmm reaches; also checks both solvers reach the same cells.
    fn compare(case: &FmmCase, f: &DistanceField, reference: &[f32], rel: f32) -> (f32, f32) {
        assert_eq!(
            reference.len(),
            case.rows * case.cols,
            "{}: reference missing",
            case.name
        );
        let (mut worst, mut worst_rel, mut compared) = (0.0f32, f32::NEG_INFINITY, 0);
        for (i, &r) in reference.iter().enumerate() {
            let ours = f.get(i / case.cols, i % case.cols);
            // skfmm masks obstacles and cells it never reached.
            assert_eq!(
                r.is_nan(),
                !ours.is_finite(),
                "{}: reachability differs at {i}",
                case.name
            );
            if r.is_finite() {
                worst = worst.max((ours - r).abs());
                worst_rel = worst_rel.max((ours - r).abs() - rel * r);
                compared += 1;
            }
        }
        assert!(
            compared > 10_000,
            "{}: only {compared} cells compared",
            case.name
        );
        (worst, worst_rel)
    }

    #[test]
    fn matches_scikit_fmm_fixtures() {
        let cases = FmmCase::load_all(&FmmCase::fixture_dir()).expect("fixtures load");
        assert_eq!(cases.len(), 4, "expected the four committed fixtures");
        for case in &cases {
            let f = distance_field(
                &case.traversible(),
                case.rows,
                case.cols,
                &case.goals,
                case.cell_size,
                None,
            )
            .expect("valid fixture");
            // Same scheme as skfmm order=1: the bound is one cell; measured ≤ 9.7e-4 m
            // (the untidy queue's ordering slack plus f32 rounding over 700 cells of corridor;
            // the exact-order solver was 1.3e-4 m), so 2 mm leaves room for rounding.
            let (first, _) = compare(case, &f, &case.reference_order1, 0.0);
            assert!(
                first as f64 <= case.cell_size,
                "{}: {first} m vs order 1",
                case.name
            );
            assert!(
                first < 2e-3,
                "{}: {first} m vs order 1 (same scheme)",
                case.name
            );
            // skfmm's default second order (what SemExp calls): first-order FMM overestimates
            // by up to ~4.8 % of the distance (measured: 0.19 m at 35 m in the maze, the same
            // gap as skfmm's own order 1 vs order 2), so the bound is 5 % plus one cell.
            let (second, excess) = compare(case, &f, &case.reference, 0.05);
            assert!(
                excess as f64 <= case.cell_size,
                "{}: {second} m vs order 2",
                case.name
            );
            eprintln!(
                "{}: max |diff| {first:.2e} m (order 1), {second:.3} m (order 2)",
                case.name
            );
        }
    }

    #[test]
    fn early_termination_keeps_values_near_the_stop_cell() {
        let case = FmmCase::load(&FmmCase::fixture_dir(), "maze_point").expect("fixture");
        let t = case.traversible();
        let whole = distance_field(&t, case.rows, case.cols, &case.goals, H, None).expect("ok");
        let stop = (70, 40);
        assert!(t[stop.0 * case.cols + stop.1]);
        let part =
            distance_field(&t, case.rows, case.cols, &case.goals, H, Some(stop)).expect("ok");
        assert!(part.accepted() < whole.accepted());
        let d = whole.get(stop.0, stop.1);
        assert_eq!(part.get(stop.0, stop.1), d);
        for r in 0..case.rows {
            for c in 0..case.cols {
                let w = whole.get(r, c);
                let p = part.get(r, c);
                if w <= d + DEFAULT_STOP_MARGIN_M as f32 {
                    assert_eq!(p, w, "({r},{c}) within the margin must be final");
                } else {
                    assert!(
                        p == f32::INFINITY,
                        "({r},{c}) beyond the margin stays infinite"
                    );
                }
            }
        }
    }

    #[test]
    fn window_restricts_the_solve() {
        let t = vec![true; 50 * 60];
        let win = Window {
            row0: 10,
            col0: 5,
            rows: 20,
            cols: 30,
        };
        let mut solver = FmmSolver::new();
        let opts = FmmOptions {
            window: Some(win),
            ..FmmOptions::default()
        };
        let f = solver
            .solve(&t, 50, 60, &[(15, 10), (0, 0)], H, &opts)
            .expect("ok");
        assert_eq!(f.get(15, 10), 0.0);
        assert_eq!(
            f.get(0, 0),
            f32::INFINITY,
            "goal outside the window is ignored"
        );
        assert!((f.get(15, 34) as f64 - 24.0 * H).abs() < 1e-4);
        assert_eq!(f.get(15, 35), f32::INFINITY);
        assert_eq!(f.get(9, 10), f32::INFINITY);
        let grid = f.to_full_grid();
        assert_eq!(grid.len(), 3000);
        assert_eq!(grid[15 * 60 + 11], f.get(15, 11));
    }

    #[test]
    fn goal_on_obstacle_is_a_source_and_walls_block() {
        // Column 5 is a wall; the goal sits on it; the right side is reachable only from it.
        let (rows, cols) = (10, 11);
        let mut t = vec![true; rows * cols];
        for r in 0..rows {
            t[r * cols + 5] = false;
        }
        let f = distance_field(&t, rows, cols, &[(4, 5)], H, None).expect("ok");
        assert_eq!(f.get(4, 5), 0.0);
        assert_eq!(f.get(3, 5), f32::INFINITY, "other wall cells stay blocked");
        assert!((f.get(4, 9) as f64 - 4.0 * H).abs() < 1e-5);
        assert!((f.get(4, 1) as f64 - 4.0 * H).abs() < 1e-5);
        // No goals: nothing is reachable.
        let f = distance_field(&t, rows, cols, &[], H, None).expect("ok");
        assert!(f.values().iter().all(|v| v.is_infinite()));
    }

    #[test]
    fn bad_inputs_are_errors() {
        let t = vec![true; 12];
        assert!(matches!(
            distance_field(&t, 3, 5, &[(0, 0)], H, None),
            Err(FmmError::SizeMismatch { len: 12, .. })
        ));
        assert!(matches!(
            distance_field(&t, 3, 4, &[(3, 0)], H, None),
            Err(FmmError::OutOfGrid { row: 3, .. })
        ));
        assert!(matches!(
            distance_field(&t, 3, 4, &[(0, 0)], H, Some((0, 4))),
            Err(FmmError::OutOfGrid { col: 4, .. })
        ));
        assert!(matches!(
            distance_field(&t, 3, 4, &[(0, 0)], 0.0, None),
            Err(FmmError::BadCellSize(_))
        ));
        let opts = FmmOptions {
            window: Some(Window {
                row0: 2,
                col0: 0,
                rows: 2,
                cols: 4,
            }),
            ..FmmOptions::default()
        };
        assert!(matches!(
            FmmSolver::new().solve(&t, 3, 4, &[(0, 0)], H, &opts),
            Err(FmmError::BadWindow(_))
        ));
    }

    #[test]
    fn bounding_window_clips_to_the_grid() {
        let w = Window::bounding([(2, 3), (5, 1)], 2, 7, 10).expect("non-empty");
        assert_eq!(
            w,
            Window {
                row0: 0,
                col0: 0,
                rows: 7,
                cols: 6
            }
        );
        assert_eq!(Window::bounding(std::iter::empty(), 2, 7, 10), None);
    }

    /// Relative tolerance against the reference (exact-order) solver. The untidy queue may
    /// accept a cell before a neighbour less than one bucket width (h / 16) below it, which
    /// shifts values by a small fraction of that width per step; measured at most 1.4e-4 of
    /// the distance on the fixtures, 2.3e-4 on the random grids.
    const REFERENCE_REL_TOL: f32 = 5e-4;

    /// Our solve and the reference binary-heap solve: the same reachable cells and accepted
    /// count, values within [`REFERENCE_REL_TOL`]. With early termination the two thresholds
    /// differ by the same tolerance, so there cells may be final in only one of the two
    /// fields, but only within the tolerance of our threshold.
    fn assert_matches_reference(
        solver: &mut FmmSolver,
        t: &[bool],
        rows: usize,
        cols: usize,
        goals: &[(usize, usize)],
        opts: &FmmOptions,
    ) -> DistanceField {
        let f = solver.solve(t, rows, cols, goals, H, opts).expect("valid");
        let (values, accepted) = crate::planning::fmm_reference::ReferenceSolver::default()
            .solve(t, rows, cols, goals, H, opts)
            .expect("valid");
        let tol = |x: f32| REFERENCE_REL_TOL * x + 1e-6;
        let cut = f.complete_up_to();
        if cut.is_infinite() {
            assert_eq!(f.accepted(), accepted);
        }
        assert_eq!(f.values().len(), values.len());
        for (k, (&a, &b)) in f.values().iter().zip(&values).enumerate() {
            if a.is_finite() && b.is_finite() {
                assert!(
                    (a - b).abs() <= tol(b),
                    "cell {k} of the window: {a} vs {b}"
                );
            } else if a.is_finite() != b.is_finite() {
                let v = if a.is_finite() { a } else { b };
                assert!(
                    (v - cut).abs() <= tol(cut),
                    "cell {k} of the window: {a} vs {b}, threshold {cut}"
                );
            }
        }
        f
    }

    #[test]
    fn upwind4_matches_the_scalar_upwind_bit_for_bit() {
        let mut rng = gamap_task::rng::SimRng::new(11);
        let h = H as f32;
        let val = |rng: &mut gamap_task::rng::SimRng| match rng.below(8) {
            0 => f32::INFINITY,
            // Trial and unreached cells (negative states), which read as +∞.
            6 => -(rng.below(1000) as f32) * 1e-3 - 1e-3,
            7 => f32::NEG_INFINITY,
            // Near-ties and exact one-cell gaps, where the two branches meet.
            1 => 1.0 + h * rng.below(3) as f32,
            _ => rng.below(100_000) as f32 * 1e-4,
        };
        for _ in 0..20_000 {
            let v = rng.below(100_000) as f32 * 1e-4;
            let along: [f32; 4] = std::array::from_fn(|_| val(&mut rng));
            let x0: [f32; 4] = std::array::from_fn(|_| val(&mut rng));
            let x1: [f32; 4] = std::array::from_fn(|_| val(&mut rng));
            let got = upwind4(v, along, x0, x1, h);
            for j in 0..4 {
                let f = final_value;
                let want = upwind(fmin(v, f(along[j])), fmin(f(x0[j]), f(x1[j])), h);
                assert_eq!(
                    got[j].to_bits(),
                    want.to_bits(),
                    "{v} {along:?} {x0:?} {x1:?}"
                );
            }
        }
    }

    #[test]
    fn untidy_queue_pops_every_push_once_by_bucket_with_underflow_and_overflow() {
        let mut q = UntidyQueue::default();
        q.reset(0.05);
        let mut rng = gamap_task::rng::SimRng::new(3);
        // Independent model: the multiset of (bucket, cell) pushed and not yet popped.
        let mut pending: Vec<(u32, u32)> = Vec::new();
        let mut popped_bucket = 0u32;
        for round in 0..4000u32 {
            // Mostly within one cell above the current bucket; sometimes below it (the
            // rounding case) or far beyond the ring.
            let b = match round % 101 {
                0 => q.cur.saturating_sub(1),
                50 => q.cur + 100 + rng.below(100) as u32,
                _ => q.cur + rng.below(9) as u32,
            };
            q.push(round, b);
            pending.push((b.max(q.cur), round));
            if rng.chance(0.45) {
                let cell = q.pop().expect("non-empty");
                let at = pending
                    .iter()
                    .position(|&(_, c)| c == cell)
                    .expect("pushed");
                let (bucket, _) = pending.swap_remove(at);
                // Pops come out bucket by bucket: nothing pending lies below the current one.
                assert_eq!(bucket, q.cur, "cell {cell}");
                assert!(q.cur >= popped_bucket);
                popped_bucket = q.cur;
                assert!(pending.iter().all(|&(b, _)| b >= q.cur));
            }
        }
        while let Some(cell) = q.pop() {
            let at = pending
                .iter()
                .position(|&(_, c)| c == cell)
                .expect("pushed");
            assert_eq!(pending.swap_remove(at).0, q.cur);
        }
        assert!(pending.is_empty());
        assert!(q.underflowed);
    }

    /// Timing aid (ignored by default), checking agreement on a 480×480 grid as it goes:
    /// `cargo test --release --lib timing_vs_reference -- --ignored --nocapture` prints
    /// interleaved timings of both solvers (so machine load hits both alike).
    #[test]
    #[ignore]
    fn timing_vs_reference() {
        let case = FmmCase::load(&FmmCase::fixture_dir(), "maze_point").expect("fixture");
        let n = 480;
        let mut rng = gamap_task::rng::SimRng::new(5);
        let mut t = vec![true; n * n];
        for _ in 0..80 {
            let (h, w) = (rng.below(15) + 5, rng.below(15) + 5);
            let (r, c) = (rng.below(n - h), rng.below(n - w));
            for rr in r..r + h {
                for cc in c..c + w {
                    t[rr * n + cc] = false;
                }
            }
        }
        t[420 * n + 420] = true;
        let mut ours = FmmSolver::new();
        let mut reference = crate::planning::fmm_reference::ReferenceSolver::default();
        for (name, t, rows, cols, goals) in [
            (
                "maze",
                case.traversible(),
                case.rows,
                case.cols,
                case.goals.clone(),
            ),
            ("480", t, n, n, vec![(420, 420)]),
        ] {
            let opts = FmmOptions::default();
            let (mut a, mut b) = (Vec::new(), Vec::new());
            for _ in 0..15 {
                let only = std::env::var("FMM_ONLY").unwrap_or_default();
                let s = std::time::Instant::now();
                if only != "reference" {
                    std::hint::black_box(ours.solve(&t, rows, cols, &goals, H, &opts).expect("ok"));
                }
                a.push(s.elapsed().as_secs_f64() * 1e3);
                let s = std::time::Instant::now();
                if only != "ours" {
                    std::hint::black_box(
                        reference
                            .solve(&t, rows, cols, &goals, H, &opts)
                            .expect("ok"),
                    );
                }
                b.push(s.elapsed().as_secs_f64() * 1e3);
            }
            if std::env::var("FMM_ONLY").is_err() {
                assert_matches_reference(&mut ours, &t, rows, cols, &goals, &opts);
            }
            a.sort_by(f64::total_cmp);
            b.sort_by(f64::total_cmp);
            eprintln!(
                "{name}: ours {:.3} ms, reference {:.3} ms (min {:.3} / {:.3})",
                a[7], b[7], a[0], b[0]
            );
        }
    }

    #[test]
    fn fixtures_match_the_reference_solver() {
        let cases = FmmCase::load_all(&FmmCase::fixture_dir()).expect("fixtures load");
        let mut solver = FmmSolver::new();
        for case in &cases {
            let t = case.traversible();
            let (rows, cols) = (case.rows, case.cols);
            for opts in [
                FmmOptions::default(),
                FmmOptions {
                    stop_at: Some((rows / 2, cols / 3)),
                    ..FmmOptions::default()
                },
                FmmOptions {
                    window: Some(Window {
                        row0: 7,
                        col0: 11,
                        rows: rows - 20,
                        cols: cols - 30,
                    }),
                    stop_at: Some((rows / 2, cols / 2)),
                    stop_margin_m: 0.2,
                },
            ] {
                let f = assert_matches_reference(&mut solver, &t, rows, cols, &case.goals, &opts);
                assert!(f.monotone);
            }
        }
    }

    #[test]
    fn truncated_field_equals_an_early_stopped_solve() {
        let case = FmmCase::load(&FmmCase::fixture_dir(), "maze_point").expect("fixture");
        let t = case.traversible();
        let mut solver = FmmSolver::new();
        let (rows, cols) = (case.rows, case.cols);
        let far = FmmOptions {
            stop_at: Some((70, 40)),
            ..FmmOptions::default()
        };
        let big = solver
            .solve(&t, rows, cols, &case.goals, H, &far)
            .expect("ok");
        let d_far = big.get(70, 40);
        assert!(d_far.is_finite());
        assert_eq!(big.complete_up_to(), d_far + DEFAULT_STOP_MARGIN_M as f32);
        // A nearer stop cell: the truncated big field is exactly the fresh early-stopped solve.
        let mut checked = 0;
        for r in (0..rows).step_by(9) {
            for c in (0..cols).step_by(13) {
                let d = big.get(r, c);
                if !d.is_finite() {
                    continue;
                }
                let opts = FmmOptions {
                    stop_at: Some((r, c)),
                    ..FmmOptions::default()
                };
                let limit = d + DEFAULT_STOP_MARGIN_M as f32;
                let fresh = solver
                    .solve(&t, rows, cols, &case.goals, H, &opts)
                    .expect("ok");
                match big.truncated(limit) {
                    Some(cut) => {
                        assert_eq!(cut.values(), fresh.values(), "stop ({r},{c})");
                        assert_eq!(cut.accepted(), fresh.accepted());
                        checked += 1;
                    }
                    None => assert!(limit > big.complete_up_to()),
                }
            }
        }
        assert!(checked > 20, "only {checked} stop cells compared");
        let whole = solver
            .solve(&t, rows, cols, &case.goals, H, &FmmOptions::default())
            .expect("ok");
        let same = whole.truncated(f32::INFINITY).expect("complete field");
        assert_eq!(same.accepted(), whole.accepted());
        assert_eq!(same.values(), whole.values());
        assert!(big.truncated(big.complete_up_to() + 0.01).is_none());
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(48))]
        #[test]
        fn field_bounds_euclidean_and_is_zero_at_goals(
            seed in any::<u64>(),
            goals in proptest::collection::vec((0usize..40, 0usize..50), 1..4),
        ) {
            let (rows, cols) = (40, 50);
            let mut rng = gamap_task::rng::SimRng::new(seed);
            let t: Vec<bool> = (0..rows * cols).map(|_| !rng.chance(0.25)).collect();
            let f = distance_field(&t, rows, cols, &goals, H, None).expect("valid");
            let stop = (seed as usize % rows, (seed >> 8) as usize % cols);
            let w = Window::bounding([stop, goals[0]], 6, rows, cols).expect("non-empty");
            let mut solver = FmmSolver::new();
            for opts in [
                FmmOptions::default(),
                FmmOptions { stop_at: Some(stop), stop_margin_m: 0.1, window: Some(w) },
            ] {
                assert_matches_reference(&mut solver, &t, rows, cols, &goals, &opts);
            }
            for &(gr, gc) in &goals {
                prop_assert_eq!(f.get(gr, gc), 0.0);
            }
            for r in 0..rows {
                for c in 0..cols {
                    let v = f.get(r, c);
                    let e = goals
                        .iter()
                        .map(|&(gr, gc)| (r as f64 - gr as f64).hypot(c as f64 - gc as f64) * H)
                        .fold(f64::INFINITY, f64::min);
                    prop_assert!(v as f64 >= e - H, "({},{}) {} < {}", r, c, v, e);
                    if !t[r * cols + c] && !goals.contains(&(r, c)) {
                        prop_assert_eq!(v, f32::INFINITY);
                    }
                }
            }
        }
    }
}
