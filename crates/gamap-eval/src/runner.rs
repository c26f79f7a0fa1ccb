//! Runs one episode: simulator + agent, step by step, with ground-truth bookkeeping for the
//! metrics and the failure analysis. Observers (recorders, the UI) see every step.

use std::time::Instant;

use crate::failure::{EpisodeFacts, StepLog, classify, decisive_steps, detection_hits_goal};
use crate::results::EpisodeRecord;
use gamap_agent::agent::{Agent, AgentError, StairEvent, StepTrace};
use gamap_agent::config::Config;
use gamap_perception::attributes::AttributeSource;
use gamap_perception::attributes::{AttributeError, AttributeSet, Provenance, resolve_memoized};
use gamap_sim::env::{Privileged, SimError, Simulator};
use gamap_sim::episode::{Episode, EpisodeSet};
use gamap_task::observation::{Action, Observation};

/// Why an episode could not be run.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The simulator refused.
    #[error(transparent)]
    Sim(#[from] SimError),
    /// The agent failed.
    #[error(transparent)]
    Agent(#[from] AgentError),
    /// No attribute set for the target.
    #[error(transparent)]
    Attributes(#[from] AttributeError),
    /// The observer asked to stop (the panel's cancel button).
    #[error("the episode was cancelled before it ended")]
    Cancelled,
}

/// Sees every step of an episode (Rerun recorder, UI).
pub trait StepObserver {
    /// Called after the agent chose its action, before the simulator applies it.
    fn on_step(
        &mut self,
        observation: &Observation,
        trace: &StepTrace,
        agent: &Agent,
        truth: &Privileged<'_>,
    );
    /// Called once when the episode ends.
    fn on_end(&mut self, _record: &EpisodeRecord, _facts: &EpisodeFacts) {}
    /// Checked after every `on_step`: `true` ends the run with [`RunError::Cancelled`].
    fn cancelled(&self) -> bool {
        false
    }
}

/// Passes every step to several observers in turn (e.g. the demo's picture collector and a
/// recorder); cancelled when any of them is.
pub struct Fanout<'a>(pub Vec<&'a mut dyn StepObserver>);

impl StepObserver for Fanout<'_> {
    fn on_step(
        &mut self,
        observation: &Observation,
        trace: &StepTrace,
        agent: &Agent,
        truth: &Privileged<'_>,
    ) {
        for o in &mut self.0 {
            o.on_step(observation, trace, agent, truth);
        }
    }

    fn on_end(&mut self, record: &EpisodeRecord, facts: &EpisodeFacts) {
        for o in &mut self.0 {
            o.on_end(record, facts);
        }
    }

    fn cancelled(&self) -> bool {
        self.0.iter().any(|o| o.cancelled())
    }
}

/// An episode's result and the ground-truth facts behind its failure type.
#[derive(Clone, Debug)]
pub struct EpisodeRun {
    /// The result line.
    pub record: EpisodeRecord,
    /// What happened, from ground truth.
    pub facts: EpisodeFacts,
}

/// Steps with fewer than this many goal pixels (with valid depth) do not count as the target
/// being visible; matches the default detector's minimum so "visible" means "detectable".
const VISIBLE_PIXELS: usize = 200;
/// Without this much progress (metres) over `STUCK_WINDOW` steps, the agent counts as stuck.
const STUCK_PROGRESS_M: f64 = 0.5;
const STUCK_WINDOW: usize = 60;

/// The attribute set the config asks for: the lists given by hand for the target
/// (`[[attributes.sets]]`), else the curated offline lists, or (with
/// `[attributes] source = "llm"`) the LLM's, asked once per target and process.
///
/// Other methods read attributes only in their zero-shot detector, so with `N_a = N_g = 0` they
/// get an empty set instead of an error (the detector then scores the name alone): the
/// `N_a = N_g = 0` corner of the ablation, where GAMap has no channel and reduces to
/// nearest-frontier exploration (see `eval::sweep`).
pub fn attributes_for(config: &Config, episode: &Episode) -> Result<AttributeSet, RunError> {
    let category = episode.category().map_err(SimError::from)?;
    if let Some(given) = config.attributes.set_for(category.name()) {
        let set = AttributeSet {
            target: given.target.clone(),
            affordances: given.affordances.clone(),
            geometric: given.geometric.clone(),
            provenance: Provenance::Edited,
        };
        if set.is_empty() {
            return Err(AttributeError::Empty.into());
        }
        return Ok(set);
    }
    if !config.policy.method.needs().ga_scorers
        && config.attributes.affordances + config.attributes.geometric == 0
    {
        return Ok(AttributeSet {
            target: category.name().into(),
            affordances: Vec::new(),
            geometric: Vec::new(),
            provenance: Provenance::CuratedDefault,
        });
    }
    Ok(match config.attributes.source {
        AttributeSource::Curated => AttributeSet::curated(
            category,
            config.attributes.affordances,
            config.attributes.geometric,
        )?,
        AttributeSource::Llm => resolve_memoized(config.attribute_settings(), category.name())?,
    })
}

/// Runs `episode` (goals in `set`) to the end under `config`.
pub fn run_episode(
    config: &Config,
    set: &EpisodeSet,
    episode: &Episode,
    observer: Option<&mut dyn StepObserver>,
) -> Result<EpisodeRun, RunError> {
    let attributes = attributes_for(config, episode)?;
    run_episode_with(config, set, episode, attributes, observer)
}

