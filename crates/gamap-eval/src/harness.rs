//! The episode harness: resumable, shardable, parallel runs that stream records to one writer.
//!
//! Workers in a local rayon pool run episodes and send each finished record through a channel;
//! the calling thread is the only writer, appending records to `episodes.jsonl` in completion
//! order. Episodes whose record for this config is already in the file are skipped (resume), and
//! an episode whose runner fails is reported and not written, so the next run retries it.

use std::collections::{BTreeMap, HashSet};
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::time::Instant;

use rayon::prelude::*;

use crate::results::{EPISODES_FILE, EpisodeRecord, ResultsError, ResultsFile, read_records};
use gamap_sim::episode::Episode;

/// One of `count` disjoint parts of an episode list: the episode at position `i` belongs to the
/// shard with `index == i % count`. Written and parsed as `k/N` with 1-based `k`.
///
/// The rule depends only on positions, so every shard must be given the same episode list.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Shard {
    /// 0-based shard index, `< count`.
    pub index: usize,
    /// Number of shards, `>= 1`.
    pub count: usize,
}

/// A shard string that is not `k/N` with `1 <= k <= N`.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("invalid shard '{text}': {reason}; write it as k/N with 1 <= k <= N, e.g. --shard 2/4")]
pub struct ShardParseError {
    text: String,
    reason: &'static str,
}

impl Shard {
    /// Shard `index` (0-based) of `count`.
    pub fn new(index: usize, count: usize) -> Option<Self> {
        (count >= 1 && index < count).then_some(Self { index, count })
    }

    /// Whether the episode at `position` in the list belongs to this shard.
    pub fn contains(&self, position: usize) -> bool {
        position % self.count == self.index
    }

    /// The episodes of this shard, in list order.
    pub fn select<'a, T>(&self, items: &'a [T]) -> Vec<&'a T> {
        items
            .iter()
            .enumerate()
            .filter(|(i, _)| self.contains(*i))
            .map(|(_, t)| t)
            .collect()
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index + 1, self.count)
    }
}

impl std::str::FromStr for Shard {
    type Err = ShardParseError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let err = |reason| ShardParseError {
            text: s.to_string(),
            reason,
        };
        let (k, n) = s.split_once('/').ok_or_else(|| err("there is no '/'"))?;
        let k: usize = k
            .trim()
            .parse()
            .map_err(|_| err("k is not a whole number"))?;
        let n: usize = n
            .trim()
            .parse()
            .map_err(|_| err("N is not a whole number"))?;
        if n == 0 {
            return Err(err("N must be at least 1"));
        }
        if k == 0 {
            return Err(err("k counts from 1"));
        }
        if k > n {
            return Err(err("k is larger than N"));
        }
        Ok(Self {
            index: k - 1,
            count: n,
        })
    }
}

/// When to draw the progress line on stderr.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Progress {
    /// Only when stderr is a terminal.
    #[default]
    Auto,
    /// Never.
    Quiet,
}

/// How to run a set of episodes.
#[derive(Clone, Copy, Debug)]
pub struct RunOptions<'a> {
    /// Run only this shard of the list.
    pub shard: Option<Shard>,
    /// Worker threads, at least 1.
    pub jobs: usize,
    /// Hash of the configuration; resume skips episodes already recorded under it.
    pub config_hash: &'a str,
    /// Progress display.
    pub progress: Progress,
}

/// An episode that did not produce a record.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct EpisodeFailure {
    /// The episode.
    pub episode_id: String,
    /// The error sentence.
    pub error: String,
}

/// What a run did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RunReport {
    /// Episodes in this shard.
    pub total: usize,
    /// Episodes skipped because the file already had their record for this config.
    pub skipped: usize,
    /// Records written by this run.
    pub completed: usize,
    /// Episodes whose runner failed; they are not written, so a rerun retries them.
    pub failed: Vec<EpisodeFailure>,
    /// Wall time of the run, seconds.
    pub seconds: f64,
}

