//! The simulator's ground truth, for metrics, episode generation and privileged components.

use nalgebra::{Point2, Point3};

use super::{Simulator, move_forward};
use crate::house::House;
use crate::scene::InstanceId;
use crate::world::World;
use gamap_task::geometry::Pose2;
use gamap_task::task::Category;
use gamap_task::task::embodiment::SimConfig;
use gamap_task::task::metrics::EpisodeMetrics;
use gamap_task::task::truth::FrameTruth;

/// The simulator's ground truth. Only metrics, episode generation and components named
/// *privileged* may read it; the agent never does.
pub struct Privileged<'a> {
    pub(super) sim: &'a Simulator,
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
        self.sim.world.built_in_house()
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
            .geodesic_distance(&a.goal_distance, &Point3::new(p.x, p.y, floor_z))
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
