//! The GAMap agent and its baselines: perception → mapping → detection → policy → planner,
//! one [`StepTrace`] per step. The agent sees only [`Observation`]s; privileged components
//! (oracle scorer/detector) additionally receive the frame's ground truth, and say so.

pub mod confirm;
pub mod detector;
pub mod policy;
pub mod storeys;

use std::time::Instant;

use nalgebra::Point2;
use serde::Serialize;

use crate::config::{Config, DetectorKind, MethodNeeds, StoreyMode};
use crate::mapping::{Cell, Frontier, MapError, Maps, UpdateReport};
use crate::planning::{Plan, PlanError, PlanStatus, Planner};
use gamap_perception::attributes::AttributeSet;
use gamap_perception::perception::{
    AnyScorer, NamedScores, PerceptionError, ScoreOutput, compare_scorer_from_config,
    scorer_from_config, target_scorer_from_config,
};
use gamap_task::geometry::Pose2;
use gamap_task::observation::{Action, Observation};
use gamap_task::task::Category;
use gamap_task::task::truth::FrameTruth;

pub use detector::{
    Detection, Detector, PrivilegedOracleDetector, ZeroShotDetector, category_attribute,
};
pub use policy::{Policy, PolicyContext, select_frontier};
pub use storeys::{KnownStair, StairEvent, StairReason};

