//! The gamap command line: parse, load, call the library, print.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::{Args, Parser, Subcommand};

use gamap::agent::{Agent, StepTrace};
use gamap::config::{Config, DetectorKind, Method, PerceptionBackend, Precision, ScorerKind};
use gamap::eval::harness::{Progress, RunOptions, Shard, merge, run_episodes_with};
use gamap::eval::results::ResultsFile;
use gamap::eval::runner::StepObserver;
use gamap::eval::runner::run_episode;
use gamap::eval::summary::write_summary;
use gamap::geometry::{Pose2, camera_from_agent};
use gamap::observation::{Action, Observation};
use gamap::rng::SimRng;
use gamap::sim::env::Privileged;
use gamap::sim::env::{SimConfig, Simulator};
use gamap::sim::episode::{EpisodeSet, load_split, split_path};
use gamap::sim::generate::{SplitSpec, generate_split};
use gamap::sim::house::generate_house;
use gamap::sim::map_image::{episode_map, episode_map_with_path};
use gamap::sim::nav::{NavGrid, NavParams};
use gamap::sim::render::{Frame, Renderer};
use gamap::sim::shortest_path::PrivilegedShortestPathAgent;
use gamap::viz::{FailureRecorder, RecorderOptions, RerunRecorder, Sink};

/// Zero-shot object-goal navigation with Geometric-part and Affordance Maps.
#[derive(Parser)]
#[command(name = "gamap", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// The main job on the built-in default: one val-mini episode, its views and map.
    Demo {
        /// Where to write the demo's images.
        #[arg(long, default_value = "recordings/demo")]
        out: PathBuf,
        /// Where the demo's Rerun recording goes (default: --record recordings/demo.rrd).
        #[command(flatten)]
        record: RecordArgs,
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
    Ui(gamap::ui::cli::UiArgs),
}

#[derive(Subcommand)]
enum ModelsCommand {
    /// The registry's models and whether each is downloaded and verified.
    List,
    /// Download a model (resumable; verified against pinned sha256 digests).
    Fetch {
        /// Registry name (see `gamap models list`).
        name: String,
        /// Put the files in this folder instead of the user cache.
        #[arg(long, value_name = "DIR")]
        dir: Option<PathBuf>,
    },
    /// Print the folder of a downloaded, verified model.
    Path {
        /// Registry name or model folder.
        name: String,
    },
}

#[derive(Args)]
struct AttrsArgs {
    /// Target object (a goal category such as chair, or any object name when asking an LLM).
    #[arg(long)]
    target: String,
    /// N_a: affordance attributes (default: the config's).
    #[arg(long)]
    na: Option<usize>,
    /// N_g: geometric-part attributes (default: the config's).
    #[arg(long)]
    ng: Option<usize>,
    /// Ask the OpenAI-compatible server at this base URL (e.g. http://127.0.0.1:11434/v1).
    #[arg(long, value_name = "URL")]
    llm: Option<String>,
    /// Model name for the LLM (overrides [llm] model).
    #[arg(long)]
    model: Option<String>,
    /// Folder with system.txt / affordance.txt / geometric.txt replacing the built-in prompts.
    #[arg(long, value_name = "DIR")]
    prompts: Option<PathBuf>,
    /// Ask the LLM even if an answer is cached, and cache nothing.
    #[arg(long)]
    no_cache: bool,
    /// Print JSON (the attribute set, its cache file and notes).
    #[arg(long)]
    json: bool,
    /// Config file (TOML; its [attributes] and [llm] sections apply).
    #[arg(long)]
    config: Option<PathBuf>,
}

#[derive(Args)]
struct ScoreArgs {
    /// RGB image (PNG).
    #[arg(long)]
    image: PathBuf,
    /// Target category (chair, sofa, bed, toilet, tv_monitor, plant).
    #[arg(long)]
    target: String,
    /// Pyramid levels L (1 + 4 + 16 patches for 3).
    #[arg(long, default_value_t = 3)]
    levels: usize,
    /// Scorer: patch, gradient or both.
    #[arg(long, default_value = "patch")]
    method: String,
    /// Model directory (default: the config's `[perception] model`).
    #[arg(long)]
    model: Option<String>,
    /// N_a: affordance attributes from the curated list.
    #[arg(long, default_value_t = 1)]
    affordances: usize,
    /// N_g: geometric-part attributes from the curated list.
    #[arg(long, default_value_t = 3)]
    geometric: usize,
    /// ONNX Runtime threads.
    #[arg(long, default_value_t = 2)]
    threads: usize,
    /// Use the model's int8 encoders.
    #[arg(long)]
    int8: bool,
    /// Fixed colour scale of the heat maps, MIN,MAX (raw CLIP cosines sit around 0.15-0.35).
    #[arg(long, default_value = "0.15,0.35")]
    scale: String,
    /// Output folder.
    #[arg(long)]
    out: PathBuf,
}

/// Choices shared by `run` and `eval`; each overrides the config file's value.
#[derive(Args, Clone)]
struct MethodArgs {
    /// Config file (TOML; `gamap config` prints the defaults).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Method: gamap, nearest-frontier (fbe), random, categorical (cow), value-map (vlfm).
    #[arg(long)]
    method: Option<String>,
    /// Perception backend: oracle (privileged perfect perception) or clip.
    #[arg(long)]
    perception: Option<String>,
    /// CLIP model directory (with --perception clip).
    #[arg(long)]
    model: Option<String>,
    /// Detector: oracle (privileged) or zero-shot.
    #[arg(long)]
    detector: Option<String>,
    /// Agent seed.
    #[arg(long)]
    seed: Option<u64>,
}

impl MethodArgs {
    fn config(&self) -> Result<Config> {
        let mut config = match &self.config {
            Some(path) => Config::load(path)?,
            None => Config::default(),
        };
        if let Some(m) = &self.method {
            config.policy.method = m.parse::<Method>().map_err(anyhow::Error::msg)?;
        }
        if let Some(p) = &self.perception {
            config.perception.backend = match p.as_str() {
                "oracle" => PerceptionBackend::Oracle,
                "clip" => PerceptionBackend::Clip,
                other => bail!("unknown perception backend '{other}': use oracle or clip"),
            };
        }
        if let Some(m) = &self.model {
            config.perception.model = m.clone();
        }
        if let Some(d) = &self.detector {
            config.detector.kind = match d.as_str() {
                "oracle" => DetectorKind::Oracle,
                "zero-shot" => DetectorKind::ZeroShot,
                other => bail!("unknown detector '{other}': use oracle or zero-shot"),
            };
        }
        if let Some(seed) = self.seed {
            config.seed = seed;
        }
        Ok(config)
    }
}

