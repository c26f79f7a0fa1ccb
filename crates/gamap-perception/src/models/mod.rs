//! Model provisioning: a registry of downloadable ONNX encoders, their cache folders, and the
//! resolution of a model spec (a folder path or a registry name) to a folder.
//!
//! The built-in registry is `models/registry.toml`, compiled in; `GAMAP_MODELS_REGISTRY=FILE`
//! replaces it (to pin digests or add models without rebuilding) and `GAMAP_MODELS_BASE_URL`
//! replaces the scheme and host of every URL (a mirror with the same layout, or a test server).
//! Models go to `$GAMAP_CACHE_DIR/models/NAME`, `$XDG_CACHE_HOME/gamap/models/NAME` or
//! `~/.cache/gamap/models/NAME`. A fetched model whose every file matched a pinned sha256 gets a
//! `.gamap-verified.json` marker; only such a model resolves by name.

pub mod fetch;

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

/// The built-in registry text.
pub const BUILTIN_REGISTRY: &str = include_str!("../../../../models/registry.toml");
/// Environment variable naming a registry file that replaces the built-in one.
pub const REGISTRY_ENV: &str = "GAMAP_MODELS_REGISTRY";
/// Environment variable replacing the scheme and host of registry URLs.
pub const BASE_URL_ENV: &str = "GAMAP_MODELS_BASE_URL";
/// Name of the marker written into a verified model folder.
pub const VERIFIED_MARKER: &str = ".gamap-verified.json";
/// Name of the manifest written into a model folder.
pub const MANIFEST: &str = "model.toml";

/// Why a model cannot be found, fetched or used. Each message says what to do.
#[derive(Debug, thiserror::Error)]
pub enum ModelsError {
    /// Not in the registry.
    #[error(
        "unknown model '{name}': known models are {known} (see `gamap models list`), or give a model folder path"
    )]
    Unknown {
        /// Asked for.
        name: String,
        /// Registry names, comma-separated.
        known: String,
    },
    /// In the registry, not fetched.
    #[error("model '{name}' is not downloaded: run `gamap models fetch {name}`")]
    NotDownloaded {
        /// Model name.
        name: String,
    },
    /// Fetched, but some file has no pinned digest (or the pins changed since).
    #[error(
        "model '{name}' in {dir} is downloaded but not verified ({why}): pin the sha256 digests `gamap models fetch {name}` printed in a registry file named by GAMAP_MODELS_REGISTRY and run the fetch again, or pass the folder path to use it unverified"
    )]
    Unverified {
        /// Model name.
        name: String,
        /// Its folder.
        dir: PathBuf,
        /// Which files lack a matching pin.
        why: String,
    },
    /// A path that is not a folder.
    #[error(
        "model folder {0} does not exist: give an existing folder or a registry name (`gamap models list`)"
    )]
    NoSuchDir(PathBuf),
    /// Nowhere to put models.
    #[error("no cache folder for models: set GAMAP_CACHE_DIR (or HOME), or pass --dir DIR")]
    NoCacheDir,
    /// A registry file that cannot be used.
    #[error("model registry {origin} is not valid: {message}")]
    Registry {
        /// Where it came from.
        origin: String,
        /// What is wrong.
        message: String,
    },
    /// A local file operation failed.
    #[error("cannot {action} {path}: {source}")]
    Io {
        /// What was tried.
        action: &'static str,
        /// On which file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// The server is out of reach.
    #[error(
        "cannot reach {url} ({cause}): check the network, or set GAMAP_MODELS_BASE_URL to a mirror"
    )]
    Unreachable {
        /// The file's URL.
        url: String,
        /// The innermost cause.
        cause: String,
    },
    /// An HTTP error status.
    #[error(
        "downloading {url} failed with HTTP {status}: check the registry URL or GAMAP_MODELS_BASE_URL"
    )]
    Http {
        /// The file's URL.
        url: String,
        /// Status code.
        status: u16,
    },
    /// The transfer stopped part-way; the `.part` file is kept.
    #[error(
        "the download of {file} stopped at {got} of {total} bytes ({cause}); run the same command again to resume"
    )]
    Interrupted {
        /// Local file name.
        file: String,
        /// Bytes on disk.
        got: u64,
        /// Expected total ("?" if unknown).
        total: String,
        /// Why.
        cause: String,
    },
    /// The bytes do not match the pinned digest or size; the download was deleted.
    #[error(
        "{file} is corrupt ({detail}); the download was deleted: run the same command again to download it afresh (if this repeats, the registry entry may be stale)"
    )]
    Corrupt {
        /// Local file name.
        file: String,
        /// Digest or size found and expected.
        detail: String,
    },
}

