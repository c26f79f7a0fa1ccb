//! gamap: zero-shot object-goal navigation with Geometric-part and Affordance Maps (GAMap).
//!
//! One step of an episode: the environment gives an [`Observation`] (RGB, depth, pose,
//! intrinsics); perception scores it against the target's attributes; the scores are projected
//! through depth onto the GAMap; the policy picks the frontier with the highest GA score and the
//! planner moves toward it with the fast marching method.
//!
//! The layers are crates (`crates/`, `docs/architecture.md`'s crate table), each depending only
//! on those below it; this library is their one face, every layer under its module name:
//! - [`task`], [`geometry`], [`rng`], [`observation`], [`text`], [`cache_dir`], [`http`]
//!   (`gamap-task`): the task's vocabulary, used by every layer.
//! - [`sim`] (`gamap-sim`): the built-in simulator (houses, scene files, renderers,
//!   navigability, episodes).
//! - [`attributes`], [`models`], [`perception`] (`gamap-perception`): the target's attribute
//!   lists, the model registry, CLIP and the scorers.
//! - [`mapping`], [`planning`], [`config`], [`agent`] (`gamap-agent`): the agent's maps and
//!   frontiers, the fast marching method and planner, the run config, the agent.
//! - [`eval`] (`gamap-eval`): the episode loop, failure types, result folders, summaries, sweeps.
//! - [`viz`] (`gamap-viz`): Rerun recordings and map pictures.
//! - [`ui`] (`gamap-ui`): the interactive panel (`gamap ui`).

pub use gamap_agent::{agent, config, mapping, planning};
pub use gamap_eval as eval;
pub use gamap_perception::{attributes, models, perception};
pub use gamap_sim as sim;
pub use gamap_task::{cache_dir, geometry, http, observation, rng, task, text};
pub use gamap_ui as ui;
pub use gamap_viz as viz;

#[cfg(test)]
mod fuzz;

pub use observation::{Action, Observation};
