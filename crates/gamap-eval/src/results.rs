//! Per-episode results: one JSON line per finished episode in `<out_dir>/episodes.jsonl`.
//!
//! The file is the single source of truth for resume, merge and summaries, so it is written
//! defensively: each record is one `write` of a full line followed by `sync_data`, so a killed
//! run loses at most the episode in flight. On open, a truncated or garbled last line (the write
//! the kill interrupted) is dropped and the file rewritten without it, atomically; a bad line
//! anywhere else means the file was edited or damaged and is refused.

use std::collections::{BTreeMap, HashSet};
use std::fs::{File, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use serde::{Deserialize, Serialize};

use crate::failure::{DecisiveStep, FailureType};
use gamap_sim::episode::Episode;
use gamap_task::task::metrics::EpisodeMetrics;

/// The results file name inside an output folder.
pub const EPISODES_FILE: &str = "episodes.jsonl";

/// The outcome of one finished episode, as stored in `episodes.jsonl`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpisodeRecord {
    /// Episode id from the episode file.
    pub episode_id: String,
    /// Scene of the episode.
    pub scene_id: String,
    /// Target category name.
    pub category: String,
    /// Method name (e.g. `gamap`, `random`).
    pub method: String,
    /// Hash of the full configuration that produced this record; resume and merge key on it.
    pub config_hash: String,
    /// Seed of the episode's random choices.
    pub seed: u64,
    /// Habitat's metrics of the episode (steps, path length, success, SPL, SoftSPL, DTS, start
    /// and final distance, STOP called), as top-level keys of the record.
    #[serde(flatten)]
    pub metrics: EpisodeMetrics,
    /// Why the episode failed; `None` on success (or when the runner could not tell).
    pub failure: Option<FailureType>,
    /// Wall time of the episode, seconds. Not part of the result: merge ignores it.
    pub seconds: f64,
    /// Mean wall time of the agent's perception (scoring and detection) per frame, milliseconds;
    /// absent in files written before it was recorded. A timing: merge ignores it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub perception_ms_mean: Option<f64>,
    /// Mean wall time of a whole agent step per frame, milliseconds; absent in older files.
    /// A timing: merge ignores it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub step_ms_mean: Option<f64>,
    /// The step(s) that decided a failure ([`crate::failure::decisive_steps`]); empty on
    /// success, and absent in files written before it was recorded.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub decisive: Vec<DecisiveStep>,
    /// Method-specific facts.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub extra: BTreeMap<String, serde_json::Value>,
}

impl EpisodeRecord {
    /// A record from an episode, its metrics and run facts; `extra` starts empty.
    pub fn new(
        episode: &Episode,
        method: &str,
        config_hash: &str,
        seed: u64,
        metrics: &EpisodeMetrics,
        failure: Option<FailureType>,
        seconds: f64,
    ) -> Self {
        Self {
            episode_id: episode.episode_id.clone(),
            scene_id: episode.scene_id.clone(),
            category: episode.object_category.clone(),
            method: method.to_string(),
            config_hash: config_hash.to_string(),
            seed,
            metrics: *metrics,
            failure,
            seconds,
            perception_ms_mean: None,
            step_ms_mean: None,
            decisive: Vec::new(),
            extra: BTreeMap::new(),
        }
    }

    /// The resume/merge key.
    pub fn key(&self) -> (String, String) {
        (self.episode_id.clone(), self.config_hash.clone())
    }

    /// Checks the record can be stored and read back: JSON has no NaN or infinity, so a
    /// non-finite number would become `null` and make the file unreadable.
    pub fn validate(&self) -> Result<(), String> {
        let numbers = [
            ("path_length", self.metrics.path_length),
            ("spl", self.metrics.spl),
            ("soft_spl", self.metrics.soft_spl),
            ("dts", self.metrics.dts),
            ("start_distance", self.metrics.start_distance),
            ("final_distance", self.metrics.final_distance),
            ("seconds", self.seconds),
            ("perception_ms_mean", self.perception_ms_mean.unwrap_or(0.0)),
            ("step_ms_mean", self.step_ms_mean.unwrap_or(0.0)),
        ];
        if let Some((name, v)) = numbers.iter().find(|(_, v)| !v.is_finite()) {
            return Err(format!(
                "the record of episode '{}' has a non-finite {name} ({v}); the runner must produce finite metrics",
                self.episode_id
            ));
        }
        if self.episode_id.is_empty() || self.config_hash.is_empty() {
            return Err(
                "a record needs a non-empty episode_id and config_hash to be resumable".into(),
            );
        }
        Ok(())
    }

