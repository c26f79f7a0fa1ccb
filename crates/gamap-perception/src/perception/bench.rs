//! `gamap bench perception`: the patch pyramid's time per frame in gamap, next to the Python
//! onnxruntime peer (`scripts/clip/bench_ort.py`) run on the same model, image and settings.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use crate::attributes::{AttributeSet, Provenance};
use crate::perception::LevelAggregation;
use crate::perception::patch::{PatchScorer, PatchTimings};
use crate::perception::{ClipModel, PerceptionError, Scorer};

/// The Python packages the peer imports, and how to get them.
pub const PEER_PACKAGES: &str = "Pillow numpy onnxruntime==1.32.0 torch torchvision";

/// Median and 90th percentile of a sample, milliseconds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Summary {
    /// Median.
    pub median: f64,
    /// 90th percentile (nearest rank).
    pub p90: f64,
}

impl Summary {
    /// Summary of `values` (empty → NaN).
    pub fn of(values: &[f64]) -> Self {
        let mut v = values.to_vec();
        v.sort_by(f64::total_cmp);
        let pick = |q: f64| {
            if v.is_empty() {
                f64::NAN
            } else {
                v[((q * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1]
            }
        };
        let median = if v.is_empty() {
            f64::NAN
        } else if v.len() % 2 == 1 {
            v[v.len() / 2]
        } else {
            (v[v.len() / 2 - 1] + v[v.len() / 2]) / 2.0
        };
        Self {
            median,
            p90: pick(0.9),
        }
    }
}

/// gamap's figures.
#[derive(Clone, Debug)]
pub struct BenchReport {
    /// Patches per frame.
    pub patches: usize,
    /// Whole frame: preprocessing + batched inference + cosines and per-pixel aggregation.
    pub frame_ms: Summary,
    /// Preprocessing per patch.
    pub preprocess_ms_per_patch: Summary,
    /// The encoder run per frame.
    pub inference_ms: Summary,
    /// Cosines and per-pixel aggregation per frame.
    pub aggregate_ms: Summary,
}

/// Times `reps` frames (after two untimed ones) of the patch scorer on one RGB8 image.
pub fn bench_patch_pyramid(
    model: Arc<ClipModel>,
    rgb: &[u8],
    width: usize,
    height: usize,
    levels: usize,
    reps: usize,
) -> Result<BenchReport, PerceptionError> {
    let mut scorer = PatchScorer::new(model, levels, LevelAggregation::Average);
    // The paper's default channel count (1 affordance + 3 parts).
    scorer.set_attributes(&AttributeSet {
        target: "chair".into(),
        affordances: vec!["sitting".into()],
        geometric: vec![
            "chair backrest".into(),
            "chair seat".into(),
            "chair leg".into(),
        ],
        provenance: Provenance::CuratedDefault,
    })?;
    // Every run encodes: the pyramid cache would otherwise answer repeats of one frame.
    for _ in 0..2 {
        scorer.model().clear_pyramid_cache();
        scorer.score_rgb(rgb, width, height)?;
    }
    let mut runs: Vec<PatchTimings> = Vec::with_capacity(reps);
    let mut totals = Vec::with_capacity(reps);
    for _ in 0..reps.max(1) {
        scorer.model().clear_pyramid_cache();
        let t = std::time::Instant::now();
        let (_, timings) = scorer.score_rgb(rgb, width, height)?;
        totals.push(t.elapsed().as_secs_f64() * 1e3);
        runs.push(timings);
    }
    let patches = runs[0].patches;
    let ms = |f: fn(&PatchTimings) -> f64| runs.iter().map(|r| f(r) * 1e3).collect::<Vec<_>>();
    Ok(BenchReport {
        patches,
        frame_ms: Summary::of(&totals),
        preprocess_ms_per_patch: Summary::of(
            &ms(|r| r.preprocess_s)
                .iter()
                .map(|v| v / patches as f64)
                .collect::<Vec<_>>(),
        ),
        inference_ms: Summary::of(&ms(|r| r.inference_s)),
        aggregate_ms: Summary::of(&ms(|r| r.aggregate_s)),
    })
}

/// The Python peer's answer (its JSON line, with the fields the comparison uses).
#[derive(Clone, Debug)]
pub struct PeerReport {
    /// The interpreter that ran it.
    pub python: PathBuf,
    /// Median ms per frame (preprocessing + inference).
    pub frame_ms_median: f64,
    /// Median preprocessing ms per patch.
    pub preprocess_ms_per_patch_median: f64,
    /// Median inference ms per frame.
    pub infer_ms_median: f64,
    /// The whole JSON line.
    pub raw: serde_json::Value,
}

/// Whether `python` can import what the peer needs.
fn has_peer_packages(python: &Path) -> bool {
    std::process::Command::new(python)
        .args(["-c", "import PIL, numpy, onnxruntime, torch, torchvision"])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .status()
        .is_ok_and(|s| s.success())
}

/// The interpreter for the peer: `explicit` if given, else the project's `.venv` python when it
/// has the packages, else `python3`.
pub fn peer_python(explicit: Option<&Path>) -> Result<PathBuf, String> {
    if let Some(p) = explicit {
        return if has_peer_packages(p) {
            Ok(p.to_path_buf())
        } else {
            Err(format!(
                "{} cannot import the peer's packages: run `{} -m pip install {PEER_PACKAGES}`",
                p.display(),
                p.display()
            ))
        };
    }
    let mut candidates = Vec::new();
    if let Ok(cwd) = std::env::current_dir() {
        for dir in cwd.ancestors() {
            candidates.push(dir.join(".venv/bin/python"));
        }
    }
    candidates.push(PathBuf::from("python3"));
    candidates
        .into_iter()
        .find(|p| has_peer_packages(p))
        .ok_or_else(|| {
            format!(
                "no Python with the peer's packages was found: run `.venv/bin/pip install {PEER_PACKAGES}` (or pass --python PATH)"
            )
        })
}

/// Runs `scripts/clip/bench_ort.py` with the same settings and reads its JSON line.
#[allow(clippy::too_many_arguments)]
pub fn run_python_peer(
    python: &Path,
    script: &Path,
    model_dir: &Path,
    image: &Path,
    levels: usize,
    reps: usize,
    threads: usize,
    int8: bool,
) -> Result<PeerReport, String> {
    let mut cmd = std::process::Command::new(python);
    cmd.arg(script)
        .arg("--model-dir")
        .arg(model_dir)
        .arg("--image")
        .arg(image)
        .args([
            "--levels",
            &levels.to_string(),
            "--reps",
            &reps.to_string(),
            "--threads",
            &threads.to_string(),
        ]);
    if int8 {
        cmd.arg("--int8");
    }
    let out = cmd
        .output()
        .map_err(|e| format!("cannot run {}: {e}", python.display()))?;
    if !out.status.success() {
        let stderr = String::from_utf8_lossy(&out.stderr);
        return Err(format!(
            "{} failed: {}",
            script.display(),
            stderr.lines().last().unwrap_or("no message")
        ));
    }
    let stdout = String::from_utf8_lossy(&out.stdout);
    let line = stdout
        .lines()
        .rev()
        .find(|l| l.trim_start().starts_with('{'))
        .ok_or_else(|| format!("{} printed no JSON line", script.display()))?;
    let raw: serde_json::Value =
        serde_json::from_str(line).map_err(|e| format!("the peer's JSON is malformed: {e}"))?;
    let get = |k: &str| {
        raw[k]
            .as_f64()
            .ok_or_else(|| format!("the peer's JSON has no number '{k}'"))
    };
    Ok(PeerReport {
        python: python.to_path_buf(),
        frame_ms_median: get("frame_ms_median")?,
        preprocess_ms_per_patch_median: get("preprocess_ms_per_patch_median")?,
        infer_ms_median: get("infer_ms_median")?,
        raw,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn median_and_p90_by_nearest_rank() {
        let s = Summary::of(&[5.0, 1.0, 3.0, 2.0, 4.0, 6.0, 7.0, 8.0, 9.0, 10.0]);
        assert_eq!(s.median, 5.5);
        assert_eq!(s.p90, 9.0);
        let s = Summary::of(&[3.0]);
        assert_eq!((s.median, s.p90), (3.0, 3.0));
        assert!(Summary::of(&[]).median.is_nan());
    }
}