#[derive(Args)]
struct RunArgs {
    /// Split name or episode file path.
    #[arg(long, default_value = "val-mini")]
    split: String,
    /// Episode id.
    #[arg(long)]
    episode: String,
    #[command(flatten)]
    method: MethodArgs,
    #[command(flatten)]
    record: RecordArgs,
}

/// Rerun sinks (at most one); without any, nothing is recorded and nothing is paid.
#[derive(Args, Clone, Default)]
struct RecordArgs {
    /// Save a Rerun recording of every step to this file (open it with `rerun FILE.rrd`).
    #[arg(long, value_name = "FILE.rrd", conflicts_with_all = ["spawn", "connect"])]
    record: Option<PathBuf>,
    /// Spawn the Rerun viewer (`rerun` on PATH, from `pip install rerun-sdk==0.36.3`) and stream to it.
    #[arg(long, conflicts_with = "connect")]
    spawn: bool,
    /// Stream to a running Rerun viewer or server, e.g. rerun+http://127.0.0.1:9876/proxy.
    #[arg(long, value_name = "URL")]
    connect: Option<String>,
    /// Log the map layers every N steps (frontiers, goal and path are logged every step).
    #[arg(long, value_name = "N", default_value_t = 1)]
    map_every: usize,
    /// Record only steps 0..=STEP (the episode still runs to its end): a smaller file, e.g. for
    /// the web viewer, whose memory budget a whole long episode can exceed.
    #[arg(long, value_name = "STEP")]
    record_until: Option<usize>,
}

impl RecordArgs {
    /// The sink asked for, if any.
    fn sink(&self) -> Option<Sink> {
        if let Some(path) = &self.record {
            Some(Sink::File(path.clone()))
        } else if self.spawn {
            Some(Sink::Spawn)
        } else {
            self.connect.clone().map(Sink::Connect)
        }
    }

    /// A recorder for the sink asked for; `None` when recording is off.
    fn recorder(&self, name: &str, config: &Config) -> Result<Option<RerunRecorder>> {
        let Some(sink) = self.sink() else {
            return Ok(None);
        };
        let options = RecorderOptions {
            map_every: self.map_every.max(1),
            last_step: self.record_until,
            ..RecorderOptions::default()
        };
        Ok(Some(RerunRecorder::new(&sink, name, config, options)?))
    }
}

/// Passes every step to several observers (the demo's picture collector and the recorder).
struct Fanout<'a>(Vec<&'a mut dyn StepObserver>);

impl StepObserver for Fanout<'_> {
    fn on_step(
        &mut self,
        observation: &Observation,
        trace: &StepTrace,
        agent: &Agent,
        truth: &Privileged<'_>,
    ) {
        for o in &mut self.0 {
            o.on_step(observation, trace, agent, truth);
        }
    }

    fn on_end(
        &mut self,
        record: &gamap::eval::results::EpisodeRecord,
        facts: &gamap::eval::failure::EpisodeFacts,
    ) {
        for o in &mut self.0 {
            o.on_end(record, facts);
        }
    }
}

/// Flushes a recorder and says where its recording went.
fn finish_recording(recorder: Option<RerunRecorder>, sink: Option<Sink>) -> Result<()> {
    let (Some(recorder), Some(sink)) = (recorder, sink) else {
        return Ok(());
    };
    let stats = recorder.finish()?;
    let cost = format!(
        "{} steps, {:.1} ms per step of logging",
        stats.steps,
        stats.ms_per_step()
    );
    match sink {
        Sink::File(path) if !path.exists() => println!(
            "recording is off (the RERUN environment variable disables it): nothing written to {}",
            path.display()
        ),
        Sink::File(path) => {
            let mb = std::fs::metadata(&path).map_or(0.0, |m| m.len() as f64 / 1e6);
            println!(
                "recorded {} ({mb:.1} MB, {cost}); open it with: rerun {}",
                path.display(),
                path.display()
            );
        }
        Sink::Spawn => println!("streamed to the spawned Rerun viewer ({cost})"),
        Sink::Connect(url) => println!("streamed to {url} ({cost})"),
    }
    Ok(())
}

#[derive(Args)]
struct EvalArgs {
    #[command(subcommand)]
    action: Option<EvalAction>,
    /// Split name or episode file path.
    #[arg(long, default_value = "val-mini")]
    split: String,
    /// Output folder (episodes.jsonl, summary.md, summary.json); rerun to resume.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Worker threads (default: all cores).
    #[arg(long)]
    jobs: Option<usize>,
    /// Run only shard k of N (1-based, e.g. 2/4), for array jobs; combine with `eval merge`.
    #[arg(long)]
    shard: Option<String>,
    /// Run only the first N episodes of the split.
    #[arg(long)]
    limit: Option<usize>,
    /// No progress line.
    #[arg(long)]
    quiet: bool,
    /// Keep a Rerun recording of each failed episode run now, as DIR/<episode id>.rrd
    /// (default DIR: OUT/recordings); successful episodes leave no file.
    #[arg(long, value_name = "DIR", num_args = 0..=1)]
    record_failures: Option<Option<PathBuf>>,
    #[command(flatten)]
    method: MethodArgs,
}

#[derive(Args)]
struct SweepArgs {
    /// Axes of one group, crossed, e.g. `na=0..3,ng=0..3` (ranges inclusive) or
    /// `fusion=max,average,replacement`; axes: na, ng, levels, level-aggregation, fusion, scorer,
    /// guidance. Repeat for groups run one after the other (not crossed).
    #[arg(long, required = true, value_name = "AXIS=VALUES,...")]
    axes: Vec<String>,
    /// Split name or episode file path.
    #[arg(long, default_value = "val-mini")]
    split: String,
    /// Sweep folder: base.toml, one eval folder per point, sweep.json, sweep.csv; rerun to resume.
    #[arg(long)]
    out: PathBuf,
    /// Worker threads per point (default: all cores).
    #[arg(long)]
    jobs: Option<usize>,
    /// Run only the first N episodes of the split at every point.
    #[arg(long)]
    limit: Option<usize>,
    /// No progress line.
    #[arg(long)]
    quiet: bool,
    /// The base config every point starts from.
    #[command(flatten)]
    method: MethodArgs,
}

