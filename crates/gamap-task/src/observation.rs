//! What the robot has at each step, and what it can do. The agent sees nothing else.

use nalgebra::{Isometry3, Point3};
use serde::{Deserialize, Serialize};

use crate::geometry::{Intrinsics, Pose2};
use crate::task::embodiment::DepthClip;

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
    /// z-depth in metres, row-major; 0 where invalid (no return, or outside the sensor range),
    /// unless `depth_clip` says the sensor clips instead.
    pub depth: Vec<f32>,
    /// `Some` for a sensor that clips (habitat's convention): readings at its bounds are not
    /// surfaces. The sensor's specification, as a habitat agent's config holds it.
    pub depth_clip: Option<DepthClip>,
    /// Pinhole intrinsics of both images (RGB and depth are registered).
    pub intrinsics: Intrinsics,
    /// The agent's planar pose.
    pub pose: Pose2,
    /// World-from-camera transform (OpenCV camera axes).
    pub world_from_camera: Isometry3<f64>,
}

impl Observation {
    /// Whether a depth reading measures a surface: finite, positive and, for a clipping sensor,
    /// not at one of its bounds.
    #[inline]
    pub fn is_measurement(&self, d: f32) -> bool {
        d.is_finite()
            && d > 0.0
            && self
                .depth_clip
                .is_none_or(|clip| d > clip.near && d < clip.far)
    }

    /// The depth of pixel `i` where it measures a surface ([`Observation::is_measurement`]).
    pub fn measured_depth(&self, i: usize) -> Option<f32> {
        self.depth
            .get(i)
            .copied()
            .filter(|&d| self.is_measurement(d))
    }

    /// A reading as the default sensor gives it: a clipping sensor's bounds become 0 ("no
    /// measurement"); every other value is unchanged. Code that reads 0 as "nothing there"
    /// reads a clipping sensor alike through it.
    #[inline]
    pub fn zero_outside(&self, d: f32) -> f32 {
        // Only a clip bound changes: NaN, ∞, 0 and negatives stay what they are.
        if self.depth_clip.is_some() && d.is_finite() && d > 0.0 && !self.is_measurement(d) {
            0.0
        } else {
            d
        }
    }

    /// Every pixel's [`Observation::zero_outside`] reading, in raster order.
    pub fn zero_outside_depths(&self) -> impl Iterator<Item = f32> + '_ {
        self.depth.iter().map(|&d| self.zero_outside(d))
    }

    /// World point of pixel `i = v * width + u` (back-projected through its depth), or `None`
    /// where the depth is no measurement or `i` lies outside the frame.
    pub fn world_point(&self, i: usize) -> Option<Point3<f64>> {
        let k = &self.intrinsics;
        let d = self.measured_depth(i)?;
        if k.width == 0 {
            return None;
        }
        let (u, v) = (i % k.width as usize, i / k.width as usize);
        Some(self.world_from_camera * k.backproject(u as f64, v as f64, f64::from(d)))
    }
}
