//! An OpenAI-compatible chat-completions client (OpenAI, Ollama, vLLM, llama.cpp, …) that asks
//! the paper's two questions per target: N_a affordances, N_g geometric parts.
//!
//! The API key comes only from the environment variable named in `[llm] api_key_env`; it is
//! sent in the `Authorization` header (marked sensitive) and never appears in errors, `Debug`
//! output or caches: any server message that echoes it is redacted.

use std::fmt;
use std::time::Duration;

use reqwest::header::{AUTHORIZATION, CONTENT_TYPE, HeaderValue, RETRY_AFTER};

use super::parse::{ParseError, excerpt, parse_attributes};
use super::prompts::RenderedPrompts;
use crate::attributes::LlmConfig;

/// Longest server message quoted in an error.
const MESSAGE_CHARS: usize = 200;
/// Longest wait between tries, whatever the backoff or `Retry-After` says.
const MAX_BACKOFF: Duration = Duration::from_secs(10);

/// Which of the paper's two questions.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Question {
    /// "… please provide N_a affordance attributes …"
    Affordance,
    /// "Summarize N_g geometric part visual features …"
    Geometric,
}

impl Question {
    /// "affordance" or "geometric", as in the prompt file names.
    pub fn name(self) -> &'static str {
        match self {
            Question::Affordance => "affordance",
            Question::Geometric => "geometric",
        }
    }
}

/// Why the LLM gave no attributes. Each message is one sentence that says what to do.
#[derive(Debug, thiserror::Error)]
pub enum LlmError {
    /// `[llm]` settings that cannot work.
    #[error("the [llm] settings are not usable: {0}")]
    Config(String),
    /// A hosted API that needs a key, and the key's variable is empty.
    #[error(
        "no API key for {url}: set the environment variable {env} (or name another one with [llm] api_key_env)"
    )]
    MissingKey {
        /// Server.
        url: String,
        /// The variable's name.
        env: String,
    },
    /// No connection.
    #[error(
        "cannot reach the LLM server at {url} ({cause}; tries: {attempts}): is the server running? set --llm / [llm] base_url"
    )]
    Unreachable {
        /// Endpoint.
        url: String,
        /// The innermost cause.
        cause: String,
        /// Tries made.
        attempts: u32,
    },
    /// No answer in time.
    #[error(
        "the LLM server at {url} did not answer within {secs} s (tries: {attempts}): raise [llm] timeout_s or check the server's load"
    )]
    Timeout {
        /// Endpoint.
        url: String,
        /// The per-request limit.
        secs: f64,
        /// Tries made.
        attempts: u32,
    },
    /// An HTTP error status.
    #[error("the LLM server at {url} answered HTTP {status}: \"{message}\"; {hint}")]
    Http {
        /// Endpoint.
        url: String,
        /// Status code.
        status: u16,
        /// The server's own message, truncated and redacted.
        message: String,
        /// What to do about it.
        hint: String,
    },
    /// A body that is not a chat completion.
    #[error(
        "the LLM server at {url} sent a reply that is not an OpenAI chat completion ({detail}); check that [llm] base_url points at an OpenAI-compatible /v1 endpoint"
    )]
    Malformed {
        /// Endpoint.
        url: String,
        /// What is wrong, with a short excerpt.
        detail: String,
    },
    /// A chat completion whose text gives no attributes.
    #[error("{}", answer_message(model, *question, source))]
    Answer {
        /// Model that answered.
        model: String,
        /// Which question.
        question: Question,
        /// What the parser found.
        source: ParseError,
    },
}

fn answer_message(model: &str, question: Question, source: &ParseError) -> String {
    let q = question.name();
    let advice = match source {
        ParseError::Refusal { .. } => {
            format!("try another model or reword prompts/{q}.txt (--prompts DIR)")
        }
        ParseError::TooFew { .. } => format!(
            "ask again with --no-cache, lower the count, or reword prompts/{q}.txt (--prompts DIR)"
        ),
        ParseError::NoList { .. } => {
            format!("reword prompts/{q}.txt (--prompts DIR) so it asks for a numbered list")
        }
    };
    format!("the answer of model '{model}' to the {q} prompt {source}: {advice}")
}

/// The API key; its `Debug` never shows it.
#[derive(Clone)]
struct ApiKey(String);