/// The registry: every downloadable model.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Registry {
    /// The models.
    #[serde(rename = "model", default)]
    pub models: Vec<ModelEntry>,
}

/// One downloadable model.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelEntry {
    /// Registry name (also the cache folder's name).
    pub name: String,
    /// One line for `gamap models list`.
    #[serde(default)]
    pub description: String,
    /// Files to download.
    #[serde(rename = "file")]
    pub files: Vec<FileEntry>,
    /// The `model.toml` written into the folder after the download.
    pub manifest: ManifestText,
}

/// The manifest's TOML text.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ManifestText {
    /// `model.toml` as written.
    pub text: String,
}

/// One file of a model.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FileEntry {
    /// Local file name inside the model folder.
    pub name: String,
    /// Where to download it.
    pub url: String,
    /// Pinned lower-case hex sha256; "" when none is known (the download is then unverified).
    #[serde(default)]
    pub sha256: String,
    /// Size in bytes; 0 when unknown.
    #[serde(default)]
    pub size: u64,
}

impl FileEntry {
    /// True when a digest is pinned.
    pub fn is_pinned(&self) -> bool {
        !self.sha256.is_empty()
    }
}

impl Registry {
    /// The compiled-in registry.
    pub fn builtin() -> Self {
        Self::from_toml(BUILTIN_REGISTRY, "models/registry.toml (built in)")
            .expect("the built-in registry is valid (tested)")
    }

    /// The registry named by `GAMAP_MODELS_REGISTRY`, else the built-in one.
    pub fn load() -> Result<Self, ModelsError> {
        match std::env::var_os(REGISTRY_ENV).filter(|v| !v.is_empty()) {
            Some(path) => {
                let path = PathBuf::from(path);
                let text = std::fs::read_to_string(&path).map_err(|source| ModelsError::Io {
                    action: "read the model registry",
                    path: path.clone(),
                    source,
                })?;
                Self::from_toml(&text, &path.display().to_string())
            }
            None => Ok(Self::builtin()),
        }
    }

    /// Parses and checks registry TOML; `origin` names it in errors.
    pub fn from_toml(text: &str, origin: &str) -> Result<Self, ModelsError> {
        let invalid = |message: String| ModelsError::Registry {
            origin: origin.to_string(),
            message: gamap_task::text::one_line(&message),
        };
        let registry: Registry =
            toml::from_str(text).map_err(|e| invalid(e.to_string().trim().replace('\n', " ")))?;
        let mut names = Vec::new();
        for m in &registry.models {
            if !is_plain_name(&m.name) {
                return Err(invalid(format!(
                    "model name '{}' must be letters, digits, '-', '_' or '.'",
                    m.name
                )));
            }
            if names.contains(&&m.name) {
                return Err(invalid(format!("model '{}' appears twice", m.name)));
            }
            names.push(&m.name);
            if m.files.is_empty() {
                return Err(invalid(format!("model '{}' lists no files", m.name)));
            }
            for f in &m.files {
                if !is_plain_name(&f.name) || f.name == MANIFEST || f.name.ends_with(".part") {
                    return Err(invalid(format!(
                        "file name '{}' of model '{}' must be a plain file name",
                        f.name, m.name
                    )));
                }
                if !(f.url.starts_with("http://") || f.url.starts_with("https://")) {
                    return Err(invalid(format!(
                        "URL '{}' must start with http(s)://",
                        f.url
                    )));
                }
                if !(f.sha256.is_empty()
                    || (f.sha256.len() == 64
                        && f.sha256
                            .chars()
                            .all(|c| c.is_ascii_hexdigit() && !c.is_ascii_uppercase())))
                {
                    return Err(invalid(format!(
                        "sha256 of {} in model '{}' must be 64 lower-case hex digits or \"\"",
                        f.name, m.name
                    )));
                }
            }
            if let Err(e) = m.manifest.text.parse::<toml::Table>() {
                return Err(invalid(format!(
                    "the manifest of model '{}' is not TOML: {}",
                    m.name,
                    e.to_string().trim().replace('\n', " ")
                )));
            }
        }
        Ok(registry)
    }

    /// The entry called `name`.
    pub fn get(&self, name: &str) -> Result<&ModelEntry, ModelsError> {
        self.models
            .iter()
            .find(|m| m.name == name.trim())
            .ok_or_else(|| ModelsError::Unknown {
                name: name.trim().to_string(),
                known: self.names().join(", "),
            })
    }

    /// All names, in registry order.
    pub fn names(&self) -> Vec<&str> {
        self.models.iter().map(|m| m.name.as_str()).collect()
    }
}

/// Letters, digits, '-', '_', '.', not starting with '.': safe as a file or folder name.
fn is_plain_name(name: &str) -> bool {
    !name.is_empty()
        && !name.starts_with('.')
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'))
}

