//! `gamap eval` (result folders, merge, detector calibration) and `gamap sweep`.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use clap::{Args, Subcommand};

use gamap::eval::folder::{FolderOptions, FolderRun, run_folder};
use gamap::eval::harness::{Progress, Shard, merge};
use gamap::eval::runner::run_episode;
use gamap::eval::summary::write_summary;
use gamap::sim::episode::load_split;
use gamap::viz::run_keeping_failed_recording;

use super::{EpisodesArgs, MethodArgs};

#[derive(Args)]
pub(crate) struct EvalArgs {
    #[command(subcommand)]
    pub(crate) action: Option<EvalAction>,
    #[command(flatten)]
    pub(crate) episodes: EpisodesArgs,
    /// Output folder (episodes.jsonl, summary.md, summary.json); rerun to resume.
    #[arg(long)]
    pub(crate) out: Option<PathBuf>,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub(crate) jobs: Option<usize>,
    /// Run only shard k of N (1-based, e.g. 2/4), for array jobs; combine with `eval merge`.
    #[arg(long)]
    pub(crate) shard: Option<String>,
    /// Run only the first N episodes of the split.
    #[arg(long)]
    pub(crate) limit: Option<usize>,
    /// No progress line.
    #[arg(long)]
    pub(crate) quiet: bool,
    /// Keep a Rerun recording of each failed episode run now, as DIR/<episode id>.rrd
    /// (default DIR: OUT/recordings); successful episodes leave no file.
    #[arg(long, value_name = "DIR", num_args = 0..=1)]
    pub(crate) record_failures: Option<Option<PathBuf>>,
    #[command(flatten)]
    pub(crate) method: MethodArgs,
}

#[derive(Args)]
pub(crate) struct SweepArgs {
    /// Axes of one group, crossed, e.g. `na=0..3,ng=0..3` (ranges inclusive) or
    /// `fusion=max,average,replacement`; axes: na, ng, levels, level-aggregation, fusion, scorer,
    /// guidance. Repeat for groups run one after the other (not crossed).
    #[arg(long, required = true, value_name = "AXIS=VALUES,...")]
    pub(crate) axes: Vec<String>,
    /// Which episodes, and where their scenes are.
    #[command(flatten)]
    pub(crate) episodes: EpisodesArgs,
    /// Sweep folder: base.toml, one eval folder per point, sweep.json, sweep.csv; rerun to resume.
    #[arg(long)]
    pub(crate) out: PathBuf,
    /// Worker threads per point (default: all cores).
    #[arg(long)]
    pub(crate) jobs: Option<usize>,
    /// Run only the first N episodes of the split at every point.
    #[arg(long)]
    pub(crate) limit: Option<usize>,
    /// No progress line.
    #[arg(long)]
    pub(crate) quiet: bool,
    /// An eval folder of the same split (repeatable): a point of its config takes its records
    /// instead of running them again (the same config gives the same record).
    #[arg(long, value_name = "EVAL_DIR")]
    pub(crate) reuse: Vec<PathBuf>,
    /// Run only point K of the plan (1-based, in the order `sweep.csv` lists them): one array
    /// task per point on a cluster (scripts/slurm/submit-sweep.sh); a later run without it
    /// finds the points done and writes the index.
    #[arg(long, value_name = "K")]
    pub(crate) point: Option<usize>,
    /// Print how many points these axes give, and nothing else.
    #[arg(long)]
    pub(crate) count_points: bool,
    /// The base config every point starts from.
    #[command(flatten)]
    pub(crate) method: MethodArgs,
}

