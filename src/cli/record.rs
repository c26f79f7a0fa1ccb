//! Rerun sinks on the command line (`--record`, `--spawn`, `--connect`) and what is printed when a recording is done.

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;

use gamap::config::Config;
use gamap::viz::viewer::WebViewer;
use gamap::viz::{RecorderOptions, RerunRecorder, Sink};

/// Rerun sinks (at most one); without any, nothing is recorded and nothing is paid.
#[derive(Args, Clone, Default)]
pub(crate) struct RecordArgs {
    /// Save a Rerun recording of every step to this file (open it with `rerun FILE.rrd`).
    #[arg(long, value_name = "FILE.rrd", conflicts_with_all = ["spawn", "connect"])]
    pub(crate) record: Option<PathBuf>,
    /// Spawn the Rerun viewer (`rerun` on PATH, from `pip install rerun-sdk==0.36.3`) and stream
    /// to it; where it cannot start (no GPU-capable adapter, no display), the stock web viewer
    /// is served on 127.0.0.1 instead and its URL printed.
    #[arg(long, conflicts_with = "connect")]
    pub(crate) spawn: bool,
    /// After the run, serve its recording (--record FILE, else recordings/<episode id>.rrd) in
    /// the stock web viewer on 127.0.0.1 and print the page to open; Ctrl-C stops it. For
    /// machines where the native viewer cannot start.
    #[arg(long, conflicts_with_all = ["spawn", "connect"])]
    pub(crate) web: bool,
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
    /// The sink asked for, if any (`--web` without `--record`: recordings/`name`.rrd).
    pub(crate) fn sink(&self, name: &str) -> Option<Sink> {
        if let Some(path) = &self.record {
            Some(Sink::File(path.clone()))
        } else if self.web {
            Some(Sink::File(
                PathBuf::from("recordings").join(gamap::viz::recording_file_name(name)),
            ))
        } else if self.spawn {
            Some(Sink::Spawn)
        } else {
            self.connect.clone().map(Sink::Connect)
        }
    }

    /// A recording for the sink asked for; `None` when recording is off. `--spawn` where the
    /// native viewer does not start streams to a web viewer served here instead.
    pub(crate) fn start(&self, name: &str, config: &Config) -> Result<Option<Recording>> {
        let Some(mut sink) = self.sink(name) else {
            return Ok(None);
        };
        let mut web = None;
        if sink == Sink::Spawn {
            let options =
                gamap::viz::viewer::spawn_options().ok_or(gamap::viz::VizError::ViewerNotFound)?;
            let log = std::env::temp_dir().join(format!("gamap-viewer-{}.log", std::process::id()));
            if let Err(why) =
                gamap::viz::viewer::spawn_logged(&options, &log, std::time::Duration::from_secs(15))
            {
                let served = WebViewer::serve(None, &web_log(), WEB_VIEWER_START)
                    .map_err(|e| anyhow::anyhow!("{why}, and {e}"))?;
                eprintln!(
                    "{why}: streaming to the web viewer instead; open {}",
                    served.page_url
                );
                sink = Sink::Connect(served.grpc_url.clone());
                web = Some(served);
            } else {
                sink = Sink::Connect(format!("rerun+http://{}/proxy", options.connect_addr()));
            }
        }
        let options = RecorderOptions {
            map_every: self.map_every.max(1),
            last_step: self.record_until,
            ..RecorderOptions::default()
        };
        let recorder = RerunRecorder::new(&sink, name, config, options)?;
        Ok(Some(Recording {
            recorder,
            sink,
            web,
            serve_after: self.web,
        }))
    }
}

/// How long the web viewer may take to listen.
const WEB_VIEWER_START: std::time::Duration = std::time::Duration::from_secs(60);

/// Where a served web viewer's output goes.
fn web_log() -> PathBuf {
    std::env::temp_dir().join(format!("gamap-web-viewer-{}.log", std::process::id()))
}

/// A recording being made: the recorder (an observer of the run), where it goes, and the web
/// viewer it streams to or is served in afterwards, if any.
pub(crate) struct Recording {
    pub(crate) recorder: RerunRecorder,
    sink: Sink,
    web: Option<WebViewer>,
    serve_after: bool,
}

/// Flushes a recording and says where it went; with a web viewer (`--web`, or `--spawn`
/// that fell back to one), prints its page and serves until Ctrl-C.
pub(crate) fn finish_recording(recording: Option<Recording>) -> Result<()> {
    let Some(Recording {
        recorder,
        sink,
        web,
        serve_after,
    }) = recording
    else {
        return Ok(());
    };
    let stats = recorder.finish()?;
    let cost = format!(
        "{} steps, {:.1} ms per step of logging",
        stats.steps,
        stats.ms_per_step()
    );
    match &sink {
        Sink::File(path) if !path.exists() => println!(
            "recording is off (the RERUN environment variable disables it): nothing written to {}",
            path.display()
        ),
        Sink::File(path) => {
            let mb = std::fs::metadata(path).map_or(0.0, |m| m.len() as f64 / 1e6);
            println!(
                "recorded {} ({mb:.1} MB, {cost}); open it with: rerun {}",
                path.display(),
                path.display()
            );
            if serve_after {
                let served = WebViewer::serve(Some(path), &web_log(), WEB_VIEWER_START)
                    .map_err(anyhow::Error::msg)?;
                println!(
                    "the web viewer serves {} at {} (Ctrl-C stops it)",
                    path.display(),
                    served.page_url
                );
                served.wait();
            }
        }
        Sink::Spawn => println!("streamed to the spawned Rerun viewer ({cost})"),
        Sink::Connect(url) => match web {
            Some(served) => {
                println!(
                    "streamed to the web viewer ({cost}): open {} (Ctrl-C stops it)",
                    served.page_url
                );
                served.wait();
            }
            None => println!("streamed to {url} ({cost})"),
        },
    }
    Ok(())
}