/// Why the agent could not take a step.
#[derive(Debug, thiserror::Error)]
pub enum AgentError {
    /// Perception failed.
    #[error(transparent)]
    Perception(#[from] PerceptionError),
    /// The frame could not be mapped (e.g. all-NaN depth).
    #[error(transparent)]
    Map(#[from] MapError),
    /// The planner rejected its input.
    #[error(transparent)]
    Plan(#[from] PlanError),
    /// The frame's buffers do not match its intrinsics (a sensor or driver fault).
    #[error("{0}")]
    BadFrame(String),
    /// What went wrong with the frame of this step.
    #[error("frame of step {step}: {source}")]
    AtStep {
        /// The observation's step.
        step: usize,
        /// The cause.
        source: Box<AgentError>,
    },
}

/// What the agent is doing.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Mode {
    /// Turning in place at the start to see all around.
    LookAround,
    /// Exploring toward a frontier (or randomly).
    Explore,
    /// Heading for the detected target.
    Approach,
    /// Close to a target that is not yet confirmed: turning to look at it again.
    Verify,
    /// GAMap: heading for a high-scoring place seen only from afar, to see it up close
    /// (`[policy] inspect_distance_m`).
    Inspect,
    /// Following a stair to another storey (`[agent] storeys = "multi"`).
    Stair,
    /// Called STOP.
    Stop,
}

impl Mode {
    /// The snake_case name used in traces and recordings.
    pub fn name(self) -> &'static str {
        match self {
            Mode::LookAround => "look_around",
            Mode::Explore => "explore",
            Mode::Approach => "approach",
            Mode::Verify => "verify",
            Mode::Inspect => "inspect",
            Mode::Stair => "stair",
            Mode::Stop => "stop",
        }
    }
}

/// A frontier with what the policy made of it.
#[derive(Clone, Debug)]
pub struct ScoredFrontier {
    /// The frontier.
    pub frontier: Frontier,
    /// The policy's value (`None` = nothing known there).
    pub value: Option<f32>,
    /// Geodesic distance from the agent on the known map, metres (∞ = unreachable).
    pub distance_m: f32,
}

/// Wall time of each stage of a step, seconds.
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct StepTimings {
    /// Scoring (attributes and target name) and detection.
    pub perception_s: f64,
    /// Map update.
    pub mapping_s: f64,
    /// Frontiers, policy and planning.
    pub decision_s: f64,
    /// The whole step.
    pub total_s: f64,
}

/// Everything one step produced, for the recorder, the UI and the failure analysis.
#[derive(Clone, Debug)]
pub struct StepTrace {
    /// Step index (0 = the observation after reset).
    pub step: usize,
    /// The pose the step started from.
    pub pose: Pose2,
    /// The chosen action.
    pub action: Action,
    /// What the agent was doing.
    pub mode: Mode,
    /// Whether the previous MOVE_FORWARD was blocked.
    pub collided: bool,
    /// Per-attribute scores of this frame (GAMap's channels), when computed.
    pub scores: Option<ScoreOutput>,
    /// Scores of the target's name (value map), when computed.
    pub target_scores: Option<ScoreOutput>,
    /// A second scorer's output on the same frame, for side-by-side viewing (`scorer = "both"`:
    /// gradient beside patch); it does not touch the map.
    pub compare_scores: Option<NamedScores>,
    /// What the map update did.
    pub map_update: UpdateReport,
    /// The detection this frame, if any.
    pub detection: Option<Detection>,
    /// The frontiers with their values, when exploring.
    pub frontiers: Vec<ScoredFrontier>,
    /// Index into `frontiers` of the chosen one.
    pub chosen_frontier: Option<usize>,
    /// The world point being headed for.
    pub goal: Option<Point2<f64>>,
    /// The planner's output, when it ran.
    pub plan: Option<Plan>,
    /// Detected target points on the floor plane so far (world XY).
    pub target_points: Vec<Point2<f64>>,
    /// Stage timings.
    pub timings: StepTimings,
    /// The storey the step was taken on (0 = the start's).
    pub storey: usize,
    /// What the step did with stairs, if anything.
    pub stair: Option<StairEvent>,
}

/// Distance within which a frontier counts as the same as a remembered point, metres.
const SAME_PLACE_M: f64 = 0.5;
/// Most target points kept from one detection.
const TARGET_POINTS_PER_FRAME: usize = 300;
/// Steps the approach may fail to find a path before the detection is abandoned.
const APPROACH_PATIENCE: usize = 8;
/// Share of the step budget after which an agent without a target takes its last-resort guess.
const LAST_RESORT_AT: f64 = 0.85;
/// The last-resort target: cells within this distance of the best-scoring one, metres...
const LAST_RESORT_RADIUS_M: f64 = 0.5;
/// ...that score at most this much below it.
const LAST_RESORT_SCORE_MARGIN: f32 = 0.05;
/// Every n-th pixel row and column feeds the best-score map (a 640×480 frame gives 160×120
/// points, several per 5 cm cell at close range).
const BEST_SCORE_STRIDE: usize = 4;
/// Turns in place (a full turn and then some) without a reachable frontier before the agent
/// gives up.
const SPINS_BEFORE_GIVING_UP: usize = 12;
/// Most turns spent looking again at an unconfirmed target before it is dropped (a full turn).
const VERIFY_TURNS: usize = 12;

/// One episode's agent.
pub struct Agent {
    config: Config,
    /// What the method needs (scorers were built from it; inspection reads it).
    needs: MethodNeeds,
    attributes: AttributeSet,
    scorer: Option<AnyScorer>,
    compare_scorer: Option<AnyScorer>,
    target_scorer: Option<AnyScorer>,
    detector: Box<dyn Detector>,
    policy: Box<dyn Policy>,
    maps: Maps,
    planner: Planner,
    current_goal: Option<Point2<f64>>,
    blacklist: Vec<Point2<f64>>,
    target_points: Vec<Point2<f64>>,
    evidence: confirm::Evidence,
    rejected: Vec<Point2<f64>>,
    verify_turns: usize,
    /// Best detection score seen per map cell (`-∞` = none), for the last-resort guess.
    best_scores: Vec<f32>,
    last_resort_used: bool,
    /// The glimpsed place being inspected, if any.
    inspecting: Option<Cell>,
    /// Places inspected (or found unreachable): not inspected again.
    inspected: Vec<Point2<f64>>,
    approach_failures: usize,
    /// Height of the floor heights are measured from, set at the first observation.
    floor_z: Option<f64>,
    last: Option<(Pose2, Action)>,
    steps: usize,
    spins_without_frontier: usize,
    /// The other storeys (`[agent] storeys = "multi"`), set at the first observation.
    storeys: Option<storeys::Storeys>,
}

/// The frame's RGB and depth buffers hold exactly one value (three for RGB) per pixel of its
/// intrinsics.
fn check_buffers(observation: &Observation) -> Result<(), AgentError> {
    let k = &observation.intrinsics;
    let pixels = k.width as usize * k.height as usize;
    if pixels == 0 {
        return Err(AgentError::BadFrame(format!(
            "the camera is {}x{} pixels; give intrinsics of a real image",
            k.width, k.height
        )));
    }
    if observation.rgb.len() != 3 * pixels {
        return Err(AgentError::BadFrame(format!(
            "the RGB buffer has {} bytes but a {}x{} RGB8 image has {}; pass the image that belongs to these intrinsics",
            observation.rgb.len(),
            k.width,
            k.height,
            3 * pixels
        )));
    }
    if observation.depth.len() != pixels {
        return Err(AgentError::BadFrame(format!(
            "the depth buffer has {} values but a {}x{} image has {}; pass the depth image that belongs to these intrinsics",
            observation.depth.len(),
            k.width,
            k.height,
            pixels
        )));
    }
    Ok(())
}

impl Agent {
    /// An agent for `target` with these attributes, starting its map around `start`.
    pub fn new(
        config: &Config,
        target: Category,
        attributes: AttributeSet,
        start: Pose2,
    ) -> Result<Self, AgentError> {
        let detector: Box<dyn Detector> = match config.detector.kind {
            DetectorKind::Oracle => Box::new(PrivilegedOracleDetector::new(
                target,
                config.detector.min_pixels,
            )),
            DetectorKind::ZeroShot => {
                Box::new(ZeroShotDetector::from_config(config, target, &attributes)?)
            }
        };
        Self::with_detector(config, target, attributes, start, detector)
    }

