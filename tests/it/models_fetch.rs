//! `gamap models fetch` against an in-process file server on 127.0.0.1: verification, resume,
//! servers that ignore Range or die mid-file, corrupt files, and the CLI's env overrides.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Arc;

use crate::support::http::{Reply, Request, Server};
use gamap::models::fetch::{FetchOptions, fetch};
use gamap::models::{ModelsError, Registry, resolve_model_dir_in};
use sha2::{Digest, Sha256};

const LEN: usize = 300_000;

/// Deterministic incompressible-looking bytes.
fn data(len: usize, seed: u64) -> Vec<u8> {
    let mut x = seed;
    (0..len)
        .map(|_| {
            x = x
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (x >> 56) as u8
        })
        .collect()
}

fn sha256(bytes: &[u8]) -> String {
    Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("gamap-fetch-{name}-{}", std::process::id()));
    std::fs::remove_dir_all(&dir).ok();
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Serves `/weights.onnx` (`weights`) and `/tokenizer.json`; honours `Range: bytes=N-` when
/// `ranges` is true.
fn file_server(weights: Arc<Vec<u8>>, ranges: bool) -> Server {
    Server::start(move |req: &Request, _| {
        let body: &[u8] = match req.path.as_str() {
            "/repo/weights.onnx" => &weights,
            "/repo/tokenizer.json" => b"{\"model\": {}}",
            _ => return Reply::new(404, "no such file"),
        };
        match req.header("range").and_then(|r| r.strip_prefix("bytes=")) {
            Some(spec) if ranges => {
                let start: usize = spec.trim_end_matches('-').parse().unwrap();
                if start >= body.len() {
                    Reply::new(416, "").header("Content-Range", &format!("bytes */{}", body.len()))
                } else {
                    Reply::new(206, body[start..].to_vec()).header(
                        "Content-Range",
                        &format!("bytes {start}-{}/{}", body.len() - 1, body.len()),
                    )
                }
            }
            _ => Reply::new(200, body.to_vec()),
        }
    })
}

fn registry(base: &str, weights_sha: &str, size: usize) -> Registry {
    let text = format!(
        r#"
[[model]]
name = "tiny-clip"
description = "test model"
[[model.file]]
name = "image.onnx"
url = "{base}/repo/weights.onnx"
sha256 = "{weights_sha}"
size = {size}
[[model.file]]
name = "tokenizer.json"
url = "{base}/repo/tokenizer.json"
sha256 = "{tok}"
[model.manifest]
text = '''
name = "tiny-clip"
embedding_dim = 8
'''
"#,
        tok = sha256(b"{\"model\": {}}")
    );
    Registry::from_toml(&text, "test registry").unwrap()
}

fn options(dir: &Path) -> FetchOptions {
    FetchOptions {
        dir: Some(dir.to_path_buf()),
        ..FetchOptions::default()
    }
}

#[test]
fn a_full_download_is_verified_and_resolves_by_name() {
    let weights = Arc::new(data(LEN, 1));
    let server = file_server(weights.clone(), true);
    let reg = registry(&server.url(), &sha256(&weights), LEN);
    let root = temp_dir("full");
    let report = fetch(&reg, "tiny-clip", Some(&root), &FetchOptions::default()).unwrap();
    let dir = root.join("tiny-clip");
    assert_eq!(report.dir, dir);
    assert!(report.verified);
    assert_eq!(report.files[0].sha256, sha256(&weights));
    assert_eq!(report.files[0].downloaded, LEN as u64);
    assert_eq!(std::fs::read(dir.join("image.onnx")).unwrap(), *weights);
    assert!(!dir.join("image.onnx.part").exists());
    assert_eq!(
        std::fs::read_to_string(dir.join("model.toml")).unwrap(),
        "name = \"tiny-clip\"\nembedding_dim = 8\n"
    );
    assert_eq!(
        resolve_model_dir_in(&reg, Some(&root), "tiny-clip").unwrap(),
        dir
    );

    // A second fetch checks the files and downloads nothing.
    let before = server.requests().len();
    let again = fetch(&reg, "tiny-clip", Some(&root), &FetchOptions::default()).unwrap();
    assert!(again.verified && again.files.iter().all(|f| f.already_present));
    assert_eq!(server.requests().len(), before);

    // A file changed on disk no longer counts as verified.
    std::fs::write(dir.join("image.onnx"), b"tampered").unwrap();
    let err = resolve_model_dir_in(&reg, Some(&root), "tiny-clip").unwrap_err();
    assert!(matches!(err, ModelsError::Unverified { .. }), "{err}");
}