impl fmt::Debug for ApiKey {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("ApiKey(<redacted>)")
    }
}

/// One chat completion.
#[derive(Clone, Debug, PartialEq)]
pub struct ChatAnswer {
    /// The assistant's text.
    pub content: String,
    /// The model the server says answered (the requested one when it does not say).
    pub model: String,
    /// A refusal the server flagged (`message.refusal`, `finish_reason = "content_filter"`).
    pub refusal: Option<String>,
}

/// Both answers for one target, raw and parsed.
#[derive(Clone, Debug, PartialEq)]
pub struct Generated {
    /// N_a affordance names.
    pub affordances: Vec<String>,
    /// N_g geometric-part names.
    pub geometric: Vec<String>,
    /// The affordance answer as the model wrote it ("" when N_a = 0 and nothing was asked).
    pub raw_affordance: String,
    /// The geometric answer as the model wrote it.
    pub raw_geometric: String,
    /// The model that answered.
    pub model: String,
}

/// A blocking OpenAI-compatible chat-completions client.
pub struct LlmClient {
    base_url: String,
    model: String,
    api_key_env: String,
    api_key: Option<ApiKey>,
    temperature: f64,
    retries: u32,
    timeout_s: f64,
    backoff: Duration,
    http: reqwest::blocking::Client,
}

impl fmt::Debug for LlmClient {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("LlmClient")
            .field("base_url", &self.base_url)
            .field("model", &self.model)
            .field("api_key_env", &self.api_key_env)
            .field("api_key", &self.api_key)
            .field("temperature", &self.temperature)
            .field("retries", &self.retries)
            .field("timeout_s", &self.timeout_s)
            .finish()
    }
}

/// How one try ended badly.
enum Failure {
    /// Worth another try (after at least this long, when the server said so).
    Transient(LlmError, Option<Duration>),
    /// Trying again cannot help.
    Final(LlmError),
}

impl LlmClient {
    /// A client for `config`, with the API key read from the variable `config.api_key_env`.
    pub fn new(config: &LlmConfig) -> Result<Self, LlmError> {
        let key = std::env::var(&config.api_key_env).ok();
        Self::with_api_key(config, key)
    }

    /// A client for `config` with an explicit key (`None` or "" sends no `Authorization`).
    pub fn with_api_key(config: &LlmConfig, api_key: Option<String>) -> Result<Self, LlmError> {
        let base_url = config.base_url.trim().trim_end_matches('/').to_string();
        let parsed = reqwest::Url::parse(&base_url).map_err(|e| {
            LlmError::Config(format!(
                "base_url '{base_url}' is not a URL ({e}); use e.g. http://127.0.0.1:11434/v1"
            ))
        })?;
        if !matches!(parsed.scheme(), "http" | "https") {
            return Err(LlmError::Config(format!(
                "base_url '{base_url}' must start with http:// or https://"
            )));
        }
        if config.model.trim().is_empty() {
            return Err(LlmError::Config(
                "model is empty; set [llm] model or --model".into(),
            ));
        }
        for (name, v) in [
            ("timeout_s", config.timeout_s),
            ("connect_timeout_s", config.connect_timeout_s),
        ] {
            if !(v.is_finite() && v > 0.0 && v < 86_400.0) {
                return Err(LlmError::Config(format!(
                    "{name} = {v} must be a positive number of seconds"
                )));
            }
        }
        if !(config.temperature.is_finite() && (0.0..=2.0).contains(&config.temperature)) {
            return Err(LlmError::Config(format!(
                "temperature = {} must lie in 0..=2",
                config.temperature
            )));
        }
        let api_key = api_key
            .map(|k| k.trim().to_string())
            .filter(|k| !k.is_empty())
            .map(ApiKey);
        if api_key.is_none() && parsed.host_str() == Some("api.openai.com") {
            return Err(LlmError::MissingKey {
                url: base_url,
                env: config.api_key_env.clone(),
            });
        }
        let mut builder = gamap_task::http::client_builder()
            .timeout(Duration::from_secs_f64(config.timeout_s))
            .connect_timeout(Duration::from_secs_f64(
                config.connect_timeout_s.min(config.timeout_s),
            ))
            .user_agent(concat!("gamap/", env!("CARGO_PKG_VERSION")));
        if is_loopback(&parsed) {
            // A local server (Ollama, vLLM, llama.cpp, tests) is never behind a proxy.
            builder = builder.no_proxy();
        }
        let http = builder
            .build()
            .map_err(|e| LlmError::Config(format!("cannot build the HTTP client: {e}")))?;
        Ok(Self {
            base_url,
            model: config.model.trim().to_string(),
            api_key_env: config.api_key_env.clone(),
            api_key,
            temperature: config.temperature,
            retries: config.retries,
            timeout_s: config.timeout_s,
            backoff: Duration::from_millis(500),
            http,
        })
    }

