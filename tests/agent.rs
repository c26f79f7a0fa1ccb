//! The agent end to end on the built-in simulator with privileged (oracle) perception.

use gamap::agent::{Agent, Mode, StepTrace};
use gamap::config::{Config, Method};
use gamap::eval::runner::{StepObserver, run_episode};
use gamap::observation::{Action, Observation};
use gamap::sim::env::Privileged;
use gamap::sim::episode::load_split;

#[derive(Default)]
struct Collect {
    steps: Vec<(Mode, Action, usize, bool, Option<usize>)>,
    ga_max: f32,
    channels: usize,
    privileged: bool,
}

impl StepObserver for Collect {
    fn on_step(&mut self, _o: &Observation, t: &StepTrace, agent: &Agent, _truth: &Privileged<'_>) {
        self.steps.push((
            t.mode,
            t.action,
            t.frontiers.len(),
            t.plan.is_some(),
            t.scores.as_ref().map(|s| s.image.channels),
        ));
        self.ga_max = agent
            .maps()
            .ga_scores()
            .iter()
            .copied()
            .filter(|v| v.is_finite())
            .fold(self.ga_max, f32::max);
        self.channels = agent.maps().channels();
        self.privileged = agent.is_privileged();
    }
}

#[test]
fn gamap_finds_the_target_and_replays_identically() {
    let set = load_split("val-mini").unwrap();
    let episode = set.episode("1004-0").unwrap();
    let config = Config::privileged_oracle();
    let mut seen = Collect::default();
    let run = run_episode(&config, &set, episode, Some(&mut seen)).unwrap();
    assert!(run.record.success, "{:?}", run.record);
    assert!(run.facts.target_ever_visible && run.facts.target_ever_detected);
    // The paper's default: 1 affordance + 3 parts = 4 channels, 3 pyramid levels.
    assert_eq!(seen.channels, 4);
    assert!(seen.steps.iter().all(|s| s.4 == Some(4)));
    assert!(
        seen.privileged,
        "oracle perception must say it is privileged"
    );
    // It looked around first, explored toward frontiers, approached, and stopped once at the end.
    assert!(seen.steps[..12].iter().all(|s| s.0 == Mode::LookAround));
    assert!(
        seen.steps
            .iter()
            .any(|s| s.0 == Mode::Explore && s.2 > 0 && s.3)
    );
    assert!(seen.steps.iter().any(|s| s.0 == Mode::Approach));
    assert_eq!(seen.steps.iter().filter(|s| s.1 == Action::Stop).count(), 1);
    assert_eq!(seen.steps.last().unwrap().1, Action::Stop);
    // Seeing the target's parts put scores on the GAMap.
    assert!(seen.ga_max > 0.3, "{}", seen.ga_max);
    // Same config and seed: the same episode, step for step.
    let again = run_episode(&config, &set, episode, None).unwrap();
    assert!(run.record.same_result(&again.record));
}

#[test]
fn every_method_runs_and_random_never_plans() {
    let set = load_split("val-mini").unwrap();
    let episode = set.episode("1000-1").unwrap();
    for method in Method::ALL {
        let mut config = Config::privileged_oracle();
        config.policy.method = method;
        config.sim.max_steps = 60;
        let mut seen = Collect::default();
        let run = run_episode(&config, &set, episode, Some(&mut seen)).unwrap();
        assert_eq!(run.record.method, method.name());
        assert!(run.record.steps <= 60);
        if method == Method::Random {
            assert!(seen.steps.iter().all(|s| s.0 != Mode::Explore || !s.3));
        }
        // Only GAMap scores the attribute channels.
        assert_eq!(
            seen.steps.iter().any(|s| s.4.is_some()),
            method == Method::Gamap
        );
    }
}
