//! Calibrates the zero-shot detector's threshold on a tuning split (`calib`, never `val`).
//!
//! CLIP cosines are not probabilities and differ between models, so the threshold that turns a
//! per-pixel score into "the target is here" must be measured per model. The configured agent
//! drives each episode with the *privileged* oracle detector, so its trajectories look the way a
//! good detector's would (exploring, then approaching the target). On every frame, each
//! candidate query's per-pixel score is compared with the ground-truth goal pixels, for every
//! candidate threshold at once. The threshold chosen is the one whose *first* detection in an
//! episode is most often on the goal: that detection is the one the agent acts on.

use std::sync::Mutex;

use nalgebra::Point2;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::failure::{NEAREST_FRACTION, goal_points, near_goal};
use crate::runner::{RunError, StepObserver, attributes_for, run_episode};
use gamap_agent::agent::{Agent, StepTrace, ZeroShotDetector};
use gamap_agent::config::{Config, DetectorKind};
use gamap_perception::perception::DetectionQuery;
use gamap_perception::perception::PerceptionError;
use gamap_sim::env::Privileged;
use gamap_sim::episode::{Episode, EpisodeSet};
use gamap_task::Observation;

/// Why calibration failed.
#[derive(Debug, thiserror::Error)]
pub enum CalibrationError {
    /// An episode could not be run.
    #[error("episode {episode}: {source}")]
    Run {
        /// The episode.
        episode: String,
        /// The cause.
        source: RunError,
    },
    /// A detector could not be built or could not score a frame.
    #[error("episode {episode}: {source}")]
    Perception {
        /// The episode.
        episode: String,
        /// The cause.
        source: PerceptionError,
    },
    /// Nothing to calibrate on.
    #[error("no episodes to calibrate on: check --split and --limit")]
    NoEpisodes,
    /// Bad threshold grid.
    #[error("the threshold grid must hold at least one finite value")]
    NoThresholds,
}

/// Per-frame counts of one query: for each threshold, the pixels at or above it (valid depth,
/// inside the detector's height band) and whether those pixels are on a goal by
/// [`crate::failure::detection_hits_goal`]'s rule.
type FrameCounts = Vec<(u32, bool)>;

/// One frame of one episode.
#[derive(Clone, Debug)]
struct FrameStat {
    /// Goal pixels with valid depth reach the detector's minimum.
    visible: bool,
    /// Counts per query (in the order of the queries calibrated).
    counts: Vec<FrameCounts>,
}

/// How one threshold of one query fares.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ThresholdRow {
    /// The per-pixel threshold.
    pub threshold: f32,
    /// Frames where the detector fires.
    pub detections: usize,
    /// Of those, detections whose pixels are mostly on a goal object.
    pub correct_detections: usize,
    /// Frames where the goal is visible (at least `min_pixels` goal pixels).
    pub visible_frames: usize,
    /// Episodes whose first detection is on a goal object.
    pub first_correct: usize,
    /// Episodes whose first detection is elsewhere (the agent would walk to it and stop).
    pub first_false: usize,
    /// Episodes without any detection.
    pub never: usize,
}

impl ThresholdRow {
    /// Correct detections over all detections (1 when there are none).
    pub fn precision(&self) -> f64 {
        if self.detections == 0 {
            1.0
        } else {
            self.correct_detections as f64 / self.detections as f64
        }
    }

    /// Correct detections over frames with the goal visible.
    pub fn recall(&self) -> f64 {
        if self.visible_frames == 0 {
            0.0
        } else {
            self.correct_detections as f64 / self.visible_frames as f64
        }
    }
}

/// The calibration of one query.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct QueryCalibration {
    /// The phrases scored.
    pub query: DetectionQuery,
    /// Pyramid levels of the detection scorer.
    pub levels: usize,
    /// Fewest pixels that make a detection.
    pub min_pixels: usize,
    /// One row per candidate threshold, ascending.
    pub rows: Vec<ThresholdRow>,
    /// Index of the chosen row: most episodes whose first detection is correct, ties to the
    /// higher threshold (fewer false detections).
    pub best: usize,
}

