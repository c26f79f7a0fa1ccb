//! Habitat ObjectNav metrics, with Habitat's exact definitions.
//!
//! - DistanceToGoal: geodesic distance from the agent to the nearest view point of any goal
//!   instance of the target category (computed by the simulator's privileged ground truth).
//! - Success: the agent called STOP and DistanceToGoal < `success_distance` (0.1 m).
//! - SPL = S · d0 / max(d0, p): d0 = DistanceToGoal at the start, p = summed Euclidean length of
//!   the path actually travelled.
//! - SoftSPL = max(0, 1 − d_T / d0) · d0 / max(d0, p).
//! - DTS (distance to success) = max(d_T − success_distance, 0), d_T = final DistanceToGoal.

use nalgebra::Point3;
use serde::{Deserialize, Serialize};

/// Habitat's success radius for ObjectNav, metres.
pub const SUCCESS_DISTANCE: f64 = 0.1;

/// SPL for one episode.
pub fn spl(success: bool, start_distance: f64, path_length: f64) -> f64 {
    if !success {
        return 0.0;
    }
    let denom = start_distance.max(path_length);
    if denom <= 0.0 {
        1.0
    } else {
        start_distance / denom
    }
}

/// Soft SPL for one episode (success replaced by progress toward the goal).
pub fn soft_spl(start_distance: f64, final_distance: f64, path_length: f64) -> f64 {
    if start_distance <= 0.0 {
        return 1.0;
    }
    let progress = (1.0 - final_distance / start_distance).max(0.0);
    progress * start_distance / start_distance.max(path_length)
}

/// Distance to success for one episode.
fn distance_to_success(final_distance: f64, success_distance: f64) -> f64 {
    (final_distance - success_distance).max(0.0)
}

/// The outcome of one episode. Its fields, in this order, are the metrics of a result record
/// (`eval::results::EpisodeRecord` flattens it), so the order is that of `episodes.jsonl`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpisodeMetrics {
    /// Actions taken (STOP included).
    pub steps: usize,
    /// Length of the travelled path, metres.
    pub path_length: f64,
    /// STOP called within the success distance.
    pub success: bool,
    /// Success weighted by path length.
    pub spl: f64,
    /// Progress weighted by path length.
    pub soft_spl: f64,
    /// Distance to success at the end, metres.
    pub dts: f64,
    /// DistanceToGoal at the start, metres.
    pub start_distance: f64,
    /// DistanceToGoal at the end, metres.
    pub final_distance: f64,
    /// Whether the agent called STOP (rather than running out of steps).
    pub called_stop: bool,
}

/// Accumulates an episode's path and produces its metrics.
#[derive(Clone, Debug)]
pub struct MetricTracker {
    start_distance: f64,
    last_position: Point3<f64>,
    last_distance: f64,
    path_length: f64,
    steps: usize,
    success_distance: f64,
}

impl MetricTracker {
    /// Starts tracking at `start` where DistanceToGoal is `start_distance`. Positions are the
    /// agent's on its floor, in 3D: the path length is summed in 3D as habitat-lab's `SPL`
    /// measure does (`nav.py`: the 3D distance between successive agent positions), which on a flat floor is the
    /// floor-plane length to the bit.
    pub fn new(start: Point3<f64>, start_distance: f64, success_distance: f64) -> Self {
        Self {
            start_distance,
            last_position: start,
            last_distance: start_distance,
            path_length: 0.0,
            steps: 0,
            success_distance,
        }
    }

    /// Records one action that left the agent at `position`, where DistanceToGoal is `distance`.
    pub fn step(&mut self, position: Point3<f64>, distance: f64) {
        self.path_length += (position - self.last_position).norm();
        self.last_position = position;
        self.last_distance = distance;
        self.steps += 1;
    }

    /// Path length so far.
    pub fn path_length(&self) -> f64 {
        self.path_length
    }

