//! Back-projection of a z-depth image into world points.
//!
//! A pixel `(u, v)` (integer coordinates are pixel centres) with z-depth `D` becomes the camera
//! point `X = D · K⁻¹ [u, v, 1]ᵀ` and the world point `world_from_camera · X`. Pixels whose depth
//! is zero, NaN, infinite, negative or outside the accepted `[min, max]` range are skipped; every
//! kept point remembers its source pixel index `v · width + u`, so per-pixel data (attribute
//! scores, colours) can ride along.

use nalgebra::{Isometry3, Point3};
use serde::{Deserialize, Serialize};

use super::Intrinsics;
use crate::task::embodiment::DepthClip;

/// Which depth values count as measurements, and which pixels to sample.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ProjectionParams {
    /// Smallest accepted z-depth in metres (inclusive). Habitat's sensor minimum is 0.5 m.
    pub min_depth: f64,
    /// Largest accepted z-depth in metres (inclusive). Habitat's sensor maximum is 5.0 m.
    pub max_depth: f64,
    /// Sample every `stride`-th column of every `stride`-th row (1 = every pixel; 0 acts as 1).
    pub stride: usize,
}

impl Default for ProjectionParams {
    fn default() -> Self {
        Self {
            min_depth: 0.5,
            max_depth: 5.0,
            stride: 1,
        }
    }
}

impl ProjectionParams {
    /// The stride actually used (at least 1).
    pub fn effective_stride(&self) -> usize {
        self.stride.max(1)
    }

    /// Sorts one depth value into valid or the reason it is not.
    pub fn classify(&self, d: f32) -> DepthClass {
        self.classify_clipped(d, None)
    }

    /// [`ProjectionParams::classify`] for a sensor that clips to `clip` (habitat's
    /// convention): readings at its bounds are not surfaces.
    pub fn classify_clipped(&self, d: f32, clip: Option<DepthClip>) -> DepthClass {
        if let Some(c) = clip
            && d.is_finite()
            && d > 0.0
        {
            if d >= c.far {
                return DepthClass::Far;
            }
            if d <= c.near {
                return DepthClass::NearClipped;
            }
        }
        if d.is_nan() {
            DepthClass::Nan
        } else if d.is_infinite() {
            DepthClass::Infinite
        } else if d == 0.0 {
            DepthClass::Zero
        } else if d < 0.0 {
            DepthClass::Negative
        } else if f64::from(d) < self.min_depth || f64::from(d) > self.max_depth {
            DepthClass::OutOfRange
        } else {
            DepthClass::Valid
        }
    }
}

/// Why a depth value was kept or skipped.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DepthClass {
    /// A usable measurement.
    Valid,
    /// Exactly zero: the sensor's "no measurement" value.
    Zero,
    /// Not a number (a renderer or driver fault).
    Nan,
    /// Plus or minus infinity.
    Infinite,
    /// Below zero (never a real z-depth).
    Negative,
    /// Finite and positive but outside `[min_depth, max_depth]`.
    OutOfRange,
    /// A clipping sensor's far bound: no surface nearer than it on this ray.
    Far,
    /// A clipping sensor's near bound: a surface nearer than it, or no return.
    NearClipped,
}

/// How many sampled pixels were valid, and why the others were not.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct DepthStats {
    /// Pixels examined (all pixels at stride 1).
    pub sampled: usize,
    /// Pixels that produced a point.
    pub valid: usize,
    /// Pixels with depth exactly 0.
    pub zero: usize,
    /// Pixels with NaN depth.
    pub nan: usize,
    /// Pixels with infinite depth.
    pub infinite: usize,
    /// Pixels with negative depth.
    pub negative: usize,
    /// Pixels outside the accepted range.
    pub out_of_range: usize,
    /// Pixels at a clipping sensor's far bound.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub far: usize,
    /// Pixels at a clipping sensor's near bound.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub near_clipped: usize,
}

fn is_zero(n: &usize) -> bool {
    *n == 0
}

impl DepthStats {
    /// Counts one classified pixel.
    pub fn record(&mut self, class: DepthClass) {
        self.sampled += 1;
        match class {
            DepthClass::Valid => self.valid += 1,
            DepthClass::Zero => self.zero += 1,
            DepthClass::Nan => self.nan += 1,
            DepthClass::Infinite => self.infinite += 1,
            DepthClass::Negative => self.negative += 1,
            DepthClass::OutOfRange => self.out_of_range += 1,
            DepthClass::Far => self.far += 1,
            DepthClass::NearClipped => self.near_clipped += 1,
        }
    }

