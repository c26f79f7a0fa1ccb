//! The agent-facing environment (`reset` / `step`) and its privileged ground-truth side.

use std::sync::Arc;

use nalgebra::{Point2, Point3};

mod privileged;
pub mod shortest_path;

use crate::episode::{Episode, EpisodeSet, habitat_to_world};
use crate::house::House;
use crate::nav::GoalDistance;
use crate::render::Frame;
use crate::scene::{InstanceId, SceneSource};
use crate::world::World;
use gamap_task::geometry::{Pose2, camera_from_agent, wrap_angle};
use gamap_task::observation::{Action, Observation};
use gamap_task::task::Category;
use gamap_task::task::metrics::MetricTracker;

/// The settings live with the task's vocabulary (the agent reads the same body and budget);
/// the simulator's face names them here.
pub use gamap_task::task::embodiment::{DepthConvention, SimConfig};
pub use gamap_task::task::truth::FrameTruth;

pub use crate::error::SimError;
pub use privileged::Privileged;

struct Active {
    episode_id: String,
    category: Category,
    pose: Pose2,
    /// Height of the floor under the agent (the navmesh's; 0 in a built-in house).
    floor_z: f64,
    view_points: Vec<Point2<f64>>,
    goal_instances: Vec<InstanceId>,
    goal_distance: GoalDistance,
    tracker: MetricTracker,
    done: bool,
    called_stop: bool,
    labels: Frame,
}

/// One scene with its renderer and navigability, running one episode at a time.
pub struct Simulator {
    world: Arc<World>,
    config: SimConfig,
    active: Option<Active>,
}

impl Simulator {
    /// A simulator for a built-in `house` (tessellation and navigability are computed here).
    pub fn new(house: Arc<House>, config: SimConfig) -> Self {
        let world = Arc::new(World::house(house, config.nav));
        Self::in_world(world, config)
    }

    /// A simulator in a world already built (shared with other simulators).
    pub fn in_world(world: Arc<World>, config: SimConfig) -> Self {
        Self {
            world,
            config,
            active: None,
        }
    }

    /// A simulator for an episode's scene id (`gamap/house-<seed>`).
    pub fn for_scene(scene_id: &str, config: SimConfig) -> Result<Self, SimError> {
        Self::for_episode_scene(&SceneSource::BuiltIn, scene_id, config)
    }

    /// A simulator for `scene_id` from `source` (built-in houses or a scenes folder); the
    /// scene is loaded once per process while it is in use (see [`crate::world::SceneCache`]).
    pub fn for_episode_scene(
        source: &SceneSource,
        scene_id: &str,
        config: SimConfig,
    ) -> Result<Self, SimError> {
        let world = World::load(source, scene_id, &config)?;
        Ok(Self::in_world(world, config))
    }

    /// The settings.
    pub fn config(&self) -> &SimConfig {
        &self.config
    }

    /// Starts `episode` (whose goals are in `set`) and returns the first observation.
    pub fn reset(&mut self, set: &EpisodeSet, episode: &Episode) -> Result<Observation, SimError> {
        let category = episode.category()?;
        let mut pose = episode.start_pose();
        let start = habitat_to_world(episode.start_position);
        let placed = self
            .world
            .place(&start)
            .ok_or_else(|| SimError::NotNavigable {
                episode: episode.episode_id.clone(),
                scene: self.world.scene_id().to_string(),
                x: start.x,
                y: start.y,
                z: start.z,
                off_m: self.world.navigability().distance_off(&start),
            })?;
        (pose.x, pose.y) = (placed.x, placed.y);
        let floor_z = placed.z;
        let view_points_3d = set.view_points_3d(episode);
        let view_points = view_points_3d.iter().map(|p| p.xy()).collect();
        let goal_instances = set
            .goals(episode)
            .iter()
            .map(|g| InstanceId(g.object_id as u16))
            .collect();
        let goal_distance = self.world.goal_distance(&view_points_3d);
        let here = Point3::new(pose.x, pose.y, floor_z);
        let start_distance = self
            .world
            .geodesic_distance(&goal_distance, &here)
            .ok_or_else(|| SimError::Unreachable(episode.episode_id.clone()))?;
        let tracker = MetricTracker::new(
            Point3::new(pose.x, pose.y, floor_z),
            start_distance,
            self.config.success_distance,
        );
        let (obs, labels) = self.observe(pose, floor_z, 0);
        self.active = Some(Active {
            episode_id: episode.episode_id.clone(),
            category,
            pose,
            floor_z,
            view_points,
            goal_instances,
            goal_distance,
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
        let world = &self.world;
        let active = self
            .active
            .as_mut()
            .filter(|a| !a.done)
            .ok_or(SimError::NotRunning)?;
        let mut pose = active.pose;
        let mut floor_z = active.floor_z;
        match action {
            Action::Stop => active.called_stop = true,
            Action::MoveForward => {
                let to = move_forward(world, config, &pose, floor_z);
                pose.x = to.x;
                pose.y = to.y;
                floor_z = to.z;
            }
            Action::TurnLeft => {
                pose.yaw = wrap_angle(pose.yaw + config.turn_angle_deg.to_radians())
            }
            Action::TurnRight => {
                pose.yaw = wrap_angle(pose.yaw - config.turn_angle_deg.to_radians())
            }
        }
        active.pose = pose;
        active.floor_z = floor_z;
        let distance = world
            .geodesic_distance(&active.goal_distance, &Point3::new(pose.x, pose.y, floor_z))
            .unwrap_or(f64::INFINITY);
        active
            .tracker
            .step(Point3::new(pose.x, pose.y, floor_z), distance);
        let steps = active.tracker.finish(false).steps;
        active.done = active.called_stop || steps >= config.max_steps;
        let (obs, labels) = self.observe(pose, floor_z, steps);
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

    /// Renders the view from `pose` standing on `floor_z`: the observation and the frame with
    /// its label buffers.
    fn observe(&self, pose: Pose2, floor_z: f64, step: usize) -> (Observation, Frame) {
        let intrinsics = self.config.intrinsics();
        let world_from_camera = camera_from_agent(&pose, floor_z + self.config.camera_height, 0.0);
        let mut frame = Frame::new(intrinsics.width, intrinsics.height);
        self.world.render(&self.config, &pose, floor_z, &mut frame);
        let obs = Observation {
            step,
            rgb: std::mem::take(&mut frame.rgb),
            depth: std::mem::take(&mut frame.depth),
            depth_clip: self.config.depth_range().clip(),
            intrinsics,
            pose,
            world_from_camera,
        };
        (obs, frame)
    }
}

/// Where MOVE_FORWARD from `pose`, standing on `floor_z`, ends: the world's move without
/// sliding (a blocked move stops at the obstacle, as habitat's with sliding disabled).
pub(super) fn move_forward(
    world: &World,
    config: &SimConfig,
    pose: &Pose2,
    floor_z: f64,
) -> Point3<f64> {
    let target = pose.position() + pose.forward() * config.forward_step;
    world.step_forward(
        &Point3::new(pose.x, pose.y, floor_z),
        &Point3::new(target.x, target.y, floor_z),
        config.forward_step_rule,
    )
}
