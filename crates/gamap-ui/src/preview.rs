//! The panel's live preview: one frame — a step of a run, an episode's start view, or an image
//! file — scored with the edited attributes and method on a thread of its own, so the window
//! never waits and an edit is seen in its heat maps within a fraction of a second.
//!
//! Requests go through a one-slot mailbox: a newer request replaces one not yet started, so a
//! burst of keystrokes costs one scoring, not one each. Every request carries a generation;
//! [`PreviewState`] shows a result only if it answers the newest request it made, so a slow
//! answer to an old edit never replaces the maps of a newer one.
//!
//! Scoring reuses the model's caches: text embeddings per phrase for the process (an edit
//! encodes only the changed phrase) and image embeddings of the last few frames' pyramids (an
//! attribute edit does not run the image encoder again).

use std::path::PathBuf;
use std::sync::mpsc::{Receiver, Sender, channel};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::Instant;

use crate::Waker;
use gamap_agent::agent::Mode;
use gamap_perception::attributes::{AttributeSet, Provenance};
use gamap_perception::perception::ScoreScale;
use gamap_perception::perception::scale::scale_of_scorer;
use gamap_perception::perception::{
    PerceptionBackend, PerceptionConfig, ScoreImage, ScoreOutput, compare_scorer_from_config,
    scorer_from_config,
};
use gamap_sim::env::{SimConfig, Simulator};
use gamap_sim::episode::EpisodeSet;
use gamap_sim::render::Frame;
use gamap_sim::world::World;
use gamap_task::geometry::Pose2;
use gamap_task::observation::Action;
use gamap_viz::pictures::score_channel_rgb;

/// Heat maps are drawn every `HEAT_STRIDE`-th pixel of the frame (320×240 for the agent's
/// 640×480 camera): finer than the finest pyramid patch, a quarter of the work.
pub const HEAT_STRIDE: usize = 2;

/// Image files are scaled down to this longer side first (the agent's camera size): the
/// scorers resize to their input anyway, and a 12-megapixel photo would make the per-pixel
/// maps slow.
pub const MAX_FILE_SIDE: u32 = 640;

/// Which frame the preview shows.
#[derive(Clone, Debug, PartialEq)]
pub enum FrameChoice {
    /// The start view of an episode of the panel's split.
    Start {
        /// Episode id.
        episode_id: String,
    },
    /// A step of a run the panel made.
    Step {
        /// The run's id.
        run_id: u64,
        /// The step.
        step: usize,
    },
    /// An RGB image file (PNG or JPEG).
    File(PathBuf),
}

/// What the panel keeps of each step of a run: enough to render its frame again and to show
/// the map as of that step. The pose and floor come from the simulator, for the user's view
/// only (they never reach the agent).
#[derive(Clone, Debug, PartialEq)]
pub struct StepSnapshot {
    /// Step index.
    pub step: usize,
    /// Where the camera was (privileged: the simulator's pose).
    pub pose: Pose2,
    /// Height of the floor under the agent (privileged).
    pub floor_z: f64,
    /// The action the agent chose at this step.
    pub action: Action,
    /// What the agent was doing.
    pub mode: Mode,
    /// Frontiers this step and the best value among them.
    pub frontiers: usize,
    /// The highest frontier value (`None`: no frontier had one).
    pub best_frontier_value: Option<f32>,
    /// The agent's GA map figure after this step's update (`viz::pictures::step_figure`, the
    /// demo's `gamap.png`: fused map with frontiers, agent, path and goal, colour bar, legend,
    /// each channel), as an indexed PNG (~25 kB a step): the map of the storey it stands on.
    pub ga_map_png: Arc<[u8]>,
    /// The storey the agent stands on (0 with `[agent] storeys = "single"`).
    pub storey: usize,
    /// The other storeys' GA maps as the agent last left them, by storey (shared with the
    /// steps before: a storey's picture changes only while the agent is on it).
    pub other_storeys: Vec<(usize, Arc<[u8]>)>,
}

