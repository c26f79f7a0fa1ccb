//! `gamap bench`: renderer and perception benchmarks.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Result;
use clap::{Args, Subcommand};

use gamap::geometry::Pose2;
use gamap::perception::Precision;
use gamap::rng::SimRng;
use gamap::sim::env::SimConfig;
use gamap::sim::house::generate_house;
use gamap::sim::nav::{NavGrid, NavParams};
use gamap::sim::render::{Frame, PrimitiveRenderer, ViewRenderer};

use super::score::load_rgb;

#[derive(Subcommand)]
pub(crate) enum BenchCommand {
    /// Rendered 640×480 RGB-D frames per second on one core.
    Render {
        /// House seed.
        #[arg(long, default_value_t = 1000)]
        house: u64,
        /// Frames to render.
        #[arg(long, default_value_t = 300)]
        frames: usize,
    },
    /// Frames per second of a scene file on one core (RGB-D + instances), with where the time
    /// goes and the memory the loaded scene holds.
    Scene {
        /// The scene file (.glb / .gltf, with HM3D's semantic files beside it if any).
        #[arg(long)]
        scene: PathBuf,
        /// Draw the poses from this built-in house's navigable floor (an exported house);
        /// default: random points inside the scene's bounds.
        #[arg(long)]
        house: Option<u64>,
        /// Height of the agent's feet, metres (world Z).
        #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
        z: f64,
        /// Frames to render.
        #[arg(long, default_value_t = 200)]
        frames: usize,
        /// Rasterize the semantic mesh on its own even where it shares the render geometry
        /// (HM3D's semantic meshes are separate meshes).
        #[arg(long)]
        separate_semantic_pass: bool,
        /// Draw every cluster in the view, hidden or not (the occlusion culling's baseline).
        #[arg(long)]
        no_occlusion_culling: bool,
        /// How textures are sampled: as the file's glTF samplers say (`file`), bilinear at
        /// level 0 (`level0`), or trilinear with mip-maps (`trilinear`).
        #[arg(long, default_value = "file")]
        sampler: SamplerChoice,
        /// Also measure, on this many of the poses, each sampler's PSNR against a 4 × 4
        /// supersampled render (level 0, box-filtered down): how much distant textures alias.
        #[arg(long, default_value_t = 0)]
        psnr_frames: usize,
    },
    /// The CLIP patch pyramid per frame (preprocessing + batched inference + aggregation),
    /// beside the Python onnxruntime peer on the same model and image.
    Perception(BenchPerceptionArgs),
    /// The zero-shot detector per frame with the whole-patch localisation and with Grad-CAM
    /// inside the detected patches, on the frames of an episode as the default agent runs it,
    /// the two in the same run: the encoder's time and the localisation's extra time apart.
    Detector {
        /// Split of the episode.
        #[arg(long, default_value = "val")]
        split: String,
        /// The episode whose frames are scored (default: a chair 1.8 m away).
        #[arg(long, default_value = "1000-0")]
        episode: String,
        /// Timed passes over the episode's frames.
        #[arg(long, default_value_t = 3)]
        reps: usize,
        /// Config file (TOML) for the agent and the detector, e.g. a sweep point's
        /// `config.toml` (another N_a, N_g or detector setting); default: the built-in default.
        #[arg(long)]
        config: Option<std::path::PathBuf>,
    },
    /// The panel's live preview: from an edit (attribute, L, scorer) to its heat maps, on the
    /// default model, beside re-running the whole episode (the loop the preview replaces).
    Preview {
        /// Split of the episode.
        #[arg(long, default_value = "val-mini")]
        split: String,
        /// The episode whose start view is previewed.
        #[arg(long, default_value = "1004-2")]
        episode: String,
        /// Timed edits of each kind.
        #[arg(long, default_value_t = 30)]
        edits: usize,
    },
}

#[derive(Args)]
pub(crate) struct BenchPerceptionArgs {
    /// Model directory.
    #[arg(long)]
    pub(crate) model: String,
    /// RGB image (PNG), e.g. a 640×480 frame.
    #[arg(long)]
    pub(crate) image: PathBuf,
    /// Pyramid levels.
    #[arg(long, default_value_t = 3)]
    pub(crate) levels: usize,
    /// Timed frames.
    #[arg(long, default_value_t = 20)]
    pub(crate) reps: usize,
    /// ONNX Runtime threads (both sides).
    #[arg(long, default_value_t = 2)]
    pub(crate) threads: usize,
    /// Use the model's int8 encoders (both sides).
    #[arg(long)]
    pub(crate) int8: bool,
    /// Python interpreter for the peer (default: .venv/bin/python if it has the packages, else python3).
    #[arg(long)]
    pub(crate) python: Option<PathBuf>,
    /// The peer script.
    #[arg(long, default_value = "scripts/clip/bench_ort.py")]
    pub(crate) peer: PathBuf,
    /// Skip the Python peer.
    #[arg(long)]
    pub(crate) no_peer: bool,
}

