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

/// Starts the viewer `options` describe (unless one already answers on its port) with its
/// output going to `log`, and waits up to `wait` for it to listen. `Err` says why it does not:
/// the viewer's own last line when it exited (e.g. no GPU adapter that can draw its textures).
/// Unlike `rerun::spawn`, which lets the viewer write to the terminal, this keeps the reason
/// where a panel can show it.
pub fn spawn_logged(
    options: &rerun::SpawnOptions,
    log: &Path,
    wait: std::time::Duration,
) -> Result<(), String> {
    let url = format!("rerun+http://{}/proxy", options.connect_addr());
    if viewer_reachable(&url).is_ok() {
        return Ok(());
    }
    if let Some(dir) = log.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)
            .map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
    }
    let out =
        std::fs::File::create(log).map_err(|e| format!("cannot create {}: {e}", log.display()))?;
    let err = out
        .try_clone()
        .map_err(|e| format!("cannot write {}: {e}", log.display()))?;
    let exe = options.executable_path();
    let mut child = std::process::Command::new(&exe)
        .arg(format!("--port={}", options.port))
        .arg(format!("--memory-limit={}", options.memory_limit))
        .arg(format!(
            "--server-memory-limit={}",
            options.server_memory_limit
        ))
        .arg("--expect-data-soon")
        .stdin(std::process::Stdio::null())
        .stdout(out)
        .stderr(err)
        .spawn()
        .map_err(|e| format!("cannot start the Rerun viewer {exe}: {e}"))?;
    let start = std::time::Instant::now();
    let last_line = || {
        std::fs::read_to_string(log).ok().and_then(|t| {
            t.lines()
                .rev()
                .map(str::trim)
                .find(|l| !l.is_empty())
                .map(str::to_string)
        })
    };
    loop {
        if viewer_reachable(&url).is_ok() {
            return Ok(());
        }
        // The `rerun` launcher may exit after starting the viewer: an exit is a failure only
        // once nothing listens either.
        let exited = matches!(child.try_wait(), Ok(Some(_)));
        if start.elapsed() >= wait
            || (exited && start.elapsed() >= std::time::Duration::from_secs(2))
        {
            return Err(match last_line() {
                Some(line) => format!("the Rerun viewer did not start ({line})"),
                None => format!("the Rerun viewer did not listen at {url} within {wait:?}"),
            });
        }
        std::thread::sleep(std::time::Duration::from_millis(100));
    }
}

/// The last non-empty line of a viewer's log, without its terminal colour codes: what it said
/// when it exited.
pub fn last_log_line(log: &Path) -> Option<String> {
    let text = std::fs::read_to_string(log).ok()?;
    let line = text.lines().rev().map(str::trim).find(|l| !l.is_empty())?;
    // ANSI escape sequences: ESC '[' parameters, ended by a letter.
    let mut out = String::with_capacity(line.len());
    let mut chars = line.chars();
    while let Some(c) = chars.next() {
        if c == '\x1b' {
            if chars.next() == Some('[') {
                for d in chars.by_ref() {
                    if d.is_ascii_alphabetic() {
                        break;
                    }
                }
            }
        } else {
            out.push(c);
        }
    }
    Some(out)
}

/// The viewer binary itself. `.venv/bin/rerun` is pip's Python launcher, whose child (the
/// binary in `rerun_sdk/rerun_cli/`) would outlive a kill of the launcher; any other `rerun`
/// is taken as it is.
fn rerun_binary() -> Option<PathBuf> {
    let exe = rerun_executable()?;
    Some(venv_viewer_binary(&exe).unwrap_or(exe))
}

/// The binary pip's launcher `exe` (`VENV/bin/rerun`) runs, if it is there.
fn venv_viewer_binary(exe: &Path) -> Option<PathBuf> {
    let venv_lib = exe.parent()?.parent()?.join("lib");
    std::fs::read_dir(&venv_lib).ok().and_then(|dirs| {
        dirs.filter_map(Result::ok)
            .flat_map(|d| {
                let site = d.path().join("site-packages");
                [
                    site.join("rerun_sdk/rerun_cli/rerun"),
                    site.join("rerun_cli/rerun"),
                ]
            })
            .find(|p| p.is_file())
    })
}

