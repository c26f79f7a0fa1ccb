//! gamap's task vocabulary, which every other layer uses and which uses none of them: object
//! categories and the one parser of named choices (`task`), Habitat's ObjectNav metrics
//! (`task::metrics`), the robot's body, sensor, actions and budget (`task::embodiment`), the
//! labels of the privileged ground truth (`task::truth`), frames, poses and the pinhole camera
//! (`geometry`), seeded random streams (`rng`), the observation and the actions
//! (`observation`), message helpers (`text`), the user cache folder (`cache_dir`) and the one
//! HTTP client builder (`http`).

pub mod cache_dir;
pub mod geometry;
pub mod http;
pub mod observation;
pub mod rng;
pub mod task;
pub mod text;

pub use observation::{Action, Observation};

/// The checkout gamap was built from (the workspace root: `data/`, `models/`, `tests/fixtures/`),
/// where the built-in splits and models are found when the working directory is not the
/// checkout. The crates sit two folders below it.
pub fn checkout_dir() -> &'static std::path::Path {
    let crate_dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    crate_dir
        .parent()
        .and_then(std::path::Path::parent)
        .unwrap_or(crate_dir)
}
