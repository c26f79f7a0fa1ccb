//! The gamap command line: argument types and the dispatch of each subcommand to the library.

pub(crate) mod bench;
pub(crate) mod eval;
pub(crate) mod models;
pub(crate) mod record;
pub(crate) mod run;
pub(crate) mod score;
pub(crate) mod sim;
pub(crate) mod ui;

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::{Args, Parser, Subcommand};

use gamap::config::Config;

use bench::{
    BenchCommand, bench_detector, bench_perception, bench_preview, bench_render, bench_scene,
};
use eval::{EvalArgs, SweepArgs, eval, sweep};
use models::{AttrsArgs, ModelsCommand, attrs, models};
use record::RecordArgs;
use run::{RunArgs, demo, run};
use score::{ScoreArgs, score};
use sim::{SimCommand, sim};

/// Zero-shot object-goal navigation with Geometric-part and Affordance Maps.
#[derive(Parser)]
#[command(name = "gamap", version, about)]
pub(crate) struct Cli {
    #[command(subcommand)]
    pub(crate) command: Command,
}

#[derive(Subcommand)]
pub(crate) enum Command {
    /// The main job on the built-in default: one val-mini episode, its views and map.
    Demo {
        /// Where to write the demo's images.
        #[arg(long, default_value = "recordings/demo")]
        out: PathBuf,
        /// Where the demo's Rerun recording goes (default: --record recordings/demo.rrd).
        #[command(flatten)]
        record: RecordArgs,
        /// Another episode set than val-mini (e.g. HM3D's with --episodes and --scenes-dir).
        #[command(flatten)]
        episodes: EpisodesArgs,
        /// Episode id (default: val-mini's 1007-2, or the first episode of another set).
        #[arg(long)]
        episode: Option<String>,
    },
    /// The built-in simulator.
    #[command(subcommand)]
    Sim(SimCommand),
    /// Run one episode and print its outcome.
    Run(RunArgs),
    /// Evaluate a method on a split: resumable, parallel, with SR/SPL/DTS tables.
    Eval(Box<EvalArgs>),
    /// Ablation sweep: a grid of configs, each an eval folder, with a sweep.json/sweep.csv index.
    Sweep(SweepArgs),
    /// Print the default configuration as TOML (edit it and pass it with --config).
    Config,
    /// Score one image against a target's attributes with CLIP; write heat maps and the pyramid.
    Score(ScoreArgs),
    /// Benchmarks (release build).
    #[command(subcommand)]
    Bench(BenchCommand),
    /// The target's attribute lists: curated, cached, or asked of an LLM with the paper's prompts.
    Attrs(AttrsArgs),
    /// Downloadable ONNX models (CLIP): list, fetch, locate.
    #[command(subcommand)]
    Models(ModelsCommand),
    /// Interactive panel: edit attributes, prompts and knobs, run and step episodes, compare runs.
    Ui(ui::UiArgs),
}

/// Which episodes, and where their scenes are: the one argument group of `run`, `eval`,
/// `demo`, `sweep`, `ui` and `sim`.
#[derive(Args, Clone)]
pub(crate) struct EpisodesArgs {
    /// Split name (val, val-mini, calib) or gamap episode file path.
    #[arg(long, default_value = "val-mini")]
    pub(crate) split: String,
    /// An episode dataset in habitat's layout instead of --split: the split file
    /// (`objectnav_hm3d_v2/val/val.json.gz`) with its `content/<scene>.json.gz` beside it.
    /// Needs --scenes-dir.
    #[arg(long, value_name = "PATH", conflicts_with = "split")]
    pub(crate) episodes: Option<PathBuf>,
    /// Folder the episodes' scene ids are paths in (habitat's `data/scene_datasets`; a
    /// `data/scene_datasets/` prefix is dropped): the scenes are loaded from these files.
    #[arg(long, value_name = "DIR")]
    pub(crate) scenes_dir: Option<PathBuf>,
    /// Up axis of the scene files, z or y (default: z for HM3D-named files, y otherwise).
    #[arg(long, requires = "scenes_dir")]
    pub(crate) up: Option<String>,
}

impl EpisodesArgs {
    /// The episodes with their scene source.
    pub(crate) fn load(&self) -> Result<gamap::sim::episode::EpisodeSet> {
        use gamap::sim::episode::{EpisodeSet, load_split};
        let scenes = self.scene_source()?;
        let mut set = match &self.episodes {
            Some(path) => EpisodeSet::load_dataset(path)?,
            None => load_split(&self.split)?,
        };
        if let Some(scenes) = scenes {
            set.scenes = scenes;
        }
        Ok(set)
    }

    /// Where the scenes are when `--scenes-dir` says (`None`: the episode set's own, the
    /// built-in houses); refuses `--episodes` without `--scenes-dir` and a `--scenes-dir` that is
    /// not a folder, each with one sentence.
    pub(crate) fn scene_source(&self) -> Result<Option<gamap::sim::scene::SceneSource>> {
        if let (Some(path), None) = (&self.episodes, &self.scenes_dir) {
            anyhow::bail!(
                "--episodes {} needs --scenes-dir DIR, the folder its scene ids are paths in (habitat's data/scene_datasets)",
                path.display()
            );
        }
        let Some(dir) = &self.scenes_dir else {
            return Ok(None);
        };
        if !dir.is_dir() {
            anyhow::bail!(
                "--scenes-dir {} is not a folder; pass the folder the episodes' scene ids are paths in",
                dir.display()
            );
        }
        Ok(Some(gamap::sim::scene::SceneSource::files(
            dir,
            parse_up(self.up.as_deref())?,
        )))
    }

