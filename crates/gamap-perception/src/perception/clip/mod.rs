//! CLIP on ONNX Runtime: a model directory (`model.toml` + ONNX graphs + `tokenizer.json`),
//! loaded once per process and shared by every scorer, episode and thread.

pub mod manifest;
pub mod model;
pub mod tokenizer;

use std::path::PathBuf;

pub use manifest::{
    GradientSection, ImageSection, Int8Section, MANIFEST_FILE, Manifest, TextSection,
};
pub use model::{ClipModel, GradCam, resolve_model_dir};
pub use tokenizer::ClipTokenizer;

use crate::perception::preprocess::PreprocessError;
use crate::perception::runtime::RuntimeError;

/// Why a model cannot be loaded or run. Every message is one sentence that says what to do.
#[derive(Debug, Clone, thiserror::Error)]
pub enum ModelError {
    /// ONNX Runtime is missing or unusable.
    #[error(transparent)]
    Runtime(#[from] RuntimeError),
    /// The model spec is neither a model folder nor a downloaded registry model.
    #[error("{0}")]
    Unresolved(String),
    /// A file the model needs is not there.
    #[error(
        "model file {path} is missing: fetch the model with `gamap models fetch {name}` or export it with scripts/clip/ (see its README)"
    )]
    MissingFile {
        /// The missing file.
        path: PathBuf,
        /// The model's name (directory name), for the fetch command.
        name: String,
    },
    /// `model.toml` is unreadable or wrong.
    #[error(
        "{path} is not a valid model manifest: {message}; compare with the format in perception::clip::manifest"
    )]
    Manifest {
        /// The manifest file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A graph's inputs or outputs differ from what `model.toml` says.
    #[error("{path}: {message}; fix model.toml or re-export the model")]
    Mismatch {
        /// The ONNX file.
        path: PathBuf,
        /// Expected and actual names or shapes.
        message: String,
    },
    /// The tokenizer file is unusable.
    #[error(
        "tokenizer {path} cannot be used: {message}; re-create it with scripts/clip/make_tokenizer.py"
    )]
    Tokenizer {
        /// The tokenizer file.
        path: PathBuf,
        /// What failed.
        message: String,
    },
    /// ONNX Runtime refused a graph or a run.
    #[error("ONNX Runtime failed on {path}: {message}")]
    Onnx {
        /// The ONNX file.
        path: PathBuf,
        /// The runtime's message.
        message: String,
    },
    /// An image could not be preprocessed.
    #[error(transparent)]
    Preprocess(#[from] PreprocessError),
    /// The model has no gradient graph but the gradient scorer was asked for.
    #[error(
        "model {name} has no [gradient] section in its model.toml, so it cannot run the gradient scorer: use scorer = \"patch\" or a model exported with a gradient graph"
    )]
    NoGradient {
        /// The model's name.
        name: String,
    },
    /// int8 encoders were asked for but the model has none.
    #[error(
        "model {name} has no [int8] section in its model.toml: use precision = \"fp32\" or export it with scripts/clip/export_clip.py --int8"
    )]
    NoInt8 {
        /// The model's name.
        name: String,
    },
    /// A request the model cannot serve (empty phrase list, wrong text embedding size).
    #[error("{0}")]
    BadRequest(String),
}
