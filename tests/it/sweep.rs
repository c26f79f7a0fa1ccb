//! `gamap sweep` end to end: a 2-point × 2-episode grid with oracle perception and detector,
//! one eval folder per point, an index that agrees with the folders, resume, and refusals.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use serde_json::Value;

fn gamap() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_gamap"));
    c.current_dir(env!("CARGO_MANIFEST_DIR"));
    // Without a backtrace an error is exactly the one sentence the user sees.
    c.env_remove("RUST_BACKTRACE")
        .env_remove("RUST_LIB_BACKTRACE");
    c
}

fn temp_dir(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("gamap-sweep-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A base config that fixes perception and detector (not the defaults, which change) and keeps
/// episodes short.
fn base_config(dir: &Path, max_steps: usize) -> PathBuf {
    let path = dir.join(format!("base-{max_steps}.toml"));
    std::fs::write(
        &path,
        format!(
            "[sim]\nmax_steps = {max_steps}\n[perception]\nbackend = \"oracle\"\n[detector]\nkind = \"oracle\"\n"
        ),
    )
    .unwrap();
    path
}

fn sweep(config: &Path, out: &Path, extra: &[&str]) -> Output {
    gamap()
        .args([
            "sweep", "--split", "val-mini", "--limit", "2", "--jobs", "1",
        ])
        .args(["--quiet", "--axes", "na=0,ng=0..1"])
        .args(extra)
        .arg("--config")
        .arg(config)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap()
}

fn ok(output: &Output) -> String {
    assert!(
        output.status.success(),
        "stdout: {}\nstderr: {}",
        String::from_utf8_lossy(&output.stdout),
        String::from_utf8_lossy(&output.stderr)
    );
    String::from_utf8_lossy(&output.stdout).into_owned()
}

fn lines(path: &Path) -> Vec<String> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .map(str::to_string)
        .collect()
}

fn json(path: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// A record without its timings, which differ from run to run.
fn result_part(line: &str) -> Value {
    let mut v: Value = serde_json::from_str(line).unwrap();
    for timing in ["seconds", "perception_ms_mean", "step_ms_mean"] {
        v.as_object_mut().unwrap().remove(timing);
    }
    v
}

#[test]
fn sweep_writes_point_folders_and_index_resumes_and_refuses_a_changed_base() {
    let dir = temp_dir("e2e");
    let config = base_config(&dir, 40);
    let out = dir.join("sweep");
    let first = ok(&sweep(&config, &out, &[]));
    assert!(
        first.contains("[1/2] na0-ng0: 2 episodes, 2 run now"),
        "{first}"
    );
    assert!(
        first.contains("[2/2] na0-ng1: 2 episodes, 2 run now"),
        "{first}"
    );

    // One ordinary eval folder per point, nothing else.
    let mut folders: Vec<String> = std::fs::read_dir(&out)
        .unwrap()
        .flatten()
        .filter(|e| e.path().is_dir())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    folders.sort();
    assert_eq!(folders, ["na0-ng0", "na0-ng1"]);
    for f in ["base.toml", "sweep.json", "sweep.csv"] {
        assert!(out.join(f).is_file(), "{f}");
    }

    let index = json(&out.join("sweep.json"));
    assert_eq!(index["split"], "val-mini");
    let points = index["points"].as_array().unwrap();
    assert_eq!(points.len(), 2);
    let csv = lines(&out.join("sweep.csv"));
    assert_eq!(csv.len(), 3, "{csv:?}");
    let header: Vec<&str> = csv[0].split(',').collect();
    for (k, p) in points.iter().enumerate() {
        let name = p["name"].as_str().unwrap();
        let folder = out.join(name);
        let records = lines(&folder.join("episodes.jsonl"));
        assert_eq!(records.len(), 2, "{name}");
        let recs: Vec<Value> = records
            .iter()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect();
        // The index agrees with the records, counted here independently.
        let successes = recs.iter().filter(|r| r["success"] == true).count();
        let spl = recs.iter().map(|r| r["spl"].as_f64().unwrap()).sum::<f64>() / 2.0;
        let perception = recs
            .iter()
            .map(|r| r["perception_ms_mean"].as_f64().unwrap())
            .sum::<f64>()
            / 2.0;
        assert_eq!(p["n"], 2);
        assert_eq!(p["sr"]["successes"].as_u64().unwrap() as usize, successes);
        assert!((p["spl"]["mean"].as_f64().unwrap() - spl).abs() < 1e-12);
        assert!((p["perception_ms"]["mean"].as_f64().unwrap() - perception).abs() < 1e-9);
        for r in &recs {
            assert_eq!(r["config_hash"], p["config_hash"], "{name}");
            assert_eq!(r["method"], p["method"], "{name}");
            assert!(r["steps"].as_u64().unwrap() <= 40);
        }
        // ... and with the point's own eval summary.
        let summary = json(&folder.join("summary.json"));
        let m = &summary["methods"][0];
        assert_eq!(summary["methods"].as_array().unwrap().len(), 1);
        assert_eq!(m["config_hash"], p["config_hash"]);
        assert_eq!(m["sr"], p["sr"]);
        assert_eq!(m["spl"], p["spl"]);
        assert_eq!(m["failures"], p["failures"]);
        // ... and the CSV row.
        let row: Vec<&str> = csv[k + 1].split(',').collect();
        let col = |c: &str| row[header.iter().position(|h| *h == c).unwrap()];
        assert_eq!(col("name"), name);
        assert_eq!(col("successes"), successes.to_string());
        assert_eq!(col("config_hash"), p["config_hash"].as_str().unwrap());
        // The saved config is the point's: base + overrides.
        let saved = std::fs::read_to_string(folder.join("config.toml")).unwrap();
        assert!(saved.contains("max_steps = 40"), "{saved}");
        assert!(saved.contains("affordances = 0"), "{saved}");
    }
    // N_a = N_g = 0 runs nearest-frontier exploration, and says so.
    assert_eq!(points[0]["name"], "na0-ng0");
    assert_eq!(points[0]["method"], "nearest-frontier");
    assert!(
        points[0]["note"]
            .as_str()
            .unwrap()
            .contains("nearest-frontier")
    );
    assert_eq!(points[1]["method"], "gamap");
    assert_eq!(
        points[1]["overrides"],
        serde_json::json!({"na": 0, "ng": 1})
    );

    // Resume: a deleted record is rerun, alone, and comes back with the same result.
    let results = out.join("na0-ng1").join("episodes.jsonl");
    let before = lines(&results);
    std::fs::write(&results, format!("{}\n", before[0])).unwrap();
    let second = ok(&sweep(&config, &out, &[]));
    assert!(
        second.contains("na0-ng0: 2 episodes, 0 run now, 2 already done"),
        "{second}"
    );
    assert!(
        second.contains("na0-ng1: 2 episodes, 1 run now, 1 already done"),
        "{second}"
    );
    let after = lines(&results);
    assert_eq!(after.len(), 2);
    assert_eq!(after[0], before[0], "the kept record is untouched");
    assert_eq!(result_part(&after[1]), result_part(&before[1]));
    assert_eq!(lines(&out.join("na0-ng0").join("episodes.jsonl")).len(), 2);

    // The point folders are normal eval folders: `gamap eval` resumes one with nothing to do.
    let eval = gamap()
        .args([
            "eval", "--split", "val-mini", "--limit", "2", "--jobs", "1", "--quiet",
        ])
        .arg("--config")
        .arg(out.join("na0-ng1").join("config.toml"))
        .arg("--out")
        .arg(out.join("na0-ng1"))
        .output()
        .unwrap();
    let eval = ok(&eval);
    assert!(
        eval.contains("2 episodes: 0 run now, 2 already done"),
        "{eval}"
    );

    // A changed base config for the same folder is refused, and nothing is touched.
    let snapshot: Vec<Vec<String>> = ["na0-ng0", "na0-ng1"]
        .iter()
        .map(|p| lines(&out.join(p).join("episodes.jsonl")))
        .collect();
    let index_before = std::fs::read_to_string(out.join("sweep.json")).unwrap();
    let changed = sweep(&base_config(&dir, 41), &out, &[]);
    assert!(!changed.status.success());
    let err = String::from_utf8_lossy(&changed.stderr);
    assert!(
        err.contains("holds a sweep made with a different base configuration"),
        "{err}"
    );
    assert!(err.contains("use a new --out folder"), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    for (p, want) in ["na0-ng0", "na0-ng1"].iter().zip(&snapshot) {
        assert_eq!(&lines(&out.join(p).join("episodes.jsonl")), want);
    }
    assert_eq!(
        std::fs::read_to_string(out.join("sweep.json")).unwrap(),
        index_before
    );

    // Another group into the same folder adds its points after the earlier ones.
    let more = gamap()
        .args([
            "sweep", "--split", "val-mini", "--limit", "2", "--jobs", "1", "--quiet",
        ])
        .args(["--axes", "levels=2"])
        .arg("--config")
        .arg(&config)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    ok(&more);
    let index = json(&out.join("sweep.json"));
    let order: Vec<&str> = index["points"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["name"].as_str().unwrap())
        .collect();
    assert_eq!(order, ["na0-ng0", "na0-ng1", "levels2"]);
    assert_eq!(index["groups"], serde_json::json!(["na+ng", "levels"]));
    assert_eq!(lines(&out.join("sweep.csv")).len(), 4);

    // Another split into the same folder is refused too.
    let other = gamap()
        .args([
            "sweep",
            "--split",
            "val",
            "--limit",
            "1",
            "--quiet",
            "--axes",
            "na=0,ng=0..1",
        ])
        .arg("--config")
        .arg(&config)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(!other.status.success());
    let err = String::from_utf8_lossy(&other.stderr);
    assert!(err.contains("holds a sweep over split 'val-mini'"), "{err}");
    std::fs::remove_dir_all(dir).ok();
}

/// Whether two JSON values are equal, numbers to 12 significant digits (serde_json's float
/// parsing may be one unit in the last place off, so a record read and written again can
/// differ there).
fn same_json(a: &Value, b: &Value) -> bool {
    match (a, b) {
        (Value::Number(x), Value::Number(y)) => {
            let (x, y) = (x.as_f64().unwrap(), y.as_f64().unwrap());
            (x - y).abs() <= 1e-12 * x.abs().max(y.abs())
        }
        (Value::Array(x), Value::Array(y)) => {
            x.len() == y.len() && x.iter().zip(y).all(|(x, y)| same_json(x, y))
        }
        (Value::Object(x), Value::Object(y)) => {
            x.len() == y.len()
                && x.iter()
                    .all(|(k, v)| y.get(k).is_some_and(|w| same_json(v, w)))
        }
        _ => a == b,
    }
}

fn records(path: &Path) -> Vec<Value> {
    lines(path)
        .iter()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

/// A point whose config an earlier point or a `--reuse` eval folder already ran takes those
/// records instead of running the episodes again (timings included: they were not re-run),
/// and they are the records a run of its own gives.
#[test]
fn points_of_a_config_already_run_take_its_records() {
    let dir = temp_dir("reuse");
    let config = base_config(&dir, 40);
    let eval_dir = dir.join("eval");
    ok(&gamap()
        .args(["eval", "--split", "val-mini", "--limit", "2", "--jobs", "1"])
        .args(["--quiet", "--method", "gamap", "--config"])
        .arg(&config)
        .arg("--out")
        .arg(&eval_dir)
        .output()
        .unwrap());
    // na1-ng3 and levels3 are the base config itself; na0-ng1 is not.
    let axes = [
        "--axes",
        "na=1,ng=3",
        "--axes",
        "levels=3",
        "--axes",
        "na=0,ng=1",
    ];
    let run = |out: &Path, reuse: Option<&Path>| {
        let mut c = gamap();
        c.args([
            "sweep", "--split", "val-mini", "--limit", "2", "--jobs", "1",
        ])
        .args(axes)
        .arg("--config")
        .arg(&config)
        .arg("--out")
        .arg(out);
        if let Some(r) = reuse {
            c.arg("--reuse").arg(r);
        }
        ok(&c.output().unwrap())
    };
    let out = dir.join("sweep");
    let text = run(&out, Some(&eval_dir));
    let from_eval = format!(
        "[1/3] na1-ng3: 2 episodes, 2 run now (2 of them taken from {}, the same config)",
        eval_dir.display()
    );
    assert!(text.contains(&from_eval), "{text}");
    // The same config's records, wherever they were first found.
    let from_eval = from_eval.replace("[1/3] na1-ng3", "[2/3] levels3");
    assert!(text.contains(&from_eval), "{text}");
    assert!(
        text.contains("[3/3] na0-ng1: 2 episodes, 2 run now, 0 already"),
        "{text}"
    );
    let eval_records = records(&eval_dir.join("episodes.jsonl"));
    for point in ["na1-ng3", "levels3"] {
        let taken = records(&out.join(point).join("episodes.jsonl"));
        assert_eq!(taken.len(), 2, "{point}");
        assert!(
            taken
                .iter()
                .zip(&eval_records)
                .all(|(a, b)| same_json(a, b)),
            "{point}: {taken:?}"
        );
    }
    // Without --reuse the first point runs, and the second takes its records.
    let fresh = dir.join("fresh");
    let text = run(&fresh, None);
    assert!(
        text.contains("[1/3] na1-ng3: 2 episodes, 2 run now, 0 already"),
        "{text}"
    );
    assert!(
        text.contains("(2 of them taken from na1-ng3, the same config)"),
        "{text}"
    );
    let own: Vec<String> = lines(&fresh.join("na1-ng3/episodes.jsonl"));
    for (line, reused) in own.iter().zip(&eval_records) {
        let mut reused = reused.clone();
        for timing in ["seconds", "perception_ms_mean", "step_ms_mean"] {
            reused.as_object_mut().unwrap().remove(timing);
        }
        assert!(same_json(&result_part(line), &reused), "{line}");
    }
    // A folder that is not an eval folder is refused in one sentence.
    let output = gamap()
        .args([
            "sweep", "--split", "val-mini", "--limit", "1", "--axes", "levels=3",
        ])
        .arg("--reuse")
        .arg(dir.join("nowhere"))
        .arg("--out")
        .arg(dir.join("refused"))
        .output()
        .unwrap();
    assert!(!output.status.success());
    let err = String::from_utf8_lossy(&output.stderr);
    assert!(err.contains("is not an eval folder"), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    std::fs::remove_dir_all(dir).ok();
}

/// The point names of `out/sweep.json`, in its order.
fn index_names(out: &Path) -> Vec<String> {
    json(&out.join("sweep.json"))["points"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["name"].as_str().unwrap().to_string())
        .collect()
}

/// The index is written after every point, so a sweep stopped part way (hours into a full
/// split) has `sweep.json` / `sweep.csv` for the points it finished.
#[test]
fn the_index_lists_each_point_as_soon_as_it_is_done() {
    use gamap::eval::harness::Progress;
    use gamap::eval::sweep::{Grid, SweepOptions, plan, run_sweep};
    let dir = temp_dir("index");
    let base = gamap::config::Config::load(&base_config(&dir, 40)).unwrap();
    let grids: Vec<Grid> = ["na=0,ng=0..1"]
        .iter()
        .map(|g| g.parse().unwrap())
        .collect();
    let points = plan(&base, &grids).unwrap();
    let set = gamap::sim::episode::load_split("val-mini").unwrap();
    let episodes = &set.episodes[..1];
    let out = dir.join("sweep");
    let options = SweepOptions {
        split: "val-mini",
        jobs: 1,
        progress: Progress::Quiet,
        reuse: &[],
        only_point: None,
    };
    let mut seen = Vec::new();
    run_sweep(
        &base,
        &points,
        &set,
        episodes,
        &out,
        &options,
        |i, point, _| {
            let names = index_names(&out);
            assert_eq!(names.last(), Some(&point.name), "after point {i}");
            assert_eq!(
                lines(&out.join("sweep.csv")).len(),
                i + 2,
                "header + points"
            );
            seen.push(names);
        },
    )
    .unwrap();
    assert_eq!(seen, [vec!["na0-ng0"], vec!["na0-ng0", "na0-ng1"]]);
    // Resumed with a third point first in the plan: the index keeps the order of the first run.
    let grids: Vec<Grid> = ["na=1,ng=0", "na=0,ng=0..1"]
        .iter()
        .map(|g| g.parse().unwrap())
        .collect();
    let points = plan(&base, &grids).unwrap();
    let mut seen = Vec::new();
    run_sweep(&base, &points, &set, episodes, &out, &options, |_, _, _| {
        let names = index_names(&out);
        seen.push(names);
    })
    .unwrap();
    assert_eq!(seen[0], ["na0-ng0", "na0-ng1", "na1-ng0"]);
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn bad_sweep_arguments_fail_fast_with_one_sentence() {
    let dir = temp_dir("bad");
    let config = base_config(&dir, 10);
    let out = dir.join("sweep");
    for (axes, why) in [
        ("na=0..x", "'0..x' is not a range of whole numbers"),
        ("na=9", "the curated list of"),
        ("colour=red", "'colour' is not an axis"),
    ] {
        let output = gamap()
            .args(["sweep", "--quiet", "--axes", axes])
            .arg("--config")
            .arg(&config)
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap();
        assert!(!output.status.success(), "{axes}");
        let err = String::from_utf8_lossy(&output.stderr);
        assert!(err.contains(why), "{axes}: {err}");
        assert_eq!(err.trim().lines().count(), 1, "{err}");
        assert!(!out.exists(), "nothing is written for a bad grid");
    }
    std::fs::remove_dir_all(dir).ok();
}

/// The committed fixture the notebook draws in CI still reads as an index and agrees with its
/// point folders (counted here from the records, under each entry's own config hash).
#[test]
fn the_committed_sweep_fixture_matches_its_folders() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/sweep");
    let text = std::fs::read_to_string(root.join("sweep.json")).unwrap();
    let index: gamap::eval::sweep::SweepIndex = serde_json::from_str(&text).unwrap();
    let groups: Vec<&str> = index.groups.iter().map(String::as_str).collect();
    // The notebook's three figures need these groups.
    assert_eq!(groups, ["na+ng", "levels", "guidance"]);
    assert_eq!(index.points.len(), 8);
    for p in &index.points {
        // Each point's config file still names its records' config (keys added since, like
        // `[detector] drop_nearest_fraction`, are written out), so a rerun resumes the folder.
        let config = gamap::config::Config::load(&root.join(&p.name).join("config.toml")).unwrap();
        assert_eq!(config.hash(), p.config_hash, "{}", p.name);
        let recs: Vec<Value> = lines(&root.join(&p.name).join("episodes.jsonl"))
            .iter()
            .map(|l| serde_json::from_str(l).unwrap())
            .filter(|r: &Value| r["config_hash"] == p.config_hash.as_str())
            .collect();
        assert_eq!(recs.len(), p.n, "{}", p.name);
        let successes = recs.iter().filter(|r| r["success"] == true).count();
        assert_eq!(successes, p.sr.successes, "{}", p.name);
        let failed = |kind: &str| recs.iter().filter(|r| r["failure"] == kind).count();
        assert_eq!(
            failed("exploration"),
            p.failures.exploration.count,
            "{}",
            p.name
        );
        assert_eq!(failed("planning"), p.failures.planning.count, "{}", p.name);
        assert_eq!(
            failed("detection"),
            p.failures.detection.count,
            "{}",
            p.name
        );
    }
}

/// Points run apart (a cluster's array task per point, `--point K`) make the folders a whole
/// sweep makes: the later run without `--point` finds them done and only indexes them.
#[test]
fn points_run_one_at_a_time_are_found_done_by_the_whole_sweep() {
    use gamap::eval::harness::Progress;
    use gamap::eval::sweep::{Grid, SweepError, SweepOptions, plan, run_sweep};
    let dir = temp_dir("one-point");
    let base = gamap::config::Config::load(&base_config(&dir, 40)).unwrap();
    let grids: Vec<Grid> = ["na=0,ng=0..1"]
        .iter()
        .map(|g| g.parse().unwrap())
        .collect();
    let points = plan(&base, &grids).unwrap();
    let set = gamap::sim::episode::load_split("val-mini").unwrap();
    let episodes = &set.episodes[..2];
    let out = dir.join("sweep");
    let options = |only_point| SweepOptions {
        split: "val-mini",
        jobs: 1,
        progress: Progress::Quiet,
        reuse: &[],
        only_point,
    };
    let run = |only_point| {
        let mut ran = Vec::new();
        let r = run_sweep(
            &base,
            &points,
            &set,
            episodes,
            &out,
            &options(only_point),
            |_, point, run| {
                ran.push((point.name.clone(), run.report.completed, run.report.skipped))
            },
        );
        (r, ran)
    };
    let (r, ran) = run(Some(1));
    r.unwrap();
    assert_eq!(ran, [("na0-ng1".to_string(), 2, 0)]);
    assert!(!out.join("na0-ng0").exists(), "point 1 was not run");
    let (r, ran) = run(Some(0));
    r.unwrap();
    assert_eq!(ran, [("na0-ng0".to_string(), 2, 0)]);
    let (r, ran) = run(None);
    assert_eq!(r.unwrap().index.points.len(), 2);
    assert_eq!(
        ran,
        [("na0-ng0".to_string(), 0, 2), ("na0-ng1".to_string(), 0, 2)],
        "both found done"
    );
    let (r, _) = run(Some(2));
    assert!(matches!(
        r,
        Err(SweepError::NoSuchPoint {
            point: 3,
            points: 2
        })
    ));
    std::fs::remove_dir_all(dir).ok();
}
