//! The 2D grid every map shares, and the one world ↔ cell conversion used everywhere.
//!
//! Cell `(row, col)` covers world `x ∈ [origin.x + col·res, origin.x + (col+1)·res)` and
//! `y ∈ [origin.y + row·res, origin.y + (row+1)·res)`: rows grow with +Y, columns with +X, and
//! `origin` is the lower-left corner of cell `(0, 0)`. Maps are stored row-major,
//! `index = row · cols + col`. Use [`GridSpec::world_to_cell`] and [`GridSpec::cell_center`]
//! (or their signed variants) for every conversion, never ad-hoc arithmetic.

use nalgebra::Point2;
use serde::{Deserialize, Serialize};

/// Row/column offsets of a cell's 4-neighbours.
pub const NEIGHBOURS_4: [(i64, i64); 4] = [(-1, 0), (1, 0), (0, -1), (0, 1)];

/// Row/column offsets of a cell's 8-neighbours, row-major.
pub const NEIGHBOURS_8: [(i64, i64); 8] = [
    (-1, -1),
    (-1, 0),
    (-1, 1),
    (0, -1),
    (0, 1),
    (1, -1),
    (1, 0),
    (1, 1),
];

/// A grid cell, `row` along +Y and `col` along +X.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct Cell {
    /// Row index (world +Y).
    pub row: usize,
    /// Column index (world +X).
    pub col: usize,
}

impl Cell {
    /// The cell at `(row, col)`.
    pub fn new(row: usize, col: usize) -> Self {
        Self { row, col }
    }
}

/// Why a grid could not be made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GridError {
    /// Resolution not a positive finite number.
    #[error("grid resolution {0} m is not a positive finite number; use e.g. 0.05")]
    Resolution(f64),
    /// Zero rows or columns, or a size that is not finite.
    #[error(
        "grid of {rows}x{cols} cells is empty or too large (at most {MAX_CELLS} cells); pass a map size between one cell and a few hundred metres"
    )]
    Size {
        /// Requested rows.
        rows: usize,
        /// Requested columns.
        cols: usize,
    },
    /// Origin or centre not finite.
    #[error("grid origin or centre ({0}, {1}) is not finite; pass the agent's start position")]
    Origin(f64, f64),
}

/// `floor` as an integer without a libm call; NaN gives `i64::MIN` and huge values saturate.
#[inline]
fn floor_i64(v: f64) -> i64 {
    if v.is_nan() {
        return i64::MIN;
    }
    let t = v as i64; // truncates toward zero, saturating
    if (t as f64) > v { t - 1 } else { t }
}

/// Largest grid accepted (8192²): keeps allocation failures out of reach of a typo'd size.
pub const MAX_CELLS: usize = 8192 * 8192;

/// Shape and placement of a map grid.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct GridSpec {
    /// Cell side in metres.
    pub resolution: f64,
    /// World XY of the lower-left corner of cell `(0, 0)`.
    pub origin: Point2<f64>,
    /// Number of rows (along +Y).
    pub rows: usize,
    /// Number of columns (along +X).
    pub cols: usize,
}

impl GridSpec {
    /// A grid with the given placement; checks that it is usable.
    pub fn new(
        resolution: f64,
        origin: Point2<f64>,
        rows: usize,
        cols: usize,
    ) -> Result<Self, GridError> {
        if !(resolution.is_finite() && resolution > 0.0) {
            return Err(GridError::Resolution(resolution));
        }
        if !(origin.x.is_finite() && origin.y.is_finite()) {
            return Err(GridError::Origin(origin.x, origin.y));
        }
        if rows == 0 || cols == 0 || rows.saturating_mul(cols) > MAX_CELLS {
            return Err(GridError::Size { rows, cols });
        }
        Ok(Self {
            resolution,
            origin,
            rows,
            cols,
        })
    }