    /// The same client with another first backoff (doubling with each further try).
    pub fn with_backoff(mut self, first: Duration) -> Self {
        self.backoff = first;
        self
    }

    /// `{base_url}/chat/completions`.
    pub fn endpoint(&self) -> String {
        format!("{}/chat/completions", self.base_url)
    }

    /// The base URL requests go to.
    pub fn base_url(&self) -> &str {
        &self.base_url
    }

    /// The model asked for.
    pub fn model(&self) -> &str {
        &self.model
    }

    /// The sampling temperature.
    pub fn temperature(&self) -> f64 {
        self.temperature
    }

    /// True when a key will be sent.
    pub fn has_api_key(&self) -> bool {
        self.api_key.is_some()
    }

    /// Asks both questions of `prompts` (a question whose count is 0 is not asked).
    pub fn generate(
        &self,
        prompts: &RenderedPrompts,
        n_affordances: usize,
        n_geometric: usize,
    ) -> Result<Generated, LlmError> {
        let mut model = self.model.clone();
        let mut ask = |question: Question, user: &str, n: usize| {
            if n == 0 {
                return Ok((Vec::new(), String::new()));
            }
            let answer = self.chat(&prompts.system, user)?;
            model = answer.model.clone();
            let parsed = match &answer.refusal {
                Some(refusal) => Err(ParseError::Refusal {
                    excerpt: excerpt(refusal),
                }),
                None => parse_attributes(&answer.content, n),
            };
            parsed
                .map(|list| (list, answer.content.clone()))
                .map_err(|source| LlmError::Answer {
                    model: answer.model.clone(),
                    question,
                    source,
                })
        };
        let (affordances, raw_affordance) =
            ask(Question::Affordance, &prompts.affordance, n_affordances)?;
        let (geometric, raw_geometric) = ask(Question::Geometric, &prompts.geometric, n_geometric)?;
        Ok(Generated {
            affordances,
            geometric,
            raw_affordance,
            raw_geometric,
            model,
        })
    }

    /// One chat completion (system + user message), with bounded retries on connection
    /// failures, timeouts, HTTP 429 and 5xx.
    pub fn chat(&self, system: &str, user: &str) -> Result<ChatAnswer, LlmError> {
        let body = serde_json::json!({
            "model": self.model,
            "messages": [
                {"role": "system", "content": system},
                {"role": "user", "content": user},
            ],
            "temperature": self.temperature,
        });
        let body = serde_json::to_vec(&body).expect("a JSON value always serialises");
        let mut attempt = 1;
        loop {
            match self.try_once(&body, attempt) {
                Ok(answer) => return Ok(answer),
                Err(Failure::Transient(_, after)) if attempt <= self.retries => {
                    let doubled = self.backoff.saturating_mul(1 << (attempt - 1).min(16));
                    std::thread::sleep(after.unwrap_or(doubled).min(MAX_BACKOFF));
                    attempt += 1;
                }
                Err(Failure::Transient(err, _)) | Err(Failure::Final(err)) => return Err(err),
            }
        }
    }

