//! The runs section: the runs the panel started, the worker that runs them, the live step, and
//! the A/B comparison's rows.

use std::sync::Arc;

use crate::error::PanelError;
use crate::preview::StepSnapshot;
use crate::worker::{Job, RecordTo, StepStatus, Worker, WorkerEvent};
use gamap_agent::config::Config;
use gamap_eval::results::EpisodeRecord;
use gamap_perception::attributes::AttributeSet;
use gamap_sim::env::SimConfig;
use gamap_sim::episode::{Episode, EpisodeSet};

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

impl Side {
    /// Whether a run of this side uses the panel's working attribute sets (the baseline and a
    /// replay run their config's own).
    fn uses_working_sets(self) -> bool {
        matches!(self, Side::Single | Side::After)
    }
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

/// What a new run is: the episode, the config, its side, how it starts.
pub struct RunRequest {
    /// The episode.
    pub episode: Episode,
    /// The split it is in.
    pub set: Arc<EpisodeSet>,
    /// The config it runs under.
    pub config: Config,
    /// Its A/B side.
    pub side: Side,
    /// The working set of its target, used by the sides that take the panel's edits.
    pub working_set: Option<AttributeSet>,
    /// Starts paused before its first step (Step when idle).
    pub start_paused: bool,
    /// Pauses when it reaches this step (a replay to its decisive step).
    pub pause_at: Option<usize>,
}

/// The runs section.
pub struct Runs {
    /// Runs started, oldest first.
    pub rows: Vec<RunRow>,
    /// The latest step of the current run.
    pub live: Option<StepStatus>,
    /// Where runs are recorded.
    pub record: RecordTo,
    /// A/B: how many filtered episodes (from the selected one on) to compare.
    pub ab_count: usize,
    /// A/B rows.
    pub ab: Vec<AbRow>,
    /// The step [`Runs::wait_step`] returned last.
    last_waited_step: Option<StepStatus>,
    worker: Worker,
    next_run: u64,
}

impl Runs {
    /// No runs yet; `worker` runs them, recording to `record`.
    pub fn new(worker: Worker, record: RecordTo) -> Runs {
        Runs {
            rows: Vec::new(),
            live: None,
            record,
            ab_count: 1,
            ab: Vec::new(),
            last_waited_step: None,
            worker,
            next_run: 1,
        }
    }

    /// The run with this id.
    pub fn row(&self, run_id: u64) -> Result<&RunRow, PanelError> {
        self.rows
            .iter()
            .find(|r| r.id == run_id)
            .ok_or(PanelError::UnknownRun(run_id))
    }

    /// Queues a run; its id. The config gets the range check a config file gets.
    pub fn submit(&mut self, request: RunRequest) -> Result<u64, PanelError> {
        request.config.validate()?;
        let RunRequest {
            episode,
            set,
            config,
            side,
            working_set,
            start_paused,
            pause_at,
        } = request;
        let id = self.next_run;
        self.next_run += 1;
        let hash = config.hash();
        let recording_name = format!(
            "{}-{}-{}-run{id}",
            episode.episode_id,
            config.policy.method.name(),
            &hash[..8]
        );
        self.rows.push(RunRow {
            id,
            episode_id: episode.episode_id.clone(),
            recording_name: recording_name.clone(),
            config_hash: hash,
            side,
            channels: Vec::new(),
            record: None,
            error: None,
            recording: None,
            set: Arc::clone(&set),
            sim: config.sim.clone(),
            steps: Vec::new(),
        });
        // Only the newest runs keep their steps for the preview.
        let keep_from = self.rows.len().saturating_sub(KEEP_RUN_STEPS);
        for row in &mut self.rows[..keep_from] {
            row.steps = Vec::new();
        }
        let job = Job {
            run_id: id,
            config,
            attributes: working_set.filter(|_| side.uses_working_sets()),
            set,
            episode,
            recording_name,
            record: self.record.clone(),
            start_paused,
            pause_at,
        };
        self.worker.submit(job).map(|()| id)
    }

    /// Pauses the current run after its step.
    pub fn pause(&self) {
        self.worker.pause();
    }

    /// Resumes a paused run.
    pub fn resume(&self) {
        self.worker.resume();
    }

    /// One more step of the paused run.
    pub fn step(&self) {
        self.worker.step();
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

    /// Takes in the worker's reports.
    pub fn poll(&mut self) {
        for event in self.worker.poll() {
            self.apply(event);
        }
    }

    /// Blocks until every queued run has ended, applying their events (tests, scripts).
    pub fn wait_idle(&mut self) {
        self.poll();
        while self.rows.iter().any(|r| !r.finished()) {
            match self.worker.wait_event() {
                Some(event) => self.apply(event),
                None => break,
            }
        }
    }

    /// Blocks until a step report that no earlier call returned (tests of Pause/Step): the
    /// newest one if a frame's poll already took it in, else the next.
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
                if let Some(row) = self.rows.iter_mut().find(|r| r.id == run_id) {
                    row.channels = channels;
                }
            }
            WorkerEvent::Snapshot { run_id, snapshot } => {
                // Only the newest runs keep their steps (an A/B batch queues many at once).
                let keep_from = self.rows.len().saturating_sub(KEEP_RUN_STEPS);
                if let Some(row) = self.rows[keep_from..].iter_mut().find(|r| r.id == run_id) {
                    row.steps.push(*snapshot);
                }
            }
            WorkerEvent::Step(s) => self.live = Some(s),
            WorkerEvent::Finished {
                run_id,
                result,
                recording,
            } => {
                if let Some(row) = self.rows.iter_mut().find(|r| r.id == run_id) {
                    match result {
                        Ok(r) => row.record = Some(*r),
                        Err(e) => row.error = Some(e),
                    }
                    row.recording = recording;
                }
            }
        }
    }

    fn ab_record<'a>(&'a self, cell: &'a AbCell) -> (Option<&'a EpisodeRecord>, bool) {
        match cell {
            AbCell::FromEval(r) => (Some(r.as_ref()), true),
            AbCell::Run(id) => {
                let row = self.rows.iter().find(|r| r.id == *id);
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

    /// The live status line. The distance to the goal is privileged ground truth, shown for the
    /// user only, and labelled so.
    pub fn status_line(&self) -> String {
        let Some(s) = &self.live else {
            return "idle".into();
        };
        let episode = self.row(s.run_id).map_or("?", |r| r.episode_id.as_str());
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
}