    /// A square grid `size_m` wide centred on `center` (the agent's start: it does not know the
    /// house, so the map extends equally in every direction). The side is rounded to whole cells.
    pub fn centered(center: Point2<f64>, size_m: f64, resolution: f64) -> Result<Self, GridError> {
        if !(resolution.is_finite() && resolution > 0.0) {
            return Err(GridError::Resolution(resolution));
        }
        if !(center.x.is_finite() && center.y.is_finite()) {
            return Err(GridError::Origin(center.x, center.y));
        }
        let n = size_m / resolution;
        if !(n.is_finite() && n >= 0.5 && n <= MAX_CELLS as f64) {
            return Err(GridError::Size { rows: 0, cols: 0 });
        }
        let n = n.round() as usize;
        let half = n as f64 * resolution / 2.0;
        Self::new(
            resolution,
            Point2::new(center.x - half, center.y - half),
            n,
            n,
        )
    }

    /// Number of cells.
    pub fn len(&self) -> usize {
        self.rows * self.cols
    }

    /// Never true for a grid made by [`GridSpec::new`]; present for API symmetry with `len`.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Row-major index of a cell (the cell must be inside the grid).
    pub fn index(&self, cell: Cell) -> usize {
        cell.row * self.cols + cell.col
    }

    /// The cell of a row-major index.
    pub fn cell_of(&self, index: usize) -> Cell {
        Cell::new(index / self.cols, index % self.cols)
    }

    /// The grid's cells within `radius` cells of `center` (squared offsets up to `radius²`),
    /// row by row: a dilation kernel, a window, a goal's tolerance.
    pub fn disc(&self, center: Cell, radius: i64) -> impl Iterator<Item = Cell> + '_ {
        let (row, col) = (center.row as i64, center.col as i64);
        (-radius..=radius)
            .flat_map(move |dr| (-radius..=radius).map(move |dc| (dr, dc)))
            .filter(move |(dr, dc)| dr * dr + dc * dc <= radius * radius)
            .map(move |(dr, dc)| (row + dr, col + dc))
            .filter(|&(r, c)| self.contains_signed(r, c))
            .map(|(r, c)| Cell::new(r as usize, c as usize))
    }

    /// Whether signed `(row, col)` lies inside the grid.
    pub fn contains_signed(&self, row: i64, col: i64) -> bool {
        row >= 0 && col >= 0 && (row as u64) < self.rows as u64 && (col as u64) < self.cols as u64
    }

    /// Signed `(row, col)` of the cell containing world `p`, possibly outside the grid
    /// (NaN maps to a far-away negative cell, so it is never inside).
    pub fn world_to_cell_signed(&self, p: Point2<f64>) -> (i64, i64) {
        self.locator().world_to_cell_signed(p)
    }

    /// The cell containing world `p`, or `None` outside the grid.
    #[inline]
    pub fn world_to_cell(&self, p: Point2<f64>) -> Option<Cell> {
        self.locator().world_to_cell(p)
    }

    /// The world → cell conversion with `1 / resolution` precomputed, for loops over many
    /// points. [`GridSpec::world_to_cell`] is defined through it, so both agree exactly.
    #[inline]
    pub fn locator(&self) -> CellLocator {
        CellLocator {
            origin: self.origin,
            inv_resolution: 1.0 / self.resolution,
            rows: self.rows as f64,
            cols: self.cols as f64,
            grid_cols: self.cols,
        }
    }

    /// World XY of the centre of signed cell `(row, col)`.
    pub fn cell_center_signed(&self, row: i64, col: i64) -> Point2<f64> {
        Point2::new(
            self.origin.x + (col as f64 + 0.5) * self.resolution,
            self.origin.y + (row as f64 + 0.5) * self.resolution,
        )
    }

    /// World XY of the centre of `cell`.
    pub fn cell_center(&self, cell: Cell) -> Point2<f64> {
        self.cell_center_signed(cell.row as i64, cell.col as i64)
    }
}

/// [`GridSpec`]'s world → cell conversion, ready for a hot loop (see [`GridSpec::locator`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CellLocator {
    origin: Point2<f64>,
    inv_resolution: f64,
    rows: f64,
    cols: f64,
    grid_cols: usize,
}

