//! The built-in ObjectNav simulator: procedural houses of part-labelled furniture, a CPU RGB-D
//! renderer, Habitat's agent and actions, navigability and geodesic distances, episodes.
//!
//! The agent-facing side is [`env::Simulator`]: `reset`/`step` return an [`gamap_task::Observation`]
//! holding only what a robot has. Ground truth lives behind [`env::Privileged`], used by metrics,
//! episode generation and components that say *privileged* in their names.
//!
//! One folder per concept, each backend inside its concept, layered one way:
//! [`scene`] (what a world is made of: primitives, meshes, scene files) → [`render`] and
//! [`nav`] (grid and navmesh behind [`nav::Navigability`]) → [`house`] (the generator) →
//! [`episode`] (episode files, splits, generation) → [`world`] (one loaded scene and its cache)
//! → [`env`] (the simulator, its privileged side, the privileged shortest-path agent);
//! [`export`] writes houses as HM3D-shaped files, [`dataset`] renders the model's training views.

pub mod dataset;
pub mod env;
pub mod episode;
mod error;
pub mod export;
pub mod house;
pub mod nav;
pub mod render;
pub mod scene;
pub mod world;

pub use error::SimError;
