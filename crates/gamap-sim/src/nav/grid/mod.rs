//! The built-in houses' navigability: a cylindrical agent on an exact grid, geodesic distances
//! and goal view points.
//!
//! This is the simulator's PRIVILEGED ground truth (collision, metrics, episode generation);
//! the agent never sees it.
//!
//! - [`NavGrid`]: exact disc-vs-footprint tests ([`NavGrid::is_navigable`],
//!   [`NavGrid::move_is_free`]) plus a cell grid of the largest connected free component.
//! - [`DistanceField`] / [`NavGrid::geodesic_distance`]: geodesic distances (see
//!   [`geodesic`] for the method and its error bound).
//! - [`ray_cast`]: exact first-hit ray casting for visibility.
//! - [`view_points`]: navigable positions near an object that see it.
//!
//! Blocking geometry: every primitive whose world z-extent overlaps
//! `(floor_clearance, agent_height)` blocks with its footprint inside that band (see
//! [`footprint`] for the exact / conservative choice per shape). Floors (top at z = 0), rugs
//! and anything above the agent (ceilings, lintels) do not block.

pub mod footprint;
pub mod geodesic;
mod lattice;
pub mod raycast;
mod viewpoints;

#[cfg(test)]
mod tests;

pub use footprint::Footprint;
pub use geodesic::DistanceField;
pub use lattice::{NavError, NavGrid};
pub use raycast::{RayCaster, RayHit, ray_cast};
pub use viewpoints::{ViewPointParams, view_points};

/// The agent's body and the grid's cell size are settings the agent shares: they live with the
/// task's vocabulary.
pub use gamap_task::task::embodiment::NavParams;
