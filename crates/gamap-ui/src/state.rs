//! [`PanelState`]: everything the panel shows and edits, and every action it offers, as plain
//! methods; the egui drawing (`ui::panel`) only calls them.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use crate::attrs;
use crate::preview::{FrameChoice, FrameSource, PreviewState, ScoringSpec, StepSnapshot};
use crate::worker::{Job, RecordTo, StepStatus, Waker, Worker, WorkerEvent};
use gamap_agent::config::Config;
use gamap_eval::failure::FailureType;
use gamap_eval::results::{EPISODES_FILE, EpisodeRecord, read_records};
use gamap_perception::attributes::AttributeListConfig;
use gamap_perception::attributes::prompts::{FILES, Prompts};
use gamap_perception::attributes::{AttributeSet, Provenance};
use gamap_sim::env::SimConfig;
use gamap_sim::episode::{Episode, EpisodeSet, load_split};
use gamap_sim::world::SceneSource;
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

/// Which side of an A/B comparison a run is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Side {
    /// A single run (Run / Step / Re-run).
    Single,
    /// The baseline config (A).
    Before,
    /// The edited config (B).
    After,
    /// An eval's failure replayed under the eval's config, paused at its decisive step.
    Replay,
}

/// One run the panel started.
#[derive(Clone, Debug)]
pub struct RunRow {
    /// Panel-unique id.
    pub id: u64,
    /// Episode id.
    pub episode_id: String,
    /// The Rerun recording's name (method + config hash + run id).
    pub recording_name: String,
    /// Hash of the config it ran under.
    pub config_hash: String,
    /// A/B side.
    pub side: Side,
    /// The channels the agent scored (known once it started).
    pub channels: Vec<String>,
    /// Outcome, once finished.
    pub record: Option<EpisodeRecord>,
    /// Why it has no record (cancelled, error), once finished.
    pub error: Option<String>,
    /// Where the recording went.
    pub recording: Option<String>,
    /// The split the episode is in (the preview renders its steps again).
    pub set: Arc<EpisodeSet>,
    /// The simulator settings it ran under.
    pub sim: SimConfig,
    /// What the preview keeps of each step so far (dropped for all but the newest
    /// [`KEEP_RUN_STEPS`] runs).
    pub steps: Vec<StepSnapshot>,
}

/// How many runs keep their step snapshots for the preview's step slider (~10 kB a step).
pub const KEEP_RUN_STEPS: usize = 10;

impl RunRow {
    /// Whether it ended (with a record or an error).
    pub fn finished(&self) -> bool {
        self.record.is_some() || self.error.is_some()
    }

    /// One line: "1004-0 gamap-3f2a…: success, SPL 0.71, 84 steps" (the outcome row's label).
    pub fn outcome_text(&self) -> String {
        match (&self.record, &self.error) {
            (Some(r), _) => format!(
                "{}: {}, SPL {:.2}, {} steps{}",
                self.episode_id,
                if r.metrics.success {
                    "success"
                } else {
                    "failure"
                },
                r.metrics.spl,
                r.metrics.steps,
                r.failure
                    .map_or(String::new(), |f| format!(", {f} failure")),
            ),
            (None, Some(e)) => format!("{}: no result ({e})", self.episode_id),
            (None, None) => format!("{}: running", self.episode_id),
        }
    }
}

/// One episode's before/after comparison.
#[derive(Clone, Debug, PartialEq)]
pub struct AbRow {
    /// Episode id.
    pub episode_id: String,
    /// Baseline outcome: its run id, or the eval record it was taken from.
    pub before: AbCell,
    /// Edited-config outcome.
    pub after: AbCell,
}

/// One side of an [`AbRow`].
#[derive(Clone, Debug, PartialEq)]
pub enum AbCell {
    /// Taken from the loaded eval results (same config hash: no need to run it again).
    FromEval(Box<EpisodeRecord>),
    /// A run of the panel (look it up in `runs`).
    Run(u64),
}

/// The cells of one A/B table row: success, SPL, steps, failure type, before → after.
#[derive(Clone, Debug, PartialEq)]
pub struct AbLine {
    /// Episode id.
    pub episode_id: String,
    /// "yes"/"no"/"…" before and after.
    pub success: [String; 2],
    /// SPL before and after.
    pub spl: [String; 2],
    /// Steps before and after.
    pub steps: [String; 2],
    /// Failure type before and after ("none" on success).
    pub failure: [String; 2],
}

/// How the panel starts.
#[derive(Clone, Debug)]
pub struct PanelOptions {
    /// The config to edit (and the baseline A).
    pub config: Config,
    /// Split name or episode file.
    pub split: String,
    /// An episode dataset in habitat's layout, read instead of `split`.
    pub dataset: Option<PathBuf>,
    /// Where the episodes' scenes are (splits loaded in the panel are built-in).
    pub scenes: SceneSource,
    /// A `gamap eval` output folder whose results filter the episode list.
    pub eval_dir: Option<PathBuf>,
    /// Episode to select at start.
    pub episode: Option<String>,
    /// Where runs are recorded.
    pub record: RecordTo,
    /// With `eval_dir` and `episode`: if the eval failed that episode, replay it under the
    /// eval's config and pause at its first decisive step.
    pub open_at_decisive: bool,
}