    /// An agent as [`Agent::new`] builds it, with a detector of the caller's own instead of the
    /// configured one (`[detector] kind` is then ignored).
    pub fn with_detector(
        config: &Config,
        target: Category,
        attributes: AttributeSet,
        start: Pose2,
        detector: Box<dyn Detector>,
    ) -> Result<Self, AgentError> {
        let method = config.policy.method;
        Self::with_policy(
            config,
            target,
            attributes,
            start,
            detector,
            policy::for_method(method, config),
            method.needs(),
        )
    }

    /// An agent with a policy of the caller's own and what it needs ([`MethodNeeds`]): a method
    /// that is not (yet) a [`Method`](crate::config::Method) value gets the same scorers and
    /// inspection as a built-in one that asks for them. The detector is the caller's, so
    /// `needs.detector_query` is for the caller to apply (`ZeroShotDetector::from_config` does
    /// for the configured method).
    pub fn with_policy(
        config: &Config,
        target: Category,
        attributes: AttributeSet,
        start: Pose2,
        detector: Box<dyn Detector>,
        policy: Box<dyn Policy>,
        needs: MethodNeeds,
    ) -> Result<Self, AgentError> {
        let (scorer, compare_scorer) = if needs.ga_scorers {
            let mut s = scorer_from_config(&config.perception)?;
            s.set_attributes(&attributes)?;
            let mut compare = compare_scorer_from_config(&config.perception)?;
            if let Some(c) = compare.as_mut() {
                c.set_attributes(&attributes)?;
            }
            (Some(s), compare)
        } else {
            (None, None)
        };
        let target_scorer = if needs.target_scorer {
            let mut s = target_scorer_from_config(&config.perception)?;
            s.set_attributes(&category_attribute(target))?;
            Some(s)
        } else {
            None
        };
        let maps = Maps::centered(start.position(), config.mapping.clone())?;
        Ok(Self {
            config: config.clone(),
            needs,
            attributes,
            scorer,
            compare_scorer,
            target_scorer,
            detector,
            policy,
            maps,
            planner: Planner::new(config.planner.clone()),
            current_goal: None,
            blacklist: Vec::new(),
            target_points: Vec::new(),
            evidence: confirm::Evidence::default(),
            rejected: Vec::new(),
            verify_turns: 0,
            best_scores: Vec::new(),
            last_resort_used: false,
            inspecting: None,
            inspected: Vec::new(),
            approach_failures: 0,
            floor_z: None,
            last: None,
            steps: 0,
            spins_without_frontier: 0,
            storeys: None,
        })
    }

    /// Measures heights from the floor the agent starts on: the first camera height minus the
    /// camera's mounting height (the robot's own specification, no ground truth). A built-in
    /// house's floor is at 0; a scene file's storey may be anywhere. The map is 2D, so it
    /// keeps the start's floor for the whole episode unless `[agent] storeys = "multi"`.
    fn place_floor(&mut self, observation: &Observation) -> Result<(), AgentError> {
        let camera_z = observation.world_from_camera.translation.vector.z;
        let offset = camera_z - self.config.sim.camera_height;
        let floor_z = self.config.mapping.floor_z + if offset.is_finite() { offset } else { 0.0 };
        self.floor_z = Some(floor_z);
        self.maps.set_floor_z(floor_z);
        let band = self.height_band();
        self.detector.set_height_band(band);
        if self.config.agent.storeys == StoreyMode::Multi {
            self.storeys = Some(storeys::Storeys::new(floor_z, &self.maps)?);
        }
        Ok(())
    }

    /// The detector's height band above the agent's floor.
    fn height_band(&self) -> detector::HeightBand {
        detector::HeightBand::above(
            self.floor_z.unwrap_or(self.config.mapping.floor_z),
            &self.config,
        )
    }

    /// The attribute channels.
    pub fn attributes(&self) -> &AttributeSet {
        &self.attributes
    }

    /// The policy's name (the method's, or a caller's own policy's).
    pub fn policy_name(&self) -> &'static str {
        self.policy.name()
    }

    /// The maps (obstacle, explored, GAMap channels).
    pub fn maps(&self) -> &Maps {
        &self.maps
    }

    /// The planner (its traversible mask, collision patches and visited cells).
    pub fn planner(&self) -> &Planner {
        &self.planner
    }