/// Runs `episode` with an explicit attribute set (edited in the UI, or from an LLM).
pub fn run_episode_with(
    config: &Config,
    set: &EpisodeSet,
    episode: &Episode,
    attributes: AttributeSet,
    mut observer: Option<&mut dyn StepObserver>,
) -> Result<EpisodeRun, RunError> {
    let started = Instant::now();
    let mut sim = Simulator::for_episode_scene(&set.scenes, &episode.scene_id, config.sim.clone())?;
    let mut observation = sim.reset(set, episode)?;
    let target = episode.category().map_err(SimError::from)?;
    let mut agent = Agent::new(config, target, attributes, observation.pose)?;
    let goal_ids: Vec<u16> = set
        .goals(episode)
        .iter()
        .map(|g| g.object_id as u16)
        .collect();

    let mut facts = EpisodeFacts::default();
    let mut log = StepLog::default();
    let mut last_detection_true = None;
    let mut positions = Vec::new();
    // Sums of per-frame perception and step times, seconds, for the record's means.
    let (mut perception_s, mut step_s) = (0.0, 0.0);
    // Frames with a detection elsewhere [0] and on a goal [1] (ground truth, for the record).
    let mut detection_frames = [0usize; 2];
    loop {
        let truth_frame = sim.privileged().frame_truth();
        let trace = agent.step(&observation, Some(&truth_frame))?;
        perception_s += trace.timings.perception_s;
        step_s += trace.timings.total_s;
        {
            let truth = sim.privileged();
            let visible = truth
                .instance_mask()
                .iter()
                .zip(observation.zero_outside_depths())
                .filter(|(id, d)| goal_ids.contains(id) && *d > 0.0)
                .count();
            facts.target_ever_visible |= visible >= VISIBLE_PIXELS;
            if visible >= VISIBLE_PIXELS {
                log.first_visible.get_or_insert(trace.step);
                if log.most_visible.is_none_or(|(_, most)| visible > most) {
                    log.most_visible = Some((trace.step, visible));
                }
            }
            if let Some(d) = &trace.detection {
                let mask = truth.instance_mask();
                let true_detection =
                    detection_hits_goal(&observation, &d.pixels, |i| goal_ids.contains(&mask[i]));
                facts.target_ever_detected |= true_detection;
                last_detection_true = Some(true_detection);
                detection_frames[usize::from(true_detection)] += 1;
                if true_detection {
                    log.first_true_detection.get_or_insert(trace.step);
                }
                log.last_detection = Some((trace.step, true_detection));
            }
            if let Some(obs) = observer.as_deref_mut() {
                obs.on_step(&observation, &trace, &agent, &truth);
                if obs.cancelled() {
                    return Err(RunError::Cancelled);
                }
            }
        }
        positions.push(observation.pose.position());
        log.last = trace.step;
        match trace.stair {
            Some(StairEvent::Taken { .. }) => log.stair_taken = Some(trace.step),
            Some(StairEvent::Refused) => log.stair_refused = Some(trace.step),
            _ => {}
        }
        if trace.action == Action::Stop {
            facts.stopped_on_false_detection = last_detection_true == Some(false);
            log.stop = Some(trace.step);
        }
        observation = sim.step(trace.action)?;
        if sim.is_done() {
            break;
        }
    }
    let truth = sim.privileged();
    let metrics = truth.metrics().expect("an episode that ran has metrics");
    facts.success = metrics.success;
    facts.called_stop = metrics.called_stop;
    facts.stuck = positions.len() > STUCK_WINDOW
        && positions
            .windows(STUCK_WINDOW)
            .last()
            .is_some_and(|w| w.iter().all(|p| (p - w[0]).norm() < STUCK_PROGRESS_M));
    if facts.stuck {
        // Back from the last window to where the stretch without progress began.
        let within = |i: usize| {
            positions[i..]
                .iter()
                .all(|p| (p - positions[i]).norm() < STUCK_PROGRESS_M)
        };
        let mut from = positions.len() - STUCK_WINDOW;
        while from > 0 && within(from - 1) {
            from -= 1;
        }
        log.stuck_from = Some(from);
    }
    let failure = classify(&facts);
    let mut record = EpisodeRecord::new(
        episode,
        config.policy.method.name(),
        &config.hash(),
        config.seed,
        &metrics,
        failure,
        started.elapsed().as_secs_f64(),
    );
    // The loop ran at least once, so `positions` counts the agent's frames.
    let frames = positions.len().max(1) as f64;
    record.perception_ms_mean = Some(1000.0 * perception_s / frames);
    record.step_ms_mean = Some(1000.0 * step_s / frames);
    record.decisive = decisive_steps(&facts, &log);
    // Why a detection failure failed: a STOP at a false detection, or never detecting a goal
    // that was in view; and how often the detector fired on and off the goal.
    record.extra.insert(
        "detection_frames".into(),
        serde_json::json!({"on_goal": detection_frames[1], "elsewhere": detection_frames[0]}),
    );
    if record.failure == Some(crate::failure::FailureType::Detection) {
        let detail = if facts.stopped_on_false_detection {
            "false-stop"
        } else {
            "missed"
        };
        record
            .extra
            .insert("failure_detail".into(), serde_json::json!(detail));
    }
    if let Some(obs) = observer {
        obs.on_end(&record, &facts);
    }
    Ok(EpisodeRun { record, facts })
}
