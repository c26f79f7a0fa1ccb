//! Why the simulator refused a request: one sentence each, saying what to do.

/// Why the simulator refused a request.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// The scene is not a gamap house and no scenes folder was given.
    #[error(
        "scene '{0}' is not a built-in gamap house (expected gamap/house-<seed>); for scene files on disk pass --scenes-dir DIR with the episodes"
    )]
    UnknownScene(String),
    /// A scene file that cannot be found or read.
    #[error(transparent)]
    SceneFile(#[from] crate::scene::file::SceneFileError),
    /// A scene that loaded, but whose navmesh cannot be built.
    #[error("scene '{scene}': {source}")]
    NavMesh {
        /// The scene id.
        scene: String,
        /// Why Recast failed.
        source: crate::nav::navmesh::NavMeshError,
    },
    /// A scene whose load failed for another episode of this process (the cached sentence).
    #[error("{0}")]
    SceneLoad(String),
    /// A start pose the agent cannot stand on.
    #[error(
        "episode '{episode}' starts at ({x:.2}, {y:.2}, {z:.2}), which is not on the navigable floor of scene {scene}; check that the episode belongs to this scene, or fix its start position"
    )]
    NotNavigable {
        /// The episode.
        episode: String,
        /// The scene id.
        scene: String,
        /// World X.
        x: f64,
        /// World Y.
        y: f64,
        /// World Z (the floor height the episode gives).
        z: f64,
    },
    /// A category name the simulator does not know.
    #[error(transparent)]
    Category(#[from] gamap_task::task::UnknownName),
    /// The episode's goals have no view point reachable in this house.
    #[error(
        "episode '{0}' has no reachable view point in its scene; regenerate the split, or check that its goals belong to this scene"
    )]
    Unreachable(String),
    /// `step` before `reset` or after the episode ended.
    #[error(
        "no episode is running: call reset first (an episode ends at STOP or after the step limit)"
    )]
    NotRunning,
}
