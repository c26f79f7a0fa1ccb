//! One recording per failed episode (`gamap eval --record-failures`): each episode records to a
//! hidden partial file of its own, which is renamed to `<episode id>.rrd` when the episode
//! failed and deleted otherwise. Episodes run in parallel, so every recording is a separate
//! stream and file, complete on its own.

use std::path::{Path, PathBuf};

use crate::recorder::{RecorderOptions, RerunRecorder, Sink, VizError};
use gamap_agent::config::Config;
use gamap_eval::results::EpisodeRecord;
use gamap_eval::runner::run_episode;
use gamap_sim::episode::{Episode, EpisodeSet};

/// Runs one episode recording it, and keeps `<dir>/<episode id>.rrd` only if it failed
/// (`gamap eval --record-failures`). The error is one sentence (running or recording).
pub fn run_keeping_failed_recording(
    config: &Config,
    set: &EpisodeSet,
    episode: &Episode,
    dir: &Path,
) -> Result<EpisodeRecord, String> {
    let mut recording =
        FailureRecorder::start(dir, &episode.episode_id, config, RecorderOptions::default())
            .map_err(|e| e.to_string())?;
    let run =
        run_episode(config, set, episode, Some(recording.recorder())).map_err(|e| e.to_string())?;
    recording
        .finish(!run.record.metrics.success)
        .map_err(|e| e.to_string())?;
    Ok(run.record)
}

/// The file name of an episode's recording: the id with anything but ASCII letters, digits,
/// `-`, `_` and `.` replaced by `_`, plus `.rrd`. Where the id had to change (or would start
/// with a dot), a hash of the original id is appended so two ids never share a file.
pub fn recording_file_name(episode_id: &str) -> String {
    let clean: String = episode_id
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.') {
                c
            } else {
                '_'
            }
        })
        .collect();
    if clean == episode_id && !clean.is_empty() && !clean.starts_with('.') {
        format!("{clean}.rrd")
    } else {
        // FNV-1a: stable across runs and platforms, unlike the std hasher.
        let hash = episode_id.bytes().fold(0xcbf2_9ce4_8422_2325_u64, |h, b| {
            (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
        });
        let clean = clean.trim_start_matches('.');
        format!("{clean}-{hash:016x}.rrd")
    }
}

/// Records one episode to a partial file and keeps it only if asked to at the end.
pub struct FailureRecorder {
    recorder: Option<RerunRecorder>,
    partial: PathBuf,
    path: PathBuf,
}

impl FailureRecorder {
    /// Starts recording `episode_id` into `dir` (created if missing) under a hidden partial name.
    pub fn start(
        dir: &Path,
        episode_id: &str,
        config: &Config,
        options: RecorderOptions,
    ) -> Result<Self, VizError> {
        let name = recording_file_name(episode_id);
        let path = dir.join(&name);
        let partial = dir.join(format!(".{name}.partial"));
        let recorder =
            RerunRecorder::new(&Sink::File(partial.clone()), episode_id, config, options)?;
        Ok(Self {
            recorder: Some(recorder),
            partial,
            path,
        })
    }

    /// The recorder to pass to the episode runner.
    pub fn recorder(&mut self) -> &mut RerunRecorder {
        self.recorder
            .as_mut()
            .expect("the recorder is only taken by finish, which consumes self")
    }

    /// Completes the file; with `keep` renames it to `<dir>/<episode id>.rrd` and returns that
    /// path, else deletes it.
    pub fn finish(mut self, keep: bool) -> Result<Option<PathBuf>, VizError> {
        let recorder = self
            .recorder
            .take()
            .expect("finish runs once, and only it takes the recorder");
        // A disabled stream (RERUN=off) wrote nothing: there is nothing to keep.
        let enabled = recorder.is_enabled();
        // Finishing drops the stream, which closes the file sink: the file is complete after it.
        if let Err(e) = recorder.finish() {
            std::fs::remove_file(&self.partial).ok();
            return Err(e);
        }
        if !keep || !enabled {
            std::fs::remove_file(&self.partial).ok();
            return Ok(None);
        }
        std::fs::rename(&self.partial, &self.path).map_err(|source| VizError::File {
            path: self.path.clone(),
            source,
        })?;
        Ok(Some(self.path.clone()))
    }
}

impl Drop for FailureRecorder {
    /// An episode that errored (or a recorder never finished) leaves no partial file behind.
    fn drop(&mut self) {
        if let Some(recorder) = self.recorder.take() {
            drop(recorder);
            std::fs::remove_file(&self.partial).ok();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn file_names_keep_plain_ids_and_hash_changed_ones() {
        assert_eq!(recording_file_name("1004-0"), "1004-0.rrd");
        assert_eq!(recording_file_name("ep_3.b"), "ep_3.b.rrd");
        let a = recording_file_name("a/b");
        let b = recording_file_name("a_b");
        assert!(a.starts_with("a_b-") && a.ends_with(".rrd"), "{a}");
        assert_eq!(b, "a_b.rrd");
        assert_ne!(a, b, "ids that clean alike get different files");
        assert_eq!(a, recording_file_name("a/b"), "stable");
        let dots = recording_file_name("../x");
        assert!(!dots.starts_with('.') && !dots.contains('/'), "{dots}");
        assert!(recording_file_name("").ends_with(".rrd"));
        assert!(!recording_file_name("").starts_with('.'));
    }
}