#[derive(Subcommand)]
enum EvalAction {
    /// Combine shard folders into one and summarise.
    Merge {
        /// Output folder.
        #[arg(long)]
        out: PathBuf,
        /// Shard folders.
        #[arg(required = true)]
        dirs: Vec<PathBuf>,
    },
    /// Measure the zero-shot detector's precision and first-detection accuracy over a grid of
    /// thresholds on a tuning split (never on val), and print the model's [detection] section.
    CalibrateDetector(CalibrateArgs),
}

#[derive(Args)]
struct CalibrateArgs {
    /// Tuning split (houses unseen by training and by val).
    #[arg(long, default_value = "calib")]
    split: String,
    /// Only the first N episodes.
    #[arg(long)]
    limit: Option<usize>,
    /// Episodes run at once (default: all cores).
    #[arg(long)]
    jobs: Option<usize>,
    /// Lowest, highest threshold and their count.
    #[arg(long, num_args = 3, value_names = ["LO", "HI", "N"], default_values = ["0.0", "0.8", "41"])]
    grid: Vec<f32>,
    /// Write the full measurement here as JSON.
    #[arg(long, value_name = "FILE.json")]
    out: Option<PathBuf>,
    #[command(flatten)]
    method: MethodArgs,
}

#[derive(Subcommand)]
enum SimCommand {
    /// Render one view of a house: rgb.png, depth.png (16-bit mm), instance.png, part.png.
    Render(RenderArgs),
    /// List the episodes of a split.
    Episodes {
        /// Split name (val-mini, val) or episode file path.
        #[arg(long, default_value = "val-mini")]
        split: String,
    },
    /// Top-down map of an episode's house with its start, goals and view points.
    Map {
        /// Split name or episode file path.
        #[arg(long, default_value = "val-mini")]
        split: String,
        /// Episode id (default: the split's first).
        #[arg(long)]
        episode: Option<String>,
        /// Output PNG.
        #[arg(long, default_value = "map.png")]
        out: PathBuf,
    },
    /// Describe a generated house.
    House {
        /// House seed.
        #[arg(long)]
        seed: u64,
    },
    /// Regenerate a committed split (val, val-mini) into data/episodes/.
    Split {
        /// Split name.
        #[arg(long)]
        name: String,
        /// Output file (default: data/episodes/NAME.json.gz).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Run the privileged shortest-path agent over a split: the ceiling SR/SPL.
    Oracle {
        /// Split name or episode file path.
        #[arg(long, default_value = "val-mini")]
        split: String,
    },
    /// Training patches for the project's own image-text model: views cut into the pyramid,
    /// square PNGs at the model's input size, ground-truth part/category fractions as JSONL.
    Dataset(DatasetArgs),
}

#[derive(Args)]
struct DatasetArgs {
    /// House seeds as START..END (end exclusive); the evaluation houses 1000..1050 are refused.
    #[arg(long, default_value = "0..300")]
    houses: String,
    /// Views rendered per house.
    #[arg(long, default_value_t = 8)]
    views_per_house: usize,
    /// Pyramid levels (level k has 4^(k-1) patches).
    #[arg(long, default_value_t = 3)]
    levels: usize,
    /// Side of the saved square patches (the model's input size).
    #[arg(long, default_value_t = 64)]
    size: u32,
    /// Seed of the view poses.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Share of views aimed at an object (1-3 m away); the rest face a random direction.
    #[arg(long, default_value_t = 0.5)]
    aimed: f64,
    /// Allow houses of the evaluation splits (for evaluation-only data).
    #[arg(long)]
    allow_eval_houses: bool,
    /// Output folder (keep it outside the repository).
    #[arg(long)]
    out: PathBuf,
}

#[derive(Args)]
struct RenderArgs {
    /// House seed.
    #[arg(long, default_value_t = 1000)]
    house: u64,
    /// Agent X in metres (default: a navigable point drawn from the house seed).
    #[arg(long, allow_hyphen_values = true)]
    x: Option<f64>,
    /// Agent Y in metres.
    #[arg(long, allow_hyphen_values = true)]
    y: Option<f64>,
    /// Heading in degrees, counter-clockwise from +X.
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    yaw_deg: f64,
    /// Image width.
    #[arg(long, default_value_t = 640)]
    width: u32,
    /// Image height.
    #[arg(long, default_value_t = 480)]
    height: u32,
    /// Horizontal field of view in degrees.
    #[arg(long, default_value_t = 79.0)]
    hfov: f64,
    /// Output folder.
    #[arg(long, default_value = "render")]
    out: PathBuf,
}

#[derive(Subcommand)]
enum BenchCommand {
    /// Rendered 640×480 RGB-D frames per second on one core.
    Render {
        /// House seed.
        #[arg(long, default_value_t = 1000)]
        house: u64,
        /// Frames to render.
        #[arg(long, default_value_t = 300)]
        frames: usize,
    },
    /// The CLIP patch pyramid per frame (preprocessing + batched inference + aggregation),
    /// beside the Python onnxruntime peer on the same model and image.
    Perception(BenchPerceptionArgs),
}

#[derive(Args)]
struct BenchPerceptionArgs {
    /// Model directory.
    #[arg(long)]
    model: String,
    /// RGB image (PNG), e.g. a 640×480 frame.
    #[arg(long)]
    image: PathBuf,
    /// Pyramid levels.
    #[arg(long, default_value_t = 3)]
    levels: usize,
    /// Timed frames.
    #[arg(long, default_value_t = 20)]
    reps: usize,
    /// ONNX Runtime threads (both sides).
    #[arg(long, default_value_t = 2)]
    threads: usize,
    /// Use the model's int8 encoders (both sides).
    #[arg(long)]
    int8: bool,
    /// Python interpreter for the peer (default: .venv/bin/python if it has the packages, else python3).
    #[arg(long)]
    python: Option<PathBuf>,
    /// The peer script.
    #[arg(long, default_value = "scripts/clip/bench_ort.py")]
    peer: PathBuf,
    /// Skip the Python peer.
    #[arg(long)]
    no_peer: bool,
}

fn main() -> Result<()> {
    match Cli::parse().command {
        Command::Demo { out, record } => demo(&out, record),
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
        Command::Attrs(args) => attrs(&args),
        Command::Models(cmd) => models(cmd),
        Command::Ui(args) => gamap::ui::cli::main(&args),
    }
}

fn models(cmd: ModelsCommand) -> Result<()> {
    use gamap::models::fetch::{FetchOptions, fetch};
    use gamap::models::{
        BASE_URL_ENV, ModelStatus, Registry, model_status, models_root, resolve_model_dir,
    };
    let registry = Registry::load()?;
    match cmd {
        ModelsCommand::List => {
            let root = models_root();
            for m in &registry.models {
                let status = match root.as_ref().map(|r| model_status(m, &r.join(&m.name))) {
                    Some(ModelStatus::Verified) => "verified".to_string(),
                    Some(ModelStatus::Unverified(why)) => format!("downloaded, unverified ({why})"),
                    Some(ModelStatus::Partial) => "partly downloaded".to_string(),
                    Some(ModelStatus::Missing) | None => "not downloaded".to_string(),
                };
                println!("{:<20} {:<28} {}", m.name, status, m.description);
            }
            match root {
                Some(r) => println!("models folder: {}", r.display()),
                None => println!("models folder: none (set GAMAP_CACHE_DIR or HOME)"),
            }
            Ok(())
        }
        ModelsCommand::Fetch { name, dir } => {
            let options = FetchOptions {
                dir,
                base_url: std::env::var(BASE_URL_ENV).ok(),
                progress: true,
                stall_timeout: None,
            };
            let started = Instant::now();
            let report = fetch(&registry, &name, models_root().as_deref(), &options)?;
            for f in &report.files {
                let how = if f.already_present {
                    "already there".to_string()
                } else if f.resumed_from > 0 {
                    format!(
                        "resumed at {:.1} MB, {:.1} MB downloaded",
                        f.resumed_from as f64 / 1e6,
                        f.downloaded as f64 / 1e6
                    )
                } else {
                    format!("{:.1} MB downloaded", f.downloaded as f64 / 1e6)
                };
                let check = if f.pinned {
                    "verified"
                } else {
                    "NOT verified: no pinned digest"
                };
                println!("{:<16} {how}; sha256 {} ({check})", f.name, f.sha256);
            }
            if report.verified {
                println!(
                    "{} is ready in {} ({:.1} s)",
                    report.model,
                    report.dir.display(),
                    started.elapsed().as_secs_f64()
                );
            } else {
                eprintln!(
                    "warning: {} is downloaded to {} but not verified: check the digests above against the files' pages on the source, pin them (sha256 = \"...\") in a copy of models/registry.toml named by GAMAP_MODELS_REGISTRY, and run this command again; until then use the folder path itself",
                    report.model,
                    report.dir.display()
                );
            }
            Ok(())
        }
        ModelsCommand::Path { name } => {
            println!("{}", resolve_model_dir(&name)?.display());
            Ok(())
        }
    }
}

fn attrs(args: &AttrsArgs) -> Result<()> {
    use gamap::attributes::{CacheMode, Provenance, resolve};
    use gamap::config::AttributeSource;
    let mut config = match &args.config {
        Some(path) => Config::load(path)?,
        None => Config::default(),
    };
    if let Some(n) = args.na {
        config.attributes.affordances = n;
    }
    if let Some(n) = args.ng {
        config.attributes.geometric = n;
    }
    if let Some(url) = &args.llm {
        config.attributes.source = AttributeSource::Llm;
        config.llm.base_url = url.clone();
    }
    if let Some(model) = &args.model {
        config.llm.model = model.clone();
    }
    if let Some(dir) = &args.prompts {
        config.llm.prompts_dir = Some(dir.clone());
    }
    let mode = if args.no_cache {
        CacheMode::Bypass
    } else {
        CacheMode::Use
    };
    let resolved = resolve(&config, &args.target, mode)?;
    for note in &resolved.notes {
        eprintln!("note: {note}");
    }
    let set = &resolved.set;
    if args.json {
        let json = serde_json::json!({
            "attributes": set,
            "cache_file": resolved.cache_file,
            "notes": resolved.notes,
        });
        println!("{}", serde_json::to_string_pretty(&json)?);
        return Ok(());
    }
    let origin = match &set.provenance {
        Provenance::CuratedDefault => "curated offline lists".to_string(),
        Provenance::Llm { model } => format!("LLM {model} at {}", config.llm.base_url),
        Provenance::Cache { model } => format!("cached answer of LLM {model}"),
        Provenance::Edited => "edited".to_string(),
    };
    println!("target: {}", set.target);
    println!("source: {origin}");
    println!(
        "affordances ({}): {}",
        set.affordances.len(),
        set.affordances.join(", ")
    );
    println!(
        "geometric parts ({}): {}",
        set.geometric.len(),
        set.geometric.join(", ")
    );
    if let Some(path) = &resolved.cache_file {
        println!("cache file: {}", path.display());
    }
    Ok(())
}

fn sim(cmd: SimCommand) -> Result<()> {
    match cmd {
        SimCommand::Render(args) => render(&args),
        SimCommand::Episodes { split } => {
            let set = load_split(&split)?;
            println!(
                "{:<10} {:<18} {:<11} {:>9} {:>9}",
                "episode", "scene", "target", "geodesic", "euclid"
            );
            for e in &set.episodes {
                println!(
                    "{:<10} {:<18} {:<11} {:>8.2}m {:>8.2}m",
                    e.episode_id,
                    e.scene_id,
                    e.object_category,
                    e.info.geodesic_distance,
                    e.info.euclidean_distance
                );
            }
            println!(
                "{} episodes in {}",
                set.episodes.len(),
                split_path(&split)?.display()
            );
            Ok(())
        }
        SimCommand::Map {
            split,
            episode,
            out,
        } => {
            let set = load_split(&split)?;
            let episode = match episode {
                Some(id) => set.episode(&id)?.clone(),
                None => set
                    .episodes
                    .first()
                    .context("the split has no episodes")?
                    .clone(),
            };
            let sim = Simulator::for_scene(&episode.scene_id, SimConfig::default())?;
            let truth = sim.privileged();
            let image = episode_map(truth.house(), truth.nav(), &set, &episode, 40.0);
            save(&image, &out)?;
            println!(
                "wrote {} (episode {}, target {})",
                out.display(),
                episode.episode_id,
                episode.object_category
            );
            Ok(())
        }
        SimCommand::House { seed } => {
            let house = generate_house(seed);
            println!("{}", house.summary());
            Ok(())
        }
        SimCommand::Split { name, out } => {
            let spec = SplitSpec::named(&name)
                .with_context(|| format!("unknown split '{name}': use val or val-mini"))?;
            let t = Instant::now();
            let set = generate_split(&spec);
            let out = out.unwrap_or_else(|| PathBuf::from(format!("data/episodes/{name}.json.gz")));
            set.save(&out)?;
            println!(
                "wrote {} episodes over {} houses to {} in {:.1} s",
                set.episodes.len(),
                spec.house_seeds.len(),
                out.display(),
                t.elapsed().as_secs_f64()
            );
            Ok(())
        }
        SimCommand::Dataset(args) => dataset(&args),
        SimCommand::Oracle { split } => {
            let set = load_split(&split)?;
            let (mut success, mut spl, mut n) = (0usize, 0.0, 0usize);
            for episode in &set.episodes {
                let m = run_shortest_path(&set, episode)?;
                n += 1;
                success += usize::from(m.success);
                spl += m.spl;
                println!(
                    "{:<10} success={} spl={:.3} steps={}",
                    episode.episode_id, m.success, m.spl, m.steps
                );
            }
            println!(
                "SR {:.3}  SPL {:.3}  over {n} episodes",
                success as f64 / n as f64,
                spl / n as f64
            );
            Ok(())
        }
    }
}

fn run(args: &RunArgs) -> Result<()> {
    let config = args.method.config()?;
    let set = load_split(&args.split)?;
    let episode = set.episode(&args.episode)?;
    let mut recorder = args.record.recorder(&episode.episode_id, &config)?;
    let observer = recorder.as_mut().map(|r| r as &mut dyn StepObserver);
    let run = run_episode(&config, &set, episode, observer)?;
    let r = &run.record;
    println!(
        "episode {} ({} in {}): method {} -> success={} SPL={:.3} SoftSPL={:.3} DTS={:.2} m steps={} path={:.2} m failure={}",
        r.episode_id,
        r.category,
        r.scene_id,
        r.method,
        r.success,
        r.spl,
        r.soft_spl,
        r.dts,
        r.steps,
        r.path_length,
        r.failure.map_or("none".to_string(), |f| f.to_string())
    );
    finish_recording(recorder, args.record.sink())
}

fn calibrate_detector(args: CalibrateArgs) -> Result<()> {
    use gamap::eval::calibrate::{calibrate, threshold_grid};
    let config = args.method.config()?;
    let set = load_split(&args.split)?;
    let episodes: Vec<_> = set
        .episodes
        .iter()
        .take(args.limit.unwrap_or(usize::MAX))
        .collect();
    let count = args.grid[2];
    if !(count >= 1.0 && count.fract() == 0.0) {
        bail!("--grid LO HI N needs a whole number N of at least 1, not {count}");
    }
    let thresholds = threshold_grid(args.grid[0], args.grid[1], count as usize);
    let jobs = args
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let result = calibrate(
        &config,
        &set,
        &episodes,
        &gamap::config::DetectionQuery::ALL,
        &thresholds,
        jobs,
    )?;
    print!("{}", result.table());
    // The manifest entry records the negatives, so a changed vocabulary asks for recalibration.
    fn negatives_line(negatives: &[String]) -> String {
        if negatives.is_empty() {
            return String::new();
        }
        let quoted: Vec<String> = negatives.iter().map(|n| format!("{n:?}")).collect();
        format!("negatives = [{}]\n", quoted.join(", "))
    }
    if let Some(path) = &args.out {
        std::fs::write(path, serde_json::to_string_pretty(&result)?)
            .with_context(|| format!("cannot write {}", path.display()))?;
    }
    println!(
        "\n# add to the model's model.toml (the default [detector] query is {}):",
        config.detector.query.name()
    );
    for q in &result.queries {
        let row = q.best_row();
        println!(
            "[[detection]]\nquery = \"{}\"\nlevels = {}\nmin_pixels = {}\nthreshold = {:.3}\n{}calibrated_by = \"gamap eval calibrate-detector --split {}: {} episodes, {} frames; first detection on the goal in {} episodes, elsewhere in {}, none in {}; frame precision {:.3}, recall {:.3}\"",
            q.query.name(),
            q.levels,
            q.min_pixels,
            row.threshold,
            negatives_line(&config.detector.negatives),
            args.split,
            result.episodes,
            result.frames,
            row.first_correct,
            row.first_false,
            row.never,
            row.precision(),
            row.recall()
        );
    }
    Ok(())
}

fn eval(args: EvalArgs) -> Result<()> {
    if let Some(EvalAction::CalibrateDetector(c)) = args.action {
        return calibrate_detector(c);
    }
    if let Some(EvalAction::Merge { out, dirs }) = args.action {
        let report = merge(&dirs, &out)?;
        let summary = write_summary(&out)?;
        println!("{}", summary.to_markdown());
        println!(
            "merged {} records ({} duplicates) into {}",
            report.written,
            report.duplicates,
            out.display()
        );
        return Ok(());
    }
    let config = args.method.config()?;
    let set = load_split(&args.split)?;
    let out = args.out.unwrap_or_else(|| {
        PathBuf::from(format!(
            "results/{}-{}-{}",
            args.split.replace(['/', '.'], "_"),
            config.policy.method.name(),
            config.hash()
        ))
    });
    let shard = args
        .shard
        .as_deref()
        .map(str::parse::<Shard>)
        .transpose()
        .map_err(anyhow::Error::msg)?;
    let episodes: Vec<_> = set
        .episodes
        .iter()
        .take(args.limit.unwrap_or(usize::MAX))
        .cloned()
        .collect();
    let results = ResultsFile::open(&out)?;
    std::fs::write(out.join("config.toml"), config.to_toml())
        .with_context(|| format!("cannot write {}", out.join("config.toml").display()))?;
    let hash = config.hash();
    let options = RunOptions {
        shard,
        jobs: args
            .jobs
            .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get())),
        config_hash: &hash,
        progress: if args.quiet {
            Progress::Quiet
        } else {
            Progress::Auto
        },
    };
    let failures_dir = args
        .record_failures
        .map(|dir| dir.unwrap_or_else(|| out.join("recordings")));
    let report = run_episodes_with(&episodes, &options, &results, |episode| -> Result<_> {
        let Some(dir) = &failures_dir else {
            return Ok(run_episode(&config, &set, episode, None)?.record);
        };
        let mut recording = FailureRecorder::start(
            dir,
            &episode.episode_id,
            &config,
            RecorderOptions::default(),
        )?;
        let run = run_episode(&config, &set, episode, Some(recording.recorder()))?;
        recording.finish(!run.record.success)?;
        Ok(run.record)
    })?;
    for failure in &report.failed {
        eprintln!("episode {} failed: {}", failure.episode_id, failure.error);
    }
    let summary = write_summary(&out)?;
    println!("{}", summary.to_markdown());
    println!(
        "{} episodes: {} run now, {} already done, {} failed; results in {}",
        report.total,
        report.completed,
        report.skipped,
        report.failed.len(),
        out.display()
    );
    if let Some(dir) = &failures_dir {
        println!(
            "recordings of the failed episodes in {}; open one with: rerun {}/EPISODE.rrd",
            dir.display(),
            dir.display()
        );
    }
    if !report.failed.is_empty() {
        bail!(
            "{} episodes failed; rerun the same command to retry them",
            report.failed.len()
        );
    }
    Ok(())
}