/// Detector times per frame, whole patch against Grad-CAM (see [`BenchCommand::Detector`]).
pub(crate) fn bench_detector(
    split: &str,
    episode_id: &str,
    reps: usize,
    config: Option<&std::path::Path>,
) -> Result<()> {
    let reps = reps.max(1);
    use gamap::agent::{Agent, Detector, StepTrace, ZeroShotDetector};
    use gamap::config::Config;
    use gamap::eval::runner::{StepObserver, attributes_for, run_episode};
    use gamap::perception::DetectionLocalisation;
    use gamap::perception::bench::Summary;
    use gamap::sim::env::Privileged;
    use gamap::sim::episode::load_split;

    /// Keeps every frame the agent saw.
    struct Frames(Vec<gamap::Observation>);
    impl StepObserver for Frames {
        fn on_step(
            &mut self,
            o: &gamap::Observation,
            _: &StepTrace,
            _: &Agent,
            _: &Privileged<'_>,
        ) {
            self.0.push(o.clone());
        }
    }

    let set = load_split(split)?;
    let episode = set.episode(episode_id)?;
    let base = Config::load_or_default(config)?;
    let target = episode.category()?;
    let attributes = attributes_for(&base, episode)?;
    let detector = |localisation| -> Result<ZeroShotDetector> {
        let mut config = base.clone();
        config.detector.localisation = localisation;
        Ok(ZeroShotDetector::from_config(&config, target, &attributes)?)
    };
    let mut patch = detector(DetectionLocalisation::Patch)?;
    let mut cam = detector(DetectionLocalisation::GradCam)?;
    // The frames of the episode as the default agent runs it (the target comes into view).
    let mut frames = Frames(Vec::new());
    run_episode(&base, &set, episode, Some(&mut frames))?;
    let frames = frames.0;
    // Per frame: the whole-patch detector first (it runs the image encoder; the model keeps the
    // frame's patch embeddings), then both again on the cached embeddings, so the difference
    // of the last two is what Grad-CAM adds; frames where it changed a score are where it ran.
    let model = gamap::perception::clip_model(&base.perception)?;
    let (mut cold, mut warm, mut with_cam) = (Vec::new(), Vec::new(), Vec::new());
    let (mut ran, mut fired) = (0, 0);
    for _ in 0..reps {
        for o in &frames {
            model.clear_pyramid_cache();
            let t = Instant::now();
            patch.detect(o, None)?;
            cold.push(t.elapsed().as_secs_f64() * 1e3);
            let t = Instant::now();
            patch.detect(o, None)?;
            let w = t.elapsed().as_secs_f64() * 1e3;
            let t = Instant::now();
            fired += cam.detect(o, None)?.is_some() as usize;
            let c = t.elapsed().as_secs_f64() * 1e3;
            if patch.last_scores() != cam.last_scores() {
                ran += 1;
                warm.push(w);
                with_cam.push(c);
            }
        }
    }
    let n = frames.len() * reps;
    let cold = Summary::of(&cold);
    println!(
        "detector on {n} frames of {episode_id} ({}, the agent's run), model {}, {} query and {} negative channels: whole patch {:.1} ms a frame with the image encoder",
        target.name(),
        model.name(),
        patch.query_channels(),
        patch.negatives().len(),
        cold.median,
    );
    if ran == 0 {
        println!(
            "grad-cam localised no frame (no patch reached the candidate threshold): pick another episode"
        );
        return Ok(());
    }
    let (warm, with_cam) = (Summary::of(&warm), Summary::of(&with_cam));
    println!(
        "on the {ran} frames grad-cam localised ({fired} of all {n} detected with it): whole patch {:.1} ms, grad-cam {:.1} ms on cached embeddings (p90 {:.1} / {:.1}): {:+.1} ms a localised frame",
        warm.median,
        with_cam.median,
        warm.p90,
        with_cam.p90,
        with_cam.median - warm.median
    );
    Ok(())
}