    /// Whether any component reads ground truth (then results are an ablation, not zero-shot).
    pub fn is_privileged(&self) -> bool {
        self.detector.is_privileged()
            || self.scorer.as_ref().is_some_and(|s| s.is_privileged())
            || self
                .compare_scorer
                .as_ref()
                .is_some_and(|s| s.is_privileged())
            || self
                .target_scorer
                .as_ref()
                .is_some_and(|s| s.is_privileged())
    }

    /// One step: integrates `observation` and returns the action with its trace.
    /// `truth` reaches only privileged components.
    ///
    /// A frame from a misbehaving sensor never panics: invalid depth pixels (zero, negative,
    /// NaN, infinite, outside the range) are skipped and the rest is integrated; a frame whose
    /// buffers do not match its intrinsics, or whose every depth pixel is NaN or infinite, is an
    /// error that names the step.
    pub fn step(
        &mut self,
        observation: &Observation,
        truth: Option<&FrameTruth<'_>>,
    ) -> Result<StepTrace, AgentError> {
        check_buffers(observation)
            .and_then(|()| self.integrate_and_decide(observation, truth))
            .map_err(|source| AgentError::AtStep {
                step: observation.step,
                source: Box::new(source),
            })
    }

    fn integrate_and_decide(
        &mut self,
        observation: &Observation,
        truth: Option<&FrameTruth<'_>>,
    ) -> Result<StepTrace, AgentError> {
        let t0 = Instant::now();
        if self.floor_z.is_none() {
            self.place_floor(observation)?;
        }
        self.follow_storey(observation)?;
        let pose = observation.pose;
        // Blocked forward steps are remembered by the planner (its collision patches grow with
        // repeats and are forgotten on recovery); marking them in the obstacle map as well would
        // wall the agent in for good after a few bumps at a tight start.
        let collided =
            crate::planning::collided(self.last, pose, self.config.planner.collision_threshold_m);

        let scores = match self.scorer.as_mut() {
            Some(s) => Some(s.score(observation, truth)?),
            None => None,
        };
        let compare_scores = match self.compare_scorer.as_mut() {
            Some(s) => Some(NamedScores {
                scorer: s.name().to_string(),
                output: s.score(observation, truth)?,
            }),
            None => None,
        };
        let target_scores = match self.target_scorer.as_mut() {
            Some(s) => Some(s.score(observation, truth)?),
            None => None,
        };
        let detection = self
            .detector
            .detect(observation, truth.filter(|_| self.detector.is_privileged()))?;
        let t_perception = t0.elapsed().as_secs_f64();

        let map_update = self
            .maps
            .update(observation, scores.as_ref().map(|s| &s.image))?;
        self.find_stairs(observation)?;
        let t_mapping = t0.elapsed().as_secs_f64() - t_perception;

        if self.config.detector.last_resort {
            self.remember_best_scores(observation);
        }
        let (frame_points, strong_points) = detection
            .as_ref()
            .map(|d| {
                (
                    self.detection_points(observation, &d.pixels),
                    self.detection_points(observation, &d.strong_pixels),
                )
            })
            .unwrap_or_default();
        if let Some(d) = detection.as_ref() {
            self.note_target_beyond(observation, &d.pixels);
        }
        if !self.target_points.is_empty() {
            self.evidence
                .observe(observation, &strong_points, &self.target_points);
        } else if !frame_points.is_empty() {
            self.evidence = confirm::Evidence::first_detection(!strong_points.is_empty());
        }
        self.target_points.extend(frame_points);
        let frame_target_score = target_scores.as_ref().map(|s| {
            s.pyramid
                .as_ref()
                .and_then(|p| {
                    p.first()
                        .and_then(|l| l.first())
                        .and_then(|c| c.first().copied())
                })
                .unwrap_or_else(|| {
                    let ch = s.image.channel(0);
                    ch.iter().sum::<f32>() / ch.len().max(1) as f32
                })
        });
        let ctx = PolicyContext {
            pose,
            maps: &self.maps,
            hfov: observation.intrinsics.hfov(),
            max_depth: self.config.mapping.projection.max_depth,
            frame_target_score,
        };
        self.policy.observe(&ctx);

        let mut trace = StepTrace {
            step: self.steps,
            pose,
            action: Action::TurnLeft,
            mode: Mode::Explore,
            collided,
            scores,
            target_scores,
            compare_scores,
            map_update,
            detection,
            frontiers: Vec::new(),
            chosen_frontier: None,
            goal: None,
            plan: None,
            target_points: Vec::new(),
            timings: StepTimings::default(),
            storey: self.storey(),
            stair: None,
        };
        self.decide(&mut trace)?;
        trace.stair = self.stair_event();
        trace.target_points = self.target_points.clone();
        self.last = Some((pose, trace.action));
        self.steps += 1;
        let total = t0.elapsed().as_secs_f64();
        trace.timings = StepTimings {
            perception_s: t_perception,
            mapping_s: t_mapping,
            decision_s: total - t_perception - t_mapping,
            total_s: total,
        };
        Ok(trace)
    }

