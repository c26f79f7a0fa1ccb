//! Navigation-core time per step, perception and rendering excluded.
//!
//! Drives the built-in simulator on the first three `val-mini` episodes with a nearest-frontier
//! explorer (Maps + detect_frontiers + Planner, no perception: `Maps::update(&obs, None)`) for
//! up to 200 steps each, on a 480×480 grid (24 m at 5 cm) and 640×480 depth, and times per step
//! the map update, the frontier detection, the planning, and their sum (one core; the
//! simulator's rendering happens between the timed parts and is not counted).
//!
//! `cargo bench --bench nav_core` (set `NAV_CORE_STEPS` / `NAV_CORE_EPISODES` to change the
//! run length).

use std::time::Instant;

use gamap::Action;
use gamap::mapping::{Cell, FrontierParams, GridSpec, MapParams, Maps, detect_frontiers};
use gamap::planning::{PlanStatus, Planner, PlannerParams};
use gamap::sim::env::{SimConfig, Simulator};
use gamap::sim::episode::load_split;

/// Median, 90th percentile and maximum (ms) of `t` (sorted in place).
fn summary(t: &mut [f64]) -> (f64, f64, f64) {
    t.sort_by(f64::total_cmp);
    let at = |q: f64| t[((t.len() - 1) as f64 * q).round() as usize];
    (at(0.5), at(0.9), at(1.0))
}

fn env_usize(name: &str, default: usize) -> usize {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

fn main() -> anyhow::Result<()> {
    let steps = env_usize("NAV_CORE_STEPS", 200);
    let episodes = env_usize("NAV_CORE_EPISODES", 3);
    let set = load_split("val-mini")?;
    let frontier_params = FrontierParams::default();
    let (mut t_map, mut t_front, mut t_plan, mut t_total) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let (mut reused, mut goal_switches) = (0usize, 0usize);
    for episode in set.episodes.iter().take(episodes) {
        let mut sim = Simulator::for_scene(&episode.scene_id, SimConfig::default())?;
        let mut obs = sim.reset(&set, episode)?;
        let start = obs.pose.position();
        let grid = GridSpec::centered(start, 24.0, 0.05)?;
        let mut maps = Maps::new(grid, MapParams::default())?;
        let mut planner = Planner::new(PlannerParams::default());
        let mut goal: Option<Cell> = None;
        let mut explored_cells = 0;
        for _ in 0..steps {
            let t0 = Instant::now();
            maps.update(&obs, None)?;
            let t1 = Instant::now();
            let frontiers = detect_frontiers(
                maps.grid(),
                maps.explored(),
                maps.obstacles(),
                maps.explored_box(),
                &frontier_params,
            );
            let t2 = Instant::now();
            // Hysteresis: keep the goal while it is still on a frontier; else the nearest one.
            let still_frontier = goal.is_some_and(|g| {
                frontiers.iter().any(|f| {
                    f.cells
                        .iter()
                        .any(|c| c.row.abs_diff(g.row) + c.col.abs_diff(g.col) <= 2)
                })
            });
            if !still_frontier {
                let here = obs.pose.position();
                goal = frontiers
                    .iter()
                    .min_by(|a, b| {
                        (a.goal - here)
                            .norm_squared()
                            .total_cmp(&(b.goal - here).norm_squared())
                    })
                    .map(|f| f.goal_cell);
                goal_switches += 1;
            }
            let Some(g) = goal else { break };
            let plan = planner.plan(
                maps.obstacles(),
                Some(maps.explored()),
                maps.grid(),
                obs.pose,
                &[(g.row, g.col)],
            )?;
            let t3 = Instant::now();
            let ms = |a: Instant, b: Instant| (b - a).as_secs_f64() * 1e3;
            t_map.push(ms(t0, t1));
            t_front.push(ms(t1, t2));
            t_plan.push(ms(t2, t3));
            t_total.push(ms(t0, t3));
            reused += plan.reused_field as usize;
            if matches!(plan.status, PlanStatus::Reached | PlanStatus::NoPath) {
                goal = None; // pick another frontier next step
            }
            let action = plan.action;
            // Rendering happens here, outside the timed parts.
            obs = sim.step(action)?;
            explored_cells = maps.explored().iter().filter(|&&e| e).count();
            if sim.is_done() || action == Action::Stop {
                break;
            }
        }
        println!(
            "episode {:<12} steps {:>4}  explored {:>6.1} m²",
            episode.episode_id,
            sim.privileged().metrics().map_or(0, |m| m.steps),
            explored_cells as f64 * 0.05 * 0.05
        );
    }
    let n = t_total.len();
    println!(
        "nav core, 640x480 depth (stride {}), 480x480 grid, {n} steps, {reused} reused fields, {goal_switches} goal choices",
        MapParams::default().projection.stride
    );
    for (name, t) in [
        ("map update", &mut t_map),
        ("frontiers", &mut t_front),
        ("planning", &mut t_plan),
        ("total", &mut t_total),
    ] {
        let (med, p90, max) = summary(t);
        println!("{name:<12} median {med:>7.3} ms  p90 {p90:>7.3} ms  max {max:>7.3} ms");
    }
    Ok(())
}
