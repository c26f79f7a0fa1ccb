//! Scene files on disk: HM3D v0.2 scene folders and any glTF 2.0 / GLB file, read into a
//! [`MeshScene`] (the exporter that writes a built-in house as such a folder is [`crate::export`]).
//!
//! An HM3D scene is `<id>.basis.glb` (Basis textures, the `habitat` archive) or `<id>.glb`
//! (JPEG textures, the `glb` archive), with `<id>.semantic.glb` (texture-coded instances)
//! and `<id>.semantic.txt` (`id,RRGGBB,"name",region` per instance) beside it.

mod gltf_read;
mod semantic_txt;

use std::path::{Path, PathBuf};

pub use gltf_read::{read_gltf, read_gltf_bytes};
pub use semantic_txt::{SemanticEntry, format_semantic_txt, parse_semantic_txt};

use crate::scene::mesh::{InstanceSource, MeshScene, UpAxis};

/// Why a scene file could not be read; each message says what to do.
#[derive(Debug, thiserror::Error)]
pub enum SceneFileError {
    /// The file cannot be read.
    #[error("cannot read scene file {path} ({error}); check the path")]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error (not a `source`: the sentence already says it).
        error: std::io::Error,
    },
    /// The bytes are not a usable glTF.
    #[error("{path} is not a usable glTF 2.0 / GLB file: {message}")]
    Malformed {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// The file needs an extension this reader does not implement.
    #[error(
        "{path} requires the glTF extension {extension}, which gamap cannot read (it reads KHR_texture_basisu, GOOGLE_texture_basis, KHR_materials_unlit); convert the file without it, e.g. with gltf-transform"
    )]
    UnsupportedExtension {
        /// The file.
        path: PathBuf,
        /// The extension's name.
        extension: String,
    },
    /// A buffer or image the file points at is missing or unreadable.
    #[error("{path}: {what} cannot be loaded ({message}); keep the files the glTF names beside it")]
    MissingResource {
        /// The glTF file.
        path: PathBuf,
        /// Which resource ("buffer 0", "image 3 (textures/wall.jpg)").
        what: String,
        /// Why.
        message: String,
    },
    /// A semantic mesh without its annotation table, or a malformed table.
    #[error("{path}: {message}")]
    Semantic {
        /// The file concerned.
        path: PathBuf,
        /// What is wrong and what to do.
        message: String,
    },
    /// An episode's scene is not under the scenes folder.
    #[error(
        "scene '{scene_id}' of the episodes is not under --scenes-dir {dir} (looked for {tried}); point --scenes-dir at the folder that holds the scene datasets (HM3D: the folder with hm3d/ or hm3d_v0.2/ in it)"
    )]
    SceneNotFound {
        /// The episode's `scene_id`.
        scene_id: String,
        /// The scenes folder.
        dir: PathBuf,
        /// The path tried.
        tried: PathBuf,
    },
}

/// The file of an episode's `scene_id` under `scenes_dir`. Habitat's ids are relative to
/// `data/scene_datasets/` (some files carry that prefix, which is dropped).
pub fn resolve_scene(scenes_dir: &Path, scene_id: &str) -> Result<PathBuf, SceneFileError> {
    let relative = scene_id
        .trim_start_matches("./")
        .trim_start_matches("data/scene_datasets/");
    let path = scenes_dir.join(relative);
    if path.is_file() {
        Ok(path)
    } else {
        Err(SceneFileError::SceneNotFound {
            scene_id: scene_id.to_string(),
            dir: scenes_dir.to_path_buf(),
            tried: path,
        })
    }
}

/// How to read a scene file.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ReadOptions {
    /// The file's up axis; `None` = HM3D's Z up for files named like HM3D scenes
    /// (`*.basis.glb`, or a `.glb` with a `.semantic.txt` beside it), glTF's Y up otherwise.
    pub up: Option<UpAxis>,
}

/// The stem an HM3D scene's files share: `TEEsavR23oF` for `TEEsavR23oF.basis.glb`.
fn scene_stem(path: &Path) -> String {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    for suffix in [".basis.glb", ".semantic.glb", ".glb", ".gltf"] {
        if let Some(stem) = name.strip_suffix(suffix) {
            return stem.to_string();
        }
    }
    name
}

/// The semantic files of an HM3D scene file, `(semantic.glb, semantic.txt)`, beside it.
fn semantic_paths(path: &Path) -> (PathBuf, PathBuf) {
    let dir = path.parent().unwrap_or(Path::new(""));
    let stem = scene_stem(path);
    (
        dir.join(format!("{stem}.semantic.glb")),
        dir.join(format!("{stem}.semantic.txt")),
    )
}

/// Reads a scene: the render mesh from `path` and, where `<stem>.semantic.glb` lies beside
/// it, HM3D's semantic mesh and table (both or neither: a semantic mesh without its table
/// is refused). A file without annotations gets one instance per glTF node with a mesh,
/// named after the node.
pub fn load_scene(path: &Path, options: ReadOptions) -> Result<MeshScene, SceneFileError> {
    let (semantic_glb, semantic_txt) = semantic_paths(path);
    let hm3d_like = path.to_string_lossy().ends_with(".basis.glb") || semantic_txt.exists();
    let up = options
        .up
        .unwrap_or(if hm3d_like { UpAxis::Z } else { UpAxis::Y });
    let render = read_gltf(path, up)?;
    let name = scene_stem(path);
    let scene = if semantic_glb.exists() {
        if !semantic_txt.exists() {
            return Err(SceneFileError::Semantic {
                path: semantic_glb,
                message: format!(
                    "has no annotation table beside it: put {} next to it (HM3D's semantic-annots archive has both)",
                    semantic_txt.display()
                ),
            });
        }
        let text = std::fs::read_to_string(&semantic_txt).map_err(|error| SceneFileError::Io {
            path: semantic_txt.clone(),
            error,
        })?;
        let entries = parse_semantic_txt(&text).map_err(|message| SceneFileError::Semantic {
            path: semantic_txt.clone(),
            message,
        })?;
        let semantic = read_gltf(&semantic_glb, up)?;
        let colours = entries.iter().map(|e| (e.colour, e.id)).collect();
        MeshScene {
            name,
            render: render.mesh,
            instances: InstanceSource::SemanticMesh {
                mesh: semantic.mesh,
                colours,
            },
            objects: entries.iter().map(SemanticEntry::object).collect(),
        }
    } else {
        MeshScene {
            name,
            render: render.mesh,
            instances: InstanceSource::Triangles(render.node_of_triangle),
            objects: render.node_objects,
        }
    };
    scene
        .validate()
        .map_err(|message| SceneFileError::Malformed {
            path: path.to_path_buf(),
            message,
        })?;
    Ok(scene)
}
