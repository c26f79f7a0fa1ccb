//! Frames, poses and the pinhole camera shared by the simulator, mapping and planning.
//!
//! Conventions (one place for all of them):
//! - World frame: right-handed, Z up, metres; the floor is `z = 0`.
//! - Agent pose: planar `(x, y, yaw)`; yaw in radians, counter-clockwise from +X, so the agent
//!   faces `(cos yaw, sin yaw, 0)`.
//! - Camera frame: OpenCV (x right, y down, z forward); depth is z-depth in metres.
//! - Pixels: integer `(u, v)` = column, row, and the integer coordinate is the pixel's *centre*,
//!   so a pixel's ray is `K⁻¹ [u, v, 1]ᵀ` with no half-pixel offsets anywhere.

mod camera;
pub mod projection;

pub use camera::{Intrinsics, camera_from_agent};
pub use projection::{
    DepthClass, DepthStats, PointCloud, ProjectionError, ProjectionParams, backproject_depth,
    depth_stats, for_each_point, for_each_sample,
};

use nalgebra::{Point2, Vector2};
use serde::{Deserialize, Serialize};

/// Planar pose of the agent on the floor.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Pose2 {
    /// World X in metres.
    pub x: f64,
    /// World Y in metres.
    pub y: f64,
    /// Heading in radians, counter-clockwise from +X.
    pub yaw: f64,
}

impl Pose2 {
    /// A pose at `(x, y)` facing `yaw`.
    pub fn new(x: f64, y: f64, yaw: f64) -> Self {
        Self { x, y, yaw }
    }

    /// The position as a point.
    pub fn position(&self) -> Point2<f64> {
        Point2::new(self.x, self.y)
    }

    /// Unit vector the agent faces.
    pub fn forward(&self) -> Vector2<f64> {
        Vector2::new(self.yaw.cos(), self.yaw.sin())
    }
}

/// Wraps an angle to (-π, π].
pub fn wrap_angle(a: f64) -> f64 {
    let tau = std::f64::consts::TAU;
    let mut r = a.rem_euclid(tau);
    if r > std::f64::consts::PI {
        r -= tau;
    }
    r
}

/// Patch `(row, col)` bounds of an image split into `n × n` patches (a level of the patch
/// pyramid, or a dataset crop): `(r0, r1, c0, c1)`, the pixel
/// rows `[r0, r1)` and columns `[c0, c1)`.
pub fn patch_bounds(
    width: usize,
    height: usize,
    n: usize,
    row: usize,
    col: usize,
) -> (usize, usize, usize, usize) {
    (
        row * height / n,
        (row + 1) * height / n,
        col * width / n,
        (col + 1) * width / n,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrap_angle_maps_into_half_open_interval() {
        use std::f64::consts::PI;
        assert!((wrap_angle(3.0 * PI) - PI).abs() < 1e-12);
        assert!((wrap_angle(-PI / 2.0) + PI / 2.0).abs() < 1e-12);
        assert!((wrap_angle(2.0 * PI)).abs() < 1e-12);
    }
}