fn sweep(args: &SweepArgs) -> Result<()> {
    Ok(gamap::eval::sweep::cli(
        &args.method.config()?,
        &args.axes,
        &args.split,
        &args.out,
        args.jobs
            .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get())),
        args.limit,
        if args.quiet {
            Progress::Quiet
        } else {
            Progress::Auto
        },
    )?)
}

fn run_shortest_path(
    set: &EpisodeSet,
    episode: &gamap::sim::episode::Episode,
) -> Result<gamap::eval::metrics::EpisodeMetrics> {
    let mut sim = Simulator::for_scene(&episode.scene_id, SimConfig::default())?;
    sim.reset(set, episode)?;
    let mut agent = PrivilegedShortestPathAgent::new();
    while !sim.is_done() {
        let action = agent.act(&sim.privileged());
        sim.step(action)?;
    }
    sim.privileged()
        .metrics()
        .context("episode finished without metrics")
}

fn dataset(args: &DatasetArgs) -> Result<()> {
    use gamap::sim::dataset::{DatasetSpec, write_dataset};
    let (a, b) = args
        .houses
        .split_once("..")
        .context("--houses takes START..END, e.g. 0..300")?;
    let (a, b): (u64, u64) = (
        a.trim().parse().context("--houses START")?,
        b.trim().parse().context("--houses END")?,
    );
    if b <= a {
        bail!("--houses {a}..{b} is empty");
    }
    let mut spec = DatasetSpec::new(
        (a..b).collect(),
        args.views_per_house,
        args.levels,
        args.size,
        args.seed,
    );
    spec.aimed_fraction = args.aimed;
    let command = format!(
        "gamap sim dataset --houses {a}..{b} --views-per-house {} --levels {} --size {} --seed {} --aimed {}{} --out {}",
        args.views_per_house,
        args.levels,
        args.size,
        args.seed,
        args.aimed,
        if args.allow_eval_houses {
            " --allow-eval-houses"
        } else {
            ""
        },
        args.out.display()
    );
    let t = Instant::now();
    let total = spec.houses.len();
    let progress = move |done: usize| {
        if done.is_multiple_of(10) || done == total {
            eprintln!("{done}/{total} houses, {:.0} s", t.elapsed().as_secs_f64());
        }
    };
    let summary = write_dataset(
        &spec,
        &args.out,
        &command,
        args.allow_eval_houses,
        &progress,
    )?;
    println!(
        "wrote {} patches from {} views of {} houses to {} in {:.1} s",
        summary.patches,
        summary.views,
        summary.houses,
        args.out.display(),
        t.elapsed().as_secs_f64()
    );
    Ok(())
}

