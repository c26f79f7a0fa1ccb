//! Frontiers: where explored free space meets the unknown.
//!
//! A frontier cell is explored, not an obstacle, and has an unexplored neighbour inside the grid
//! (4- or 8-adjacent, configurable). Cells beyond the grid edge do not count as unknown: the agent
//! cannot plan there. Frontier cells are grouped 8-connected; small groups are dropped.

use std::collections::VecDeque;

use nalgebra::Point2;
use serde::{Deserialize, Serialize};

use super::grid::{Cell, CellBox, GridSpec};
use gamap_task::task::named_enum;

named_enum! {
    /// Which neighbours count as adjacent.
    Adjacency("adjacency") {
        /// Up, down, left, right (thinner frontiers).
        Four => "four",
        /// Also the diagonals.
        Eight => "eight",
    }
}

// `named_enum!` derives no Default, so it cannot be derived here.
#[allow(clippy::derivable_impls)]
impl Default for Adjacency {
    fn default() -> Self {
        Adjacency::Four
    }
}

/// Frontier detection parameters.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct FrontierParams {
    /// Which unexplored neighbours make an explored free cell a frontier cell.
    pub unknown_adjacency: Adjacency,
    /// Groups with fewer cells than `min_length_m / resolution` (rounded up, at least 1) are
    /// dropped: 0.25 m is 5 cells at 5 cm, the peers' "tiny group" threshold.
    pub min_length_m: f64,
}

impl Default for FrontierParams {
    fn default() -> Self {
        Self {
            unknown_adjacency: Adjacency::Four,
            min_length_m: 0.25,
        }
    }
}

impl FrontierParams {
    /// The smallest group kept, in cells, on a grid of `resolution` metres.
    pub fn min_cells(&self, resolution: f64) -> usize {
        let n = (self.min_length_m / resolution - 1e-9).ceil();
        if n.is_finite() && n > 1.0 {
            n as usize
        } else {
            1
        }
    }
}

/// One 8-connected group of frontier cells.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Frontier {
    /// The group's cells, in discovery order.
    pub cells: Vec<Cell>,
    /// Mean of the cell centres (may lie off the frontier for curved groups).
    pub centroid: Point2<f64>,
    /// The group's cell nearest to the centroid: a goal that lies on the frontier.
    pub goal_cell: Cell,
    /// Centre of `goal_cell`.
    pub goal: Point2<f64>,
}

impl Frontier {
    /// Number of cells.
    pub fn len(&self) -> usize {
        self.cells.len()
    }

    /// Never true for a detected frontier.
    pub fn is_empty(&self) -> bool {
        self.cells.is_empty()
    }
}

use super::grid::{NEIGHBOURS_4 as N4, NEIGHBOURS_8 as N8};

/// Whether `cell` is a frontier cell of the row-major `explored` / `obstacle` masks.
pub fn is_frontier_cell(
    grid: &GridSpec,
    explored: &[bool],
    obstacle: &[bool],
    cell: Cell,
    adjacency: Adjacency,
) -> bool {
    let idx = grid.index(cell);
    if !explored[idx] || obstacle[idx] {
        return false;
    }
    let nbrs: &[(i64, i64)] = match adjacency {
        Adjacency::Four => &N4,
        Adjacency::Eight => &N8,
    };
    nbrs.iter().any(|&(dr, dc)| {
        let (r, c) = (cell.row as i64 + dr, cell.col as i64 + dc);
        grid.contains_signed(r, c) && !explored[r as usize * grid.cols + c as usize]
    })
}