/// Edit-to-heat-map times of the panel's preview (see [`BenchCommand::Preview`]).
pub(crate) fn bench_preview(split: &str, episode_id: &str, edits: usize) -> Result<()> {
    use gamap::config::Config;
    use gamap::perception::bench::Summary;
    use gamap::perception::{ScorerKind, clip_model};
    use gamap::ui::{PanelOptions, PanelState, RecordTo};

    let config = Config::default();
    let mut panel = PanelState::new(
        PanelOptions {
            config: config.clone(),
            split: split.to_string(),
            dataset: None,
            scenes: Default::default(),
            eval_dir: None,
            episode: Some(episode_id.to_string()),
            record: RecordTo::Off,
            open_at_decisive: false,
        },
        std::sync::Arc::new(|| {}),
    )
    .map_err(anyhow::Error::msg)?;
    let shown = |panel: &mut PanelState| -> Result<f64> {
        panel.wait_preview();
        if let Some(e) = &panel.preview.error {
            anyhow::bail!("the preview failed: {e}");
        }
        let view = panel
            .preview
            .view
            .as_ref()
            .expect("a preview after waiting");
        Ok(view.timings.edit_to_maps_s * 1e3)
    };
    let first = shown(&mut panel)?;
    let model = clip_model(&config.perception)?;
    let base = panel
        .attributes
        .current_set()
        .cloned()
        .expect("a working set");
    let words = [
        "sitting", "resting", "lounging", "sleeping", "watching", "backrest", "seat",
    ];
    // (name, edit) pairs; every attribute edit is a phrase never encoded before (the numbered
    // suffix), as a user typing a new one.
    let mut times: Vec<(&str, Vec<f64>)> = vec![
        ("attribute edit (one new phrase)", Vec::new()),
        ("N_g edit (a channel dropped or added)", Vec::new()),
        ("L edit, image encoder run again", Vec::new()),
        ("scorer edit (patch ↔ both: Grad-CAM)", Vec::new()),
    ];
    for i in 0..edits {
        let phrase = format!("{} {i}", words[i % words.len()]);
        panel.edit_set(|s| s.affordances[0] = phrase.clone());
        times[0].1.push(shown(&mut panel)?);

        panel.edit_set(|s| {
            if s.geometric.len() == base.geometric.len() {
                s.geometric.pop();
            } else {
                s.geometric = base.geometric.clone();
            }
        });
        times[1].1.push(shown(&mut panel)?);

        // A level count whose pyramid is not cached: the image encoder runs, as on a new frame.
        model.clear_pyramid_cache();
        panel.config.perception.levels = if i % 2 == 0 { 4 } else { 3 };
        times[2].1.push(shown(&mut panel)?);

        panel.config.perception.scorer = if i % 2 == 0 {
            ScorerKind::Both
        } else {
            ScorerKind::Patch
        };
        times[3].1.push(shown(&mut panel)?);
    }
    println!(
        "preview of {episode_id}'s start view (model {}, {} ONNX Runtime threads; first preview {first:.0} ms: render, model load, pyramid)",
        config.perception.model, config.perception.threads
    );
    println!(
        "{:<42} {:>8} {:>8} {:>8}",
        "edit → heat maps", "median", "p90", "max"
    );
    for (name, t) in &times {
        let s = Summary::of(t);
        let max = t.iter().copied().fold(0.0, f64::max);
        println!(
            "{name:<42} {:>6.0} ms {:>5.0} ms {:>5.0} ms",
            s.median, s.p90, max
        );
    }
    let all: Vec<f64> = times.iter().flat_map(|(_, t)| t.iter().copied()).collect();
    let s = Summary::of(&all);
    println!(
        "{:<42} {:>6.0} ms {:>5.0} ms   ({} edits)",
        "all edits",
        s.median,
        s.p90,
        all.len()
    );
    // The peer: seeing an edit's effect by running the episode again in the panel (the loop
    // before the preview), with the same config; it also measures what the panel keeps of it.
    let t0 = Instant::now();
    panel.run_selected().map_err(anyhow::Error::msg)?;
    panel.wait_idle();
    let row = panel.runs.rows.last().expect("the run just made");
    let bytes: usize = row.steps.iter().map(|s| s.ga_map_png.len()).sum();
    println!(
        "peer: re-running {episode_id} in the panel with the edited config: {:.1} s ({} steps; the preview keeps {:.1} kB a step, {:.1} kB at most)",
        t0.elapsed().as_secs_f64(),
        row.steps.len(),
        bytes as f64 / row.steps.len().max(1) as f64 / 1e3,
        row.steps
            .iter()
            .map(|s| s.ga_map_png.len())
            .max()
            .unwrap_or(0) as f64
            / 1e3,
    );
    Ok(())
}

