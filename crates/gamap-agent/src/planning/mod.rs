//! Planning on the agent's own map: the fast marching method and the planner that turns a goal
//! set into a Habitat action (SemExp / L3MVN style).

pub mod fixture;
pub mod fmm;
#[cfg(test)]
mod fmm_reference;
pub mod planner;

pub use fmm::{DistanceField, FmmError, FmmOptions, FmmSolver, Window, distance_field};
pub use planner::{Plan, PlanError, PlanStatus, Planner, PlannerParams, collided};
