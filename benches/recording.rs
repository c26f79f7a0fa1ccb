//! What recording costs per step.
//!
//! Runs the same steps of one `val-mini` episode (the demo's, `1004-0`, GAMap with the default
//! config and seed) in four variants, interleaved round by round so that machine load hits them
//! alike:
//!
//! - **a**: no observer (what `gamap run` does without `--record`);
//! - **b**: a [`RerunRecorder`] on a disabled stream (recording off);
//! - **c**: a recorder writing an `.rrd` file (`--record`);
//! - **a′**: no observer again, so `a′/a` shows the noise that `b/a` must be read against.
//!
//! A step is the agent's step, the observer's `on_step`, and the simulator's step (rendering);
//! it is timed as a whole. Reports per-step median and p90 per variant, the median over rounds
//! of the per-round ratios of medians (`b/a`, `a′/a`, `c/a`), and the recorder's own time per
//! step in `c` (the logging calls; compression and writing run on Rerun's threads).
//!
//! `cargo bench --bench recording` (`RECORDING_BENCH_STEPS`, default 120, and
//! `RECORDING_BENCH_ROUNDS`, default 5, change the run length).

use std::time::Instant;

use gamap::Action;
use gamap::agent::Agent;
use gamap::config::Config;
use gamap::eval::runner::{StepObserver, attributes_for};
use gamap::sim::env::Simulator;
use gamap::sim::episode::{Episode, EpisodeSet, load_split};
use gamap::viz::rerun::RecordingStream;
use gamap::viz::{RecorderOptions, RerunRecorder, Sink};

/// Median and 90th percentile (ms) of `t` (sorted in place).
fn summary(t: &mut [f64]) -> (f64, f64) {
    t.sort_by(f64::total_cmp);
    let at = |q: f64| t[((t.len() - 1) as f64 * q).round() as usize];
    (at(0.5), at(0.9))
}

fn median(mut v: Vec<f64>) -> f64 {
    summary(&mut v).0
}

fn env_usize(name: &str, default: usize) -> usize {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

/// Per-step wall times (ms) of the episode's first `steps` steps, with `observer` seeing each.
fn run_steps(
    config: &Config,
    set: &EpisodeSet,
    episode: &Episode,
    mut observer: Option<&mut dyn StepObserver>,
) -> anyhow::Result<Vec<f64>> {
    let mut sim = Simulator::for_scene(&episode.scene_id, config.sim.clone())?;
    let mut obs = sim.reset(set, episode)?;
    let attributes = attributes_for(config, episode)?;
    let mut agent = Agent::new(config, episode.category()?, attributes, obs.pose)?;
    let mut times = Vec::with_capacity(config.sim.max_steps);
    loop {
        let t0 = Instant::now();
        let truth = sim.privileged().frame_truth();
        let trace = agent.step(&obs, Some(&truth))?;
        if let Some(o) = observer.as_deref_mut() {
            o.on_step(&obs, &trace, &agent, &sim.privileged());
        }
        let action = trace.action;
        obs = sim.step(action)?;
        times.push(t0.elapsed().as_secs_f64() * 1e3);
        if sim.is_done() || action == Action::Stop {
            break;
        }
    }
    Ok(times)
}

fn main() -> anyhow::Result<()> {
    let steps = env_usize("RECORDING_BENCH_STEPS", 120);
    let rounds = env_usize("RECORDING_BENCH_ROUNDS", 5).max(1);
    let set = load_split("val-mini")?;
    let episode = set.episode("1004-0")?;
    let mut config = Config::privileged_oracle();
    config.sim.max_steps = steps;
    let dir = std::env::temp_dir().join(format!("gamap-recording-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let file = dir.join("bench.rrd");

    // Warm-up: page in the house and the code paths.
    run_steps(&config, &set, episode, None)?;

    let names = [
        "a  no observer",
        "b  recorder, off",
        "c  recorder, file",
        "a' no observer",
    ];
    let mut all: [Vec<f64>; 4] = Default::default();
    let mut per_round: [Vec<f64>; 4] = Default::default();
    let (mut log_ms, mut bytes, mut n_steps) = (Vec::new(), 0u64, 0usize);
    for _ in 0..rounds {
        for (v, (all, round)) in all.iter_mut().zip(per_round.iter_mut()).enumerate() {
            let times = match v {
                1 => {
                    let mut off = RerunRecorder::from_stream(
                        RecordingStream::disabled(),
                        &config,
                        RecorderOptions::default(),
                    );
                    assert!(
                        !off.is_enabled(),
                        "a disabled stream gives a disabled recorder"
                    );
                    let t = run_steps(&config, &set, episode, Some(&mut off))?;
                    assert_eq!(off.stats().steps, 0, "recording off logs nothing");
                    t
                }
                2 => {
                    let mut on = RerunRecorder::new(
                        &Sink::File(file.clone()),
                        "bench",
                        &config,
                        RecorderOptions::default(),
                    )?;
                    let t = run_steps(&config, &set, episode, Some(&mut on))?;
                    // The file is complete once the recorder is finished; count that time too.
                    let t_finish = Instant::now();
                    let stats = on.finish()?;
                    let finish_ms = t_finish.elapsed().as_secs_f64() * 1e3;
                    log_ms.push(stats.ms_per_step());
                    bytes = std::fs::metadata(&file)?.len();
                    let per_step = finish_ms / t.len() as f64;
                    t.into_iter().map(|x| x + per_step).collect()
                }
                _ => run_steps(&config, &set, episode, None)?,
            };
            n_steps = times.len();
            round.push(median(times.clone()));
            all.extend(times);
        }
    }
    std::fs::remove_dir_all(&dir).ok();

    println!(
        "recording cost: episode {} ({} steps, GAMap, seed {}), {rounds} rounds of a, b, c, a' interleaved",
        episode.episode_id, n_steps, config.seed
    );
    for (name, t) in names.iter().zip(all.iter_mut()) {
        let (med, p90) = summary(t);
        println!("{name:<20} per step: median {med:>7.2} ms  p90 {p90:>7.2} ms");
    }
    let ratio = |x: usize| -> (f64, f64, f64) {
        let r: Vec<f64> = per_round[x]
            .iter()
            .zip(&per_round[0])
            .map(|(x, a)| x / a)
            .collect();
        let lo = r.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = r.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        (median(r), lo, hi)
    };
    for (label, x) in [
        ("b/a  (recording off)", 1),
        ("a'/a (noise)", 3),
        ("c/a  (recording to a file)", 2),
    ] {
        let (m, lo, hi) = ratio(x);
        println!("{label:<28} median over rounds {m:.3}  (rounds {lo:.3}..{hi:.3})");
    }
    println!(
        "recorder's own time per step with the file sink: median {:.2} ms over rounds; file {:.1} MB for {n_steps} steps",
        median(log_ms),
        bytes as f64 / 1e6
    );
    Ok(())
}