pub(crate) fn bench_render(house_seed: u64, frames: usize) -> Result<()> {
    let house = generate_house(house_seed);
    let nav = NavGrid::build(&house.scene, NavParams::default());
    let config = SimConfig::default();
    let renderer = PrimitiveRenderer::new(&house.scene);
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
        renderer.render_agent_view(&config, pose, 0.0, &mut frame);
    }
    let t = Instant::now();
    for pose in &poses {
        renderer.render_agent_view(&config, pose, 0.0, &mut frame);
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

/// Resident and peak memory of this process from /proc, MiB (0 where /proc is absent).
fn memory_mib() -> (f64, f64) {
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    let field = |name: &str| {
        status
            .lines()
            .find(|l| l.starts_with(name))
            .and_then(|l| l.split_whitespace().nth(1))
            .and_then(|v| v.parse::<f64>().ok())
            .map_or(0.0, |kib| kib / 1024.0)
    };
    (field("VmRSS:"), field("VmHWM:"))
}

/// Which texture sampling `gamap bench scene` renders with.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub(crate) enum SamplerChoice {
    /// The file's own glTF samplers.
    File,
    /// Bilinear at mip level 0 (gamap's exports' LINEAR).
    Level0,
    /// Trilinear with mip-maps (LINEAR_MIPMAP_LINEAR).
    Trilinear,
}

impl SamplerChoice {
    fn apply(self, scene: &mut gamap::sim::scene::MeshScene) {
        use gamap::sim::scene::mesh::Sampler;
        let sampler = match self {
            SamplerChoice::File => return,
            SamplerChoice::Level0 => Sampler::default(),
            SamplerChoice::Trilinear => Sampler::TRILINEAR,
        };
        for t in &mut scene.render.textures {
            t.sampler = sampler;
        }
    }
}

/// What `gamap bench scene` measures and how.
pub(crate) struct SceneBench {
    pub house: Option<u64>,
    pub z: f64,
    pub frames: usize,
    pub separate_semantic_pass: bool,
    pub occlusion_culling: bool,
    pub sampler: SamplerChoice,
    pub psnr_frames: usize,
}

pub(crate) fn bench_scene(path: &std::path::Path, bench: &SceneBench) -> Result<()> {
    use anyhow::Context;
    use gamap::sim::render::{FrameProfile, MeshRenderer};
    use gamap::sim::scene::file::{ReadOptions, load_scene};
    let &SceneBench {
        house,
        z,
        frames,
        separate_semantic_pass,
        occlusion_culling,
        sampler,
        psnr_frames,
    } = bench;
    let (rss0, _) = memory_mib();
    let t = Instant::now();
    let mut scene = load_scene(path, ReadOptions::default())?;
    sampler.apply(&mut scene);
    let renderer = if separate_semantic_pass {
        MeshRenderer::with_separate_semantic_pass(&scene)
    } else {
        MeshRenderer::new(&scene)
    }
    .with_occlusion_culling(occlusion_culling);
    let load_s = t.elapsed().as_secs_f64();
    let bounds = scene.render.bounds();
    drop(scene);
    let (rss1, peak) = memory_mib();
    let config = SimConfig::default();
    let intrinsics = config.intrinsics();
    let mut rng = SimRng::stream(house.unwrap_or(0), "bench-poses");
    let poses: Vec<Pose2> = match house {
        Some(seed) => {
            let h = generate_house(seed);
            let nav = NavGrid::build(&h.scene, NavParams::default());
            (0..frames.max(1))
                .map(|_| {
                    let p = nav.sample_navigable(&mut rng).unwrap_or(h.scene.bounds_min);
                    Pose2::new(
                        p.x,
                        p.y,
                        rng.range(-std::f64::consts::PI, std::f64::consts::PI),
                    )
                })
                .collect()
        }
        None => {
            let (lo, hi) = bounds.context("the scene has no triangles")?;
            (0..frames.max(1))
                .map(|_| {
                    Pose2::new(
                        rng.range(f64::from(lo[0]), f64::from(hi[0])),
                        rng.range(f64::from(lo[1]), f64::from(hi[1])),
                        rng.range(-std::f64::consts::PI, std::f64::consts::PI),
                    )
                })
                .collect()
        }
    };
    let mut frame = Frame::new(intrinsics.width, intrinsics.height);
    for pose in poses.iter().take(10) {
        renderer.render_agent_view(&config, pose, z, &mut frame);
    }
    let mut profile = FrameProfile::default();
    let t = Instant::now();
    for pose in &poses {
        let camera = gamap::geometry::camera_from_agent(pose, z + config.camera_height, 0.0);
        renderer.render_profiled(
            &intrinsics,
            &camera,
            config.depth_range(),
            &mut frame,
            Some(&mut profile),
        );
    }
    let secs = t.elapsed().as_secs_f64();
    let n = poses.len() as f64;
    println!(
        "scene {}: {} triangles, loaded and prepared in {load_s:.1} s; renderer holds {:.0} MiB; process RSS {rss0:.0} -> {rss1:.0} MiB (peak {peak:.0} MiB)",
        path.display(),
        renderer.triangle_count(),
        renderer.memory_bytes() as f64 / (1024.0 * 1024.0),
    );
    println!(
        "{} frames {}x{} (RGB, depth, instances) on one thread in {secs:.2} s: {:.1} frames/s ({:.2} ms/frame: raster {:.2} (cull, transform, rasterize), shade {:.2}, instances {:.2}); {:.0} % of clusters drawn, {:.0} % in view but hidden",
        poses.len(),
        intrinsics.width,
        intrinsics.height,
        n / secs,
        1000.0 * secs / n,
        1000.0 * profile.raster_s / n,
        1000.0 * profile.shade_s / n,
        1000.0 * profile.semantic_s / n,
        100.0 * profile.clusters_drawn as f64 / profile.clusters.max(1) as f64,
        100.0 * profile.clusters_occluded as f64 / profile.clusters.max(1) as f64
    );
    if psnr_frames > 0 {
        drop(renderer);
        let scene = load_scene(path, ReadOptions::default())?;
        let poses = &poses[..psnr_frames.min(poses.len())];
        let psnr = supersampled_psnr(&scene, &config, poses, z);
        println!(
            "PSNR against a 4 x 4 supersampled render (level 0, box-filtered), {} frames: level-0 bilinear {:.2} dB, trilinear {:.2} dB, the file's samplers {:.2} dB",
            poses.len(),
            psnr[0],
            psnr[1],
            psnr[2],
        );
    }
    Ok(())
}