/// The default models root: `$GAMAP_CACHE_DIR/models`, `$XDG_CACHE_HOME/gamap/models` or
/// `~/.cache/gamap/models`.
pub fn models_root() -> Option<PathBuf> {
    gamap_task::cache_dir::user_cache_dir("models")
}

/// `url` with its scheme and host replaced by `base` (e.g. a mirror): everything before the
/// path, so `https://huggingface.co/a/b` with `http://127.0.0.1:8080` gives
/// `http://127.0.0.1:8080/a/b`.
pub fn rebase_url(url: &str, base: &str) -> String {
    let base = base.trim().trim_end_matches('/');
    let path_start = url
        .find("://")
        .and_then(|i| url[i + 3..].find('/').map(|j| i + 3 + j))
        .unwrap_or(url.len());
    format!("{base}{}", &url[path_start..])
}

/// The verification marker: the digest of every file as fetched.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct VerifiedMarker {
    /// Model name.
    pub model: String,
    /// Files, digests and sizes.
    pub files: Vec<VerifiedFile>,
}

/// One verified file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct VerifiedFile {
    /// Local name.
    pub name: String,
    /// Its sha256 (the pinned one).
    pub sha256: String,
    /// Its size in bytes.
    pub size: u64,
}

/// What is on disk for a model.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum ModelStatus {
    /// Nothing (or no complete file).
    Missing,
    /// Some files are there, some are not (or only as `.part`).
    Partial,
    /// All files are there but not all match a pinned digest; the string says which.
    Unverified(String),
    /// All files matched their pinned digests when fetched and are still there at that size.
    Verified,
}

/// The status of `entry` in `dir`.
pub fn model_status(entry: &ModelEntry, dir: &Path) -> ModelStatus {
    let present: Vec<bool> = entry
        .files
        .iter()
        .map(|f| dir.join(&f.name).is_file())
        .collect();
    if !present.iter().any(|p| *p) {
        return ModelStatus::Missing;
    }
    if !present.iter().all(|p| *p) {
        return ModelStatus::Partial;
    }
    let unpinned: Vec<&str> = entry
        .files
        .iter()
        .filter(|f| !f.is_pinned())
        .map(|f| f.name.as_str())
        .collect();
    if !unpinned.is_empty() {
        return ModelStatus::Unverified(format!("no pinned sha256 for {}", unpinned.join(", ")));
    }
    let marker: Option<VerifiedMarker> = std::fs::read_to_string(dir.join(VERIFIED_MARKER))
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok());
    let Some(marker) = marker else {
        return ModelStatus::Unverified("no verification record; fetch it again".into());
    };
    for f in &entry.files {
        let ok = marker.files.iter().any(|m| {
            m.name == f.name
                && m.sha256 == f.sha256
                && std::fs::metadata(dir.join(&f.name)).is_ok_and(|md| md.len() == m.size)
        });
        if !ok {
            return ModelStatus::Unverified(format!(
                "{} changed since it was verified, or its pin did",
                f.name
            ));
        }
    }
    ModelStatus::Verified
}

/// The folder of a model spec: an existing folder path as it is; a registry name as its cache
/// folder once fetched and verified. Uses [`Registry::load`] and [`models_root`].
pub fn resolve_model_dir(spec: &str) -> Result<PathBuf, ModelsError> {
    resolve_model_dir_in(&Registry::load()?, models_root().as_deref(), spec)
}

