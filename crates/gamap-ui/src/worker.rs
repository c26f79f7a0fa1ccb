//! The episode worker: one thread that runs queued episodes one after another through
//! [`run_episode_with`], so the window never waits on an episode. A shared control block
//! pauses it, lets it take single steps, and cancels the current or every queued run.

use std::path::PathBuf;
use std::sync::mpsc::{Receiver, Sender, channel};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::thread::JoinHandle;

use nalgebra::Point2;

use crate::Waker;
use crate::error::PanelError;
use crate::preview::StepSnapshot;
use gamap_agent::agent::{Agent, Mode, StepTrace};
use gamap_agent::config::Config;
use gamap_eval::failure::EpisodeFacts;
use gamap_eval::results::EpisodeRecord;
use gamap_eval::runner::{RunError, StepObserver, attributes_for, run_episode_with};
use gamap_perception::attributes::AttributeSet;
use gamap_perception::perception::ScoreScale;
use gamap_perception::perception::scale::scale_for;
use gamap_sim::env::Privileged;
use gamap_sim::episode::{Episode, EpisodeSet};
use gamap_task::observation::{Action, Observation};
use gamap_viz::pictures::{StoreyTrails, png_indexed, step_figure};
use gamap_viz::{RecorderOptions, RerunRecorder, Sink, recording_file_name};

/// Where the panel's runs are recorded.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum RecordTo {
    /// Not recorded.
    Off,
    /// One `.rrd` file per run in this folder, named after the recording.
    Folder(PathBuf),
    /// Streamed to the Rerun viewer or server at this URL (one recording per run).
    Connect(String),
    /// Streamed to the viewer at `url` when one answers there, else saved in `fallback`: a
    /// run never waits on a viewer that did not start (no GPU, no display) or went away.
    ViewerOrFolder {
        /// The viewer's URL.
        url: String,
        /// Where runs go when it does not answer.
        fallback: PathBuf,
        /// The spawned viewer's output, whose last line says why it exited.
        viewer_log: Option<PathBuf>,
        /// When `url` is a web viewer served here: the page to open in a browser.
        web_page: Option<String>,
    },
}

/// Why no viewer answers: the reachability error, with the spawned viewer's last words.
fn no_viewer_reason(url: &str, viewer_log: Option<&std::path::Path>) -> String {
    match viewer_log.and_then(gamap_viz::viewer::last_log_line) {
        Some(line) => format!("no viewer answers at {url}; the viewer said: {line}"),
        None => format!("no viewer answers at {url}"),
    }
}

/// What the status line shows after each step.
#[derive(Clone, Debug, PartialEq)]
pub struct StepStatus {
    /// The run the step belongs to.
    pub run_id: u64,
    /// Step index.
    pub step: usize,
    /// The action chosen.
    pub action: Action,
    /// What the agent was doing.
    pub mode: Mode,
    /// The highest frontier value this step (`None`: no frontier had a value).
    pub best_frontier_value: Option<f32>,
    /// *Privileged* ground truth for the status line only: geodesic distance to the nearest goal
    /// view point, metres. It is read from the simulator's truth and never reaches the agent.
    pub privileged_distance_to_goal: Option<f64>,
}

/// One episode to run.
#[derive(Clone)]
pub struct Job {
    /// The panel's id of the run.
    pub run_id: u64,
    /// The config it runs under.
    pub config: Config,
    /// The attribute set; `None` takes the config's ([`attributes_for`]).
    pub attributes: Option<AttributeSet>,
    /// The episode file the episode comes from.
    pub set: Arc<EpisodeSet>,
    /// The episode.
    pub episode: Episode,
    /// The Rerun recording's name.
    pub recording_name: String,
    /// Where it is recorded.
    pub record: RecordTo,
    /// Start paused at step 0 (the Step button on an idle panel).
    pub start_paused: bool,
    /// Pause when this step is reached (a failure replayed to its decisive step).
    pub pause_at: Option<usize>,
}