/// An RGB8 picture.
#[derive(Clone, Debug, PartialEq)]
pub struct Picture {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// RGB8, rows top to bottom.
    pub rgb: Vec<u8>,
}

/// How a frame is produced (what [`FrameChoice`] resolves to in the panel).
#[derive(Clone, Debug)]
pub enum FrameSource {
    /// Render an episode's start view (the simulator's reset).
    Start {
        /// The split it is in.
        set: Arc<EpisodeSet>,
        /// Episode id.
        episode_id: String,
        /// The camera and scene settings.
        sim: SimConfig,
    },
    /// Render a run's step again from its pose.
    Step {
        /// The split of the run.
        set: Arc<EpisodeSet>,
        /// The run's episode.
        episode_id: String,
        /// The run's simulator settings.
        sim: SimConfig,
        /// The step.
        snapshot: StepSnapshot,
    },
    /// Read an image file.
    File(PathBuf),
}

/// The scoring of a preview: the channels and the perception settings of the edited config.
#[derive(Clone, Debug, PartialEq)]
pub struct ScoringSpec {
    /// The target whose attributes these are.
    pub target: String,
    /// Affordance phrases (the first channels).
    pub affordances: Vec<String>,
    /// Geometric-part phrases.
    pub geometric: Vec<String>,
    /// Levels, aggregation, scorer and model of the edited config.
    pub perception: PerceptionConfig,
}

impl ScoringSpec {
    /// The channel phrases, affordances first.
    pub fn channels(&self) -> Vec<String> {
        self.affordances
            .iter()
            .chain(&self.geometric)
            .cloned()
            .collect()
    }
}

/// One request to the preview thread.
#[derive(Clone, Debug)]
pub struct PreviewRequest {
    /// Increases with every request the panel makes.
    pub generation: u64,
    /// The frame's choice (its identity) and how to produce it.
    pub choice: FrameChoice,
    /// How to produce it.
    pub source: FrameSource,
    /// The source's cache key ([`source_key`]), computed once by the panel.
    pub key: String,
    /// What to score it with.
    pub scoring: ScoringSpec,
    /// When the edit that caused it was seen.
    pub submitted: Instant,
}

/// One scorer's maps of the previewed frame.
#[derive(Clone, Debug)]
pub struct ScorerView {
    /// `patch` or `gradient`.
    pub scorer: String,
    /// One heat map per channel (coloured on `scale`, every [`HEAT_STRIDE`]-th pixel).
    pub heat: Vec<Picture>,
    /// The range the heat maps are coloured on (the model's, for this scorer).
    pub scale: ScoreScale,
    /// The channels' highest score anywhere in the frame.
    pub max: Vec<f32>,
    /// The patch scores per level, `levels[k][patch][channel]` (patch scorer only).
    pub pyramid: Option<Vec<Vec<Vec<f32>>>>,
}

/// Times of one preview, seconds.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PreviewTimings {
    /// Rendering or reading the frame (0 when it was the previous request's frame).
    pub frame_s: f64,
    /// The scorers (text and image encoders, aggregation).
    pub score_s: f64,
    /// Heat-map pictures.
    pub pictures_s: f64,
    /// From the edit to the result ready on the preview thread.
    pub worker_s: f64,
    /// From the edit to the maps taken in by the panel (set when it is applied).
    pub edit_to_maps_s: f64,
}

