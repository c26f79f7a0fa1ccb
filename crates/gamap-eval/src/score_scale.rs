//! Measures the range a model's GA scores take on the agent's maps, on a tuning split (`calib`,
//! never `val`): the `[[score_scale]]` that pictures, recordings and the panel colour them on.
//!
//! The configured agent runs each episode; every [`SAMPLE_EVERY`]-th step and at its last step,
//! the fused GA score (mean over channels) of every scored cell of its map joins a histogram.
//! The scale is a low and a high percentile of it: the band where the map's values lie, so
//! that the differences between frontiers take the whole colour scale, while a few outliers
//! are clamped instead of squeezing the rest into one colour.

use std::sync::Mutex;

use rayon::prelude::*;

use crate::runner::{RunError, StepObserver, run_episode};
use gamap_agent::agent::{Agent, StepTrace};
use gamap_agent::config::Config;
use gamap_perception::perception::{PerceptionBackend, scorer_name};
use gamap_sim::env::Privileged;
use gamap_sim::episode::{Episode, EpisodeSet};
use gamap_task::Observation;
use gamap_task::observation::Action;

/// Steps between two samples of an episode's map (and its last step).
pub const SAMPLE_EVERY: usize = 10;
/// The histogram's range: cosines (and the oracle's 0–1 scores) lie inside it.
const HIST_LO: f32 = -1.0;
const HIST_HI: f32 = 1.0;
/// Bins of the histogram: 0.001 wide, finer than any scale's end needs.
const BINS: usize = 2000;

/// Why measuring failed.
#[derive(Debug, thiserror::Error)]
pub enum ScaleError {
    /// An episode could not be run.
    #[error("episode {episode}: {source}")]
    Run {
        /// The episode.
        episode: String,
        /// The cause.
        source: RunError,
    },
    /// No episode mapped a score.
    #[error(
        "no scored map cells in {0} episodes: check --split and --limit, and that the configured perception scores frames"
    )]
    NoScores(usize),
    /// Bad percentiles.
    #[error("the percentiles must satisfy 0 <= low < high <= 100, not {0} and {1}")]
    BadPercentiles(f64, f64),
    /// The oracle has no scale to measure.
    #[error(
        "the oracle's scores are 0 to 1 by construction and are drawn so: measure a CLIP model (--perception clip)"
    )]
    Oracle,
}

/// A histogram of scores on [`HIST_LO`, `HIST_HI`] (values outside go to the end bins).
#[derive(Clone, Debug, PartialEq)]
pub struct ScoreHistogram {
    counts: Vec<u64>,
}

impl Default for ScoreHistogram {
    fn default() -> Self {
        Self {
            counts: vec![0; BINS],
        }
    }
}

impl ScoreHistogram {
    /// Counts one value (NaN is skipped).
    pub fn add(&mut self, v: f32) {
        if !v.is_finite() {
            return;
        }
        let t = (v - HIST_LO) / (HIST_HI - HIST_LO);
        let bin = ((t * BINS as f32).floor().max(0.0) as usize).min(BINS - 1);
        self.counts[bin] += 1;
    }

    /// Adds another histogram's counts.
    pub fn merge(&mut self, other: &Self) {
        for (a, b) in self.counts.iter_mut().zip(&other.counts) {
            *a += b;
        }
    }

    /// Values counted.
    pub fn total(&self) -> u64 {
        self.counts.iter().sum()
    }

    /// The value below which `p` percent of the counted values lie (the upper edge of the
    /// bin where the cumulative count reaches it); `None` when nothing is counted.
    pub fn percentile(&self, p: f64) -> Option<f32> {
        let total = self.total();
        if total == 0 {
            return None;
        }
        let wanted = (p / 100.0 * total as f64).ceil().max(1.0) as u64;
        let mut seen = 0;
        for (bin, &n) in self.counts.iter().enumerate() {
            seen += n;
            if seen >= wanted {
                let width = (HIST_HI - HIST_LO) / BINS as f32;
                return Some(HIST_LO + (bin + 1) as f32 * width);
            }
        }
        Some(HIST_HI)
    }
}

