//! Why an episode failed, decided from ground-truth facts the runner collects.
//!
//! The paper splits failures into three kinds: the detector was wrong (a missed or a false
//! detection), the agent knew where the goal was but could not get there (planning), or it never
//! saw the goal at all (exploration). [`classify`] applies this decision list, first match wins:
//!
//! | # | facts                                                     | result                   |
//! |---|-----------------------------------------------------------|--------------------------|
//! | 1 | `success`                                                 | `None`                   |
//! | 2 | `called_stop && stopped_on_false_detection`               | `Some(Detection)`        |
//! | 3 | `!target_ever_visible && stuck`                           | `Some(Planning)`         |
//! | 4 | `!target_ever_visible`                                    | `Some(Exploration)`      |
//! | 5 | `!target_ever_detected` (visible, never truly detected)   | `Some(Detection)`        |
//! | 6 | otherwise (truly detected, not reached, stuck, or stopped short) | `Some(Planning)`  |
//!
//! Row 2 comes before the visibility rows because a STOP on a false positive ends the episode
//! early: the detector, not the exploration, decided the outcome. Row 3 exists because an agent
//! pinned against an obstacle never got the chance to explore; calling that an exploration failure
//! would send the researcher to the wrong component. Once the goal was visible but never detected
//! (row 5), the missed detection is the first thing that went wrong, even if the agent later got
//! stuck. A `stopped_on_false_detection` without `called_stop` is contradictory and ignored.

use nalgebra::Point2;
use serde::{Deserialize, Serialize};

use crate::Observation;

/// Depth quantile of a detection's pixels that stands for where the agent will go: it walks
/// to the nearest detected point, and the 10th percentile ignores a few stray near pixels.
pub const NEAREST_FRACTION: f64 = 0.1;
/// A detection is on the goal when its near point is this close (horizontally) to a visible
/// goal pixel's point, metres.
pub const HIT_RADIUS_M: f64 = 0.5;

/// World XY points of the goal pixels (every `stride`-th, valid depth only).
pub fn goal_points(
    observation: &Observation,
    is_goal: impl Fn(usize) -> bool,
    stride: usize,
) -> Vec<Point2<f64>> {
    (0..observation.depth.len())
        .step_by(stride.max(1))
        .filter(|&i| is_goal(i))
        .filter_map(|i| observation.world_point(i).map(|p| p.xy()))
        .collect()
}

/// Whether a point lies within [`HIT_RADIUS_M`] of any goal point.
pub fn near_goal(point: Point2<f64>, goal_points: &[Point2<f64>]) -> bool {
    goal_points
        .iter()
        .any(|g| (g - point).norm_squared() <= HIT_RADIUS_M * HIT_RADIUS_M)
}

/// Whether a detection is on a goal object: its near point (the pixel at the
/// [`NEAREST_FRACTION`] depth quantile) lies within [`HIT_RADIUS_M`] of a visible goal pixel.
/// The agent walks to the nearest detected point and stops there, so that point decides where
/// it ends: a patch-level detection that also covers the TV stand in front of the TV, or the
/// wall behind it, is still a hit; one whose nearest part is another object is not.
pub fn detection_hits_goal(
    observation: &Observation,
    pixels: &[u32],
    is_goal: impl Fn(usize) -> bool,
) -> bool {
    let mut near: Vec<(f32, usize)> = pixels
        .iter()
        .filter_map(|&i| {
            let d = *observation.depth.get(i as usize)?;
            (d.is_finite() && d > 0.0).then_some((d, i as usize))
        })
        .collect();
    if near.is_empty() {
        return false;
    }
    let k = ((near.len() as f64 * NEAREST_FRACTION).ceil() as usize).clamp(1, near.len());
    near.select_nth_unstable_by(k - 1, |a, b| a.0.total_cmp(&b.0));
    let Some(point) = observation.world_point(near[k - 1].1).map(|p| p.xy()) else {
        return false;
    };
    near_goal(point, &goal_points(observation, is_goal, 1))
}

/// The kind of an episode failure.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FailureType {
    /// The detector missed a visible goal, or the agent stopped on a false detection.
    Detection,
    /// The goal was truly detected but the agent did not reach it (or got stuck).
    Planning,
    /// The goal was never visible to the agent.
    Exploration,
}

impl FailureType {
    /// All kinds, in table order.
    pub const ALL: [FailureType; 3] = [
        FailureType::Detection,
        FailureType::Planning,
        FailureType::Exploration,
    ];

    /// The snake_case name used in files.
    pub fn name(self) -> &'static str {
        match self {
            FailureType::Detection => "detection",
            FailureType::Planning => "planning",
            FailureType::Exploration => "exploration",
        }
    }
}