/// The panel's whole state.
pub struct PanelState {
    /// The config being edited (B). Hand-edited attribute sets live in `sets`, and are folded
    /// in by [`PanelState::effective_config`].
    pub config: Config,
    /// The baseline config (A) of the A/B table.
    pub baseline: Config,
    /// The episodes' split name or file.
    pub split: String,
    /// The loaded split.
    pub episodes: Arc<EpisodeSet>,
    /// The selected episode id.
    pub selected: Option<String>,
    /// The episode list's filter.
    pub filter: EpisodeFilter,
    /// Loaded eval results.
    pub eval: Option<EvalResults>,
    /// The target whose attributes are shown.
    pub target: Category,
    /// Working attribute sets by target name (what the agent uses for that target).
    pub sets: BTreeMap<String, AttributeSet>,
    /// The three prompt templates as edited.
    pub prompts: Prompts,
    /// A/B: how many filtered episodes (from the selected one on) to compare.
    pub ab_count: usize,
    /// A/B rows.
    pub ab: Vec<AbRow>,
    /// Runs started, oldest first.
    pub runs: Vec<RunRow>,
    /// The latest step of the current run.
    pub live: Option<StepStatus>,
    /// The step [`PanelState::wait_step`] returned last.
    last_waited_step: Option<StepStatus>,
    /// Where runs are recorded.
    pub record: RecordTo,
    /// The last message for the user (saved, loaded, errors of file actions).
    pub message: String,
    /// The LLM request in flight.
    llm_job: Option<std::sync::mpsc::Receiver<Result<AttributeSet, String>>>,
    /// The last LLM error (shown in red until the next request).
    pub llm_error: Option<String>,
    /// Path typed for Save/Load config.
    pub config_path: String,
    /// Path typed for Save/Load attribute set.
    pub attrs_path: String,
    /// Path typed for loading eval results.
    pub eval_path: String,
    /// The live preview: one frame scored with the edited attributes and method.
    pub preview: PreviewState,
    worker: Worker,
    waker: Waker,
    next_run: u64,
}

impl PanelState {
    /// A panel on `options`; `waker` makes the window redraw when background work reports.
    pub fn new(options: PanelOptions, waker: Waker) -> Result<Self, String> {
        let mut set = match &options.dataset {
            Some(path) => EpisodeSet::load_dataset(path),
            None => load_split(&options.split),
        }
        .map_err(|e| e.to_string())?;
        set.scenes = options.scenes.clone();
        let episodes = Arc::new(set);
        let prompts = Prompts::from_dir(options.config.llm.prompts_dir.as_deref())
            .map_err(|e| e.to_string())?;
        let first = episodes.episodes.first().map(|e| e.episode_id.clone());
        let target = first
            .as_ref()
            .and_then(|id| episodes.episode(id).ok())
            .and_then(|e| e.category().ok())
            .unwrap_or(Category::Chair);
        let mut state = Self {
            baseline: options.config.clone(),
            config: options.config,
            split: options.split,
            episodes,
            selected: first,
            filter: EpisodeFilter::default(),
            eval: None,
            target,
            sets: BTreeMap::new(),
            prompts,
            ab_count: 1,
            ab: Vec::new(),
            runs: Vec::new(),
            live: None,
            last_waited_step: None,
            record: options.record,
            message: String::new(),
            llm_job: None,
            llm_error: None,
            config_path: "ui-config.toml".into(),
            attrs_path: "ui-attributes.toml".into(),
            eval_path: options
                .eval_dir
                .as_ref()
                .map_or(String::new(), |d| d.display().to_string()),
            preview: PreviewState::new(Arc::clone(&waker)),
            worker: Worker::start(Arc::clone(&waker)),
            waker,
            next_run: 1,
        };
        state.adopt_config_sets();
        if let Some(dir) = options.eval_dir {
            state.load_eval(&dir)?;
        }
        if let Some(id) = &options.episode {
            state.episodes.episode(id).map_err(|e| e.to_string())?;
            state.select(id);
            if options.open_at_decisive
                && state
                    .eval_record(id)
                    .is_some_and(|r| !r.decisive.is_empty())
            {
                state.open_at_decisive()?;
            }
        }
        state.ensure_set(state.target);
        Ok(state)
    }

    // ---- attributes ----

