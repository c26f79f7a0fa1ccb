//! The agent-facing environment (`reset` / `step`) and its privileged ground-truth side.

use std::sync::Arc;

use nalgebra::Point2;
use serde::{Deserialize, Serialize};

use crate::geometry::{Intrinsics, Pose2, camera_from_agent, wrap_angle};
use crate::observation::{Action, Observation};
use crate::sim::episode::{Episode, EpisodeSet, house_seed};
use crate::sim::house::{House, generate_house};
use crate::sim::nav::{DistanceField, NavGrid, NavParams};
use crate::sim::render::{DepthRange, Frame, Renderer, ViewRenderer};
use crate::sim::scene::InstanceId;
use crate::task::Category;
use crate::task::metrics::{EpisodeMetrics, MetricTracker, SUCCESS_DISTANCE};

/// Simulator settings; defaults are Habitat ObjectNav's.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct SimConfig {
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Horizontal field of view, degrees.
    pub hfov_deg: f64,
    /// Camera height above the floor, metres.
    pub camera_height: f64,
    /// Valid depth range, metres (outside reads 0).
    pub depth_min: f32,
    /// Valid depth range, metres (outside reads 0).
    pub depth_max: f32,
    /// MOVE_FORWARD distance, metres.
    pub forward_step: f64,
    /// TURN_LEFT / TURN_RIGHT angle, degrees.
    pub turn_angle_deg: f64,
    /// Episode step limit.
    pub max_steps: usize,
    /// Success radius around the view points, metres.
    pub success_distance: f64,
    /// Agent body and navigability grid.
    pub nav: NavParams,
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            width: 640,
            height: 480,
            hfov_deg: 79.0,
            camera_height: 0.88,
            depth_min: 0.5,
            depth_max: 5.0,
            forward_step: 0.25,
            turn_angle_deg: 30.0,
            max_steps: 500,
            success_distance: SUCCESS_DISTANCE,
            nav: NavParams::default(),
        }
    }
}

impl SimConfig {
    /// The camera intrinsics these settings describe.
    pub fn intrinsics(&self) -> Intrinsics {
        Intrinsics::from_hfov(self.width, self.height, self.hfov_deg.to_radians())
    }

    /// The depth sensor's valid range.
    pub fn depth_range(&self) -> DepthRange {
        DepthRange {
            min: self.depth_min,
            max: self.depth_max,
        }
    }

    /// Renders the agent's camera at `pose` (this config's intrinsics, camera height and depth
    /// range) into `frame`, which must be of this config's size: the one set-up of the sensor,
    /// used by the simulator, the dataset, `gamap sim render` and the render benchmark.
    pub fn render_view(&self, renderer: &impl ViewRenderer, pose: &Pose2, frame: &mut Frame) {
        self.render_view_on_floor(renderer, pose, 0.0, frame);
    }

    /// [`SimConfig::render_view`] for an agent whose feet are at height `floor_z` (scene files:
    /// floors of several storeys).
    pub fn render_view_on_floor(
        &self,
        renderer: &impl ViewRenderer,
        pose: &Pose2,
        floor_z: f64,
        frame: &mut Frame,
    ) {
        renderer.render_into(
            &self.intrinsics(),
            &camera_from_agent(pose, floor_z + self.camera_height, 0.0),
            self.depth_range(),
            frame,
        );
    }
}

/// Why the simulator refused a request.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// The scene is not a gamap house.
    #[error(
        "scene '{0}' is not a built-in gamap house (expected gamap/house-<seed>); real HM3D scenes need habitat-sim"
    )]
    UnknownScene(String),
    /// A start pose the agent cannot stand on.
    #[error(
        "pose ({x:.2}, {y:.2}) is not a navigable floor position of house {seed}; pick a point inside a room, away from furniture"
    )]
    NotNavigable {
        /// House seed.
        seed: u64,
        /// World X.
        x: f64,
        /// World Y.
        y: f64,
    },
    /// A category name the simulator does not know.
    #[error(transparent)]
    Category(#[from] crate::task::UnknownName),
    /// The episode's goals have no view point reachable in this house.
    #[error("episode '{0}' has no reachable view point in its house; regenerate the split")]
    Unreachable(String),
    /// `step` before `reset` or after the episode ended.
    #[error(
        "no episode is running: call reset first (an episode ends at STOP or after the step limit)"
    )]
    NotRunning,
}