/// What the preview shows for one request.
#[derive(Clone, Debug)]
pub struct PreviewView {
    /// The request's generation.
    pub generation: u64,
    /// The frame it scored.
    pub choice: FrameChoice,
    /// "1004-2 step 12 (MoveForward, explore)", "1004-2 start view", the file's name.
    pub label: String,
    /// The frame.
    pub frame: Arc<Picture>,
    /// The scoring it was made with.
    pub scoring: ScoringSpec,
    /// The channel phrases, affordances first.
    pub channels: Vec<String>,
    /// Patch, gradient, or both (patch first).
    pub scorers: Vec<ScorerView>,
    /// For a run's step: the GA map and frontiers as of that step, of the storey the agent
    /// stands on.
    pub ga_map: Option<Arc<Picture>>,
    /// That storey (0 with `[agent] storeys = "single"`).
    pub storey: usize,
    /// The other storeys' GA maps as the agent last left them, by storey.
    pub other_storeys: Vec<(usize, Arc<Picture>)>,
    /// How long it took.
    pub timings: PreviewTimings,
}

/// The preview thread's answer.
#[derive(Debug)]
pub struct PreviewResult {
    /// The request's generation.
    pub generation: u64,
    /// When its edit was seen.
    pub submitted: Instant,
    /// The maps, or the one sentence why not.
    pub view: Result<PreviewView, String>,
}

#[derive(Default)]
struct Mailbox {
    pending: Option<PreviewRequest>,
    /// The generation the thread is scoring now.
    working_on: Option<u64>,
    /// The newest generation the thread has taken (it will answer it).
    last_taken: u64,
    closed: bool,
}

#[derive(Default)]
struct Shared {
    mailbox: Mutex<Mailbox>,
    cv: Condvar,
}

impl Shared {
    fn lock(&self) -> MutexGuard<'_, Mailbox> {
        self.mailbox.lock().unwrap_or_else(|p| p.into_inner())
    }
}

/// The preview thread.
pub struct PreviewWorker {
    shared: Arc<Shared>,
    results: Receiver<PreviewResult>,
    thread: Option<JoinHandle<()>>,
}

impl PreviewWorker {
    /// Starts the thread; `waker` runs after every result it sends.
    pub fn start(waker: Waker) -> Self {
        let shared = Arc::new(Shared::default());
        let (tx, results) = channel();
        let worker_shared = Arc::clone(&shared);
        let thread = std::thread::Builder::new()
            .name("gamap-ui-preview".into())
            .spawn(move || preview_loop(&worker_shared, &tx, &waker))
            .ok();
        Self {
            shared,
            results,
            thread,
        }
    }

    /// Queues a request; one not yet started is replaced (it is never scored).
    pub fn submit(&self, request: PreviewRequest) -> Result<(), String> {
        if self.thread.is_none() {
            return Err("the preview thread could not be started; restart gamap ui".into());
        }
        self.shared.lock().pending = Some(request);
        self.shared.cv.notify_all();
        Ok(())
    }

    /// Results sent since the last call.
    pub fn poll(&self) -> Vec<PreviewResult> {
        self.results.try_iter().collect()
    }

    /// Blocks until the next result (tests and benchmarks).
    pub fn wait(&self) -> Option<PreviewResult> {
        self.results.recv().ok()
    }

    /// The generation being scored now, if any.
    pub fn working_on(&self) -> Option<u64> {
        self.shared.lock().working_on
    }

    /// Whether the thread has taken request `generation` (or a newer one): it will answer it.
    pub fn taken(&self, generation: u64) -> bool {
        self.shared.lock().last_taken >= generation
    }
}

impl Drop for PreviewWorker {
    fn drop(&mut self) {
        {
            let mut m = self.shared.lock();
            m.closed = true;
            m.pending = None;
        }
        self.shared.cv.notify_all();
        if let Some(t) = self.thread.take() {
            t.join().ok();
        }
    }
}

/// The last frame produced, so an edit re-scores it without rendering it again.
struct FrameCache {
    choice: FrameChoice,
    key: String,
    frame: Arc<Picture>,
    maps: StepMaps,
    label: String,
}

/// A run step's GA maps, decoded: the current storey's, and the others' as last left.
#[derive(Clone, Debug, Default)]
struct StepMaps {
    current: Option<Arc<Picture>>,
    storey: usize,
    others: Vec<(usize, Arc<Picture>)>,
}