    /// Floor points of a detection's pixels (at most [`TARGET_POINTS_PER_FRAME`], the nearest
    /// `drop_nearest_fraction` of them left out); none when
    /// they mostly fall on a place already rejected, and never the points that do.
    fn detection_points(&self, obs: &Observation, pixels: &[u32]) -> Vec<Point2<f64>> {
        let fraction = self.config.detector.drop_nearest_fraction;
        let kept_by_depth: Vec<u32>;
        let pixels = if fraction > 0.0 {
            // Nearest first (a stable sort: equal depths keep their raster order).
            let mut by_depth: Vec<(f32, u32)> = pixels
                .iter()
                .map(|&i| {
                    let d = obs.depth.get(i as usize).copied().unwrap_or(f32::NAN);
                    (obs.zero_outside(d), i)
                })
                .collect();
            by_depth.sort_by(|a, b| a.0.total_cmp(&b.0));
            let dropped = (by_depth.len() as f64 * fraction).floor() as usize;
            kept_by_depth = by_depth[dropped..].iter().map(|p| p.1).collect();
            &kept_by_depth[..]
        } else {
            pixels
        };
        let stride = (pixels.len() / TARGET_POINTS_PER_FRAME).max(1);
        let on_this_storey = self.storey_band();
        let all: Vec<Point2<f64>> = pixels
            .iter()
            .step_by(stride)
            .filter_map(|&i| obs.world_point(i as usize))
            .filter(|p| on_this_storey.is_none_or(|(lo, hi)| (lo..=hi).contains(&p.z)))
            .map(|p| p.xy())
            .collect();
        let kept: Vec<Point2<f64>> = all
            .iter()
            .copied()
            .filter(|p| {
                self.rejected
                    .iter()
                    .all(|r| (p - r).norm() > confirm::REJECTED_RADIUS_M)
            })
            .collect();
        if 2 * kept.len() < all.len() {
            return Vec::new();
        }
        kept
    }

    /// Keeps, per map cell, the best detection score of this frame's pixels in the detector's
    /// height band.
    fn remember_best_scores(&mut self, obs: &Observation) {
        let Some(scores) = self.detector.last_scores() else {
            return;
        };
        let grid = *self.maps.grid();
        if self.best_scores.len() != grid.len() {
            self.best_scores = vec![f32::NEG_INFINITY; grid.len()];
        }
        let band = self.height_band();
        let w = obs.intrinsics.width as usize;
        for v in (0..obs.intrinsics.height as usize).step_by(BEST_SCORE_STRIDE) {
            for u in (0..w).step_by(BEST_SCORE_STRIDE) {
                let i = v * w + u;
                let Some(&score) = scores.get(i) else {
                    continue;
                };
                if !score.is_finite() {
                    continue;
                }
                let Some(p) = obs.world_point(i) else {
                    continue;
                };
                if !(band.min_z..=band.max_z).contains(&p.z) {
                    continue;
                }
                if let Some(cell) = grid.world_to_cell(p.xy()) {
                    let best = &mut self.best_scores[grid.index(cell)];
                    *best = best.max(score);
                }
            }
        }
    }

    /// Makes the best-scoring place seen so far the target (once per episode). Returns false
    /// when there is none or the guess was already taken.
    fn take_last_resort(&mut self) -> bool {
        if !self.config.detector.last_resort || self.last_resort_used {
            return false;
        }
        let Some((best_index, best)) = self
            .best_scores
            .iter()
            .copied()
            .enumerate()
            .filter(|(_, s)| s.is_finite())
            .max_by(|a, b| a.1.total_cmp(&b.1))
        else {
            return false;
        };
        self.last_resort_used = true;
        let grid = *self.maps.grid();
        let centre = grid.cell_center(grid.cell_of(best_index));
        let reach = (LAST_RESORT_RADIUS_M / grid.resolution).ceil() as i64;
        let c = grid.cell_of(best_index);
        let mut points = Vec::new();
        for dr in -reach..=reach {
            for dc in -reach..=reach {
                let (r, k) = (c.row as i64 + dr, c.col as i64 + dc);
                if !grid.contains_signed(r, k) {
                    continue;
                }
                let cell = crate::mapping::Cell::new(r as usize, k as usize);
                let p = grid.cell_center(cell);
                if (p - centre).norm() <= LAST_RESORT_RADIUS_M
                    && self.best_scores[grid.index(cell)] >= best - LAST_RESORT_SCORE_MARGIN
                {
                    points.push(p);
                }
            }
        }
        self.target_points = points;
        // A guess, not a detection: nothing will confirm it, so it counts as confirmed.
        self.evidence = confirm::Evidence::first_detection(true);
        self.verify_turns = 0;
        self.approach_failures = 0;
        true
    }