fn render(args: &RenderArgs) -> Result<()> {
    let house = generate_house(args.house);
    let nav = NavGrid::build(&house.scene, NavParams::default());
    let (x, y) = match (args.x, args.y) {
        (Some(x), Some(y)) => (x, y),
        (None, None) => {
            let p = nav
                .sample_navigable(&mut SimRng::stream(args.house, "render-pose"))
                .context("the house has no navigable floor")?;
            (p.x, p.y)
        }
        _ => bail!(
            "give both --x and --y, or neither for a navigable point drawn from the house seed"
        ),
    };
    let (lo, hi) = (house.scene.bounds_min, house.scene.bounds_max);
    if !(lo.x..=hi.x).contains(&x) || !(lo.y..=hi.y).contains(&y) {
        bail!(
            "pose ({x:.2}, {y:.2}) is outside house {}: its floor spans x {:.2}..{:.2}, y {:.2}..{:.2}",
            args.house,
            lo.x,
            hi.x,
            lo.y,
            hi.y
        );
    }
    if !(args.width > 0 && args.height > 0 && args.hfov > 1.0 && args.hfov < 179.0) {
        bail!("image size must be positive and --hfov between 1 and 179 degrees");
    }
    let config = SimConfig {
        width: args.width,
        height: args.height,
        hfov_deg: args.hfov,
        ..SimConfig::default()
    };
    let pose = Pose2::new(x, y, args.yaw_deg.to_radians());
    let renderer = Renderer::new(&house.scene);
    let intrinsics = config.intrinsics();
    let mut frame = Frame::new(args.width, args.height);
    renderer.render(
        &intrinsics,
        &camera_from_agent(&pose, config.camera_height, 0.0),
        config.depth_range(),
        &mut frame,
    );
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create {}", args.out.display()))?;
    save(&frame.rgb_image(), &args.out.join("rgb.png"))?;
    save(&frame.depth_mm_image(), &args.out.join("depth.png"))?;
    save(&frame.instance_image(), &args.out.join("instance.png"))?;
    save(&frame.part_image(), &args.out.join("part.png"))?;
    save(
        &frame.depth_colormap_image(),
        &args.out.join("depth_vis.png"),
    )?;
    let part_vis = Frame::label_colormap_image(&frame.part, frame.width, frame.height);
    save(&part_vis, &args.out.join("part_vis.png"))?;
    // RGB | depth | parts side by side, for docs and quick looks.
    let (w, h) = (frame.width, frame.height);
    let mut strip = image::RgbImage::new(w * 3, h);
    image::imageops::replace(&mut strip, &frame.rgb_image(), 0, 0);
    image::imageops::replace(&mut strip, &frame.depth_colormap_image(), i64::from(w), 0);
    image::imageops::replace(&mut strip, &part_vis, 2 * i64::from(w), 0);
    save(&strip, &args.out.join("strip.png"))?;
    std::fs::write(
        args.out.join("intrinsics.json"),
        serde_json::to_string_pretty(&intrinsics)?,
    )?;
    println!(
        "house {} at ({x:.2}, {y:.2}) yaw {:.0}°: wrote rgb, depth (16-bit mm), instance, part PNGs and intrinsics.json to {}",
        args.house,
        args.yaw_deg,
        args.out.display()
    );
    if !nav.is_navigable(pose.position()) {
        println!("note: the agent could not stand at this point (wall or furniture)");
    }
    Ok(())
}

