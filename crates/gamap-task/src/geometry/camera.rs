//! Pinhole intrinsics and the agent-mounted camera's extrinsics.

use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use super::Pose2;

/// Pinhole intrinsics. Integer pixel coordinates are pixel centres (see the module docs).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Intrinsics {
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Focal length along x, pixels.
    pub fx: f64,
    /// Focal length along y, pixels.
    pub fy: f64,
    /// Principal point x, pixels.
    pub cx: f64,
    /// Principal point y, pixels.
    pub cy: f64,
}

impl Intrinsics {
    /// Square-pixel intrinsics from a horizontal field of view in radians, principal point
    /// at the image centre (Habitat's camera model).
    pub fn from_hfov(width: u32, height: u32, hfov: f64) -> Self {
        let fx = f64::from(width) / 2.0 / (hfov / 2.0).tan();
        Self {
            width,
            height,
            fx,
            fy: fx,
            cx: (f64::from(width) - 1.0) / 2.0,
            cy: (f64::from(height) - 1.0) / 2.0,
        }
    }

    /// Habitat ObjectNav's camera: 640×480, HFOV 79°.
    pub fn habitat_default() -> Self {
        Self::from_hfov(640, 480, 79f64.to_radians())
    }

    /// The matrix K.
    pub fn matrix(&self) -> Matrix3<f64> {
        Matrix3::new(self.fx, 0.0, self.cx, 0.0, self.fy, self.cy, 0.0, 0.0, 1.0)
    }

    /// Horizontal field of view in radians.
    pub fn hfov(&self) -> f64 {
        2.0 * (f64::from(self.width) / 2.0 / self.fx).atan()
    }

    /// Camera-frame point of pixel `(u, v)` at z-depth `depth`: `depth · K⁻¹ [u, v, 1]ᵀ`.
    ///
    /// ```
    /// use gamap_task::geometry::Intrinsics;
    /// let k = Intrinsics::habitat_default(); // 640×480, HFOV 79°
    /// // The principal point looks straight ahead; z-depth is kept as is.
    /// let p = k.backproject(319.5, 239.5, 2.0);
    /// assert_eq!((p.x, p.y, p.z), (0.0, 0.0, 2.0));
    /// // The right image edge at 2 m is 2·tan(39.5°) to the right (pixel 639.5 is the edge).
    /// let edge = k.backproject(639.5, 239.5, 2.0);
    /// assert!((edge.x - 2.0 * 39.5f64.to_radians().tan()).abs() < 1e-9);
    /// ```
    pub fn backproject(&self, u: f64, v: f64, depth: f64) -> Point3<f64> {
        Point3::new(
            (u - self.cx) / self.fx * depth,
            (v - self.cy) / self.fy * depth,
            depth,
        )
    }

    /// Pixel coordinates of a camera-frame point in front of the camera, or `None` behind it.
    pub fn project(&self, p: &Point3<f64>) -> Option<(f64, f64)> {
        if p.z <= 0.0 {
            return None;
        }
        Some((self.fx * p.x / p.z + self.cx, self.fy * p.y / p.z + self.cy))
    }
}

/// World-from-camera transform of a camera mounted `height` metres above the floor on an agent
/// at `pose`, looking along the agent's heading, tilted by `pitch` radians (positive looks up).
pub fn camera_from_agent(pose: &Pose2, height: f64, pitch: f64) -> Isometry3<f64> {
    let (s, c) = pose.yaw.sin_cos();
    // Level camera axes in world coordinates: x right, y down, z forward.
    let right = Vector3::new(s, -c, 0.0);
    let down = Vector3::new(0.0, 0.0, -1.0);
    let forward = Vector3::new(c, s, 0.0);
    let level = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[right, down, forward]));
    // Pitch up: rotating +z about +x by +pitch gives (0, -sin, cos), i.e. up since y points down.
    let tilt = Rotation3::from_axis_angle(&Vector3::x_axis(), pitch);
    let rotation = UnitQuaternion::from_rotation_matrix(&(level * tilt));
    Isometry3::from_parts(Translation3::new(pose.x, pose.y, height), rotation)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn habitat_intrinsics_match_hand_computation() {
        let k = Intrinsics::habitat_default();
        // fx = 320 / tan(39.5°) = 388.19...
        assert!((k.fx - 320.0 / 39.5f64.to_radians().tan()).abs() < 1e-9);
        assert!((k.fx - 388.19).abs() < 0.01);
        assert_eq!((k.cx, k.cy), (319.5, 239.5));
        assert!((k.hfov().to_degrees() - 79.0).abs() < 1e-9);
    }

    #[test]
    fn project_inverts_backproject() {
        let k = Intrinsics::habitat_default();
        let p = k.backproject(100.0, 50.0, 2.5);
        let (u, v) = k.project(&p).unwrap();
        assert!((u - 100.0).abs() < 1e-9 && (v - 50.0).abs() < 1e-9);
    }

    #[test]
    fn camera_looks_along_heading_from_its_height() {
        let pose = Pose2::new(1.0, 2.0, std::f64::consts::FRAC_PI_2);
        let t = camera_from_agent(&pose, 0.88, 0.0);
        // A point 3 m in front of the camera lands 3 m along +Y in the world.
        let w = t * Point3::new(0.0, 0.0, 3.0);
        assert!((w - Point3::new(1.0, 5.0, 0.88)).norm() < 1e-12);
        // Camera +x (right) is world +X when facing +Y.
        let r = t * Point3::new(1.0, 0.0, 0.0);
        assert!((r - Point3::new(2.0, 2.0, 0.88)).norm() < 1e-12);
        // Pitching up raises a forward point.
        let up = camera_from_agent(&pose, 0.88, 0.3) * Point3::new(0.0, 0.0, 1.0);
        assert!((up.z - (0.88 + 0.3f64.sin())).abs() < 1e-12, "{up}");
    }
}