impl RunReport {
    /// Whether every episode of the shard now has a record.
    pub fn is_complete(&self) -> bool {
        self.failed.is_empty() && self.skipped + self.completed == self.total
    }
}

/// Why a run or a merge could not proceed.
#[derive(Debug, thiserror::Error)]
pub enum HarnessError {
    /// `jobs` was 0.
    #[error("jobs must be at least 1; pass --jobs 1 or more")]
    NoJobs,
    /// The thread pool could not start.
    #[error("cannot start {jobs} worker threads: {message}; try fewer --jobs")]
    ThreadPool {
        /// Requested threads.
        jobs: usize,
        /// The cause.
        message: String,
    },
    /// The episode list repeats an id.
    #[error("episode id '{0}' appears twice in the episode list; episode ids must be unique")]
    DuplicateEpisode(String),
    /// The config hash is empty.
    #[error("the config hash is empty; resume needs a hash that identifies the configuration")]
    EmptyConfigHash,
    /// The results file failed.
    #[error(transparent)]
    Results(#[from] ResultsError),
    /// A shard folder has no results.
    #[error("no results file {0}; pass the output folders of finished shard runs")]
    MissingShard(PathBuf),
    /// Two shards disagree on one episode.
    #[error(
        "episode '{episode_id}' for config {config_hash} has different results in {first} and {second}; the runs are not reproducible or used different code, so rerun that episode in one place"
    )]
    Conflict {
        /// Episode id.
        episode_id: String,
        /// Config hash.
        config_hash: String,
        /// Where the first record came from.
        first: PathBuf,
        /// Where the disagreeing record came from.
        second: PathBuf,
    },
}

/// Runs `episodes` (or one shard of them) into `out`, skipping those already recorded under
/// `options.config_hash`. A panic inside `run_one` counts as that episode's failure.
///
/// A record whose `episode_id` or `config_hash` does not match the episode and the run is a bug in
/// `run_one`; it is reported as a failure rather than written under the wrong key.
pub fn run_episodes_with<E, F>(
    episodes: &[Episode],
    options: &RunOptions<'_>,
    out: &ResultsFile,
    run_one: F,
) -> Result<RunReport, HarnessError>
where
    E: std::fmt::Display,
    F: Fn(&Episode) -> Result<EpisodeRecord, E> + Sync,
{
    let start = Instant::now();
    if options.jobs == 0 {
        return Err(HarnessError::NoJobs);
    }
    let config_hash = options.config_hash;
    if config_hash.is_empty() {
        return Err(HarnessError::EmptyConfigHash);
    }
    let mut ids = HashSet::new();
    for e in episodes {
        if !ids.insert(e.episode_id.as_str()) {
            return Err(HarnessError::DuplicateEpisode(e.episode_id.clone()));
        }
    }
    let mine: Vec<&Episode> = match options.shard {
        Some(s) => s.select(episodes),
        None => episodes.iter().collect(),
    };
    let todo: Vec<&Episode> = mine
        .iter()
        .copied()
        .filter(|e| !out.contains(&e.episode_id, config_hash))
        .collect();
    let mut report = RunReport {
        total: mine.len(),
        skipped: mine.len() - todo.len(),
        ..RunReport::default()
    };
    // SR in the progress line covers the whole shard, resumed records included.
    let mine_ids: HashSet<&str> = mine.iter().map(|e| e.episode_id.as_str()).collect();
    let prior_successes = out
        .records()
        .iter()
        .filter(|r| r.metrics.success && r.config_hash == config_hash)
        .filter(|r| mine_ids.contains(r.episode_id.as_str()))
        .count();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(options.jobs)
        .thread_name(|i| format!("gamap-episode-{i}"))
        .build()
        .map_err(|e| HarnessError::ThreadPool {
            jobs: options.jobs,
            message: e.to_string(),
        })?;

    let show = options.progress == Progress::Auto && std::io::stderr().is_terminal();
    let mut progress = ProgressLine {
        show,
        shard: options.shard,
        total: report.total,
        done: report.skipped,
        successes: prior_successes,
        run_done: 0,
        start,
    };
    progress.draw();

    // Set when the writer fails, so workers stop starting new episodes.
    let abort = AtomicBool::new(false);
    let (tx, rx) = mpsc::channel::<(String, Result<EpisodeRecord, String>)>();
    let mut write_error: Option<ResultsError> = None;
    std::thread::scope(|scope| {
        let abort = &abort;
        let run_one = &run_one;
        let todo = &todo;
        let pool = &pool;
        scope.spawn(move || {
            pool.install(|| {
                todo.par_iter().with_max_len(1).for_each_with(tx, |tx, e| {
                    if abort.load(Ordering::Relaxed) {
                        return;
                    }
                    let result = run_guarded(run_one, e, config_hash);
                    // The receiver only goes away after every sender is dropped.
                    tx.send((e.episode_id.clone(), result)).ok();
                });
            });
        });
        // The calling thread is the single writer; the loop ends when all workers are done.
        for (episode_id, result) in rx {
            if write_error.is_some() {
                continue;
            }
            match result {
                Ok(record) => match out.append(&record) {
                    Ok(()) => {
                        report.completed += 1;
                        progress.finished(record.metrics.success);
                    }
                    Err(e) => {
                        abort.store(true, Ordering::Relaxed);
                        write_error = Some(e);
                    }
                },
                Err(error) => {
                    progress.finished(false);
                    report.failed.push(EpisodeFailure { episode_id, error });
                }
            }
        }
    });
    progress.end();
    if let Some(e) = write_error {
        return Err(e.into());
    }
    report.seconds = start.elapsed().as_secs_f64();
    Ok(report)
}

