//! Exploration policies: how frontiers are valued (or, for the random baseline, which action
//! to take). Choosing among valued frontiers, with hysteresis, is shared in [`select_frontier`].

use crate::config::{Aggregate, Config, Method, PolicyConfig};
use crate::mapping::{Cell, Frontier, Maps};
use gamap_task::Action;
use gamap_task::geometry::Pose2;
use gamap_task::rng::SimRng;

/// What a policy sees each step. All of it is the agent's own: maps, pose, frame scores.
pub struct PolicyContext<'a> {
    /// The agent's pose.
    pub pose: Pose2,
    /// The agent's maps.
    pub maps: &'a Maps,
    /// Horizontal field of view of the camera, radians.
    pub hfov: f64,
    /// Valid depth range of the camera, metres.
    pub max_depth: f64,
    /// One score of the whole frame for the target's name (value-map baseline), if computed.
    pub frame_target_score: Option<f32>,
}

/// The policy of `config`'s method: the one place a [`Method`] becomes a policy (what else it
/// needs is [`Method::needs`]).
pub fn for_method(method: Method, config: &Config) -> Box<dyn Policy> {
    match method {
        Method::Gamap => Box::new(GamapPolicy::new(&config.policy)),
        Method::NearestFrontier => Box::new(NearestFrontierPolicy::named("nearest-frontier")),
        Method::Categorical => Box::new(NearestFrontierPolicy::named("categorical")),
        Method::Random => Box::new(RandomPolicy::new(config.seed, config.policy.random_forward)),
        Method::ValueMap => Box::new(ValueMapPolicy::new(&config.policy)),
    }
}

/// Exploration policy.
pub trait Policy: Send {
    /// The method's name.
    fn name(&self) -> &'static str;

    /// Folds this step's frame into the policy's own state (the value map); default: nothing.
    fn observe(&mut self, _ctx: &PolicyContext<'_>) {}

    /// A value per frontier (higher is better; `None` = nothing known there). Policies that do
    /// not value frontiers return all `None`, which makes the choice the nearest frontier.
    fn frontier_values(
        &mut self,
        ctx: &PolicyContext<'_>,
        frontiers: &[Frontier],
    ) -> Vec<Option<f32>>;

    /// Policies that act without frontiers return their action here.
    fn direct_action(&mut self) -> Option<Action> {
        None
    }
}

/// Cells within `radius_m` of any cell of `frontier` (each once), visited in row-major order.
fn window_cells(
    maps: &Maps,
    frontier: &Frontier,
    radius_m: f64,
    stamp: &mut Vec<u32>,
    tick: u32,
    out: &mut Vec<usize>,
) {
    let grid = maps.grid();
    if stamp.len() != grid.len() {
        stamp.clear();
        stamp.resize(grid.len(), 0);
    }
    out.clear();
    let r = (radius_m / grid.resolution).round().max(0.0) as i64;
    for &c in &frontier.cells {
        for cell in grid.disc(c, r) {
            let i = grid.index(cell);
            if stamp[i] != tick {
                stamp[i] = tick;
                out.push(i);
            }
        }
    }
}

fn aggregate(values: &mut [f32], how: Aggregate) -> Option<f32> {
    if values.is_empty() {
        return None;
    }
    Some(match how {
        Aggregate::Max => values.iter().copied().fold(f32::NEG_INFINITY, f32::max),
        Aggregate::Mean => values.iter().sum::<f32>() / values.len() as f32,
        Aggregate::Median => {
            values.sort_by(f32::total_cmp);
            let n = values.len();
            if n % 2 == 1 {
                values[n / 2]
            } else {
                (values[n / 2 - 1] + values[n / 2]) / 2.0
            }
        }
    })
}

/// GAMap (paper §3.5): a frontier's value is the GA score (mean over attribute channels)
/// aggregated over the scored cells within `window_m` of it.
pub struct GamapPolicy {
    window_m: f64,
    aggregate: Aggregate,
    stamp: Vec<u32>,
    tick: u32,
}

impl GamapPolicy {
    /// From the policy settings.
    pub fn new(config: &PolicyConfig) -> Self {
        Self {
            window_m: config.window_m,
            aggregate: config.aggregate,
            stamp: Vec::new(),
            tick: 0,
        }
    }
}

impl Policy for GamapPolicy {
    fn name(&self) -> &'static str {
        "gamap"
    }

