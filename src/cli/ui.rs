//! `gamap ui`: its arguments and how they become [`PanelOptions`].

use std::path::PathBuf;

use gamap::config::Config;
use gamap::sim::scene::SceneSource;
use gamap::ui::{PanelOptions, RecordTo};

use super::EpisodesArgs;

/// Arguments of `gamap ui`.
#[derive(clap::Args, Clone)]
pub(crate) struct UiArgs {
    /// Config file to start from (default: the built-in defaults).
    #[arg(long)]
    pub(crate) config: Option<PathBuf>,
    /// Which episodes, and where their scenes are (as `run`, `eval` and `sweep`).
    #[command(flatten)]
    pub(crate) episodes: EpisodesArgs,
    /// A `gamap eval --out` folder: its results filter the episode list and its config.toml is
    /// loaded as the edited config and the A/B baseline.
    #[arg(long, value_name = "DIR")]
    pub(crate) eval: Option<PathBuf>,
    /// Episode to select at start; with --eval, a failed one is replayed under the eval's
    /// config and paused at its decisive step (unless --no-replay).
    #[arg(long)]
    pub(crate) episode: Option<String>,
    /// With --eval and --episode: only select the episode, do not replay it.
    #[arg(long)]
    pub(crate) no_replay: bool,
    /// Stream every run to the Rerun viewer or server at this URL.
    #[arg(long, value_name = "URL", conflicts_with_all = ["record_dir", "no_viewer"])]
    pub(crate) connect: Option<String>,
    /// Save every run as an .rrd file in this folder instead of streaming to a viewer.
    #[arg(long, value_name = "DIR", conflicts_with = "no_viewer")]
    pub(crate) record_dir: Option<PathBuf>,
    /// Record nothing.
    #[arg(long)]
    pub(crate) no_viewer: bool,
    /// Run the selected episode as soon as the window opens.
    #[arg(long)]
    pub(crate) run: bool,
    /// Once no run is going, save a PNG of the window to FILE and quit (for documentation).
    #[arg(long, value_name = "FILE.png")]
    pub(crate) screenshot: Option<PathBuf>,
    /// After the runs, preview this step of the first run (scripted screenshots).
    #[arg(long, value_name = "N")]
    pub(crate) preview_step: Option<usize>,
    /// With --preview-step: show storey K's GA map in the preview (its storey selector;
    /// `[agent] storeys = "multi"`).
    #[arg(long, value_name = "K")]
    pub(crate) preview_storey: Option<usize>,
    /// Then pin the preview (Compare) and edit an attribute: "geometric 2=screen" (scripted
    /// screenshots).
    #[arg(long, value_name = "LIST N=TEXT")]
    pub(crate) edit: Option<String>,
    /// The window's size in points, e.g. 1280x800.
    #[arg(long, value_name = "WxH", value_parser = parse_window_size)]
    pub(crate) window_size: Option<[f32; 2]>,
}

/// `WxH` (e.g. `1280x800`) as a window size.
fn parse_window_size(text: &str) -> Result<[f32; 2], String> {
    let bad = || format!("--window-size {text}: give WIDTHxHEIGHT in points, e.g. 1280x800");
    let (w, h) = text.split_once(['x', 'X']).ok_or_else(bad)?;
    let (w, h): (f32, f32) = (
        w.trim().parse().map_err(|_| bad())?,
        h.trim().parse().map_err(|_| bad())?,
    );
    if !(w >= 200.0 && h >= 200.0 && w.is_finite() && h.is_finite()) {
        return Err(bad());
    }
    Ok([w, h])
}

/// Where runs go when no viewer answers: a folder beside the project's other recordings.
const FALLBACK_RECORDINGS: &str = "recordings/ui";