struct Active {
    episode_id: String,
    category: Category,
    pose: Pose2,
    view_points: Vec<Point2<f64>>,
    goal_instances: Vec<InstanceId>,
    goal_field: DistanceField,
    tracker: MetricTracker,
    done: bool,
    called_stop: bool,
    labels: Frame,
}

/// One built-in house with its renderer and navigability, running one episode at a time.
pub struct Simulator {
    house: Arc<House>,
    renderer: Renderer,
    nav: NavGrid,
    config: SimConfig,
    active: Option<Active>,
}

impl Simulator {
    /// A simulator for `house` (tessellation and navigability are computed once here).
    pub fn new(house: Arc<House>, config: SimConfig) -> Self {
        let renderer = Renderer::new(&house.scene);
        let nav = NavGrid::build(&house.scene, config.nav);
        Self {
            house,
            renderer,
            nav,
            config,
            active: None,
        }
    }

    /// A simulator for an episode's scene id (`gamap/house-<seed>`).
    pub fn for_scene(scene_id: &str, config: SimConfig) -> Result<Self, SimError> {
        let seed = house_seed(scene_id).ok_or_else(|| SimError::UnknownScene(scene_id.into()))?;
        Ok(Self::new(Arc::new(generate_house(seed)), config))
    }

    /// The settings.
    pub fn config(&self) -> &SimConfig {
        &self.config
    }

    /// Starts `episode` (whose goals are in `set`) and returns the first observation.
    pub fn reset(&mut self, set: &EpisodeSet, episode: &Episode) -> Result<Observation, SimError> {
        let category = episode.category()?;
        let pose = episode.start_pose();
        if !self.nav.is_navigable(pose.position()) {
            return Err(SimError::NotNavigable {
                seed: self.house.seed,
                x: pose.x,
                y: pose.y,
            });
        }
        let view_points = set.view_points(episode);
        let goal_instances = set
            .goals(episode)
            .iter()
            .map(|g| InstanceId(g.object_id as u16))
            .collect();
        let goal_field = self.nav.distance_field(&view_points);
        let start_distance = goal_field
            .distance(pose.position())
            .ok_or_else(|| SimError::Unreachable(episode.episode_id.clone()))?;
        let tracker = MetricTracker::new(
            pose.position(),
            start_distance,
            self.config.success_distance,
        );
        let (obs, labels) = self.observe(pose, 0);
        self.active = Some(Active {
            episode_id: episode.episode_id.clone(),
            category,
            pose,
            view_points,
            goal_instances,
            goal_field,
            tracker,
            done: false,
            called_stop: false,
            labels,
        });
        Ok(obs)
    }

    /// Applies one action and returns the next observation.
    pub fn step(&mut self, action: Action) -> Result<Observation, SimError> {
        let config = &self.config;
        let nav = &self.nav;
        let active = self
            .active
            .as_mut()
            .filter(|a| !a.done)
            .ok_or(SimError::NotRunning)?;
        let mut pose = active.pose;
        match action {
            Action::Stop => active.called_stop = true,
            Action::MoveForward => {
                let target = pose.position() + pose.forward() * config.forward_step;
                // Habitat with sliding disabled: a blocked move leaves the agent in place.
                if nav.move_is_free(pose.position(), target) {
                    pose.x = target.x;
                    pose.y = target.y;
                }
            }
            Action::TurnLeft => {
                pose.yaw = wrap_angle(pose.yaw + config.turn_angle_deg.to_radians())
            }
            Action::TurnRight => {
                pose.yaw = wrap_angle(pose.yaw - config.turn_angle_deg.to_radians())
            }
        }
        active.pose = pose;
        let distance = active
            .goal_field
            .distance(pose.position())
            .unwrap_or(f64::INFINITY);
        active.tracker.step(pose.position(), distance);
        let steps = active.tracker.finish(false).steps;
        active.done = active.called_stop || steps >= config.max_steps;
        let (obs, labels) = self.observe(pose, steps);
        if let Some(a) = self.active.as_mut() {
            a.labels = labels;
        }
        Ok(obs)
    }

    /// True once the episode ended (STOP or step limit).
    pub fn is_done(&self) -> bool {
        self.active.as_ref().is_none_or(|a| a.done)
    }