impl std::fmt::Display for FailureType {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Ground-truth facts about a finished episode, collected by the runner.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct EpisodeFacts {
    /// Habitat success (STOP within the success distance).
    pub success: bool,
    /// The agent called STOP (rather than running out of steps).
    pub called_stop: bool,
    /// Ground truth: at some step, pixels of a goal instance were in view with valid depth.
    pub target_ever_visible: bool,
    /// The agent's detector fired on a true goal instance at some step.
    pub target_ever_detected: bool,
    /// STOP was called while the detection the agent acted on was not a goal instance, or STOP
    /// was called far from every goal (farther than a near miss of a true goal explains).
    pub stopped_on_false_detection: bool,
    /// No progress for many steps, or repeated collisions.
    pub stuck: bool,
}

/// The failure type of an episode by the rule table in the module docs; `None` on success.
pub fn classify(facts: &EpisodeFacts) -> Option<FailureType> {
    if facts.success {
        return None;
    }
    if facts.called_stop && facts.stopped_on_false_detection {
        return Some(FailureType::Detection);
    }
    if !facts.target_ever_visible {
        return Some(if facts.stuck {
            FailureType::Planning
        } else {
            FailureType::Exploration
        });
    }
    if !facts.target_ever_detected {
        return Some(FailureType::Detection);
    }
    Some(FailureType::Planning)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_detection_is_judged_by_where_its_near_point_lies() {
        use crate::geometry::{Intrinsics, Pose2};
        // A 10×1 image looking along +X from the origin at 1 m height: pixel centres u = 0..9,
        // the principal point at 4.5, so z-depth d puts pixel u at world (d, -(u-4.5)·d/fx).
        let k = Intrinsics {
            width: 10,
            height: 1,
            fx: 10.0,
            fy: 10.0,
            cx: 4.5,
            cy: 0.0,
        };
        let pose = Pose2::new(0.0, 0.0, 0.0);
        let mut depth = vec![3.0f32; 10];
        depth[0] = 1.0; // the goal, 1 m ahead, at the left edge
        depth[1] = 1.0;
        let observation = |depth: Vec<f32>| Observation {
            step: 0,
            rgb: vec![0; 30],
            depth,
            intrinsics: k,
            pose,
            world_from_camera: crate::geometry::camera_from_agent(&pose, 1.0, 0.0),
        };
        let all: Vec<u32> = (0..10).collect();
        let obs = observation(depth.clone());
        // The near point is a goal pixel: a hit, though most pixels are the wall behind.
        assert!(detection_hits_goal(&obs, &all, |i| i < 2));
        // A stray near pixel elsewhere (0.5 m, at the right edge): the near point is 0.76 m
        // from the goal points, so a miss.
        let mut stray = depth.clone();
        stray[9] = 0.5;
        assert!(!detection_hits_goal(&observation(stray), &all, |i| i < 2));
        // Only the wall detected: 2 m behind the goal, a miss.
        assert!(!detection_hits_goal(&obs, &[5, 6, 7], |i| i < 2));
        assert!(!detection_hits_goal(&obs, &[], |_| true));
    }

    fn facts(
        success: bool,
        called_stop: bool,
        visible: bool,
        detected: bool,
        false_stop: bool,
        stuck: bool,
    ) -> EpisodeFacts {
        EpisodeFacts {
            success,
            called_stop,
            target_ever_visible: visible,
            target_ever_detected: detected,
            stopped_on_false_detection: false_stop,
            stuck,
        }
    }

    #[test]
    fn each_row_of_the_rule_table() {
        use FailureType::*;
        // Row 1: success wins over everything else.
        assert_eq!(classify(&facts(true, true, true, true, false, false)), None);
        assert_eq!(classify(&facts(true, true, false, false, true, true)), None);
        // Row 2: STOP on a false detection, whether or not the goal was ever visible.
        assert_eq!(
            classify(&facts(false, true, false, false, true, false)),
            Some(Detection)
        );
        assert_eq!(
            classify(&facts(false, true, true, true, true, true)),
            Some(Detection)
        );
        // Row 3: never visible because stuck.
        assert_eq!(
            classify(&facts(false, false, false, false, false, true)),
            Some(Planning)
        );
        // Row 4: never visible, free to explore, ran out of steps.
        assert_eq!(
            classify(&facts(false, false, false, false, false, false)),
            Some(Exploration)
        );
        // A false-stop flag without STOP is ignored: still exploration.
        assert_eq!(
            classify(&facts(false, false, false, false, true, false)),
            Some(Exploration)
        );
        // Row 5: visible, never truly detected (even if later stuck).
        assert_eq!(
            classify(&facts(false, false, true, false, false, false)),
            Some(Detection)
        );
        assert_eq!(
            classify(&facts(false, false, true, false, false, true)),
            Some(Detection)
        );
        // Row 6: truly detected but not reached: out of steps, stuck, or stopped short.
        assert_eq!(
            classify(&facts(false, false, true, true, false, false)),
            Some(Planning)
        );
        assert_eq!(
            classify(&facts(false, false, true, true, false, true)),
            Some(Planning)
        );
        assert_eq!(
            classify(&facts(false, true, true, true, false, false)),
            Some(Planning)
        );
    }

    #[test]
    fn serde_names_are_snake_case() {
        assert_eq!(
            serde_json::to_string(&FailureType::Exploration).unwrap(),
            "\"exploration\""
        );
        let back: FailureType = serde_json::from_str("\"detection\"").unwrap();
        assert_eq!(back, FailureType::Detection);
        for f in FailureType::ALL {
            assert_eq!(
                serde_json::to_string(&f).unwrap(),
                format!("\"{}\"", f.name())
            );
        }
    }
}
