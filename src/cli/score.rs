//! `gamap score`: one image scored against a target's attributes.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result};
use clap::Args;

use gamap::geometry::Pose2;
use gamap::observation::Observation;
use gamap::perception::{PerceptionBackend, Precision, ScorerKind};

#[derive(Args)]
pub(crate) struct ScoreArgs {
    /// RGB image (PNG).
    #[arg(long)]
    pub(crate) image: PathBuf,
    /// Target category (chair, sofa, bed, toilet, tv_monitor, plant).
    #[arg(long)]
    pub(crate) target: String,
    /// Pyramid levels L (1 + 4 + 16 patches for 3).
    #[arg(long, default_value_t = 3)]
    pub(crate) levels: usize,
    /// Scorer: patch, gradient or both.
    #[arg(long, default_value = "patch")]
    pub(crate) method: String,
    /// Model directory (default: the config's `[perception] model`).
    #[arg(long)]
    pub(crate) model: Option<String>,
    /// N_a: affordance attributes from the curated list.
    #[arg(long, default_value_t = 1)]
    pub(crate) affordances: usize,
    /// N_g: geometric-part attributes from the curated list.
    #[arg(long, default_value_t = 3)]
    pub(crate) geometric: usize,
    /// ONNX Runtime threads.
    #[arg(long, default_value_t = 2)]
    pub(crate) threads: usize,
    /// Use the model's int8 encoders.
    #[arg(long)]
    pub(crate) int8: bool,
    /// Fixed colour scale of the heat maps, MIN,MAX (raw CLIP cosines sit around 0.15-0.35).
    #[arg(long, default_value = "0.15,0.35")]
    pub(crate) scale: String,
    /// Output folder.
    #[arg(long)]
    pub(crate) out: PathBuf,
}

/// An RGB8 PNG as (pixels, width, height).
pub(crate) fn load_rgb(path: &std::path::Path) -> Result<(Vec<u8>, usize, usize)> {
    let img = image::open(path)
        .with_context(|| format!("cannot read image {}: give a PNG file", path.display()))?
        .to_rgb8();
    let (w, h) = (img.width() as usize, img.height() as usize);
    Ok((img.into_raw(), w, h))
}

pub(crate) fn score(args: &ScoreArgs) -> Result<()> {
    let category: gamap::task::Category = args.target.parse()?;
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
    let scorer: ScorerKind = args.method.parse()?;
    let defaults = gamap::perception::PerceptionConfig::default();
    let config = gamap::perception::PerceptionConfig {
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
        depth_clip: None,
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
        let files = gamap::viz::score_pictures::write_scores(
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
