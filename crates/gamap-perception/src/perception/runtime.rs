//! ONNX Runtime, found at run time and initialised once per process.
//!
//! gamap links no ONNX Runtime: `ort` loads `libonnxruntime` from a path (its `load-dynamic`
//! feature), so a plain `cargo build` needs no download. The library comes from the PyPI wheel
//! `onnxruntime==1.32.0`, which ships only the versioned file (`libonnxruntime.so.1.32.0`), so
//! the full path is what gets loaded. Search order: `ORT_DYLIB_PATH`; a `.venv` in the current
//! directory, its ancestors or the executable's ancestors; the `python3` on PATH.

use std::ffi::OsString;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use ort::environment::Environment;

/// The pip command that provides the runtime, quoted in every error that needs it.
pub const INSTALL_HINT: &str = "python3 -m venv .venv && .venv/bin/pip install onnxruntime==1.32.0";

/// Why ONNX Runtime is not available.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum RuntimeError {
    /// No library anywhere on the search path.
    #[error(
        "ONNX Runtime was not found: run `{INSTALL_HINT}` in the project directory, or set ORT_DYLIB_PATH to libonnxruntime.so"
    )]
    NotFound,
    /// `ORT_DYLIB_PATH` names a file that does not exist.
    #[error(
        "ORT_DYLIB_PATH is {0} but no such file exists: point it at libonnxruntime.so (from `pip install onnxruntime==1.32.0`) or unset it to search the project's .venv"
    )]
    EnvPathMissing(PathBuf),
    /// The library is older than the API gamap is built for.
    #[error(
        "ONNX Runtime at {path} is version {version}, but gamap needs 1.{needed} or newer: run `{INSTALL_HINT}` or point ORT_DYLIB_PATH at a newer libonnxruntime"
    )]
    TooOld {
        /// The library file.
        path: PathBuf,
        /// Its version string.
        version: String,
        /// The minor version gamap's `ort` needs.
        needed: u32,
    },
    /// The file exists but is not a loadable ONNX Runtime.
    #[error(
        "cannot load ONNX Runtime from {path} ({reason}): reinstall it with `{INSTALL_HINT}` or point ORT_DYLIB_PATH at a working libonnxruntime"
    )]
    Unloadable {
        /// The library file.
        path: PathBuf,
        /// What the loader said.
        reason: String,
    },
    /// The runtime loaded but would not create its environment.
    #[error("ONNX Runtime failed to start: {0}")]
    Environment(String),
}

/// Where discovery looks; [`SearchContext::from_process`] fills it from this process, tests
/// fill it by hand.
#[derive(Clone, Debug, Default)]
pub struct SearchContext {
    /// The value of `ORT_DYLIB_PATH`, if set and non-empty.
    pub env_path: Option<OsString>,
    /// Directories whose `.venv` is searched (each with its ancestors).
    pub roots: Vec<PathBuf>,
    /// The Python interpreter to ask (`None` skips that step).
    pub python: Option<OsString>,
}

impl SearchContext {
    /// The context of this process: its `ORT_DYLIB_PATH`, current directory, executable and
    /// `python3`.
    pub fn from_process() -> Self {
        let env_path = std::env::var_os("ORT_DYLIB_PATH").filter(|v| !v.is_empty());
        let mut roots = Vec::new();
        if let Ok(cwd) = std::env::current_dir() {
            roots.push(cwd);
        }
        if let Some(dir) = std::env::current_exe()
            .ok()
            .and_then(|e| e.parent().map(Path::to_path_buf))
        {
            roots.push(dir);
        }
        Self {
            env_path,
            roots,
            python: Some("python3".into()),
        }
    }
}

/// True for ONNX Runtime's main library file names (`libonnxruntime.so`, `libonnxruntime.so.1.32.0`,
/// `libonnxruntime.1.32.0.dylib`, `onnxruntime.dll`), not its provider plug-ins.
fn is_runtime_file(name: &str) -> bool {
    name == "libonnxruntime.so"
        || name.starts_with("libonnxruntime.so.")
        || (name.starts_with("libonnxruntime.") && name.ends_with(".dylib"))
        || name == "onnxruntime.dll"
}

/// The runtime library inside a Python `onnxruntime` package directory, if any. Among several
/// (e.g. a versioned file and a symlink), the shortest name wins: the plain `.so` when it exists.
fn library_in_package(package: &Path) -> Option<PathBuf> {
    let capi = package.join("capi");
    let mut found: Vec<PathBuf> = std::fs::read_dir(&capi)
        .ok()?
        .filter_map(Result::ok)
        .filter(|e| e.file_name().to_str().is_some_and(is_runtime_file))
        .map(|e| e.path())
        .collect();
    found.sort_by_key(|p| (p.as_os_str().len(), p.clone()));
    found.into_iter().next()
}

/// The runtime inside `dir/.venv`, if any (`lib/python3*/site-packages` on Unix,
/// `Lib/site-packages` on Windows).
fn library_in_venv(dir: &Path) -> Option<PathBuf> {
    let venv = dir.join(".venv");
    let mut site_packages = vec![venv.join("Lib").join("site-packages")];
    if let Ok(entries) = std::fs::read_dir(venv.join("lib")) {
        let mut pythons: Vec<PathBuf> = entries
            .filter_map(Result::ok)
            .filter(|e| {
                e.file_name()
                    .to_str()
                    .is_some_and(|n| n.starts_with("python3"))
            })
            .map(|e| e.path().join("site-packages"))
            .collect();
        pythons.sort();
        site_packages.extend(pythons);
    }
    site_packages
        .iter()
        .find_map(|sp| library_in_package(&sp.join("onnxruntime")))
}

