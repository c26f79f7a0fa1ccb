//! Downloads a registry model: each file streams into `NAME.part` (resumed with an HTTP `Range`
//! request when a `.part` is there), is hashed while it streams, and is renamed into place only
//! when its size and pinned sha256 match. A server that ignores `Range` is handled by starting
//! over; a transfer that stops keeps its `.part` for the next run; a corrupt file is deleted.

use std::fs::{File, OpenOptions};
use std::io::{IsTerminal, Read, Write};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use reqwest::header::{CONTENT_RANGE, RANGE};
use sha2::{Digest, Sha256};

use super::{
    FileEntry, MANIFEST, ModelEntry, ModelsError, Registry, VERIFIED_MARKER, VerifiedFile,
    VerifiedMarker, rebase_url,
};
use crate::attributes::cache::hex;

/// How to fetch.
#[derive(Clone, Debug, Default)]
pub struct FetchOptions {
    /// The model folder itself (default: `<models root>/NAME`).
    pub dir: Option<PathBuf>,
    /// Replaces scheme and host of every URL (see [`rebase_url`]).
    pub base_url: Option<String>,
    /// Draw a progress line on stderr (only when stderr is a terminal).
    pub progress: bool,
    /// Give up on a connection that sends nothing for this long (default 60 s).
    pub stall_timeout: Option<Duration>,
}

/// What happened to one file.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct FileReport {
    /// Local name.
    pub name: String,
    /// Its sha256, as computed here.
    pub sha256: String,
    /// Size in bytes.
    pub size: u64,
    /// True when the registry pins a digest (and it matched).
    pub pinned: bool,
    /// Bytes transferred in this run.
    pub downloaded: u64,
    /// The `.part` length the download resumed from (0: from the start).
    pub resumed_from: u64,
    /// True when the file was already complete and nothing was downloaded.
    pub already_present: bool,
}

/// The outcome of a fetch.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct FetchReport {
    /// Model name.
    pub model: String,
    /// Its folder.
    pub dir: PathBuf,
    /// Per file, in registry order.
    pub files: Vec<FileReport>,
    /// True when every file matched a pinned digest (the folder then resolves by name).
    pub verified: bool,
}

/// Fetches `name` from `registry` into `options.dir` or `root/NAME`.
pub fn fetch(
    registry: &Registry,
    name: &str,
    root: Option<&Path>,
    options: &FetchOptions,
) -> Result<FetchReport, ModelsError> {
    let entry = registry.get(name)?;
    let dir = match &options.dir {
        Some(d) => d.clone(),
        None => root.ok_or(ModelsError::NoCacheDir)?.join(&entry.name),
    };
    std::fs::create_dir_all(&dir).map_err(|source| ModelsError::Io {
        action: "create",
        path: dir.clone(),
        source,
    })?;
    let client = gamap_task::http::client_builder()
        .connect_timeout(Duration::from_secs(20))
        // In the blocking client this bounds each wait (headers, every read), not the whole
        // transfer: a stalled connection fails, a long download does not.
        .timeout(options.stall_timeout.unwrap_or(Duration::from_secs(60)))
        .user_agent(concat!("gamap/", env!("CARGO_PKG_VERSION")))
        .build()
        .map_err(|e| ModelsError::Unreachable {
            url: String::new(),
            cause: format!("cannot build the HTTP client: {e}"),
        })?;
    // A stale marker must not vouch for files about to change.
    remove_if_exists(&dir.join(VERIFIED_MARKER))?;
    let mut files = Vec::new();
    for file in &entry.files {
        let url = match &options.base_url {
            Some(base) if !base.trim().is_empty() => rebase_url(&file.url, base),
            _ => file.url.clone(),
        };
        files.push(fetch_file(&client, file, &url, &dir, options.progress)?);
    }
    write_atomic(
        &dir.join(MANIFEST),
        entry.manifest.text.trim_start().as_bytes(),
    )?;
    let verified = files.iter().all(|f| f.pinned);
    if verified {
        write_marker(entry, &dir, &files)?;
    }
    Ok(FetchReport {
        model: entry.name.clone(),
        dir,
        files,
        verified,
    })
}

fn write_marker(entry: &ModelEntry, dir: &Path, files: &[FileReport]) -> Result<(), ModelsError> {
    let marker = VerifiedMarker {
        model: entry.name.clone(),
        files: files
            .iter()
            .map(|f| VerifiedFile {
                name: f.name.clone(),
                sha256: f.sha256.clone(),
                size: f.size,
            })
            .collect(),
    };
    let json = serde_json::to_string_pretty(&marker).expect("a marker always serialises");
    write_atomic(&dir.join(VERIFIED_MARKER), json.as_bytes())
}