#[derive(Subcommand)]
pub(crate) enum EvalAction {
    /// Combine shard folders into one and summarise.
    Merge {
        /// Output folder.
        #[arg(long)]
        out: PathBuf,
        /// Shard folders.
        #[arg(required = true)]
        dirs: Vec<PathBuf>,
    },
    /// Compare eval folders with the first, episode by episode: exact McNemar on success, the
    /// paired t test on SPL, all shared episodes and each category apart.
    Compare {
        /// The reference folder (A).
        base: PathBuf,
        /// The folders compared with it (B).
        #[arg(required = true)]
        others: Vec<PathBuf>,
        /// Also pair success within these step counts (e.g. 50,100,200): which run finds the
        /// goal sooner. The same runs' time-to-success, not runs with a smaller budget.
        #[arg(long, value_delimiter = ',', value_name = "STEPS")]
        within_steps: Vec<usize>,
        /// The split the runs are of (name or episode file): adds the rows "goal on another
        /// storey" (every goal view point more than half a storey above or below the start)
        /// and "goal on the start's storey".
        #[arg(long)]
        split: Option<String>,
    },
    /// Measure the zero-shot detector's precision and first-detection accuracy over a grid of
    /// thresholds on a tuning split (never on val), and print the model's [detection] section.
    CalibrateDetector(Box<CalibrateArgs>),
    /// Measure the range the configured scorer's fused GA scores take on the agent's maps on a
    /// tuning split (never on val), and print the model's [[score_scale]] section: the range
    /// pictures, recordings and the panel colour scores on.
    CalibrateScale(Box<CalibrateScaleArgs>),
}

/// The episodes a calibration runs: a tuning split, its first N, so many at once.
#[derive(Args)]
pub(crate) struct TuningEpisodes {
    /// Tuning split (houses unseen by training and by val).
    #[arg(long, default_value = "calib")]
    pub(crate) split: String,
    /// Only the first N episodes.
    #[arg(long)]
    pub(crate) limit: Option<usize>,
    /// Episodes run at once (default: all cores).
    #[arg(long)]
    pub(crate) jobs: Option<usize>,
}

impl TuningEpisodes {
    /// The split's first `limit` episodes.
    fn take<'a>(
        &self,
        set: &'a gamap::sim::episode::EpisodeSet,
    ) -> Vec<&'a gamap::sim::episode::Episode> {
        set.episodes
            .iter()
            .take(self.limit.unwrap_or(usize::MAX))
            .collect()
    }

    /// Episodes at once: `--jobs`, else every core.
    fn jobs(&self) -> usize {
        self.jobs
            .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
    }
}

#[derive(Args)]
pub(crate) struct CalibrateScaleArgs {
    #[command(flatten)]
    pub(crate) episodes: TuningEpisodes,
    /// The low and high percentile of the mapped scores that become the scale's ends.
    #[arg(long, num_args = 2, value_names = ["LOW", "HIGH"], default_values = ["1", "99"])]
    pub(crate) percentiles: Vec<f64>,
    #[command(flatten)]
    pub(crate) method: MethodArgs,
}

pub(crate) fn calibrate_scale(args: CalibrateScaleArgs) -> Result<()> {
    use gamap::eval::score_scale::measure_score_scale;
    let config = args.method.config()?;
    let set = load_split(&args.episodes.split)?;
    let m = measure_score_scale(
        &config,
        &set,
        &args.episodes.take(&set),
        (args.percentiles[0], args.percentiles[1]),
        args.episodes.jobs(),
    )?;
    let mut invocation = format!(
        "gamap eval calibrate-scale --split {} --model {}",
        args.episodes.split, config.perception.model
    );
    if let Some(c) = &args.method.config {
        invocation.push_str(&format!(" --config {}", c.display()));
    }
    print!("{}", m.manifest_entry(&invocation));
    Ok(())
}

#[derive(Args)]
pub(crate) struct CalibrateArgs {
    #[command(flatten)]
    pub(crate) episodes: TuningEpisodes,
    /// Lowest, highest threshold and their count.
    #[arg(long, num_args = 3, value_names = ["LO", "HI", "N"], default_values = ["0.0", "0.8", "41"])]
    pub(crate) grid: Vec<f32>,
    /// Write the full measurement here as JSON.
    #[arg(long, value_name = "FILE.json")]
    pub(crate) out: Option<PathBuf>,
    #[command(flatten)]
    pub(crate) method: MethodArgs,
}