    /// Whether two records describe the same result: every field but the timings must agree.
    pub fn same_result(&self, other: &EpisodeRecord) -> bool {
        // `decisive` is analysis added later: a record written before it existed still
        // describes the same result.
        let either_lacks_decisive = self.decisive.is_empty() || other.decisive.is_empty();
        let strip = |r: &EpisodeRecord| {
            let mut v = serde_json::to_value(r).expect("records always serialise");
            if let Some(o) = v.as_object_mut() {
                for timing in ["seconds", "perception_ms_mean", "step_ms_mean"] {
                    o.remove(timing);
                }
                if either_lacks_decisive {
                    o.remove("decisive");
                }
            }
            v
        };
        strip(self) == strip(other)
    }
}

/// Why a results file could not be used.
#[derive(Debug, thiserror::Error)]
pub enum ResultsError {
    /// Reading or writing failed.
    #[error("cannot access results file {path}: {source}; check the output folder and free space")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// A line before the last one does not parse.
    #[error(
        "results file {path} line {line} is not a valid episode record ({message}); only the last line may be damaged by a killed run, so fix or delete that line by hand"
    )]
    Garbled {
        /// The file.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// The parse error.
        message: String,
    },
    /// The same (episode, config) appears twice.
    #[error(
        "results file {path} holds episode '{episode_id}' for config {config_hash} twice (lines {first} and {second}); delete one of them"
    )]
    DuplicateInFile {
        /// The file.
        path: PathBuf,
        /// Episode id.
        episode_id: String,
        /// Config hash.
        config_hash: String,
        /// First line.
        first: usize,
        /// Repeat line.
        second: usize,
    },
    /// An append of a key already present.
    #[error(
        "episode '{episode_id}' for config {config_hash} is already in {path}; results are never written twice"
    )]
    AlreadyRecorded {
        /// The file.
        path: PathBuf,
        /// Episode id.
        episode_id: String,
        /// Config hash.
        config_hash: String,
    },
    /// A record that cannot be stored.
    #[error("cannot store a record in {path}: {message}")]
    InvalidRecord {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// Another process holds the folder.
    #[error(
        "another run is writing {path}; wait for it to finish or use a different output folder"
    )]
    Busy {
        /// The file.
        path: PathBuf,
    },
}

/// Records read from a results file.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ReadRecords {
    /// The records, in file order.
    pub records: Vec<EpisodeRecord>,
    /// Whether a damaged last line was dropped.
    pub dropped_tail: bool,
}

/// Reads a results file without changing it. A missing file is empty; a damaged last line is
/// dropped (and reported in `dropped_tail`); a damaged earlier line or a repeated key is an error.
pub fn read_records(path: &Path) -> Result<ReadRecords, ResultsError> {
    let bytes = match std::fs::read(path) {
        Ok(b) => b,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(ReadRecords::default()),
        Err(source) => {
            return Err(ResultsError::Io {
                path: path.to_path_buf(),
                source,
            });
        }
    };
    // Lines are split on bytes so a tail cut inside a UTF-8 sequence is just a damaged line.
    let lines: Vec<(usize, &[u8])> = bytes
        .split(|&b| b == b'\n')
        .enumerate()
        .map(|(i, l)| (i + 1, l))
        .filter(|(_, l)| !l.iter().all(u8::is_ascii_whitespace))
        .collect();
    let mut out = ReadRecords::default();
    let mut seen: BTreeMap<(String, String), usize> = BTreeMap::new();
    for (pos, &(line, text)) in lines.iter().enumerate() {
        let parsed = std::str::from_utf8(text)
            .map_err(|e| e.to_string())
            .and_then(|s| serde_json::from_str::<EpisodeRecord>(s).map_err(|e| e.to_string()));
        let record = match parsed {
            Ok(r) => r,
            Err(_) if pos + 1 == lines.len() => {
                out.dropped_tail = true;
                break;
            }
            Err(message) => {
                return Err(ResultsError::Garbled {
                    path: path.to_path_buf(),
                    line,
                    message,
                });
            }
        };
        if let Some(&first) = seen.get(&record.key()) {
            return Err(ResultsError::DuplicateInFile {
                path: path.to_path_buf(),
                episode_id: record.episode_id,
                config_hash: record.config_hash,
                first,
                second: line,
            });
        }
        seen.insert(record.key(), line);
        out.records.push(record);
    }
    // A complete record missing only its newline is kept, but the file must be rewritten so the
    // next append starts on a fresh line.
    if !out.dropped_tail && !bytes.is_empty() && !bytes.ends_with(b"\n") {
        out.dropped_tail = true;
    }
    Ok(out)
}