/// Where runs go: `--connect`, `--record-dir`, `--no-viewer`, or by default a spawned viewer
/// (reused when one already listens on Rerun's port), else the stock web viewer served here
/// (returned: it stops when dropped). A viewer that does not answer never stops a run: it is
/// recorded in `recordings/ui/` instead, and the run's row says so and why.
pub(crate) fn record_target(
    args: &UiArgs,
) -> anyhow::Result<(RecordTo, Option<gamap::viz::viewer::WebViewer>)> {
    if args.no_viewer {
        return Ok((RecordTo::Off, None));
    }
    let fallback = PathBuf::from(FALLBACK_RECORDINGS);
    if let Some(url) = &args.connect {
        return Ok((
            RecordTo::ViewerOrFolder {
                url: url.clone(),
                fallback,
                viewer_log: None,
                web_page: None,
            },
            None,
        ));
    }
    if let Some(dir) = &args.record_dir {
        return Ok((RecordTo::Folder(dir.clone()), None));
    }
    let Some(options) = gamap::viz::viewer::spawn_options() else {
        eprintln!(
            "no Rerun viewer found (.venv/bin/rerun or rerun on PATH; scripts/venv.sh installs one): runs are saved in {FALLBACK_RECORDINGS}/"
        );
        return Ok((RecordTo::Folder(fallback), None));
    };
    let url = format!("rerun+http://{}/proxy", options.connect_addr());
    let log = fallback.join("viewer.log");
    let Err(why) =
        gamap::viz::viewer::spawn_logged(&options, &log, std::time::Duration::from_secs(15))
    else {
        return Ok((
            RecordTo::ViewerOrFolder {
                url,
                fallback,
                viewer_log: Some(log),
                web_page: None,
            },
            None,
        ));
    };
    // No native viewer (no GPU-capable adapter, no display): the web viewer, which draws with
    // the browser's WebGL.
    match gamap::viz::viewer::WebViewer::serve(
        None,
        &fallback.join("web-viewer.log"),
        std::time::Duration::from_secs(60),
    ) {
        Ok(web) => {
            eprintln!(
                "{why}: runs stream to the web viewer instead; open {}",
                web.page_url
            );
            Ok((
                RecordTo::ViewerOrFolder {
                    url: web.grpc_url.clone(),
                    fallback,
                    viewer_log: Some(log),
                    web_page: Some(web.page_url.clone()),
                },
                Some(web),
            ))
        }
        Err(e) => {
            eprintln!(
                "{why}, and {e}: runs are saved in {FALLBACK_RECORDINGS}/ until a viewer answers at {url}"
            );
            Ok((
                RecordTo::ViewerOrFolder {
                    url,
                    fallback,
                    viewer_log: Some(log),
                    web_page: None,
                },
                None,
            ))
        }
    }
}

/// The panel's start-up options from the arguments.
pub(crate) fn panel_options(args: &UiArgs, record: RecordTo) -> anyhow::Result<PanelOptions> {
    let config = Config::load_or_default(args.config.as_deref())?;
    let scenes = args
        .episodes
        .scene_source()?
        .unwrap_or(SceneSource::BuiltIn);
    Ok(PanelOptions {
        config,
        split: args.episodes.split.clone(),
        dataset: args.episodes.episodes.clone(),
        scenes,
        eval_dir: args.eval.clone(),
        episode: args.episode.clone(),
        record,
        // A scripted window (--run, --screenshot) waits for its runs to end: a replay paused
        // at its decisive step never would.
        open_at_decisive: !args.no_replay && !args.run && args.screenshot.is_none(),
    })
}

/// Runs `gamap ui`.
#[cfg(feature = "ui")]
pub(crate) fn main(args: &UiArgs) -> anyhow::Result<()> {
    // Kept until the panel closes: a web viewer served here stops when dropped.
    let (record, _web_viewer) = record_target(args)?;
    match &record {
        RecordTo::Connect(url) => eprintln!("runs stream to the Rerun viewer at {url}"),
        RecordTo::Folder(dir) => eprintln!("runs are saved in {}", dir.display()),
        RecordTo::ViewerOrFolder { url, fallback, .. } => eprintln!(
            "runs stream to the Rerun viewer at {url} when it answers, else are saved in {}",
            fallback.display()
        ),
        RecordTo::Off => eprintln!("runs are not recorded (--no-viewer)"),
    }
    let options = panel_options(args, record)?;
    let script = gamap::ui::panel::WindowScript {
        run_on_start: args.run,
        screenshot: args.screenshot.clone(),
        preview_step: args.preview_step,
        preview_storey: args.preview_storey,
        edit: args.edit.clone(),
        window_size: args.window_size,
    };
    gamap::ui::panel::run_window(options, script).map_err(anyhow::Error::msg)
}

/// Without the `ui` feature there is no window.
#[cfg(not(feature = "ui"))]
pub(crate) fn main(_args: &UiArgs) -> anyhow::Result<()> {
    anyhow::bail!(
        "this gamap was built without the \"ui\" feature: rebuild with `cargo build --release --features ui`"
    )
}

#[cfg(test)]
mod tests {
    use super::parse_window_size;

    #[test]
    fn a_window_size_is_width_x_height_in_points() {
        assert_eq!(parse_window_size("1280x800"), Ok([1280.0, 800.0]));
        assert_eq!(parse_window_size("1920X1080"), Ok([1920.0, 1080.0]));
        for bad in [
            "1280",
            "x800",
            "1280x",
            "wide x tall",
            "100x100",
            "1280x-800",
        ] {
            let e = parse_window_size(bad).unwrap_err();
            assert!(e.contains("WIDTHxHEIGHT"), "{bad}: {e}");
        }
    }
}
