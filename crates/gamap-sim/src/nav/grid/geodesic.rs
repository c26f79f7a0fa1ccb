//! Geodesic distances over the navigable set.
//!
//! Habitat measures on a navmesh; here Dijkstra runs over the main component's cell centres
//! with the 32-neighbourhood of the 7×7 stencil, and an edge exists only when the swept agent
//! disc along it is free (tested exactly against the footprints). So every distance is the
//! length of a real polyline in free space (geodesic >= Euclidean always holds), and the
//! lattice's direction bias is at most 1/cos(9.2°) - 1 ≈ 1.3 % (the widest angular gap between
//! stencil directions is 18.4°), against 8.2 % for 8-neighbours and 2.8 % for 16. FMM would
//! be smoother but is not a polyline, so it can dip below the true distance; any-angle
//! search (Theta*) would need a long line-of-sight test per relaxation.
//!
//! A continuous point joins the lattice through its anchors: nearby navigable cells reachable
//! by a free straight segment, costing the segment's length. A point within
//! [`DIRECT_RADIUS`] of a source with a free straight line to it uses that line instead when
//! shorter, so short distances are exact.

use std::cmp::Reverse;
use std::collections::BinaryHeap;

use nalgebra::Point2;

use super::lattice::{Inner, NavGrid};

/// Sources this close (metres) are also tried by a direct straight move.
pub const DIRECT_RADIUS: f64 = 1.0;

/// Geodesic distances from a set of sources to every navigable cell and any continuous point.
#[derive(Clone, Debug)]
pub struct DistanceField {
    grid: NavGrid,
    cells: Vec<f64>,
    sources: Vec<Point2<f64>>,
}

impl DistanceField {
    /// Geodesic distance from the nearest source to `p`; `None` when `p` is not in the
    /// navigable set or no source is reachable.
    pub fn distance(&self, p: Point2<f64>) -> Option<f64> {
        let inner = &self.grid.inner;
        let anchors = inner.anchors(p);
        if anchors.is_empty() {
            return None;
        }
        let mut best = anchors
            .iter()
            .map(|&(i, off)| off + self.cells[i])
            .fold(f64::INFINITY, f64::min);
        best = best.min(direct(inner, &self.sources, p, best));
        best.is_finite().then_some(best)
    }

    /// Distance per cell (row-major), `f64::INFINITY` where unreachable or not navigable.
    pub fn cell_distances(&self) -> &[f64] {
        &self.cells
    }

    /// The sources that joined the navigable set (the others are ignored).
    pub fn sources(&self) -> &[Point2<f64>] {
        &self.sources
    }
}

/// The shortest free straight move from `p` to a source within [`DIRECT_RADIUS`] that beats
/// `bound`, or infinity.
fn direct(inner: &Inner, sources: &[Point2<f64>], p: Point2<f64>, bound: f64) -> f64 {
    let limit = bound.min(DIRECT_RADIUS);
    let mut near: Vec<(f64, Point2<f64>)> = sources
        .iter()
        .map(|s| ((s - p).norm(), *s))
        .filter(|(d, _)| *d < limit)
        .collect();
    near.sort_by(|a, b| a.0.total_cmp(&b.0));
    near.into_iter()
        .find(|(_, s)| inner.move_is_free(p, *s))
        .map_or(f64::INFINITY, |(d, _)| d)
}

#[derive(Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
struct Key(u64);

impl Key {
    /// Non-negative floats order like their bit patterns.
    fn of(d: f64) -> Key {
        Key(d.to_bits())
    }
}

/// Runs Dijkstra from seeded cells; `visit(cell, dist)` is called as each cell is settled and
/// returns false to stop early.
fn dijkstra(
    inner: &Inner,
    seeds: &[(usize, f64)],
    dist: &mut [f64],
    mut visit: impl FnMut(usize, f64) -> bool,
) {
    let mut heap = BinaryHeap::new();
    for &(i, d) in seeds {
        if d < dist[i] {
            dist[i] = d;
            heap.push(Reverse((Key::of(d), i)));
        }
    }
    while let Some(Reverse((key, u))) = heap.pop() {
        let d = f64::from_bits(key.0);
        if d > dist[u] {
            continue;
        }
        if !visit(u, d) {
            return;
        }
        let mut bits = inner.edges[u];
        while bits != 0 {
            let k = bits.trailing_zeros() as usize;
            bits &= bits - 1;
            let v = (u as isize + inner.step_offset[k]) as usize;
            let nd = d + inner.step_len[k];
            if nd < dist[v] {
                dist[v] = nd;
                heap.push(Reverse((Key::of(nd), v)));
            }
        }
    }
}

impl NavGrid {
    /// Multi-source geodesic field over the main component. Sources that are not in the
    /// navigable set are ignored.
    pub fn distance_field(&self, sources: &[Point2<f64>]) -> DistanceField {
        let inner = &self.inner;
        let mut seeds = Vec::new();
        let mut kept = Vec::new();
        for &s in sources {
            let a = inner.anchors(s);
            if !a.is_empty() {
                seeds.extend(a);
                kept.push(s);
            }
        }
        let mut cells = vec![f64::INFINITY; inner.rows * inner.cols];
        dijkstra(inner, &seeds, &mut cells, |_, _| true);
        DistanceField {
            grid: self.clone(),
            cells,
            sources: kept,
        }
    }

    /// Geodesic distance between two points; `None` if either is off the navigable set or
    /// they are not connected. Equal to `distance_field(&[b]).distance(a)`, but stops the
    /// search as soon as the answer is settled.
    pub fn geodesic_distance(&self, a: Point2<f64>, b: Point2<f64>) -> Option<f64> {
        let inner = &self.inner;
        let from_a = inner.anchors(a);
        let from_b = inner.anchors(b);
        if from_a.is_empty() || from_b.is_empty() {
            return None;
        }
        let n = inner.rows * inner.cols;
        let mut target_off = vec![f64::INFINITY; n];
        for &(i, off) in &from_a {
            target_off[i] = target_off[i].min(off);
        }
        let mut best = f64::INFINITY;
        let mut dist = vec![f64::INFINITY; n];
        dijkstra(inner, &from_b, &mut dist, |u, d| {
            if d >= best {
                return false;
            }
            best = best.min(d + target_off[u]);
            true
        });
        best = best.min(direct(inner, &[b], a, best));
        best.is_finite().then_some(best)
    }
}