pub(crate) fn calibrate_detector(args: CalibrateArgs) -> Result<()> {
    use gamap::eval::calibrate::{calibrate, threshold_grid};
    let config = args.method.config()?;
    let set = load_split(&args.episodes.split)?;
    let episodes = args.episodes.take(&set);
    let count = args.grid[2];
    if !(count >= 1.0 && count.fract() == 0.0) {
        bail!("--grid LO HI N needs a whole number N of at least 1, not {count}");
    }
    let thresholds = threshold_grid(args.grid[0], args.grid[1], count as usize);
    let result = calibrate(
        &config,
        &set,
        &episodes,
        gamap::perception::DetectionQuery::ALL,
        &thresholds,
        args.episodes.jobs(),
    )?;
    print!("{}", result.table());
    if let Some(path) = &args.out {
        std::fs::write(path, serde_json::to_string_pretty(&result)?)
            .with_context(|| format!("cannot write {}", path.display()))?;
    }
    print!(
        "\n{}",
        result.manifest_entries(&config, &args.episodes.split)
    );
    Ok(())
}

/// `gamap eval compare`: one table per folder against the base.
fn compare(
    base: &std::path::Path,
    others: &[PathBuf],
    within_steps: &[usize],
    split: Option<&str>,
) -> Result<()> {
    use gamap::eval::paired::{compare, compare_solved_within, format_p};
    use gamap::eval::results::{EPISODES_FILE, read_records};
    let read = |dir: &std::path::Path| -> Result<Vec<gamap::eval::results::EpisodeRecord>> {
        let records = read_records(&dir.join(EPISODES_FILE))?.records;
        if records.is_empty() {
            anyhow::bail!(
                "{} has no records; give folders that `gamap eval --out` wrote",
                dir.join(EPISODES_FILE).display()
            );
        }
        Ok(records)
    };
    let a = read(base)?;
    let mut categories: Vec<String> = a.iter().map(|r| r.category.clone()).collect();
    categories.sort();
    categories.dedup();
    // Episode id -> goal on another storey, from the split's episodes.
    let another_storey: Option<std::collections::HashMap<String, bool>> = split
        .map(|name| -> Result<_> {
            let set = load_split(name)?;
            Ok(set
                .episodes
                .iter()
                .map(|e| (e.episode_id.clone(), set.goal_on_another_storey(e)))
                .collect())
        })
        .transpose()?;
    if let Some(map) = &another_storey
        && let Some(r) = a.iter().find(|r| !map.contains_key(&r.episode_id))
    {
        bail!(
            "episode {} of {} is not in split {}: give the split the runs were made on",
            r.episode_id,
            base.display(),
            split.unwrap_or_default()
        );
    }
    /// Which episodes a row keeps.
    enum Row {
        All,
        Storey(bool),
        Category(String),
    }
    for other in others {
        let b = read(other)?;
        println!(
            "A = {}, B = {}
",
            base.display(),
            other.display()
        );
        println!(
            "| episodes | pairs | SR A | SR B | only A | only B | McNemar p | SPL B − A [95 % CI] | paired t p |"
        );
        println!("|---|---|---|---|---|---|---|---|---|");
        let storey_rows = another_storey.iter().flat_map(|_| {
            [
                ("goal on another storey".to_string(), Row::Storey(true)),
                ("goal on the start's storey".to_string(), Row::Storey(false)),
            ]
        });
        let rows = std::iter::once(("all".to_string(), Row::All))
            .chain(storey_rows)
            .chain(
                categories
                    .iter()
                    .map(|c| (c.clone(), Row::Category(c.clone()))),
            );
        for (name, row) in rows {
            let c = compare(&a, &b, |r| match &row {
                Row::All => true,
                Row::Storey(away) => {
                    another_storey.as_ref().and_then(|m| m.get(&r.episode_id)) == Some(away)
                }
                Row::Category(k) => &r.category == k,
            });
            if c.pairs == 0 {
                continue;
            }
            let pct = |s: usize| 100.0 * s as f64 / c.pairs as f64;
            let d = &c.spl_difference;
            let ci = match (d.low, d.high) {
                (Some(l), Some(h)) => format!(
                    "{:+.1} [{:+.1}, {:+.1}]",
                    100.0 * d.mean,
                    100.0 * l,
                    100.0 * h
                ),
                _ => format!("{:+.1}", 100.0 * d.mean),
            };
            println!(
                "| {name} | {} | {:.1} | {:.1} | {} | {} | {} | {ci} | {} |",
                c.pairs,
                pct(c.successes[0]),
                pct(c.successes[1]),
                c.only_a,
                c.only_b,
                format_p(c.mcnemar_p),
                c.spl_p.map_or("-".into(), format_p),
            );
        }
        println!();
        if within_steps.is_empty() {
            continue;
        }
        println!("| solved within steps | pairs | A | B | only A | only B | McNemar p |");
        println!("|---|---|---|---|---|---|---|");
        for &steps in within_steps {
            let w = compare_solved_within(&a, &b, steps, |_| true);
            println!(
                "| {steps} | {} | {} | {} | {} | {} | {} |",
                w.pairs,
                w.successes[0],
                w.successes[1],
                w.only_a,
                w.only_b,
                format_p(w.mcnemar_p)
            );
        }
        println!();
    }
    Ok(())
}