fn fetch_file(
    client: &reqwest::blocking::Client,
    file: &FileEntry,
    url: &str,
    dir: &Path,
    progress: bool,
) -> Result<FileReport, ModelsError> {
    let target = dir.join(&file.name);
    let part = dir.join(format!("{}.part", file.name));
    if target.is_file() {
        let (digest, size) = hash_file(&target)?;
        if !file.is_pinned() || digest == file.sha256 {
            return Ok(FileReport {
                name: file.name.clone(),
                sha256: digest,
                size,
                pinned: file.is_pinned(),
                downloaded: 0,
                resumed_from: 0,
                already_present: true,
            });
        }
        // A complete file that no longer matches its pin: fetch it afresh.
        remove_if_exists(&target)?;
    }
    let mut offset = std::fs::metadata(&part).map_or(0, |m| m.len());
    let resumed_from;
    let mut tries = 0;
    let (mut out, mut hasher, total, response) = loop {
        tries += 1;
        let mut request = client.get(url);
        if offset > 0 {
            request = request.header(RANGE, format!("bytes={offset}-"));
        }
        let response = request.send().map_err(|e| transport_error(url, &e))?;
        let status = response.status().as_u16();
        match status {
            206 if offset > 0 && range_start(&response) == Some(offset) => {
                let rest = response.content_length();
                let (hasher, out) = reopen_part(&part)?;
                resumed_from = offset;
                break (out, hasher, rest.map(|r| offset + r), Some(response));
            }
            416 if offset > 0 => {
                // Nothing left to send: the `.part` may already be whole.
                let whole = range_total(&response) == Some(offset)
                    || (file.size > 0 && file.size == offset);
                if whole {
                    let (hasher, out) = reopen_part(&part)?;
                    resumed_from = offset;
                    break (out, hasher, Some(offset), None);
                }
                offset = 0;
            }
            // A range we did not ask for: ask once more for the whole file.
            206 if tries == 1 => offset = 0,
            200..=205 | 207..=299 => {
                // 200 to a Range request: the server ignored it and sends everything.
                let out = File::create(&part).map_err(|source| ModelsError::Io {
                    action: "create",
                    path: part.clone(),
                    source,
                })?;
                resumed_from = 0;
                offset = 0;
                break (
                    out,
                    Sha256::new(),
                    response.content_length(),
                    Some(response),
                );
            }
            _ => {
                return Err(ModelsError::Http {
                    url: url.to_string(),
                    status,
                });
            }
        }
    };
    let expected = total.or((file.size > 0).then_some(file.size));
    let mut bar = Progress::new(&file.name, expected, offset, progress);
    let mut got = offset;
    if let Some(mut response) = response {
        let mut buf = vec![0u8; 64 * 1024];
        loop {
            let n = match response.read(&mut buf) {
                Ok(0) => break,
                Ok(n) => n,
                Err(e) => {
                    out.flush().ok();
                    bar.finish(got);
                    return Err(interrupted(file, got, expected, &e.to_string()));
                }
            };
            out.write_all(&buf[..n]).map_err(|source| ModelsError::Io {
                action: "write",
                path: part.clone(),
                source,
            })?;
            hasher.update(&buf[..n]);
            got += n as u64;
            bar.update(got);
        }
    }
    bar.finish(got);
    out.sync_all().map_err(|source| ModelsError::Io {
        action: "write",
        path: part.clone(),
        source,
    })?;
    drop(out);
    if let Some(total) = expected
        && got < total
    {
        return Err(interrupted(
            file,
            got,
            expected,
            "the server closed the connection early",
        ));
    }
    let digest = hex(&hasher.finalize());
    let corrupt = |detail: String| {
        std::fs::remove_file(&part).ok();
        ModelsError::Corrupt {
            file: file.name.clone(),
            detail,
        }
    };
    if file.size > 0 && got != file.size {
        return Err(corrupt(format!("{got} bytes, expected {}", file.size)));
    }
    if file.is_pinned() && digest != file.sha256 {
        return Err(corrupt(format!(
            "sha256 {digest}, expected {}",
            file.sha256
        )));
    }
    std::fs::rename(&part, &target).map_err(|source| ModelsError::Io {
        action: "rename into place",
        path: target.clone(),
        source,
    })?;
    Ok(FileReport {
        name: file.name.clone(),
        sha256: digest,
        size: got,
        pinned: file.is_pinned(),
        downloaded: got - resumed_from,
        resumed_from,
        already_present: false,
    })
}

