//! A *privileged* agent that plans with the true geodesic distance and stops on arrival.
//!
//! It reads ground truth, so it is no navigation method: it checks that every episode can be
//! solved with Habitat's action set, and gives the ceiling SR/SPL that the metrics allow.

use std::cmp::Ordering;
use std::collections::{BinaryHeap, HashMap};

use super::Privileged;
use gamap_task::Action;
use gamap_task::geometry::{Pose2, wrap_angle};

/// Cost of a turn relative to a forward step: turns add no path length, but are not free steps.
const TURN_COST: f64 = 0.2;
/// Search effort bound per plan.
const MAX_EXPANSIONS: usize = 400_000;

/// A* over Habitat's discrete action lattice (position × 30° heading), guided by the goal's
/// geodesic distance field; replans whenever the agent is not where the plan expected.
#[derive(Clone, Debug, Default)]
pub struct PrivilegedShortestPathAgent {
    plan: Vec<Action>,
    expected: Vec<Pose2>,
}

#[derive(PartialEq)]
struct Open {
    f: f64,
    g: f64,
    node: usize,
}

impl Eq for Open {}

impl Ord for Open {
    fn cmp(&self, other: &Self) -> Ordering {
        other
            .f
            .total_cmp(&self.f)
            .then_with(|| self.g.total_cmp(&other.g))
            .then_with(|| other.node.cmp(&self.node))
    }
}

impl PartialOrd for Open {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

impl PrivilegedShortestPathAgent {
    /// A new agent with no plan.
    pub fn new() -> Self {
        Self::default()
    }

    /// The next action, from the simulator's ground truth.
    pub fn act(&mut self, truth: &Privileged<'_>) -> Action {
        let (Some(pose), Some(here)) = (truth.pose(), truth.distance_to_goal()) else {
            return Action::Stop;
        };
        // Stop a little inside the success radius so rounding cannot turn success into failure.
        let arrive = truth.config().success_distance * 0.9;
        if here < arrive {
            return Action::Stop;
        }
        let on_plan = self.expected.first().is_some_and(|p| {
            (p.position() - pose.position()).norm() < 1e-6
                && wrap_angle(p.yaw - pose.yaw).abs() < 1e-6
        });
        if !on_plan {
            self.replan(truth, pose, arrive);
        }
        if self.plan.is_empty() {
            return Action::TurnLeft;
        }
        self.expected.remove(0);
        self.plan.remove(0)
    }

    fn replan(&mut self, truth: &Privileged<'_>, start: Pose2, arrive: f64) {
        // On a navmesh the geodesic heuristic is not consistent (Detour's paths jump where the
        // corridor changes, stairs shorten the 3D distance by more than a step's cost), and an
        // optimal search over several floors can run out of effort: then a weighted one finds
        // a plan (not always the shortest). The grid's search is as it always was.
        let on_navmesh = matches!(
            truth.world().navigability(),
            crate::nav::Navigability::Mesh(_)
        );
        let tries: &[(f64, usize)] = if on_navmesh {
            &[(1.0, MAX_EXPANSIONS), (2.5, MAX_EXPANSIONS)]
        } else {
            &[(1.0, MAX_EXPANSIONS)]
        };
        for &(weight, budget) in tries {
            self.search(truth, start, arrive, weight, budget);
            if !self.plan.is_empty() {
                return;
            }
        }
    }

    fn search(
        &mut self,
        truth: &Privileged<'_>,
        start: Pose2,
        arrive: f64,
        weight: f64,
        budget: usize,
    ) {
        self.plan.clear();
        self.expected.clear();
        let Some(start_z) = truth.floor_z() else {
            return;
        };
        let config = truth.config();
        let turn = config.turn_angle_deg.to_radians();
        let headings = (std::f64::consts::TAU / turn).round() as i64;
        let step = config.forward_step;
        // The height is part of a node: on a multi-storey navmesh one (x, y) is a place on
        // each floor (and on the stairs between).
        let key = |p: &Pose2, z: f64, h: i64| {
            (
                (p.x * 100.0).round() as i64,
                (p.y * 100.0).round() as i64,
                (z * 100.0).round() as i64,
                h,
            )
        };
        // Geodesic distance by position (every heading of a position shares it; on a navmesh
        // each is a path query).
        let distances = std::cell::RefCell::new(HashMap::new());
        let distance = |p: &Pose2, z: f64| {
            let k = (
                (p.x * 100.0).round() as i64,
                (p.y * 100.0).round() as i64,
                (z * 100.0).round() as i64,
            );
            *distances
                .borrow_mut()
                .entry(k)
                .or_insert_with(|| truth.distance_from(&p.position(), z))
        };
        let heuristic =
            |p: &Pose2, z: f64| distance(p, z).map(|d| weight * (d - arrive).max(0.0) / step);

        let mut poses = vec![start];
        let mut floor = vec![start_z];
        let mut heading_of = vec![0i64];
        let mut parent: Vec<Option<(usize, Action)>> = vec![None];
        let mut best_g = vec![0.0];
        let mut index = HashMap::new();
        index.insert(key(&start, start_z, 0), 0usize);
        let mut open = BinaryHeap::new();
        open.push(Open {
            f: heuristic(&start, start_z).unwrap_or(f64::INFINITY),
            g: 0.0,
            node: 0,
        });
        let mut expansions = 0;
        let mut found = None;
        while let Some(Open { g, node, .. }) = open.pop() {
            if g > best_g[node] {
                continue;
            }
            let (pose, z) = (poses[node], floor[node]);
            if distance(&pose, z).is_some_and(|d| d < arrive) {
                found = Some(node);
                break;
            }
            expansions += 1;
            if expansions > budget {
                break;
            }
            let h = heading_of[node];
            let mut successors = Vec::with_capacity(3);
            // A move that is cut short at a navmesh boundary still counts (it is where
            // the simulator would put the agent); one that goes nowhere does not.
            let ahead = truth.forward_from(&pose, z);
            if (ahead.xy() - pose.position()).norm() > 1e-3 {
                successors.push((
                    Action::MoveForward,
                    Pose2::new(ahead.x, ahead.y, pose.yaw),
                    ahead.z,
                    h,
                    1.0,
                ));
            }
            successors.push((
                Action::TurnLeft,
                Pose2::new(pose.x, pose.y, wrap_angle(pose.yaw + turn)),
                z,
                (h + 1).rem_euclid(headings),
                TURN_COST,
            ));
            successors.push((
                Action::TurnRight,
                Pose2::new(pose.x, pose.y, wrap_angle(pose.yaw - turn)),
                z,
                (h - 1).rem_euclid(headings),
                TURN_COST,
            ));
            for (action, next, next_z, nh, cost) in successors {
                let Some(hn) = heuristic(&next, next_z) else {
                    continue;
                };
                let ng = g + cost;
                let k = key(&next, next_z, nh);
                let id = *index.entry(k).or_insert_with(|| {
                    poses.push(next);
                    floor.push(next_z);
                    heading_of.push(nh);
                    parent.push(None);
                    best_g.push(f64::INFINITY);
                    poses.len() - 1
                });
                if ng < best_g[id] {
                    best_g[id] = ng;
                    parent[id] = Some((node, action));
                    poses[id] = next;
                    floor[id] = next_z;
                    open.push(Open {
                        f: ng + hn,
                        g: ng,
                        node: id,
                    });
                }
            }
        }
        let Some(mut node) = found else { return };
        while let Some((prev, action)) = parent[node] {
            self.plan.push(action);
            self.expected.push(poses[prev]);
            node = prev;
        }
        self.plan.reverse();
        self.expected.reverse();
    }
}