/// A PNG kept by the worker as a picture (`None`: empty, or not a PNG).
fn decode_map(png: &[u8]) -> Option<Picture> {
    let m = image::load_from_memory_with_format(png, image::ImageFormat::Png)
        .ok()?
        .to_rgb8();
    Some(Picture {
        width: m.width() as usize,
        height: m.height() as usize,
        rgb: m.into_raw(),
    })
}

fn preview_loop(shared: &Shared, results: &Sender<PreviewResult>, waker: &Waker) {
    let mut cache: Option<FrameCache> = None;
    loop {
        let request = {
            let mut m = shared.lock();
            loop {
                if m.closed {
                    return;
                }
                if let Some(r) = m.pending.take() {
                    m.working_on = Some(r.generation);
                    m.last_taken = r.generation;
                    break r;
                }
                m = shared.cv.wait(m).unwrap_or_else(|p| p.into_inner());
            }
        };
        let view = compute(&request, &mut cache);
        shared.lock().working_on = None;
        let sent = results.send(PreviewResult {
            generation: request.generation,
            submitted: request.submitted,
            view,
        });
        if sent.is_err() {
            return;
        }
        waker();
    }
}

/// The cache key of a frame source: its choice plus what it is rendered with.
fn source_key(source: &FrameSource) -> String {
    match source {
        FrameSource::Start {
            episode_id, sim, ..
        } => format!("start {episode_id} {sim:?}"),
        FrameSource::Step {
            episode_id,
            sim,
            snapshot,
            ..
        } => format!(
            "step {episode_id} {} {:?} {} {sim:?}",
            snapshot.step, snapshot.pose, snapshot.floor_z
        ),
        FrameSource::File(path) => format!("file {}", path.display()),
    }
}

fn compute(
    request: &PreviewRequest,
    cache: &mut Option<FrameCache>,
) -> Result<PreviewView, String> {
    let t0 = Instant::now();
    let hit = cache
        .as_ref()
        .is_some_and(|c| c.key == request.key && c.choice == request.choice);
    if !hit {
        let (frame, maps, label) = produce_frame(&request.source)?;
        *cache = Some(FrameCache {
            choice: request.choice.clone(),
            key: request.key.clone(),
            frame: Arc::new(frame),
            maps,
            label,
        });
    }
    let entry = cache.as_ref().expect("the frame was just cached");
    let t1 = Instant::now();
    let outputs = score_frame(&entry.frame, &request.scoring)?;
    let t2 = Instant::now();
    let scorers = outputs
        .into_iter()
        .map(|(name, out)| scorer_view(name, out, &request.scoring.perception))
        .collect();
    let t3 = Instant::now();
    let view = PreviewView {
        generation: request.generation,
        choice: request.choice.clone(),
        label: entry.label.clone(),
        frame: Arc::clone(&entry.frame),
        channels: request.scoring.channels(),
        scoring: request.scoring.clone(),
        scorers,
        ga_map: entry.maps.current.clone(),
        storey: entry.maps.storey,
        other_storeys: entry.maps.others.clone(),
        timings: PreviewTimings {
            frame_s: (t1 - t0).as_secs_f64(),
            score_s: (t2 - t1).as_secs_f64(),
            pictures_s: (t3 - t2).as_secs_f64(),
            worker_s: (t3 - request.submitted).as_secs_f64(),
            edit_to_maps_s: 0.0,
        },
    };
    Ok(view)
}

