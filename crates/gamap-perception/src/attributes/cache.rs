//! On-disk cache of LLM answers: one JSON file per (model, temperature, the three prompts after
//! substitution, target, N_a, N_g), named by the sha256 of that key's canonical JSON.
//!
//! The server's URL is deliberately not part of the key: the same model behind another endpoint
//! (a proxy, a mirror, a colleague's vLLM) gives the same answers, and a cache folder can be
//! shared or committed. Each file keeps the raw answers beside the parsed lists, so a parser
//! change can be checked against what models really wrote; editing a file's lists by hand is a
//! supported way to fix an answer. The API key is never part of an entry.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

/// Bumped when the meaning of an entry changes, so old entries miss instead of misleading.
const FORMAT: u32 = 1;

/// Everything an answer depends on.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CacheKey {
    /// Entry format version.
    pub format: u32,
    /// The model asked for.
    pub model: String,
    /// Sampling temperature.
    pub temperature: f64,
    /// System prompt as sent.
    pub system: String,
    /// Affordance question as sent ("" when N_a = 0).
    pub affordance_prompt: String,
    /// Geometric question as sent ("" when N_g = 0).
    pub geometric_prompt: String,
    /// Target as named in the prompts.
    pub target: String,
    /// N_a.
    pub n_affordances: usize,
    /// N_g.
    pub n_geometric: usize,
}

impl CacheKey {
    /// A key for the current format.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        model: &str,
        temperature: f64,
        system: &str,
        affordance_prompt: &str,
        geometric_prompt: &str,
        target: &str,
        n_affordances: usize,
        n_geometric: usize,
    ) -> Self {
        Self {
            format: FORMAT,
            model: model.to_string(),
            temperature,
            system: system.to_string(),
            affordance_prompt: if n_affordances == 0 {
                String::new()
            } else {
                affordance_prompt.to_string()
            },
            geometric_prompt: if n_geometric == 0 {
                String::new()
            } else {
                geometric_prompt.to_string()
            },
            target: target.to_string(),
            n_affordances,
            n_geometric,
        }
    }

    /// Lower-case hex sha256 of the key's JSON (fields in declaration order: canonical).
    pub fn digest(&self) -> String {
        let json = serde_json::to_string(self).expect("a cache key always serialises");
        hex(&Sha256::digest(json.as_bytes()))
    }
}

/// One cached answer pair.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CacheEntry {
    /// What was asked.
    pub key: CacheKey,
    /// The server that answered (information only, not part of the key).
    pub base_url: String,
    /// The model the server said answered.
    pub answered_by: String,
    /// Raw affordance answer.
    pub raw_affordance: String,
    /// Raw geometric answer.
    pub raw_geometric: String,
    /// Parsed affordance names.
    pub affordances: Vec<String>,
    /// Parsed geometric-part names.
    pub geometric: Vec<String>,
    /// When it was written, seconds since the Unix epoch.
    pub created_unix: u64,
}

/// What a lookup found.
#[derive(Debug)]
pub enum Lookup {
    /// A usable entry.
    Hit(Box<CacheEntry>),
    /// No entry.
    Miss,
    /// An entry that cannot be used; the message says why (it will be rewritten).
    Corrupt(String),
}

/// A cache folder.
#[derive(Clone, Debug)]
pub struct AttributeCache {
    dir: PathBuf,
}

impl AttributeCache {
    /// A cache in `dir` (created on the first write).
    pub fn new(dir: impl Into<PathBuf>) -> Self {
        Self { dir: dir.into() }
    }

    /// The default folder: `$GAMAP_CACHE_DIR/attributes`, `$XDG_CACHE_HOME/gamap/attributes`
    /// or `~/.cache/gamap/attributes`.
    pub fn default_dir() -> Option<PathBuf> {
        gamap_task::cache_dir::user_cache_dir("attributes")
    }

    /// The folder.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The file that holds (or would hold) `key`'s entry.
    pub fn path(&self, key: &CacheKey) -> PathBuf {
        self.dir.join(format!("{}.json", key.digest()))
    }

