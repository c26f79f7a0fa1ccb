//! What the robot has at each step, and what it can do. The agent sees nothing else.

use nalgebra::{Isometry3, Point3};
use serde::{Deserialize, Serialize};

use crate::geometry::{Intrinsics, Pose2};

/// Habitat ObjectNav's discrete actions.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "SCREAMING_SNAKE_CASE")]
pub enum Action {
    /// End the episode, declaring the target found.
    Stop,
    /// Move 0.25 m along the heading (no sliding: a blocked move does not move).
    MoveForward,
    /// Turn 30° counter-clockwise.
    TurnLeft,
    /// Turn 30° clockwise.
    TurnRight,
}

impl Action {
    /// All actions, in Habitat's id order.
    pub const ALL: [Action; 4] = [
        Action::Stop,
        Action::MoveForward,
        Action::TurnLeft,
        Action::TurnRight,
    ];

    /// Habitat's action name.
    pub fn name(self) -> &'static str {
        match self {
            Action::Stop => "STOP",
            Action::MoveForward => "MOVE_FORWARD",
            Action::TurnLeft => "TURN_LEFT",
            Action::TurnRight => "TURN_RIGHT",
        }
    }
}

/// One RGB-D frame and the robot's pose: everything the agent may use.
///
/// The pose is noise-free odometry expressed in the simulator's world frame (a robot that knows
/// its start pose has the same information); the camera extrinsics are the robot's calibration.
#[derive(Clone, Debug)]
pub struct Observation {
    /// Steps taken so far in the episode (0 right after reset).
    pub step: usize,
    /// RGB8, row-major, `intrinsics.width × intrinsics.height`.
    pub rgb: Vec<u8>,
    /// z-depth in metres, row-major; 0 where invalid (no return, or outside the sensor range).
    pub depth: Vec<f32>,
    /// Pinhole intrinsics of both images (RGB and depth are registered).
    pub intrinsics: Intrinsics,
    /// The agent's planar pose.
    pub pose: Pose2,
    /// World-from-camera transform (OpenCV camera axes).
    pub world_from_camera: Isometry3<f64>,
}

impl Observation {
    /// World point of pixel `i = v * width + u` (back-projected through its depth), or `None`
    /// where the depth is invalid or `i` lies outside the frame.
    pub fn world_point(&self, i: usize) -> Option<Point3<f64>> {
        let k = &self.intrinsics;
        let d = *self.depth.get(i)?;
        if !(d.is_finite() && d > 0.0) || k.width == 0 {
            return None;
        }
        let (u, v) = (i % k.width as usize, i / k.width as usize);
        Some(self.world_from_camera * k.backproject(u as f64, v as f64, f64::from(d)))
    }
}
