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

use serde::{Deserialize, Serialize};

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
