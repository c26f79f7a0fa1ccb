//! Why a panel action did nothing: one sentence each, saying what to do. The panel shows it in
//! its message line; tests match on the variant.

use std::path::PathBuf;

/// Why a panel action did nothing.
#[derive(Debug, thiserror::Error)]
pub enum PanelError {
    /// An episode file, split or dataset that cannot be read, or an id not in it.
    #[error(transparent)]
    Episodes(#[from] gamap_sim::episode::EpisodeError),
    /// A config file that cannot be read.
    #[error(transparent)]
    Config(#[from] gamap_agent::config::ConfigError),
    /// An edit outside a setting's range (the check a config file gets).
    #[error(transparent)]
    Range(#[from] gamap_agent::config::ranges::RangeError),
    /// Prompt templates that cannot be read.
    #[error(transparent)]
    Prompts(#[from] gamap_perception::attributes::prompts::PromptError),
    /// An eval folder whose results cannot be read.
    #[error(transparent)]
    Results(#[from] gamap_eval::results::ResultsError),
    /// An eval folder with no results in it.
    #[error("{} has no results; run `gamap eval --out {}` first", .file.display(), .dir.display())]
    NoResults {
        /// The folder.
        dir: PathBuf,
        /// Its episodes file.
        file: PathBuf,
    },
    /// A file the panel could not write or read.
    #[error("cannot {action} {}: {source}", .path.display())]
    File {
        /// "write", "read" or "create".
        action: &'static str,
        /// The file or folder.
        path: PathBuf,
        /// What the system said.
        source: std::io::Error,
    },
    /// A file that is not an attribute set.
    #[error("{}: {reason}", .path.display())]
    AttributeFile {
        /// The file.
        path: PathBuf,
        /// What is wrong, and what to do.
        reason: String,
    },
    /// An action that needs an episode, with none selected.
    #[error("select an episode first")]
    NoEpisodeSelected,
    /// An action on a run the panel no longer has.
    #[error("run {0} is not in the panel's history")]
    UnknownRun(u64),
    /// A step the panel did not keep.
    #[error("run {run_id} has no step {step} kept (only the newest {keep} runs keep their steps)")]
    StepNotKept {
        /// The run.
        run_id: u64,
        /// The step asked for.
        step: usize,
        /// How many runs keep their steps.
        keep: usize,
    },
    /// Anything else the panel cannot do, said as one sentence that names the fix.
    #[error("{0}")]
    Refused(String),
    /// The episode worker thread ended.
    #[error("the episode worker thread is gone; restart gamap ui")]
    WorkerGone,
}

impl PanelError {
    /// A refusal in the panel's own words.
    pub(crate) fn refused(sentence: impl Into<String>) -> PanelError {
        PanelError::Refused(sentence.into())
    }
}