    /// Ground truth for metrics, episode generation and *privileged* components only.
    pub fn privileged(&self) -> Privileged<'_> {
        Privileged { sim: self }
    }

    /// Renders the view from `pose`: the observation and the frame with its label buffers.
    fn observe(&self, pose: Pose2, step: usize) -> (Observation, Frame) {
        let intrinsics = self.config.intrinsics();
        let world_from_camera = camera_from_agent(&pose, self.config.camera_height, 0.0);
        let mut frame = Frame::new(intrinsics.width, intrinsics.height);
        self.config.render_view(&self.renderer, &pose, &mut frame);
        let obs = Observation {
            step,
            rgb: std::mem::take(&mut frame.rgb),
            depth: std::mem::take(&mut frame.depth),
            intrinsics,
            pose,
            world_from_camera,
        };
        (obs, frame)
    }
}

/// Ground-truth labels of one observation. Only *privileged* components may read it.
#[derive(Clone, Copy)]
pub struct FrameTruth<'a> {
    /// Instance id per pixel (`InstanceId.0`, 0 = none).
    pub instance_mask: &'a [u16],
    /// Part id per pixel (`PartKind::id`, 0 = none).
    pub part_mask: &'a [u16],
    /// The scene the ids refer to.
    pub scene: &'a crate::sim::scene::Scene,
}

/// The simulator's ground truth. Only metrics, episode generation and components named
/// *privileged* may read it; the agent never does.
pub struct Privileged<'a> {
    sim: &'a Simulator,
}

impl<'a> Privileged<'a> {
    /// The simulator's settings.
    pub fn config(&self) -> &'a SimConfig {
        &self.sim.config
    }

    /// The house.
    pub fn house(&self) -> &'a House {
        &self.sim.house
    }

    /// Navigability and geodesic distances.
    pub fn nav(&self) -> &'a NavGrid {
        &self.sim.nav
    }

    /// The renderer (for ground-truth views from arbitrary poses).
    pub fn renderer(&self) -> &'a Renderer {
        &self.sim.renderer
    }

    /// The running episode's id.
    pub fn episode_id(&self) -> Option<&'a str> {
        self.sim.active.as_ref().map(|a| a.episode_id.as_str())
    }

    /// The target category of the running episode.
    pub fn target(&self) -> Option<Category> {
        self.sim.active.as_ref().map(|a| a.category)
    }

    /// The agent's true pose.
    pub fn pose(&self) -> Option<Pose2> {
        self.sim.active.as_ref().map(|a| a.pose)
    }

    /// Geodesic distance from the agent to the nearest goal view point (Habitat's
    /// DistanceToGoal); infinite if the agent stands off the navigable set.
    pub fn distance_to_goal(&self) -> Option<f64> {
        let a = self.sim.active.as_ref()?;
        Some(
            a.goal_field
                .distance(a.pose.position())
                .unwrap_or(f64::INFINITY),
        )
    }

    /// The geodesic distance field to the goal view points.
    pub fn goal_field(&self) -> Option<&'a DistanceField> {
        self.sim.active.as_ref().map(|a| &a.goal_field)
    }

    /// The goal view points.
    pub fn view_points(&self) -> &'a [Point2<f64>] {
        self.sim
            .active
            .as_ref()
            .map(|a| a.view_points.as_slice())
            .unwrap_or(&[])
    }

    /// The goal object instances.
    pub fn goal_instances(&self) -> &'a [InstanceId] {
        self.sim
            .active
            .as_ref()
            .map(|a| a.goal_instances.as_slice())
            .unwrap_or(&[])
    }

    /// Instance ids of the last observation's pixels (0 = none).
    pub fn instance_mask(&self) -> &'a [u16] {
        self.sim
            .active
            .as_ref()
            .map(|a| a.labels.instance.as_slice())
            .unwrap_or(&[])
    }

    /// Part ids of the last observation's pixels (`PartKind::id`, 0 = none).
    pub fn part_mask(&self) -> &'a [u16] {
        self.sim
            .active
            .as_ref()
            .map(|a| a.labels.part.as_slice())
            .unwrap_or(&[])
    }

    /// The last observation's ground-truth labels, for privileged scorers and detectors.
    pub fn frame_truth(&self) -> FrameTruth<'a> {
        FrameTruth {
            instance_mask: self.instance_mask(),
            part_mask: self.part_mask(),
            scene: &self.sim.house.scene,
        }
    }

    /// How many pixels of the last observation show a goal instance.
    pub fn visible_goal_pixels(&self) -> usize {
        let goals = self.goal_instances();
        self.instance_mask()
            .iter()
            .filter(|id| goals.contains(&InstanceId(**id)))
            .count()
    }

    /// The episode's metrics so far (final once the episode is done).
    pub fn metrics(&self) -> Option<EpisodeMetrics> {
        self.sim
            .active
            .as_ref()
            .map(|a| a.tracker.finish(a.called_stop))
    }
}
