//! A 500-step failure's recording in the stock web viewer (the viewer that starts without a
//! GPU), in a real browser: headless Chromium through `scripts/screenshot_recording.sh`. The
//! recording is compact enough (≤ 50 MB) that the viewer keeps it whole: camera and maps show
//! at the first step, at the decisive step and at the last step.
//!
//! Needs Debian's `chromium` (scripts/test.sh installs it where it can and then sets
//! GAMAP_REQUIRE_CHROMIUM, so that its absence fails), npm (for playwright-core) and the
//! project's `.venv` viewer. Where Chromium cannot be had the test says so and returns.

use std::collections::{BTreeSet, HashSet};
use std::path::{Path, PathBuf};
use std::process::Command;

use gamap::viz::rerun::StoreKind;
use gamap::viz::rerun::external::re_log_encoding::DecoderApp;
use gamap::viz::rerun::log::{Chunk, LogMsg};

const EPISODE: &str = "1009-2";

/// One browser at a time: two software-rendered viewers on 2 cores starve each other.
static BROWSER: std::sync::Mutex<()> = std::sync::Mutex::new(());
const WIDTH: u32 = 1600;
const HEIGHT: u32 = 900;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// Why the browser test cannot run here, if it cannot.
fn missing_tools() -> Option<String> {
    let chromium = std::env::var_os("CHROMIUM").map_or("/usr/bin/chromium".into(), PathBuf::from);
    if !chromium.is_file() {
        return Some(format!(
            "no Chromium at {} (apt-get install chromium, or set CHROMIUM)",
            chromium.display()
        ));
    }
    if Command::new("npm").arg("--version").output().is_err() {
        return Some("no npm (for playwright-core)".into());
    }
    if !root().join(".venv/bin/rerun").is_file() {
        return Some("no .venv/bin/rerun (scripts/venv.sh)".into());
    }
    None
}

/// The one browser test at a time may go on: `None` (after saying why) where the tools are
/// missing, which fails instead once GAMAP_REQUIRE_CHROMIUM says they were installed.
fn the_browser() -> Option<std::sync::MutexGuard<'static, ()>> {
    if let Some(why) = missing_tools() {
        assert!(
            std::env::var_os("GAMAP_REQUIRE_CHROMIUM").is_none(),
            "GAMAP_REQUIRE_CHROMIUM is set but {why}"
        );
        eprintln!("skipping the web viewer test: {why}");
        return None;
    }
    Some(BROWSER.lock().unwrap_or_else(|e| e.into_inner()))
}

/// Shoots `source` (a recording, or a page already served) at `steps` (comma-separated) with
/// `scripts/screenshot_recording.sh` into `out` (`out`'s stem + `_<step>` for several steps).
fn screenshot(source: &std::ffi::OsStr, steps: &str, out: &Path, timeout_s: u32) {
    let done = Command::new(root().join("scripts/screenshot_recording.sh"))
        .current_dir(root())
        .arg(source)
        .arg(steps)
        .arg(out)
        .env("WIDTH", WIDTH.to_string())
        .env("HEIGHT", HEIGHT.to_string())
        .env("TIMEOUT_S", timeout_s.to_string())
        .output()
        .expect("the screenshot script runs");
    assert!(
        done.status.success(),
        "the screenshot script failed: {}{}",
        String::from_utf8_lossy(&done.stdout),
        String::from_utf8_lossy(&done.stderr)
    );
}

/// The steps the recording holds and the decisive steps it marks.
fn steps_and_decisive(path: &Path) -> (BTreeSet<i64>, BTreeSet<i64>) {
    let file = std::fs::File::open(path).expect("the recording opens");
    let mut steps = BTreeSet::new();
    let mut decisive = BTreeSet::new();
    for msg in DecoderApp::decode_eager(std::io::BufReader::new(file)).expect("an .rrd") {
        let LogMsg::ArrowMsg(store, arrow) = msg.expect("every message decodes") else {
            continue;
        };
        if store.kind() != StoreKind::Recording {
            continue;
        }
        let chunk = Chunk::from_arrow_msg(&arrow).expect("a chunk");
        let Some((_, col)) = chunk.timelines().iter().find(|(n, _)| n.as_str() == "step") else {
            continue;
        };
        let times = col.times_raw().to_vec();
        if chunk.entity_path().to_string() == "/episode/decisive" {
            decisive.extend(times.iter().copied());
        }
        steps.extend(times);
    }
    (steps, decisive)
}

/// A view's drawing area in the Overview tab at 1600×900 (the default layout: camera RGB and
/// depth on the left, the occupancy and GA score maps in the middle), a little inside its
/// borders.
struct Region {
    name: &'static str,
    x: std::ops::Range<u32>,
    y: std::ops::Range<u32>,
}

