//! [`PanelState`]: everything the panel shows and edits, and every action it offers, as plain
//! methods; the egui drawing (`ui::panel`) only calls them. It is split along the panel's
//! sections — [`episodes`] (the list, its filter, eval results), [`attributes`] (the working
//! sets, prompts, the LLM), [`runs`] (the runs, the worker, A/B) and the preview — and keeps
//! here only what joins them: the edited and baseline configs, and the actions that read more
//! than one section.

pub mod attributes;
pub mod episodes;
pub mod runs;

use std::path::{Path, PathBuf};
use std::sync::Arc;

use crate::Waker;
use crate::error::PanelError;
use crate::preview::{FrameChoice, FrameSource, PreviewState, ScoringSpec};
use crate::worker::{RecordTo, StepStatus, Worker};
use gamap_agent::config::Config;
use gamap_perception::attributes::prompts::{FILES, Prompts};
use gamap_sim::episode::{Episode, EpisodeSet, load_split};
use gamap_sim::scene::SceneSource;
use gamap_task::task::Category;

pub use attributes::AttributeEditor;
pub use episodes::{EpisodeFilter, EpisodeList, EvalResults, OutcomeFilter};
pub use runs::{AbCell, AbLine, AbRow, KEEP_RUN_STEPS, RunRequest, RunRow, Runs, Side};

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
    /// The config being edited (B). Hand-edited attribute sets live in `attributes`, and are
    /// folded in by [`PanelState::effective_config`].
    pub config: Config,
    /// The baseline config (A) of the A/B table.
    pub baseline: Config,
    /// The episodes section.
    pub episodes: EpisodeList,
    /// The attributes section.
    pub attributes: AttributeEditor,
    /// The runs section.
    pub runs: Runs,
    /// The live preview: one frame scored with the edited attributes and method.
    pub preview: PreviewState,
    /// The last message for the user (saved, loaded, what went wrong).
    pub message: String,
    /// Path typed for Save/Load config.
    pub config_path: String,
    waker: Waker,
}

impl PanelState {
    /// A panel on `options`; `waker` makes the window redraw when background work reports.
    pub fn new(options: PanelOptions, waker: Waker) -> Result<Self, PanelError> {
        let mut set = match &options.dataset {
            Some(path) => EpisodeSet::load_dataset(path),
            None => load_split(&options.split),
        }?;
        set.scenes = options.scenes.clone();
        let episodes = EpisodeList::new(options.split, set);
        let prompts = Prompts::from_dir(options.config.llm.prompts_dir.as_deref())?;
        let target = episodes.first_target().unwrap_or(Category::Chair);
        let mut state = Self {
            baseline: options.config.clone(),
            config: options.config,
            episodes,
            attributes: AttributeEditor::new(target, prompts),
            runs: Runs::new(Worker::start(Arc::clone(&waker)), options.record),
            preview: PreviewState::new(Arc::clone(&waker)),
            message: String::new(),
            config_path: "ui-config.toml".into(),
            waker,
        };
        state.adopt_config_sets();
        if let Some(dir) = options.eval_dir {
            state.load_eval(&dir)?;
        }
        if let Some(id) = &options.episode {
            state.episodes.set.episode(id)?;
            state.select(id);
            if options.open_at_decisive
                && state
                    .episodes
                    .eval_record(id)
                    .is_some_and(|r| !r.decisive.is_empty())
            {
                state.open_at_decisive()?;
            }
        }
        let shown = state.attributes.target;
        state.ensure_set(shown);
        Ok(state)
    }

    /// Shows `note`'s sentence, if it is one, in the message line.
    fn say(&mut self, note: Result<(), String>) {
        if let Err(e) = note {
            self.message = e;
        }
    }

    // ---- attributes ----

    fn adopt_config_sets(&mut self) {
        self.attributes.adopt_config_sets(&mut self.config);
    }

    /// Makes sure `target` has a working set (from the config's source; a message if none).
    pub fn ensure_set(&mut self, target: Category) {
        let made = self.attributes.ensure_set(&self.config, target);
        self.say(made);
    }

    /// Edits the shown target's set; marks it edited when the edit changed it.
    pub fn edit_set(&mut self, edit: impl FnOnce(&mut gamap_perception::attributes::AttributeSet)) {
        let edited = self.attributes.edit_set(&self.config, edit);
        self.say(edited);
    }