    /// Takes the hand-given sets of `self.config` into `sets` (as edited) and forgets the
    /// rest, so the working sets follow the config just loaded.
    fn adopt_config_sets(&mut self) {
        self.sets.clear();
        for given in std::mem::take(&mut self.config.attributes.sets) {
            self.sets.insert(
                given.target.clone(),
                AttributeSet {
                    target: given.target,
                    affordances: given.affordances,
                    geometric: given.geometric,
                    provenance: Provenance::Edited,
                },
            );
        }
    }

    /// Makes sure `target` has a working set (from the config's source; an error message if none).
    pub fn ensure_set(&mut self, target: Category) {
        if self.sets.contains_key(target.name()) {
            return;
        }
        match attrs::source_set(&self.config, &self.prompts, target) {
            Ok(set) => {
                self.sets.insert(target.name().into(), set);
            }
            Err(e) => self.message = e,
        }
    }

    /// The working set of the shown target.
    pub fn current_set(&self) -> Option<&AttributeSet> {
        self.sets.get(self.target.name())
    }

    /// Edits the shown target's set; marks it edited and keeps N_a / N_g equal to its lists.
    pub fn edit_set(&mut self, edit: impl FnOnce(&mut AttributeSet)) {
        self.ensure_set(self.target);
        let Some(set) = self.sets.get_mut(self.target.name()) else {
            return;
        };
        let before = set.clone();
        edit(set);
        if *set != before {
            set.provenance = Provenance::Edited;
        }
    }

    /// Resets the shown target's set to what the config's source gives (curated lists or the
    /// cached LLM answer); the edits are dropped.
    pub fn reset_set(&mut self) {
        match attrs::source_set(&self.config, &self.prompts, self.target) {
            Ok(set) => {
                self.sets.insert(self.target.name().into(), set);
                self.message = format!("reset the {} attributes", self.target.name());
            }
            Err(e) => self.message = e,
        }
    }

    /// Changes N_a or N_g: the shown target's set is taken again from the source for the new
    /// counts, unless it was edited by hand (then its lists are the counts).
    pub fn set_counts(&mut self, n_a: usize, n_g: usize) {
        if (n_a, n_g)
            == (
                self.config.attributes.affordances,
                self.config.attributes.geometric,
            )
        {
            return;
        }
        self.config.attributes.affordances = n_a;
        self.config.attributes.geometric = n_g;
        // Unedited sets follow the counts; edited ones stay as the user wrote them.
        self.sets.retain(|_, s| s.provenance == Provenance::Edited);
        self.ensure_set(self.target);
    }

    /// After the attribute source or the LLM settings changed: unedited sets are taken again
    /// from the (new) source, so what the panel runs is what a saved config resolves.
    pub fn refresh_sets(&mut self) {
        self.sets.retain(|_, s| s.provenance == Provenance::Edited);
        self.ensure_set(self.target);
    }

    /// After a prompt template changed: under the LLM source, an unedited set is taken again
    /// from the cached answer for the new prompts (so the preview re-scores with it); with no
    /// answer cached for them, the set stays and the note says to ask.
    pub fn prompts_edited(&mut self) {
        if self.config.attributes.source != gamap_perception::attributes::AttributeSource::Llm
            || self
                .current_set()
                .is_some_and(|s| s.provenance == Provenance::Edited)
        {
            return;
        }
        match attrs::source_set(&self.config, &self.prompts, self.target) {
            Ok(set) => {
                self.message = format!(
                    "the edited prompts have a cached answer for {}: using it",
                    set.target
                );
                self.sets.insert(set.target.clone(), set);
            }
            Err(_) => {
                self.message = format!(
                    "no cached LLM answer for {} with the edited prompts: press \"Ask the LLM again\" to use them",
                    self.target.name()
                );
            }
        }
    }

    /// Asks the LLM (on a thread) for the shown target with the edited prompts.
    pub fn ask_llm(&mut self) {
        if self.llm_job.is_some() {
            return;
        }
        let (tx, rx) = std::sync::mpsc::channel();
        let (config, prompts, target) = (self.config.clone(), self.prompts.clone(), self.target);
        let waker = Arc::clone(&self.waker);
        self.llm_error = None;
        let spawned = std::thread::Builder::new()
            .name("gamap-ui-llm".into())
            .spawn(move || {
                tx.send(attrs::ask_llm(&config, &prompts, target)).ok();
                waker();
            });
        match spawned {
            Ok(_) => self.llm_job = Some(rx),
            Err(e) => self.llm_error = Some(format!("could not start the LLM request: {e}")),
        }
    }

    /// Whether an LLM request is in flight.
    pub fn llm_busy(&self) -> bool {
        self.llm_job.is_some()
    }

    /// Blocks until the LLM request (if any) ends, then applies it (tests, scripts).
    pub fn wait_llm(&mut self) {
        if let Some(rx) = self.llm_job.take() {
            let result = rx
                .recv()
                .unwrap_or_else(|_| Err("the LLM request thread ended without an answer".into()));
            self.apply_llm(result);
        }
    }