pub(crate) fn eval(args: EvalArgs) -> Result<()> {
    if let Some(EvalAction::CalibrateDetector(c)) = args.action {
        return calibrate_detector(*c);
    }
    if let Some(EvalAction::CalibrateScale(c)) = args.action {
        return calibrate_scale(*c);
    }
    if let Some(EvalAction::Compare {
        base,
        others,
        within_steps,
        split,
    }) = args.action
    {
        return compare(&base, &others, &within_steps, split.as_deref());
    }
    if let Some(EvalAction::Merge { out, dirs }) = args.action {
        // Shards of one `--shard k/N` run merge only when they are all there and finished.
        gamap::eval::manifest::check_complete(&dirs)?;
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
    let set = args.episodes.load()?;
    let out = args.out.unwrap_or_else(|| {
        PathBuf::from(format!(
            "results/{}-{}-{}",
            args.episodes.label(),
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
    let options = FolderOptions {
        shard,
        jobs: args
            .jobs
            .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get())),
        progress: if args.quiet {
            Progress::Quiet
        } else {
            Progress::Auto
        },
    };
    let failures_dir = args
        .record_failures
        .map(|dir| dir.unwrap_or_else(|| out.join("recordings")));
    let FolderRun { report, summary } = run_folder(
        &config,
        &episodes,
        &out,
        &options,
        |episode| match &failures_dir {
            None => run_episode(&config, &set, episode, None)
                .map(|run| run.record)
                .map_err(|e| e.to_string()),
            Some(dir) => run_keeping_failed_recording(&config, &set, episode, dir),
        },
    )?;
    for failure in &report.failed {
        eprintln!("episode {} failed: {}", failure.episode_id, failure.error);
    }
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

pub(crate) fn sweep(args: &SweepArgs) -> Result<()> {
    // A built-in split keeps the name it is given (the committed sweeps' indexes hold it);
    // scene files are named so their folder never passes for a built-in split's.
    let split = if args.episodes.scenes_dir.is_some() || args.episodes.episodes.is_some() {
        args.episodes.label()
    } else {
        args.episodes.split.clone()
    };
    let options = gamap::eval::sweep::SweepOptions {
        split: &split,
        jobs: args
            .jobs
            .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get())),
        progress: if args.quiet {
            Progress::Quiet
        } else {
            Progress::Auto
        },
        reuse: &args.reuse,
        only_point: match args.point {
            Some(0) => anyhow::bail!("--point counts from 1: give 1 for the first point"),
            k => k.map(|k| k - 1),
        },
    };
    Ok(gamap::eval::sweep::cli(
        &args.method.config()?,
        &args.axes,
        &args.out,
        args.limit,
        args.count_points,
        &options,
        || {
            args.episodes
                .load()
                .map_err(|e| gamap::eval::sweep::SweepError::Episodes(format!("{e:#}")))
        },
    )?)
}
