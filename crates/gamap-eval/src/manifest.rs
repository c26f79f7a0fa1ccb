//! What a shard folder was made from (`shard.json`): which shard of which episode list, with
//! which config and which build. `gamap eval --shard k/N` writes it; `gamap eval merge` reads
//! it to refuse a merge of shards that do not belong together or are not finished, so a
//! cluster's array job gives one result only when it is the whole result.

use std::collections::{BTreeMap, HashSet};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use crate::harness::Shard;
use crate::results::{EPISODES_FILE, ResultsError, read_records, write_atomic};
use gamap_sim::episode::Episode;

/// The manifest's file name in a shard folder.
pub const SHARD_MANIFEST: &str = "shard.json";

/// Episode ids a sentence names before it says how many more there are.
const NAMED: usize = 5;

/// One shard folder's provenance.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct ShardManifest {
    /// `k/N`, 1-based.
    pub shard: String,
    /// The config's hash (`Config::hash`).
    pub config_hash: String,
    /// The build that ran it: [`build_id`].
    pub build: String,
    /// The whole episode list every shard was given, in order (a shard's own episodes are the
    /// positions [`Shard::contains`] picks).
    pub episodes: Vec<String>,
}

/// Why shard folders cannot be merged, or a folder cannot take a shard run.
#[derive(Debug, thiserror::Error)]
pub enum ManifestError {
    /// The manifest could not be read or written.
    #[error("{path}: {message}")]
    File {
        /// The manifest.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
    /// A folder already holds another run's shard.
    #[error(
        "{folder} holds shard {theirs} of another run ({what} differs from this one's); give this run its own --out folder"
    )]
    OtherRun {
        /// The folder.
        folder: PathBuf,
        /// The shard the folder holds.
        theirs: String,
        /// What differs (config, build, episode list, shard).
        what: &'static str,
    },
    /// Some folders are shards and some are not.
    #[error(
        "{0} has no {SHARD_MANIFEST}, but other folders of this merge do: merge only the folders of one `gamap eval --shard k/N` run"
    )]
    Unsharded(PathBuf),
    /// Two shards come from different runs.
    #[error(
        "{first} and {second} are shards of different runs ({what} differs); merge only the shards of one run, made by one build with one config and episode list"
    )]
    Mismatch {
        /// One shard folder.
        first: PathBuf,
        /// A shard folder that does not match it.
        second: PathBuf,
        /// What differs.
        what: &'static str,
    },
    /// A shard is given twice.
    #[error("{first} and {second} are both shard {shard}: pass each shard's folder once")]
    Twice {
        /// The shard.
        shard: String,
        /// One folder.
        first: PathBuf,
        /// The other.
        second: PathBuf,
    },
    /// A shard has no folder among the merged ones.
    #[error(
        "shard {shard} is missing from the merge ({count} episodes: {named}): pass its folder, or run it first"
    )]
    MissingShard {
        /// The shard.
        shard: String,
        /// How many episodes it has.
        count: usize,
        /// Some of them.
        named: String,
    },
    /// A shard has not finished.
    #[error(
        "shard {shard} in {folder} is not finished: {missing} of its {count} episodes have no record ({named}); resume it with the same command before merging"
    )]
    Unfinished {
        /// The shard.
        shard: String,
        /// Its folder.
        folder: PathBuf,
        /// Episodes without a record.
        missing: usize,
        /// The shard's episodes.
        count: usize,
        /// Some of the missing ones.
        named: String,
    },
    /// The results of a shard could not be read.
    #[error(transparent)]
    Results(#[from] ResultsError),
}

/// The build this process runs: the sha256 of its executable (the same binary gives the same
/// episodes; another build may not), computed once.
pub fn build_id() -> &'static str {
    static ID: OnceLock<String> = OnceLock::new();
    ID.get_or_init(|| {
        let digest = std::env::current_exe()
            .and_then(std::fs::read)
            .map(|bytes| Sha256::digest(&bytes));
        match digest {
            Ok(d) => format!(
                "{} {}",
                env!("CARGO_PKG_VERSION"),
                d.iter()
                    .take(8)
                    .map(|b| format!("{b:02x}"))
                    .collect::<String>()
            ),
            Err(_) => format!("{} (unreadable executable)", env!("CARGO_PKG_VERSION")),
        }
    })
}

fn named(ids: &[&str]) -> String {
    let mut s = ids
        .iter()
        .take(NAMED)
        .copied()
        .collect::<Vec<_>>()
        .join(", ");
    if ids.len() > NAMED {
        s.push_str(&format!(", and {} more", ids.len() - NAMED));
    }
    s
}