impl CellLocator {
    /// Signed `(row, col)` of the cell containing `p` (see [`GridSpec::world_to_cell_signed`]).
    #[inline]
    pub fn world_to_cell_signed(&self, p: Point2<f64>) -> (i64, i64) {
        (
            floor_i64((p.y - self.origin.y) * self.inv_resolution),
            floor_i64((p.x - self.origin.x) * self.inv_resolution),
        )
    }

    /// The cell containing `p`, or `None` outside the grid. Avoids libm's `floor`: inside the
    /// grid the scaled coordinate is non-negative, where truncation equals `floor`, so this
    /// agrees with [`CellLocator::world_to_cell_signed`].
    #[inline]
    pub fn world_to_cell(&self, p: Point2<f64>) -> Option<Cell> {
        let c = (p.x - self.origin.x) * self.inv_resolution;
        let r = (p.y - self.origin.y) * self.inv_resolution;
        // Written so NaN fails every comparison.
        if c >= 0.0 && r >= 0.0 && c < self.cols && r < self.rows {
            Some(Cell::new(r as usize, c as usize))
        } else {
            None
        }
    }
}

/// An inclusive rectangle of cells, for tracking where maps changed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct CellBox {
    /// First row.
    pub row_min: usize,
    /// Last row (inclusive).
    pub row_max: usize,
    /// First column.
    pub col_min: usize,
    /// Last column (inclusive).
    pub col_max: usize,
}

impl CellBox {
    /// The box holding one cell.
    pub fn of(cell: Cell) -> Self {
        Self {
            row_min: cell.row,
            row_max: cell.row,
            col_min: cell.col,
            col_max: cell.col,
        }
    }

    /// Grows the box to hold `cell`.
    pub fn include(&mut self, cell: Cell) {
        self.row_min = self.row_min.min(cell.row);
        self.row_max = self.row_max.max(cell.row);
        self.col_min = self.col_min.min(cell.col);
        self.col_max = self.col_max.max(cell.col);
    }

    /// Grows `slot` (None = empty) to hold `cell`.
    pub fn include_opt(slot: &mut Option<CellBox>, cell: Cell) {
        match slot {
            Some(b) => b.include(cell),
            None => *slot = Some(CellBox::of(cell)),
        }
    }

    /// The smallest box holding both.
    pub fn union(&self, other: &CellBox) -> CellBox {
        CellBox {
            row_min: self.row_min.min(other.row_min),
            row_max: self.row_max.max(other.row_max),
            col_min: self.col_min.min(other.col_min),
            col_max: self.col_max.max(other.col_max),
        }
    }

    /// Whether the box holds `cell`.
    pub fn contains(&self, cell: Cell) -> bool {
        (self.row_min..=self.row_max).contains(&cell.row)
            && (self.col_min..=self.col_max).contains(&cell.col)
    }

    /// Rows spanned.
    pub fn height(&self) -> usize {
        self.row_max - self.row_min + 1
    }

