//! The attribute sections of the run configuration (`[attributes]`, `[llm]`).
//! `gamap::config::Config` holds them; the attribute resolution reads only these.

use serde::{Deserialize, Serialize};

use gamap_task::task::named_enum;

named_enum! {
    /// Where the target's attribute lists come from.
    AttributeSource("attribute source") {
        /// The curated offline lists shipped with gamap (works offline; the default).
        Curated => "curated",
        /// Asked of the LLM in `[llm]` (the paper's way), through the on-disk cache.
        Llm => "llm",
    }
}

/// How many attributes of each kind to use, and where they come from.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AttributesConfig {
    /// Curated lists or an LLM.
    pub source: AttributeSource,
    /// N_a: affordance attributes.
    pub affordances: usize,
    /// N_g: geometric-part attributes.
    pub geometric: usize,
    /// Attribute lists given by hand (the panel's edits, `[[attributes.sets]]`): an episode whose
    /// target has one here uses it as is, whatever `source`, N_a and N_g say.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub sets: Vec<AttributeListConfig>,
}

/// One target's attribute lists, given by hand.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AttributeListConfig {
    /// Target category name (e.g. `chair`, `tv_monitor`).
    pub target: String,
    /// Affordance attributes, in channel order.
    #[serde(default)]
    pub affordances: Vec<String>,
    /// Geometric-part attributes, in channel order (after the affordances).
    #[serde(default)]
    pub geometric: Vec<String>,
}

impl AttributesConfig {
    /// The hand-given lists for `target`, if any.
    pub fn set_for(&self, target: &str) -> Option<&AttributeListConfig> {
        self.sets.iter().find(|s| s.target == target)
    }
}

impl Default for AttributesConfig {
    fn default() -> Self {
        Self {
            source: AttributeSource::Curated,
            affordances: 1,
            geometric: 3,
            sets: Vec::new(),
        }
    }
}

/// The OpenAI-compatible chat-completions server that generates attributes
/// (`[attributes] source = "llm"`). The API key is never stored here: only the name of the
/// environment variable that holds it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LlmConfig {
    /// Base URL; requests go to `{base_url}/chat/completions` (e.g. http://127.0.0.1:11434/v1
    /// for Ollama, http://127.0.0.1:8000/v1 for vLLM or llama.cpp).
    pub base_url: String,
    /// Model name sent with each request (and part of the cache key).
    pub model: String,
    /// Name of the environment variable holding the API key; unset or empty sends no key.
    pub api_key_env: String,
    /// Limit for one request (connect, send, answer), seconds.
    pub timeout_s: f64,
    /// Limit for opening the connection, seconds.
    pub connect_timeout_s: f64,
    /// Further tries after a connection failure, a timeout, HTTP 429 or 5xx.
    pub retries: u32,
    /// Sampling temperature (0 = the most repeatable answers).
    pub temperature: f64,
    /// Folder whose system.txt / affordance.txt / geometric.txt replace the built-in prompts.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub prompts_dir: Option<std::path::PathBuf>,
    /// Attribute cache folder (default: the user cache, `gamap/attributes`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cache_dir: Option<std::path::PathBuf>,
}

impl Default for LlmConfig {
    fn default() -> Self {
        Self {
            base_url: "https://api.openai.com/v1".into(),
            model: "gpt-4o".into(),
            api_key_env: "OPENAI_API_KEY".into(),
            timeout_s: 60.0,
            connect_timeout_s: 10.0,
            retries: 2,
            temperature: 0.0,
            prompts_dir: None,
            cache_dir: None,
        }
    }
}