    /// Resets the shown target's set to what the config's source gives (curated lists or the
    /// cached LLM answer); the edits are dropped.
    pub fn reset_set(&mut self) {
        match self.attributes.reset_set(&self.config) {
            Ok(note) | Err(note) => self.message = note,
        }
    }

    /// Changes N_a or N_g: the shown target's set is taken again from the source for the new
    /// counts, unless it was edited by hand (then its lists are the counts).
    pub fn set_counts(&mut self, n_a: usize, n_g: usize) {
        let counts = &mut self.config.attributes;
        if (n_a, n_g) == (counts.affordances, counts.geometric) {
            return;
        }
        (counts.affordances, counts.geometric) = (n_a, n_g);
        self.refresh_sets();
    }

    /// After the attribute source or the LLM settings changed: unedited sets are taken again
    /// from the (new) source, so what the panel runs is what a saved config resolves.
    pub fn refresh_sets(&mut self) {
        let refreshed = self.attributes.refresh(&self.config);
        self.say(refreshed);
    }

    /// After a prompt template changed (see [`AttributeEditor::prompts_edited`]).
    pub fn prompts_edited(&mut self) {
        if let Some(note) = self.attributes.prompts_edited(&self.config) {
            self.message = note;
        }
    }

    /// Asks the LLM (on a thread) for the shown target with the edited prompts.
    pub fn ask_llm(&mut self) {
        self.attributes.ask_llm(&self.config, &self.waker);
    }

    /// Blocks until the LLM request (if any) ends, then applies it (tests, scripts).
    pub fn wait_llm(&mut self) {
        if let Some(note) = self.attributes.wait_llm() {
            self.message = note;
        }
    }

    /// The config a run uses: `config` with every working set its source would not give again
    /// (hand edits, or an LLM answer while the source is the curated lists) as
    /// `[[attributes.sets]]`, so the same file runs the same with `gamap run --config`.
    pub fn effective_config(&self) -> Config {
        let mut c = self.config.clone();
        c.attributes.sets = self.attributes.sets_for_config(c.attributes.source);
        c
    }

    // ---- episodes ----

    /// Reads a `gamap eval` folder: its `episodes.jsonl` filters the list; its `config.toml`
    /// becomes both the edited config and the baseline, so re-runs start from what the eval ran.
    pub fn load_eval(&mut self, dir: &Path) -> Result<(), PanelError> {
        let eval = EvalResults::read(dir)?;
        if let Some(c) = &eval.config {
            self.config = c.clone();
            self.baseline = c.clone();
            self.adopt_config_sets();
            self.ensure_set(self.attributes.target);
        }
        self.episodes.eval_path = dir.display().to_string();
        self.episodes.eval = Some(eval);
        self.message = format!("loaded the eval results of {}", dir.display());
        Ok(())
    }

    /// Selects an episode and shows its target's attributes.
    pub fn select(&mut self, episode_id: &str) {
        if let Some(target) = self.episodes.select(episode_id) {
            let shown = self.attributes.show(&self.config, target);
            self.say(shown);
        }
    }

    /// Switches to a built-in split.
    pub fn load_split(&mut self, split: &str) -> Result<(), PanelError> {
        self.episodes.load_split(split)
    }

    // ---- runs ----

    fn submit(
        &mut self,
        episode: Episode,
        config: Config,
        side: Side,
        start_paused: bool,
        pause_at: Option<usize>,
    ) -> Result<u64, PanelError> {
        let working_set = episode
            .category()
            .ok()
            .and_then(|c| self.attributes.sets.get(c.name()))
            .cloned();
        self.runs.submit(RunRequest {
            episode,
            set: Arc::clone(&self.episodes.set),
            config,
            side,
            working_set,
            start_paused,
            pause_at,
        })
    }

    /// Runs the selected episode with the edited config (resuming if paused).
    pub fn run_selected(&mut self) -> Result<u64, PanelError> {
        let episode = self.episodes.selected_episode()?;
        self.runs.resume();
        self.submit(episode, self.effective_config(), Side::Single, false, None)
    }