    /// Pixels that produced no point.
    pub fn invalid(&self) -> usize {
        self.sampled - self.valid
    }

    /// Fails when the frame is unusable because of a fault rather than the scene: every sampled
    /// pixel is NaN or infinite. Zero or out-of-range frames are legitimate (a wall closer than
    /// the sensor minimum, open space) and pass.
    pub fn check_usable(&self) -> Result<(), ProjectionError> {
        if self.sampled > 0 && self.nan + self.infinite == self.sampled {
            return Err(ProjectionError::NonFiniteFrame {
                nan: self.nan,
                infinite: self.infinite,
            });
        }
        Ok(())
    }
}

/// Why a depth image could not be projected.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ProjectionError {
    /// The depth buffer does not match the intrinsics' image size.
    #[error(
        "depth image has {got} values but the intrinsics describe {width}x{height} = {expected}; pass the depth image that belongs to these intrinsics"
    )]
    DepthSize {
        /// Values in the depth buffer.
        got: usize,
        /// `width · height`.
        expected: usize,
        /// Intrinsics width.
        width: u32,
        /// Intrinsics height.
        height: u32,
    },
    /// Every sampled depth value is NaN or infinite.
    #[error(
        "every depth pixel is non-finite ({nan} NaN, {infinite} infinite): the depth sensor or renderer produced no measurements; check the depth output before mapping"
    )]
    NonFiniteFrame {
        /// NaN pixels.
        nan: usize,
        /// Infinite pixels.
        infinite: usize,
    },
}

/// Back-projected points, each with the index of the pixel it came from.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PointCloud {
    /// World points (f32 keeps the set compact; map cells are centimetres wide).
    pub points: Vec<Point3<f32>>,
    /// `pixels[i] = v · width + u` of `points[i]`.
    pub pixels: Vec<u32>,
    /// Validity counts over the sampled pixels.
    pub stats: DepthStats,
}

fn check_size(depth: &[f32], k: &Intrinsics) -> Result<(), ProjectionError> {
    let expected = k.width as usize * k.height as usize;
    if depth.len() != expected {
        return Err(ProjectionError::DepthSize {
            got: depth.len(),
            expected,
            width: k.width,
            height: k.height,
        });
    }
    Ok(())
}

/// Counts valid and invalid depth pixels (by reason) without projecting anything.
pub fn depth_stats(
    depth: &[f32],
    intrinsics: &Intrinsics,
    params: &ProjectionParams,
) -> Result<DepthStats, ProjectionError> {
    check_size(depth, intrinsics)?;
    let (w, h) = (intrinsics.width as usize, intrinsics.height as usize);
    let s = params.effective_stride();
    let mut stats = DepthStats::default();
    for v in (0..h).step_by(s) {
        for u in (0..w).step_by(s) {
            stats.record(params.classify(depth[v * w + u]));
        }
    }
    Ok(stats)
}

/// Calls `f(pixel_index, u, v, world_point)` for every valid sampled pixel, row by row, and
/// returns the validity counts. Allocates nothing, so the mapper can fuse its updates into this
/// single pass.
pub fn for_each_point(
    depth: &[f32],
    intrinsics: &Intrinsics,
    world_from_camera: &Isometry3<f64>,
    params: &ProjectionParams,
    f: impl FnMut(usize, usize, usize, Point3<f64>),
) -> Result<DepthStats, ProjectionError> {
    for_each_sample(
        depth,
        intrinsics,
        world_from_camera,
        params,
        None,
        f,
        |_, _, _, _| {},
    )
}