/// What the worker reports.
#[derive(Clone, Debug)]
pub enum WorkerEvent {
    /// A run began.
    Started {
        /// Run id.
        run_id: u64,
        /// The channels the agent scores, affordances first.
        channels: Vec<String>,
    },
    /// What the preview keeps of a step (sent just before its [`WorkerEvent::Step`]).
    Snapshot {
        /// Run id.
        run_id: u64,
        /// The step's pose, map and frontiers.
        snapshot: Box<StepSnapshot>,
    },
    /// A step was taken.
    Step(StepStatus),
    /// A run ended.
    Finished {
        /// Run id.
        run_id: u64,
        /// Its record, or why there is none (cancelled, or an error sentence).
        result: Result<Box<EpisodeRecord>, String>,
        /// Where its recording went.
        recording: Option<String>,
    },
}

#[derive(Default)]
struct Ctl {
    paused: bool,
    step_budget: usize,
    cancel_current: bool,
    cancel_generation: u64,
    busy: bool,
    queued: usize,
}

/// The control block shared by the panel and the worker.
#[derive(Default)]
struct Control {
    ctl: Mutex<Ctl>,
    cv: Condvar,
}

impl Control {
    fn lock(&self) -> MutexGuard<'_, Ctl> {
        self.ctl.lock().unwrap_or_else(|p| p.into_inner())
    }
}

/// The worker thread and its queue.
pub struct Worker {
    jobs: Option<Sender<(u64, Job)>>,
    events: Receiver<WorkerEvent>,
    control: Arc<Control>,
    thread: Option<JoinHandle<()>>,
}

impl Worker {
    /// Starts the worker thread; `waker` runs after every event it sends.
    pub fn start(waker: Waker) -> Self {
        let (jobs_tx, jobs_rx) = channel::<(u64, Job)>();
        let (events_tx, events) = channel();
        let control = Arc::new(Control::default());
        let ctl = Arc::clone(&control);
        let thread = std::thread::Builder::new()
            .name("gamap-ui-worker".into())
            .spawn(move || {
                for (generation, job) in jobs_rx {
                    run_job(job, generation, &ctl, &events_tx, &waker);
                }
            })
            .ok();
        Self {
            jobs: Some(jobs_tx),
            events,
            control,
            thread,
        }
    }

    /// Queues a run.
    pub fn submit(&self, job: Job) -> Result<(), PanelError> {
        let generation = {
            let mut c = self.control.lock();
            c.queued += 1;
            if job.start_paused {
                c.paused = true;
                c.step_budget = 0;
            }
            c.cancel_generation
        };
        self.jobs
            .as_ref()
            .and_then(|tx| tx.send((generation, job)).ok())
            .ok_or(PanelError::WorkerGone)
    }

    /// Events sent since the last call.
    pub fn poll(&self) -> Vec<WorkerEvent> {
        self.events.try_iter().collect()
    }

    /// Blocks until the next event (for tests and scripts that drive the panel without a window).
    pub fn wait_event(&self) -> Option<WorkerEvent> {
        self.events.recv().ok()
    }

    /// Whether a run is going or queued.
    pub fn is_busy(&self) -> bool {
        let c = self.control.lock();
        c.busy || c.queued > 0
    }

    /// Whether runs are paused.
    pub fn is_paused(&self) -> bool {
        self.control.lock().paused
    }

    /// Pauses after the current step.
    pub fn pause(&self) {
        self.control.lock().paused = true;
    }

    /// Resumes running.
    pub fn resume(&self) {
        let mut c = self.control.lock();
        c.paused = false;
        c.step_budget = 0;
        self.control.cv.notify_all();
    }

    /// While paused, lets the current run take one more step.
    pub fn step(&self) {
        let mut c = self.control.lock();
        c.paused = true;
        c.step_budget += 1;
        self.control.cv.notify_all();
    }

    /// Cancels the current run and every queued one; the worker stays paused if it was.
    pub fn cancel_all(&self) {
        let mut c = self.control.lock();
        c.cancel_current = true;
        c.cancel_generation += 1;
        self.control.cv.notify_all();
    }
}

impl Drop for Worker {
    fn drop(&mut self) {
        self.cancel_all();
        self.jobs = None;
        if let Some(t) = self.thread.take() {
            t.join().ok();
        }
    }
}