impl ShardManifest {
    /// The manifest of `shard` of `episodes` run with the config of `config_hash` by this build.
    pub fn new(shard: Shard, config_hash: &str, episodes: &[Episode]) -> ShardManifest {
        ShardManifest {
            shard: shard.to_string(),
            config_hash: config_hash.to_string(),
            build: build_id().to_string(),
            episodes: episodes.iter().map(|e| e.episode_id.clone()).collect(),
        }
    }

    fn parsed_shard(&self, path: &Path) -> Result<Shard, ManifestError> {
        self.shard
            .parse::<Shard>()
            .map_err(|e| ManifestError::File {
                path: path.to_path_buf(),
                message: e.to_string(),
            })
    }

    /// This shard's own episode ids, in list order.
    pub fn own_episodes(&self, shard: Shard) -> Vec<&str> {
        self.episodes
            .iter()
            .enumerate()
            .filter(|(i, _)| shard.contains(*i))
            .map(|(_, id)| id.as_str())
            .collect()
    }

    /// Reads `folder`'s manifest; `None` when it has none.
    pub fn read(folder: &Path) -> Result<Option<ShardManifest>, ManifestError> {
        let path = folder.join(SHARD_MANIFEST);
        let text = match std::fs::read_to_string(&path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(e) => {
                return Err(ManifestError::File {
                    path,
                    message: e.to_string(),
                });
            }
        };
        serde_json::from_str(&text)
            .map(Some)
            .map_err(|e| ManifestError::File {
                path,
                message: format!(
                    "not a shard manifest ({e}); delete the folder and rerun the shard"
                ),
            })
    }

    /// Writes the manifest into `folder`, refusing a folder that holds another run's shard.
    pub fn write_or_check(&self, folder: &Path) -> Result<(), ManifestError> {
        if let Some(theirs) = Self::read(folder)? {
            let what = self.difference(&theirs);
            if let Some(what) = what {
                return Err(ManifestError::OtherRun {
                    folder: folder.to_path_buf(),
                    theirs: theirs.shard,
                    what,
                });
            }
            return Ok(());
        }
        let path = folder.join(SHARD_MANIFEST);
        let text = serde_json::to_string_pretty(self).expect("a manifest serialises");
        std::fs::create_dir_all(folder)
            .and_then(|_| write_atomic(&path, text.as_bytes()))
            .map_err(|e| ManifestError::File {
                path,
                message: e.to_string(),
            })
    }

    /// What differs between two manifests of one run's shards, if anything but the shard.
    fn run_difference(&self, other: &ShardManifest) -> Option<&'static str> {
        if self.config_hash != other.config_hash {
            Some("the config")
        } else if self.build != other.build {
            Some("the build")
        } else if self.episodes != other.episodes {
            Some("the episode list")
        } else if self.shard.split('/').nth(1) != other.shard.split('/').nth(1) {
            Some("the number of shards")
        } else {
            None
        }
    }

    fn difference(&self, other: &ShardManifest) -> Option<&'static str> {
        self.run_difference(other)
            .or_else(|| (self.shard != other.shard).then_some("the shard"))
    }
}