/// Runs one episode, turning errors, panics and mis-keyed records into an error sentence.
fn run_guarded<E, F>(run_one: &F, e: &Episode, config_hash: &str) -> Result<EpisodeRecord, String>
where
    E: std::fmt::Display,
    F: Fn(&Episode) -> Result<EpisodeRecord, E> + Sync,
{
    let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| run_one(e)));
    let record = match outcome {
        Ok(Ok(r)) => r,
        Ok(Err(err)) => return Err(err.to_string()),
        Err(panic) => {
            let msg = panic
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| panic.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown panic".into());
            return Err(format!("the episode runner panicked: {msg}"));
        }
    };
    if record.episode_id != e.episode_id || record.config_hash != config_hash {
        return Err(format!(
            "the runner returned a record for episode '{}' config {} instead of episode '{}' config {config_hash}",
            record.episode_id, record.config_hash, e.episode_id
        ));
    }
    record.validate()?;
    Ok(record)
}

/// The one-line progress display: done/total, SR so far, ETA.
struct ProgressLine {
    show: bool,
    shard: Option<Shard>,
    total: usize,
    done: usize,
    successes: usize,
    run_done: usize,
    start: Instant,
}

impl ProgressLine {
    fn finished(&mut self, success: bool) {
        self.done += 1;
        self.run_done += 1;
        self.successes += usize::from(success);
        self.draw();
    }

    fn draw(&self) {
        if !self.show {
            return;
        }
        let shard = self
            .shard
            .map(|s| format!("shard {s}  "))
            .unwrap_or_default();
        let sr = if self.done > 0 {
            format!("{:.1}%", 100.0 * self.successes as f64 / self.done as f64)
        } else {
            "-".into()
        };
        let left = self.total.saturating_sub(self.done);
        let eta = if self.run_done > 0 {
            let per = self.start.elapsed().as_secs_f64() / self.run_done as f64;
            format_duration(per * left as f64)
        } else {
            "-".into()
        };
        // \r returns to the line start, ESC[K clears what a longer previous line left behind.
        eprint!(
            "\r{shard}{}/{} episodes  SR {sr}  ETA {eta}\x1b[K",
            self.done, self.total
        );
    }