    fn frontier_values(
        &mut self,
        ctx: &PolicyContext<'_>,
        frontiers: &[Frontier],
    ) -> Vec<Option<f32>> {
        let ga = ctx.maps.ga_scores();
        let mut cells = Vec::new();
        let mut values = Vec::new();
        frontiers
            .iter()
            .map(|f| {
                self.tick = self.tick.wrapping_add(1).max(1);
                window_cells(
                    ctx.maps,
                    f,
                    self.window_m,
                    &mut self.stamp,
                    self.tick,
                    &mut cells,
                );
                values.clear();
                values.extend(cells.iter().map(|&i| ga[i]).filter(|v| v.is_finite()));
                aggregate(&mut values, self.aggregate)
            })
            .collect()
    }
}

/// Frontier-based exploration (FbE): no values, so the nearest frontier wins.
#[derive(Default)]
pub struct NearestFrontierPolicy {
    name: &'static str,
}

impl NearestFrontierPolicy {
    /// FbE under the given method name (`nearest-frontier` or `categorical`, which explores
    /// the same way and differs only by its detector).
    pub fn named(name: &'static str) -> Self {
        Self { name }
    }
}

impl Policy for NearestFrontierPolicy {
    fn name(&self) -> &'static str {
        self.name
    }

    fn frontier_values(
        &mut self,
        _ctx: &PolicyContext<'_>,
        frontiers: &[Frontier],
    ) -> Vec<Option<f32>> {
        vec![None; frontiers.len()]
    }
}

/// Random actions (forward with probability `random_forward`, else a turn), seeded.
pub struct RandomPolicy {
    rng: SimRng,
    forward: f64,
}

impl RandomPolicy {
    /// A seeded random walker.
    pub fn new(seed: u64, forward: f64) -> Self {
        Self {
            rng: SimRng::stream(seed, "random-policy"),
            forward,
        }
    }
}

impl Policy for RandomPolicy {
    fn name(&self) -> &'static str {
        "random"
    }

    fn frontier_values(
        &mut self,
        _ctx: &PolicyContext<'_>,
        frontiers: &[Frontier],
    ) -> Vec<Option<f32>> {
        vec![None; frontiers.len()]
    }

    fn direct_action(&mut self) -> Option<Action> {
        let u = self.rng.unit();
        Some(if u < self.forward {
            Action::MoveForward
        } else if u < self.forward + (1.0 - self.forward) / 2.0 {
            Action::TurnLeft
        } else {
            Action::TurnRight
        })
    }
}

/// VLFM-style value map: each frame's single target score is painted over the camera's view
/// cone with confidence cos²(θ/(fov/2)·π/2) and fused by confidence weighting; a frontier's
/// value is the median of the values within `window_m` (0.5 m in VLFM) of its goal point.
pub struct ValueMapPolicy {
    window_m: f64,
    value: Vec<f32>,
    confidence: Vec<f32>,
}

impl ValueMapPolicy {
    /// From the policy settings.
    pub fn new(config: &PolicyConfig) -> Self {
        Self {
            window_m: config.window_m,
            value: Vec::new(),
            confidence: Vec::new(),
        }
    }

    /// The fused value map (NaN = never seen), row-major over the agent's grid.
    pub fn values(&self) -> &[f32] {
        &self.value
    }
}