/// The measured range.
#[derive(Clone, Debug, PartialEq)]
pub struct ScaleMeasurement {
    /// The scorer measured.
    pub scorer: String,
    /// The percentiles asked for.
    pub percentiles: (f64, f64),
    /// Their values: the scale's ends.
    pub lo: f32,
    /// The high end.
    pub hi: f32,
    /// The median, for the note.
    pub median: f32,
    /// Episodes run.
    pub episodes: usize,
    /// Map samples taken.
    pub samples: usize,
    /// Cell values counted.
    pub cells: u64,
}

impl ScaleMeasurement {
    /// The `[[score_scale]]` section for the model's `model.toml`; `invocation` is the
    /// command that measured it (with the model and config, so the section is not pasted into
    /// another model's file unnoticed).
    pub fn manifest_entry(&self, invocation: &str) -> String {
        let invocation = invocation.replace('\\', "\\\\").replace('"', "\\\"");
        format!(
            "[[score_scale]]\nscorer = \"{}\"\nlo = {:.3}\nhi = {:.3}\ncalibrated_by = \"{invocation}: {} episodes, {} map samples (every {SAMPLE_EVERY} steps and the last), {} scored cells; percentiles {} and {} of the fused GA score; median {:.3}\"\n",
            self.scorer,
            self.lo,
            self.hi,
            self.episodes,
            self.samples,
            self.cells,
            self.percentiles.0,
            self.percentiles.1,
            self.median
        )
    }
}

/// Collects one episode's map samples.
struct ScaleObserver {
    histogram: ScoreHistogram,
    samples: usize,
}

impl StepObserver for ScaleObserver {
    fn on_step(&mut self, _: &Observation, trace: &StepTrace, agent: &Agent, _: &Privileged<'_>) {
        if !(trace.step.is_multiple_of(SAMPLE_EVERY) || trace.action == Action::Stop) {
            return;
        }
        self.samples += 1;
        for &v in agent.maps().ga_scores() {
            self.histogram.add(v);
        }
    }
}

/// Runs `episodes` under `config` (`jobs` at once) and measures the fused GA score's
/// percentiles `percentiles` (low, high) over the agents' maps.
pub fn measure_score_scale(
    config: &Config,
    set: &EpisodeSet,
    episodes: &[&Episode],
    percentiles: (f64, f64),
    jobs: usize,
) -> Result<ScaleMeasurement, ScaleError> {
    let (plo, phi) = percentiles;
    if !((0.0..100.0).contains(&plo) && plo < phi && phi <= 100.0) {
        return Err(ScaleError::BadPercentiles(plo, phi));
    }
    if config.perception.backend == PerceptionBackend::Oracle {
        return Err(ScaleError::Oracle);
    }
    measure_maps(config, set, episodes, percentiles, jobs)
}

