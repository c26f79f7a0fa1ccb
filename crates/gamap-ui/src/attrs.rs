//! Attribute-set operations of the panel: the set a config's source gives (curated lists or the
//! cached LLM answer, never a network call), and a fresh LLM answer for edited prompt templates,
//! stored in the same cache `gamap run` reads, so a config saved by the panel finds it again.

use gamap_agent::config::Config;
use gamap_perception::attributes::AttributeSource;
use gamap_perception::attributes::cache::{AttributeCache, Lookup};
use gamap_perception::attributes::prompts::Prompts;
use gamap_perception::attributes::{
    AttributeError, AttributeSet, CacheMode, Provenance, llm_cache_key, resolve_llm_with,
};
use gamap_task::task::Category;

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
            let key = llm_cache_key(config.attribute_settings(), prompts, target.name());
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
    prompts
        .validate("the panel's prompt templates")
        .map_err(|e| e.to_string())?;
    // A cache that cannot be written loses only the reuse, not the answer: its note is dropped.
    resolve_llm_with(
        config.attribute_settings(),
        prompts,
        target.name(),
        CacheMode::Refresh,
    )
    .map(|resolved| resolved.set)
    .map_err(|e| e.to_string())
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
