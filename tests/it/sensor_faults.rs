//! Frames from a sensor that misbehaves: the agent (default config: sim-clip perception,
//! zero-shot detection) integrates what is valid, or returns an error that names the frame's
//! step; an episode never panics.

use gamap::agent::Agent;
use gamap::config::Config;
use gamap::observation::{Action, Observation};
use gamap::sim::env::Simulator;
use gamap::sim::episode::load_split;

/// A default agent and the first frames of a val-mini episode (real renders).
fn agent_and_frames(frames: usize) -> (Agent, Vec<Observation>) {
    let set = load_split("val-mini").unwrap();
    let episode = set.episode("1004-2").unwrap();
    let config = Config::default();
    let mut sim = Simulator::for_scene(&episode.scene_id, config.sim.clone()).unwrap();
    let mut o = sim.reset(&set, episode).unwrap();
    let target = episode.category().unwrap();
    let attributes = gamap::eval::runner::attributes_for(&config, episode).unwrap();
    let agent = Agent::new(&config, target, attributes, o.pose).unwrap();
    let mut out = vec![o.clone()];
    for _ in 1..frames {
        o = sim.step(Action::TurnLeft).unwrap();
        out.push(o.clone());
    }
    (agent, out)
}

#[test]
fn invalid_depth_values_are_skipped_and_the_valid_rest_is_integrated() {
    let (mut agent, frames) = agent_and_frames(4);
    let clean = agent.step(&frames[0], None).unwrap();
    assert!(
        clean.map_update.points_in_grid > 0,
        "a clean frame integrates points"
    );
    // Half the frame's depth corrupted in every way a sensor can: zero, negative, NaN, +∞,
    // beyond the range. What is left is integrated; nothing panics.
    let mut bad = frames[1].clone();
    let n = bad.depth.len();
    for (i, d) in bad.depth.iter_mut().enumerate().take(n / 2) {
        *d = [0.0, -1.0, f32::NAN, f32::INFINITY, 1e6][i % 5];
    }
    let t = agent.step(&bad, None).unwrap();
    assert!(t.map_update.points_in_grid > 0, "the valid half still maps");
    // All zero (no return anywhere) and all negative: legitimate scenes for the mapper (open
    // space, a sensor reporting "too close"), nothing integrated, and the agent goes on.
    for fill in [0.0_f32, -2.0] {
        let mut none = frames[2].clone();
        none.depth.iter_mut().for_each(|d| *d = fill);
        let t = agent.step(&none, None).unwrap();
        assert_eq!(t.map_update.points_in_grid, 0, "depth all {fill}");
    }
}

#[test]
fn a_frame_of_faults_is_an_error_that_names_its_step() {
    let (mut agent, frames) = agent_and_frames(2);
    agent.step(&frames[0], None).unwrap();
    let step = frames[1].step;
    let named = |e: String| {
        assert!(e.starts_with(&format!("frame of step {step}: ")), "{e}");
        assert!(!e.contains('\n'), "one sentence: {e}");
        e
    };
    for fill in [f32::NAN, f32::INFINITY] {
        let mut o = frames[1].clone();
        o.depth.iter_mut().for_each(|d| *d = fill);
        let e = named(agent.step(&o, None).unwrap_err().to_string());
        assert!(e.contains("NaN") || e.contains("infinite"), "{e}");
    }
    let mut short_rgb = frames[1].clone();
    short_rgb.rgb.truncate(short_rgb.rgb.len() - 7);
    let e = named(agent.step(&short_rgb, None).unwrap_err().to_string());
    assert!(e.contains("RGB buffer has 921593 bytes"), "{e}");
    let mut wrong_size = frames[1].clone();
    wrong_size.depth.truncate(320 * 240);
    let e = named(agent.step(&wrong_size, None).unwrap_err().to_string());
    assert!(e.contains("depth buffer has 76800 values"), "{e}");
    let mut empty = frames[1].clone();
    empty.intrinsics.width = 0;
    named(agent.step(&empty, None).unwrap_err().to_string());
    // After the faults, a good frame is integrated as usual.
    let t = agent.step(&frames[1], None).unwrap();
    assert!(t.map_update.points_in_grid > 0);
}
