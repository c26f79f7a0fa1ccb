//! What a world is made of, from each source: the built-in houses' labelled primitives
//! ([`primitive`]), triangle meshes ([`mesh`]: what a scene file gives and what an exported house
//! becomes), and the scene files on disk ([`file`]: HM3D folders, any glTF / GLB).

pub mod file;
pub mod mesh;
pub mod primitive;

use std::path::{Path, PathBuf};

pub use mesh::{MeshScene, UpAxis};
pub use primitive::{Instance, InstanceId, Material, PartKind, Primitive, Scene, Shape, Texture};

/// Where an episode set's scenes come from.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub enum SceneSource {
    /// Built-in houses: scene ids `gamap/house-<seed>`.
    #[default]
    BuiltIn,
    /// Scene files under a folder (`--scenes-dir`): a scene id is a path below it, with
    /// habitat's `data/scene_datasets/` prefix dropped.
    Files {
        /// The scenes folder.
        dir: PathBuf,
        /// The files' up axis; `None` decides per file (HM3D-named files Z-up, others Y-up).
        up: Option<UpAxis>,
    },
}

impl SceneSource {
    /// Scene files under `dir`.
    pub fn files(dir: &Path, up: Option<UpAxis>) -> SceneSource {
        SceneSource::Files {
            dir: dir.to_path_buf(),
            up,
        }
    }
}