/// The observer of a worker run: recorder, status events, pause/step/cancel.
struct WorkerObserver<'a> {
    run_id: u64,
    pause_at: Option<usize>,
    recorder: Option<RerunRecorder>,
    control: &'a Control,
    events: &'a Sender<WorkerEvent>,
    waker: &'a Waker,
    cancelled: bool,
    /// Each storey's GA map picture as of the agent's last step on it.
    storey_maps: Vec<Option<Arc<[u8]>>>,
    /// Where the agent has been on each storey, for its pictures.
    trails: StoreyTrails,
    /// The range the pictures colour GA scores on.
    score_scale: ScoreScale,
}

impl StepObserver for WorkerObserver<'_> {
    fn on_step(
        &mut self,
        observation: &Observation,
        trace: &StepTrace,
        agent: &Agent,
        truth: &Privileged<'_>,
    ) {
        if self.pause_at == Some(trace.step) {
            // Paused before the step is reported, so whoever sees the report sees the pause.
            let mut c = self.control.lock();
            c.paused = true;
            c.step_budget = 0;
        }
        if let Some(r) = self.recorder.as_mut() {
            r.on_step(observation, trace, agent, truth);
        }
        let best = trace
            .frontiers
            .iter()
            .filter_map(|f| f.value)
            .fold(None, |m: Option<f32>, v| Some(m.map_or(v, |m| m.max(v))));
        let trail = self.trails.push(trace);
        let mut snapshot = snapshot(trace, agent, truth, best, trail, &self.score_scale);
        let storey = snapshot.storey;
        if self.storey_maps.len() <= storey {
            self.storey_maps.resize(storey + 1, None);
        }
        self.storey_maps[storey] = Some(Arc::clone(&snapshot.ga_map_png));
        snapshot.other_storeys = self
            .storey_maps
            .iter()
            .enumerate()
            .filter(|(k, _)| *k != storey)
            .filter_map(|(k, png)| Some((k, Arc::clone(png.as_ref()?))))
            .collect();
        self.events
            .send(WorkerEvent::Snapshot {
                run_id: self.run_id,
                snapshot: Box::new(snapshot),
            })
            .ok();
        self.events
            .send(WorkerEvent::Step(StepStatus {
                run_id: self.run_id,
                step: trace.step,
                action: trace.action,
                mode: trace.mode,
                best_frontier_value: best,
                privileged_distance_to_goal: truth.distance_to_goal(),
            }))
            .ok();
        (self.waker)();
        // Pause here, between the agent's choice and the simulator's step: Step lets one pass.
        let mut c = self.control.lock();
        loop {
            if c.cancel_current {
                self.cancelled = true;
                return;
            }
            if !c.paused {
                return;
            }
            if c.step_budget > 0 {
                c.step_budget -= 1;
                return;
            }
            c = self.control.cv.wait(c).unwrap_or_else(|p| p.into_inner());
        }
    }

    fn on_end(&mut self, record: &EpisodeRecord, facts: &EpisodeFacts) {
        if let Some(r) = self.recorder.as_mut() {
            r.on_end(record, facts);
        }
    }

    fn cancelled(&self) -> bool {
        self.cancelled
    }
}

/// The preview's copy of a step: the simulator's pose (to render the frame again) and the
/// agent's GA map figure (the demo's picture) as of this step.
fn snapshot(
    trace: &StepTrace,
    agent: &Agent,
    truth: &Privileged<'_>,
    best_frontier_value: Option<f32>,
    trajectory: &[Point2<f64>],
    scale: &ScoreScale,
) -> StepSnapshot {
    // The agent's map with the agent where it believes it is; the frame is rendered again
    // from the simulator's pose.
    let pose = truth.pose().unwrap_or(trace.pose);
    let picture = step_figure(trace, agent, trajectory, scale);
    let png = png_indexed(&picture).unwrap_or_default();
    StepSnapshot {
        step: trace.step,
        pose,
        floor_z: truth.floor_z().unwrap_or(0.0),
        action: trace.action,
        mode: trace.mode,
        frontiers: trace.frontiers.len(),
        best_frontier_value,
        ga_map_png: png.into(),
        storey: trace.storey,
        other_storeys: Vec::new(),
    }
}

