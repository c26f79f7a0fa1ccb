//! Finding, starting and reaching the Rerun viewer: the one place that knows where `rerun`
//! lives (the project's `.venv/bin/rerun`, which `scripts/venv.sh` installs, then `PATH`).

use crate::rerun;
use std::path::{Path, PathBuf};

/// The Rerun viewer's version this crate logs for (`pip install rerun-sdk==` this).
pub const RERUN_VERSION: &str = "0.36.3";

/// The `rerun` executable: `.venv/bin/rerun` under the current folder (the project's, from
/// `scripts/venv.sh`), else `rerun` on `PATH`.
fn rerun_executable() -> Option<PathBuf> {
    find_rerun(Path::new(""), std::env::var_os("PATH").as_deref())
}

/// [`rerun_executable`] for a project folder `root` and a `PATH` value.
fn find_rerun(root: &Path, path: Option<&std::ffi::OsStr>) -> Option<PathBuf> {
    let local = root.join(".venv").join("bin").join("rerun");
    if local.is_file() {
        return Some(local);
    }
    std::env::split_paths(path?)
        .map(|dir| dir.join("rerun"))
        .find(|p| p.is_file())
}

/// How a viewer is spawned: the executable [`rerun_executable`] finds, on Rerun's default port
/// (an already running viewer there is reused). `None` when no viewer is installed.
pub fn spawn_options() -> Option<rerun::SpawnOptions> {
    let exe = rerun_executable()?;
    Some(rerun::SpawnOptions {
        executable_path: Some(exe.display().to_string()),
        ..Default::default()
    })
}

/// Checks that something listens at a Rerun URL's host and port (`rerun+http://HOST:PORT/...`),
/// so a run is not streamed into the void (the SDK would buffer it and wait for ever).
pub fn viewer_reachable(url: &str) -> Result<(), String> {
    use std::net::ToSocketAddrs;
    let rest = url.split_once("://").map_or(url, |(_, rest)| rest);
    let host_port = rest.split('/').next().unwrap_or_default();
    let addrs: Vec<_> = host_port
        .to_socket_addrs()
        .map_err(|e| format!("cannot read the host and port of the Rerun URL {url} ({e}); use e.g. rerun+http://127.0.0.1:9876/proxy"))?
        .collect();
    let timeout = std::time::Duration::from_secs(2);
    if addrs
        .iter()
        .any(|a| std::net::TcpStream::connect_timeout(a, timeout).is_ok())
    {
        Ok(())
    } else {
        Err(format!(
            "no Rerun viewer answers at {url}: start one (`rerun`, from pip install rerun-sdk=={RERUN_VERSION}), or record to a file instead (gamap run --record FILE.rrd, gamap ui --record-dir DIR)"
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_projects_venv_viewer_comes_before_path_and_path_is_searched_without_it() {
        let root = std::env::temp_dir().join(format!("gamap-viewer-{}", std::process::id()));
        let venv_bin = root.join(".venv").join("bin");
        let on_path = root.join("elsewhere");
        std::fs::create_dir_all(&venv_bin).unwrap();
        std::fs::create_dir_all(&on_path).unwrap();
        std::fs::write(on_path.join("rerun"), "").unwrap();
        let path = std::env::join_paths([root.join("empty"), on_path.clone()]).unwrap();
        // No .venv viewer: PATH's.
        assert_eq!(find_rerun(&root, Some(&path)), Some(on_path.join("rerun")));
        // A .venv viewer wins, with or without rerun on PATH.
        std::fs::write(venv_bin.join("rerun"), "").unwrap();
        assert_eq!(find_rerun(&root, Some(&path)), Some(venv_bin.join("rerun")));
        assert_eq!(find_rerun(&root, None), Some(venv_bin.join("rerun")));
        std::fs::remove_dir_all(&root).ok();
        assert_eq!(find_rerun(&root, None), None);
    }
}