    /// Forgets the current target and remembers its place as a false detection.
    fn reject_target(&mut self) {
        self.rejected
            .extend(self.target_points.drain(..).step_by(10));
        self.evidence = confirm::Evidence::default();
        self.verify_turns = 0;
        self.approach_failures = 0;
    }

    /// At the target: STOP if it is confirmed (or confirmation is off), else turn to look at
    /// it again, else drop it. Returns false when it was dropped.
    fn stop_or_verify(&mut self, trace: &mut StepTrace) -> bool {
        if !self.config.detector.confirm_before_stop || self.evidence.confirmed() {
            trace.mode = Mode::Stop;
            trace.action = Action::Stop;
            return true;
        }
        let pose = trace.pose;
        if let Some(t) = confirm::nearest(&self.target_points, pose.position())
            && self.verify_turns < VERIFY_TURNS
        {
            let bearing =
                gamap_task::geometry::wrap_angle((t.y - pose.y).atan2(t.x - pose.x) - pose.yaw);
            if bearing.abs() > self.config.planner.turn_threshold_deg.to_radians() {
                self.verify_turns += 1;
                trace.mode = Mode::Verify;
                trace.goal = Some(t);
                trace.action = if bearing > 0.0 {
                    Action::TurnLeft
                } else {
                    Action::TurnRight
                };
                return true;
            }
        }
        self.reject_target();
        false
    }

    fn distance_to_target(&self, pose: &Pose2) -> Option<f64> {
        self.target_points
            .iter()
            .map(|p| (p - pose.position()).norm())
            .fold(None, |m, d| Some(m.map_or(d, |m: f64| m.min(d))))
    }

    fn cells_of(&self, points: &[Point2<f64>]) -> Vec<(usize, usize)> {
        let grid = self.maps.grid();
        let mut cells: Vec<(usize, usize)> = points
            .iter()
            .filter_map(|p| grid.world_to_cell(*p))
            .map(|c| (c.row, c.col))
            .collect();
        cells.sort_unstable();
        cells.dedup();
        cells
    }

    fn plan_to(
        &mut self,
        pose: Pose2,
        goals: &[(usize, usize)],
        goal_dilation_m: f64,
    ) -> Result<Plan, AgentError> {
        let grid = *self.maps.grid();
        Ok(self.planner.plan_with_dilation(
            self.maps.obstacles(),
            Some(self.maps.explored()),
            &grid,
            pose,
            goals,
            goal_dilation_m,
        )?)
    }

    fn decide(&mut self, trace: &mut StepTrace) -> Result<(), AgentError> {
        // On a flight: on up it, unless the target turned up on this storey after all.
        if self.climbing() {
            if self.target_points.is_empty() && self.climb_step(trace)? {
                return Ok(());
            }
            self.end_climb();
        }
        if self.config.detector.confirm_before_stop
            && !self.target_points.is_empty()
            && self.evidence.refuted()
        {
            self.reject_target();
        }
        let budget = self.config.sim.max_steps as f64 * LAST_RESORT_AT;
        if self.target_points.is_empty() && self.steps as f64 >= budget {
            self.take_last_resort();
        }
        // Approach a detected target; STOP when close enough and it is confirmed.
        if !self.target_points.is_empty() && self.approach(trace)? {
            return Ok(());
        }
        self.explore(trace)
    }

    /// Heads for the target. Returns false when the target was dropped at arrival.
    fn approach(&mut self, trace: &mut StepTrace) -> Result<bool, AgentError> {
        let pose = trace.pose;
        trace.mode = Mode::Approach;
        if self
            .distance_to_target(&pose)
            .is_some_and(|d| d <= self.config.detector.stop_distance_m)
        {
            return Ok(self.stop_or_verify(trace));
        }
        let goals = self.cells_of(&self.target_points);
        let dilation = self.config.planner.goal_dilation_m;
        let plan = self.plan_to(pose, &goals, dilation)?;
        trace.goal = self.target_points.first().copied();
        match plan.status {
            PlanStatus::Reached => {
                // As close as the map allows: stopping here is the best remaining bet.
                trace.plan = Some(plan);
                return Ok(self.stop_or_verify(trace));
            }
            PlanStatus::NoPath => {
                self.approach_failures += 1;
                if self.approach_failures > APPROACH_PATIENCE {
                    // Unreachable as seen: forget it and explore on.
                    self.blacklist
                        .extend(self.target_points.drain(..).step_by(25));
                    self.evidence = confirm::Evidence::default();
                    self.approach_failures = 0;
                }
            }
            _ => self.approach_failures = 0,
        }
        trace.action = plan.action;
        trace.plan = Some(plan);
        Ok(true)
    }