/// The stock web viewer, served by `rerun --serve-web` on 127.0.0.1: what gamap offers where
/// the native viewer cannot start (no GPU-capable adapter, no display). The server keeps what
/// is streamed to it, so a browser opened later sees it all. Stopped when dropped.
pub struct WebViewer {
    child: std::process::Child,
    /// Where recordings are streamed: `rerun+http://127.0.0.1:PORT/proxy`.
    pub grpc_url: String,
    /// The page to open in a browser (it connects to [`Self::grpc_url`]).
    pub page_url: String,
}

impl WebViewer {
    /// Starts the web viewer on free ports of 127.0.0.1, serving `recording` if given (else
    /// waiting for streams), with its output in `log`; waits up to `wait` for both ports.
    pub fn serve(
        recording: Option<&Path>,
        log: &Path,
        wait: std::time::Duration,
    ) -> Result<Self, String> {
        let exe = rerun_binary().ok_or_else(|| {
            format!(
                "no Rerun viewer found to serve the web viewer (.venv/bin/rerun or rerun on PATH): run scripts/venv.sh, or pip install rerun-sdk=={RERUN_VERSION}"
            )
        })?;
        let free_port = || -> Result<u16, String> {
            std::net::TcpListener::bind("127.0.0.1:0")
                .and_then(|l| l.local_addr())
                .map(|a| a.port())
                .map_err(|e| format!("no free port on 127.0.0.1 for the web viewer: {e}"))
        };
        let grpc_port = free_port()?;
        let mut web_port = free_port()?;
        while web_port == grpc_port {
            web_port = free_port()?;
        }
        if let Some(dir) = log.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir)
                .map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
        }
        let out = std::fs::File::create(log)
            .map_err(|e| format!("cannot create {}: {e}", log.display()))?;
        let err = out
            .try_clone()
            .map_err(|e| format!("cannot write {}: {e}", log.display()))?;
        let mut command = std::process::Command::new(&exe);
        command
            .args(["--serve-web", "--bind", "127.0.0.1"])
            .arg(format!("--port={grpc_port}"))
            .arg(format!("--web-viewer-port={web_port}"))
            .env("RERUN_ANALYTICS", "0")
            .stdin(std::process::Stdio::null())
            .stdout(out)
            .stderr(err);
        if let Some(file) = recording {
            command.arg(file);
        }
        die_with_parent(&mut command);
        let child = command
            .spawn()
            .map_err(|e| format!("cannot start the Rerun web viewer {}: {e}", exe.display()))?;
        let grpc_url = format!("rerun+http://127.0.0.1:{grpc_port}/proxy");
        let page_url = format!(
            "http://127.0.0.1:{web_port}/?url={}",
            percent_encode(&grpc_url)
        );
        let mut viewer = Self {
            child,
            grpc_url,
            page_url,
        };
        let web = format!("http://127.0.0.1:{web_port}");
        let start = std::time::Instant::now();
        loop {
            if viewer_reachable(&web).is_ok() && viewer_reachable(&viewer.grpc_url).is_ok() {
                return Ok(viewer);
            }
            let exited = matches!(viewer.child.try_wait(), Ok(Some(_)));
            if exited || start.elapsed() >= wait {
                let said = last_log_line(log).map_or_else(String::new, |l| format!(" ({l})"));
                return Err(format!(
                    "the Rerun web viewer did not start{said}; its output is in {}",
                    log.display()
                ));
            }
            std::thread::sleep(std::time::Duration::from_millis(100));
        }
    }

    /// Blocks until the web viewer exits (Ctrl-C stops both).
    pub fn wait(mut self) {
        let _ = self.child.wait();
    }
}

/// Makes `command`'s process receive SIGTERM when the thread that starts it exits, so that a
/// gamap killed by a signal (where `Drop` never runs) leaves no web viewer serving. Callers
/// start the viewer from the main thread, which lives as long as gamap does. Elsewhere than
/// Linux, the viewer is stopped by `Drop` only.
fn die_with_parent(command: &mut std::process::Command) {
    #[cfg(target_os = "linux")]
    {
        use std::os::unix::process::CommandExt as _;
        // SAFETY: only prctl, which is async-signal-safe, runs between fork and exec.
        unsafe {
            command.pre_exec(|| {
                if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM, 0, 0, 0) == 0 {
                    Ok(())
                } else {
                    Err(std::io::Error::last_os_error())
                }
            });
        }
    }
    #[cfg(not(target_os = "linux"))]
    let _ = command;
}