#[test]
fn a_partial_download_resumes_with_a_range_request() {
    let weights = Arc::new(data(LEN, 2));
    let server = file_server(weights.clone(), true);
    let reg = registry(&server.url(), &sha256(&weights), LEN);
    let dir = temp_dir("resume");
    std::fs::write(dir.join("image.onnx.part"), &weights[..100_000]).unwrap();
    let report = fetch(&reg, "tiny-clip", None, &options(&dir)).unwrap();
    let ranged: Vec<_> = server
        .requests()
        .into_iter()
        .filter(|r| r.path == "/repo/weights.onnx")
        .collect();
    assert_eq!(ranged.len(), 1);
    assert_eq!(ranged[0].header("range"), Some("bytes=100000-"));
    assert_eq!(report.files[0].resumed_from, 100_000);
    assert_eq!(report.files[0].downloaded, (LEN - 100_000) as u64);
    assert!(report.verified);
    assert_eq!(
        sha256(&std::fs::read(dir.join("image.onnx")).unwrap()),
        sha256(&weights)
    );
}

#[test]
fn a_complete_part_file_is_finished_on_416() {
    let weights = Arc::new(data(LEN, 3));
    let server = file_server(weights.clone(), true);
    let reg = registry(&server.url(), &sha256(&weights), LEN);
    let dir = temp_dir("416");
    std::fs::write(dir.join("image.onnx.part"), &*weights).unwrap();
    let report = fetch(&reg, "tiny-clip", None, &options(&dir)).unwrap();
    assert_eq!(report.files[0].resumed_from, LEN as u64);
    assert_eq!(report.files[0].downloaded, 0);
    assert!(report.verified);
    assert_eq!(std::fs::read(dir.join("image.onnx")).unwrap(), *weights);
}

#[test]
fn a_server_that_ignores_range_restarts_from_zero() {
    let weights = Arc::new(data(LEN, 4));
    let server = file_server(weights.clone(), false);
    let reg = registry(&server.url(), &sha256(&weights), LEN);
    let dir = temp_dir("norange");
    // Garbage in the .part: appending the full body to it would corrupt the file.
    std::fs::write(dir.join("image.onnx.part"), vec![0xAB; 50_000]).unwrap();
    let report = fetch(&reg, "tiny-clip", None, &options(&dir)).unwrap();
    let req = &server.requests()[0];
    assert_eq!(
        req.header("range"),
        Some("bytes=50000-"),
        "it did ask for a range"
    );
    assert_eq!(report.files[0].resumed_from, 0);
    assert_eq!(report.files[0].downloaded, LEN as u64);
    assert_eq!(std::fs::read(dir.join("image.onnx")).unwrap(), *weights);
}

#[test]
fn a_corrupted_download_is_deleted_with_a_clear_error() {
    let good = data(LEN, 5);
    let mut bad = good.clone();
    bad[123_456] ^= 0x01;
    let server = file_server(Arc::new(bad.clone()), true);
    let reg = registry(&server.url(), &sha256(&good), LEN);
    let dir = temp_dir("corrupt");
    let err = fetch(&reg, "tiny-clip", None, &options(&dir)).unwrap_err();
    let msg = err.to_string();
    assert!(matches!(err, ModelsError::Corrupt { .. }), "{msg}");
    assert!(
        msg.contains(&format!(
            "sha256 {}, expected {}",
            sha256(&bad),
            sha256(&good)
        )),
        "{msg}"
    );
    assert!(
        msg.contains("deleted") && msg.contains("run the same command again"),
        "{msg}"
    );
    assert!(!dir.join("image.onnx").exists());
    assert!(!dir.join("image.onnx.part").exists());
    assert!(!dir.join(".gamap-verified.json").exists());

    // A wrong size is corruption too, even without a digest to compare.
    let reg = registry(&server.url(), "", LEN + 1);
    let err = fetch(&reg, "tiny-clip", None, &options(&dir)).unwrap_err();
    assert!(matches!(err, ModelsError::Corrupt { .. }), "{err}");
    assert!(
        err.to_string().contains("300000 bytes, expected 300001"),
        "{err}"
    );
}

#[test]
fn a_server_dying_mid_file_keeps_the_part_and_a_rerun_resumes() {
    let weights = Arc::new(data(LEN, 6));
    let full = file_server(weights.clone(), true);
    let w = weights.clone();
    let dying = Server::start(move |_, _| Reply::new(200, w.to_vec()).close_after(150_000));
    let dir = temp_dir("dies");
    let err = fetch(
        &registry(&dying.url(), &sha256(&weights), LEN),
        "tiny-clip",
        None,
        &options(&dir),
    )
    .unwrap_err();
    let msg = err.to_string();
    assert!(matches!(err, ModelsError::Interrupted { .. }), "{msg}");
    assert!(
        msg.contains("run the same command again to resume"),
        "{msg}"
    );
    assert!(msg.contains("of 300000 bytes"), "{msg}");
    let part = std::fs::metadata(dir.join("image.onnx.part"))
        .unwrap()
        .len();
    assert!(part > 0 && part <= 150_000, "{part}");
    assert!(!dir.join("image.onnx").exists());

    let report = fetch(
        &registry(&full.url(), &sha256(&weights), LEN),
        "tiny-clip",
        None,
        &options(&dir),
    )
    .unwrap();
    assert_eq!(report.files[0].resumed_from, part);
    assert_eq!(
        full.requests()[0].header("range"),
        Some(&*format!("bytes={part}-"))
    );
    assert!(report.verified);
    assert_eq!(std::fs::read(dir.join("image.onnx")).unwrap(), *weights);
}