/// The frame precision the detector's headline figure is read at: recall where at least 90 %
/// of the frames it fires on are right (issue 18's measure, in the model card).
pub const HEADLINE_PRECISION: f64 = 0.9;

impl QueryCalibration {
    /// The chosen row.
    pub fn best_row(&self) -> &ThresholdRow {
        &self.rows[self.best]
    }

    /// The row with the highest per-frame recall among those that fire at least once with a
    /// precision of at least `precision` (ties to the higher threshold); `None` when no
    /// threshold reaches it.
    pub fn recall_at_precision(&self, precision: f64) -> Option<&ThresholdRow> {
        self.rows
            .iter()
            .filter(|r| r.detections > 0 && r.precision() >= precision)
            .max_by(|a, b| {
                a.recall()
                    .total_cmp(&b.recall())
                    .then(a.threshold.total_cmp(&b.threshold))
            })
    }
}

/// What [`calibrate`] measured.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Calibration {
    /// Episodes run.
    pub episodes: usize,
    /// Frames seen.
    pub frames: usize,
    /// One entry per query.
    pub queries: Vec<QueryCalibration>,
}

impl Calibration {
    /// The `[[detection]]` entries to add to the model's `model.toml`, one per query, each
    /// saying how it was calibrated; `config` is the run's (its negatives are recorded, so a
    /// changed vocabulary asks for recalibration), `split` the split's name.
    pub fn manifest_entries(&self, config: &Config, split: &str) -> String {
        let negatives = if config.detector.negatives.is_empty() {
            String::new()
        } else {
            let quoted: Vec<String> = config
                .detector
                .negatives
                .iter()
                .map(|n| format!("{n:?}"))
                .collect();
            format!("negatives = [{}]\n", quoted.join(", "))
        };
        // Written only when not the average, as the manifest leaves the average out.
        let aggregation = config.detector.level_aggregation;
        let aggregation = if aggregation.is_average() {
            String::new()
        } else {
            format!("level_aggregation = \"{}\"\n", aggregation.name())
        };
        let localisation = config.detector.localisation;
        let localisation = if localisation.is_patch() {
            String::new()
        } else {
            format!("localisation = \"{}\"\n", localisation.name())
        };
        let mut out = format!(
            "# add to the model's model.toml (the default [detector] query is {}):\n",
            config.detector.query.name()
        );
        for q in &self.queries {
            let row = q.best_row();
            out.push_str(&format!(
                "[[detection]]\nquery = \"{}\"\nlevels = {}\n{aggregation}{localisation}min_pixels = {}\nthreshold = {:.3}\n{negatives}calibrated_by = \"gamap eval calibrate-detector --split {split}: {} episodes, {} frames; first detection on the goal in {} episodes, elsewhere in {}, none in {}; frame precision {:.3}, recall {:.3}\"\n",
                q.query.name(),
                q.levels,
                q.min_pixels,
                row.threshold,
                self.episodes,
                self.frames,
                row.first_correct,
                row.first_false,
                row.never,
                row.precision(),
                row.recall()
            ));
        }
        out
    }

    /// A readable table of every query's rows.
    pub fn table(&self) -> String {
        let mut out = format!("{} episodes, {} frames\n", self.episodes, self.frames);
        for q in &self.queries {
            let p = HEADLINE_PRECISION;
            out.push_str(&match q.recall_at_precision(p) {
                Some(r) => format!(
                    "{}: per-frame recall {:.3} at precision >= {p} (threshold {:.3}, precision {:.3})\n",
                    q.query.name(),
                    r.recall(),
                    r.threshold,
                    r.precision()
                ),
                None => format!(
                    "{}: no threshold of the grid reaches precision {p}\n",
                    q.query.name()
                ),
            });
        }
        out.push_str(&format!(
            "{:<20} {:>9} {:>10} {:>10} {:>10} {:>10} {:>8}\n",
            "query", "threshold", "precision", "recall", "1st right", "1st wrong", "never"
        ));
        for q in &self.queries {
            for (k, r) in q.rows.iter().enumerate() {
                out.push_str(&format!(
                    "{:<20} {:>9.3} {:>10.3} {:>10.3} {:>10} {:>10} {:>8}{}\n",
                    q.query.name(),
                    r.threshold,
                    r.precision(),
                    r.recall(),
                    r.first_correct,
                    r.first_false,
                    r.never,
                    if k == q.best { "  <- chosen" } else { "" }
                ));
            }
        }
        out
    }
}