/// Collects what the demo shows: the trajectory, the first view, the view at detection and
/// the final GA map.
#[derive(Default)]
struct DemoObserver {
    path: Vec<nalgebra::Point2<f64>>,
    first_view: Option<image::RgbImage>,
    detection_view: Option<image::RgbImage>,
    ga_map: Option<image::RgbImage>,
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
        if trace.action == Action::Stop || self.path.len().is_multiple_of(25) {
            self.ga_map = Some(ga_map_image(agent));
        }
    }
}

/// The GAMap's GA score (mean over channels) over the explored area, north up: dark blue = low,
/// yellow = high, grey = explored but never scored, black = unknown.
fn ga_map_image(agent: &Agent) -> image::RgbImage {
    let maps = agent.maps();
    let grid = maps.grid();
    let Some(b) = maps.explored_box() else {
        return image::RgbImage::new(1, 1);
    };
    let (h, w) = (
        (b.row_max - b.row_min + 1) as u32,
        (b.col_max - b.col_min + 1) as u32,
    );
    let ga = maps.ga_scores();
    let mut img = image::RgbImage::new(w, h);
    for (x, y, px) in img.enumerate_pixels_mut() {
        let cell = gamap::mapping::Cell::new(b.row_max - y as usize, b.col_min + x as usize);
        let i = grid.index(cell);
        px.0 = if maps.obstacles()[i] {
            [255, 255, 255]
        } else if !maps.explored()[i] {
            [0, 0, 0]
        } else if ga[i].is_finite() {
            let t = ga[i].clamp(0.0, 1.0);
            [
                (40.0 + 215.0 * t) as u8,
                (40.0 + 190.0 * t) as u8,
                (120.0 - 90.0 * t) as u8,
            ]
        } else {
            [90, 90, 90]
        };
    }
    image::imageops::resize(&img, w * 2, h * 2, image::imageops::FilterType::Nearest)
}

