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

use gamap_task::Observation;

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
            let d = observation.measured_depth(i as usize)?;
            Some((d, i as usize))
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

/// What happened at a step that decided a failed episode.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DecisiveKind {
    /// A missed detection: the goal first in view (enough pixels to detect), never detected.
    GoalFirstInView,
    /// A missed detection: the step the goal filled most of the view (the best chance).
    GoalMostInView,
    /// A false stop: the detection the agent stopped on (not the goal).
    FalseDetection,
    /// The STOP called on that false detection, or far from a goal after a true detection.
    Stopped,
    /// A planning failure: the goal truly detected for the first time.
    GoalDetected,
    /// The first step of the final stretch without progress: the planner gave up there.
    Stuck,
    /// The step limit reached.
    OutOfSteps,
    /// A stair taken (`[agent] storeys = "multi"`): another storey chosen (the trace's stair
    /// event says why).
    StairTaken,
    /// A stair the agent could not follow, refused for the rest of the episode.
    StairRefused,
}

impl DecisiveKind {
    /// A short sentence for recordings and the panel.
    pub fn describe(self) -> &'static str {
        match self {
            DecisiveKind::GoalFirstInView => "the goal first in view, never detected",
            DecisiveKind::GoalMostInView => "the goal most in view, not detected",
            DecisiveKind::FalseDetection => "the false detection the agent stopped on",
            DecisiveKind::Stopped => "STOP far from the goal",
            DecisiveKind::GoalDetected => "the goal detected, then not reached",
            DecisiveKind::Stuck => "no progress from here on: the planner gave up",
            DecisiveKind::OutOfSteps => "out of steps",
            DecisiveKind::StairTaken => "a stair taken to another storey",
            DecisiveKind::StairRefused => "a stair that could not be followed, refused",
        }
    }
}

/// A step that decided a failed episode.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct DecisiveStep {
    /// The step (0 = the first frame).
    pub step: usize,
    /// What happened there.
    pub kind: DecisiveKind,
}

/// Per-step ground truth the runner notes for [`decisive_steps`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct StepLog {
    /// The first step with the goal in view (at least the runner's visibility threshold).
    pub first_visible: Option<usize>,
    /// The step with the most goal pixels in view, and how many (first of ties).
    pub most_visible: Option<(usize, usize)>,
    /// The first step whose detection was on a goal.
    pub first_true_detection: Option<usize>,
    /// The last step with a detection, and whether it was on a goal.
    pub last_detection: Option<(usize, bool)>,
    /// The step at which STOP was chosen.
    pub stop: Option<usize>,
    /// The first step of the final window without progress, when the agent ended stuck.
    pub stuck_from: Option<usize>,
    /// The last step of the episode.
    pub last: usize,
    /// The last step that took a stair (`[agent] storeys = "multi"`).
    pub stair_taken: Option<usize>,
    /// The last step that refused a stair.
    pub stair_refused: Option<usize>,
}