/// Renders or reads the frame: the picture, the GA maps of a run's step, a label.
fn produce_frame(source: &FrameSource) -> Result<(Picture, StepMaps, String), String> {
    match source {
        FrameSource::Start {
            set,
            episode_id,
            sim,
        } => {
            let episode = set.episode(episode_id).map_err(|e| e.to_string())?;
            let mut simulator =
                Simulator::for_episode_scene(&set.scenes, &episode.scene_id, sim.clone())
                    .map_err(|e| e.to_string())?;
            let obs = simulator.reset(set, episode).map_err(|e| e.to_string())?;
            let k = obs.intrinsics;
            Ok((
                Picture {
                    width: k.width as usize,
                    height: k.height as usize,
                    rgb: obs.rgb,
                },
                StepMaps::default(),
                format!("{episode_id} start view"),
            ))
        }
        FrameSource::Step {
            set,
            episode_id,
            sim,
            snapshot,
        } => {
            let episode = set.episode(episode_id).map_err(|e| e.to_string())?;
            let world =
                World::load(&set.scenes, &episode.scene_id, sim).map_err(|e| e.to_string())?;
            let mut frame = Frame::new(sim.width, sim.height);
            world.render(sim, &snapshot.pose, snapshot.floor_z, &mut frame);
            // A map that could not be kept (empty) or read leaves the frame without it.
            let maps = StepMaps {
                current: decode_map(&snapshot.ga_map_png).map(Arc::new),
                storey: snapshot.storey,
                others: snapshot
                    .other_storeys
                    .iter()
                    .filter_map(|(k, png)| Some((*k, Arc::new(decode_map(png)?))))
                    .collect(),
            };
            Ok((
                Picture {
                    width: frame.width as usize,
                    height: frame.height as usize,
                    rgb: std::mem::take(&mut frame.rgb),
                },
                maps,
                format!(
                    "{episode_id} step {} ({}, {})",
                    snapshot.step,
                    snapshot.action.name(),
                    snapshot.mode.name()
                ),
            ))
        }
        FrameSource::File(path) => {
            let img = image::open(path)
                .map_err(|e| {
                    format!(
                        "cannot read {} as an image ({e}); give a PNG or JPEG file",
                        path.display()
                    )
                })?
                .to_rgb8();
            let (w, h) = img.dimensions();
            let img = if w.max(h) > MAX_FILE_SIDE {
                let s = f64::from(MAX_FILE_SIDE) / f64::from(w.max(h));
                let (nw, nh) = (
                    ((f64::from(w) * s).round() as u32).max(1),
                    ((f64::from(h) * s).round() as u32).max(1),
                );
                image::imageops::resize(&img, nw, nh, image::imageops::FilterType::Triangle)
            } else {
                img
            };
            let name = path.file_name().map_or_else(
                || path.display().to_string(),
                |n| n.to_string_lossy().into(),
            );
            let label = if img.dimensions() == (w, h) {
                name
            } else {
                format!(
                    "{name} ({w}×{h} scaled to {}×{})",
                    img.width(),
                    img.height()
                )
            };
            Ok((
                Picture {
                    width: img.width() as usize,
                    height: img.height() as usize,
                    rgb: img.into_raw(),
                },
                StepMaps::default(),
                label,
            ))
        }
    }
}

/// Scores a frame with the spec's scorers on the CLIP model it names: `(scorer name, output)`,
/// patch first. The oracle backend reads ground truth, which a preview of an arbitrary frame
/// does not have, so the preview always scores with the model (the panel says so).
pub fn score_frame(
    frame: &Picture,
    spec: &ScoringSpec,
) -> Result<Vec<(String, ScoreOutput)>, String> {
    let set = AttributeSet {
        target: spec.target.clone(),
        affordances: spec.affordances.clone(),
        geometric: spec.geometric.clone(),
        provenance: Provenance::Edited,
    };
    if set.channels().is_empty() {
        return Err("the target has no attribute to score: add one".into());
    }
    // The preview scores a picture alone, so with CLIP whichever backend the run uses (the
    // oracle needs the simulator's ground truth); the scorers are the run's own constructors'.
    let config = PerceptionConfig {
        backend: PerceptionBackend::Clip,
        ..spec.perception.clone()
    };
    let scorers = [
        Some(scorer_from_config(&config)),
        compare_scorer_from_config(&config).transpose(),
    ];
    let mut out = Vec::new();
    for scorer in scorers.into_iter().flatten() {
        let mut scorer = scorer.map_err(|e| e.to_string())?;
        scorer.set_attributes(&set).map_err(|e| e.to_string())?;
        let scores = scorer
            .score_image(&frame.rgb, frame.width, frame.height)
            .map_err(|e| e.to_string())?;
        out.push((scorer.name().to_string(), scores));
    }
    Ok(out)
}