const CAMERA: Region = Region {
    name: "Camera RGB",
    x: 20..510,
    y: 90..450,
};
const DEPTH: Region = Region {
    name: "Depth",
    x: 20..510,
    y: 500..860,
};
const OCCUPANCY: Region = Region {
    name: "Occupancy map",
    x: 545..1055,
    y: 90..450,
};
const GA_MAP: Region = Region {
    name: "GA score map",
    x: 545..1055,
    y: 500..860,
};

/// A 2D view's blank area in the viewer's (light) theme: where it draws nothing.
const BLANK: [u8; 3] = [255, 255, 255];

/// Pixels of the region that are not the blank background, and the number of distinct colours.
fn content(img: &image::RgbImage, r: &Region) -> (usize, usize) {
    let mut colours: HashSet<[u8; 3]> = HashSet::new();
    let mut drawn = 0;
    for y in r.y.clone() {
        for x in r.x.clone() {
            let c = img.get_pixel(x, y).0;
            colours.insert(c);
            if c.iter().zip(BLANK).any(|(&a, b)| a.abs_diff(b) > 8) {
                drawn += 1;
            }
        }
    }
    (drawn, colours.len())
}

/// The Overview's camera RGB and depth views are drawn whole, in many colours (an evicted or
/// missing frame leaves a view blank).
fn assert_shows_camera(img: &image::RgbImage, step: i64) {
    if let Some(problem) = camera_problem(img, step) {
        panic!("{problem}");
    }
}

/// What [`assert_shows_camera`] would fail on, if anything.
fn camera_problem(img: &image::RgbImage, step: i64) -> Option<String> {
    [&CAMERA, &DEPTH].into_iter().find_map(|r| {
        let (drawn, colours) = content(img, r);
        let area = r.x.len() * r.y.len();
        (drawn * 10 <= area * 9 || colours <= 300).then(|| {
            format!(
                "{} at step {step}: {drawn} of {area} pixels drawn, {colours} colours",
                r.name
            )
        })
    })
}

/// What an Overview at `step` lacks, if anything: the camera views drawn whole, and a map in
/// the occupancy and GA views (at step 0 only the start's surroundings are known).
fn overview_problem(img: &image::RgbImage, step: i64) -> Option<String> {
    if img.dimensions() != (WIDTH, HEIGHT) {
        return Some(format!("a {:?} picture at step {step}", img.dimensions()));
    }
    camera_problem(img, step).or_else(|| {
        [&OCCUPANCY, &GA_MAP].into_iter().find_map(|r| {
            let (drawn, colours) = content(img, r);
            (drawn < 100 || colours <= 3).then(|| {
                format!(
                    "{} at step {step}: {drawn} pixels drawn, {colours} colours",
                    r.name
                )
            })
        })
    })
}