    fn try_once(&self, body: &[u8], attempt: u32) -> Result<ChatAnswer, Failure> {
        let url = self.endpoint();
        let mut request = self
            .http
            .post(&url)
            .header(CONTENT_TYPE, "application/json")
            .body(body.to_vec());
        if let Some(key) = &self.api_key {
            let mut value = HeaderValue::from_str(&format!("Bearer {}", key.0)).map_err(|_| {
                Failure::Final(LlmError::Config(format!(
                    "the API key in {} has characters that cannot go in an HTTP header",
                    self.api_key_env
                )))
            })?;
            value.set_sensitive(true);
            request = request.header(AUTHORIZATION, value);
        }
        let transport = |e: reqwest::Error| {
            if e.is_timeout() {
                Failure::Transient(
                    LlmError::Timeout {
                        url: url.clone(),
                        secs: self.timeout_s,
                        attempts: attempt,
                    },
                    None,
                )
            } else {
                Failure::Transient(
                    LlmError::Unreachable {
                        url: url.clone(),
                        cause: self.redact(&root_cause(&e)),
                        attempts: attempt,
                    },
                    None,
                )
            }
        };
        let response = request.send().map_err(transport)?;
        let status = response.status().as_u16();
        let retry_after = response
            .headers()
            .get(RETRY_AFTER)
            .and_then(|v| v.to_str().ok())
            .and_then(|v| v.trim().parse::<f64>().ok())
            .filter(|s| s.is_finite() && *s >= 0.0)
            .map(Duration::from_secs_f64);
        let bytes = response.bytes().map_err(transport)?;
        if !(200..300).contains(&status) {
            let err = LlmError::Http {
                url: url.clone(),
                status,
                message: self.redact(&server_message(&bytes)),
                hint: self.hint(status),
            };
            return Err(if status == 429 || status >= 500 {
                Failure::Transient(err, retry_after)
            } else {
                Failure::Final(err)
            });
        }
        self.read_completion(&url, &bytes).map_err(Failure::Final)
    }

    /// The answer in a chat-completions response body (one sentence when it has none); public
    /// for the fuzzer of outside input.
    pub fn read_completion(&self, url: &str, bytes: &[u8]) -> Result<ChatAnswer, LlmError> {
        let malformed = |detail: String| LlmError::Malformed {
            url: url.to_string(),
            detail: self.redact(&detail),
        };
        let text = String::from_utf8_lossy(bytes);
        let value: serde_json::Value = serde_json::from_slice(bytes)
            .map_err(|e| malformed(format!("not JSON: {e}; it starts \"{}\"", excerpt(&text))))?;
        let choice = value
            .get("choices")
            .and_then(|c| c.as_array())
            .and_then(|c| c.first())
            .ok_or_else(|| {
                malformed(format!(
                    "no \"choices\" in \"{}\"",
                    excerpt(&value.to_string())
                ))
            })?;
        let message = choice.get("message");
        let content = match message.and_then(|m| m.get("content")) {
            Some(serde_json::Value::String(s)) => s.clone(),
            // Content as a list of parts: [{"type": "text", "text": "..."}].
            Some(serde_json::Value::Array(parts)) => parts
                .iter()
                .filter_map(|p| p.get("text").and_then(|t| t.as_str()))
                .collect::<Vec<_>>()
                .join("\n"),
            _ => choice
                .get("text")
                .and_then(|t| t.as_str())
                .unwrap_or_default()
                .to_string(),
        };
        let refusal = message
            .and_then(|m| m.get("refusal"))
            .and_then(|r| r.as_str())
            .filter(|r| !r.trim().is_empty())
            .map(str::to_string)
            .or_else(|| {
                (choice.get("finish_reason").and_then(|f| f.as_str()) == Some("content_filter"))
                    .then(|| format!("content filtered: {content}"))
            });
        if content.trim().is_empty() && refusal.is_none() {
            return Err(malformed(format!(
                "the first choice has no message content: \"{}\"",
                excerpt(&choice.to_string())
            )));
        }
        let model = value
            .get("model")
            .and_then(|m| m.as_str())
            .filter(|m| !m.trim().is_empty())
            .unwrap_or(&self.model)
            .to_string();
        Ok(ChatAnswer {
            content,
            model,
            refusal,
        })
    }

    /// What to do about an HTTP error status.
    fn hint(&self, status: u16) -> String {
        let key_state = if self.api_key.is_some() {
            "is set but was refused"
        } else {
            "is not set"
        };
        match status {
            401 | 403 => format!(
                "check the API key in the environment variable {} (it {key_state})",
                self.api_key_env
            ),
            404 => format!(
                "check [llm] base_url (OpenAI-compatible servers usually end in /v1) and that model '{}' exists there",
                self.model
            ),
            429 => format!(
                "the server is rate-limiting; wait and rerun, or raise [llm] retries (now {})",
                self.retries
            ),
            400..=499 => format!(
                "the server rejected the request; check model '{}' and [llm] temperature",
                self.model
            ),
            _ => format!(
                "the server failed {} times; rerun later or check its logs",
                self.retries + 1
            ),
        }
    }