    fn apply_llm(&mut self, result: Result<AttributeSet, String>) {
        match result {
            Ok(set) => {
                self.llm_error = None;
                self.message = format!("the LLM answered for {}", set.target);
                self.sets.insert(set.target.clone(), set);
            }
            // The list stays as it was: a failed request changes nothing.
            Err(e) => self.llm_error = Some(e),
        }
    }

    /// The config a run uses: `config` with every working set its source would not give again
    /// (hand edits, or an LLM answer while the source is the curated lists) as
    /// `[[attributes.sets]]`, so the same file runs the same with `gamap run --config`.
    pub fn effective_config(&self) -> Config {
        let mut c = self.config.clone();
        let source = c.attributes.source;
        c.attributes.sets = self
            .sets
            .values()
            .filter(|s| !reproduced_by(source, &s.provenance))
            .map(|s| AttributeListConfig {
                target: s.target.clone(),
                affordances: s.affordances.clone(),
                geometric: s.geometric.clone(),
            })
            .collect();
        c
    }

    // ---- episodes ----

    /// Reads a `gamap eval` folder: its `episodes.jsonl` filters the list; its `config.toml`
    /// becomes both the edited config and the baseline, so re-runs start from what the eval ran.
    pub fn load_eval(&mut self, dir: &Path) -> Result<(), String> {
        let read = read_records(&dir.join(EPISODES_FILE)).map_err(|e| e.to_string())?;
        if read.records.is_empty() {
            return Err(format!(
                "{} has no results; run `gamap eval --out {}` first",
                dir.join(EPISODES_FILE).display(),
                dir.display()
            ));
        }
        let by_episode = read
            .records
            .into_iter()
            .map(|r| (r.episode_id.clone(), r))
            .collect();
        let config = Config::load(&dir.join("config.toml")).ok();
        if let Some(c) = &config {
            self.config = c.clone();
            self.baseline = c.clone();
            self.adopt_config_sets();
            self.ensure_set(self.target);
        }
        self.eval_path = dir.display().to_string();
        self.eval = Some(EvalResults {
            dir: dir.to_path_buf(),
            by_episode,
            config,
        });
        self.message = format!("loaded the eval results of {}", dir.display());
        Ok(())
    }

    /// The eval record of an episode, if loaded.
    pub fn eval_record(&self, episode_id: &str) -> Option<&EpisodeRecord> {
        self.eval
            .as_ref()
            .and_then(|e| e.by_episode.get(episode_id))
    }

    /// The episodes the filter lets through, in split order.
    pub fn filtered_episodes(&self) -> Vec<&Episode> {
        self.episodes
            .episodes
            .iter()
            .filter(|e| self.filter.accepts(self.eval_record(&e.episode_id)))
            .collect()
    }

    /// Selects an episode and shows its target's attributes.
    pub fn select(&mut self, episode_id: &str) {
        if let Ok(e) = self.episodes.episode(episode_id) {
            if let Ok(c) = e.category() {
                self.target = c;
                self.ensure_set(c);
            }
            self.selected = Some(episode_id.to_string());
        }
    }

    /// Switches the split (clears the selection and the eval filter).
    pub fn load_split(&mut self, split: &str) -> Result<(), String> {
        // A split typed in the panel is a built-in one (scene files come with --episodes).
        let set = load_split(split).map_err(|e| e.to_string())?;
        self.episodes = Arc::new(set);
        self.split = split.to_string();
        self.selected = self.episodes.episodes.first().map(|e| e.episode_id.clone());
        Ok(())
    }

    // ---- runs ----

    fn new_run(&mut self, episode: &Episode, config: &Config, side: Side) -> (u64, String) {
        let id = self.next_run;
        self.next_run += 1;
        let hash = config.hash();
        let name = format!(
            "{}-{}-{}-run{id}",
            episode.episode_id,
            config.policy.method.name(),
            &hash[..8]
        );
        self.runs.push(RunRow {
            id,
            episode_id: episode.episode_id.clone(),
            recording_name: name.clone(),
            config_hash: hash,
            side,
            channels: Vec::new(),
            record: None,
            error: None,
            recording: None,
            set: Arc::clone(&self.episodes),
            sim: config.sim.clone(),
            steps: Vec::new(),
        });
        // Only the newest runs keep their steps for the preview.
        let keep_from = self.runs.len().saturating_sub(KEEP_RUN_STEPS);
        for row in &mut self.runs[..keep_from] {
            row.steps = Vec::new();
        }
        (id, name)
    }

    fn submit(
        &mut self,
        episode: Episode,
        config: Config,
        side: Side,
        start_paused: bool,
    ) -> Result<u64, String> {
        self.submit_pausing_at(episode, config, side, start_paused, None)
    }

