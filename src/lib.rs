//! gamap: zero-shot object-goal navigation with Geometric-part and Affordance Maps (GAMap).
//!
//! One step of an episode: the environment gives an [`Observation`] (RGB, depth, pose,
//! intrinsics); perception scores it against the target's attributes; the scores are projected
//! through depth onto the GAMap; the policy picks the frontier with the highest GA score and the
//! planner moves toward it with the fast marching method.
//!
//! Modules:
//! - [`geometry`]: frames, poses, the pinhole camera.
//! - [`mapping`]: the agent's obstacle, explored and GAMap grids, and frontiers.
//! - [`sim`]: the built-in simulator (houses, renderer, navigability, episodes).
//! - [`planning`]: the fast marching method and the planner that picks each action.
//! - [`task`]: the task's vocabulary (categories, Habitat's ObjectNav metrics), used by every layer.
//! - [`eval`]: failure types, the evaluation harness, summaries and sweeps.
//! - [`attributes`]: the target's attribute lists (curated, or from an LLM with a cache).
//! - [`models`]: the model registry and `gamap models fetch`.
//! - [`ui`]: the interactive panel (`gamap ui`).

pub mod agent;
pub mod attributes;
pub mod cache_dir;
pub mod config;
pub mod eval;
pub mod geometry;
pub mod http;
pub mod mapping;
pub mod models;
pub mod observation;
pub mod perception;
pub mod planning;
pub mod rng;
pub mod sim;
pub mod task;
pub mod text;
pub mod ui;
pub mod viz;

#[cfg(test)]
mod fuzz;
#[cfg(test)]
mod import_rules;

pub use observation::{Action, Observation};