/// Frontier groups of the masks, searched only inside `explored_box` (explored cells lie
/// nowhere else); masks shorter than the grid give no frontiers. Groups come in row-major
/// order of their first cell.
pub fn detect_frontiers(
    grid: &GridSpec,
    explored: &[bool],
    obstacle: &[bool],
    explored_box: Option<CellBox>,
    params: &FrontierParams,
) -> Vec<Frontier> {
    let Some(b) = explored_box else {
        return Vec::new();
    };
    if explored.len() != grid.len()
        || obstacle.len() != grid.len()
        || b.row_max >= grid.rows
        || b.col_max >= grid.cols
    {
        return Vec::new();
    }
    let (h, w) = (b.height(), b.width());
    let local = |cell: Cell| (cell.row - b.row_min) * w + (cell.col - b.col_min);
    let mut front = vec![false; h * w];
    for r in b.row_min..=b.row_max {
        for c in b.col_min..=b.col_max {
            let cell = Cell::new(r, c);
            if is_frontier_cell(grid, explored, obstacle, cell, params.unknown_adjacency) {
                front[local(cell)] = true;
            }
        }
    }
    let min_cells = params.min_cells(grid.resolution);
    let mut out = Vec::new();
    let mut queue = VecDeque::new();
    for start in 0..h * w {
        if !front[start] {
            continue;
        }
        front[start] = false;
        queue.push_back(Cell::new(b.row_min + start / w, b.col_min + start % w));
        let mut cells = Vec::new();
        while let Some(cell) = queue.pop_front() {
            cells.push(cell);
            for (dr, dc) in N8 {
                let (r, c) = (cell.row as i64 + dr, cell.col as i64 + dc);
                if r < b.row_min as i64
                    || c < b.col_min as i64
                    || r > b.row_max as i64
                    || c > b.col_max as i64
                {
                    continue;
                }
                let n = Cell::new(r as usize, c as usize);
                let li = local(n);
                if front[li] {
                    front[li] = false;
                    queue.push_back(n);
                }
            }
        }
        if cells.len() < min_cells {
            continue;
        }
        let sum = cells.iter().fold(nalgebra::Vector2::zeros(), |acc, &c| {
            acc + grid.cell_center(c).coords
        });
        let centroid = Point2::from(sum / cells.len() as f64);
        let goal_cell = *cells
            .iter()
            .min_by(|a, b| {
                let da = (grid.cell_center(**a) - centroid).norm_squared();
                let db = (grid.cell_center(**b) - centroid).norm_squared();
                da.total_cmp(&db)
            })
            .expect("a group holds at least its seed cell");
        out.push(Frontier {
            cells,
            centroid,
            goal_cell,
            goal: grid.cell_center(goal_cell),
        });
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn grid(rows: usize, cols: usize) -> GridSpec {
        GridSpec::new(0.05, Point2::origin(), rows, cols).unwrap()
    }

    fn bbox_of(g: &GridSpec, explored: &[bool]) -> Option<CellBox> {
        let mut b = None;
        for (i, &e) in explored.iter().enumerate() {
            if e {
                CellBox::include_opt(&mut b, g.cell_of(i));
            }
        }
        b
    }

    #[test]
    fn explored_square_has_one_ring_frontier_with_goal_on_it() {
        // 20×20 grid, explored rows/cols 5..=14: the frontier is the square's border ring.
        let g = grid(20, 20);
        let mut explored = vec![false; 400];
        for r in 5..=14 {
            for c in 5..=14 {
                explored[r * 20 + c] = true;
            }
        }
        let obstacle = vec![false; 400];
        let f = detect_frontiers(
            &g,
            &explored,
            &obstacle,
            bbox_of(&g, &explored),
            &FrontierParams::default(),
        );
        assert_eq!(f.len(), 1);
        assert_eq!(f[0].len(), 36); // 4·10 − 4 corners counted once
        // Centroid is the square's centre; the goal is one of the ring cells nearest to it.
        let centre = g.cell_center_signed(5, 5)
            + (g.cell_center_signed(14, 14) - g.cell_center_signed(5, 5)) / 2.0;
        assert!((f[0].centroid - centre).norm() < 1e-9);
        assert!(f[0].cells.contains(&f[0].goal_cell));
        let gc = f[0].goal_cell;
        let mid = [9, 10];
        assert!(
            (mid.contains(&gc.row) && [5, 14].contains(&gc.col))
                || (mid.contains(&gc.col) && [5, 14].contains(&gc.row)),
            "{gc:?}"
        );
    }

    #[test]
    fn walls_are_not_frontiers_and_small_groups_are_dropped() {
        // Explored strip rows 0..=9, cols 0..=9; unknown beyond col 9. Column 9 is a wall except
        // rows 2..=3 (a 2-cell gap) and rows 6..=9 are free: groups of 2 and 4 cells.
        let g = grid(10, 20);
        let mut explored = vec![false; 200];
        let mut obstacle = vec![false; 200];
        for r in 0..10 {
            for c in 0..10 {
                explored[r * 20 + c] = true;
            }
            if !(2..=3).contains(&r) && r < 6 {
                obstacle[r * 20 + 9] = true;
            }
        }
        let bb = bbox_of(&g, &explored);
        let mut p = FrontierParams {
            min_length_m: 0.05,
            ..Default::default()
        };
        let all = detect_frontiers(&g, &explored, &obstacle, bb, &p);
        let sizes: Vec<usize> = all.iter().map(Frontier::len).collect();
        assert_eq!(sizes, vec![2, 4]);
        assert!(all.iter().flat_map(|f| &f.cells).all(|c| c.col == 9));
        p.min_length_m = 0.15; // 3 cells
        let big = detect_frontiers(&g, &explored, &obstacle, bb, &p);
        assert_eq!(big.len(), 1);
        assert_eq!(big[0].len(), 4);
    }

    #[test]
    fn min_cells_rounds_metres_up_to_whole_cells() {
        let p = FrontierParams::default();
        assert_eq!(p.min_cells(0.05), 5);
        assert_eq!(p.min_cells(0.1), 3);
        let zero = FrontierParams {
            min_length_m: 0.0,
            ..Default::default()
        };
        assert_eq!(zero.min_cells(0.05), 1);
    }

    #[test]
    fn grid_edge_is_not_unknown() {
        let g = grid(5, 5);
        let explored = vec![true; 25];
        let obstacle = vec![false; 25];
        let f = detect_frontiers(
            &g,
            &explored,
            &obstacle,
            bbox_of(&g, &explored),
            &FrontierParams::default(),
        );
        assert!(f.is_empty());
    }

    proptest! {
        #[test]
        fn frontiers_are_exactly_the_explored_free_cells_bordering_unknown(
            seed_cells in proptest::collection::vec((0usize..24, 0usize..24, 0u8..4), 1..200),
            eight in any::<bool>(),
        ) {
            let g = grid(24, 24);
            let mut explored = vec![false; 576];
            let mut obstacle = vec![false; 576];
            // Random blobs: each seed explores a 3×3 block; kind 0 also drops an obstacle.
            for &(r, c, kind) in &seed_cells {
                for dr in 0..3 {
                    for dc in 0..3 {
                        let (rr, cc) = (r + dr, c + dc);
                        if rr < 24 && cc < 24 {
                            explored[rr * 24 + cc] = true;
                        }
                    }
                }
                if kind == 0 {
                    obstacle[r * 24 + c] = true;
                }
            }
            let adjacency = if eight { Adjacency::Eight } else { Adjacency::Four };
            let p = FrontierParams { unknown_adjacency: adjacency, min_length_m: 0.0 };
            let found = detect_frontiers(&g, &explored, &obstacle, bbox_of(&g, &explored), &p);
            let mut got: Vec<Cell> = found.iter().flat_map(|f| f.cells.iter().copied()).collect();
            got.sort();
            // Brute force over the whole grid, written independently of is_frontier_cell.
            let nbrs: Vec<(i64, i64)> = if eight { N8.to_vec() } else { N4.to_vec() };
            let mut want = Vec::new();
            for r in 0..24i64 {
                for c in 0..24i64 {
                    let i = (r * 24 + c) as usize;
                    if !explored[i] || obstacle[i] { continue; }
                    let border = nbrs.iter().any(|&(dr, dc)| {
                        let (rr, cc) = (r + dr, c + dc);
                        (0..24).contains(&rr) && (0..24).contains(&cc) && !explored[(rr * 24 + cc) as usize]
                    });
                    if border { want.push(Cell::new(r as usize, c as usize)); }
                }
            }
            prop_assert_eq!(&got, &want);
            for f in &found {
                prop_assert!(f.cells.contains(&f.goal_cell));
                // Distinct groups are not 8-adjacent to each other.
                for other in &found {
                    if std::ptr::eq(f, other) { continue; }
                    for a in &f.cells {
                        for b in &other.cells {
                            let adj = a.row.abs_diff(b.row) <= 1 && a.col.abs_diff(b.col) <= 1;
                            prop_assert!(!adj);
                        }
                    }
                }
            }
            // With a size threshold, only groups at least that large survive.
            let p3 = FrontierParams { unknown_adjacency: adjacency, min_length_m: 0.15 };
            let big = detect_frontiers(&g, &explored, &obstacle, bbox_of(&g, &explored), &p3);
            let want_big: Vec<usize> = found.iter().map(Frontier::len).filter(|&n| n >= 3).collect();
            prop_assert_eq!(big.iter().map(Frontier::len).collect::<Vec<_>>(), want_big);
        }
    }
}