fn interrupted(file: &FileEntry, got: u64, total: Option<u64>, cause: &str) -> ModelsError {
    ModelsError::Interrupted {
        file: file.name.clone(),
        got,
        total: total.map_or("?".into(), |t| t.to_string()),
        cause: cause.to_string(),
    }
}

fn transport_error(url: &str, e: &reqwest::Error) -> ModelsError {
    let mut cause: &dyn std::error::Error = e;
    while let Some(next) = cause.source() {
        cause = next;
    }
    ModelsError::Unreachable {
        url: url.to_string(),
        cause: if e.is_timeout() {
            "no answer in time".into()
        } else {
            cause.to_string()
        },
    }
}

/// The hash of what is already in `.part`, and the file opened for appending.
fn reopen_part(part: &Path) -> Result<(Sha256, File), ModelsError> {
    let mut hasher = Sha256::new();
    let io = |action, source| ModelsError::Io {
        action,
        path: part.to_path_buf(),
        source,
    };
    let mut f = File::open(part).map_err(|e| io("read", e))?;
    std::io::copy(&mut f, &mut hasher).map_err(|e| io("read", e))?;
    let out = OpenOptions::new()
        .append(true)
        .open(part)
        .map_err(|e| io("open", e))?;
    Ok((hasher, out))
}

/// `Content-Range: bytes START-END/TOTAL` → START.
fn range_start(response: &reqwest::blocking::Response) -> Option<u64> {
    let v = response.headers().get(CONTENT_RANGE)?.to_str().ok()?;
    let spec = v.trim().strip_prefix("bytes")?.trim();
    spec.split('-').next()?.trim().parse().ok()
}

/// `Content-Range: bytes */TOTAL` (or `START-END/TOTAL`) → TOTAL.
fn range_total(response: &reqwest::blocking::Response) -> Option<u64> {
    let v = response.headers().get(CONTENT_RANGE)?.to_str().ok()?;
    v.rsplit('/').next()?.trim().parse().ok()
}

/// sha256 and length of a file.
fn hash_file(path: &Path) -> Result<(String, u64), ModelsError> {
    let mut f = File::open(path).map_err(|source| ModelsError::Io {
        action: "read",
        path: path.to_path_buf(),
        source,
    })?;
    let mut hasher = Sha256::new();
    let n = std::io::copy(&mut f, &mut hasher).map_err(|source| ModelsError::Io {
        action: "read",
        path: path.to_path_buf(),
        source,
    })?;
    Ok((hex(&hasher.finalize()), n))
}

fn remove_if_exists(path: &Path) -> Result<(), ModelsError> {
    match std::fs::remove_file(path) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => Err(ModelsError::Io {
            action: "remove",
            path: path.to_path_buf(),
            source: e,
        }),
        _ => Ok(()),
    }
}

fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), ModelsError> {
    let tmp = path.with_extension("tmp");
    std::fs::write(&tmp, bytes)
        .and_then(|()| std::fs::rename(&tmp, path))
        .map_err(|source| ModelsError::Io {
            action: "write",
            path: path.to_path_buf(),
            source,
        })
}

/// One `\r`-redrawn stderr line: name, bytes so far / total, rate. Silent unless stderr is a
/// terminal, so logs and CI output stay clean.
struct Progress {
    on: bool,
    name: String,
    total: Option<u64>,
    start_bytes: u64,
    started: Instant,
    drawn: Instant,
}

impl Progress {
    fn new(name: &str, total: Option<u64>, start_bytes: u64, wanted: bool) -> Self {
        let now = Instant::now();
        Self {
            on: wanted && std::io::stderr().is_terminal(),
            name: name.to_string(),
            total,
            start_bytes,
            started: now,
            drawn: now - Duration::from_secs(1),
        }
    }

    fn update(&mut self, bytes: u64) {
        if !self.on || self.drawn.elapsed() < Duration::from_millis(100) {
            return;
        }
        self.drawn = Instant::now();
        let mb = |b: u64| b as f64 / 1e6;
        let secs = self.started.elapsed().as_secs_f64().max(1e-3);
        let rate = mb(bytes.saturating_sub(self.start_bytes)) / secs;
        let total = self
            .total
            .map_or("?".to_string(), |t| format!("{:.1}", mb(t)));
        eprint!(
            "\r{}  {:.1}/{total} MB  {rate:.1} MB/s   ",
            self.name,
            mb(bytes)
        );
    }

    fn finish(&mut self, bytes: u64) {
        if self.on {
            self.drawn = Instant::now() - Duration::from_secs(1);
            self.update(bytes);
            eprintln!();
            self.on = false;
        }
    }
}
