//! Confirming a detection before STOP.
//!
//! A zero-shot detector fires on single frames, and one false frame used to end the episode:
//! on `val`, most failures of every method were a STOP at something the detector took for the
//! target once. Here the agent keeps the evidence for its current target: a *hit* is a later
//! frame whose detection lands on the same place again, a *miss* is a frame that shows the
//! place in plain view (close enough, near the middle of the image, not hidden behind a nearer
//! surface) without detecting it there. The agent stops only on a confirmed target and drops
//! a refuted one, remembering the place so that the same false detection does not lure it back.

use nalgebra::{Point2, Point3};

use gamap_task::observation::Observation;

/// A new detection within this distance of a target point counts as the same target, metres.
pub const SAME_TARGET_M: f64 = 0.75;
/// Frames closer than this do not count misses: the camera's vertical field of view no longer
/// covers a low object (a toilet seat at 0.8 m is below the image), metres.
pub const MISS_MIN_RANGE_M: f64 = 1.2;
/// Frames farther than this do not count misses: the patch pyramid's cells are too coarse to
/// be expected to single the target out, metres.
pub const MISS_MAX_RANGE_M: f64 = 3.0;
/// A place counts as in plain view when its bearing is within this fraction of the half field
/// of view (the border patches mix the target with its surroundings).
pub const CENTRAL_FOV_FRACTION: f64 = 0.6;
/// The place counts as hidden when the depth along its image column stops this much short of
/// it, metres.
pub const OCCLUSION_MARGIN_M: f64 = 0.5;
/// Detections within this distance of a rejected place are ignored, metres.
pub const REJECTED_RADIUS_M: f64 = 1.0;

/// Hits and misses of the current target.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Evidence {
    /// Frames whose detection landed on the target (the first detection included).
    pub hits: usize,
    /// Frames that showed the target in plain view without detecting it.
    pub misses: usize,
}

impl Evidence {
    /// Evidence of a target just detected for the first time: a hit if the detection was
    /// strong (at the confirmation threshold), none if it was only a candidate.
    pub fn first_detection(strong: bool) -> Self {
        Self {
            hits: usize::from(strong),
            misses: 0,
        }
    }

    /// Adds one frame: `frame_points` are the floor points of its strong detection (empty when
    /// nothing passed the confirmation threshold), `target` the target's points so far (not
    /// including this frame's).
    pub fn observe(
        &mut self,
        observation: &Observation,
        frame_points: &[Point2<f64>],
        target: &[Point2<f64>],
    ) {
        let hit = frame_points
            .iter()
            .any(|p| target.iter().any(|t| (p - t).norm() <= SAME_TARGET_M));
        if hit {
            self.hits += 1;
        } else if nearest(target, observation.pose.position())
            .is_some_and(|t| in_plain_view(observation, t))
        {
            self.misses += 1;
        }
    }

    /// Enough misses to drop the target: at least three, and twice the hits.
    pub fn refuted(&self) -> bool {
        self.misses >= 3 && self.misses >= 2 * self.hits
    }

    /// Enough to STOP at the target: a hit, more hits than misses, and a second hit whenever
    /// any frame contradicted the first.
    pub fn confirmed(&self) -> bool {
        self.hits >= 1 && self.hits > self.misses && (self.hits >= 2 || self.misses == 0)
    }
}

/// The point of `points` nearest to `from`.
pub fn nearest(points: &[Point2<f64>], from: Point2<f64>) -> Option<Point2<f64>> {
    points
        .iter()
        .copied()
        .min_by(|a, b| (a - from).norm().total_cmp(&(b - from).norm()))
}

/// Whether the floor-plane place `p` is in plain view of this frame: between
/// [`MISS_MIN_RANGE_M`] and [`MISS_MAX_RANGE_M`] away, within [`CENTRAL_FOV_FRACTION`] of the
/// half field of view, and not hidden (the depth along its image column reaches it, within
/// [`OCCLUSION_MARGIN_M`]).
fn in_plain_view(observation: &Observation, p: Point2<f64>) -> bool {
    let range = (p - observation.pose.position()).norm();
    if !(MISS_MIN_RANGE_M..=MISS_MAX_RANGE_M).contains(&range) {
        return false;
    }
    let k = &observation.intrinsics;
    let camera = observation.world_from_camera.translation.vector;
    let in_camera = observation
        .world_from_camera
        .inverse_transform_point(&Point3::new(p.x, p.y, camera.z));
    let Some((u, _)) = k.project(&in_camera) else {
        return false;
    };
    let bearing = ((u - k.cx) / k.fx).atan().abs();
    if bearing > CENTRAL_FOV_FRACTION * k.hfov() / 2.0 {
        return false;
    }
    let (w, h) = (k.width as usize, k.height as usize);
    let col = (u.round().max(0.0) as usize).min(w.saturating_sub(1));
    // The object may stand anywhere in the column's lower three quarters (the top is ceiling).
    let farthest = (h / 4..h)
        .filter_map(|v| observation.measured_depth(v * w + col))
        .filter(|d| d.is_finite() && *d > 0.0)
        .fold(0f32, f32::max);
    f64::from(farthest) >= in_camera.z - OCCLUSION_MARGIN_M
}