    /// Replays the selected episode's eval failure under the eval's config (the baseline A)
    /// and pauses at its first decisive step, which the preview then shows; the run reproduces
    /// the eval's record, so Step and Resume go on from there as it went.
    pub fn open_at_decisive(&mut self) -> Result<u64, PanelError> {
        let episode = self.episodes.selected_episode()?;
        let record = self
            .episodes
            .eval_record(&episode.episode_id)
            .ok_or_else(|| PanelError::refused("load the eval results of this episode first"))?;
        let Some(first) = record.decisive.first().copied() else {
            return Err(PanelError::refused(format!(
                "the eval record of {} names no decisive step (it succeeded, or was written before gamap recorded them)",
                episode.episode_id
            )));
        };
        let step = first.step;
        let record_hash = record.config_hash.clone();
        // The eval's own config: only it reproduces the record (and its decisive step).
        let config = self
            .episodes
            .eval
            .as_ref()
            .and_then(|e| e.config.clone())
            .ok_or_else(|| {
                PanelError::refused(
                    "the eval folder has no readable config.toml, so its run cannot be replayed",
                )
            })?;
        if config.hash() != record_hash {
            return Err(PanelError::refused(format!(
                "the eval record of {} was made under config {record_hash}, not the folder's config.toml ({}): it cannot be replayed",
                episode.episode_id,
                config.hash()
            )));
        }
        self.runs.cancel();
        self.runs.resume();
        let run_id = self.submit(episode, config, Side::Replay, false, Some(step))?;
        self.preview_step(run_id, step);
        self.message = format!(
            "replaying to step {step} ({}), then pausing",
            first.kind.describe()
        );
        Ok(run_id)
    }

    /// One step: of the paused run, or (when idle) the first step of a new run of the selection.
    pub fn step(&mut self) -> Result<(), PanelError> {
        if self.runs.busy() {
            self.runs.step();
            return Ok(());
        }
        let episode = self.episodes.selected_episode()?;
        self.submit(episode, self.effective_config(), Side::Single, true, None)
            .map(|_| ())
    }

    /// Cancels everything and runs the selected episode again from its start.
    pub fn rerun(&mut self) -> Result<u64, PanelError> {
        self.runs.cancel();
        self.run_selected()
    }

    /// The episodes an A/B comparison covers: `runs.ab_count` filtered episodes from the
    /// selected one.
    pub fn ab_episodes(&self) -> Vec<Episode> {
        self.episodes.from_selected(self.runs.ab_count)
    }