impl Policy for ValueMapPolicy {
    fn name(&self) -> &'static str {
        "value-map"
    }

    fn observe(&mut self, ctx: &PolicyContext<'_>) {
        let grid = ctx.maps.grid();
        if self.value.len() != grid.len() {
            self.value = vec![f32::NAN; grid.len()];
            self.confidence = vec![0.0; grid.len()];
        }
        let Some(score) = ctx.frame_target_score else {
            return;
        };
        let explored = ctx.maps.explored();
        let (ar, ac) = grid.world_to_cell_signed(ctx.pose.position());
        let r = (ctx.max_depth / grid.resolution).ceil() as i64;
        let half = ctx.hfov / 2.0;
        for row in ar - r..=ar + r {
            for col in ac - r..=ac + r {
                if !grid.contains_signed(row, col) {
                    continue;
                }
                let cell = Cell::new(row as usize, col as usize);
                let i = grid.index(cell);
                if !explored[i] {
                    continue;
                }
                let d = grid.cell_center(cell) - ctx.pose.position();
                if d.norm() > ctx.max_depth {
                    continue;
                }
                let theta = gamap_task::geometry::wrap_angle(d.y.atan2(d.x) - ctx.pose.yaw).abs();
                if theta > half {
                    continue;
                }
                let c_new = ((theta / half * std::f64::consts::FRAC_PI_2).cos().powi(2)) as f32;
                let c_old = self.confidence[i];
                if c_new + c_old <= 0.0 {
                    continue;
                }
                let v_old = if self.value[i].is_finite() {
                    self.value[i]
                } else {
                    0.0
                };
                self.value[i] = (c_old * v_old + c_new * score) / (c_old + c_new);
                self.confidence[i] = (c_old * c_old + c_new * c_new) / (c_old + c_new);
            }
        }
    }

    fn frontier_values(
        &mut self,
        ctx: &PolicyContext<'_>,
        frontiers: &[Frontier],
    ) -> Vec<Option<f32>> {
        let grid = ctx.maps.grid();
        let r = (self.window_m / grid.resolution).round() as i64;
        frontiers
            .iter()
            .map(|f| {
                let mut vals = Vec::new();
                let (gr, gc) = (f.goal_cell.row as i64, f.goal_cell.col as i64);
                for row in gr - r..=gr + r {
                    for col in gc - r..=gc + r {
                        if (row - gr).pow(2) + (col - gc).pow(2) > r * r
                            || !grid.contains_signed(row, col)
                        {
                            continue;
                        }
                        let v = self
                            .value
                            .get(grid.index(Cell::new(row as usize, col as usize)))
                            .copied()
                            .unwrap_or(f32::NAN);
                        if v.is_finite() {
                            vals.push(v);
                        }
                    }
                }
                aggregate(&mut vals, Aggregate::Median)
            })
            .collect()
    }
}