/// Checks that `dirs` are every shard of one run, each finished: `Ok(false)` when none of them
/// is a shard folder (a merge of ordinary folders, unchecked), `Ok(true)` when they are the whole
/// run, else the first reason they are not.
pub fn check_complete<P: AsRef<Path>>(dirs: &[P]) -> Result<bool, ManifestError> {
    let mut manifests = Vec::new();
    for dir in dirs {
        manifests.push((
            dir.as_ref().to_path_buf(),
            ShardManifest::read(dir.as_ref())?,
        ));
    }
    if manifests.iter().all(|(_, m)| m.is_none()) {
        return Ok(false);
    }
    let mut shards: Vec<(PathBuf, ShardManifest, Shard)> = Vec::new();
    for (dir, m) in manifests {
        let Some(m) = m else {
            return Err(ManifestError::Unsharded(dir));
        };
        let shard = m.parsed_shard(&dir.join(SHARD_MANIFEST))?;
        shards.push((dir, m, shard));
    }
    let (first_dir, first, first_shard) = &shards[0];
    let mut by_index: BTreeMap<usize, &PathBuf> = BTreeMap::new();
    for (dir, m, shard) in &shards {
        if let Some(what) = first.run_difference(m) {
            return Err(ManifestError::Mismatch {
                first: first_dir.clone(),
                second: dir.clone(),
                what,
            });
        }
        if let Some(other) = by_index.insert(shard.index, dir) {
            return Err(ManifestError::Twice {
                shard: m.shard.clone(),
                first: other.clone(),
                second: dir.clone(),
            });
        }
    }
    for index in 0..first_shard.count {
        if !by_index.contains_key(&index) {
            let shard = Shard::new(index, first_shard.count).expect("index < count");
            let own = first.own_episodes(shard);
            return Err(ManifestError::MissingShard {
                shard: shard.to_string(),
                count: own.len(),
                named: named(&own),
            });
        }
    }
    for (dir, m, shard) in &shards {
        let recorded: HashSet<String> = read_records(&dir.join(EPISODES_FILE))?
            .records
            .into_iter()
            .filter(|r| r.config_hash == m.config_hash)
            .map(|r| r.episode_id)
            .collect();
        let own = m.own_episodes(*shard);
        let missing: Vec<&str> = own
            .iter()
            .copied()
            .filter(|id| !recorded.contains(*id))
            .collect();
        if !missing.is_empty() {
            return Err(ManifestError::Unfinished {
                shard: m.shard.clone(),
                folder: dir.clone(),
                missing: missing.len(),
                count: own.len(),
                named: named(&missing),
            });
        }
    }
    Ok(true)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::harness::tests::episodes;
    use crate::results::ResultsFile;
    use crate::results::tests::{record, temp_dir};

    /// Shard `k` (0-based) of 2 over 5 episodes in `root/k`, with records for its first
    /// `done` episodes.
    fn shard_folder(root: &Path, k: usize, done: usize, config: &str) -> PathBuf {
        let dir = root.join(format!("shard-{k}"));
        let eps = episodes(5);
        let shard = Shard::new(k, 2).unwrap();
        ShardManifest::new(shard, config, &eps)
            .write_or_check(&dir)
            .unwrap();
        let file = ResultsFile::open(&dir).unwrap();
        for e in shard.select(&eps).into_iter().take(done) {
            file.append(&record(&e.episode_id, config, true)).unwrap();
        }
        dir
    }

    #[test]
    fn a_merge_is_checked_to_be_every_shard_of_one_run_each_finished() {
        let root = temp_dir("manifest-complete");
        // Shard 1/2 has ep-0, ep-2, ep-4; shard 2/2 has ep-1, ep-3.
        let a = shard_folder(&root, 0, 3, "c1");
        let b = shard_folder(&root, 1, 2, "c1");
        assert!(check_complete(&[&a, &b]).unwrap());
        let e = check_complete(&[&a]).unwrap_err().to_string();
        assert!(
            e.contains("shard 2/2 is missing") && e.contains("2 episodes: ep-1, ep-3"),
            "{e}"
        );
        let e = check_complete(&[&a, &a]).unwrap_err().to_string();
        assert!(e.contains("both shard 1/2"), "{e}");
        // Unfinished: shard 1/2 with two of its three records.
        let part = temp_dir("manifest-unfinished");
        let a2 = shard_folder(&part, 0, 2, "c1");
        let b2 = shard_folder(&part, 1, 2, "c1");
        let e = check_complete(&[&a2, &b2]).unwrap_err().to_string();
        assert!(
            e.contains("shard 1/2") && e.contains("1 of its 3 episodes have no record (ep-4)"),
            "{e}"
        );
        // Another config's shard.
        let other = temp_dir("manifest-other");
        let b3 = shard_folder(&other, 1, 2, "c2");
        let e = check_complete(&[&a, &b3]).unwrap_err().to_string();
        assert!(e.contains("the config differs"), "{e}");
        // Plain folders are not checked; a plain folder among shards is refused.
        let plain = temp_dir("manifest-plain");
        assert!(!check_complete(&[&plain]).unwrap());
        let e = check_complete(&[&a, &plain]).unwrap_err().to_string();
        assert!(e.contains("has no shard.json"), "{e}");
    }

    #[test]
    fn a_folder_holding_another_runs_shard_refuses_this_one() {
        let root = temp_dir("manifest-other-run");
        let dir = shard_folder(&root, 0, 0, "c1");
        let eps = episodes(5);
        // The same shard resumes.
        ShardManifest::new(Shard::new(0, 2).unwrap(), "c1", &eps)
            .write_or_check(&dir)
            .unwrap();
        for (shard, config, n, what) in [
            (Shard::new(1, 2).unwrap(), "c1", 5, "the shard"),
            (Shard::new(0, 2).unwrap(), "c2", 5, "the config"),
            (Shard::new(0, 2).unwrap(), "c1", 4, "the episode list"),
            (Shard::new(0, 3).unwrap(), "c1", 5, "the number of shards"),
        ] {
            let e = ShardManifest::new(shard, config, &eps[..n])
                .write_or_check(&dir)
                .unwrap_err()
                .to_string();
            assert!(
                e.contains(what) && e.contains("its own --out folder"),
                "{e}"
            );
        }
    }
}