/// `count` thresholds evenly spaced from `lo` to `hi` inclusive.
pub fn threshold_grid(lo: f32, hi: f32, count: usize) -> Vec<f32> {
    match count {
        0 => Vec::new(),
        1 => vec![lo],
        n => (0..n)
            .map(|k| lo + (hi - lo) * k as f32 / (n - 1) as f32)
            .collect(),
    }
}

/// For every threshold, the pixels at or above it among `candidates` (those in the height
/// band) and whether they hit the goal, by the rule of
/// [`crate::failure::detection_hits_goal`] (`goal` holds the goal pixels' points).
fn frame_counts(
    observation: &Observation,
    scores: &[f32],
    candidates: &[bool],
    goal: &[Point2<f64>],
    thresholds: &[f32],
) -> FrameCounts {
    let lowest = thresholds[0];
    let depth = &observation.depth;
    // (depth, score, pixel) of every candidate reaching the lowest threshold, nearest first.
    let mut near: Vec<(f32, f32, usize)> = (0..scores.len().min(depth.len()))
        .filter(|&i| {
            let (s, d) = (scores[i], depth[i]);
            candidates[i] && s.is_finite() && s >= lowest && observation.is_measurement(d)
        })
        .map(|i| (depth[i], scores[i], i))
        .collect();
    near.sort_by(|a, b| a.0.total_cmp(&b.0));
    thresholds
        .iter()
        .map(|&t| {
            let n = near.iter().filter(|p| p.1 >= t).count();
            if n == 0 {
                return (0, false);
            }
            let k = ((n as f64 * NEAREST_FRACTION).ceil() as usize).clamp(1, n);
            let hit = near
                .iter()
                .filter(|p| p.1 >= t)
                .nth(k - 1)
                .and_then(|p| observation.world_point(p.2))
                .map(|p| p.xy())
                .is_some_and(|point| near_goal(point, goal));
            (n as u32, hit)
        })
        .collect()
}

/// Every n-th goal pixel makes a goal point (at 5 cm cells, a 640×480 frame's goal is dense
/// enough with a quarter of them for a 0.5 m radius test).
const GOAL_POINT_STRIDE: usize = 4;

/// Scores every frame of one episode with every query's detector.
struct CalibrationObserver<'a> {
    detectors: Vec<ZeroShotDetector>,
    goal_ids: Vec<u16>,
    thresholds: &'a [f32],
    min_pixels: usize,
    frames: Vec<FrameStat>,
    error: Option<PerceptionError>,
}

impl StepObserver for CalibrationObserver<'_> {
    fn on_step(
        &mut self,
        observation: &Observation,
        _trace: &StepTrace,
        _agent: &Agent,
        truth: &Privileged<'_>,
    ) {
        if self.error.is_some() {
            return;
        }
        let on_goal: Vec<bool> = truth
            .instance_mask()
            .iter()
            .map(|id| self.goal_ids.contains(id))
            .collect();
        let visible = on_goal
            .iter()
            .zip(observation.zero_outside_depths())
            .filter(|(g, d)| **g && d.is_finite() && *d > 0.0)
            .count()
            >= self.min_pixels;
        let frame_truth = truth.frame_truth();
        let band = self.detectors.first().map(ZeroShotDetector::band);
        let candidates: Vec<bool> = (0..on_goal.len())
            .map(|i| band.is_some_and(|b| b.contains(observation, i)))
            .collect();
        let goal = goal_points(observation, |i| on_goal[i], GOAL_POINT_STRIDE);
        let mut counts = Vec::with_capacity(self.detectors.len());
        for detector in &mut self.detectors {
            let truth_arg = detector_truth(detector, &frame_truth);
            match detector.score_frame(observation, truth_arg) {
                Ok(scores) => counts.push(frame_counts(
                    observation,
                    &scores,
                    &candidates,
                    &goal,
                    self.thresholds,
                )),
                Err(e) => {
                    self.error = Some(e);
                    return;
                }
            }
        }
        self.frames.push(FrameStat { visible, counts });
    }
}