/// One channel of a score image as a heat map on `scale`, every [`HEAT_STRIDE`]-th pixel.
pub fn heat_picture(image: &ScoreImage, channel: usize, scale: &ScoreScale) -> Picture {
    let (rgb, width, height) = score_channel_rgb(image, channel, HEAT_STRIDE, scale);
    Picture { width, height, rgb }
}

fn scorer_view(scorer: String, out: ScoreOutput, perception: &PerceptionConfig) -> ScorerView {
    // Scored with the model whatever the run's backend (see [`score_frame`]).
    let clip = PerceptionConfig {
        backend: PerceptionBackend::Clip,
        ..perception.clone()
    };
    let scale = scale_of_scorer(&clip, &scorer);
    let img = &out.image;
    let heat = (0..img.channels)
        .map(|c| heat_picture(img, c, &scale))
        .collect();
    let max = (0..img.channels)
        .map(|c| {
            img.channel(c)
                .iter()
                .copied()
                .fold(f32::NEG_INFINITY, f32::max)
        })
        .collect();
    ScorerView {
        scorer,
        heat,
        scale,
        max,
        pyramid: out.pyramid,
    }
}

/// The panel's side of the preview: what it asked for last, what it shows, and what it pinned
/// for comparison.
pub struct PreviewState {
    worker: PreviewWorker,
    next_generation: u64,
    /// The newest request made: its generation and what it asked (a new request is made when
    /// the frame or the scoring differs).
    requested: Option<(u64, FrameChoice, FrameSourceKey, ScoringSpec)>,
    /// The frame the user picked.
    pub choice: Option<FrameChoice>,
    /// The maps of the newest request answered (never of an older one once a newer answered).
    pub view: Option<PreviewView>,
    /// The maps pinned by "Compare" (shown beside the live ones).
    pub pinned: Option<PreviewView>,
    /// Why the newest request answered has no maps.
    pub error: Option<String>,
    /// The generation of the last answer applied (maps or error).
    answered: Option<u64>,
    /// Answers to requests a newer one had replaced by the time they came: dropped unseen.
    pub discarded: usize,
    /// Path typed for an image file.
    pub file_path: String,
    /// What the preview waits for before it can ask (a run to reach the chosen step).
    pub waiting: Option<String>,
    /// The frame the panel shows now: answers for any other are dropped.
    expected: Option<FrameChoice>,
    /// The storey whose GA map is shown (`None`: the one the agent stands on at the step).
    pub storey_shown: Option<usize>,
}

impl PreviewView {
    /// The storeys with a GA map at this step, lowest number first.
    pub fn storeys(&self) -> Vec<usize> {
        let mut k: Vec<usize> = self.other_storeys.iter().map(|(k, _)| *k).collect();
        if self.ga_map.is_some() {
            k.push(self.storey);
        }
        k.sort_unstable();
        k
    }

    /// The GA map of storey `storey` at this step (the current one's, or another's as the
    /// agent last left it).
    pub fn storey_map(&self, storey: usize) -> Option<&Arc<Picture>> {
        if storey == self.storey {
            return self.ga_map.as_ref();
        }
        self.other_storeys
            .iter()
            .find(|(k, _)| *k == storey)
            .map(|(_, p)| p)
    }
}

/// What identifies a frame source beyond its choice (a start view under other camera settings
/// is another frame).
type FrameSourceKey = String;

