//! Rerun sinks on the command line (`--record`, `--spawn`, `--connect`) and what is printed when a recording is done.

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;

use gamap::config::Config;
use gamap::viz::{RecorderOptions, RerunRecorder, Sink};

/// Rerun sinks (at most one); without any, nothing is recorded and nothing is paid.
#[derive(Args, Clone, Default)]
pub(crate) struct RecordArgs {
    /// Save a Rerun recording of every step to this file (open it with `rerun FILE.rrd`).
    #[arg(long, value_name = "FILE.rrd", conflicts_with_all = ["spawn", "connect"])]
    pub(crate) record: Option<PathBuf>,
    /// Spawn the Rerun viewer (`rerun` on PATH, from `pip install rerun-sdk==0.36.3`) and stream to it.
    #[arg(long, conflicts_with = "connect")]
    pub(crate) spawn: bool,
    /// Stream to a running Rerun viewer or server, e.g. rerun+http://127.0.0.1:9876/proxy.
    #[arg(long, value_name = "URL")]
    pub(crate) connect: Option<String>,
    /// Log the map layers every N steps (frontiers, goal and path are logged every step).
    #[arg(long, value_name = "N", default_value_t = 1)]
    pub(crate) map_every: usize,
    /// Record only steps 0..=STEP (the episode still runs to its end): a smaller file, e.g. for
    /// the web viewer, whose memory budget a whole long episode can exceed.
    #[arg(long, value_name = "STEP")]
    pub(crate) record_until: Option<usize>,
}

impl RecordArgs {
    /// The sink asked for, if any.
    pub(crate) fn sink(&self) -> Option<Sink> {
        if let Some(path) = &self.record {
            Some(Sink::File(path.clone()))
        } else if self.spawn {
            Some(Sink::Spawn)
        } else {
            self.connect.clone().map(Sink::Connect)
        }
    }

    /// A recorder for the sink asked for; `None` when recording is off.
    pub(crate) fn recorder(&self, name: &str, config: &Config) -> Result<Option<RerunRecorder>> {
        let Some(sink) = self.sink() else {
            return Ok(None);
        };
        let options = RecorderOptions {
            map_every: self.map_every.max(1),
            last_step: self.record_until,
            ..RecorderOptions::default()
        };
        Ok(Some(RerunRecorder::new(&sink, name, config, options)?))
    }
}

/// Flushes a recorder and says where its recording went.
pub(crate) fn finish_recording(recorder: Option<RerunRecorder>, sink: Option<Sink>) -> Result<()> {
    let (Some(recorder), Some(sink)) = (recorder, sink) else {
        return Ok(());
    };
    let stats = recorder.finish()?;
    let cost = format!(
        "{} steps, {:.1} ms per step of logging",
        stats.steps,
        stats.ms_per_step()
    );
    match sink {
        Sink::File(path) if !path.exists() => println!(
            "recording is off (the RERUN environment variable disables it): nothing written to {}",
            path.display()
        ),
        Sink::File(path) => {
            let mb = std::fs::metadata(&path).map_or(0.0, |m| m.len() as f64 / 1e6);
            println!(
                "recorded {} ({mb:.1} MB, {cost}); open it with: rerun {}",
                path.display(),
                path.display()
            );
        }
        Sink::Spawn => println!("streamed to the spawned Rerun viewer ({cost})"),
        Sink::Connect(url) => println!("streamed to {url} ({cost})"),
    }
    Ok(())
}
