//! The LLM attribute client against an in-process OpenAI-compatible mock on 127.0.0.1.

use std::path::PathBuf;
use std::process::Command;
use std::time::{Duration, Instant};

use crate::support::http::{Reply, Request, Server};
use gamap::attributes::AttributeSource;
use gamap::attributes::cache::AttributeCache;
use gamap::attributes::llm::{LlmClient, LlmError};
use gamap::attributes::parse::ParseError;
use gamap::attributes::prompts::Prompts;
use gamap::attributes::{
    AttributeError, CacheMode, Provenance, llm_cache_key, resolve, resolve_llm_with,
};
use gamap::config::Config;

const SYSTEM: &str = "I am a highly intelligent question-answering bot, and I answer questions from a human perspective.";

fn completion(content: &str) -> Reply {
    Reply::json(&serde_json::json!({
        "id": "chatcmpl-1",
        "object": "chat.completion",
        "model": "test-model-0613",
        "choices": [{
            "index": 0,
            "message": {"role": "assistant", "content": content},
            "finish_reason": "stop"
        }]
    }))
}

/// GPT-4-style answers to the paper's two questions, picked by the question asked.
fn paper_answers(request: &Request, _: usize) -> Reply {
    let body: serde_json::Value = serde_json::from_slice(&request.body).expect("JSON request");
    let question = body["messages"][1]["content"].as_str().unwrap_or_default();
    if question.contains("affordance") {
        completion(
            "Certainly! Here is one affordance attribute for a chair:\n\n1. **Sitting**: A chair is designed to support a person in a seated position.",
        )
    } else {
        completion(
            "Here are three geometric part visual features of a chair:\n\n1. **Backrest** - the upright support behind the sitter.\n2. **Seat** - the flat horizontal surface.\n3. **Legs** - usually four vertical supports.\n\nTogether they identify a chair.",
        )
    }
}

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("gamap-llm-{name}-{}", std::process::id()));
    std::fs::remove_dir_all(&dir).ok();
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A config asking the mock, with its own cache folder and an API-key variable nobody sets.
fn config(server: &Server, cache: &std::path::Path) -> Config {
    let mut c = Config::default();
    c.attributes.source = AttributeSource::Llm;
    c.llm.base_url = format!("{}/v1", server.url());
    c.llm.model = "test-model".into();
    c.llm.api_key_env = "GAMAP_TEST_KEY_NEVER_SET".into();
    c.llm.cache_dir = Some(cache.to_path_buf());
    c.llm.timeout_s = 5.0;
    c.llm.retries = 1;
    c
}

fn llm_error(err: AttributeError) -> LlmError {
    match err {
        AttributeError::Llm(e) => e,
        other => panic!("expected an LLM error, got {other:?}"),
    }
}

#[test]
fn a_numbered_answer_gives_exact_lists_and_llm_provenance() {
    let server = Server::start(paper_answers);
    let cache = temp_dir("good");
    let r = resolve(
        config(&server, &cache).attribute_settings(),
        "chair",
        CacheMode::Use,
    )
    .unwrap();
    assert_eq!(r.set.target, "chair");
    assert_eq!(r.set.affordances, ["sitting"]);
    assert_eq!(r.set.geometric, ["backrest", "seat", "legs"]);
    assert_eq!(
        r.set.provenance,
        Provenance::Llm {
            model: "test-model-0613".into()
        }
    );
    // Two requests, as in the paper, with its prompts verbatim.
    let requests = server.requests();
    assert_eq!(requests.len(), 2);
    for (req, question) in requests.iter().zip([
        "For the target object chair, please provide 1 affordance attributes that to the most reflect its characteristics.",
        "Summarize 3 geometric part visual features of the chair which are typically used to identify why it is a chair.",
    ]) {
        assert_eq!(req.method, "POST");
        assert_eq!(req.path, "/v1/chat/completions");
        assert_eq!(req.header("content-type"), Some("application/json"));
        assert_eq!(req.header("authorization"), None, "no key, no header");
        let body: serde_json::Value = serde_json::from_slice(&req.body).unwrap();
        assert_eq!(body["model"], "test-model");
        assert_eq!(body["temperature"], 0.0);
        assert_eq!(body["messages"][0]["role"], "system");
        assert_eq!(body["messages"][0]["content"], SYSTEM);
        assert_eq!(body["messages"][1]["role"], "user");
        assert_eq!(body["messages"][1]["content"], question);
    }
    // The cache file holds the raw answers and the lists.
    let file = r.cache_file.expect("written to the cache");
    assert!(file.starts_with(&cache));
    let entry: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&file).unwrap()).unwrap();
    assert!(
        entry["raw_geometric"]
            .as_str()
            .unwrap()
            .contains("**Backrest** - the upright")
    );
    assert_eq!(
        entry["geometric"],
        serde_json::json!(["backrest", "seat", "legs"])
    );
    assert_eq!(entry["key"]["model"], "test-model");
    assert!(entry["created_unix"].as_u64().unwrap() > 1_600_000_000);
}