/// Picks the goal frontier: highest utility first, where a frontier's utility is its value
/// (unvalued frontiers count as the lowest value seen) less `distance_weight` × the spread of
/// values per metre of path to it; distance breaks ties, so with nothing scored the nearest
/// frontier wins. With `distance_weight` 0 (the paper's rule) values alone rank. The current
/// goal is kept unless another beats it by `hysteresis` × the spread. Returns the index.
pub fn select_frontier(
    values: &[Option<f32>],
    distances: &[f32],
    current: Option<usize>,
    hysteresis: f64,
    distance_weight: f64,
) -> Option<usize> {
    let reachable: Vec<usize> = (0..values.len())
        .filter(|&i| distances[i].is_finite())
        .collect();
    if reachable.is_empty() {
        return None;
    }
    let known: Vec<f32> = reachable.iter().filter_map(|&i| values[i]).collect();
    let floor = known.iter().copied().fold(f32::INFINITY, f32::min);
    let ceil = known.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    let spread = if known.is_empty() {
        0.0
    } else {
        f64::from(ceil - floor)
    };
    // Relative to the spread, so the weight means the same whatever range the scorer's values
    // take (raw CLIP cosines span a few hundredths, the oracle's 0–1).
    let utility = |i: usize| {
        let v = values[i].unwrap_or(if floor.is_finite() { floor } else { 0.0 });
        f64::from(v) - distance_weight * spread * f64::from(distances[i])
    };
    let best = reachable.iter().copied().max_by(|&a, &b| {
        utility(a)
            .total_cmp(&utility(b))
            .then_with(|| distances[b].total_cmp(&distances[a]))
            .then_with(|| b.cmp(&a))
    })?;
    if let Some(cur) = current.filter(|c| reachable.contains(c))
        && utility(best) <= utility(cur) + hysteresis * spread
    {
        return Some(cur);
    }
    Some(best)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn selection_ranks_by_value_then_distance_with_hysteresis() {
        // Nothing scored: nearest reachable frontier.
        assert_eq!(
            select_frontier(
                &[None, None, None],
                &[3.0, 1.0, f32::INFINITY],
                None,
                0.2,
                0.0
            ),
            Some(1)
        );
        // Scores rank first, regardless of distance.
        assert_eq!(
            select_frontier(
                &[Some(0.2), Some(0.9), None],
                &[1.0, 8.0, 0.5],
                None,
                0.2,
                0.0
            ),
            Some(1)
        );
        // Unscored frontiers count as the lowest score: a near unscored one beats a far one
        // scored at that same floor.
        assert_eq!(
            select_frontier(
                &[Some(0.2), Some(0.9), None],
                &[5.0, f32::INFINITY, 0.5],
                None,
                0.2,
                0.0
            ),
            Some(2)
        );
        // Hysteresis: 0.5 vs current 0.45 with spread 0.5 and margin 0.2 → keep current.
        assert_eq!(
            select_frontier(
                &[Some(0.45), Some(0.5), Some(0.0)],
                &[2.0, 1.0, 1.0],
                Some(0),
                0.2,
                0.0
            ),
            Some(0)
        );
        // A clear winner switches.
        assert_eq!(
            select_frontier(
                &[Some(0.1), Some(0.5), Some(0.0)],
                &[2.0, 1.0, 1.0],
                Some(0),
                0.2,
                0.0
            ),
            Some(1)
        );
        // Unreachable everywhere.
        assert_eq!(
            select_frontier(&[Some(1.0)], &[f32::INFINITY], None, 0.2, 0.0),
            None
        );
    }

    #[test]
    fn distance_weight_trades_value_for_path_length() {
        // Values 0.2 at 1 m and 0.6 at 11 m: spread 0.4, so weight w costs 0.4·w per metre.
        let values = [Some(0.2), Some(0.6)];
        let distances = [1.0, 11.0];
        // (current goal, hysteresis, weight, expected choice, why)
        // Utilities (near, far): w 0.05 → 0.18, 0.38; 0.15 → 0.14, −0.06; break-even 0.1.
        let cases = [
            (None, 0.0, 0.0, 1, "w = 0 ranks by value (the paper's rule)"),
            (None, 0.0, 0.05, 1, "a small weight keeps the far one"),
            (None, 0.0, 0.15, 0, "a large weight picks the near one"),
            (None, 0.0, 0.09, 1, "just below the break-even weight"),
            (None, 0.0, 0.11, 0, "just above the break-even weight"),
            // Hysteresis compares utilities: at w = 0.15 the near one leads the current far
            // goal by 0.2, more than 0.2 × 0.4 = 0.08 but less than 0.6 × 0.4 = 0.24.
            (Some(1), 0.2, 0.15, 0, "switches past a small hysteresis"),
            (Some(1), 0.6, 0.15, 1, "kept by a large hysteresis"),
        ];
        for (current, hysteresis, weight, expected, why) in cases {
            assert_eq!(
                select_frontier(&values, &distances, current, hysteresis, weight),
                Some(expected),
                "{why}"
            );
        }
        // Nothing scored: the spread is 0 and the nearest wins whatever the weight.
        assert_eq!(
            select_frontier(&[None, None], &[4.0, 2.0], None, 0.2, 0.3),
            Some(1)
        );
    }

    #[test]
    fn aggregates_match_hand_values() {
        assert_eq!(aggregate(&mut [0.1, 0.7, 0.3], Aggregate::Max), Some(0.7));
        assert!((aggregate(&mut [0.1, 0.7, 0.4], Aggregate::Mean).unwrap() - 0.4).abs() < 1e-6);
        assert_eq!(
            aggregate(&mut [0.1, 0.7, 0.3, 0.5], Aggregate::Median),
            Some(0.4)
        );
        assert_eq!(aggregate(&mut [], Aggregate::Max), None);
    }

    #[test]
    fn random_policy_is_seeded_and_mostly_forward() {
        let mut a = RandomPolicy::new(3, 0.6);
        let mut b = RandomPolicy::new(3, 0.6);
        let seq: Vec<_> = (0..200).map(|_| a.direct_action().unwrap()).collect();
        let seq_b: Vec<_> = (0..200).map(|_| b.direct_action().unwrap()).collect();
        assert_eq!(seq, seq_b);
        let fwd = seq.iter().filter(|x| **x == Action::MoveForward).count();
        assert!((90..150).contains(&fwd), "{fwd}");
    }
}