    fn submit_pausing_at(
        &mut self,
        episode: Episode,
        config: Config,
        side: Side,
        start_paused: bool,
        pause_at: Option<usize>,
    ) -> Result<u64, String> {
        // The panel's edits get the same range check as a config file.
        config.validate().map_err(|e| e.to_string())?;
        let attributes = episode
            .category()
            .ok()
            .and_then(|c| self.sets.get(c.name()))
            .filter(|_| !matches!(side, Side::Before | Side::Replay))
            .cloned();
        let (run_id, recording_name) = self.new_run(&episode, &config, side);
        let job = Job {
            run_id,
            config,
            attributes,
            set: Arc::clone(&self.episodes),
            episode,
            recording_name,
            record: self.record.clone(),
            start_paused,
            pause_at,
        };
        self.worker.submit(job).map(|()| run_id)
    }

    fn selected_episode(&self) -> Result<Episode, String> {
        let id = self.selected.as_deref().ok_or("select an episode first")?;
        self.episodes
            .episode(id)
            .cloned()
            .map_err(|e| e.to_string())
    }

    /// Runs the selected episode with the edited config (resuming if paused).
    pub fn run_selected(&mut self) -> Result<u64, String> {
        let episode = self.selected_episode()?;
        self.worker.resume();
        self.submit(episode, self.effective_config(), Side::Single, false)
    }

    /// Replays the selected episode's eval failure under the eval's config (the baseline A)
    /// and pauses at its first decisive step, which the preview then shows; the run reproduces
    /// the eval's record, so Step and Resume go on from there as it went.
    pub fn open_at_decisive(&mut self) -> Result<u64, String> {
        let episode = self.selected_episode()?;
        let record = self
            .eval_record(&episode.episode_id)
            .ok_or("load the eval results of this episode first")?;
        let Some(first) = record.decisive.first().copied() else {
            return Err(format!(
                "the eval record of {} names no decisive step (it succeeded, or was written before gamap recorded them)",
                episode.episode_id
            ));
        };
        let step = first.step;
        let record_hash = record.config_hash.clone();
        // The eval's own config: only it reproduces the record (and its decisive step).
        let config =
            self.eval.as_ref().and_then(|e| e.config.clone()).ok_or(
                "the eval folder has no readable config.toml, so its run cannot be replayed",
            )?;
        if config.hash() != record_hash {
            return Err(format!(
                "the eval record of {} was made under config {record_hash}, not the folder's config.toml ({}): it cannot be replayed",
                episode.episode_id,
                config.hash()
            ));
        }
        self.worker.cancel_all();
        self.worker.resume();
        let run_id = self.submit_pausing_at(episode, config, Side::Replay, false, Some(step))?;
        self.preview_step(run_id, step);
        self.message = format!(
            "replaying to step {step} ({}), then pausing",
            first.kind.describe()
        );
        Ok(run_id)
    }

    /// Pauses the current run after its step.
    pub fn pause(&self) {
        self.worker.pause();
    }

    /// Resumes a paused run.
    pub fn resume(&self) {
        self.worker.resume();
    }

    /// One step: of the paused run, or (when idle) the first step of a new run of the selection.
    pub fn step(&mut self) -> Result<(), String> {
        if self.worker.is_busy() {
            self.worker.step();
            return Ok(());
        }
        let episode = self.selected_episode()?;
        self.submit(episode, self.effective_config(), Side::Single, true)
            .map(|_| ())
    }

    /// Cancels everything and runs the selected episode again from its start.
    pub fn rerun(&mut self) -> Result<u64, String> {
        self.worker.cancel_all();
        self.run_selected()
    }

    /// Cancels the current and queued runs.
    pub fn cancel(&self) {
        self.worker.cancel_all();
    }

    /// Whether runs are going or queued.
    pub fn busy(&self) -> bool {
        self.worker.is_busy()
    }

    /// Whether the worker is paused.
    pub fn paused(&self) -> bool {
        self.worker.is_paused()
    }

    /// The episodes an A/B comparison covers: `ab_count` filtered episodes from the selected one.
    pub fn ab_episodes(&self) -> Vec<Episode> {
        let list = self.filtered_episodes();
        let start = self
            .selected
            .as_deref()
            .and_then(|id| list.iter().position(|e| e.episode_id == id))
            .unwrap_or(0);
        list.into_iter()
            .skip(start)
            .take(self.ab_count.max(1))
            .cloned()
            .collect()
    }