    /// `text` with every occurrence of the API key replaced.
    fn redact(&self, text: &str) -> String {
        match &self.api_key {
            Some(key) if key.0.len() >= 4 => text.replace(&key.0, "<redacted>"),
            _ => text.to_string(),
        }
    }
}

/// True for localhost, 127.0.0.0/8 and ::1.
pub(crate) fn is_loopback(url: &reqwest::Url) -> bool {
    let host = url.host_str().unwrap_or_default();
    host.eq_ignore_ascii_case("localhost")
        || host
            .trim_start_matches('[')
            .trim_end_matches(']')
            .parse::<std::net::IpAddr>()
            .is_ok_and(|ip| ip.is_loopback())
}

/// The innermost error's message ("Connection refused (os error 111)").
fn root_cause(e: &(dyn std::error::Error + 'static)) -> String {
    let mut cur = e;
    while let Some(next) = cur.source() {
        cur = next;
    }
    cur.to_string()
}

/// The server's error message: `{"error": {"message": …}}`, `{"error": "…"}`,
/// `{"message": …}`, `{"detail": …}` or the raw text; one line, at most 200 characters.
fn server_message(bytes: &[u8]) -> String {
    let text = String::from_utf8_lossy(bytes);
    let from_json = serde_json::from_str::<serde_json::Value>(&text)
        .ok()
        .and_then(|v| {
            let error = v.get("error");
            error
                .and_then(|e| e.get("message"))
                .or(error)
                .or_else(|| v.get("message"))
                .or_else(|| v.get("detail"))
                .and_then(|m| m.as_str().map(str::to_string))
        });
    let flat = from_json
        .unwrap_or_else(|| text.into_owned())
        .split_whitespace()
        .collect::<Vec<_>>()
        .join(" ");
    if flat.is_empty() {
        return "(empty body)".into();
    }
    if flat.chars().count() > MESSAGE_CHARS {
        format!("{}…", flat.chars().take(MESSAGE_CHARS).collect::<String>())
    } else {
        flat
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn config(url: &str) -> LlmConfig {
        LlmConfig {
            base_url: url.into(),
            model: "m".into(),
            ..LlmConfig::default()
        }
    }

    #[test]
    fn bad_settings_are_one_sentence_each() {
        let err = LlmClient::with_api_key(&config("localhost:11434"), None).unwrap_err();
        assert!(err.to_string().contains("http://"), "{err}");
        let err = LlmClient::with_api_key(&config("ftp://x/v1"), None).unwrap_err();
        assert!(err.to_string().contains("http://"), "{err}");
        let mut c = config("http://127.0.0.1:1/v1");
        c.timeout_s = 0.0;
        let err = LlmClient::with_api_key(&c, None).unwrap_err();
        assert!(err.to_string().contains("timeout_s"), "{err}");
        let err = LlmClient::with_api_key(&config("https://api.openai.com/v1"), None).unwrap_err();
        assert!(err.to_string().contains("OPENAI_API_KEY"), "{err}");
    }

    #[test]
    fn debug_hides_the_key_and_endpoint_joins_cleanly() {
        let client = LlmClient::with_api_key(
            &config("http://127.0.0.1:9/v1/"),
            Some("sk-secret-123".into()),
        )
        .unwrap();
        let debug = format!("{client:?}");
        assert!(!debug.contains("sk-secret-123"), "{debug}");
        assert!(debug.contains("redacted"), "{debug}");
        assert_eq!(client.endpoint(), "http://127.0.0.1:9/v1/chat/completions");
        assert_eq!(
            client.redact("bad key sk-secret-123 given"),
            "bad key <redacted> given"
        );
    }

    #[test]
    fn server_messages_are_found_and_truncated() {
        assert_eq!(
            server_message(br#"{"error": {"message": "Invalid model", "type": "x"}}"#),
            "Invalid model"
        );
        assert_eq!(
            server_message(br#"{"error": "model not found"}"#),
            "model not found"
        );
        assert_eq!(server_message(b"Bad\n  Gateway"), "Bad Gateway");
        assert_eq!(server_message(b""), "(empty body)");
        let long = "x".repeat(500);
        assert_eq!(
            server_message(long.as_bytes()).chars().count(),
            MESSAGE_CHARS + 1
        );
    }
}