/// [`measure_score_scale`] for any perception (the tests' oracle too).
fn measure_maps(
    config: &Config,
    set: &EpisodeSet,
    episodes: &[&Episode],
    (plo, phi): (f64, f64),
    jobs: usize,
) -> Result<ScaleMeasurement, ScaleError> {
    let run_one = |episode: &Episode| -> Result<ScaleObserver, ScaleError> {
        let mut observer = ScaleObserver {
            histogram: ScoreHistogram::default(),
            samples: 0,
        };
        run_episode(config, set, episode, Some(&mut observer)).map_err(|source| {
            ScaleError::Run {
                episode: episode.episode_id.clone(),
                source,
            }
        })?;
        Ok(observer)
    };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(jobs.max(1))
        .build()
        .expect("a rayon pool of a positive size builds");
    let done = Mutex::new(0usize);
    let per_episode: Vec<ScaleObserver> = pool.install(|| {
        episodes
            .par_iter()
            .map(|e| {
                let r = run_one(e);
                let mut n = done.lock().expect("counter lock");
                *n += 1;
                eprint!(
                    "\rmeasuring the score scale: {}/{} episodes",
                    *n,
                    episodes.len()
                );
                r
            })
            .collect::<Result<_, _>>()
    })?;
    eprintln!();
    let mut histogram = ScoreHistogram::default();
    let mut samples = 0;
    for o in &per_episode {
        histogram.merge(&o.histogram);
        samples += o.samples;
    }
    let (Some(lo), Some(hi), Some(median)) = (
        histogram.percentile(plo),
        histogram.percentile(phi),
        histogram.percentile(50.0),
    ) else {
        return Err(ScaleError::NoScores(episodes.len()));
    };
    Ok(ScaleMeasurement {
        scorer: scorer_name(&config.perception).to_string(),
        percentiles: (plo, phi),
        // One bin apart at least, so that the scale is never empty.
        lo,
        hi: hi.max(lo + (HIST_HI - HIST_LO) / BINS as f32),
        median,
        episodes: episodes.len(),
        samples,
        cells: histogram.total(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use gamap_sim::episode::load_split;

    /// Every value [`measure_score_scale`] counts, kept whole (the reference for its
    /// histogram).
    struct AllValues(Vec<f32>);

    impl StepObserver for AllValues {
        fn on_step(
            &mut self,
            _: &Observation,
            trace: &StepTrace,
            agent: &Agent,
            _: &Privileged<'_>,
        ) {
            if trace.step.is_multiple_of(SAMPLE_EVERY) || trace.action == Action::Stop {
                self.0
                    .extend(agent.maps().ga_scores().iter().filter(|v| v.is_finite()));
            }
        }
    }

    #[test]
    fn the_scale_is_the_percentiles_of_the_sampled_map_scores() {
        let set = load_split("val-mini").unwrap();
        let mut config = Config::privileged_oracle();
        config.sim.max_steps = 40;
        let episodes: Vec<&Episode> = set.episodes.iter().take(2).collect();
        // The oracle's map (fast, no model): the measurement itself is the same for any.
        let m = measure_maps(&config, &set, &episodes, (5.0, 95.0), 1).unwrap();
        let mut all = Vec::new();
        for e in &episodes {
            let mut o = AllValues(Vec::new());
            run_episode(&config, &set, e, Some(&mut o)).unwrap();
            all.extend(o.0);
        }
        all.sort_by(f32::total_cmp);
        assert_eq!(m.cells, all.len() as u64);
        let order = |p: f64| all[((p / 100.0 * all.len() as f64).ceil() as usize).max(1) - 1];
        // To a bin (0.001): the histogram gives the upper edge of the order statistic's bin.
        assert!(
            (m.lo - order(5.0)).abs() <= 0.0011,
            "{} vs {}",
            m.lo,
            order(5.0)
        );
        assert!(
            (m.hi - order(95.0)).abs() <= 0.0011,
            "{} vs {}",
            m.hi,
            order(95.0)
        );
        assert_eq!(m.scorer, "oracle");
        assert!(
            m.manifest_entry("gamap eval calibrate-scale --split val-mini")
                .starts_with("[[score_scale]]\nscorer = \"oracle\"")
        );
        assert!(matches!(
            measure_score_scale(&config, &set, &episodes, (50.0, 10.0), 1),
            Err(ScaleError::BadPercentiles(..))
        ));
        // The oracle's scores are 0-1 by construction: nothing to measure for a model.
        assert!(matches!(
            measure_score_scale(&config, &set, &episodes, (1.0, 99.0), 1),
            Err(ScaleError::Oracle)
        ));
    }

    #[test]
    fn percentiles_of_a_known_sample_are_its_order_statistics_to_a_bin() {
        let mut h = ScoreHistogram::default();
        // 0.000, 0.001, …, 0.999: the p-th percentile is p/100, to a bin's width (0.001).
        for k in 0..1000 {
            h.add(k as f32 / 1000.0 + 0.0005);
        }
        h.add(f32::NAN);
        assert_eq!(h.total(), 1000);
        for p in [1.0, 50.0, 99.0] {
            let v = h.percentile(p).unwrap();
            assert!((v - p as f32 / 100.0).abs() <= 0.0011, "p{p}: {v}");
        }
        // Values outside the range land in the end bins.
        let mut h = ScoreHistogram::default();
        h.add(-5.0);
        h.add(5.0);
        assert!(h.percentile(1.0).unwrap() <= -0.999);
        assert_eq!(h.percentile(100.0).unwrap(), 1.0);
        assert_eq!(ScoreHistogram::default().percentile(50.0), None);
    }
}