#[test]
fn the_second_call_is_served_from_the_cache_and_a_changed_prompt_misses_it() {
    let server = Server::start(paper_answers);
    let cache = temp_dir("cache");
    let mut c = config(&server, &cache);
    let first = resolve(c.attribute_settings(), "chair", CacheMode::Use).unwrap();
    assert_eq!(server.requests().len(), 2);
    let second = resolve(c.attribute_settings(), "chair", CacheMode::Use).unwrap();
    assert_eq!(server.requests().len(), 2, "a cache hit asks nothing");
    assert_eq!(
        second.set.provenance,
        Provenance::Cache {
            model: "test-model-0613".into()
        }
    );
    assert_eq!(second.set.channels(), first.set.channels());
    assert_eq!(second.cache_file, first.cache_file);

    // --no-cache asks again.
    resolve(c.attribute_settings(), "chair", CacheMode::Bypass).unwrap();
    assert_eq!(server.requests().len(), 4);

    // An edited geometric template is a different question: a miss, then its own entry.
    let prompts = temp_dir("cache-prompts");
    std::fs::write(
        prompts.join("geometric.txt"),
        "List {n} visible parts of a {target}, one per line.",
    )
    .unwrap();
    c.llm.prompts_dir = Some(prompts.clone());
    let edited = resolve(c.attribute_settings(), "chair", CacheMode::Use).unwrap();
    assert_eq!(server.requests().len(), 6);
    assert!(matches!(edited.set.provenance, Provenance::Llm { .. }));
    assert!(
        server.requests()[5]
            .text()
            .contains("List 3 visible parts of a chair")
    );
    assert_ne!(edited.cache_file, first.cache_file);
    let files = std::fs::read_dir(&cache).unwrap().count();
    assert_eq!(files, 2);

    // A template without {n} is refused before anything is sent.
    std::fs::write(prompts.join("geometric.txt"), "Parts of a {target}?").unwrap();
    let err = resolve(c.attribute_settings(), "chair", CacheMode::Use)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("{n}") && err.contains("geometric.txt"),
        "{err}"
    );
    assert_eq!(server.requests().len(), 6);
}

#[test]
fn a_corrupt_cache_file_is_ignored_with_a_warning_and_rewritten() {
    let server = Server::start(paper_answers);
    let cache = temp_dir("corrupt");
    let c = config(&server, &cache);
    let file = resolve(c.attribute_settings(), "chair", CacheMode::Use)
        .unwrap()
        .cache_file
        .unwrap();
    std::fs::write(&file, "{\"key\": 3").unwrap();
    let again = resolve(c.attribute_settings(), "chair", CacheMode::Use).unwrap();
    assert!(matches!(again.set.provenance, Provenance::Llm { .. }));
    assert!(
        again
            .notes
            .iter()
            .any(|n| n.contains("ignoring") && n.contains("rewriting")),
        "{:?}",
        again.notes
    );
    let third = resolve(c.attribute_settings(), "chair", CacheMode::Use).unwrap();
    assert!(matches!(third.set.provenance, Provenance::Cache { .. }));
    assert_eq!(server.requests().len(), 4);
}