/// One phrase naming where scores and detections come from.
fn describe_perception(config: &Config) -> String {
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

fn demo(out: &std::path::Path, mut record: RecordArgs) -> Result<()> {
    let set = load_split("val-mini")?;
    // A chair 6.3 m away that starts out of sight, so the map has to guide the search; one the
    // default (sim-clip, zero-shot detection) solves, so the demo shows a whole search. Failures
    // are for `gamap eval` and the README's tables (1004-0, a bed 9.8 m away, is one).
    let episode = set.episode("1004-2")?;
    let config = Config::default();
    if record.sink().is_none() {
        record.record = Some(PathBuf::from("recordings/demo.rrd"));
    }
    let mut recorder = record.recorder(&episode.episode_id, &config)?;
    let mut seen = DemoObserver::default();
    let mut observers: Vec<&mut dyn StepObserver> = vec![&mut seen];
    if let Some(r) = recorder.as_mut() {
        observers.push(r);
    }
    let run = run_episode(&config, &set, episode, Some(&mut Fanout(observers)))?;
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    let sim = Simulator::for_scene(&episode.scene_id, SimConfig::default())?;
    let truth = sim.privileged();
    let map = episode_map_with_path(truth.house(), truth.nav(), &set, episode, &seen.path, 40.0);
    save(&map, &out.join("map.png"))?;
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
        r.episode_id, r.scene_id, r.category, r.start_distance
    );
    println!(
        "GAMap (N_a={}, N_g={}, L={}, {}): success={} SPL={:.3} steps={} path={:.2} m failure={}",
        config.attributes.affordances,
        config.attributes.geometric,
        config.perception.levels,
        describe_perception(&config),
        r.success,
        r.spl,
        r.steps,
        r.path_length,
        r.failure.map_or("none".into(), |f| f.to_string())
    );
    println!(
        "wrote {0}/map.png (trajectory), {0}/gamap.png (GA score map), {0}/first_view.png, {0}/detection_view.png",
        out.display()
    );
    finish_recording(recorder, record.sink())
}

fn bench_render(house_seed: u64, frames: usize) -> Result<()> {
    let house = generate_house(house_seed);
    let nav = NavGrid::build(&house.scene, NavParams::default());
    let config = SimConfig::default();
    let renderer = Renderer::new(&house.scene);
    let intrinsics = config.intrinsics();
    let mut rng = SimRng::stream(house_seed, "bench-poses");
    let poses: Vec<Pose2> = (0..frames.max(1))
        .map(|_| {
            let p = nav
                .sample_navigable(&mut rng)
                .unwrap_or(house.scene.bounds_min);
            Pose2::new(
                p.x,
                p.y,
                rng.range(-std::f64::consts::PI, std::f64::consts::PI),
            )
        })
        .collect();
    let mut frame = Frame::new(intrinsics.width, intrinsics.height);
    // Warm-up, then time.
    for pose in poses.iter().take(10) {
        renderer.render(
            &intrinsics,
            &camera_from_agent(pose, config.camera_height, 0.0),
            config.depth_range(),
            &mut frame,
        );
    }
    let t = Instant::now();
    for pose in &poses {
        renderer.render(
            &intrinsics,
            &camera_from_agent(pose, config.camera_height, 0.0),
            config.depth_range(),
            &mut frame,
        );
    }
    let secs = t.elapsed().as_secs_f64();
    println!(
        "render: house {house_seed} ({} primitives), {} frames {}x{} in {:.3} s on one thread: {:.1} frames/s ({:.2} ms/frame)",
        house.scene.primitives.len(),
        poses.len(),
        intrinsics.width,
        intrinsics.height,
        secs,
        poses.len() as f64 / secs,
        secs * 1000.0 / poses.len() as f64
    );
    Ok(())
}