#[test]
fn unpinned_files_download_but_do_not_verify() {
    let weights = Arc::new(data(LEN, 7));
    let server = file_server(weights.clone(), true);
    let reg = registry(&server.url(), "", 0);
    let root = temp_dir("unpinned");
    let report = fetch(&reg, "tiny-clip", Some(&root), &FetchOptions::default()).unwrap();
    assert!(!report.verified);
    assert!(!report.files[0].pinned && report.files[1].pinned);
    assert_eq!(
        report.files[0].sha256,
        sha256(&weights),
        "the digest to pin"
    );
    let err = resolve_model_dir_in(&reg, Some(&root), "tiny-clip").unwrap_err();
    assert!(
        err.to_string().contains("no pinned sha256 for image.onnx"),
        "{err}"
    );
    let dir = root.join("tiny-clip");
    assert_eq!(
        resolve_model_dir_in(&reg, Some(&root), dir.to_str().unwrap()).unwrap(),
        dir,
        "by path it is usable"
    );
}

#[test]
fn unknown_models_and_missing_files_are_one_sentence() {
    let server = file_server(Arc::new(data(10, 8)), true);
    let reg = registry(&server.url(), "", 0);
    let err = fetch(&reg, "clip-vit-h14", None, &options(&temp_dir("unknown"))).unwrap_err();
    assert_eq!(
        err.to_string(),
        "unknown model 'clip-vit-h14': known models are tiny-clip (see `gamap models list`), or give a model folder path"
    );
    let err = fetch(&Registry::builtin(), "nope", None, &FetchOptions::default()).unwrap_err();
    assert!(
        err.to_string().contains("clip-vit-b32, clip-vit-b32-int8"),
        "{err}"
    );

    let mut reg = reg;
    reg.models[0].files[0].url = format!("{}/repo/missing.onnx", server.url());
    let err = fetch(&reg, "tiny-clip", None, &options(&temp_dir("404"))).unwrap_err();
    assert!(err.to_string().contains("HTTP 404"), "{err}");
}

fn gamap(args: &[&str], env: &[(&str, &str)]) -> (bool, String, String) {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_gamap"));
    cmd.args(args)
        .env_remove("GAMAP_MODELS_REGISTRY")
        .env_remove("GAMAP_MODELS_BASE_URL");
    for (k, v) in env {
        cmd.env(k, v);
    }
    let out = cmd.output().expect("the gamap binary runs");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn the_cli_fetches_through_the_env_overrides() {
    let weights = Arc::new(data(LEN, 9));
    let server = file_server(weights.clone(), true);
    let cache = temp_dir("cli");
    // The registry names a host that does not exist; GAMAP_MODELS_BASE_URL redirects it.
    let text = format!(
        r#"
[[model]]
name = "tiny-clip"
[[model.file]]
name = "image.onnx"
url = "https://models.invalid/repo/weights.onnx"
sha256 = "{}"
[model.manifest]
text = "name = 'tiny-clip'"
"#,
        sha256(&weights)
    );
    let registry_file = cache.join("registry.toml");
    std::fs::write(&registry_file, text).unwrap();
    let env = [
        ("GAMAP_CACHE_DIR", cache.to_str().unwrap()),
        ("GAMAP_MODELS_REGISTRY", registry_file.to_str().unwrap()),
        ("GAMAP_MODELS_BASE_URL", &*server.url()),
    ];
    let dir = cache.join("models").join("tiny-clip");

    let (ok, out, err) = gamap(&["models", "path", "tiny-clip"], &env);
    assert!(
        !ok && err.contains("run `gamap models fetch tiny-clip`"),
        "{out}{err}"
    );
    let (ok, out, err) = gamap(&["models", "fetch", "tiny-clip"], &env);
    assert!(ok, "{err}");
    assert!(
        out.contains(&format!("sha256 {} (verified)", sha256(&weights))),
        "{out}"
    );
    assert!(out.contains("is ready in"), "{out}");
    assert!(
        !err.contains('\r'),
        "no progress bar when stderr is not a terminal: {err:?}"
    );
    assert_eq!(server.requests()[0].path, "/repo/weights.onnx");
    let (ok, out, _) = gamap(&["models", "path", "tiny-clip"], &env);
    assert!(ok);
    assert_eq!(out.trim(), dir.to_str().unwrap());
    let (ok, out, _) = gamap(&["models", "list"], &env);
    assert!(
        ok && out.contains("tiny-clip") && out.contains("verified"),
        "{out}"
    );

    // The built-in registry, nothing fetched: the sentence the perception loader relies on.
    let empty = temp_dir("cli-empty");
    let (ok, _, err) = gamap(
        &["models", "path", "clip-vit-b32"],
        &[("GAMAP_CACHE_DIR", empty.to_str().unwrap())],
    );
    assert!(!ok);
    assert!(
        err.contains(
            "model 'clip-vit-b32' is not downloaded: run `gamap models fetch clip-vit-b32`"
        ),
        "{err}"
    );
}