#[test]
fn malformed_replies_are_one_sentence() {
    for (body, expect) in [
        ("<html>502 Bad Gateway</html>", "not JSON"),
        (
            r#"{"id": "x", "object": "chat.completion"}"#,
            "no \"choices\"",
        ),
        (
            r#"{"choices": [{"message": {"role": "assistant", "content": ""}}]}"#,
            "no message content",
        ),
    ] {
        let server = Server::scripted(vec![Reply::new(200, body)]);
        let cache = temp_dir("malformed");
        let err = llm_error(
            resolve(
                config(&server, &cache).attribute_settings(),
                "chair",
                CacheMode::Use,
            )
            .unwrap_err(),
        );
        let msg = err.to_string();
        assert!(matches!(err, LlmError::Malformed { .. }), "{msg}");
        assert!(msg.contains(expect), "{msg}");
        assert!(msg.contains("OpenAI-compatible"), "{msg}");
        assert_eq!(
            server.requests().len(),
            1,
            "a malformed reply is not retried"
        );
        assert_eq!(msg.lines().count(), 1, "{msg}");
    }
}

#[test]
fn an_answer_without_a_list_quotes_it() {
    let server = Server::scripted(vec![completion("1. Seat\n2. Backrest")]);
    let cache = temp_dir("toofew");
    let mut c = config(&server, &cache);
    c.attributes.affordances = 0;
    let err = llm_error(resolve(c.attribute_settings(), "chair", CacheMode::Use).unwrap_err());
    let msg = err.to_string();
    assert!(
        matches!(
            err,
            LlmError::Answer {
                source: ParseError::TooFew { .. },
                ..
            }
        ),
        "{msg}"
    );
    assert!(
        msg.contains("2 of the 3") && msg.contains("seat, backrest"),
        "{msg}"
    );
    assert_eq!(
        server.requests().len(),
        1,
        "N_a = 0 asks only the geometric question"
    );
    assert_eq!(
        std::fs::read_dir(&cache).unwrap().count(),
        0,
        "failures are not cached"
    );
}

