//! Reader for the scikit-fmm reference grids in `tests/fixtures/fmm/` (written by
//! `scripts/fmm_reference.py`), shared by the accuracy tests and `benches/fmm.rs`.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

/// One reference case: an obstacle grid, its goal cells and (optionally) scikit-fmm's field.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct FmmCase {
    /// Case name (the file stem).
    pub name: String,
    /// Grid rows.
    pub rows: usize,
    /// Grid columns.
    pub cols: usize,
    /// Cell size in metres.
    pub cell_size: f64,
    /// Goal cells `(row, col)`.
    pub goals: Vec<(usize, usize)>,
    /// Row-major run lengths of the obstacle mask, starting with a free run.
    pub obstacle_runs: Vec<usize>,
    /// scikit-fmm's second-order distances in metres (NaN where masked or unreachable); empty
    /// when the case carries no reference.
    #[serde(skip)]
    pub reference: Vec<f32>,
    /// scikit-fmm's first-order distances (`order=1`), same conventions.
    #[serde(skip)]
    pub reference_order1: Vec<f32>,
}

impl FmmCase {
    /// The directory holding the committed fixtures.
    pub fn fixture_dir() -> PathBuf {
        gamap_task::checkout_dir().join("tests/fixtures/fmm")
    }

    /// Loads `<dir>/<name>.json` and, when present, `<dir>/<name>.f32`.
    pub fn load(dir: &Path, name: &str) -> anyhow::Result<Self> {
        let header = std::fs::read_to_string(dir.join(format!("{name}.json")))
            .map_err(|e| anyhow::anyhow!("cannot read FMM fixture {name}.json in {dir:?}: {e}"))?;
        let mut case: FmmCase = serde_json::from_str(&header)
            .map_err(|e| anyhow::anyhow!("FMM fixture {name}.json is malformed: {e}"))?;
        let n = case.rows * case.cols;
        if case.obstacle_runs.iter().sum::<usize>() != n {
            anyhow::bail!(
                "FMM fixture {name}: obstacle runs do not cover {n} cells; regenerate it"
            );
        }
        case.reference = read_f32(&dir.join(format!("{name}.f32")), n)?;
        case.reference_order1 = read_f32(&dir.join(format!("{name}.o1.f32")), n)?;
        Ok(case)
    }

    /// Every case in `dir` (sorted by name).
    pub fn load_all(dir: &Path) -> anyhow::Result<Vec<Self>> {
        let mut names: Vec<String> = std::fs::read_dir(dir)?
            .filter_map(|e| e.ok())
            .filter_map(|e| {
                let p = e.path();
                (p.extension()? == "json").then(|| p.file_stem()?.to_str().map(str::to_owned))?
            })
            .collect();
        names.sort();
        names.iter().map(|n| Self::load(dir, n)).collect()
    }

    /// The obstacle mask, row-major.
    pub fn obstacles(&self) -> Vec<bool> {
        let mut out = Vec::with_capacity(self.rows * self.cols);
        for (k, &run) in self.obstacle_runs.iter().enumerate() {
            out.extend(std::iter::repeat_n(k % 2 == 1, run));
        }
        out
    }

    /// The traversible mask (the obstacle mask negated).
    pub fn traversible(&self) -> Vec<bool> {
        self.obstacles().into_iter().map(|o| !o).collect()
    }

    /// A case from an obstacle mask (no reference), e.g. for benchmarks.
    pub fn from_mask(
        name: &str,
        obstacles: &[bool],
        rows: usize,
        cols: usize,
        cell_size: f64,
        goals: Vec<(usize, usize)>,
    ) -> Self {
        let mut runs = Vec::new();
        let mut current = false;
        let mut count = 0;
        for &o in obstacles {
            if o == current {
                count += 1;
            } else {
                runs.push(count);
                current = o;
                count = 1;
            }
        }
        runs.push(count);
        Self {
            name: name.to_owned(),
            rows,
            cols,
            cell_size,
            goals,
            obstacle_runs: runs,
            reference: Vec::new(),
            reference_order1: Vec::new(),
        }
    }

    /// Writes the header (`<dir>/<name>.json`) that `scripts/fmm_bench.py` reads.
    pub fn save_header(&self, dir: &Path) -> anyhow::Result<PathBuf> {
        let path = dir.join(format!("{}.json", self.name));
        std::fs::write(&path, serde_json::to_string(self)?)?;
        Ok(path)
    }
}

/// Reads `n` little-endian f32 values, or nothing when the file does not exist.
fn read_f32(path: &Path, n: usize) -> anyhow::Result<Vec<f32>> {
    if !path.exists() {
        return Ok(Vec::new());
    }
    let raw = std::fs::read(path)?;
    if raw.len() != 4 * n {
        anyhow::bail!(
            "FMM fixture {path:?} has {} bytes, expected {}; regenerate it",
            raw.len(),
            4 * n
        );
    }
    Ok(raw
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .collect())
}
