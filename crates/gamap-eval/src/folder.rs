//! A result folder: one config's records of a list of episodes (`episodes.jsonl`), with the
//! config beside them (`config.toml`) and the summary after them (`summary.json`, `summary.md`).
//! The one runner of such folders, used by `gamap eval` and by every point of `gamap sweep`.

use std::path::Path;

use crate::harness::{Progress, RunOptions, RunReport, Shard, run_episodes_with};
use crate::results::{EpisodeRecord, ResultsError, ResultsFile, write_atomic};
use crate::summary::{Summary, write_summary};
use gamap_agent::config::Config;
use gamap_sim::episode::Episode;

/// A point folder's config file (the one `gamap eval --config` takes).
pub const CONFIG_TOML: &str = "config.toml";

/// How a folder's episodes are run.
#[derive(Clone, Copy, Debug)]
pub struct FolderOptions {
    /// Run only this shard of the episodes.
    pub shard: Option<Shard>,
    /// Episodes run in parallel.
    pub jobs: usize,
    /// Progress display.
    pub progress: Progress,
}

/// What a folder run did.
#[derive(Debug)]
pub struct FolderRun {
    /// The harness's report (run now, already done, failed).
    pub report: RunReport,
    /// The summary of every record now in the folder.
    pub summary: Summary,
}

/// Why a folder could not be run.
#[derive(Debug, thiserror::Error)]
pub enum FolderError {
    /// The results file (locked, unreadable, of another config).
    #[error(transparent)]
    Results(#[from] ResultsError),
    /// The harness refused the run.
    #[error(transparent)]
    Harness(#[from] crate::harness::HarnessError),
    /// The folder holds another run's shard.
    #[error(transparent)]
    Manifest(#[from] crate::manifest::ManifestError),
}

/// Runs `episodes` with `config` into the folder `out`: opens (and locks) its results file,
/// writes the config beside it, runs what is not recorded yet with `run_one` (resuming an
/// interrupted run), then writes the summary. Episodes that fail are in the report and are
/// retried by the next run.
pub fn run_folder<E, F>(
    config: &Config,
    episodes: &[Episode],
    out: &Path,
    options: &FolderOptions,
    run_one: F,
) -> Result<FolderRun, FolderError>
where
    E: std::fmt::Display,
    F: Fn(&Episode) -> Result<EpisodeRecord, E> + Sync,
{
    let results = ResultsFile::open(out)?;
    let hash = config.hash();
    if let Some(shard) = options.shard {
        // A shard folder says what it is a shard of, so a merge can check it belongs; a folder
        // of another run's shard is refused before anything in it changes.
        crate::manifest::ShardManifest::new(shard, &hash, episodes).write_or_check(out)?;
    }
    let config_path = out.join(CONFIG_TOML);
    write_atomic(&config_path, config.to_toml().as_bytes()).map_err(|source| ResultsError::Io {
        path: config_path.clone(),
        source,
    })?;
    let run_options = RunOptions {
        shard: options.shard,
        jobs: options.jobs,
        config_hash: &hash,
        progress: options.progress,
    };
    let report = run_episodes_with(episodes, &run_options, &results, run_one)?;
    // The summary reads the file the lock guards: release it first.
    drop(results);
    let summary = write_summary(out)?;
    Ok(FolderRun { report, summary })
}
