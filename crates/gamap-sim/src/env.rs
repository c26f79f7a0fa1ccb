//! The agent-facing environment (`reset` / `step`) and its privileged ground-truth side.

use std::sync::Arc;

use nalgebra::{Point2, Point3};

use crate::episode::{Episode, EpisodeSet, habitat_to_world};
use crate::house::House;
use crate::nav::{DistanceField, NavGrid};
use crate::render::Frame;
use crate::scene::InstanceId;
use crate::world::{GoalDistance, SceneSource, World, WorldKind};
use gamap_task::geometry::{Pose2, camera_from_agent, wrap_angle};
use gamap_task::observation::{Action, Observation};
use gamap_task::task::Category;
use gamap_task::task::metrics::{EpisodeMetrics, MetricTracker};

/// The settings live with the task's vocabulary (the agent reads the same body and budget);
/// the simulator's face names them here.
pub use gamap_task::task::embodiment::SimConfig;
pub use gamap_task::task::truth::FrameTruth;

/// Why the simulator refused a request.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// The scene is not a gamap house and no scenes folder was given.
    #[error(
        "scene '{0}' is not a built-in gamap house (expected gamap/house-<seed>); for scene files on disk pass --scenes-dir DIR with the episodes"
    )]
    UnknownScene(String),
    /// A scene file that cannot be found or read.
    #[error(transparent)]
    SceneFile(#[from] crate::scene_file::SceneFileError),
    /// A scene that loaded, but whose navmesh cannot be built.
    #[error("scene '{scene}': {source}")]
    NavMesh {
        /// The scene id.
        scene: String,
        /// Why Recast failed.
        source: crate::navmesh::NavMeshError,
    },
    /// A scene whose load failed for another episode of this process (the cached sentence).
    #[error("{0}")]
    SceneLoad(String),
    /// A start pose the agent cannot stand on.
    #[error(
        "episode '{episode}' starts at ({x:.2}, {y:.2}, {z:.2}), which is not on the navigable floor of scene {scene}; check that the episode belongs to this scene, or fix its start position"
    )]
    NotNavigable {
        /// The episode.
        episode: String,
        /// The scene id.
        scene: String,
        /// World X.
        x: f64,
        /// World Y.
        y: f64,
        /// World Z (the floor height the episode gives).
        z: f64,
    },
    /// A category name the simulator does not know.
    #[error(transparent)]
    Category(#[from] gamap_task::task::UnknownName),
    /// The episode's goals have no view point reachable in this house.
    #[error(
        "episode '{0}' has no reachable view point in its scene; regenerate the split, or check that its goals belong to this scene"
    )]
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
            .distance(&goal_distance, &here)
            .ok_or_else(|| SimError::Unreachable(episode.episode_id.clone()))?;
        let tracker = MetricTracker::new(
            pose.position(),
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
            .distance(&active.goal_distance, &Point3::new(pose.x, pose.y, floor_z))
            .unwrap_or(f64::INFINITY);
        active.tracker.step(pose.position(), distance);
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
            intrinsics,
            pose,
            world_from_camera,
        };
        (obs, frame)
    }
}

/// Where MOVE_FORWARD from `pose`, standing on `floor_z`, ends: the world's move without
/// sliding (a blocked move stops at the obstacle, as habitat's with sliding disabled).
fn move_forward(world: &World, config: &SimConfig, pose: &Pose2, floor_z: f64) -> Point3<f64> {
    let target = pose.position() + pose.forward() * config.forward_step;
    world.step_forward(
        &Point3::new(pose.x, pose.y, floor_z),
        &Point3::new(target.x, target.y, floor_z),
    )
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

    /// The scene the episode runs in.
    pub fn world(&self) -> &'a World {
        &self.sim.world
    }

    /// The built-in house, `None` for a scene file.
    pub fn house(&self) -> Option<&'a House> {
        match self.sim.world.kind() {
            WorldKind::House { house, .. } => Some(house),
            WorldKind::Mesh { .. } => None,
        }
    }

    /// The built-in house's navigability grid, `None` for a scene file.
    pub fn nav(&self) -> Option<&'a NavGrid> {
        match self.sim.world.kind() {
            WorldKind::House { nav, .. } => Some(nav),
            WorldKind::Mesh { .. } => None,
        }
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
            self.distance_from(&a.pose.position(), a.floor_z)
                .unwrap_or(f64::INFINITY),
        )
    }

    /// Geodesic distance from `p`, standing on `floor_z`, to the nearest goal view point of
    /// the running episode; `None` if none is reachable from there.
    pub fn distance_from(&self, p: &Point2<f64>, floor_z: f64) -> Option<f64> {
        let a = self.sim.active.as_ref()?;
        self.sim
            .world
            .distance(&a.goal_distance, &Point3::new(p.x, p.y, floor_z))
    }

    /// Height of the floor under the agent (0 in a built-in house).
    pub fn floor_z(&self) -> Option<f64> {
        self.sim.active.as_ref().map(|a| a.floor_z)
    }

    /// Where MOVE_FORWARD from `pose` on `floor_z` would end (position and floor height),
    /// as [`Simulator::step`] moves the agent.
    pub fn forward_from(&self, pose: &Pose2, floor_z: f64) -> Point3<f64> {
        move_forward(&self.sim.world, &self.sim.config, pose, floor_z)
    }

    /// The geodesic distance field to the goal view points (built-in houses only).
    pub fn goal_field(&self) -> Option<&'a DistanceField> {
        self.sim
            .active
            .as_ref()
            .and_then(|a| a.goal_distance.field())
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
            categories: self.sim.world.categories(),
        }
    }

    /// The episode's metrics so far (final once the episode is done).
    pub fn metrics(&self) -> Option<EpisodeMetrics> {
        self.sim
            .active
            .as_ref()
            .map(|a| a.tracker.finish(a.called_stop))
    }
}
