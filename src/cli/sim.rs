//! `gamap sim`: episodes, maps, houses, splits, the shortest-path oracle, datasets and renders.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::{Args, Subcommand};

use gamap::geometry::Pose2;
use gamap::rng::SimRng;
use gamap::sim::env::shortest_path::PrivilegedShortestPathAgent;
use gamap::sim::env::{SimConfig, Simulator};
use gamap::sim::episode::generate::{SplitSpec, generate_split};
use gamap::sim::episode::objectnav_v1::{StoreyedSplitSpec, generate_storeyed_split};
use gamap::sim::episode::{EpisodeSet, load_split, split_path};
use gamap::sim::house::generate_house;
use gamap::sim::house::storeyed::generate_storeyed_house;
use gamap::sim::nav::{NavGrid, NavParams};
use gamap::sim::render::{Frame, PrimitiveRenderer, ViewRenderer};
use gamap::sim::world::World;

use super::save;

#[derive(Subcommand)]
pub(crate) enum SimCommand {
    /// Render one view of a house or a scene file (--scene): rgb.png, depth.png (16-bit mm),
    /// instance.png, part.png.
    Render(RenderArgs),
    /// Write a split's houses as HM3D-shaped scene folders (textured .glb, .semantic.glb,
    /// .semantic.txt) and its episodes in Habitat's dataset layout.
    Export(ExportArgs),
    /// List the episodes of a split.
    Episodes {
        /// Split name (val-mini, val) or episode file path.
        #[arg(long, default_value = "val-mini")]
        split: String,
    },
    /// Top-down map of an episode's house with its start, goals and view points.
    Map {
        #[command(flatten)]
        episodes: super::EpisodesArgs,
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
        /// A multi-storey house of the second generator (the hm3d-like splits' houses).
        #[arg(long)]
        storeyed: bool,
    },
    /// Regenerate a committed split (val, val-mini, calib, hm3d-like-val, hm3d-like-val-mini,
    /// hm3d-like-calib) into data/episodes/.
    Split {
        /// Split name.
        #[arg(long)]
        name: String,
        /// Output file (default: data/episodes/NAME.json.gz).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Statistics of a split's scenes and episodes as HM3D reports its own (storeys, navigable
    /// area, navigation complexity, clutter; geodesic distances, cross-storey share, goal
    /// instances): one JSON line per scene and episode, and a summary table.
    Stats {
        #[command(flatten)]
        episodes: super::EpisodesArgs,
        /// Only the first N scenes.
        #[arg(long)]
        scenes: Option<usize>,
        /// Write the per-scene and per-episode figures here (JSON).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Run the privileged shortest-path agent over a split: the ceiling SR/SPL.
    Oracle {
        #[command(flatten)]
        episodes: super::EpisodesArgs,
    },
    /// Training patches for the project's own image-text model: views cut into the pyramid,
    /// square PNGs at the model's input size, ground-truth part/category fractions as JSONL.
    Dataset(DatasetArgs),
}

#[derive(Args)]
pub(crate) struct DatasetArgs {
    /// House seeds as START..END (end exclusive); the evaluation houses 1000..1050 are refused.
    #[arg(long, default_value = "0..300")]
    pub(crate) houses: String,
    /// Views rendered per house.
    #[arg(long, default_value_t = 8)]
    pub(crate) views_per_house: usize,
    /// Pyramid levels (level k has 4^(k-1) patches).
    #[arg(long, default_value_t = 3)]
    pub(crate) levels: usize,
    /// Side of the saved square patches (the model's input size).
    #[arg(long, default_value_t = 64)]
    pub(crate) size: u32,
    /// Seed of the view poses.
    #[arg(long, default_value_t = 0)]
    pub(crate) seed: u64,
    /// Share of views aimed at an object (1-3 m away); the rest face a random direction.
    #[arg(long, default_value_t = 0.5)]
    pub(crate) aimed: f64,
    /// Allow houses of the evaluation splits (for evaluation-only data).
    #[arg(long)]
    pub(crate) allow_eval_houses: bool,
    /// Output folder (keep it outside the repository).
    #[arg(long)]
    pub(crate) out: PathBuf,
}

#[derive(Args)]
pub(crate) struct ExportArgs {
    /// Split whose houses and episodes are exported (name or episode file).
    #[arg(long, default_value = "val-mini")]
    pub(crate) split: String,
    /// Only these house seeds, comma-separated (default: every house of the split).
    #[arg(long, value_delimiter = ',')]
    pub(crate) houses: Vec<u64>,
    /// Texel size of the baked textures, centimetres.
    #[arg(long, default_value_t = 1.0)]
    pub(crate) texel_cm: f32,
    /// Split each triangle into N² (a scene of HM3D's size for `gamap bench scene`).
    #[arg(long, default_value_t = 1)]
    pub(crate) subdivide: u32,
    /// Output folder: scene_datasets/ and objectnav/ are written in it.
    #[arg(long)]
    pub(crate) out: PathBuf,
    /// Basis Universal textures, etc1s (HM3D's) or uastc, as HM3D's `<scan>.basis.glb`, through
    /// Binomial's encoder (scripts/basisu.sh installs it); default PNG in `<scan>.glb`.
    #[arg(long, value_name = "MODE")]
    pub(crate) basis: Option<String>,
    /// The Basis encoder program (default: $GAMAP_BASISU, .tools/basisu/basisu, basisu on PATH).
    #[arg(long, value_name = "PATH")]
    pub(crate) basisu: Option<PathBuf>,
}

#[derive(Args)]
pub(crate) struct RenderArgs {
    /// House seed.
    #[arg(long, default_value_t = 1000)]
    pub(crate) house: u64,
    /// A scene file (HM3D .basis.glb / .glb with its semantic files beside it, or any glTF)
    /// instead of a house.
    #[arg(long)]
    pub(crate) scene: Option<PathBuf>,
    /// The scene file's up axis, z or y (default: z for HM3D-named files, y otherwise).
    #[arg(long)]
    pub(crate) up: Option<String>,
    /// Height of the agent's feet in a scene file, metres (world Z).
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    pub(crate) z: f64,
    /// Agent X in metres (default: a navigable point drawn from the house seed).
    #[arg(long, allow_hyphen_values = true)]
    pub(crate) x: Option<f64>,
    /// Agent Y in metres.
    #[arg(long, allow_hyphen_values = true)]
    pub(crate) y: Option<f64>,
    /// Heading in degrees, counter-clockwise from +X.
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    pub(crate) yaw_deg: f64,
    /// Image width.
    #[arg(long, default_value_t = 640)]
    pub(crate) width: u32,
    /// Image height.
    #[arg(long, default_value_t = 480)]
    pub(crate) height: u32,
    /// Horizontal field of view in degrees.
    #[arg(long, default_value_t = 79.0)]
    pub(crate) hfov: f64,
    /// Output folder.
    #[arg(long, default_value = "render")]
    pub(crate) out: PathBuf,
}

pub(crate) fn sim(cmd: SimCommand) -> Result<()> {
    match cmd {
        SimCommand::Render(args) => match &args.scene {
            Some(scene) => render_scene_file(scene, &args),
            None => render(&args),
        },
        SimCommand::Export(args) => export(&args),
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
            episodes,
            episode,
            out,
        } => {
            let set = episodes.load()?;
            let episode = match episode {
                Some(id) => set.episode(&id)?.clone(),
                None => set
                    .episodes
                    .first()
                    .context("the split has no episodes")?
                    .clone(),
            };
            let world = World::load(&set.scenes, &episode.scene_id, &SimConfig::default())?;
            let image = world.episode_map(&set, &episode, &[], 40.0);
            save(&image, &out)?;
            println!(
                "wrote {} (episode {}, target {})",
                out.display(),
                episode.episode_id,
                episode.object_category
            );
            Ok(())
        }
        SimCommand::House { seed, storeyed } => {
            if storeyed {
                println!("{}", generate_storeyed_house(seed).summary());
            } else {
                println!("{}", generate_house(seed).summary());
            }
            Ok(())
        }
        SimCommand::Split { name, out } => {
            let t = Instant::now();
            let (set, houses) = if let Some(spec) = StoreyedSplitSpec::named(&name) {
                (generate_storeyed_split(&spec)?, spec.house_seeds.len())
            } else {
                let spec = SplitSpec::named(&name).with_context(|| {
                    format!("unknown split '{name}': use val, val-mini, calib, hm3d-like-val, hm3d-like-val-mini or hm3d-like-calib")
                })?;
                (generate_split(&spec), spec.house_seeds.len())
            };
            let out = out.unwrap_or_else(|| PathBuf::from(format!("data/episodes/{name}.json.gz")));
            set.save(&out)?;
            println!(
                "wrote {} episodes over {} houses to {} in {:.1} s",
                set.episodes.len(),
                houses,
                out.display(),
                t.elapsed().as_secs_f64()
            );
            Ok(())
        }
        SimCommand::Dataset(args) => dataset(&args),
        SimCommand::Stats {
            episodes,
            scenes,
            out,
        } => stats(&episodes.load()?, scenes, out.as_deref()),
        SimCommand::Oracle { episodes } => {
            let set = episodes.load()?;
            let (mut success, mut spl, mut n) = (0usize, 0.0, 0usize);
            // One simulator per scene (episodes come grouped by scene): a mesh house bakes and
            // builds its navmesh in seconds, an episode's walk takes a fraction of that.
            let mut sim: Option<(String, Simulator)> = None;
            for episode in &set.episodes {
                if sim
                    .as_ref()
                    .is_none_or(|(scene, _)| *scene != episode.scene_id)
                {
                    let fresh = Simulator::for_episode_scene(
                        &set.scenes,
                        &episode.scene_id,
                        SimConfig::default(),
                    )?;
                    sim = Some((episode.scene_id.clone(), fresh));
                }
                let (_, sim) = sim.as_mut().expect("made above");
                let m = walk_shortest_path(sim, &set, episode)?;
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

/// The privileged shortest-path agent through `episode` on a simulator of its scene.
fn walk_shortest_path(
    sim: &mut Simulator,
    set: &EpisodeSet,
    episode: &gamap::sim::episode::Episode,
) -> Result<gamap::task::metrics::EpisodeMetrics> {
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

pub(crate) fn dataset(args: &DatasetArgs) -> Result<()> {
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

pub(crate) fn render(args: &RenderArgs) -> Result<()> {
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
    let renderer = PrimitiveRenderer::new(&house.scene);
    let intrinsics = config.intrinsics();
    let mut frame = Frame::new(args.width, args.height);
    renderer.render_agent_view(&config, &pose, 0.0, &mut frame);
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

pub(crate) fn export(args: &ExportArgs) -> Result<()> {
    use gamap::sim::episode::house_seed;
    use gamap::sim::export::{BasisEncoder, TextureFiles, export_split};
    use gamap::sim::house::storeyed::storeyed_seed;
    use gamap::sim::render::BakeParams;
    if !(args.texel_cm.is_finite() && args.texel_cm >= 0.1 && args.texel_cm <= 20.0) {
        bail!("--texel-cm must be between 0.1 and 20 (centimetres per texel)");
    }
    let set = load_split(&args.split)?;
    let split_name = split_path(&args.split)?
        .file_name()
        .map(|n| n.to_string_lossy().trim_end_matches(".json.gz").to_string())
        .unwrap_or_else(|| args.split.clone());
    let mut seeds: Vec<u64> = set
        .episodes
        .iter()
        .filter_map(|e| house_seed(&e.scene_id).or_else(|| storeyed_seed(&e.scene_id)))
        .collect();
    seeds.sort_unstable();
    seeds.dedup();
    if !args.houses.is_empty() {
        if let Some(missing) = args.houses.iter().find(|h| !seeds.contains(h)) {
            bail!(
                "house {missing} has no episode in split {}: its houses are {}",
                args.split,
                seeds
                    .iter()
                    .map(u64::to_string)
                    .collect::<Vec<_>>()
                    .join(",")
            );
        }
        seeds.retain(|s| args.houses.contains(s));
    }
    if !(1..=16).contains(&args.subdivide) {
        bail!("--subdivide takes 1 to 16 (each triangle becomes N² triangles)");
    }
    let params = BakeParams {
        texel_m: args.texel_cm / 100.0,
        subdivide: args.subdivide,
        ..BakeParams::default()
    };
    let textures = match args.basis.as_deref() {
        None => TextureFiles::Png,
        Some(mode @ ("etc1s" | "uastc")) => {
            let mut encoder = BasisEncoder::find(mode == "uastc");
            if let Some(program) = &args.basisu {
                encoder.program = program.clone();
            }
            TextureFiles::Basis(encoder)
        }
        Some(other) => bail!("--basis takes etc1s or uastc, not '{other}'"),
    };
    let t = Instant::now();
    let written = export_split(&set, &split_name, &seeds, &args.out, &params, &textures)?;
    for (seed, scene) in &written.scenes {
        println!(
            "house {seed}: {} triangles, {} texture pages -> {}",
            scene.triangles,
            scene.pages,
            scene.render.display()
        );
    }
    println!(
        "wrote {} scenes and {} episodes in {:.1} s; run them with\n  gamap eval --episodes {} --scenes-dir {}",
        written.scenes.len(),
        written.episodes,
        t.elapsed().as_secs_f64(),
        written.split_file.display(),
        written.scenes_dir.display()
    );
    Ok(())
}

pub(crate) fn render_scene_file(path: &std::path::Path, args: &RenderArgs) -> Result<()> {
    use gamap::sim::render::MeshRenderer;
    use gamap::sim::scene::file::{ReadOptions, load_scene};
    let up = super::parse_up(args.up.as_deref())?;
    if !(args.width > 0 && args.height > 0 && args.hfov > 1.0 && args.hfov < 179.0) {
        bail!("image size must be positive and --hfov between 1 and 179 degrees");
    }
    let t = Instant::now();
    let scene = load_scene(path, ReadOptions { up })?;
    let renderer = MeshRenderer::new(&scene);
    let loaded = t.elapsed().as_secs_f64();
    let (lo, hi) = scene
        .render
        .bounds()
        .context("the scene file has no triangles to render")?;
    let (x, y) = match (args.x, args.y) {
        (Some(x), Some(y)) => (x, y),
        (None, None) => (
            f64::from(lo[0] + hi[0]) / 2.0,
            f64::from(lo[1] + hi[1]) / 2.0,
        ),
        _ => bail!("give both --x and --y, or neither for the middle of the scene"),
    };
    let config = SimConfig {
        width: args.width,
        height: args.height,
        hfov_deg: args.hfov,
        ..SimConfig::default()
    };
    let pose = Pose2::new(x, y, args.yaw_deg.to_radians());
    let mut frame = Frame::new(args.width, args.height);
    renderer.render_agent_view(&config, &pose, args.z, &mut frame);
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create {}", args.out.display()))?;
    save(&frame.rgb_image(), &args.out.join("rgb.png"))?;
    save(&frame.depth_mm_image(), &args.out.join("depth.png"))?;
    save(&frame.instance_image(), &args.out.join("instance.png"))?;
    let instance_vis = Frame::label_colormap_image(&frame.instance, frame.width, frame.height);
    let (w, h) = (frame.width, frame.height);
    let mut strip = image::RgbImage::new(w * 3, h);
    image::imageops::replace(&mut strip, &frame.rgb_image(), 0, 0);
    image::imageops::replace(&mut strip, &frame.depth_colormap_image(), i64::from(w), 0);
    image::imageops::replace(&mut strip, &instance_vis, 2 * i64::from(w), 0);
    save(&strip, &args.out.join("strip.png"))?;
    println!(
        "{}: {} triangles, {} objects, loaded in {loaded:.1} s; view at ({x:.2}, {y:.2}, feet {:.2}) yaw {:.0}° (scene spans x {:.2}..{:.2}, y {:.2}..{:.2}, z {:.2}..{:.2}): wrote rgb, depth, instance and strip PNGs to {}",
        path.display(),
        renderer.triangle_count(),
        scene.objects.len(),
        args.z,
        args.yaw_deg,
        lo[0],
        hi[0],
        lo[1],
        hi[1],
        lo[2],
        hi[2],
        args.out.display()
    );
    Ok(())
}

/// `gamap sim stats`: HM3D's scene metrics and the episode figures of a split.
fn stats(set: &EpisodeSet, limit: Option<usize>, out: Option<&std::path::Path>) -> Result<()> {
    use gamap::sim::episode::split_stats::{episode_stats, scene_stats};
    use gamap::sim::house::storeyed::storeyed_seed;
    use gamap::sim::render::{BakeParams, bake_scene};
    use gamap::sim::scene::SceneSource;
    use gamap::sim::scene::file::{ReadOptions, load_scene, resolve_scene};
    use rayon::prelude::*;
    let mut ids: Vec<String> = Vec::new();
    for e in &set.episodes {
        if !ids.contains(&e.scene_id) {
            ids.push(e.scene_id.clone());
        }
    }
    ids.truncate(limit.unwrap_or(usize::MAX));
    // Geometry only: the textures are baked coarsely.
    let coarse = BakeParams {
        texel_m: 0.25,
        page_size: 1024,
        ..BakeParams::default()
    };
    let t = Instant::now();
    let scenes: Vec<_> = ids
        .par_iter()
        .map(|id| -> Result<_> {
            let mesh = match &set.scenes {
                SceneSource::BuiltIn => match storeyed_seed(id) {
                    Some(seed) => generate_storeyed_house(seed).mesh_scene(&coarse),
                    None => {
                        let seed = gamap::sim::episode::house_seed(id)
                            .with_context(|| format!("{id} is no built-in scene"))?;
                        bake_scene(&generate_house(seed).scene, id, &coarse)
                    }
                },
                SceneSource::Files { dir, up } => {
                    load_scene(&resolve_scene(dir, id)?, ReadOptions { up: *up })?
                }
            };
            let starts: Vec<_> = set
                .episodes
                .iter()
                .filter(|e| e.scene_id == *id)
                .map(|e| gamap::sim::episode::habitat_to_world(e.start_position))
                .collect();
            Ok(scene_stats(id, &mesh, &starts, 7)?)
        })
        .collect::<Result<_>>()?;
    let heights = scenes
        .iter()
        .map(|s: &gamap::sim::episode::split_stats::SceneStats| {
            (s.scene_id.clone(), s.storey_heights.clone())
        })
        .collect();
    let mut kept = set.clone();
    kept.episodes.retain(|e| ids.contains(&e.scene_id));
    let episodes = episode_stats(&kept, &heights);
    let median = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
    };
    let range = |v: &[f64]| {
        (
            v.iter().copied().fold(f64::INFINITY, f64::min),
            v.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        )
    };
    let row = |name: &str, v: Vec<f64>| {
        let (lo, hi) = range(&v);
        let mean = v.iter().sum::<f64>() / v.len().max(1) as f64;
        println!(
            "{name:<32} {:>9.2} {:>9.2} {:>9.2} {:>9.2}",
            median(v),
            mean,
            lo,
            hi
        );
    };
    println!(
        "{} scenes, {} episodes, measured in {:.1} s\n{:<32} {:>9} {:>9} {:>9} {:>9}",
        scenes.len(),
        episodes.len(),
        t.elapsed().as_secs_f64(),
        "",
        "median",
        "mean",
        "min",
        "max"
    );
    row("storeys", scenes.iter().map(|s| s.storeys as f64).collect());
    row("rooms", scenes.iter().map(|s| s.rooms as f64).collect());
    row(
        "navigable area (r 0.1 m), m²",
        scenes.iter().map(|s| s.navigable_area).collect(),
    );
    row(
        "navigable area (r 0.18 m), m²",
        scenes.iter().map(|s| s.navigable_area_agent).collect(),
    );
    row(
        "navigation complexity",
        scenes.iter().map(|s| s.navigation_complexity).collect(),
    );
    row("clutter", scenes.iter().map(|s| s.clutter).collect());
    row(
        "episode geodesic distance, m",
        episodes.iter().map(|e| e.geodesic_distance).collect(),
    );
    row(
        "goal instances per episode",
        episodes.iter().map(|e| e.goal_instances as f64).collect(),
    );
    let cross = episodes.iter().filter(|e| e.cross_storey).count();
    println!(
        "cross-storey episodes: {cross} of {} ({:.1} %)",
        episodes.len(),
        100.0 * cross as f64 / episodes.len().max(1) as f64
    );
    if let Some(out) = out {
        let json = serde_json::json!({ "scenes": scenes, "episodes": episodes });
        std::fs::write(out, serde_json::to_string_pretty(&json)?)
            .with_context(|| format!("cannot write {}", out.display()))?;
        println!("wrote {}", out.display());
    }
    Ok(())
}