#[test]
fn http_500_then_success_retries_once() {
    let server = Server::scripted(vec![
        Reply::new(500, r#"{"error": {"message": "model overloaded"}}"#),
        completion("- sitting"),
    ]);
    let mut c = config(&server, &temp_dir("retry"));
    c.llm.retries = 2;
    let client = LlmClient::new(&c.llm)
        .unwrap()
        .with_backoff(Duration::from_millis(20));
    let answer = client.chat("system", "question").unwrap();
    assert_eq!(answer.content, "- sitting");
    assert_eq!(answer.model, "test-model-0613");
    assert_eq!(server.requests().len(), 2);

    // Retries are bounded: three 503s with retries = 2 give up with the server's message.
    let server = Server::scripted(vec![Reply::new(503, "upstream busy")]);
    let mut c = config(&server, &temp_dir("retry2"));
    c.llm.retries = 2;
    let err = LlmClient::new(&c.llm)
        .unwrap()
        .with_backoff(Duration::from_millis(10))
        .chat("s", "q")
        .unwrap_err()
        .to_string();
    assert_eq!(server.requests().len(), 3);
    assert!(
        err.contains("HTTP 503") && err.contains("upstream busy"),
        "{err}"
    );
}

#[test]
fn a_429_waits_as_retry_after_says() {
    let server = Server::scripted(vec![
        Reply::new(429, "slow down").header("Retry-After", "1"),
        completion("1. sitting"),
    ]);
    let c = config(&server, &temp_dir("429"));
    let t = Instant::now();
    let answer = LlmClient::new(&c.llm)
        .unwrap()
        .with_backoff(Duration::from_millis(1))
        .chat("s", "q")
        .unwrap();
    assert_eq!(answer.content, "1. sitting");
    assert!(
        t.elapsed() >= Duration::from_millis(950),
        "{:?}",
        t.elapsed()
    );
}

#[test]
fn a_server_slower_than_the_timeout_fails_in_bounded_time() {
    let server = Server::scripted(vec![completion("1. sitting").delay(Duration::from_secs(4))]);
    let mut c = config(&server, &temp_dir("timeout"));
    c.llm.timeout_s = 0.5;
    c.llm.retries = 1;
    let client = LlmClient::new(&c.llm)
        .unwrap()
        .with_backoff(Duration::from_millis(10));
    let t = Instant::now();
    let err = client.chat("s", "q").unwrap_err();
    let elapsed = t.elapsed();
    let msg = err.to_string();
    assert!(
        matches!(err, LlmError::Timeout { attempts: 2, .. }),
        "{msg}"
    );
    assert!(
        msg.contains("within 0.5 s") && msg.contains("timeout_s"),
        "{msg}"
    );
    assert!(elapsed < Duration::from_secs(3), "took {elapsed:?}");
    assert!(
        elapsed >= Duration::from_millis(900),
        "two tries of 0.5 s: {elapsed:?}"
    );
    assert_eq!(server.requests().len(), 2);
}

#[test]
fn an_unreachable_server_names_the_url_and_the_setting() {
    // A port that was free a moment ago: nothing listens there.
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let mut c = Config::default();
    c.attributes.source = AttributeSource::Llm;
    c.llm.base_url = format!("http://127.0.0.1:{port}/v1");
    c.llm.retries = 0;
    c.llm.cache_dir = Some(temp_dir("unreachable"));
    let msg = resolve(c.attribute_settings(), "chair", CacheMode::Use)
        .unwrap_err()
        .to_string();
    assert!(
        msg.contains(&format!("http://127.0.0.1:{port}/v1/chat/completions")),
        "{msg}"
    );
    assert!(
        msg.contains("is the server running? set --llm / [llm] base_url"),
        "{msg}"
    );
}

#[test]
fn refusals_are_reported_as_refusals() {
    for reply in [
        completion("I'm sorry, but I can't help with that request."),
        Reply::json(&serde_json::json!({
            "model": "test-model",
            "choices": [{"message": {"role": "assistant", "content": null,
                         "refusal": "I can't assist with that."}}]
        })),
    ] {
        let server = Server::scripted(vec![reply]);
        let err = llm_error(
            resolve(
                config(&server, &temp_dir("refusal")).attribute_settings(),
                "chair",
                CacheMode::Use,
            )
            .unwrap_err(),
        );
        let msg = err.to_string();
        assert!(
            matches!(
                err,
                LlmError::Answer {
                    source: ParseError::Refusal { .. },
                    ..
                }
            ),
            "{msg}"
        );
        assert!(
            msg.contains("refusal") && msg.contains("affordance prompt"),
            "{msg}"
        );
        assert!(msg.contains("can't"), "the excerpt is quoted: {msg}");
    }
}

#[test]
fn http_401_is_not_retried_and_points_at_the_key_variable() {
    let server = Server::scripted(vec![Reply::new(
        401,
        r#"{"error": {"message": "Incorrect API key provided.", "code": "invalid_api_key"}}"#,
    )]);
    let mut c = config(&server, &temp_dir("401"));
    c.llm.retries = 3;
    let msg = resolve(c.attribute_settings(), "chair", CacheMode::Use)
        .unwrap_err()
        .to_string();
    assert_eq!(server.requests().len(), 1);
    assert!(
        msg.contains("HTTP 401") && msg.contains("Incorrect API key provided."),
        "{msg}"
    );
    assert!(
        msg.contains("GAMAP_TEST_KEY_NEVER_SET") && msg.contains("is not set"),
        "{msg}"
    );
}

fn gamap(args: &[&str], env: &[(&str, &str)]) -> (bool, String, String) {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_gamap"));
    cmd.args(args);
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

/// Every file under `dir`, concatenated.
fn all_file_text(dir: &std::path::Path) -> String {
    let mut text = String::new();
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        text += &std::fs::read_to_string(&path).unwrap_or_default();
    }
    text
}

#[test]
fn the_api_key_reaches_the_server_and_nothing_else() {
    const KEY: &str = "sk-test-1-Zq8vN3pLw0";
    // A server that echoes the key back in its error, as some do.
    let server = Server::start(|request, i| {
        if i == 0 {
            Reply::new(
                401,
                format!(
                    r#"{{"error": {{"message": "Incorrect API key provided: {}"}}}}"#,
                    request.header("authorization").unwrap_or_default()
                ),
            )
        } else {
            paper_answers(request, i)
        }
    });
    let cache = temp_dir("key");
    let config_file = cache.join("gamap.toml");
    let mut c = config(&server, &cache.join("attributes"));
    c.llm.api_key_env = "GAMAP_TEST_KEY_1".into();
    std::fs::write(&config_file, c.to_toml()).unwrap();
    let args = [
        "attrs",
        "--target",
        "chair",
        "--config",
        config_file.to_str().unwrap(),
    ];
    let env = [("GAMAP_TEST_KEY_1", KEY)];

    let (ok, out, err) = gamap(&args, &env);
    assert!(!ok);
    assert!(
        err.contains("HTTP 401") && err.contains("GAMAP_TEST_KEY_1"),
        "{err}"
    );
    assert!(
        err.contains("<redacted>"),
        "the echoed key is redacted: {err}"
    );
    let (ok, out2, err2) = gamap(&args, &env);
    assert!(ok, "{err2}");
    assert!(out2.contains("backrest, seat, legs"), "{out2}");
    let (ok, out3, err3) = gamap(&[&args[..], &["--json"]].concat(), &env);
    assert!(ok, "{err3}");
    assert!(
        out3.contains("\"cache\""),
        "the third run is a cache hit: {out3}"
    );

    let requests = server.requests();
    assert_eq!(requests.len(), 3);
    for r in &requests {
        assert_eq!(r.header("authorization"), Some(&*format!("Bearer {KEY}")));
    }
    for (what, text) in [
        ("stdout", out + &out2 + &out3),
        ("stderr", err + &err2 + &err3),
        ("cache files", all_file_text(&cache.join("attributes"))),
        (
            "config file",
            std::fs::read_to_string(&config_file).unwrap(),
        ),
    ] {
        assert!(!text.contains(KEY), "the key leaked into {what}: {text}");
        assert!(
            !text.contains("Zq8vN3pLw0"),
            "part of the key leaked into {what}"
        );
    }

    // In-process: the error value and the client's Debug hide it too.
    let client = LlmClient::with_api_key(&c.llm, Some(KEY.into())).unwrap();
    assert!(client.has_api_key());
    assert!(!format!("{client:?}").contains(KEY));
    let echo = Server::start(|request, _| {
        Reply::new(
            403,
            format!(
                "forbidden for {}",
                request.header("authorization").unwrap_or_default()
            ),
        )
    });
    let mut c2 = c.clone();
    c2.llm.base_url = format!("{}/v1", echo.url());
    let err = LlmClient::with_api_key(&c2.llm, Some(KEY.into()))
        .unwrap()
        .chat("s", "q")
        .unwrap_err();
    assert!(!err.to_string().contains(KEY), "{err}");
    assert!(!format!("{err:?}").contains(KEY), "{err:?}");
    assert!(
        echo.requests()[0].raw().contains(KEY),
        "the server did get it"
    );
}

#[test]
fn the_cli_without_an_llm_prints_the_curated_lists_and_says_so() {
    let (ok, out, err) = gamap(
        &["attrs", "--target", "chair", "--na", "1", "--ng", "3"],
        &[],
    );
    assert!(ok, "{err}");
    assert!(out.contains("source: curated"), "{out}");
    assert!(
        out.contains("affordances (1): sitting")
            && out.contains("geometric parts (3): chair backrest, chair seat, chair leg"),
        "{out}"
    );
    assert!(err.contains("no LLM configured"), "{err}");

    let (ok, _, err) = gamap(&["attrs", "--target", "coffee machine"], &[]);
    assert!(!ok);
    assert!(
        err.contains("no curated attribute list for 'coffee machine'"),
        "{err}"
    );
    assert!(err.contains("--llm"), "{err}");
}

#[test]
fn the_cli_asks_the_llm_for_any_object_and_prints_json() {
    let server = Server::start(|_, _| completion("1. Brewing coffee\n2. Dispensing hot water"));
    let cache = temp_dir("cli-json");
    let url = format!("{}/v1", server.url());
    let (ok, out, err) = gamap(
        &[
            "attrs",
            "--target",
            "Coffee Machine",
            "--na",
            "2",
            "--ng",
            "0",
            "--llm",
            &url,
            "--model",
            "m",
            "--json",
        ],
        &[
            ("GAMAP_CACHE_DIR", cache.to_str().unwrap()),
            ("OPENAI_API_KEY", ""),
        ],
    );
    assert!(ok, "{err}");
    let json: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(json["attributes"]["target"], "coffee machine");
    assert_eq!(
        json["attributes"]["affordances"],
        serde_json::json!(["brewing coffee", "dispensing hot water"])
    );
    assert_eq!(
        json["attributes"]["provenance"]["llm"]["model"],
        "test-model-0613"
    );
    let file = PathBuf::from(json["cache_file"].as_str().unwrap());
    assert!(
        file.starts_with(cache.join("attributes")),
        "{}",
        file.display()
    );
    assert_eq!(server.requests().len(), 1);
}

#[test]
fn eval_with_an_llm_source_asks_once_per_target() {
    let server = Server::start(paper_answers);
    let dir = temp_dir("eval");
    let mut c = config(&server, &dir.join("attributes"));
    c.llm.retries = 0;
    let config_file = dir.join("gamap.toml");
    std::fs::write(&config_file, c.to_toml()).unwrap();
    let cfg = config_file.to_str().unwrap();
    let out = dir.join("results");
    // The first 7 val-mini episodes: 5 targets, tv_monitor three times; two workers race.
    let (ok, stdout, stderr) = gamap(
        &[
            "eval",
            "--split",
            "val-mini",
            "--limit",
            "7",
            "--jobs",
            "2",
            "--quiet",
            "--config",
            cfg,
            "--out",
            out.to_str().unwrap(),
        ],
        &[],
    );
    assert!(ok, "{stdout}{stderr}");
    assert!(stdout.contains("7 episodes: 7 run now"), "{stdout}");
    let requests = server.requests();
    let mut asked: Vec<String> = requests
        .iter()
        .map(|r| {
            let body: serde_json::Value = serde_json::from_slice(&r.body).unwrap();
            let q = body["messages"][1]["content"].as_str().unwrap().to_string();
            let target = q
                .strip_prefix("For the target object ")
                .and_then(|t| t.split(", please").next())
                .or_else(|| {
                    q.split("features of the ")
                        .nth(1)
                        .and_then(|t| t.split(" which").next())
                })
                .unwrap();
            target.to_string()
        })
        .collect();
    asked.sort();
    assert_eq!(
        asked,
        [
            "bed",
            "bed",
            "chair",
            "chair",
            "sofa",
            "sofa",
            "toilet",
            "toilet",
            "tv monitor",
            "tv monitor"
        ],
        "two questions per target, once per target"
    );
    assert_eq!(
        stderr
            .matches("attributes for tv_monitor (llm, model test-model-0613")
            .count(),
        1,
        "{stderr}"
    );

    // A later run finds the answers in the cache and asks nothing.
    let (ok, stdout, stderr) = gamap(
        &[
            "run",
            "--split",
            "val-mini",
            "--episode",
            "1000-0",
            "--config",
            cfg,
        ],
        &[],
    );
    assert!(ok, "{stdout}{stderr}");
    assert!(
        stderr.contains("attributes for chair (cached llm answer"),
        "{stderr}"
    );
    assert_eq!(server.requests().len(), 10);
}

#[test]
fn refresh_asks_again_and_replaces_the_cached_answer() {
    // The first round names legs, later rounds feet.
    let server = Server::start(|request: &Request, i: usize| {
        let reply = paper_answers(request, i);
        if i < 2 {
            return reply;
        }
        let body: serde_json::Value = serde_json::from_slice(&request.body).unwrap();
        let question = body["messages"][1]["content"].as_str().unwrap_or_default();
        if question.contains("affordance") {
            reply
        } else {
            completion("1. Backrest\n2. Seat\n3. Feet")
        }
    });
    let cache = temp_dir("refresh");
    let c = config(&server, &cache);
    let first = resolve(c.attribute_settings(), "chair", CacheMode::Use).unwrap();
    assert_eq!(first.set.geometric, ["backrest", "seat", "legs"]);
    // The key the panel looks answers up by names the file resolve wrote.
    let prompts = Prompts::from_dir(None).unwrap();
    let key = llm_cache_key(c.attribute_settings(), &prompts, "chair");
    assert_eq!(
        first.cache_file,
        Some(AttributeCache::new(cache.clone()).path(&key))
    );

    let refreshed = resolve_llm_with(
        c.attribute_settings(),
        &prompts,
        "chair",
        CacheMode::Refresh,
    )
    .unwrap();
    assert_eq!(
        server.requests().len(),
        4,
        "refresh ignored the cached answer"
    );
    assert!(matches!(refreshed.set.provenance, Provenance::Llm { .. }));
    assert_eq!(refreshed.set.geometric, ["backrest", "seat", "feet"]);
    // The cache now holds the new answer, in the same file.
    let again = resolve(c.attribute_settings(), "chair", CacheMode::Use).unwrap();
    assert_eq!(server.requests().len(), 4);
    assert_eq!(again.set.geometric, ["backrest", "seat", "feet"]);
    assert_eq!(again.cache_file, first.cache_file);
}