    /// The entry for `key`, if a sound one exists.
    pub fn get(&self, key: &CacheKey) -> Lookup {
        let path = self.path(key);
        let text = match std::fs::read_to_string(&path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Lookup::Miss,
            Err(e) => {
                return Lookup::Corrupt(format!(
                    "ignoring unreadable attribute cache file {} ({e}); asking the LLM again",
                    path.display()
                ));
            }
        };
        let corrupt = |why: String| {
            Lookup::Corrupt(format!(
                "ignoring attribute cache file {} ({why}); asking the LLM again and rewriting it",
                path.display()
            ))
        };
        let entry: CacheEntry = match serde_json::from_str(&text) {
            Ok(e) => e,
            Err(e) => return corrupt(format!("not a cache entry: {e}")),
        };
        if entry.key != *key {
            return corrupt("its key does not match its file name".into());
        }
        let sound = |list: &[String], n: usize| {
            list.len() == n && list.iter().all(|s| !s.trim().is_empty())
        };
        if !sound(&entry.affordances, key.n_affordances)
            || !sound(&entry.geometric, key.n_geometric)
        {
            return corrupt(format!(
                "it holds {} affordances and {} parts, not {} and {}",
                entry.affordances.len(),
                entry.geometric.len(),
                key.n_affordances,
                key.n_geometric
            ));
        }
        Lookup::Hit(Box::new(entry))
    }

    /// Writes `entry` (atomically: a temporary file renamed over the old one); returns its path.
    pub fn put(&self, entry: &CacheEntry) -> std::io::Result<PathBuf> {
        std::fs::create_dir_all(&self.dir)?;
        let path = self.path(&entry.key);
        let tmp = path.with_extension(format!("json.{}.tmp", std::process::id()));
        let json = serde_json::to_string_pretty(entry).expect("a cache entry always serialises");
        std::fs::write(&tmp, json + "\n")?;
        std::fs::rename(&tmp, &path).inspect_err(|_| {
            std::fs::remove_file(&tmp).ok();
        })?;
        Ok(path)
    }
}

/// Seconds since the Unix epoch (0 if the clock is before it).
pub fn now_unix() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs())
}

/// Lower-case hex of `bytes`.
pub fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn key(target: &str) -> CacheKey {
        CacheKey::new("m", 0.0, "sys", "aff {x}", "geo", target, 1, 2)
    }

    fn entry(key: CacheKey) -> CacheEntry {
        CacheEntry {
            key,
            base_url: "http://127.0.0.1:1/v1".into(),
            answered_by: "m-2024".into(),
            raw_affordance: "1. Sitting".into(),
            raw_geometric: "1. Seat\n2. Leg".into(),
            affordances: vec!["sitting".into()],
            geometric: vec!["seat".into(), "leg".into()],
            created_unix: 1,
        }
    }

    #[test]
    fn digest_is_sha256_of_the_canonical_json() {
        let k = key("chair");
        let json = serde_json::to_string(&k).unwrap();
        assert!(
            json.starts_with(r#"{"format":1,"model":"m","temperature":0.0,"#),
            "{json}"
        );
        assert_eq!(k.digest(), hex(&Sha256::digest(json.as_bytes())));
        // Known-answer check of the hex encoding against sha256("abc").
        assert_eq!(
            hex(&Sha256::digest(b"abc")),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
        );
        assert_ne!(key("chair").digest(), key("bed").digest());
        let mut t = key("chair");
        t.temperature = 0.5;
        assert_ne!(t.digest(), k.digest());
    }

    #[test]
    fn round_trip_and_corrupt_files_are_reported_not_fatal() {
        let dir = std::env::temp_dir().join(format!("gamap-attr-cache-{}", std::process::id()));
        let cache = AttributeCache::new(&dir);
        let k = key("chair");
        assert!(matches!(cache.get(&k), Lookup::Miss));
        let path = cache.put(&entry(k.clone())).unwrap();
        assert_eq!(path, dir.join(format!("{}.json", k.digest())));
        match cache.get(&k) {
            Lookup::Hit(e) => assert_eq!(*e, entry(k.clone())),
            other => panic!("{other:?}"),
        }
        std::fs::write(&path, "{ not json").unwrap();
        match cache.get(&k) {
            Lookup::Corrupt(w) => assert!(w.contains("ignoring") && w.contains(&k.digest()), "{w}"),
            other => panic!("{other:?}"),
        }
        let mut short = entry(k.clone());
        short.geometric.pop();
        std::fs::write(&path, serde_json::to_string(&short).unwrap()).unwrap();
        assert!(matches!(cache.get(&k), Lookup::Corrupt(_)));
        // Rewriting repairs it.
        cache.put(&entry(k.clone())).unwrap();
        assert!(matches!(cache.get(&k), Lookup::Hit(_)));
        std::fs::remove_dir_all(&dir).ok();
    }
}
