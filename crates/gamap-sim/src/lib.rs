//! The built-in ObjectNav simulator: procedural houses of part-labelled furniture, a CPU RGB-D
//! renderer, Habitat's agent and actions, navigability and geodesic distances, episodes.
//!
//! The agent-facing side is [`env::Simulator`]: `reset`/`step` return an [`gamap_task::Observation`]
//! holding only what a robot has. Ground truth lives behind [`env::Privileged`], used by metrics,
//! episode generation and components that say *privileged* in their names.

pub mod dataset;
pub mod env;
pub mod episode;
pub mod generate;
pub mod house;
pub mod map_image;
pub mod mesh_scene;
pub mod nav;
pub mod navmesh;
pub mod render;
pub mod scene;
pub mod scene_file;
pub mod shortest_path;
pub mod world;