/// The step(s) that decided a failed episode, by its failure type (none on success): a false
/// stop's detection and STOP; a missed detection's first and best view of the goal; a planning
/// failure's first true detection (if any) and where it gave up (stuck, stopped, or out of
/// steps); an exploration failure's end, after the last stair it took and the last it refused
/// (with `[agent] storeys = "multi"`: where the search changed storey or could not).
pub fn decisive_steps(facts: &EpisodeFacts, log: &StepLog) -> Vec<DecisiveStep> {
    use DecisiveKind::*;
    let at = |step: usize, kind| DecisiveStep { step, kind };
    // Where it gave up: stuck from a step, and/or a STOP; else the step limit.
    let end = || -> Vec<DecisiveStep> {
        let mut v: Vec<_> = log.stuck_from.map(|s| at(s, Stuck)).into_iter().collect();
        v.extend(log.stop.map(|s| at(s, Stopped)));
        if v.is_empty() {
            v.push(at(log.last, OutOfSteps));
        }
        v
    };
    let mut steps = match classify(facts) {
        None => return Vec::new(),
        Some(FailureType::Detection) if facts.called_stop && facts.stopped_on_false_detection => {
            let stop = log.stop.unwrap_or(log.last);
            let mut v = Vec::new();
            if let Some((s, false)) = log.last_detection {
                v.push(at(s, FalseDetection));
            }
            v.push(at(stop, Stopped));
            v
        }
        Some(FailureType::Detection) => {
            let mut v: Vec<_> = log
                .first_visible
                .map(|s| at(s, GoalFirstInView))
                .into_iter()
                .collect();
            if let Some((s, _)) = log.most_visible
                && Some(s) != log.first_visible
            {
                v.push(at(s, GoalMostInView));
            }
            v
        }
        // Never in view (stuck, rule 3): only where it gave up, even if a detection touched a
        // few goal pixels.
        Some(FailureType::Planning) if !facts.target_ever_visible => end(),
        Some(FailureType::Planning) => {
            let mut v: Vec<_> = log
                .first_true_detection
                .map(|s| at(s, GoalDetected))
                .into_iter()
                .collect();
            v.extend(end());
            v
        }
        Some(FailureType::Exploration) => {
            let mut v: Vec<_> = log
                .stair_taken
                .map(|s| at(s, StairTaken))
                .into_iter()
                .collect();
            v.extend(log.stair_refused.map(|s| at(s, StairRefused)));
            v.extend(end());
            v
        }
    };
    steps.sort_by_key(|d| d.step);
    steps.dedup();
    steps
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_detection_is_judged_by_where_its_near_point_lies() {
        use gamap_task::geometry::{Intrinsics, Pose2};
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
            depth_clip: None,
            intrinsics: k,
            pose,
            world_from_camera: gamap_task::geometry::camera_from_agent(&pose, 1.0, 0.0),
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
    fn decisive_steps_by_failure_type() {
        use DecisiveKind::*;
        let log = StepLog {
            first_visible: Some(12),
            most_visible: Some((20, 900)),
            first_true_detection: Some(22),
            last_detection: Some((40, false)),
            stop: Some(41),
            stuck_from: None,
            last: 41,
            stair_taken: None,
            stair_refused: None,
        };
        let at = |step, kind| DecisiveStep { step, kind };
        // Success: nothing decided a failure.
        assert!(decisive_steps(&facts(true, true, true, true, false, false), &log).is_empty());
        // A false stop: the detection it acted on and the STOP.
        assert_eq!(
            decisive_steps(&facts(false, true, true, true, true, false), &log),
            [at(40, FalseDetection), at(41, Stopped)]
        );
        // A missed detection: the goal first in view, and most in view.
        assert_eq!(
            decisive_steps(&facts(false, false, true, false, false, false), &log),
            [at(12, GoalFirstInView), at(20, GoalMostInView)]
        );
        // ... once only, when both are the same step.
        let same = StepLog {
            most_visible: Some((12, 300)),
            ..log
        };
        assert_eq!(
            decisive_steps(&facts(false, false, true, false, false, false), &same),
            [at(12, GoalFirstInView)]
        );
        // Planning: detected at 22, then stopped short at 41; or stuck from 30; or out of steps.
        assert_eq!(
            decisive_steps(&facts(false, true, true, true, false, false), &log),
            [at(22, GoalDetected), at(41, Stopped)]
        );
        let stuck = StepLog {
            stuck_from: Some(30),
            stop: None,
            last: 499,
            ..log
        };
        assert_eq!(
            decisive_steps(&facts(false, false, true, true, false, true), &stuck),
            [at(22, GoalDetected), at(30, Stuck)]
        );
        // Stuck from 30, then a STOP at 41: both.
        let stuck_then_stop = StepLog {
            stop: Some(41),
            last: 41,
            ..stuck
        };
        assert_eq!(
            decisive_steps(
                &facts(false, true, true, true, false, true),
                &stuck_then_stop
            ),
            [at(22, GoalDetected), at(30, Stuck), at(41, Stopped)]
        );
        // Never in view but stuck (rule 3), though a detection touched a few goal pixels:
        // only where it gave up.
        assert_eq!(
            decisive_steps(&facts(false, false, false, true, false, true), &stuck),
            [at(30, Stuck)]
        );
        let out = StepLog {
            stop: None,
            last: 499,
            ..log
        };
        assert_eq!(
            decisive_steps(&facts(false, false, true, true, false, false), &out),
            [at(22, GoalDetected), at(499, OutOfSteps)]
        );
        // Never visible and stuck (planning): only where it stuck.
        let blind = StepLog {
            first_visible: None,
            most_visible: None,
            first_true_detection: None,
            ..stuck
        };
        assert_eq!(
            decisive_steps(&facts(false, false, false, false, false, true), &blind),
            [at(30, Stuck)]
        );
        // Exploration: the end of the episode.
        let unseen = StepLog {
            stuck_from: None,
            ..blind
        };
        assert_eq!(
            decisive_steps(&facts(false, false, false, false, false, false), &unseen),
            [at(499, OutOfSteps)]
        );
        // On more than one storey: the last stair taken and the last refused come first.
        let stairs = StepLog {
            stair_taken: Some(210),
            stair_refused: Some(260),
            ..unseen
        };
        assert_eq!(
            decisive_steps(&facts(false, false, false, false, false, false), &stairs),
            [
                at(210, StairTaken),
                at(260, StairRefused),
                at(499, OutOfSteps)
            ]
        );
        // They decide only exploration failures: a missed detection's steps are its views.
        let seen_with_stairs = StepLog {
            stair_taken: Some(5),
            ..log
        };
        assert_eq!(
            decisive_steps(
                &facts(false, false, true, false, false, false),
                &seen_with_stairs
            ),
            decisive_steps(&facts(false, false, true, false, false, false), &log)
        );
        assert_eq!(
            serde_json::to_string(&at(210, StairTaken)).unwrap(),
            r#"{"step":210,"kind":"stair_taken"}"#
        );
        assert_eq!(
            serde_json::to_string(&at(12, GoalFirstInView)).unwrap(),
            r#"{"step":12,"kind":"goal_first_in_view"}"#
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