    /// The metrics when the episode ends, by STOP (`called_stop`) or by the step limit.
    pub fn finish(&self, called_stop: bool) -> EpisodeMetrics {
        let success = called_stop && self.last_distance < self.success_distance;
        EpisodeMetrics {
            success,
            spl: spl(success, self.start_distance, self.path_length),
            soft_spl: soft_spl(self.start_distance, self.last_distance, self.path_length),
            dts: distance_to_success(self.last_distance, self.success_distance),
            start_distance: self.start_distance,
            final_distance: self.last_distance,
            path_length: self.path_length,
            steps: self.steps,
            called_stop,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spl_hand_cases() {
        // Shortest 4 m, walked 5 m, success: 4/5.
        assert_eq!(spl(true, 4.0, 5.0), 0.8);
        // Walked less than the geodesic (can happen with a goal region): capped at 1.
        assert_eq!(spl(true, 4.0, 3.9), 1.0);
        assert_eq!(spl(false, 4.0, 4.0), 0.0);
        assert_eq!(soft_spl(4.0, 1.0, 8.0), 0.75 * 0.5);
        assert_eq!(soft_spl(4.0, 6.0, 8.0), 0.0);
        assert!((distance_to_success(0.35, 0.1) - 0.25).abs() < 1e-12);
        assert_eq!(distance_to_success(0.05, 0.1), 0.0);
    }

    #[test]
    fn tracker_follows_habitat_definitions() {
        // Start 2 m from the goal region; go 3 forward steps of 0.25 m, turn (no motion),
        // then STOP 0.05 m from a view point.
        let mut t = MetricTracker::new(Point3::new(0.0, 0.0, 0.0), 2.0, SUCCESS_DISTANCE);
        t.step(Point3::new(0.25, 0.0, 0.0), 1.75);
        t.step(Point3::new(0.5, 0.0, 0.0), 1.5);
        t.step(Point3::new(0.5, 0.0, 0.0), 1.5);
        t.step(Point3::new(0.5, 0.25, 0.0), 0.05);
        t.step(Point3::new(0.5, 0.25, 0.0), 0.05); // STOP
        let m = t.finish(true);
        assert!(m.success);
        assert_eq!(m.steps, 5);
        assert!((m.path_length - 0.75).abs() < 1e-12);
        // d0 = 2 > p = 0.75, so SPL = 1.
        assert_eq!(m.spl, 1.0);
        assert_eq!(m.dts, 0.0);
        // The same end without STOP fails.
        assert!(!t.finish(false).success);
        // STOP at 0.1 m exactly is not a success (strict inequality).
        let mut far = MetricTracker::new(Point3::new(0.0, 0.0, 0.0), 1.0, SUCCESS_DISTANCE);
        far.step(Point3::new(3.0, 4.0, 0.0), 0.1);
        let m = far.finish(true);
        assert!(!m.success && m.spl == 0.0);
        assert!((m.path_length - 5.0).abs() < 1e-12);
    }

    #[test]
    fn the_path_length_is_three_dimensional_and_flat_floors_keep_the_plane_length_exactly() {
        // Up a 1-in-2 ramp: 2 m across and 1 m up is sqrt(5) m walked.
        let mut ramp = MetricTracker::new(Point3::new(0.0, 0.0, 0.0), 3.0, SUCCESS_DISTANCE);
        ramp.step(Point3::new(1.0, 0.0, 0.5), 2.0);
        ramp.step(Point3::new(2.0, 0.0, 1.0), 1.0);
        assert!((ramp.path_length() - 5f64.sqrt()).abs() < 1e-12);
        // On a floor at z = 0 the sum is the floor-plane one, bit for bit (the committed
        // results of the built-in houses keep their SPL).
        let mut flat = MetricTracker::new(Point3::new(0.1, 0.2, 0.0), 3.0, SUCCESS_DISTANCE);
        let mut plane = 0.0;
        let mut last = nalgebra::Point2::new(0.1, 0.2);
        for k in 1..20 {
            let p =
                nalgebra::Point2::new(0.1 + 0.25 * f64::from(k).cos(), 0.2 + 0.3 * f64::from(k));
            plane += (p - last).norm();
            last = p;
            flat.step(Point3::new(p.x, p.y, 0.0), 1.0);
        }
        assert_eq!(flat.path_length().to_bits(), plane.to_bits());
    }
}