    /// Runs the A/B comparison: each episode under the baseline (taken from the eval results
    /// when they hold that episode under the same config hash) and under the edited config.
    pub fn run_ab(&mut self) -> Result<(), PanelError> {
        let episodes = self.ab_episodes();
        if episodes.is_empty() {
            return Err(PanelError::refused(
                "no episode to compare: select one, or loosen the filter",
            ));
        }
        self.runs.resume();
        let baseline = self.baseline.clone();
        let base_hash = baseline.hash();
        let edited = self.effective_config();
        self.runs.ab.clear();
        for episode in episodes {
            let before = match self
                .episodes
                .eval_record(&episode.episode_id)
                .filter(|r| r.config_hash == base_hash)
            {
                Some(r) => AbCell::FromEval(Box::new(r.clone())),
                None => AbCell::Run(self.submit(
                    episode.clone(),
                    baseline.clone(),
                    Side::Before,
                    false,
                    None,
                )?),
            };
            let after = AbCell::Run(self.submit(
                episode.clone(),
                edited.clone(),
                Side::After,
                false,
                None,
            )?);
            self.runs.ab.push(AbRow {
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

    /// Takes in the worker's, the preview's and the LLM's reports, and asks for a new preview
    /// if an edit changed what it shows; call once per frame.
    pub fn poll(&mut self) {
        self.runs.poll();
        if let Some(note) = self.attributes.poll_llm() {
            self.message = note;
        }
        self.preview.poll();
        self.update_preview();
    }

    /// Blocks until every queued run has ended (tests, scripts).
    pub fn wait_idle(&mut self) {
        self.poll();
        self.runs.wait_idle();
    }

    /// Blocks until a step report that no earlier call returned (see [`Runs::wait_step`]).
    pub fn wait_step(&mut self) -> Option<StepStatus> {
        self.runs.wait_step()
    }

    // ---- preview ----

    /// The frame the preview shows: the user's choice, else the selected episode's start view.
    pub fn preview_choice(&self) -> Option<FrameChoice> {
        self.preview.choice.clone().or_else(|| {
            self.episodes
                .selected
                .as_ref()
                .map(|id| FrameChoice::Start {
                    episode_id: id.clone(),
                })
        })
    }

    /// How the chosen frame is produced, or why it cannot be.
    pub fn preview_source(&self, choice: &FrameChoice) -> Result<FrameSource, PanelError> {
        match choice {
            FrameChoice::Start { episode_id } => Ok(FrameSource::Start {
                set: Arc::clone(&self.episodes.set),
                episode_id: episode_id.clone(),
                sim: self.config.sim.clone(),
            }),
            FrameChoice::Step { run_id, step } => {
                let row = self.runs.row(*run_id)?;
                let snapshot =
                    row.steps
                        .iter()
                        .find(|s| s.step == *step)
                        .ok_or(PanelError::StepNotKept {
                            run_id: *run_id,
                            step: *step,
                            keep: KEEP_RUN_STEPS,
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
        let set = self.attributes.current_set()?;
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
            && let Ok(row) = self.runs.row(*run_id)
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
            Err(e) => self.preview.error = Some(e.to_string()),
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
    pub fn run_from_preview(&mut self) -> Result<u64, PanelError> {
        let episode_id = match self.preview_choice() {
            Some(FrameChoice::Start { episode_id }) => episode_id,
            Some(FrameChoice::Step { run_id, .. }) => self.runs.row(run_id)?.episode_id.clone(),
            Some(FrameChoice::File(_)) => {
                return Err(PanelError::refused(
                    "an image file belongs to no episode: preview a run's step or an episode's start view to run it",
                ));
            }
            None => return Err(PanelError::NoEpisodeSelected),
        };
        if self.episodes.set.episode(&episode_id).is_err() {
            return Err(PanelError::refused(format!(
                "episode {episode_id} is not in the loaded split {}; load its split again to run it",
                self.episodes.split
            )));
        }
        self.select(&episode_id);
        self.run_selected()
    }

    /// The live status line (see [`Runs::status_line`]).
    pub fn status_line(&self) -> String {
        self.runs.status_line()
    }

    // ---- files ----

    /// Saves the effective config as TOML. Edited prompt templates are written beside it
    /// (`<file stem>.prompts/`) and named in `[llm] prompts_dir`, so `gamap run --config FILE`
    /// (and its LLM cache lookups) see exactly what the panel saw.
    pub fn save_config(&mut self, path: &Path) -> Result<(), PanelError> {
        let file_error = |action, path: &Path| {
            let path = path.to_path_buf();
            move |source| PanelError::File {
                action,
                path,
                source,
            }
        };
        let mut config = self.effective_config();
        let saved_prompts = Prompts::from_dir(config.llm.prompts_dir.as_deref()).ok();
        let prompts = &self.attributes.prompts;
        if saved_prompts.as_ref() != Some(prompts) {
            let stem = path
                .file_stem()
                .map_or("config".into(), |s| s.to_string_lossy().to_string());
            let dir = path.with_file_name(format!("{stem}.prompts"));
            std::fs::create_dir_all(&dir).map_err(file_error("create", &dir))?;
            for (name, text) in
                FILES
                    .iter()
                    .zip([&prompts.system, &prompts.affordance, &prompts.geometric])
            {
                let file = dir.join(name);
                std::fs::write(&file, format!("{text}\n")).map_err(file_error("write", &file))?;
            }
            config.llm.prompts_dir = Some(dir);
        }
        if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
            std::fs::create_dir_all(parent).map_err(file_error("create", parent))?;
        }
        std::fs::write(path, config.to_toml()).map_err(file_error("write", path))?;
        self.config.llm.prompts_dir = config.llm.prompts_dir;
        self.message = format!(
            "saved {}; run it with: gamap run --config {} --episode EPISODE",
            path.display(),
            path.display()
        );
        Ok(())
    }

    /// Loads a config (its hand-given sets become the working sets; the baseline stays).
    pub fn load_config(&mut self, path: &Path) -> Result<(), PanelError> {
        let config = Config::load(path)?;
        let prompts = Prompts::from_dir(config.llm.prompts_dir.as_deref())?;
        self.config = config;
        self.attributes.prompts = prompts;
        self.adopt_config_sets();
        self.ensure_set(self.attributes.target);
        self.message = format!("loaded {}", path.display());
        Ok(())
    }

    /// Saves the shown target's attribute set as TOML.
    pub fn save_attributes(&mut self, path: &Path) -> Result<(), PanelError> {
        self.attributes.save(path)?;
        self.message = format!("saved {}", path.display());
        Ok(())
    }

    /// Loads an attribute set from TOML; it becomes its target's working set, marked edited
    /// (a file is a hand-given list), and its target is shown.
    pub fn load_attributes(&mut self, path: &Path) -> Result<(), PanelError> {
        self.attributes.load(path)?;
        self.message = format!("loaded {}", path.display());
        Ok(())
    }
}