    /// Columns spanned.
    pub fn width(&self) -> usize {
        self.col_max - self.col_min + 1
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn centered_grid_puts_the_center_in_the_middle() {
        let g = GridSpec::centered(Point2::new(1.0, -2.0), 24.0, 0.05).unwrap();
        assert_eq!((g.rows, g.cols), (480, 480));
        assert!((g.origin - Point2::new(-11.0, -14.0)).norm() < 1e-9);
        // The centre sits on the corner between cells 239 and 240.
        assert_eq!(
            g.world_to_cell(Point2::new(1.01, -1.99)),
            Some(Cell::new(240, 240))
        );
        assert_eq!(
            g.world_to_cell(Point2::new(0.99, -2.01)),
            Some(Cell::new(239, 239))
        );
    }

    #[test]
    fn a_disc_is_every_grid_cell_within_its_radius_row_by_row() {
        // Against the plain scan of the whole grid, at a corner (clipped) and inside.
        let g = GridSpec::new(0.5, Point2::new(0.0, 0.0), 7, 9).unwrap();
        for (center, radius) in [
            (Cell::new(0, 0), 2),
            (Cell::new(3, 4), 3),
            (Cell::new(6, 8), 0),
        ] {
            let scan: Vec<Cell> = (0..g.rows)
                .flat_map(|r| (0..g.cols).map(move |c| Cell::new(r, c)))
                .filter(|c| {
                    let (dr, dc) = (
                        c.row as i64 - center.row as i64,
                        c.col as i64 - center.col as i64,
                    );
                    dr * dr + dc * dc <= radius * radius
                })
                .collect();
            assert_eq!(g.disc(center, radius).collect::<Vec<_>>(), scan);
        }
        assert_eq!(g.disc(Cell::new(3, 4), 1).count(), 5);
    }

    #[test]
    fn rows_follow_y_and_columns_follow_x() {
        let g = GridSpec::new(0.5, Point2::new(10.0, 20.0), 4, 6).unwrap();
        assert_eq!(
            g.world_to_cell(Point2::new(10.1, 21.2)),
            Some(Cell::new(2, 0))
        );
        assert_eq!(
            g.world_to_cell(Point2::new(12.9, 20.4)),
            Some(Cell::new(0, 5))
        );
        assert_eq!(g.world_to_cell(Point2::new(13.0, 20.4)), None);
        assert_eq!(g.world_to_cell(Point2::new(9.99, 20.4)), None);
        assert_eq!(g.world_to_cell(Point2::new(f64::NAN, 20.4)), None);
        assert_eq!(g.cell_center(Cell::new(1, 2)), Point2::new(11.25, 20.75));
        assert_eq!(g.index(Cell::new(1, 2)), 8);
        assert_eq!(g.cell_of(8), Cell::new(1, 2));
    }

    #[test]
    fn bad_grids_are_refused() {
        assert!(GridSpec::new(0.0, Point2::origin(), 1, 1).is_err());
        assert!(GridSpec::new(0.05, Point2::origin(), 0, 1).is_err());
        assert!(GridSpec::new(0.05, Point2::new(f64::NAN, 0.0), 1, 1).is_err());
        assert!(GridSpec::centered(Point2::origin(), -1.0, 0.05).is_err());
        assert!(GridSpec::centered(Point2::origin(), 1e9, 0.05).is_err());
    }

    proptest! {
        #[test]
        fn world_to_cell_inverts_cell_center(
            res in 0.01f64..0.5,
            ox in -100.0f64..100.0,
            oy in -100.0f64..100.0,
            rows in 1usize..2000,
            cols in 1usize..2000,
            fr in 0.0f64..1.0,
            fc in 0.0f64..1.0,
        ) {
            let g = GridSpec::new(res, Point2::new(ox, oy), rows, cols).unwrap();
            let cell = Cell::new(((rows as f64 * fr) as usize).min(rows - 1), ((cols as f64 * fc) as usize).min(cols - 1));
            prop_assert_eq!(g.world_to_cell(g.cell_center(cell)), Some(cell));
        }

        #[test]
        fn bounded_and_signed_conversions_agree(
            x in -30.0f64..30.0,
            y in -30.0f64..30.0,
            res in 0.01f64..0.5,
        ) {
            let g = GridSpec::centered(Point2::new(0.3, -0.2), 40.0, res).unwrap();
            let p = Point2::new(x, y);
            let (r, c) = g.world_to_cell_signed(p);
            prop_assert_eq!(r, ((y - g.origin.y) * (1.0 / res)).floor() as i64);
            prop_assert_eq!(c, ((x - g.origin.x) * (1.0 / res)).floor() as i64);
            let bounded = g.world_to_cell(p);
            if g.contains_signed(r, c) {
                prop_assert_eq!(bounded, Some(Cell::new(r as usize, c as usize)));
            } else {
                prop_assert_eq!(bounded, None);
            }
        }

        #[test]
        fn a_point_lies_within_half_a_cell_of_its_cell_center(
            res in 0.01f64..0.5,
            x in -20.0f64..20.0,
            y in -20.0f64..20.0,
        ) {
            let g = GridSpec::centered(Point2::origin(), 48.0, res).unwrap();
            let cell = g.world_to_cell(Point2::new(x, y)).unwrap();
            let c = g.cell_center(cell);
            prop_assert!((c.x - x).abs() <= res / 2.0 + 1e-9);
            prop_assert!((c.y - y).abs() <= res / 2.0 + 1e-9);
        }
    }
}
