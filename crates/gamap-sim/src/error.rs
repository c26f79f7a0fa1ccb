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
        "episode '{episode}' starts at ({x:.2}, {y:.2}, {z:.2}), which is not on the navigable floor of scene {scene}{}; check that the episode belongs to this scene, or fix its start position",
        off_note(.off_m)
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
        /// How far the nearest navigable point is, when one is within 50 m.
        off_m: Option<f64>,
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

/// The clause that says how far off a refused start is.
fn off_note(off_m: &Option<f64>) -> String {
    match off_m {
        Some(d) if *d > 0.0 => format!(
            " (the nearest navigable point is {d:.2} m away; a scene file's start must project onto its navmesh within 2 m across and 4 m up or down, as habitat's)"
        ),
        _ => String::new(),
    }
}