/// PSNR (dB, over every RGB byte of `poses`' frames) of level-0 bilinear, trilinear and the
/// scene's own samplers, each against the mean of 4 × 4 subpixels rendered with level-0
/// bilinear: the reference of an anti-aliased picture.
fn supersampled_psnr(
    scene: &gamap::sim::scene::MeshScene,
    config: &SimConfig,
    poses: &[Pose2],
    z: f64,
) -> [f64; 3] {
    use gamap::sim::render::MeshRenderer;
    const SS: u32 = 4;
    let with = |choice: SamplerChoice| {
        let mut s = scene.clone();
        choice.apply(&mut s);
        MeshRenderer::new(&s)
    };
    let level0 = with(SamplerChoice::Level0);
    let candidates = [
        &level0,
        &with(SamplerChoice::Trilinear),
        &with(SamplerChoice::File),
    ];
    let k = config.intrinsics();
    let big = gamap::geometry::Intrinsics::from_hfov(
        k.width * SS,
        k.height * SS,
        config.hfov_deg.to_radians(),
    );
    let (mut reference, mut frame) = (
        Frame::new(big.width, big.height),
        Frame::new(k.width, k.height),
    );
    let mut squared = [0f64; 3];
    let mut count = 0usize;
    for pose in poses {
        let camera = gamap::geometry::camera_from_agent(pose, z + config.camera_height, 0.0);
        level0.render(&big, &camera, config.depth_range(), &mut reference);
        let (w, bw) = (k.width as usize, big.width as usize);
        let mean: Vec<f64> = (0..3 * w * k.height as usize)
            .map(|i| {
                let (px, c) = (i / 3, i % 3);
                let (x, y) = (px % w, px / w);
                let mut sum = 0u32;
                for dy in 0..SS as usize {
                    for dx in 0..SS as usize {
                        let (bx, by) = (x * SS as usize + dx, y * SS as usize + dy);
                        sum += u32::from(reference.rgb[3 * (by * bw + bx) + c]);
                    }
                }
                f64::from(sum) / f64::from(SS * SS)
            })
            .collect();
        for (acc, r) in squared.iter_mut().zip(candidates) {
            r.render(&k, &camera, config.depth_range(), &mut frame);
            *acc += frame
                .rgb
                .iter()
                .zip(&mean)
                .map(|(&a, &b)| (f64::from(a) - b).powi(2))
                .sum::<f64>();
        }
        count += mean.len();
    }
    squared.map(|e| 10.0 * (255.0f64.powi(2) / (e / count.max(1) as f64).max(1e-12)).log10())
}

pub(crate) fn bench_perception(args: &BenchPerceptionArgs) -> Result<()> {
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