    /// Runs the A/B comparison: each episode under the baseline (taken from the eval results
    /// when they hold that episode under the same config hash) and under the edited config.
    pub fn run_ab(&mut self) -> Result<(), String> {
        let episodes = self.ab_episodes();
        if episodes.is_empty() {
            return Err("no episode to compare: select one, or loosen the filter".into());
        }
        self.worker.resume();
        let baseline = self.baseline.clone();
        let base_hash = baseline.hash();
        let edited = self.effective_config();
        self.ab.clear();
        for episode in episodes {
            let before = match self
                .eval_record(&episode.episode_id)
                .filter(|r| r.config_hash == base_hash)
            {
                Some(r) => AbCell::FromEval(Box::new(r.clone())),
                None => AbCell::Run(self.submit(
                    episode.clone(),
                    baseline.clone(),
                    Side::Before,
                    false,
                )?),
            };
            let after =
                AbCell::Run(self.submit(episode.clone(), edited.clone(), Side::After, false)?);
            self.ab.push(AbRow {
                episode_id: episode.episode_id.clone(),
                before,
                after,
            });
        }
        Ok(())
    }

    /// Makes the edited config the new baseline (A).
    pub fn set_baseline(&mut self) {
        self.baseline = self.effective_config();
    }

    fn ab_record<'a>(&'a self, cell: &'a AbCell) -> (Option<&'a EpisodeRecord>, bool) {
        match cell {
            AbCell::FromEval(r) => (Some(r.as_ref()), true),
            AbCell::Run(id) => {
                let row = self.runs.iter().find(|r| r.id == *id);
                (
                    row.and_then(|r| r.record.as_ref()),
                    row.is_some_and(RunRow::finished),
                )
            }
        }
    }

    /// The A/B table's rows as text cells.
    pub fn ab_lines(&self) -> Vec<AbLine> {
        self.ab
            .iter()
            .map(|row| {
                let cells = [self.ab_record(&row.before), self.ab_record(&row.after)];
                let cell = |f: &dyn Fn(&EpisodeRecord) -> String| -> [String; 2] {
                    cells.map(|(rec, done)| match rec {
                        Some(r) => f(r),
                        None if done => "error".to_string(),
                        None => "…".to_string(),
                    })
                };
                AbLine {
                    episode_id: row.episode_id.clone(),
                    success: cell(&|r| if r.metrics.success { "yes" } else { "no" }.into()),
                    spl: cell(&|r| format!("{:.3}", r.metrics.spl)),
                    steps: cell(&|r| r.metrics.steps.to_string()),
                    failure: cell(&|r| r.failure.map_or("none".into(), |f| f.to_string())),
                }
            })
            .collect()
    }

    /// Takes in the worker's, the preview's and the LLM's reports, and asks for a new preview
    /// if an edit changed what it shows; call once per frame.
    pub fn poll(&mut self) {
        for event in self.worker.poll() {
            self.apply(event);
        }
        if let Some(rx) = &self.llm_job
            && let Ok(result) = rx.try_recv()
        {
            self.llm_job = None;
            self.apply_llm(result);
        }
        self.preview.poll();
        self.update_preview();
    }

    // ---- preview ----

    /// The frame the preview shows: the user's choice, else the selected episode's start view.
    pub fn preview_choice(&self) -> Option<FrameChoice> {
        self.preview.choice.clone().or_else(|| {
            self.selected.as_ref().map(|id| FrameChoice::Start {
                episode_id: id.clone(),
            })
        })
    }

    /// How the chosen frame is produced, or why it cannot be.
    pub fn preview_source(&self, choice: &FrameChoice) -> Result<FrameSource, String> {
        match choice {
            FrameChoice::Start { episode_id } => Ok(FrameSource::Start {
                set: Arc::clone(&self.episodes),
                episode_id: episode_id.clone(),
                sim: self.config.sim.clone(),
            }),
            FrameChoice::Step { run_id, step } => {
                let row = self
                    .runs
                    .iter()
                    .find(|r| r.id == *run_id)
                    .ok_or_else(|| format!("run {run_id} is not in the panel's history"))?;
                let snapshot = row
                    .steps
                    .iter()
                    .find(|s| s.step == *step)
                    .ok_or_else(|| {
                        format!(
                            "run {run_id} has no step {step} kept (only the newest {KEEP_RUN_STEPS} runs keep their steps)"
                        )
                    })?;
                Ok(FrameSource::Step {
                    set: Arc::clone(&row.set),
                    episode_id: row.episode_id.clone(),
                    sim: row.sim.clone(),
                    snapshot: snapshot.clone(),
                })
            }
            FrameChoice::File(path) => Ok(FrameSource::File(path.clone())),
        }
    }

    /// What the preview scores with: the shown target's working set and the edited
    /// perception settings.
    pub fn preview_scoring(&self) -> Option<ScoringSpec> {
        let set = self.current_set()?;
        Some(ScoringSpec {
            target: set.target.clone(),
            affordances: set.affordances.clone(),
            geometric: set.geometric.clone(),
            perception: self.config.perception.clone(),
        })
    }

    /// Asks the preview thread for the chosen frame under the current edits, if that differs
    /// from what it was asked last (every edit that changes the channels or the scoring does).
    pub fn update_preview(&mut self) {
        let (Some(choice), Some(scoring)) = (self.preview_choice(), self.preview_scoring()) else {
            return;
        };
        // Answers for another frame are stale from here on, even before a request is made.
        self.preview.expect(&choice);
        // A step the run has not reached yet (a replay on its way to it): wait for it.
        if let FrameChoice::Step { run_id, step } = &choice
            && let Some(row) = self.runs.iter().find(|r| r.id == *run_id)
            && !row.finished()
            && row.steps.last().is_none_or(|s| s.step < *step)
        {
            self.preview.waiting = Some(format!("waiting for run {run_id} to reach step {step}"));
            return;
        }
        self.preview.waiting = None;
        match self.preview_source(&choice) {
            Ok(source) => {
                self.preview.request(choice, source, scoring);
            }
            Err(e) => self.preview.error = Some(e),
        }
    }

    /// Blocks until the preview shows the current edits (tests, benchmarks, scripts).
    pub fn wait_preview(&mut self) {
        self.poll();
        self.preview.wait();
    }

    /// Shows step `step` of run `run_id` in the preview.
    pub fn preview_step(&mut self, run_id: u64, step: usize) {
        self.preview.choice = Some(FrameChoice::Step { run_id, step });
    }

    /// Shows the selected episode's start view (and follows the selection).
    pub fn preview_start_view(&mut self) {
        self.preview.choice = None;
    }

    /// Shows an image file.
    pub fn preview_file(&mut self, path: &Path) {
        self.preview.choice = Some(FrameChoice::File(path.to_path_buf()));
    }

    /// "Run from here": runs the previewed frame's episode again with the edited config, from
    /// its start (the agent builds its map from the first step, so a run cannot begin mid-way
    /// with the same state).
    pub fn run_from_preview(&mut self) -> Result<u64, String> {
        let episode_id = match self.preview_choice() {
            Some(FrameChoice::Start { episode_id }) => episode_id,
            Some(FrameChoice::Step { run_id, .. }) => self
                .runs
                .iter()
                .find(|r| r.id == run_id)
                .map(|r| r.episode_id.clone())
                .ok_or_else(|| format!("run {run_id} is not in the panel's history"))?,
            Some(FrameChoice::File(_)) => {
                return Err("an image file belongs to no episode: preview a run's step or an episode's start view to run it".into());
            }
            None => return Err("select an episode first".into()),
        };
        if self.episodes.episode(&episode_id).is_err() {
            return Err(format!(
                "episode {episode_id} is not in the loaded split {}; load its split again to run it",
                self.split
            ));
        }
        self.select(&episode_id);
        self.run_selected()
    }

    /// Blocks until every queued run has ended, applying their events (tests, scripts).
    pub fn wait_idle(&mut self) {
        self.poll();
        while self.runs.iter().any(|r| !r.finished()) {
            match self.worker.wait_event() {
                Some(event) => self.apply(event),
                None => break,
            }
        }
    }

    /// Blocks until a step report that no earlier call returned (tests of Pause/Step): the
    /// newest one if a frame's [`PanelState::poll`] already took it in, else the next.
    pub fn wait_step(&mut self) -> Option<StepStatus> {
        if let Some(s) = &self.live
            && self.last_waited_step.as_ref() != Some(s)
        {
            self.last_waited_step = Some(s.clone());
            return Some(s.clone());
        }
        loop {
            match self.worker.wait_event()? {
                WorkerEvent::Step(s) => {
                    self.live = Some(s.clone());
                    self.last_waited_step = Some(s.clone());
                    return Some(s);
                }
                other => {
                    let finished = matches!(other, WorkerEvent::Finished { .. });
                    self.apply(other);
                    if finished && !self.busy() {
                        return None;
                    }
                }
            }
        }
    }

    fn apply(&mut self, event: WorkerEvent) {
        match event {
            WorkerEvent::Started { run_id, channels } => {
                if let Some(row) = self.runs.iter_mut().find(|r| r.id == run_id) {
                    row.channels = channels;
                }
            }
            WorkerEvent::Snapshot { run_id, snapshot } => {
                // Only the newest runs keep their steps (an A/B batch queues many at once).
                let keep_from = self.runs.len().saturating_sub(KEEP_RUN_STEPS);
                if let Some(row) = self.runs[keep_from..].iter_mut().find(|r| r.id == run_id) {
                    row.steps.push(*snapshot);
                }
            }
            WorkerEvent::Step(s) => self.live = Some(s),
            WorkerEvent::Finished {
                run_id,
                result,
                recording,
            } => {
                if let Some(row) = self.runs.iter_mut().find(|r| r.id == run_id) {
                    match result {
                        Ok(r) => row.record = Some(*r),
                        Err(e) => row.error = Some(e),
                    }
                    row.recording = recording;
                }
            }
        }
    }

    /// The live status line. The distance to the goal is privileged ground truth, shown for the
    /// user only, and labelled so.
    pub fn status_line(&self) -> String {
        let Some(s) = &self.live else {
            return "idle".into();
        };
        let episode = self
            .runs
            .iter()
            .find(|r| r.id == s.run_id)
            .map_or("?", |r| r.episode_id.as_str());
        format!(
            "run {} ({episode}): step {}, {:?}, {:?}; best frontier value {}; distance to goal {} (privileged ground truth, not seen by the agent){}",
            s.run_id,
            s.step,
            s.mode,
            s.action,
            s.best_frontier_value
                .map_or("-".into(), |v| format!("{v:.3}")),
            s.privileged_distance_to_goal
                .map_or("-".into(), |d| format!("{d:.2} m")),
            if self.paused() { " [paused]" } else { "" }
        )
    }

    // ---- files ----

    /// Saves the effective config as TOML. Edited prompt templates are written beside it
    /// (`<file stem>.prompts/`) and named in `[llm] prompts_dir`, so `gamap run --config FILE`
    /// (and its LLM cache lookups) see exactly what the panel saw.
    pub fn save_config(&mut self, path: &Path) -> Result<(), String> {
        let mut config = self.effective_config();
        let saved_prompts = Prompts::from_dir(config.llm.prompts_dir.as_deref()).ok();
        if saved_prompts.as_ref() != Some(&self.prompts) {
            let stem = path
                .file_stem()
                .map_or("config".into(), |s| s.to_string_lossy().to_string());
            let dir = path.with_file_name(format!("{stem}.prompts"));
            std::fs::create_dir_all(&dir)
                .map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
            for (name, text) in FILES.iter().zip([
                &self.prompts.system,
                &self.prompts.affordance,
                &self.prompts.geometric,
            ]) {
                std::fs::write(dir.join(name), format!("{text}\n"))
                    .map_err(|e| format!("cannot write {}: {e}", dir.join(name).display()))?;
            }
            config.llm.prompts_dir = Some(dir);
        }
        if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
            std::fs::create_dir_all(parent)
                .map_err(|e| format!("cannot create {}: {e}", parent.display()))?;
        }
        std::fs::write(path, config.to_toml())
            .map_err(|e| format!("cannot write {}: {e}", path.display()))?;
        self.config.llm.prompts_dir = config.llm.prompts_dir;
        self.message = format!(
            "saved {}; run it with: gamap run --config {} --episode EPISODE",
            path.display(),
            path.display()
        );
        Ok(())
    }

    /// Loads a config (its hand-given sets become the working sets; the baseline stays).
    pub fn load_config(&mut self, path: &Path) -> Result<(), String> {
        let config = Config::load(path).map_err(|e| e.to_string())?;
        let prompts =
            Prompts::from_dir(config.llm.prompts_dir.as_deref()).map_err(|e| e.to_string())?;
        self.config = config;
        self.prompts = prompts;
        self.adopt_config_sets();
        self.ensure_set(self.target);
        self.message = format!("loaded {}", path.display());
        Ok(())
    }

    /// Saves the shown target's attribute set as TOML.
    pub fn save_attributes(&mut self, path: &Path) -> Result<(), String> {
        let set = self
            .current_set()
            .ok_or("no attribute set to save for this target")?;
        let text = toml::to_string_pretty(set).map_err(|e| e.to_string())?;
        std::fs::write(path, text).map_err(|e| format!("cannot write {}: {e}", path.display()))?;
        self.message = format!("saved {}", path.display());
        Ok(())
    }

    /// Loads an attribute set from TOML; it becomes its target's working set, marked edited
    /// (a file is a hand-given list), and its target is shown.
    pub fn load_attributes(&mut self, path: &Path) -> Result<(), String> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| format!("cannot read {}: {e}", path.display()))?;
        let mut set: AttributeSet = toml::from_str(&text).map_err(|e| {
            format!(
                "{} is not an attribute set ({}); save one from the panel to see the format",
                path.display(),
                e.to_string().trim()
            )
        })?;
        let target: Category = set
            .target
            .parse()
            .map_err(|_| format!("{}: unknown target '{}'", path.display(), set.target))?;
        if set.is_empty() {
            return Err(format!("{}: the set has no attribute", path.display()));
        }
        set.target = target.name().into();
        set.provenance = Provenance::Edited;
        self.target = target;
        self.sets.insert(set.target.clone(), set);
        self.message = format!("loaded {}", path.display());
        Ok(())
    }
}

/// Whether `source` gives a set of this provenance again by itself (curated lists from the
/// curated source; an LLM answer, cached when it was made, from the LLM source).
fn reproduced_by(
    source: gamap_perception::attributes::AttributeSource,
    provenance: &Provenance,
) -> bool {
    use gamap_perception::attributes::AttributeSource;
    matches!(
        (source, provenance),
        (AttributeSource::Curated, Provenance::CuratedDefault)
            | (
                AttributeSource::Llm,
                Provenance::Cache { .. } | Provenance::Llm { .. }
            )
    )
}
