//! The original binary-heap FMM (test-only), exact in its acceptance order: the fast solver in
//! `fmm.rs` must reach the same cells and stay within a relative 1e-4 of its values (the fast
//! solver's untidy bucket queue accepts cells of one bucket in no particular order, so the two
//! are no longer bit-identical; they were until the exact-order bucket queue was replaced).

use std::cmp::Reverse;
use std::collections::BinaryHeap;

use super::fmm::{FmmError, FmmOptions, Window};

const FAR: u8 = 0;
const TRIAL: u8 = 1;
const ACCEPTED: u8 = 2;
const BLOCKED: u8 = 3;

/// The binary-heap solver as it was before the bucket queues, kept verbatim as the reference
/// the fast solver is compared against.
#[derive(Debug, Default)]
pub struct ReferenceSolver {
    /// Final values of accepted cells (infinity elsewhere), on the window padded by one cell.
    known: Vec<f32>,
    /// Best tentative value of trial cells.
    tentative: Vec<f32>,
    flags: Vec<u8>,
    heap: BinaryHeap<Reverse<u64>>,
}

impl ReferenceSolver {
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
    ) -> Result<(Vec<f32>, usize), FmmError> {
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
        let pw = win.cols + 2;
        let ph = win.rows + 2;
        let padded = pw * ph;
        if padded > u32::MAX as usize {
            return Err(FmmError::TooLarge(padded));
        }

        self.known.clear();
        self.known.resize(padded, f32::INFINITY);
        self.tentative.clear();
        self.tentative.resize(padded, f32::INFINITY);
        self.flags.clear();
        self.flags.resize(padded, BLOCKED);
        self.heap.clear();
        for r in 0..win.rows {
            let src = &traversible[(win.row0 + r) * cols + win.col0..][..win.cols];
            let dst = &mut self.flags[(r + 1) * pw + 1..][..win.cols];
            for (d, &t) in dst.iter_mut().zip(src) {
                *d = if t { FAR } else { BLOCKED };
            }
        }
        let pidx = |row: usize, col: usize| (row - win.row0 + 1) * pw + (col - win.col0 + 1);

        let h = cell_size as f32;
        let mut accepted = 0usize;
        let mut sources = Vec::with_capacity(goals.len());
        for &(row, col) in goals {
            if !win.contains(row, col) {
                continue;
            }
            let i = pidx(row, col);
            if self.flags[i] != ACCEPTED {
                self.flags[i] = ACCEPTED;
                self.known[i] = 0.0;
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
            && self.flags[s] == ACCEPTED
        {
            threshold = margin;
        }

        for &i in &sources {
            self.relax_neighbours(i, pw, h);
        }
        while let Some(Reverse(key)) = self.heap.pop() {
            let i = (key & 0xffff_ffff) as usize;
            if self.flags[i] == ACCEPTED {
                continue; // stale entry: a smaller value was accepted earlier
            }
            let v = f32::from_bits((key >> 32) as u32);
            if v > threshold {
                break;
            }
            self.flags[i] = ACCEPTED;
            self.known[i] = v;
            accepted += 1;
            if Some(i) == stop {
                threshold = v + margin;
            }
            self.relax_neighbours(i, pw, h);
        }

        let mut values = Vec::with_capacity(win.rows * win.cols);
        for r in 0..win.rows {
            values.extend_from_slice(&self.known[(r + 1) * pw + 1..][..win.cols]);
        }
        Ok((values, accepted))
    }

    /// Recomputes the tentative value of each not-yet-accepted 4-neighbour of `i`.
    #[inline]
    fn relax_neighbours(&mut self, i: usize, pw: usize, h: f32) {
        for n in [i - 1, i + 1, i - pw, i + pw] {
            if self.flags[n] >= ACCEPTED {
                continue;
            }
            let a = self.known[n - 1].min(self.known[n + 1]);
            let b = self.known[n - pw].min(self.known[n + pw]);
            let v = upwind(a, b, h);
            if v < self.tentative[n] {
                self.tentative[n] = v;
                self.flags[n] = TRIAL;
                self.heap
                    .push(Reverse(((v.to_bits() as u64) << 32) | n as u64));
            }
        }
    }
}

/// The first-order upwind solution of `((T − a)⁺)² + ((T − b)⁺)² = h²` given the smallest
/// accepted neighbour values along each axis (infinity where none).
#[inline]
fn upwind(a: f32, b: f32, h: f32) -> f32 {
    let (lo, hi) = if a <= b { (a, b) } else { (b, a) };
    let diff = hi - lo;
    if diff >= h {
        // Also covers hi = ∞: only one axis has an accepted neighbour.
        lo + h
    } else {
        0.5 * (lo + hi + (2.0 * h * h - diff * diff).sqrt())
    }
}