/// Writes `bytes` to `path` atomically: a temporary file in the same folder, synced, renamed.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let dir = path
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "file".into());
    let tmp = dir.join(format!(".{name}.tmp-{}", std::process::id()));
    {
        let mut f = File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
    }
    std::fs::rename(&tmp, path)?;
    // Persist the rename itself; not every platform lets a folder be opened, so best effort.
    if let Ok(d) = File::open(dir) {
        d.sync_all().ok();
    }
    Ok(())
}

struct Inner {
    file: File,
    records: Vec<EpisodeRecord>,
    keys: HashSet<(String, String)>,
}

/// `<out_dir>/episodes.jsonl`, open for appending, with the records already in it.
///
/// Opening takes an exclusive lock on `<out_dir>/.lock` so two runs cannot interleave lines in
/// one file. Appends go through `&self` (a mutex inside) so the harness can hold a shared
/// reference while its single writer appends.
pub struct ResultsFile {
    path: PathBuf,
    dropped_tail: bool,
    inner: Mutex<Inner>,
    // Held for the lifetime of the value: dropping it releases the lock.
    _lock: File,
}

impl ResultsFile {
    /// Opens (creating the folder and file) and reads the existing records, repairing a damaged
    /// last line by rewriting the file without it.
    pub fn open(out_dir: &Path) -> Result<Self, ResultsError> {
        let path = out_dir.join(EPISODES_FILE);
        let io = |source| ResultsError::Io {
            path: path.clone(),
            source,
        };
        std::fs::create_dir_all(out_dir).map_err(io)?;
        let lock = OpenOptions::new()
            .create(true)
            .truncate(false)
            .write(true)
            .open(out_dir.join(".lock"))
            .map_err(io)?;
        match lock.try_lock() {
            Ok(()) => {}
            Err(std::fs::TryLockError::WouldBlock) => {
                return Err(ResultsError::Busy { path: path.clone() });
            }
            // Some file systems cannot lock; the lock is a safety net, not a requirement.
            Err(std::fs::TryLockError::Error(_)) => {}
        }
        let read = read_records(&path)?;
        if read.dropped_tail {
            let mut text = String::new();
            for r in &read.records {
                text.push_str(&serde_json::to_string(r).expect("records always serialise"));
                text.push('\n');
            }
            write_atomic(&path, text.as_bytes()).map_err(io)?;
        }
        let file = OpenOptions::new()
            .create(true)
            .append(true)
            .open(&path)
            .map_err(io)?;
        let keys = read.records.iter().map(EpisodeRecord::key).collect();
        Ok(Self {
            path,
            dropped_tail: read.dropped_tail,
            inner: Mutex::new(Inner {
                file,
                records: read.records,
                keys,
            }),
            _lock: lock,
        })
    }

    fn inner(&self) -> std::sync::MutexGuard<'_, Inner> {
        // A panic while holding the lock cannot leave Inner half-updated (the push follows the
        // successful write), so a poisoned lock is still usable.
        self.inner.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// The file's path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Whether opening dropped a damaged last line (the episode a killed run was writing).
    pub fn dropped_tail(&self) -> bool {
        self.dropped_tail
    }