    /// Explores: the policy's frontier (or its own action), with recovery when none is left.
    fn explore(&mut self, trace: &mut StepTrace) -> Result<(), AgentError> {
        let pose = trace.pose;
        trace.mode = Mode::Explore;
        trace.goal = None;
        trace.plan = None;
        if let Some(action) = self.policy.direct_action() {
            trace.action = action;
            return Ok(());
        }
        if self.steps < self.config.policy.initial_turns || self.looking_around_on_arrival() {
            trace.mode = Mode::LookAround;
            trace.action = Action::TurnRight;
            return Ok(());
        }

        // The target seen up or down a flight: that storey first.
        if self.take_stair_to_target(trace)? {
            return Ok(());
        }
        let frontiers: Vec<Frontier> = self
            .maps
            .frontiers(&self.config.frontier)
            .into_iter()
            .filter(|f| {
                self.blacklist
                    .iter()
                    .all(|b| (f.goal - b).norm() > SAME_PLACE_M)
            })
            .collect();
        // Flights to storeys not visited yet, weighed beside the frontiers (after them, so
        // the frontiers keep their indices): their distance is the path to the foot plus the
        // flight, their value unscored.
        let stairs = self.stair_frontiers();
        let distances = self.frontier_distances(pose, &frontiers, &stairs);
        let ctx = PolicyContext {
            pose,
            maps: &self.maps,
            hfov: 0.0,
            max_depth: 0.0,
            frame_target_score: None,
        };
        let mut values = self.policy.frontier_values(&ctx, &frontiers);
        trace.frontiers = frontiers
            .into_iter()
            .zip(values.iter().copied().zip(distances.iter().copied()))
            .map(|(frontier, (value, distance_m))| ScoredFrontier {
                frontier,
                value,
                distance_m,
            })
            .collect();
        if self.inspect(trace, &values)? {
            return Ok(());
        }
        let frontier_count = values.len();
        values.resize(frontier_count + stairs.len(), None);
        let mut distances = distances;
        for _attempt in 0..3 {
            let current = self.current_goal.and_then(|g| {
                trace
                    .frontiers
                    .iter()
                    .position(|f| (f.frontier.goal - g).norm() <= SAME_PLACE_M)
            });
            let Some(i) = select_frontier(
                &values,
                &distances,
                current,
                self.config.policy.hysteresis,
                self.config.policy.distance_weight,
            ) else {
                break;
            };
            if let Some(stair) = i.checked_sub(frontier_count).map(|k| stairs[k].stair) {
                if self.begin_climb(stair, storeys::StairReason::AsFrontier, trace)? {
                    self.current_goal = None;
                    return Ok(());
                }
                // Refused at once: weigh the rest again.
                trace.mode = Mode::Explore;
                distances[i] = f32::INFINITY;
                continue;
            }
            let f = &trace.frontiers[i].frontier;
            let goal = f.goal;
            let goals: Vec<(usize, usize)> = f.cells.iter().map(|c| (c.row, c.col)).collect();
            let dilation = self.config.policy.frontier_goal_dilation_m;
            let plan = self.plan_to(pose, &goals, dilation)?;
            match plan.status {
                PlanStatus::NoPath => {
                    self.blacklist.push(goal);
                    distances[i] = f32::INFINITY;
                    self.current_goal = None;
                    continue;
                }
                PlanStatus::Reached => {
                    // Standing on a frontier that did not dissolve: do not come back to it.
                    self.blacklist.push(goal);
                    self.current_goal = None;
                }
                _ => self.current_goal = Some(goal),
            }
            self.spins_without_frontier = 0;
            trace.chosen_frontier = Some(i);
            trace.goal = Some(goal);
            trace.action = plan.action;
            trace.plan = Some(plan);
            return Ok(());
        }
        // No reachable frontier. First suspect our own memory: collision patches and given-up
        // places can wall in an agent at a tight spot, so forget them and look again.
        self.spins_without_frontier += 1;
        // With memory already forgotten once: another storey, if a stair leads to one.
        if self.spins_without_frontier >= 2 && self.take_stair(trace)? {
            self.spins_without_frontier = 0;
            return Ok(());
        }
        // Or, from a start that may lie on a flight, off it the most open way.
        if self.spins_without_frontier >= 2 && self.walk_off_start(trace) {
            return Ok(());
        }
        if self.spins_without_frontier == 1 {
            self.planner.forget_collisions();
            self.blacklist.clear();
            self.current_goal = None;
        }
        // Then look around once more, and when still nothing is reachable, take the
        // last-resort guess, or give up.
        if self.spins_without_frontier > SPINS_BEFORE_GIVING_UP {
            if self.take_last_resort() && self.approach(trace)? {
                return Ok(());
            }
            trace.mode = Mode::Stop;
            trace.action = Action::Stop;
        } else {
            trace.action = Action::TurnRight;
        }
        Ok(())
    }