#[test]
fn a_500_step_failure_shows_camera_and_maps_in_the_web_viewer_at_its_first_decisive_and_last_steps()
{
    let Some(_one) = the_browser() else {
        return;
    };
    let dir = std::env::temp_dir().join(format!("gamap-web-viewer-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("a temp folder");
    let rrd = dir.join(format!("{EPISODE}.rrd"));
    let out = Command::new(env!("CARGO_BIN_EXE_gamap"))
        .current_dir(root())
        .args(["run", "--split", "val", "--episode", EPISODE, "--record"])
        .arg(&rrd)
        .output()
        .expect("gamap runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let size = std::fs::metadata(&rrd).expect("recorded").len();
    let (steps, decisive) = steps_and_decisive(&rrd);
    let last = *steps.last().expect("steps");
    assert_eq!(last, 499, "the episode runs out of steps: 500 recorded");
    // The size that fits the web viewer's memory, with the rest of the page (docs/recording.md).
    assert!(size <= 50_000_000, "{size} bytes for 500 steps");
    let decisive = *decisive.first().expect("a failure has a decisive step");
    let shot_steps = [0, decisive, last];

    let list = shot_steps.map(|s| s.to_string()).join(",");
    screenshot(rrd.as_os_str(), &list, &dir.join("overview.png"), 420);
    let open = |path: &Path| {
        image::open(path)
            .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
            .into_rgb8()
    };
    for step in shot_steps {
        let Some(problem) =
            overview_problem(&open(&dir.join(format!("overview_{step}.png"))), step)
        else {
            continue;
        };
        // A loaded machine can leave a view blank in the first pass while the viewer still
        // decodes its 500 steps (seen with a build beside it): shoot that step once more on
        // its own. A view that is never drawn stays blank.
        let again = dir.join(format!("again_{step}.png"));
        screenshot(rrd.as_os_str(), &step.to_string(), &again, 420);
        if let Some(still) = overview_problem(&open(&again), step) {
            panic!("{still} (first pass: {problem})");
        }
        eprintln!("web viewer: {problem} in the first pass, drawn when shot again");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// Stops `gamap demo --web` and the web viewer it started (its process group: a kill of gamap
/// alone would leave the viewer serving).
struct ServingDemo(std::process::Child);

impl Drop for ServingDemo {
    fn drop(&mut self) {
        let group = format!("-{}", self.0.id());
        let _ = Command::new("kill").args(["-TERM", "--", &group]).status();
        let _ = self.0.wait();
    }
}

/// Starts `gamap demo --web` in its own process group, recording into `dir`; returns it and
/// the page it prints once its web viewer serves.
fn serve_demo(dir: &Path) -> (ServingDemo, String) {
    use std::io::BufRead as _;
    use std::os::unix::process::CommandExt as _;
    let mut child = Command::new(env!("CARGO_BIN_EXE_gamap"))
        .current_dir(root())
        .args(["demo", "--web", "--out"])
        .arg(dir.join("demo"))
        .arg("--record")
        .arg(dir.join("demo.rrd"))
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::null())
        .process_group(0)
        .spawn()
        .expect("gamap starts");
    let stdout = child.stdout.take().expect("piped");
    let serving = ServingDemo(child);
    // "the web viewer serves FILE at http://127.0.0.1:PORT/?url=… (Ctrl-C stops it)"
    let page = std::io::BufReader::new(stdout)
        .lines()
        .map_while(Result::ok)
        .find_map(|line| {
            line.strip_prefix("the web viewer serves ")
                .and_then(|rest| rest.split(" at ").nth(1))
                .and_then(|rest| rest.split_whitespace().next())
                .map(str::to_string)
        })
        .expect("gamap demo --web prints the page it serves");
    (serving, page)
}

/// The children of process `pid` (every thread's), from /proc.
fn children(pid: u32) -> Vec<u32> {
    let Ok(tasks) = std::fs::read_dir(format!("/proc/{pid}/task")) else {
        return Vec::new();
    };
    tasks
        .filter_map(Result::ok)
        .filter_map(|t| std::fs::read_to_string(t.path().join("children")).ok())
        .flat_map(|c| {
            c.split_whitespace()
                .filter_map(|p| p.parse().ok())
                .collect::<Vec<u32>>()
        })
        .collect()
}

/// Whether process `pid` runs (a zombie waiting to be reaped does not).
fn running(pid: u32) -> bool {
    std::fs::read_to_string(format!("/proc/{pid}/stat"))
        .ok()
        .and_then(|s| {
            s.rsplit(')')
                .next()
                .map(|rest| rest.trim_start().to_string())
        })
        .is_some_and(|rest| !rest.starts_with('Z') && !rest.starts_with('X'))
}

#[test]
fn a_killed_gamap_leaves_no_web_viewer_serving() {
    if !root().join(".venv/bin/rerun").is_file() {
        eprintln!("skipping: no .venv/bin/rerun (scripts/venv.sh)");
        return;
    }
    let dir = std::env::temp_dir().join(format!("gamap-demo-kill-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("a temp folder");
    let (serving, page) = serve_demo(&dir);
    let gamap = serving.0.id();
    let viewers = children(gamap);
    assert!(
        !viewers.is_empty(),
        "gamap serving {page} has a viewer child"
    );
    assert!(viewers.iter().all(|&v| running(v)));
    // SIGKILL: no Drop runs in gamap, so only the kernel can stop the viewer.
    let _ = Command::new("kill")
        .args(["-KILL", &gamap.to_string()])
        .status();
    let start = std::time::Instant::now();
    while viewers.iter().any(|&v| running(v)) && start.elapsed().as_secs() < 10 {
        std::thread::sleep(std::time::Duration::from_millis(100));
    }
    let left: Vec<u32> = viewers.into_iter().filter(|&v| running(v)).collect();
    assert!(
        left.is_empty(),
        "web viewer processes {left:?} outlived a killed gamap"
    );
    drop(serving);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_demo_served_with_web_opens_in_chromium_on_its_overview_with_the_camera() {
    let Some(_one) = the_browser() else {
        return;
    };
    let dir = std::env::temp_dir().join(format!("gamap-demo-web-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("a temp folder");
    let (_serving, page) = serve_demo(&dir);
    assert!(
        page.starts_with("http://127.0.0.1:"),
        "{page}: bound to 127.0.0.1"
    );
    assert!(
        page.contains("?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A"),
        "{page}"
    );
    // The demo's step 55 (of 67), as in docs/demo_viewer.png.
    let shot = dir.join("demo.png");
    screenshot(page.as_ref(), "55", &shot, 300);
    let img = image::open(&shot).expect("a screenshot").into_rgb8();
    assert_eq!(img.dimensions(), (WIDTH, HEIGHT));
    assert_shows_camera(&img, 55);
    for r in [&OCCUPANCY, &GA_MAP] {
        // The demo's map fills most of its view at step 55 (a view sized wrongly would not).
        let (drawn, _) = content(&img, r);
        let area = r.x.len() * r.y.len();
        assert!(
            drawn * 3 > area,
            "{} at step 55: {drawn} of {area} pixels drawn",
            r.name
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}
