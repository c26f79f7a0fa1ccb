//! Prints what the agent decides at each step of one episode (a debugging aid).
//! `cargo run --release --example debug_episode -- SPLIT EPISODE [METHOD]`

use gamap::agent::{Agent, StepTrace};
use gamap::config::Config;
use gamap::eval::runner::{StepObserver, run_episode};
use gamap::observation::Observation;
use gamap::sim::env::Privileged;
use gamap::sim::episode::load_split;

struct Printer;

impl StepObserver for Printer {
    fn on_step(&mut self, _o: &Observation, t: &StepTrace, agent: &Agent, truth: &Privileged<'_>) {
        let reachable = t
            .frontiers
            .iter()
            .filter(|f| f.distance_m.is_finite())
            .count();
        let explored = agent.maps().explored().iter().filter(|e| **e).count();
        println!(
            "{:>3} {:.2}ms {:.2}ms {:.2}ms {:?} {:?} pose=({:.2},{:.2},{:.0}°) frontiers={} reachable={} chosen={:?} plan={:?} explored_cells={} d_goal={:.2} collided={}",
            t.step,
            t.timings.perception_s * 1e3,
            t.timings.mapping_s * 1e3,
            t.timings.decision_s * 1e3,
            t.mode,
            t.action,
            t.pose.x,
            t.pose.y,
            t.pose.yaw.to_degrees(),
            t.frontiers.len(),
            reachable,
            t.chosen_frontier
                .map(|i| (t.frontiers[i].value, t.frontiers[i].distance_m)),
            t.plan.as_ref().map(|p| p.status),
            explored,
            truth.distance_to_goal().unwrap_or(f64::NAN),
            t.collided
        );
    }
}

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let set = load_split(&args[1])?;
    let episode = set.episode(&args[2])?;
    let mut config = Config::privileged_oracle();
    if let Some(m) = args.get(3) {
        config.policy.method = m.parse().map_err(anyhow::Error::msg)?;
    }
    let run = run_episode(&config, &set, episode, Some(&mut Printer))?;
    println!("{:?}", run.record);
    Ok(())
}
