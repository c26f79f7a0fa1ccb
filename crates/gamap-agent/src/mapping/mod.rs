//! Agent-side mapping: what GAMap builds from the robot's own observations.
//!
//! - [`grid`]: the shared grid and its single world ↔ cell conversion.
//! - [`maps`]: obstacle, explored and GAMap grids updated from each [`gamap_task::Observation`] and
//!   [`gamap_perception::perception::ScoreImage`] (paper §3.4: back-project depth, keep the per-cell maximum
//!   of each attribute score per frame, fuse over time with max).
//! - [`frontier`]: frontier groups of the explored area.
//! - [`storeys`]: which storey the agent stands on, from its height, and stairs found in depth.
//!
//! Nothing here reads the simulator's ground truth.

pub mod frontier;
pub mod grid;
pub mod maps;
pub mod storeys;

#[cfg(test)]
mod tests;

pub use frontier::{Adjacency, Frontier, FrontierParams, detect_frontiers, is_frontier_cell};
pub use grid::{Cell, CellBox, CellLocator, GridError, GridSpec};
pub use maps::{MapError, MapParams, Maps, TemporalFusion, TracePoint, UpdateReport};
pub use storeys::{HeightMap, StairDirection, StairRegion, StoreyChange, StoreyTracker};