impl Drop for WebViewer {
    fn drop(&mut self) {
        if matches!(self.child.try_wait(), Ok(None)) {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// `text` with every byte but ASCII letters, digits and `-._~` percent-encoded (a query value).
fn percent_encode(text: &str) -> String {
    text.bytes()
        .map(|b| {
            if b.is_ascii_alphanumeric() || b"-._~".contains(&b) {
                (b as char).to_string()
            } else {
                format!("%{b:02X}")
            }
        })
        .collect()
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
    fn a_viewer_that_exits_at_start_says_why() {
        use std::os::unix::fs::PermissionsExt as _;
        // A stand-in for `rerun` on a machine without a GPU: it prints and exits.
        let dir = std::env::temp_dir().join(format!("gamap-fake-viewer-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let exe = dir.join("rerun");
        std::fs::write(
            &exe,
            "#!/bin/sh\necho \"args: $*\"\necho 'app creation error: Adapter does not support drawing to texture format R32Float' >&2\nexit 1\n",
        )
        .unwrap();
        std::fs::set_permissions(&exe, std::fs::Permissions::from_mode(0o755)).unwrap();
        let port = std::net::TcpListener::bind("127.0.0.1:0")
            .unwrap()
            .local_addr()
            .unwrap()
            .port();
        let options = rerun::SpawnOptions {
            executable_path: Some(exe.display().to_string()),
            port,
            ..Default::default()
        };
        let log = dir.join("viewer.log");
        let e = spawn_logged(&options, &log, std::time::Duration::from_secs(10)).unwrap_err();
        assert_eq!(
            e,
            "the Rerun viewer did not start (app creation error: Adapter does not support drawing to texture format R32Float)"
        );
        let text = std::fs::read_to_string(&log).unwrap();
        assert!(text.contains(&format!("--port={port}")), "{text}");
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn the_web_viewer_runs_the_binary_behind_pips_launcher() {
        // The layout pip gives rerun-sdk 0.36: VENV/bin/rerun (a Python script) and the viewer
        // binary in site-packages/rerun_sdk/rerun_cli/.
        let venv = std::env::temp_dir().join(format!("gamap-fake-venv-{}", std::process::id()));
        let inner = venv.join("lib/python3.11/site-packages/rerun_sdk/rerun_cli");
        std::fs::create_dir_all(&inner).unwrap();
        std::fs::create_dir_all(venv.join("bin")).unwrap();
        std::fs::write(venv.join("bin/rerun"), "#!/usr/bin/env python3\n").unwrap();
        assert_eq!(venv_viewer_binary(&venv.join("bin/rerun")), None);
        std::fs::write(inner.join("rerun"), "").unwrap();
        assert_eq!(
            venv_viewer_binary(&venv.join("bin/rerun")),
            Some(inner.join("rerun"))
        );
        std::fs::remove_dir_all(&venv).ok();
    }

    #[test]
    fn the_web_viewers_page_carries_the_stream_url_percent_encoded() {
        // As encodeURIComponent does it (and the viewer's own `?url=` links).
        assert_eq!(
            percent_encode("rerun+http://127.0.0.1:9876/proxy"),
            "rerun%2Bhttp%3A%2F%2F127.0.0.1%3A9876%2Fproxy"
        );
    }

    #[test]
    fn a_viewers_last_words_are_its_last_line_without_colour_codes() {
        let log = std::env::temp_dir().join(format!("gamap-viewer-log-{}", std::process::id()));
        std::fs::write(
            &log,
            "\x1b[2m2026-12-24T18:22:18Z\x1b[0m \x1b[32m INFO\x1b[0m started\nError: winit EventLoopError: \x1b[1mneither DISPLAY\x1b[0m is set.\n\n",
        )
        .unwrap();
        assert_eq!(
            last_log_line(&log).as_deref(),
            Some("Error: winit EventLoopError: neither DISPLAY is set.")
        );
        std::fs::write(&log, "\n \n").unwrap();
        assert_eq!(last_log_line(&log), None);
        std::fs::remove_file(&log).ok();
        assert_eq!(last_log_line(&log), None);
    }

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