fn detector_truth<'t>(
    detector: &ZeroShotDetector,
    truth: &'t gamap_task::task::truth::FrameTruth<'t>,
) -> Option<&'t gamap_task::task::truth::FrameTruth<'t>> {
    use gamap_agent::agent::Detector;
    detector.is_privileged().then_some(truth)
}

/// Runs `episodes` under `config` (with the oracle detector driving) and measures every
/// query's detections at every threshold. `jobs` episodes run at once.
pub fn calibrate(
    config: &Config,
    set: &EpisodeSet,
    episodes: &[&Episode],
    queries: &[DetectionQuery],
    thresholds: &[f32],
    jobs: usize,
) -> Result<Calibration, CalibrationError> {
    if episodes.is_empty() {
        return Err(CalibrationError::NoEpisodes);
    }
    let mut thresholds: Vec<f32> = thresholds
        .iter()
        .copied()
        .filter(|t| t.is_finite())
        .collect();
    thresholds.sort_by(f32::total_cmp);
    thresholds.dedup();
    if thresholds.is_empty() {
        return Err(CalibrationError::NoThresholds);
    }
    let mut driving = config.clone();
    driving.detector.kind = DetectorKind::Oracle;
    let min_pixels = config.detector.min_pixels;
    let run_one = |episode: &Episode| -> Result<Vec<FrameStat>, CalibrationError> {
        let id = || episode.episode_id.clone();
        let target = episode.category().map_err(|e| CalibrationError::Run {
            episode: id(),
            source: RunError::Sim(e.into()),
        })?;
        let attributes =
            attributes_for(config, episode).map_err(|source| CalibrationError::Run {
                episode: id(),
                source,
            })?;
        let mut detectors = Vec::new();
        for query in queries {
            let mut c = config.clone();
            c.detector.query = *query;
            // Any value: only the scores are used, never this detector's decisions.
            c.detector.threshold = Some(0.0);
            detectors.push(
                ZeroShotDetector::from_config(&c, target, &attributes).map_err(|source| {
                    CalibrationError::Perception {
                        episode: id(),
                        source,
                    }
                })?,
            );
        }
        let mut observer = CalibrationObserver {
            detectors,
            goal_ids: set
                .goals(episode)
                .iter()
                .map(|g| g.object_id as u16)
                .collect(),
            thresholds: &thresholds,
            min_pixels,
            frames: Vec::new(),
            error: None,
        };
        run_episode(&driving, set, episode, Some(&mut observer)).map_err(|source| {
            CalibrationError::Run {
                episode: id(),
                source,
            }
        })?;
        if let Some(source) = observer.error {
            return Err(CalibrationError::Perception {
                episode: id(),
                source,
            });
        }
        Ok(observer.frames)
    };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(jobs.max(1))
        .build()
        .expect("a rayon pool of a positive size builds");
    let done = Mutex::new(0usize);
    let per_episode: Vec<Vec<FrameStat>> = pool.install(|| {
        episodes
            .par_iter()
            .map(|e| {
                let r = run_one(e);
                let mut n = done.lock().expect("counter lock");
                *n += 1;
                eprint!("\rcalibrating: {}/{} episodes", *n, episodes.len());
                r
            })
            .collect::<Result<_, _>>()
    })?;
    eprintln!();
    Ok(summarise(&per_episode, queries, &thresholds, config))
}

