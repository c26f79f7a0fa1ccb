//! `gamap run` (one episode) and `gamap demo` (the main job on the built-in default).

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;

use gamap::agent::{Agent, StepTrace};
use gamap::config::{Config, DetectorKind};
use gamap::eval::runner::run_episode;
use gamap::eval::runner::{Fanout, StepObserver};
use gamap::observation::Observation;
use gamap::perception::PerceptionBackend;
use gamap::sim::env::Privileged;
use gamap::sim::world::World;

use super::record::{RecordArgs, finish_recording};
use super::{EpisodesArgs, MethodArgs, save};

#[derive(Args)]
pub(crate) struct RunArgs {
    #[command(flatten)]
    pub(crate) episodes: EpisodesArgs,
    /// Episode id.
    #[arg(long)]
    pub(crate) episode: String,
    #[command(flatten)]
    pub(crate) method: MethodArgs,
    #[command(flatten)]
    pub(crate) record: RecordArgs,
}

pub(crate) fn run(args: &RunArgs) -> Result<()> {
    let config = args.method.config()?;
    let set = args.episodes.load()?;
    let episode = set.episode(&args.episode)?;
    let mut recording = args.record.start(&episode.episode_id, &config)?;
    let observer = recording
        .as_mut()
        .map(|r| &mut r.recorder as &mut dyn StepObserver);
    let run = run_episode(&config, &set, episode, observer)?;
    let r = &run.record;
    println!(
        "episode {} ({} in {}): method {} -> success={} SPL={:.3} SoftSPL={:.3} DTS={:.2} m steps={} path={:.2} m failure={}",
        r.episode_id,
        r.category,
        r.scene_id,
        r.method,
        r.metrics.success,
        r.metrics.spl,
        r.metrics.soft_spl,
        r.metrics.dts,
        r.metrics.steps,
        r.metrics.path_length,
        r.failure.map_or("none".to_string(), |f| f.to_string())
    );
    finish_recording(recording)
}

/// Collects what the demo shows: the trajectory, the first view, the view at detection and
/// the GA map figure (the panel preview's picture) of the last step that chose a frontier.
pub(crate) struct DemoObserver {
    pub(crate) path: Vec<nalgebra::Point2<f64>>,
    pub(crate) first_view: Option<image::RgbImage>,
    pub(crate) detection_view: Option<image::RgbImage>,
    pub(crate) ga_map: Option<image::RgbImage>,
    trails: gamap::viz::pictures::StoreyTrails,
    scale: gamap::perception::ScoreScale,
    /// A step chose a frontier.
    explored: bool,
}

impl DemoObserver {
    /// Pictures of a run under `config` (its model's score scale).
    pub(crate) fn new(config: &Config) -> Self {
        Self {
            path: Vec::new(),
            first_view: None,
            detection_view: None,
            ga_map: None,
            trails: Default::default(),
            scale: gamap::perception::scale::scale_for(&config.perception),
            explored: false,
        }
    }
}

impl StepObserver for DemoObserver {
    fn on_step(
        &mut self,
        obs: &Observation,
        trace: &StepTrace,
        agent: &Agent,
        _truth: &Privileged<'_>,
    ) {
        self.path.push(obs.pose.position());
        let rgb = || {
            image::RgbImage::from_raw(obs.intrinsics.width, obs.intrinsics.height, obs.rgb.clone())
        };
        if self.first_view.is_none() {
            self.first_view = rgb();
        }
        if self.detection_view.is_none() && trace.detection.is_some() {
            self.detection_view = rgb();
        }
        let trail = self.trails.push(trace);
        // The last step that chose among frontiers (its frontiers, the chosen one, the plan
        // and goal are what the picture is for); every step until one does, so an episode
        // that never chose one still ends with its last step's picture.
        if trace.chosen_frontier.is_some() || !self.explored {
            self.explored |= trace.chosen_frontier.is_some();
            self.ga_map = Some(gamap::viz::pictures::step_figure(
                trace,
                agent,
                trail,
                &self.scale,
            ));
        }
    }
}

/// One phrase naming where scores and detections come from.
pub(crate) fn describe_perception(config: &Config) -> String {
    let scores = match config.perception.backend {
        PerceptionBackend::Oracle => "privileged oracle scores".to_string(),
        PerceptionBackend::Clip => format!(
            "{} scorer on {}",
            gamap::perception::scorer_name(&config.perception),
            config.perception.model
        ),
    };
    let detection = match config.detector.kind {
        DetectorKind::Oracle => "privileged oracle detection".to_string(),
        DetectorKind::ZeroShot => {
            format!(
                "zero-shot detection of the {}",
                config.detector.query.name()
            )
        }
    };
    format!("{scores}, {detection}")
}

pub(crate) fn demo(
    out: &std::path::Path,
    mut record: RecordArgs,
    episodes: &EpisodesArgs,
    episode: Option<&str>,
) -> Result<()> {
    let set = episodes.load()?;
    let built_in_default = episodes.episodes.is_none() && episodes.split == "val-mini";
    // A plant 6.8 m away along the floor, so the map has to guide the search; one the default
    // (sim-clip-2, zero-shot detection) solves, so the demo shows a whole search (SPL 0.824 in
    // 66 steps). Failures are for `gamap eval` and the result tables of docs/results.md. Until
    // 2026-12-18 (sim-clip) it was 1004-2, a chair the new default misses.
    let episode = match episode {
        Some(id) => set.episode(id)?,
        None if built_in_default && episodes.scenes_dir.is_none() => set.episode("1007-2")?,
        None => set
            .episodes
            .first()
            .context("the episode set has no episodes")?,
    };
    let config = Config::default();
    if record.record.is_none() && !record.spawn && record.connect.is_none() {
        record.record = Some(PathBuf::from("recordings/demo.rrd"));
    }
    let mut recording = record.start(&episode.episode_id, &config)?;
    let mut seen = DemoObserver::new(&config);
    let mut observers: Vec<&mut dyn StepObserver> = vec![&mut seen];
    if let Some(r) = recording.as_mut() {
        observers.push(&mut r.recorder);
    }
    let run = run_episode(&config, &set, episode, Some(&mut Fanout(observers)))?;
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    let world = World::load(&set.scenes, &episode.scene_id, &config.sim)?;
    let map = world.episode_map(&set, episode, &seen.path, 40.0);
    let legend = world.episode_map_legend(episode.category()?);
    save(
        &gamap::viz::pictures::with_legend(&map, &legend),
        &out.join("map.png"),
    )?;
    for (name, img) in [
        ("first_view.png", &seen.first_view),
        ("detection_view.png", &seen.detection_view),
        ("gamap.png", &seen.ga_map),
    ] {
        if let Some(img) = img {
            save(img, &out.join(name))?;
        }
    }
    let r = &run.record;
    println!(
        "episode {} in {}: find a {} ({:.2} m away along the floor)",
        r.episode_id, r.scene_id, r.category, r.metrics.start_distance
    );
    println!(
        "GAMap (N_a={}, N_g={}, L={}, {}): success={} SPL={:.3} steps={} path={:.2} m failure={}",
        config.attributes.affordances,
        config.attributes.geometric,
        config.perception.levels,
        describe_perception(&config),
        r.metrics.success,
        r.metrics.spl,
        r.metrics.steps,
        r.metrics.path_length,
        r.failure.map_or("none".into(), |f| f.to_string())
    );
    println!(
        "wrote {0}/map.png (trajectory), {0}/gamap.png (GA score map), {0}/first_view.png, {0}/detection_view.png",
        out.display()
    );
    finish_recording(recording)
}