    /// GAMap's look from closer (`[policy] inspect_distance_m`): heads for the place that
    /// scores highest on the GA map among those seen only from farther than the inspection
    /// distance, when it beats every frontier's value. Returns false (leaving `trace` alone)
    /// when there is no such place or inspection is off.
    ///
    /// Why: a frontier dissolves once the room behind it is seen, even from across the room,
    /// so the paper's rule never returns to a place that scored high at a distance where the
    /// object was too small to detect; a closer look settles it.
    fn inspect(
        &mut self,
        trace: &mut StepTrace,
        frontier_values: &[Option<f32>],
    ) -> Result<bool, AgentError> {
        let distance = self.config.policy.inspect_distance_m;
        if !self.needs.inspection || distance.is_nan() || distance <= 0.0 {
            return Ok(false);
        }
        let best_frontier = frontier_values
            .iter()
            .flatten()
            .copied()
            .fold(f32::NEG_INFINITY, f32::max);
        let grid = *self.maps.grid();
        let far = (distance * distance) as f32;
        for _attempt in 0..3 {
            let kept = self
                .inspecting
                .filter(|&c| self.maps.nearest_view_d2()[grid.index(c)] > far);
            let Some(cell) = kept.or_else(|| self.best_glimpsed_place(best_frontier, far)) else {
                self.inspecting = None;
                return Ok(false);
            };
            let place = grid.cell_center(cell);
            let plan = self.plan_to(trace.pose, &[(cell.row, cell.col)], distance * 0.75)?;
            if matches!(plan.status, PlanStatus::NoPath | PlanStatus::Reached) {
                // Unreachable, or as close as the map allows without seeing it: move on.
                self.inspected.push(place);
                self.inspecting = None;
                continue;
            }
            self.inspecting = Some(cell);
            self.current_goal = None;
            trace.mode = Mode::Inspect;
            trace.goal = Some(place);
            trace.action = plan.action;
            trace.plan = Some(plan);
            return Ok(true);
        }
        Ok(false)
    }

    /// The cell with the highest GA score above `floor` whose nearest view is farther than
    /// `sqrt(far)` (squared metres, as [`Maps::nearest_view_d2`]), away from places already
    /// inspected.
    fn best_glimpsed_place(&self, floor: f32, far: f32) -> Option<Cell> {
        let grid = self.maps.grid();
        let explored = self.maps.explored_box()?;
        let (ga, view) = (self.maps.ga_scores(), self.maps.nearest_view_d2());
        let mut best: Option<(f32, Cell)> = None;
        for row in explored.row_min..=explored.row_max {
            for col in explored.col_min..=explored.col_max {
                let cell = Cell::new(row, col);
                let i = grid.index(cell);
                let value = ga[i];
                // NaN: never scored.
                if value.is_nan() || value <= best.map_or(floor, |b| b.0) || view[i] <= far {
                    continue;
                }
                let p = grid.cell_center(cell);
                if self
                    .inspected
                    .iter()
                    .any(|q| (p - q).norm() <= SAME_PLACE_M)
                {
                    continue;
                }
                best = Some((value, cell));
            }
        }
        best.map(|b| b.1)
    }

    /// Path length from the agent to each frontier's nearest cell on the current map, then to
    /// each stair's foot plus the flight's length (`+∞` where unreachable).
    fn frontier_distances(
        &mut self,
        pose: Pose2,
        frontiers: &[Frontier],
        stairs: &[storeys::StairFrontier],
    ) -> Vec<f32> {
        let cells: Vec<&[Cell]> = frontiers
            .iter()
            .map(|f| f.cells.as_slice())
            .chain(stairs.iter().map(|s| s.cells.as_slice()))
            .collect();
        let mut distances = self.planner.distances_to(
            self.maps.obstacles(),
            self.maps.explored_box(),
            self.maps.grid(),
            pose,
            self.config.sim.forward_step,
            &cells,
        );
        for (d, s) in distances[frontiers.len()..].iter_mut().zip(stairs) {
            *d += s.length_m as f32;
        }
        distances
    }
}