/// [`resolve_model_dir`] with an explicit registry and models root.
pub fn resolve_model_dir_in(
    registry: &Registry,
    root: Option<&Path>,
    spec: &str,
) -> Result<PathBuf, ModelsError> {
    let path = Path::new(spec);
    if path.is_dir() {
        return Ok(path.to_path_buf());
    }
    let entry = match registry.get(spec) {
        Ok(entry) => entry,
        // A spec that looks like a path is a missing folder, not an unknown name.
        Err(_) if spec.contains(['/', '\\']) || spec.starts_with('.') => {
            return Err(ModelsError::NoSuchDir(path.to_path_buf()));
        }
        Err(e) => return Err(e),
    };
    let root = root.ok_or(ModelsError::NoCacheDir)?;
    let dir = root.join(&entry.name);
    match model_status(entry, &dir) {
        ModelStatus::Verified => Ok(dir),
        ModelStatus::Missing | ModelStatus::Partial => Err(ModelsError::NotDownloaded {
            name: entry.name.clone(),
        }),
        ModelStatus::Unverified(why) => Err(ModelsError::Unverified {
            name: entry.name.clone(),
            dir,
            why,
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_builtin_registry_is_valid_and_its_manifests_name_its_files() {
        let r = Registry::builtin();
        assert_eq!(r.names(), ["clip-vit-b32", "clip-vit-b32-int8"]);
        for m in &r.models {
            let manifest: toml::Table = m.manifest.text.parse().unwrap();
            assert_eq!(manifest["name"].as_str(), Some(m.name.as_str()));
            assert_eq!(manifest["embedding_dim"].as_integer(), Some(512));
            let image = manifest["image"].as_table().unwrap();
            let text = manifest["text"].as_table().unwrap();
            assert_eq!(image["output"].as_str(), Some("image_embeds"));
            assert_eq!(text["output"].as_str(), Some("text_embeds"));
            assert!(!text.contains_key("attention_mask"));
            for key in [
                image["file"].as_str(),
                text["file"].as_str(),
                text["tokenizer"].as_str(),
            ] {
                let key = key.unwrap();
                assert!(
                    m.files.iter().any(|f| f.name == key),
                    "{} lacks {key}",
                    m.name
                );
            }
            for f in &m.files {
                // Every URL is pinned to one revision, never a moving branch.
                assert!(
                    f.url
                        .contains("/resolve/4c1807b705b1d015fb032789cc4d221b23025a6f/"),
                    "{}",
                    f.url
                );
            }
        }
        // The digests found in the public LFS pointers.
        let b32 = r.get("clip-vit-b32").unwrap();
        assert_eq!(
            b32.files[0].sha256,
            "fd6e1402a588279d1723c7534d4bcba5bc0b14b47dfab0e46f8c47b8270d7d40"
        );
    }

    #[test]
    fn bad_registries_explain_themselves() {
        let ok_manifest = "[model.manifest]\ntext = \"name = 'x'\"\n";
        let case = |file: &str| {
            let text = format!("[[model]]\nname = \"x\"\n[[model.file]]\n{file}\n{ok_manifest}");
            Registry::from_toml(&text, "test.toml")
                .unwrap_err()
                .to_string()
        };
        let err = case("name = \"../evil\"\nurl = \"https://h/x\"");
        assert!(
            err.contains("plain file name") && err.contains("test.toml"),
            "{err}"
        );
        let err = case("name = \"a.onnx\"\nurl = \"https://h/x\"\nsha256 = \"ABC\"");
        assert!(err.contains("64 lower-case hex"), "{err}");
        let err = case("name = \"a.onnx\"\nurl = \"file:///etc/passwd\"");
        assert!(err.contains("http(s)://"), "{err}");
        let err = case("name = \"a.onnx\"\nurl = \"https://h/x\"\nsha = \"\"");
        assert!(err.contains("sha"), "{err}");
    }

    #[test]
    fn urls_are_rebased_on_scheme_and_host() {
        assert_eq!(
            rebase_url(
                "https://huggingface.co/X/y/resolve/abc/onnx/m.onnx",
                "http://127.0.0.1:9/"
            ),
            "http://127.0.0.1:9/X/y/resolve/abc/onnx/m.onnx"
        );
        assert_eq!(rebase_url("https://h.example", "http://m"), "http://m");
    }

    #[test]
    fn specs_resolve_to_folders_or_say_what_to_do() {
        let r = Registry::builtin();
        let root =
            std::env::temp_dir().join(format!("gamap-models-resolve-{}", std::process::id()));
        std::fs::create_dir_all(&root).unwrap();
        // An existing folder is taken as it is.
        assert_eq!(
            resolve_model_dir_in(&r, Some(&root), root.to_str().unwrap()).unwrap(),
            root
        );
        let err = resolve_model_dir_in(&r, Some(&root), "clip-vit-b32").unwrap_err();
        assert_eq!(
            err.to_string(),
            "model 'clip-vit-b32' is not downloaded: run `gamap models fetch clip-vit-b32`"
        );
        let err = resolve_model_dir_in(&r, Some(&root), "clip-vit-l14").unwrap_err();
        assert!(
            err.to_string().contains("clip-vit-b32, clip-vit-b32-int8"),
            "{err}"
        );
        let err = resolve_model_dir_in(&r, Some(&root), "./nowhere/model").unwrap_err();
        assert!(err.to_string().contains("does not exist"), "{err}");
        // Complete but with unpinned files: usable only by path.
        let dir = root.join("clip-vit-b32");
        std::fs::create_dir_all(&dir).unwrap();
        for f in ["image.onnx", "text.onnx", "tokenizer.json"] {
            std::fs::write(dir.join(f), "x").unwrap();
        }
        let err = resolve_model_dir_in(&r, Some(&root), "clip-vit-b32").unwrap_err();
        assert!(
            err.to_string()
                .contains("not verified (no pinned sha256 for text.onnx, tokenizer.json)"),
            "{err}"
        );
        std::fs::remove_dir_all(&root).ok();
    }
}