    fn end(&self) {
        if self.show {
            eprintln!();
        }
    }
}

/// `1h02m`, `3m05s`, `42s`.
fn format_duration(seconds: f64) -> String {
    let s = seconds.max(0.0).round() as u64;
    if s >= 3600 {
        format!("{}h{:02}m", s / 3600, (s % 3600) / 60)
    } else if s >= 60 {
        format!("{}m{:02}s", s / 60, s % 60)
    } else {
        format!("{s}s")
    }
}

/// What a merge did.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct MergeReport {
    /// Records read from the shard folders.
    pub read: usize,
    /// Records newly written to the output.
    pub written: usize,
    /// Records already present (identical up to wall time) and skipped.
    pub duplicates: usize,
    /// Shard files whose damaged last line was ignored.
    pub dropped_tails: Vec<PathBuf>,
}

/// Combines the `episodes.jsonl` of several shard output folders into `<out>/episodes.jsonl`.
///
/// Records already in `out` count too. Identical records for one (episode, config) are kept once
/// (wall time may differ); records that disagree are an error and nothing new is written. The
/// shard files are only read: a damaged last line in one of them is ignored, not repaired.
pub fn merge<P: AsRef<Path>>(dirs: &[P], out: &Path) -> Result<MergeReport, HarnessError> {
    let target = ResultsFile::open(out)?;
    let mut report = MergeReport::default();
    let target_path = target.path().to_path_buf();
    let mut chosen: BTreeMap<(String, String), (EpisodeRecord, PathBuf)> = target
        .records()
        .into_iter()
        .map(|r| (r.key(), (r, target_path.clone())))
        .collect();
    let mut new: Vec<(String, String)> = Vec::new();
    for dir in dirs {
        let path = dir.as_ref().join(EPISODES_FILE);
        if !path.is_file() {
            return Err(HarnessError::MissingShard(path));
        }
        let read = read_records(&path)?;
        if read.dropped_tail {
            report.dropped_tails.push(path.clone());
        }
        for r in read.records {
            report.read += 1;
            match chosen.get(&r.key()) {
                Some((existing, from)) => {
                    if !existing.same_result(&r) {
                        return Err(HarnessError::Conflict {
                            episode_id: r.episode_id,
                            config_hash: r.config_hash,
                            first: from.clone(),
                            second: path,
                        });
                    }
                    report.duplicates += 1;
                }
                None => {
                    new.push(r.key());
                    chosen.insert(r.key(), (r, path.clone()));
                }
            }
        }
    }
    // Conflicts are all found before anything is written, so a failed merge changes nothing.
    for key in new {
        let (record, _) = &chosen[&key];
        target.append(record)?;
        report.written += 1;
    }
    Ok(report)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::results::tests::{record, temp_dir};
    use gamap_sim::episode::EpisodeInfo;
    use proptest::prelude::*;
    use std::sync::atomic::AtomicUsize;
    use std::sync::{Arc, Mutex};

    /// `n` fake episodes `ep-0`, `ep-1`, … (chair and bed alternating).
    pub(crate) fn episodes(n: usize) -> Vec<Episode> {
        (0..n)
            .map(|i| Episode {
                episode_id: format!("ep-{i}"),
                scene_id: "gamap/house-1".into(),
                start_position: [0.0, 0.0, 0.0],
                start_rotation: [0.0, 0.0, 0.0, 1.0],
                object_category: if i % 2 == 0 { "chair" } else { "bed" }.into(),
                info: EpisodeInfo::default(),
            })
            .collect()
    }

    /// A deterministic fake runner: success for even-numbered episodes.
    fn fake(e: &Episode, config: &str) -> EpisodeRecord {
        let i: usize = e.episode_id[3..].parse().expect("test ids are ep-<n>");
        let mut r = record(&e.episode_id, config, i.is_multiple_of(2));
        r.category = e.object_category.clone();
        r.metrics.steps = 10 + i;
        r
    }

    fn quiet(jobs: usize, shard: Option<Shard>, config: &str) -> RunOptions<'_> {
        RunOptions {
            shard,
            jobs,
            config_hash: config,
            progress: Progress::Quiet,
        }
    }

    #[test]
    fn shard_strings_parse_with_clear_errors() {
        assert_eq!("1/3".parse::<Shard>(), Ok(Shard { index: 0, count: 3 }));
        assert_eq!("3/3".parse::<Shard>(), Ok(Shard { index: 2, count: 3 }));
        assert_eq!("2/4".parse::<Shard>().unwrap().to_string(), "2/4");
        for (bad, why) in [
            ("0/3", "k counts from 1"),
            ("4/3", "k is larger than N"),
            ("x", "no '/'"),
            ("x/3", "k is not a whole number"),
            ("1/0", "N must be at least 1"),
            ("-1/3", "k is not a whole number"),
        ] {
            let err = bad.parse::<Shard>().unwrap_err().to_string();
            assert!(err.contains(why), "{bad}: {err}");
            assert!(err.contains(&format!("'{bad}'")), "{err}");
        }
    }

    proptest! {
        #[test]
        fn shards_partition_the_list(len in 0usize..200, count in 1usize..12) {
            let items: Vec<usize> = (0..len).collect();
            let mut seen = vec![0usize; len];
            for index in 0..count {
                let shard = Shard::new(index, count).unwrap();
                for &i in shard.select(&items) {
                    seen[i] += 1;
                }
            }
            prop_assert!(seen.iter().all(|&c| c == 1));
            prop_assert!(Shard::new(count, count).is_none());
        }
    }

    #[test]
    fn resume_after_a_kill_runs_each_episode_exactly_once() {
        let dir = temp_dir("resume");
        let eps = episodes(10);
        let calls: Vec<AtomicUsize> = (0..10).map(|_| AtomicUsize::new(0)).collect();
        let count = |e: &Episode| {
            let i: usize = e.episode_id[3..].parse().unwrap();
            calls[i].fetch_add(1, Ordering::SeqCst);
        };
        {
            let out = ResultsFile::open(&dir).unwrap();
            let report = run_episodes_with(&eps, &quiet(2, None, "cfg"), &out, |e| {
                count(e);
                Ok::<_, String>(fake(e, "cfg"))
            })
            .unwrap();
            assert_eq!(
                (report.total, report.completed, report.skipped),
                (10, 10, 0)
            );
            assert!(report.is_complete());
        }
        // Simulate a kill after 6 records: keep 6 full lines and half of the 7th.
        let path = dir.join(EPISODES_FILE);
        let text = std::fs::read_to_string(&path).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        let mut cut: String = lines[..6].iter().map(|l| format!("{l}\n")).collect();
        cut.push_str(&lines[6][..lines[6].len() / 2]);
        std::fs::write(&path, cut).unwrap();
        let kept: HashSet<String> = lines[..6]
            .iter()
            .map(|l| serde_json::from_str::<EpisodeRecord>(l).unwrap().episode_id)
            .collect();

        let before: Vec<usize> = calls.iter().map(|c| c.load(Ordering::SeqCst)).collect();
        let out = ResultsFile::open(&dir).unwrap();
        assert!(out.dropped_tail());
        let report = run_episodes_with(&eps, &quiet(2, None, "cfg"), &out, |e| {
            count(e);
            Ok::<_, String>(fake(e, "cfg"))
        })
        .unwrap();
        assert_eq!((report.skipped, report.completed), (6, 4));
        for (i, e) in eps.iter().enumerate() {
            let reran = calls[i].load(Ordering::SeqCst) - before[i];
            let expected = usize::from(!kept.contains(&e.episode_id));
            assert_eq!(reran, expected, "{}", e.episode_id);
        }
        drop(out);
        let recs = read_records(&path).unwrap().records;
        let mut ids: Vec<String> = recs.iter().map(|r| r.episode_id.clone()).collect();
        ids.sort();
        let mut want: Vec<String> = eps.iter().map(|e| e.episode_id.clone()).collect();
        want.sort();
        assert_eq!(ids, want);
        std::fs::remove_dir_all(dir).ok();
    }

    #[test]
    fn a_different_config_hash_runs_again() {
        let dir = temp_dir("config");
        let eps = episodes(3);
        let out = ResultsFile::open(&dir).unwrap();
        run_episodes_with(&eps, &quiet(1, None, "a"), &out, |e| {
            Ok::<_, String>(fake(e, "a"))
        })
        .unwrap();
        let r = run_episodes_with(&eps, &quiet(1, None, "b"), &out, |e| {
            Ok::<_, String>(fake(e, "b"))
        })
        .unwrap();
        assert_eq!((r.skipped, r.completed), (0, 3));
        assert_eq!(out.len(), 6);
        std::fs::remove_dir_all(dir).ok();
    }

    #[test]
    fn failing_episodes_are_reported_and_retried_next_run() {
        let dir = temp_dir("retry");
        let eps = episodes(6);
        let out = ResultsFile::open(&dir).unwrap();
        let report = run_episodes_with(&eps, &quiet(2, None, "cfg"), &out, |e| {
            match e.episode_id.as_str() {
                "ep-2" => Err("the scene could not be built".to_string()),
                "ep-4" => panic!("boom"),
                "ep-5" => Ok(fake(&eps[0], "cfg")), // wrong episode: a runner bug
                _ => Ok(fake(e, "cfg")),
            }
        })
        .unwrap();
        assert_eq!(report.completed, 3);
        assert!(!report.is_complete());
        let mut failed = report.failed.clone();
        failed.sort_by(|a, b| a.episode_id.cmp(&b.episode_id));
        assert_eq!(failed.len(), 3);
        assert_eq!(failed[0].episode_id, "ep-2");
        assert_eq!(failed[0].error, "the scene could not be built");
        assert!(
            failed[1].error.contains("panicked: boom"),
            "{}",
            failed[1].error
        );
        assert!(failed[2].error.contains("instead of episode 'ep-5'"));
        assert!(!out.contains("ep-2", "cfg") && !out.contains("ep-5", "cfg"));

        let retried = Mutex::new(Vec::new());
        let report = run_episodes_with(&eps, &quiet(2, None, "cfg"), &out, |e| {
            retried.lock().unwrap().push(e.episode_id.clone());
            Ok::<_, String>(fake(e, "cfg"))
        })
        .unwrap();
        let mut retried = retried.into_inner().unwrap();
        retried.sort();
        assert_eq!(retried, ["ep-2", "ep-4", "ep-5"]);
        assert!(report.is_complete());
        assert_eq!(out.len(), 6);
        std::fs::remove_dir_all(dir).ok();
    }

    #[test]
    fn one_and_two_jobs_give_the_same_records() {
        let eps = episodes(9);
        let mut sets = Vec::new();
        for jobs in [1, 2] {
            let dir = temp_dir("jobs");
            let out = ResultsFile::open(&dir).unwrap();
            let threads = Arc::new(Mutex::new(HashSet::new()));
            run_episodes_with(&eps, &quiet(jobs, None, "cfg"), &out, |e| {
                threads.lock().unwrap().insert(std::thread::current().id());
                Ok::<_, String>(fake(e, "cfg"))
            })
            .unwrap();
            // Never more workers than asked for.
            assert!(threads.lock().unwrap().len() <= jobs);
            drop(out);
            let mut recs = read_records(&dir.join(EPISODES_FILE)).unwrap().records;
            recs.sort_by(|a, b| a.episode_id.cmp(&b.episode_id));
            sets.push(recs);
            std::fs::remove_dir_all(dir).ok();
        }
        assert_eq!(sets[0].len(), 9);
        assert_eq!(sets[0], sets[1]);
    }

    #[test]
    fn bad_arguments_are_refused() {
        let dir = temp_dir("args");
        let out = ResultsFile::open(&dir).unwrap();
        let ok = |e: &Episode| Ok::<_, String>(fake(e, "cfg"));
        let err = run_episodes_with(&episodes(2), &quiet(0, None, "cfg"), &out, ok).unwrap_err();
        assert!(err.to_string().contains("jobs must be at least 1"));
        let mut eps = episodes(2);
        eps[1].episode_id = "ep-0".into();
        let err = run_episodes_with(&eps, &quiet(1, None, "cfg"), &out, ok).unwrap_err();
        assert!(err.to_string().contains("'ep-0' appears twice"));
        let err = run_episodes_with(&episodes(2), &quiet(1, None, ""), &out, ok).unwrap_err();
        assert!(err.to_string().contains("config hash is empty"));
        assert!(out.is_empty());
        std::fs::remove_dir_all(dir).ok();
    }

    #[test]
    fn sharded_runs_merge_into_the_full_run() {
        let eps = episodes(10);
        let root = temp_dir("merge");
        let mut dirs = Vec::new();
        for k in 1..=3 {
            let dir = root.join(format!("shard-{k}"));
            let out = ResultsFile::open(&dir).unwrap();
            let shard: Shard = format!("{k}/3").parse().unwrap();
            let r = run_episodes_with(&eps, &quiet(1, Some(shard), "cfg"), &out, |e| {
                Ok::<_, String>(fake(e, "cfg"))
            })
            .unwrap();
            // 10 episodes over 3 shards: positions 0,3,6,9 / 1,4,7 / 2,5,8.
            assert_eq!(r.total, if k == 1 { 4 } else { 3 });
            dirs.push(dir);
        }
        // Shard 1 listed twice, and a copy with a different wall time: duplicates, not conflicts.
        let copy = root.join("copy");
        {
            let out = ResultsFile::open(&copy).unwrap();
            let mut r = fake(&eps[3], "cfg");
            r.seconds = 42.0;
            out.append(&r).unwrap();
        }
        let mut all = dirs.clone();
        all.push(dirs[0].clone());
        all.push(copy.clone());
        let merged = root.join("merged");
        let report = merge(&all, &merged).unwrap();
        assert_eq!(report.read, 15);
        assert_eq!(report.written, 10);
        assert_eq!(report.duplicates, 5);
        let recs = read_records(&merged.join(EPISODES_FILE)).unwrap().records;
        let ids: HashSet<String> = recs.iter().map(|r| r.episode_id.clone()).collect();
        assert_eq!(ids.len(), 10);
        assert_eq!(recs.len(), 10);

        // Merging again adds nothing.
        let again = merge(&dirs, &merged).unwrap();
        assert_eq!((again.written, again.duplicates), (0, 10));

        // A disagreeing record is a conflict naming both files, and nothing is written.
        let bad = root.join("bad");
        {
            let out = ResultsFile::open(&bad).unwrap();
            let mut r = fake(&eps[1], "cfg");
            r.metrics.success = !r.metrics.success;
            out.append(&r).unwrap();
        }
        let fresh = root.join("fresh");
        let err = merge(&[dirs[1].clone(), bad.clone()], &fresh)
            .unwrap_err()
            .to_string();
        assert!(err.contains("episode 'ep-1'"), "{err}");
        assert!(err.contains("shard-2") && err.contains("bad"), "{err}");
        assert!(
            read_records(&fresh.join(EPISODES_FILE))
                .unwrap()
                .records
                .is_empty()
        );

        let missing = merge(&[root.join("nope")], &fresh).unwrap_err().to_string();
        assert!(missing.contains("no results file"), "{missing}");
        std::fs::remove_dir_all(root).ok();
    }
}
