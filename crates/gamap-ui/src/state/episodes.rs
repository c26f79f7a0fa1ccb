//! The episodes section: the loaded split, the selection, the list's filter and the eval
//! results that filter it.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use crate::error::PanelError;
use gamap_agent::config::Config;
use gamap_eval::failure::FailureType;
use gamap_eval::results::{EPISODES_FILE, EpisodeRecord, read_records};
use gamap_sim::episode::{Episode, EpisodeSet, load_split};
use gamap_task::task::Category;

/// Which outcomes the episode list shows (from the loaded eval results).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum OutcomeFilter {
    /// Every episode.
    #[default]
    All,
    /// Episodes the eval solved.
    Succeeded,
    /// Episodes the eval failed.
    Failed,
}

/// The episode list's filter.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct EpisodeFilter {
    /// Outcome in the eval.
    pub outcome: OutcomeFilter,
    /// Only failures of this type (implies failed episodes).
    pub failure: Option<FailureType>,
}

impl EpisodeFilter {
    /// Whether an episode with this eval record (or none) passes.
    pub fn accepts(&self, record: Option<&EpisodeRecord>) -> bool {
        if let Some(kind) = self.failure {
            return record.is_some_and(|r| !r.metrics.success && r.failure == Some(kind));
        }
        match self.outcome {
            OutcomeFilter::All => true,
            OutcomeFilter::Succeeded => record.is_some_and(|r| r.metrics.success),
            OutcomeFilter::Failed => record.is_some_and(|r| !r.metrics.success),
        }
    }
}

/// Results of a `gamap eval` folder.
#[derive(Clone, Debug)]
pub struct EvalResults {
    /// The folder.
    pub dir: PathBuf,
    /// The last record of each episode id.
    pub by_episode: BTreeMap<String, EpisodeRecord>,
    /// The folder's `config.toml`, when it has a readable one.
    pub config: Option<Config>,
}

impl EvalResults {
    /// Reads a `gamap eval` folder: its `episodes.jsonl` (which must hold a record) and its
    /// `config.toml` if readable.
    pub fn read(dir: &Path) -> Result<EvalResults, PanelError> {
        let file = dir.join(EPISODES_FILE);
        let read = read_records(&file)?;
        if read.records.is_empty() {
            return Err(PanelError::NoResults {
                dir: dir.to_path_buf(),
                file,
            });
        }
        Ok(EvalResults {
            dir: dir.to_path_buf(),
            by_episode: read
                .records
                .into_iter()
                .map(|r| (r.episode_id.clone(), r))
                .collect(),
            config: Config::load(&dir.join("config.toml")).ok(),
        })
    }
}

/// The episodes section.
pub struct EpisodeList {
    /// The episodes' split name or file.
    pub split: String,
    /// The loaded split.
    pub set: Arc<EpisodeSet>,
    /// The selected episode id.
    pub selected: Option<String>,
    /// The list's filter.
    pub filter: EpisodeFilter,
    /// Loaded eval results.
    pub eval: Option<EvalResults>,
    /// Path typed for loading eval results.
    pub eval_path: String,
}

impl EpisodeList {
    /// A list of `set`, called `split`, with its first episode selected.
    pub fn new(split: String, set: EpisodeSet) -> EpisodeList {
        let set = Arc::new(set);
        EpisodeList {
            selected: set.episodes.first().map(|e| e.episode_id.clone()),
            split,
            set,
            filter: EpisodeFilter::default(),
            eval: None,
            eval_path: String::new(),
        }
    }

    /// The eval record of an episode, if loaded.
    pub fn eval_record(&self, episode_id: &str) -> Option<&EpisodeRecord> {
        self.eval
            .as_ref()
            .and_then(|e| e.by_episode.get(episode_id))
    }

    /// The episodes the filter lets through, in split order.
    pub fn filtered(&self) -> Vec<&Episode> {
        self.set
            .episodes
            .iter()
            .filter(|e| self.filter.accepts(self.eval_record(&e.episode_id)))
            .collect()
    }

    /// Selects an episode of the split; its target, if it names a known one.
    pub fn select(&mut self, episode_id: &str) -> Option<Category> {
        let episode = self.set.episode(episode_id).ok()?;
        self.selected = Some(episode_id.to_string());
        episode.category().ok()
    }

    /// The selected episode.
    pub fn selected_episode(&self) -> Result<Episode, PanelError> {
        let id = self
            .selected
            .as_deref()
            .ok_or(PanelError::NoEpisodeSelected)?;
        Ok(self.set.episode(id)?.clone())
    }

    /// The target of the split's first episode (the one shown at start).
    pub fn first_target(&self) -> Option<Category> {
        self.set.episodes.first().and_then(|e| e.category().ok())
    }

    /// Switches to a built-in split (clears the selection to its first episode; the eval
    /// filter stays).
    pub fn load_split(&mut self, split: &str) -> Result<(), PanelError> {
        // A split typed in the panel is a built-in one (scene files come with --episodes).
        let set = load_split(split)?;
        *self = EpisodeList {
            eval: self.eval.take(),
            eval_path: std::mem::take(&mut self.eval_path),
            filter: self.filter,
            ..EpisodeList::new(split.to_string(), set)
        };
        Ok(())
    }

    /// The episodes an A/B comparison covers: `count` filtered episodes from the selected one.
    pub fn from_selected(&self, count: usize) -> Vec<Episode> {
        let list = self.filtered();
        let start = self
            .selected
            .as_deref()
            .and_then(|id| list.iter().position(|e| e.episode_id == id))
            .unwrap_or(0);
        list.into_iter()
            .skip(start)
            .take(count.max(1))
            .cloned()
            .collect()
    }
}