/// Asks a Python interpreter where its `onnxruntime` package is.
fn library_from_python(python: &OsString) -> Option<PathBuf> {
    let out = std::process::Command::new(python)
        .args([
            "-c",
            "import onnxruntime,os;print(os.path.dirname(onnxruntime.__file__))",
        ])
        .stderr(std::process::Stdio::null())
        .output()
        .ok()?;
    if !out.status.success() {
        return None;
    }
    let dir = String::from_utf8(out.stdout).ok()?;
    library_in_package(Path::new(dir.trim()))
}

/// Finds `libonnxruntime` in the search order of the module docs.
fn find_library(ctx: &SearchContext) -> Result<PathBuf, RuntimeError> {
    if let Some(p) = &ctx.env_path {
        let p = PathBuf::from(p);
        return if p.is_file() {
            Ok(p)
        } else {
            Err(RuntimeError::EnvPathMissing(p))
        };
    }
    for root in &ctx.roots {
        for dir in root.ancestors() {
            if let Some(lib) = library_in_venv(dir) {
                return Ok(lib);
            }
        }
    }
    ctx.python
        .as_ref()
        .and_then(library_from_python)
        .ok_or(RuntimeError::NotFound)
}

/// Turns `ort`'s loader error into one of ours.
fn load_error(err: ort::LoadDynamicError, path: &Path) -> RuntimeError {
    match err {
        ort::LoadDynamicError::BadVersion { version_str, path } => RuntimeError::TooOld {
            path,
            version: version_str,
            needed: ort::MINOR_VERSION,
        },
        other => RuntimeError::Unloadable {
            path: path.to_path_buf(),
            reason: other.to_string(),
        },
    }
}

static ENVIRONMENT: OnceLock<Result<(Environment, PathBuf), RuntimeError>> = OnceLock::new();

/// The process's ONNX Runtime environment, loading the library on first use. `ort` allows one
/// environment per process, so the first outcome (success or error) is the answer for good.
pub fn environment() -> Result<&'static Environment, RuntimeError> {
    ENVIRONMENT
        .get_or_init(|| {
            let path = find_library(&SearchContext::from_process())?;
            let builder = ort::init_from(&path).map_err(|e| load_error(e, &path))?;
            let env = builder
                .with_name("gamap")
                .with_telemetry(false)
                .build()
                .map_err(|e| RuntimeError::Environment(e.to_string()))?;
            Ok((env, path))
        })
        .as_ref()
        .map(|(env, _)| env)
        .map_err(Clone::clone)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn temp_dir(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("gamap-runtime-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn the_project_venv_is_found_from_a_subdirectory() {
        let root = temp_dir("venv");
        let capi = root.join(".venv/lib/python3.11/site-packages/onnxruntime/capi");
        std::fs::create_dir_all(&capi).unwrap();
        std::fs::write(capi.join("libonnxruntime_providers_shared.so"), b"").unwrap();
        std::fs::write(capi.join("libonnxruntime.so.1.32.0"), b"").unwrap();
        let sub = root.join("results/run1");
        std::fs::create_dir_all(&sub).unwrap();
        let ctx = SearchContext {
            env_path: None,
            roots: vec![sub],
            python: None,
        };
        assert_eq!(
            find_library(&ctx).unwrap(),
            capi.join("libonnxruntime.so.1.32.0")
        );
        // ORT_DYLIB_PATH wins over the venv, and a wrong one is an error, not a fallback.
        let missing = root.join("nope/libonnxruntime.so");
        let ctx = SearchContext {
            env_path: Some(missing.clone().into()),
            ..ctx
        };
        let err = find_library(&ctx).unwrap_err();
        assert_eq!(err, RuntimeError::EnvPathMissing(missing.clone()));
        assert!(err.to_string().contains(&missing.display().to_string()));
        std::fs::remove_dir_all(&root).unwrap();
    }

    #[test]
    fn nothing_found_says_how_to_install_it() {
        let root = temp_dir("none");
        let ctx = SearchContext {
            env_path: None,
            roots: vec![root.clone()],
            python: Some("/nonexistent/python3".into()),
        };
        let err = find_library(&ctx).unwrap_err();
        assert_eq!(err, RuntimeError::NotFound);
        assert_eq!(
            err.to_string(),
            "ONNX Runtime was not found: run `python3 -m venv .venv && .venv/bin/pip install onnxruntime==1.32.0` in the project directory, or set ORT_DYLIB_PATH to libonnxruntime.so"
        );
        std::fs::remove_dir_all(&root).unwrap();
    }

    #[test]
    fn an_old_runtime_names_its_version() {
        let path = PathBuf::from("/opt/ort/libonnxruntime.so.1.16.3");
        let err = load_error(
            ort::LoadDynamicError::BadVersion {
                version_str: "1.16.3".into(),
                path: path.clone(),
            },
            &path,
        );
        let text = err.to_string();
        assert!(text.contains("version 1.16.3"), "{text}");
        assert!(
            text.contains(&format!("1.{}", ort::MINOR_VERSION)),
            "{text}"
        );
        assert_eq!(ort::MINOR_VERSION, 24, "the api-24 feature sets the floor");
    }

    #[test]
    fn only_the_main_library_counts() {
        assert!(is_runtime_file("libonnxruntime.so.1.32.0"));
        assert!(is_runtime_file("libonnxruntime.so"));
        assert!(is_runtime_file("libonnxruntime.1.32.0.dylib"));
        assert!(!is_runtime_file("libonnxruntime_providers_shared.so"));
        assert!(!is_runtime_file("onnxruntime_pybind11_state.so"));
    }
}