impl PreviewState {
    /// A preview with its own thread; `waker` redraws the window when a result comes.
    pub fn new(waker: Waker) -> Self {
        Self {
            worker: PreviewWorker::start(waker),
            next_generation: 1,
            requested: None,
            choice: None,
            view: None,
            pinned: None,
            error: None,
            answered: None,
            discarded: 0,
            file_path: String::new(),
            waiting: None,
            expected: None,
            storey_shown: None,
        }
    }

    /// Asks for `source` scored with `scoring` unless that is what was asked last; returns
    /// whether a request was made.
    pub fn request(
        &mut self,
        choice: FrameChoice,
        source: FrameSource,
        scoring: ScoringSpec,
    ) -> bool {
        let key = source_key(&source);
        if self
            .requested
            .as_ref()
            .is_some_and(|(_, c, k, s)| *c == choice && *k == key && *s == scoring)
        {
            return false;
        }
        let generation = self.next_generation;
        self.next_generation += 1;
        let request = PreviewRequest {
            generation,
            choice: choice.clone(),
            source,
            key: key.clone(),
            scoring: scoring.clone(),
            submitted: Instant::now(),
        };
        match self.worker.submit(request) {
            Ok(()) => {
                self.requested = Some((generation, choice, key, scoring));
            }
            Err(e) => self.error = Some(e),
        }
        true
    }

    /// The newest generation asked for.
    pub fn requested_generation(&self) -> Option<u64> {
        self.requested.as_ref().map(|r| r.0)
    }

    /// Whether the newest request is still unanswered.
    pub fn pending(&self) -> bool {
        self.requested_generation() != self.answered
    }

    /// The generation the thread is scoring now.
    pub fn working_on(&self) -> Option<u64> {
        self.worker.working_on()
    }

    /// Blocks until the thread has taken request `generation` (tests of the stale rule: its
    /// answer is then sure to come).
    pub fn wait_taken(&self, generation: u64) {
        while !self.worker.taken(generation) {
            std::thread::sleep(std::time::Duration::from_millis(1));
        }
    }

    /// Takes in the thread's answers; returns whether the shown maps changed.
    pub fn poll(&mut self) -> bool {
        let mut changed = false;
        for result in self.worker.poll() {
            changed |= self.apply(result);
        }
        changed
    }

    /// Blocks until the newest request is answered (tests and benchmarks).
    pub fn wait(&mut self) {
        self.poll();
        while self.pending() {
            match self.worker.wait() {
                Some(result) => {
                    self.apply(result);
                }
                None => break,
            }
        }
    }

    /// Blocks for the thread's next answer and applies it (tests of the stale rule).
    pub fn wait_one(&mut self) -> Option<bool> {
        self.worker.wait().map(|r| self.apply(r))
    }

    /// The frame the panel shows from now on (answers for another frame are dropped).
    pub fn expect(&mut self, choice: &FrameChoice) {
        self.expected = Some(choice.clone());
    }

    /// Applies one answer: shown if it answers the newest request for the frame shown now,
    /// dropped otherwise.
    pub fn apply(&mut self, result: PreviewResult) -> bool {
        let other_frame = match (&result.view, &self.expected) {
            (Ok(view), Some(expected)) => view.choice != *expected,
            _ => false,
        };
        if Some(result.generation) != self.requested_generation() || other_frame {
            self.discarded += 1;
            return false;
        }
        self.answered = Some(result.generation);
        match result.view {
            Ok(mut view) => {
                view.timings.edit_to_maps_s = result.submitted.elapsed().as_secs_f64();
                self.view = Some(view);
                self.error = None;
            }
            // The maps of the last good answer stay, under the error.
            Err(e) => self.error = Some(e),
        }
        true
    }

    /// Pins the shown maps as the "before" of a comparison.
    pub fn pin(&mut self) {
        self.pinned = self.view.clone();
    }

    /// Ends the comparison.
    pub fn unpin(&mut self) {
        self.pinned = None;
    }
}