/// [`for_each_point`] for a sensor that may clip (`clip`, from the observation): also calls
/// `far(pixel_index, u, v, world_point)` for every pixel at the far bound, with the point at
/// that bound along the pixel's ray (the nearest a surface can be there).
pub fn for_each_sample(
    depth: &[f32],
    intrinsics: &Intrinsics,
    world_from_camera: &Isometry3<f64>,
    params: &ProjectionParams,
    clip: Option<DepthClip>,
    mut f: impl FnMut(usize, usize, usize, Point3<f64>),
    mut far: impl FnMut(usize, usize, usize, Point3<f64>),
) -> Result<DepthStats, ProjectionError> {
    check_size(depth, intrinsics)?;
    let k = intrinsics;
    let (w, h) = (k.width as usize, k.height as usize);
    let s = params.effective_stride();
    // world = t + D · (a_u · Rx + b_v · Ry + Rz), with a_u = (u − cx)/fx and b_v = (v − cy)/fy:
    // the same as world_from_camera · (D · K⁻¹ [u, v, 1]ᵀ), hoisting the row term out of the loop.
    let rot = world_from_camera.rotation.to_rotation_matrix();
    let m = rot.matrix();
    let rx = m.column(0).into_owned();
    let ry = m.column(1).into_owned();
    let rz = m.column(2).into_owned();
    let t = world_from_camera.translation.vector;
    let (mut lo, mut hi) = (params.min_depth, params.max_depth);
    let (mut lo_strict, mut hi_strict) = (false, false);
    if let Some(c) = clip {
        // Readings at a clip bound are not surfaces: the fast path below must reject them too.
        if f64::from(c.near) >= lo {
            (lo, lo_strict) = (f64::from(c.near), true);
        }
        if f64::from(c.far) <= hi {
            (hi, hi_strict) = (f64::from(c.far), true);
        }
    }
    let mut stats = DepthStats::default();
    for v in (0..h).step_by(s) {
        let b = (v as f64 - k.cy) / k.fy;
        let row_dir = ry * b + rz;
        for u in (0..w).step_by(s) {
            let i = v * w + u;
            let d = depth[i];
            let df = f64::from(d);
            // Fast path for the common case; the same test as `classify_clipped` returning
            // Valid.
            let inside = d > 0.0
                && d.is_finite()
                && (if lo_strict { df > lo } else { df >= lo })
                && (if hi_strict { df < hi } else { df <= hi });
            if !inside {
                let class = params.classify_clipped(d, clip);
                stats.record(class);
                if class == DepthClass::Far {
                    let a = (u as f64 - k.cx) / k.fx;
                    let p = t + (row_dir + rx * a) * df;
                    far(i, u, v, Point3::from(p));
                }
                continue;
            }
            stats.valid += 1;
            let a = (u as f64 - k.cx) / k.fx;
            let p = t + (row_dir + rx * a) * df;
            f(i, u, v, Point3::from(p));
        }
    }
    // `record` counted only the invalid pixels.
    stats.sampled = h.div_ceil(s) * w.div_ceil(s);
    Ok(stats)
}