/// An RGB8 PNG as (pixels, width, height).
fn load_rgb(path: &std::path::Path) -> Result<(Vec<u8>, usize, usize)> {
    let img = image::open(path)
        .with_context(|| format!("cannot read image {}: give a PNG file", path.display()))?
        .to_rgb8();
    let (w, h) = (img.width() as usize, img.height() as usize);
    Ok((img.into_raw(), w, h))
}

fn score(args: &ScoreArgs) -> Result<()> {
    let category: gamap::sim::scene::Category = args.target.parse()?;
    let attributes =
        gamap::attributes::AttributeSet::curated(category, args.affordances, args.geometric)?;
    let (lo, hi) = args
        .scale
        .split_once(',')
        .and_then(|(a, b)| Some((a.trim().parse::<f32>().ok()?, b.trim().parse::<f32>().ok()?)))
        .filter(|(a, b)| a < b)
        .with_context(|| {
            format!(
                "--scale {} is not MIN,MAX with MIN < MAX, e.g. 0.15,0.35",
                args.scale
            )
        })?;
    let scorer = match args.method.as_str() {
        "patch" => ScorerKind::Patch,
        "gradient" => ScorerKind::Gradient,
        "both" => ScorerKind::Both,
        other => bail!("unknown method '{other}': use patch, gradient or both"),
    };
    let defaults = gamap::config::PerceptionConfig::default();
    let config = gamap::config::PerceptionConfig {
        backend: PerceptionBackend::Clip,
        model: args.model.clone().unwrap_or(defaults.model.clone()),
        scorer,
        precision: if args.int8 {
            Precision::Int8
        } else {
            Precision::Fp32
        },
        threads: args.threads,
        levels: args.levels,
        ..defaults
    };
    let (rgb, w, h) = load_rgb(&args.image)?;
    let observation = Observation {
        step: 0,
        rgb: rgb.clone(),
        depth: vec![0.0; w * h],
        intrinsics: gamap::geometry::Intrinsics::from_hfov(w as u32, h as u32, 79f64.to_radians()),
        pose: Pose2::new(0.0, 0.0, 0.0),
        world_from_camera: nalgebra::Isometry3::identity(),
    };
    let mut scorers = vec![gamap::perception::scorer_from_config(&config)?];
    if let Some(s) = gamap::perception::compare_scorer_from_config(&config)? {
        scorers.push(s);
    }
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create {}", args.out.display()))?;
    let channels = attributes.channels();
    for scorer in &mut scorers {
        scorer.set_attributes(&attributes)?;
        let t = Instant::now();
        let out = scorer.score(&observation, None)?;
        let ms = t.elapsed().as_secs_f64() * 1e3;
        let files = gamap::perception::inspect::write_scores(
            &args.out,
            scorer.name(),
            &channels,
            &rgb,
            w,
            h,
            &out,
            (lo, hi),
        )?;
        println!(
            "{} scorer ({ms:.0} ms): {}",
            scorer.name(),
            channels
                .iter()
                .enumerate()
                .map(|(c, name)| {
                    let ch = out.image.channel(c);
                    let mean = ch.iter().sum::<f32>() / ch.len() as f32;
                    let max = ch.iter().copied().fold(f32::MIN, f32::max);
                    format!("{name} mean {mean:.3} max {max:.3}")
                })
                .collect::<Vec<_>>()
                .join("; ")
        );
        for f in files {
            println!("  wrote {}", f.display());
        }
    }
    println!(
        "{} channels of target {} (curated, N_a={}, N_g={}); heat maps on the fixed scale {lo}..{hi}",
        channels.len(),
        category,
        args.affordances,
        args.geometric
    );
    Ok(())
}

fn bench_perception(args: &BenchPerceptionArgs) -> Result<()> {
    use gamap::perception::bench;
    let dir = gamap::perception::clip::resolve_model_dir(&args.model)?;
    let precision = if args.int8 {
        Precision::Int8
    } else {
        Precision::Fp32
    };
    let model = gamap::perception::ClipModel::shared(&dir, args.threads, precision)?;
    let (rgb, w, h) = load_rgb(&args.image)?;
    let load = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    let report = bench::bench_patch_pyramid(model.clone(), &rgb, w, h, args.levels, args.reps)?;
    println!(
        "gamap  {} ({}), {w}x{h}, {} patches, {} threads, {} frames: frame median {:.1} ms, p90 {:.1} ms (preprocess {:.2} ms/patch, inference {:.1} ms, aggregate {:.1} ms)",
        model.name(),
        if args.int8 { "int8" } else { "fp32" },
        report.patches,
        args.threads,
        args.reps,
        report.frame_ms.median,
        report.frame_ms.p90,
        report.preprocess_ms_per_patch.median,
        report.inference_ms.median,
        report.aggregate_ms.median,
    );
    if !args.no_peer {
        let peer = bench::peer_python(args.python.as_deref()).and_then(|python| {
            bench::run_python_peer(
                &python,
                &args.peer,
                &dir,
                &args.image,
                args.levels,
                args.reps,
                args.threads,
                args.int8,
            )
        });
        match peer {
            Ok(p) => {
                println!(
                    "python onnxruntime ({}): frame median {:.1} ms (preprocess {:.2} ms/patch, inference {:.1} ms)",
                    p.python.display(),
                    p.frame_ms_median,
                    p.preprocess_ms_per_patch_median,
                    p.infer_ms_median
                );
                println!(
                    "ratio gamap/python: frame {:.2} (goal <= 1.0), preprocessing per patch {:.2}, inference {:.2}",
                    report.frame_ms.median / p.frame_ms_median,
                    report.preprocess_ms_per_patch.median / p.preprocess_ms_per_patch_median,
                    report.inference_ms.median / p.infer_ms_median
                );
            }
            Err(e) => println!("python peer not run: {e}"),
        }
    }
    let load_after = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    println!(
        "machine load (1/5/15 min): before {}, after {}",
        load.split_whitespace()
            .take(3)
            .collect::<Vec<_>>()
            .join(" "),
        load_after
            .split_whitespace()
            .take(3)
            .collect::<Vec<_>>()
            .join(" ")
    );
    Ok(())
}

fn save<P, C>(image: &image::ImageBuffer<P, C>, path: &std::path::Path) -> Result<()>
where
    P: image::PixelWithColorType,
    [P::Subpixel]: image::EncodableLayout,
    C: std::ops::Deref<Target = [P::Subpixel]>,
{
    image
        .save(path)
        .with_context(|| format!("cannot write {}", path.display()))
}
