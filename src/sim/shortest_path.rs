//! A *privileged* agent that follows the true geodesic to the goal and stops on arrival.
//!
//! It reads ground truth, so it is no navigation method: it checks that every episode can be
//! solved with Habitat's action set, and gives the ceiling SR/SPL that the metrics allow.

use crate::Action;
use crate::geometry::Pose2;
use crate::sim::env::Privileged;

/// Greedy descent of the goal's geodesic distance field over the twelve 30° headings.
#[derive(Clone, Debug, Default)]
pub struct PrivilegedShortestPathAgent;

impl PrivilegedShortestPathAgent {
    /// The next action, from the simulator's ground truth.
    pub fn act(&self, truth: &Privileged<'_>) -> Action {
        let (Some(pose), Some(field), Some(here)) =
            (truth.pose(), truth.goal_field(), truth.distance_to_goal())
        else {
            return Action::Stop;
        };
        let config = truth.config();
        // Stop a little inside the success radius so rounding cannot turn success into failure.
        if here < config.success_distance * 0.9 {
            return Action::Stop;
        }
        let turn = config.turn_angle_deg.to_radians();
        let turns = (std::f64::consts::TAU / turn).round() as usize;
        let mut best: Option<(usize, f64)> = None;
        for j in 0..turns {
            let heading = Pose2::new(pose.x, pose.y, pose.yaw + j as f64 * turn);
            let next = heading.position() + heading.forward() * config.forward_step;
            if !truth.nav().move_is_free(pose.position(), next) {
                continue;
            }
            if let Some(d) = field.distance(next) {
                // Prefer fewer turns among equally good moves.
                let cost = d + 1e-6 * j.min(turns - j) as f64;
                if best.is_none_or(|(_, b)| cost < b) {
                    best = Some((j, cost));
                }
            }
        }
        match best {
            Some((0, _)) => Action::MoveForward,
            Some((j, _)) if j <= turns / 2 => Action::TurnLeft,
            Some(_) => Action::TurnRight,
            None => Action::TurnLeft,
        }
    }
}