fn run_job(
    job: Job,
    generation: u64,
    control: &Control,
    events: &Sender<WorkerEvent>,
    waker: &Waker,
) {
    {
        let mut c = control.lock();
        c.queued = c.queued.saturating_sub(1);
        if generation != c.cancel_generation {
            drop(c);
            events
                .send(WorkerEvent::Finished {
                    run_id: job.run_id,
                    result: Err("cancelled before it started".into()),
                    recording: None,
                })
                .ok();
            waker();
            return;
        }
        c.busy = true;
        c.cancel_current = false;
    }
    let (result, recording) = run_one(&job, control, events, waker);
    {
        let mut c = control.lock();
        c.busy = false;
        c.cancel_current = false;
    }
    events
        .send(WorkerEvent::Finished {
            run_id: job.run_id,
            result,
            recording,
        })
        .ok();
    waker();
}

fn run_one(
    job: &Job,
    control: &Control,
    events: &Sender<WorkerEvent>,
    waker: &Waker,
) -> (Result<Box<EpisodeRecord>, String>, Option<String>) {
    let attributes = match &job.attributes {
        Some(a) => a.clone(),
        None => match attributes_for(&job.config, &job.episode) {
            Ok(a) => a,
            Err(e) => return (Err(e.to_string()), None),
        },
    };
    events
        .send(WorkerEvent::Started {
            run_id: job.run_id,
            channels: attributes
                .channels()
                .iter()
                .map(|s| s.to_string())
                .collect(),
        })
        .ok();
    waker();
    let (sink, shown) = match &job.record {
        RecordTo::Off => (None, None),
        RecordTo::Folder(dir) => {
            let path = dir.join(recording_file_name(&job.recording_name));
            let shown = path.display().to_string();
            (Some(Sink::File(path)), Some(shown))
        }
        RecordTo::Connect(url) => {
            if let Err(e) = gamap_viz::viewer::viewer_reachable(url) {
                return (Err(e), None);
            }
            (Some(Sink::Connect(url.clone())), Some(url.clone()))
        }
        RecordTo::ViewerOrFolder {
            url,
            fallback,
            viewer_log,
            web_page,
        } => {
            if gamap_viz::viewer::viewer_reachable(url).is_ok() {
                let shown = match web_page {
                    Some(page) => format!("{url} (the web viewer: open {page})"),
                    None => url.clone(),
                };
                (Some(Sink::Connect(url.clone())), Some(shown))
            } else {
                let path = fallback.join(recording_file_name(&job.recording_name));
                let shown = format!(
                    "{} ({}; open it with `rerun {}`)",
                    path.display(),
                    no_viewer_reason(url, viewer_log.as_deref()),
                    path.display()
                );
                if let Err(e) = std::fs::create_dir_all(fallback) {
                    return (
                        Err(format!(
                            "cannot create the recordings folder {}: {e}",
                            fallback.display()
                        )),
                        None,
                    );
                }
                (Some(Sink::File(path)), Some(shown))
            }
        }
    };
    let streaming = matches!(sink, Some(Sink::Connect(_)));
    let recorder = match sink {
        None => None,
        Some(sink) => {
            match RerunRecorder::new(
                &sink,
                &job.recording_name,
                &job.config,
                RecorderOptions::default(),
            ) {
                Ok(r) => Some(r),
                Err(e) => return (Err(e.to_string()), None),
            }
        }
    };
    let mut observer = WorkerObserver {
        run_id: job.run_id,
        pause_at: job.pause_at,
        recorder,
        control,
        events,
        waker,
        cancelled: false,
        storey_maps: Vec::new(),
        trails: StoreyTrails::default(),
        score_scale: scale_for(&job.config.perception),
    };
    let run = run_episode_with(
        &job.config,
        &job.set,
        &job.episode,
        attributes,
        Some(&mut observer),
    );
    let recorder = observer.recorder.take();
    let finished = match recorder {
        // A viewer that went away mid-run would block the flush for ever: flush on a thread of
        // its own, so the worker goes on to the next run either way.
        Some(r) if streaming => {
            std::thread::spawn(move || r.finish().ok());
            None
        }
        r => r.map(RerunRecorder::finish),
    };
    let recording = match finished {
        Some(Err(e)) => Some(format!(
            "{} (recording failed: {e})",
            shown.unwrap_or_default()
        )),
        Some(Ok(_)) => shown,
        None => shown.filter(|_| streaming),
    };
    match run {
        Ok(run) => (Ok(Box::new(run.record)), recording),
        Err(RunError::Cancelled) => (Err("cancelled".into()), recording),
        Err(e) => (Err(e.to_string()), recording),
    }
}