    /// All records, in file order.
    pub fn records(&self) -> Vec<EpisodeRecord> {
        self.inner().records.clone()
    }

    /// Number of records.
    pub fn len(&self) -> usize {
        self.inner().records.len()
    }

    /// Whether the file has no records.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Whether this episode already has a record for this config.
    pub fn contains(&self, episode_id: &str, config_hash: &str) -> bool {
        self.inner()
            .keys
            .contains(&(episode_id.to_string(), config_hash.to_string()))
    }

    /// Appends one record as one line, flushed and synced before returning.
    pub fn append(&self, record: &EpisodeRecord) -> Result<(), ResultsError> {
        record
            .validate()
            .map_err(|message| ResultsError::InvalidRecord {
                path: self.path.clone(),
                message,
            })?;
        let mut inner = self.inner();
        if inner.keys.contains(&record.key()) {
            return Err(ResultsError::AlreadyRecorded {
                path: self.path.clone(),
                episode_id: record.episode_id.clone(),
                config_hash: record.config_hash.clone(),
            });
        }
        let mut line = serde_json::to_string(record).expect("records always serialise");
        line.push('\n');
        let io = |source| ResultsError::Io {
            path: self.path.clone(),
            source,
        };
        // One write of the whole line: with O_APPEND a kill leaves at most this line partial.
        inner.file.write_all(line.as_bytes()).map_err(io)?;
        inner.file.flush().map_err(io)?;
        inner.file.sync_data().map_err(io)?;
        inner.keys.insert(record.key());
        inner.records.push(record.clone());
        Ok(())
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// A fresh empty folder under the system temp dir.
    pub(crate) fn temp_dir(tag: &str) -> PathBuf {
        use std::sync::atomic::{AtomicUsize, Ordering};
        static N: AtomicUsize = AtomicUsize::new(0);
        let dir = std::env::temp_dir().join(format!(
            "gamap-results-{tag}-{}-{}",
            std::process::id(),
            N.fetch_add(1, Ordering::Relaxed)
        ));
        std::fs::remove_dir_all(&dir).ok();
        dir
    }

    pub(crate) fn record(id: &str, config: &str, success: bool) -> EpisodeRecord {
        EpisodeRecord {
            episode_id: id.into(),
            scene_id: "gamap/house-1".into(),
            category: "chair".into(),
            method: "fake".into(),
            config_hash: config.into(),
            seed: 3,
            metrics: EpisodeMetrics {
                steps: 40,
                path_length: 5.5,
                success,
                spl: if success { 0.5 } else { 0.0 },
                soft_spl: 0.25,
                dts: if success { 0.0 } else { 1.5 },
                start_distance: 4.0,
                final_distance: if success { 0.05 } else { 1.6 },
                called_stop: success,
            },
            failure: if success {
                None
            } else {
                Some(FailureType::Exploration)
            },
            seconds: 0.1,
            perception_ms_mean: None,
            step_ms_mean: None,
            decisive: Vec::new(),
            extra: BTreeMap::new(),
        }
    }

    #[test]
    fn appends_survive_reopen_and_duplicates_are_refused() {
        let dir = temp_dir("append");
        {
            let f = ResultsFile::open(&dir).unwrap();
            assert!(f.is_empty());
            let mut r = record("a", "c1", true);
            r.extra.insert("frontiers".into(), serde_json::json!(12));
            f.append(&r).unwrap();
            f.append(&record("a", "c2", false)).unwrap();
            let again = f.append(&record("a", "c1", false)).unwrap_err().to_string();
            assert!(again.contains("already in"), "{again}");
            assert!(f.contains("a", "c2") && !f.contains("b", "c1"));
        }
        let f = ResultsFile::open(&dir).unwrap();
        assert!(!f.dropped_tail());
        let recs = f.records();
        assert_eq!(recs.len(), 2);
        assert_eq!(recs[0].extra["frontiers"], serde_json::json!(12));
        assert_eq!(recs[1].failure, Some(FailureType::Exploration));
        // Exactly one line per record.
        let text = std::fs::read_to_string(f.path()).unwrap();
        assert_eq!(text.lines().count(), 2);
        std::fs::remove_dir_all(dir).ok();
    }

    #[test]
    fn a_second_open_of_the_same_folder_is_busy() {
        let dir = temp_dir("busy");
        let first = ResultsFile::open(&dir).unwrap();
        let err = ResultsFile::open(&dir)
            .err()
            .expect("second open must fail");
        assert!(err.to_string().contains("another run is writing"), "{err}");
        drop(first);
        ResultsFile::open(&dir).unwrap();
        std::fs::remove_dir_all(dir).ok();
    }

    #[test]
    fn a_committed_line_reads_back_and_writes_again_key_for_key() {
        // The first record of docs/results/val-drop-nearest/gamap: the metrics are one flattened
        // EpisodeMetrics, and the keys keep the order every committed file has.
        let line = r#"{"episode_id":"1000-0","scene_id":"gamap/house-1000","category":"chair","method":"gamap","config_hash":"e489ccbe861a190a","seed":0,"steps":27,"path_length":2.500000000000001,"success":true,"spl":0.7125338595079065,"soft_spl":0.6986942916898768,"dts":0.0,"start_distance":1.7813346487697668,"final_distance":0.03459891954507384,"called_stop":true,"failure":null,"seconds":5.414730013,"perception_ms_mean":120.82603129629632,"step_ms_mean":136.08915492592592,"extra":{"detection_frames":{"elsewhere":0,"on_goal":11}}}"#;
        let record: EpisodeRecord = serde_json::from_str(line).unwrap();
        assert_eq!(record.metrics.steps, 27);
        assert!(record.metrics.success && record.metrics.called_stop);
        assert_eq!(serde_json::to_string(&record).unwrap(), line);
    }

    #[test]
    fn records_read_back_are_written_again_digit_for_digit() {
        // Values of committed val records that serde_json's default parser reads one unit in
        // the last place off (3.9999999999999982, 0.936030407733584): a resume that rewrites a
        // file after a damaged tail, `eval merge` and a sweep's reuse all write parsed records.
        let dir = temp_dir("digits");
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join(EPISODES_FILE);
        let mut r = record("a", "c", true);
        r.metrics.path_length = 3.9999999999999987;
        r.metrics.spl = 0.9360304077335839;
        let line = serde_json::to_string(&r).unwrap();
        assert!(
            line.contains(":3.9999999999999987,") && line.contains(":0.9360304077335839,"),
            "{line}"
        );
        std::fs::write(&path, format!("{line}\n{{\"episode_id\":\"b\"")).unwrap();
        let f = ResultsFile::open(&dir).unwrap();
        assert!(f.dropped_tail());
        assert_eq!(
            f.records()[0].metrics.path_length.to_bits(),
            r.metrics.path_length.to_bits()
        );
        assert_eq!(
            f.records()[0].metrics.spl.to_bits(),
            r.metrics.spl.to_bits()
        );
        drop(f);
        assert_eq!(std::fs::read_to_string(&path).unwrap(), format!("{line}\n"));
        std::fs::remove_dir_all(dir).ok();
    }

    #[test]
    fn damaged_last_line_is_dropped_and_the_file_rewritten() {
        let dir = temp_dir("tail");
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join(EPISODES_FILE);
        let full = |id: &str| serde_json::to_string(&record(id, "c", true)).unwrap();
        let partial = &full("z")[..30];
        std::fs::write(&path, format!("{}\n{}\n{partial}", full("x"), full("y"))).unwrap();
        let f = ResultsFile::open(&dir).unwrap();
        assert!(f.dropped_tail());
        assert_eq!(f.len(), 2);
        assert_eq!(
            std::fs::read_to_string(&path).unwrap(),
            format!("{}\n{}\n", full("x"), full("y"))
        );
        f.append(&record("z", "c", true)).unwrap();
        drop(f);
        assert_eq!(read_records(&path).unwrap().records.len(), 3);

        // A complete last record without its newline is kept, and the newline restored.
        std::fs::write(&path, full("x")).unwrap();
        let f = ResultsFile::open(&dir).unwrap();
        assert_eq!(f.len(), 1);
        f.append(&record("y", "c", true)).unwrap();
        drop(f);
        assert_eq!(read_records(&path).unwrap().records.len(), 2);

        // A last line of NUL bytes (a crash after the size grew) is dropped too.
        std::fs::write(&path, format!("{}\n\0\0\0\0\n", full("x"))).unwrap();
        let f = ResultsFile::open(&dir).unwrap();
        assert!(f.dropped_tail());
        assert_eq!(f.len(), 1);
        std::fs::remove_dir_all(dir).ok();
    }

    #[test]
    fn garbled_middle_line_is_refused_with_file_and_line() {
        let dir = temp_dir("middle");
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join(EPISODES_FILE);
        let full = |id: &str| serde_json::to_string(&record(id, "c", true)).unwrap();
        let before = format!("{}\n{{\"episode_id\": 4\n{}\n", full("x"), full("y"));
        std::fs::write(&path, &before).unwrap();
        let err = ResultsFile::open(&dir)
            .err()
            .expect("must refuse")
            .to_string();
        assert!(err.contains(&path.display().to_string()), "{err}");
        assert!(err.contains("line 2"), "{err}");
        // The file is left untouched for the user to inspect.
        assert_eq!(std::fs::read_to_string(&path).unwrap(), before);

        std::fs::write(&path, format!("{}\n{}\n", full("x"), full("x"))).unwrap();
        let dup = ResultsFile::open(&dir)
            .err()
            .expect("must refuse")
            .to_string();
        assert!(dup.contains("twice (lines 1 and 2)"), "{dup}");
        std::fs::remove_dir_all(dir).ok();
    }

    #[test]
    fn per_frame_timings_are_optional_and_round_trip() {
        // A line written before the timings existed still reads, with no timings.
        let mut old = serde_json::to_value(record("a", "c", true)).unwrap();
        let fields = old.as_object_mut().unwrap();
        assert!(!fields.contains_key("perception_ms_mean"));
        fields.remove("extra");
        let read: EpisodeRecord = serde_json::from_value(old).unwrap();
        assert_eq!(read.perception_ms_mean, None);
        let mut r = record("a", "c", true);
        r.perception_ms_mean = Some(3.25);
        r.step_ms_mean = Some(4.5);
        let line = serde_json::to_string(&r).unwrap();
        assert!(line.contains("\"perception_ms_mean\":3.25"), "{line}");
        assert_eq!(serde_json::from_str::<EpisodeRecord>(&line).unwrap(), r);
        r.step_ms_mean = Some(f64::INFINITY);
        assert!(r.validate().unwrap_err().contains("step_ms_mean"));
    }

    #[test]
    fn non_finite_numbers_are_not_stored() {
        let dir = temp_dir("nan");
        let f = ResultsFile::open(&dir).unwrap();
        let mut r = record("a", "c", true);
        r.metrics.spl = f64::NAN;
        let err = f.append(&r).unwrap_err().to_string();
        assert!(err.contains("non-finite spl"), "{err}");
        assert!(f.is_empty());
        std::fs::remove_dir_all(dir).ok();
    }

    #[test]
    fn same_result_ignores_only_wall_time() {
        let a = record("a", "c", true);
        let mut b = a.clone();
        b.seconds = 99.0;
        b.perception_ms_mean = Some(12.5);
        b.step_ms_mean = Some(20.0);
        assert!(a.same_result(&b));
        b.metrics.spl = 0.4;
        assert!(!a.same_result(&b));
        let mut c = a.clone();
        c.extra.insert("k".into(), serde_json::json!("v"));
        assert!(!a.same_result(&c));
        // Decisive steps are compared only when both records have them (older files lack them).
        use crate::failure::{DecisiveKind, DecisiveStep};
        let mut d = a.clone();
        d.decisive = vec![DecisiveStep {
            step: 3,
            kind: DecisiveKind::OutOfSteps,
        }];
        assert!(a.same_result(&d) && d.same_result(&a));
        let mut e = d.clone();
        e.decisive[0].step = 4;
        assert!(!d.same_result(&e));
    }
}
