//! Attribute-set operations of the panel: the set a config's source gives (curated lists or the
//! cached LLM answer, never a network call), and a fresh LLM answer for edited prompt templates,
//! stored in the same cache `gamap run` reads, so a config saved by the panel finds it again.

use crate::attributes::cache::{AttributeCache, CacheEntry, CacheKey, Lookup, now_unix};
use crate::attributes::llm::LlmClient;
use crate::attributes::prompts::{Prompts, spoken_target};
use crate::attributes::{AttributeError, AttributeSet, Provenance};
use crate::config::{AttributeSource, Config};
use crate::sim::scene::Category;

/// The cache key `resolve` uses for `target` under `config` with these prompt templates.
/// Built exactly as `attributes::resolve` builds it, so both find the same file.
fn cache_key(config: &Config, prompts: &Prompts, target: Category) -> CacheKey {
    let (n_a, n_g) = (config.attributes.affordances, config.attributes.geometric);
    let spoken = spoken_target(target.name());
    let rendered = prompts.render(&spoken, n_a, n_g);
    CacheKey::new(
        config.llm.model.trim(),
        config.llm.temperature,
        &rendered.system,
        &rendered.affordance,
        &rendered.geometric,
        &spoken,
        n_a,
        n_g,
    )
}

fn cache_of(config: &Config) -> Option<AttributeCache> {
    config
        .llm
        .cache_dir
        .clone()
        .or_else(AttributeCache::default_dir)
        .map(AttributeCache::new)
}

/// The set `config`'s source gives for `target` without asking anyone: the curated lists
/// (`source = "curated"`), or the cached LLM answer (`source = "llm"`; an error that says to
/// ask the LLM when nothing is cached).
pub fn source_set(
    config: &Config,
    prompts: &Prompts,
    target: Category,
) -> Result<AttributeSet, String> {
    let (n_a, n_g) = (config.attributes.affordances, config.attributes.geometric);
    match config.attributes.source {
        AttributeSource::Curated => {
            AttributeSet::curated(target, n_a, n_g).map_err(|e| e.to_string())
        }
        AttributeSource::Llm => {
            if n_a + n_g == 0 {
                return Err(AttributeError::Empty.to_string());
            }
            let key = cache_key(config, prompts, target);
            let Some(cache) = cache_of(config) else {
                return Err("no attribute cache folder (set GAMAP_CACHE_DIR or [llm] cache_dir); ask the LLM instead".into());
            };
            match cache.get(&key) {
                Lookup::Hit(entry) => Ok(AttributeSet {
                    target: target.name().into(),
                    affordances: entry.affordances,
                    geometric: entry.geometric,
                    provenance: Provenance::Cache {
                        model: entry.answered_by,
                    },
                }),
                Lookup::Corrupt(warning) => Err(warning),
                Lookup::Miss => Err(format!(
                    "no cached answer of model '{}' for {} with these prompts and counts in {}; press \"Ask the LLM again\"",
                    config.llm.model,
                    target.name(),
                    cache.dir().display()
                )),
            }
        }
    }
}

/// Asks the LLM of `config.llm` for `target`'s attributes with these prompt templates (blocking:
/// run it on a thread), and stores the answer in the attribute cache.
pub fn ask_llm(
    config: &Config,
    prompts: &Prompts,
    target: Category,
) -> Result<AttributeSet, String> {
    let (n_a, n_g) = (config.attributes.affordances, config.attributes.geometric);
    if n_a + n_g == 0 {
        return Err(AttributeError::Empty.to_string());
    }
    prompts
        .validate("the panel's prompt templates")
        .map_err(|e| e.to_string())?;
    let spoken = spoken_target(target.name());
    let rendered = prompts.render(&spoken, n_a, n_g);
    let client = LlmClient::new(&config.llm).map_err(|e| e.to_string())?;
    let generated = client
        .generate(&rendered, n_a, n_g)
        .map_err(|e| e.to_string())?;
    if let Some(cache) = cache_of(config) {
        let entry = CacheEntry {
            key: cache_key(config, prompts, target),
            base_url: client.base_url().to_string(),
            answered_by: generated.model.clone(),
            raw_affordance: generated.raw_affordance,
            raw_geometric: generated.raw_geometric,
            affordances: generated.affordances.clone(),
            geometric: generated.geometric.clone(),
            created_unix: now_unix(),
        };
        // A cache that cannot be written loses only the reuse, not the answer.
        cache.put(&entry).ok();
    }
    Ok(AttributeSet {
        target: target.name().into(),
        affordances: generated.affordances,
        geometric: generated.geometric,
        provenance: Provenance::Llm {
            model: generated.model,
        },
    })
}

/// How the panel names a set's origin.
pub fn provenance_label(p: &Provenance) -> String {
    match p {
        Provenance::CuratedDefault => "curated default".into(),
        Provenance::Llm { model } => format!("LLM ({model})"),
        Provenance::Cache { model } => format!("cache (LLM {model})"),
        Provenance::Edited => "edited by hand".into(),
    }
}