#[cfg(test)]
mod tests {
    use super::*;
    use gamap_task::geometry::{Intrinsics, Pose2, camera_from_agent};

    /// A frame at the origin facing +x with the same depth everywhere.
    fn frame(depth: f32) -> Observation {
        let k = Intrinsics::habitat_default();
        let pose = Pose2::new(0.0, 0.0, 0.0);
        Observation {
            step: 0,
            rgb: vec![0; (k.width * k.height * 3) as usize],
            depth: vec![depth; (k.width * k.height) as usize],
            depth_clip: None,
            intrinsics: k,
            pose,
            world_from_camera: camera_from_agent(&pose, 0.88, 0.0),
        }
    }

    #[test]
    fn a_place_ahead_in_range_is_in_plain_view_and_one_behind_a_wall_is_not() {
        let open = frame(10.0);
        assert!(in_plain_view(&open, Point2::new(2.0, 0.0)));
        // A wall 1 m ahead hides a place 2 m ahead, but not one 1.3 m ahead (margin 0.5 m).
        let wall = frame(1.0);
        assert!(!in_plain_view(&wall, Point2::new(2.0, 0.0)));
        assert!(in_plain_view(&wall, Point2::new(1.3, 0.0)));
    }

    #[test]
    fn places_too_close_too_far_behind_or_off_centre_are_not_in_plain_view() {
        let open = frame(10.0);
        assert!(!in_plain_view(&open, Point2::new(1.0, 0.0)), "too close");
        assert!(!in_plain_view(&open, Point2::new(3.5, 0.0)), "too far");
        assert!(!in_plain_view(&open, Point2::new(-2.0, 0.0)), "behind");
        // HFOV 79°: the central 60 % of the half angle is 23.7°. 20° is in, 30° is out.
        let at = |deg: f64| Point2::new(2.0 * deg.to_radians().cos(), 2.0 * deg.to_radians().sin());
        assert!(in_plain_view(&open, at(20.0)));
        assert!(in_plain_view(&open, at(-20.0)));
        assert!(!in_plain_view(&open, at(30.0)));
        assert!(!in_plain_view(&open, at(-30.0)));
    }

    #[test]
    fn hits_and_misses_follow_the_frames() {
        let open = frame(10.0);
        let target = [Point2::new(2.0, 0.0)];
        let candidate = Evidence::first_detection(false);
        assert!(!candidate.confirmed(), "a candidate needs a strong frame");
        let mut e = Evidence::first_detection(true);
        assert!(e.confirmed(), "one strong detection and nothing against it");
        // A frame showing the place without a detection there is a miss, even with a
        // detection elsewhere.
        e.observe(&open, &[Point2::new(2.0, 1.5)], &target);
        assert_eq!(e, Evidence { hits: 1, misses: 1 });
        assert!(!e.confirmed());
        // A detection 0.5 m from the target point is a hit.
        e.observe(&open, &[Point2::new(2.3, 0.4)], &target);
        assert_eq!(e, Evidence { hits: 2, misses: 1 });
        assert!(e.confirmed());
        // A frame that cannot see the place changes nothing.
        e.observe(&frame(0.5), &[], &target);
        assert_eq!(e, Evidence { hits: 2, misses: 1 });
    }

    #[test]
    fn a_target_is_refuted_by_three_misses_and_twice_its_hits() {
        let e = |hits, misses| Evidence { hits, misses };
        assert!(!e(1, 2).refuted());
        assert!(e(1, 3).refuted());
        assert!(!e(2, 3).refuted());
        assert!(e(2, 4).refuted());
        assert!(!e(2, 2).confirmed());
        assert!(e(3, 2).confirmed());
    }
}