/// Back-projects a depth image into a world point cloud, keeping each point's pixel index.
pub fn backproject_depth(
    depth: &[f32],
    intrinsics: &Intrinsics,
    world_from_camera: &Isometry3<f64>,
    params: &ProjectionParams,
) -> Result<PointCloud, ProjectionError> {
    let mut cloud = PointCloud::default();
    let stats = for_each_point(
        depth,
        intrinsics,
        world_from_camera,
        params,
        |i, _, _, p| {
            cloud.points.push(p.cast::<f32>());
            cloud.pixels.push(i as u32);
        },
    )?;
    cloud.stats = stats;
    Ok(cloud)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{Pose2, camera_from_agent};

    fn small() -> Intrinsics {
        Intrinsics::from_hfov(8, 6, 90f64.to_radians())
    }

    #[test]
    fn invalid_depth_values_are_skipped_and_counted_by_reason() {
        let k = small();
        let mut depth = vec![0.0f32; 48];
        depth[1] = f32::NAN;
        depth[2] = f32::INFINITY;
        depth[3] = f32::NEG_INFINITY;
        depth[4] = -1.0;
        depth[5] = 0.3; // below 0.5
        depth[6] = 6.0; // above 5.0
        depth[7] = 5.0; // max is inclusive
        depth[20] = 0.5; // min is inclusive
        depth[21] = 2.0;
        let wfc = Isometry3::identity();
        let cloud = backproject_depth(&depth, &k, &wfc, &ProjectionParams::default()).unwrap();
        assert_eq!(cloud.pixels, vec![7, 20, 21]);
        let s = cloud.stats;
        assert_eq!(
            (
                s.sampled,
                s.valid,
                s.nan,
                s.infinite,
                s.negative,
                s.out_of_range
            ),
            (48, 3, 1, 2, 1, 2)
        );
        assert_eq!(s.zero, 48 - 9);
        assert_eq!(s.invalid(), 45);
        assert_eq!(
            depth_stats(&depth, &k, &ProjectionParams::default()).unwrap(),
            s
        );
        assert!(s.check_usable().is_ok());
    }

    #[test]
    fn points_follow_k_inverse_and_the_camera_pose() {
        // Pixel (7, 0) of an 8×6 90° camera: cx = 3.5, fx = 4, cy = 2.5, fy = 4.
        let k = small();
        assert!((k.fx - 4.0).abs() < 1e-12);
        let mut depth = vec![0.0f32; 48];
        depth[7] = 2.0;
        // Camera at (1, 2, 0.88) facing +Y: camera x → world +X, camera y → world −Z.
        let wfc = camera_from_agent(
            &Pose2::new(1.0, 2.0, std::f64::consts::FRAC_PI_2),
            0.88,
            0.0,
        );
        let cloud = backproject_depth(&depth, &k, &wfc, &ProjectionParams::default()).unwrap();
        assert_eq!(cloud.pixels, vec![7]);
        // X_cam = 2 · ((7 − 3.5)/4, (0 − 2.5)/4, 1) = (1.75, −1.25, 2).
        let p = cloud.points[0];
        let expected = Point3::new(1.0 + 1.75, 2.0 + 2.0, 0.88 + 1.25);
        assert!((p.cast::<f64>() - expected).norm() < 1e-5, "{p}");
    }

    #[test]
    fn stride_samples_every_nth_row_and_column() {
        let k = small();
        let depth = vec![1.0f32; 48];
        let p = ProjectionParams {
            stride: 3,
            ..Default::default()
        };
        let cloud = backproject_depth(&depth, &k, &Isometry3::identity(), &p).unwrap();
        // rows 0, 3; columns 0, 3, 6.
        assert_eq!(cloud.pixels, vec![0, 3, 6, 24, 27, 30]);
    }

    #[test]
    fn wrong_size_and_all_nan_frames_give_errors() {
        let k = small();
        let p = ProjectionParams::default();
        let e = depth_stats(&[1.0; 47], &k, &p).unwrap_err();
        assert!(matches!(
            e,
            ProjectionError::DepthSize {
                got: 47,
                expected: 48,
                ..
            }
        ));
        let s = depth_stats(&[f32::NAN; 48], &k, &p).unwrap();
        assert_eq!(s.nan, 48);
        assert!(matches!(
            s.check_usable(),
            Err(ProjectionError::NonFiniteFrame {
                nan: 48,
                infinite: 0
            })
        ));
        // An all-zero frame is legitimate (e.g. facing a wall closer than the sensor minimum).
        assert!(
            depth_stats(&[0.0; 48], &k, &p)
                .unwrap()
                .check_usable()
                .is_ok()
        );
    }

    #[test]
    fn a_clipping_sensors_bounds_are_not_surfaces_and_the_far_bound_reaches_out() {
        // Habitat's clipped readings: 0.5 = nearer or no return, 5.0 = at least 5 m.
        let k = small();
        let mut depth = vec![2.0f32; 48];
        depth[0] = 0.5;
        depth[7] = 5.0;
        depth[8] = 4.999;
        depth[9] = 0.0; // not a habitat reading, but still no measurement
        let clip = DepthClip {
            near: 0.5,
            far: 5.0,
        };
        let p = ProjectionParams::default();
        let wfc = Isometry3::identity();
        let (mut points, mut fars) = (Vec::new(), Vec::new());
        let s = for_each_sample(
            &depth,
            &k,
            &wfc,
            &p,
            Some(clip),
            |i, _, _, _| points.push(i),
            |i, u, v, w| fars.push((i, u, v, w)),
        )
        .unwrap();
        assert_eq!(points.len(), 45);
        assert!(!points.contains(&0) && !points.contains(&7) && points.contains(&8));
        assert_eq!((s.far, s.near_clipped, s.zero, s.valid), (1, 1, 1, 45));
        // Pixel (7, 0): camera point 5 · ((7 − 3.5)/4, (0 − 2.5)/4, 1).
        let (i, u, v, w) = fars[0];
        assert_eq!((fars.len(), i, u, v), (1, 7, 7, 0));
        assert!((w - Point3::new(4.375, -3.125, 5.0)).norm() < 1e-9);
        // Without the clip, 0.5 and 5.0 are surfaces (the inclusive default range).
        let plain = for_each_point(&depth, &k, &wfc, &p, |_, _, _, _| {}).unwrap();
        assert_eq!((plain.valid, plain.far, plain.near_clipped), (47, 0, 0));
        // classify agrees with the fast path.
        assert_eq!(p.classify_clipped(5.0, Some(clip)), DepthClass::Far);
        assert_eq!(p.classify_clipped(0.5, Some(clip)), DepthClass::NearClipped);
        assert_eq!(p.classify_clipped(5.0, None), DepthClass::Valid);
    }
}
