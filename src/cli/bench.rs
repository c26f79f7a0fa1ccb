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
use gamap::sim::render::{Frame, Renderer};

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
    /// The CLIP patch pyramid per frame (preprocessing + batched inference + aggregation),
    /// beside the Python onnxruntime peer on the same model and image.
    Perception(BenchPerceptionArgs),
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

pub(crate) fn bench_render(house_seed: u64, frames: usize) -> Result<()> {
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
        config.render_view(&renderer, pose, &mut frame);
    }
    let t = Instant::now();
    for pose in &poses {
        config.render_view(&renderer, pose, &mut frame);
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