fn summarise(
    per_episode: &[Vec<FrameStat>],
    queries: &[DetectionQuery],
    thresholds: &[f32],
    config: &Config,
) -> Calibration {
    let min_pixels = config.detector.min_pixels as u32;
    let fires = |(n, _): (u32, bool)| n >= min_pixels;
    let right = |(_, hit): (u32, bool)| hit;
    let mut out = Vec::new();
    for (qi, query) in queries.iter().enumerate() {
        let mut rows = Vec::new();
        for (j, &threshold) in thresholds.iter().enumerate() {
            let mut row = ThresholdRow {
                threshold,
                detections: 0,
                correct_detections: 0,
                visible_frames: 0,
                first_correct: 0,
                first_false: 0,
                never: 0,
            };
            for frames in per_episode {
                let mut first = None;
                for f in frames {
                    let c = f.counts[qi][j];
                    row.visible_frames += usize::from(f.visible);
                    if fires(c) {
                        row.detections += 1;
                        row.correct_detections += usize::from(right(c));
                        first.get_or_insert(right(c));
                    }
                }
                match first {
                    Some(true) => row.first_correct += 1,
                    Some(false) => row.first_false += 1,
                    None => row.never += 1,
                }
            }
            rows.push(row);
        }
        let best = rows
            .iter()
            .enumerate()
            .max_by_key(|(k, r)| (r.first_correct, *k))
            .map(|(k, _)| k)
            .unwrap_or(0);
        out.push(QueryCalibration {
            query: *query,
            levels: config.detector.levels.max(1),
            min_pixels: config.detector.min_pixels,
            rows,
            best,
        });
    }
    Calibration {
        episodes: per_episode.len(),
        frames: per_episode.iter().map(Vec::len).sum(),
        queries: out,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::failure::detection_hits_goal;

    #[test]
    fn frame_counts_agree_with_the_runners_rule() {
        use gamap_task::geometry::{Intrinsics, Pose2};
        let mut rng = gamap_task::rng::SimRng::new(3);
        let (w, h) = (40usize, 30usize);
        let n = w * h;
        let k = Intrinsics::from_hfov(w as u32, h as u32, 79f64.to_radians());
        let pose = Pose2::new(1.0, 2.0, 0.3);
        let observation = Observation {
            step: 0,
            rgb: vec![0; 3 * n],
            depth: (0..n)
                .map(|i| {
                    if i % 37 == 0 {
                        0.0
                    } else {
                        rng.range(0.5, 5.0) as f32
                    }
                })
                .collect(),
            depth_clip: None,
            intrinsics: k,
            pose,
            world_from_camera: gamap_task::geometry::camera_from_agent(&pose, 0.88, 0.0),
        };
        let scores: Vec<f32> = (0..n).map(|_| rng.range(0.0, 1.0) as f32).collect();
        let candidates: Vec<bool> = (0..n).map(|i| i % 5 != 0).collect();
        // The goal: a block of the image (left columns).
        let goal: Vec<bool> = (0..n).map(|i| i % w < 6).collect();
        let points = goal_points(&observation, |i| goal[i], 1);
        let thresholds = [0.2, 0.5, 0.8, 0.95, 2.0];
        let got = frame_counts(&observation, &scores, &candidates, &points, &thresholds);
        let mut hits = 0;
        for (j, t) in thresholds.iter().enumerate() {
            let pixels: Vec<u32> = (0..n as u32)
                .filter(|&i| {
                    let i = i as usize;
                    candidates[i] && observation.depth[i] > 0.0 && scores[i] >= *t
                })
                .collect();
            let want = (
                pixels.len() as u32,
                detection_hits_goal(&observation, &pixels, |i| goal[i]),
            );
            assert_eq!(got[j], want, "threshold {t}");
            hits += usize::from(want.1);
        }
        assert_eq!(got[4], (0, false));
        assert!(hits < 5, "the case distinguishes hits from misses");
    }

    #[test]
    fn the_chosen_threshold_maximises_correct_first_detections() {
        let config = Config::default();
        let min = config.detector.min_pixels as u32;
        let frame = |visible, counts: Vec<(u32, bool)>| FrameStat {
            visible,
            counts: vec![counts],
        };
        // Three thresholds. Episode A: a false object early that only the lowest threshold
        // sees, then the goal that the two lower ones see. Episode B: the goal, seen by all.
        let a = vec![
            frame(false, vec![(min, false), (0, false), (0, false)]),
            frame(true, vec![(2 * min, true), (min, true), (0, false)]),
        ];
        let b = vec![frame(true, vec![(min, true), (min, true), (min, true)])];
        let c = summarise(&[a, b], &[DetectionQuery::Name], &[0.1, 0.2, 0.3], &config);
        let q = &c.queries[0];
        let firsts: Vec<(usize, usize, usize)> = q
            .rows
            .iter()
            .map(|r| (r.first_correct, r.first_false, r.never))
            .collect();
        assert_eq!(firsts, vec![(1, 1, 0), (2, 0, 0), (1, 0, 1)]);
        assert_eq!(q.best, 1);
        assert_eq!(q.rows[0].detections, 3);
        assert_eq!(q.rows[0].correct_detections, 2);
        assert!((q.rows[1].recall() - 1.0).abs() < 1e-12);
        assert_eq!(c.frames, 3);
        // Precision: 2/3, 2/2, 1/1; recall over the 2 visible frames: 1, 1, 0.5. At 0.9 the
        // best recall is row 1's (row 0 is too imprecise, row 2 recalls less).
        let r = q.recall_at_precision(0.9).expect("a row reaches 0.9");
        assert_eq!(r.threshold, 0.2);
        assert_eq!(q.recall_at_precision(0.5).map(|r| r.threshold), Some(0.2));
        let table = c.table();
        assert!(
            table.contains(
                "name: per-frame recall 1.000 at precision >= 0.9 (threshold 0.200, precision 1.000)"
            ),
            "{table}"
        );
        let none = QueryCalibration {
            rows: vec![q.rows[0].clone()],
            best: 0,
            ..q.clone()
        };
        assert!(none.recall_at_precision(0.9).is_none());

        // The printed sections read back as the manifest's, with the settings they hold for
        // (the non-default aggregation and localisation written, the negatives listed).
        let mut settings = Config::default();
        settings.detector.level_aggregation = gamap_perception::perception::LevelAggregation::Max;
        settings.detector.localisation =
            gamap_perception::perception::DetectionLocalisation::GradCam;
        #[derive(Deserialize)]
        struct Sections {
            detection: Vec<gamap_perception::perception::clip::manifest::DetectionSection>,
        }
        let parsed: Sections = toml::from_str(&c.manifest_entries(&settings, "calib")).unwrap();
        let d = &parsed.detection[0];
        assert_eq!(
            (d.query, d.level_aggregation, d.localisation, d.threshold),
            (
                DetectionQuery::Name,
                settings.detector.level_aggregation,
                settings.detector.localisation,
                0.2
            )
        );
        assert_eq!(d.negatives, settings.detector.negatives);
        // The level average and the whole patch are left out, and read back as themselves.
        let mut settings = config.clone();
        settings.detector.localisation = gamap_perception::perception::DetectionLocalisation::Patch;
        let plain = c.manifest_entries(&settings, "calib");
        assert!(!plain.contains("localisation") && !plain.contains("level_aggregation"));
        let parsed: Sections = toml::from_str(&plain).unwrap();
        assert!(parsed.detection[0].localisation.is_patch());
    }

    #[test]
    fn the_grid_is_inclusive_and_even() {
        assert_eq!(threshold_grid(0.0, 1.0, 5), vec![0.0, 0.25, 0.5, 0.75, 1.0]);
        assert_eq!(threshold_grid(0.3, 0.9, 1), vec![0.3]);
        assert!(threshold_grid(0.0, 1.0, 0).is_empty());
    }
}