    /// A short name of the episodes for default output folders; scene files are marked so
    /// their records never land in a built-in split's folder (`val.json.gz` would be `val`).
    pub(crate) fn label(&self) -> String {
        let name = match &self.episodes {
            Some(path) => {
                let stem = path
                    .file_name()
                    .map_or_else(String::new, |n| n.to_string_lossy().into_owned());
                stem.trim_end_matches(".gz")
                    .trim_end_matches(".json")
                    .to_string()
            }
            None => self.split.clone(),
        };
        let name = name.replace(['/', '.'], "_");
        if self.scenes_dir.is_some() {
            format!("files-{name}")
        } else {
            name
        }
    }
}

/// A scene file's up axis from `--up`.
pub(crate) fn parse_up(text: Option<&str>) -> Result<Option<gamap::sim::scene::mesh::UpAxis>> {
    text.map(str::parse).transpose().map_err(anyhow::Error::msg)
}

/// Choices shared by `run` and `eval`; each overrides the config file's value.
#[derive(Args, Clone)]
pub(crate) struct MethodArgs {
    /// Config file (TOML; `gamap config` prints the defaults).
    #[arg(long)]
    pub(crate) config: Option<PathBuf>,
    /// Method: gamap, nearest-frontier (fbe), random, categorical (cow), value-map (vlfm).
    #[arg(long)]
    pub(crate) method: Option<String>,
    /// Perception backend: oracle (privileged perfect perception) or clip.
    #[arg(long)]
    pub(crate) perception: Option<String>,
    /// CLIP model directory (with --perception clip).
    #[arg(long)]
    pub(crate) model: Option<String>,
    /// Detector: oracle (privileged) or zero-shot.
    #[arg(long)]
    pub(crate) detector: Option<String>,
    /// Agent seed.
    #[arg(long)]
    pub(crate) seed: Option<u64>,
    /// Agent radius of scene files' navmeshes, metres (default: the agent's 0.18, habitat's;
    /// 0.15 for gamap's exported houses, see docs/scene-files.md).
    #[arg(long, value_name = "M")]
    pub(crate) navmesh_radius: Option<f64>,
}

impl MethodArgs {
    pub(crate) fn config(&self) -> Result<Config> {
        let mut config = Config::load_or_default(self.config.as_deref())?;
        if let Some(m) = &self.method {
            config.policy.method = m.parse()?;
        }
        if let Some(p) = &self.perception {
            config.perception.backend = p.parse()?;
        }
        if let Some(m) = &self.model {
            config.perception.model = m.clone();
        }
        if let Some(d) = &self.detector {
            config.detector.kind = d.parse()?;
        }
        if let Some(seed) = self.seed {
            config.seed = seed;
        }
        if let Some(r) = self.navmesh_radius {
            config.sim.navmesh_radius = Some(r);
        }
        config.validate()?;
        Ok(config)
    }
}

/// Parses the command line and runs the subcommand.
pub(crate) fn run_command_line() -> Result<()> {
    match Cli::parse().command {
        Command::Demo {
            out,
            record,
            episodes,
            episode,
        } => demo(&out, record, &episodes, episode.as_deref()),
        Command::Sim(cmd) => sim(cmd),
        Command::Run(args) => run(&args),
        Command::Eval(args) => eval(*args),
        Command::Sweep(args) => sweep(&args),
        Command::Config => {
            print!("{}", Config::default().to_toml());
            Ok(())
        }
        Command::Score(args) => score(&args),
        Command::Bench(BenchCommand::Render { house, frames }) => bench_render(house, frames),
        Command::Bench(BenchCommand::Perception(args)) => bench_perception(&args),
        Command::Bench(BenchCommand::Detector {
            split,
            episode,
            reps,
            config,
        }) => bench_detector(&split, &episode, reps, config.as_deref()),
        Command::Bench(BenchCommand::Preview {
            split,
            episode,
            edits,
        }) => bench_preview(&split, &episode, edits),
        Command::Bench(BenchCommand::Scene {
            scene,
            house,
            z,
            frames,
            separate_semantic_pass,
            no_occlusion_culling,
            sampler,
            psnr_frames,
        }) => bench_scene(
            &scene,
            &bench::SceneBench {
                house,
                z,
                frames,
                separate_semantic_pass,
                occlusion_culling: !no_occlusion_culling,
                sampler,
                psnr_frames,
            },
        ),
        Command::Attrs(args) => attrs(&args),
        Command::Models(cmd) => models(cmd),
        Command::Ui(args) => ui::main(&args),
    }
}

pub(crate) fn save<P, C>(image: &image::ImageBuffer<P, C>, path: &std::path::Path) -> Result<()>
where
    P: image::PixelWithColorType,
    [P::Subpixel]: image::EncodableLayout,
    C: std::ops::Deref<Target = [P::Subpixel]>,
{
    image
        .save(path)
        .with_context(|| format!("cannot write {}", path.display()))
}
