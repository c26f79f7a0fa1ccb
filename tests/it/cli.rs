//! The command line on good and bad input.

use std::process::Command;

fn gamap(args: &[&str]) -> (bool, String, String) {
    // Errors are one sentence unless a backtrace is asked for: ask for none here.
    let out = Command::new(env!("CARGO_BIN_EXE_gamap"))
        .args(args)
        .env_remove("RUST_BACKTRACE")
        .env_remove("RUST_LIB_BACKTRACE")
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("the gamap binary runs");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn temp_dir(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("gamap-cli-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

#[test]
fn sim_render_writes_registered_images() {
    let dir = temp_dir("render");
    let out = dir.to_str().unwrap();
    let (ok, stdout, stderr) = gamap(&[
        "sim", "render", "--house", "1001", "--width", "160", "--height", "120", "--out", out,
    ]);
    assert!(ok, "{stderr}");
    assert!(stdout.contains("wrote rgb"), "{stdout}");
    let rgb = image::open(dir.join("rgb.png")).unwrap();
    assert_eq!((rgb.width(), rgb.height()), (160, 120));
    let depth = image::open(dir.join("depth.png")).unwrap();
    assert!(
        matches!(depth, image::DynamicImage::ImageLuma16(_)),
        "depth is 16-bit"
    );
    let depth = depth.to_luma16();
    // Millimetres within the sensor range, 0 for invalid.
    assert!(
        depth
            .pixels()
            .all(|p| p.0[0] == 0 || (500..=5000).contains(&p.0[0]))
    );
    assert!(depth.pixels().any(|p| p.0[0] > 0));
    let part = image::open(dir.join("part.png")).unwrap().to_luma16();
    assert!(
        part.pixels()
            .all(|p| gamap::sim::scene::PartKind::from_id(p.0[0]).is_some())
    );
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn bad_input_gets_one_clear_sentence() {
    let (ok, _, err) = gamap(&[
        "sim",
        "render",
        "--house",
        "1000",
        "--x",
        "99",
        "--y",
        "1",
        "--out",
        "/tmp/never",
    ]);
    assert!(!ok && err.contains("is outside house 1000"), "{err}");
    let (ok, _, err) = gamap(&["sim", "render", "--house", "1000", "--x", "1"]);
    assert!(!ok && err.contains("give both --x and --y"), "{err}");
    let (ok, _, err) = gamap(&["sim", "episodes", "--split", "no-such"]);
    assert!(
        !ok && err.contains("unknown split 'no-such'") && err.contains("val-mini"),
        "{err}"
    );
    let dir = temp_dir("bad");
    let bad = dir.join("bad.json");
    std::fs::write(&bad, "{\"episodes\": 3}").unwrap();
    let (ok, _, err) = gamap(&["sim", "episodes", "--split", bad.to_str().unwrap()]);
    assert!(
        !ok && err.contains("not a valid Habitat ObjectNav episode file"),
        "{err}"
    );
    let (ok, _, err) = gamap(&["sim", "map", "--episode", "nope"]);
    assert!(!ok && err.contains("no episode 'nope'"), "{err}");
    let config = dir.join("bad.toml");
    std::fs::write(&config, "[policy]\nmethod = 3\n").unwrap();
    let (ok, _, err) = gamap(&[
        "run",
        "--episode",
        "1000-0",
        "--config",
        config.to_str().unwrap(),
    ]);
    assert!(
        !ok && err.contains("is not valid") && err.contains("gamap config"),
        "{err}"
    );
    let (ok, _, err) = gamap(&["run", "--episode", "1000-0", "--method", "teleport"]);
    assert!(!ok && err.contains("unknown method 'teleport'"), "{err}");
    let (ok, _, err) = gamap(&[
        "eval",
        "--shard",
        "4/3",
        "--out",
        dir.join("x").to_str().unwrap(),
    ]);
    assert!(!ok && err.to_lowercase().contains("shard"), "{err}");
    // No panics anywhere.
    assert!(!err.contains("panicked"));
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn sim_episodes_lists_the_committed_split() {
    let (ok, stdout, stderr) = gamap(&["sim", "episodes", "--split", "val-mini"]);
    assert!(ok, "{stderr}");
    assert!(stdout.contains("30 episodes"), "{stdout}");
    assert!(stdout.contains("gamap/house-1000"));
}

#[test]
fn out_of_range_values_are_refused_before_any_work_starts() {
    let dir = temp_dir("ranges");
    let config = dir.join("levels9.toml");
    std::fs::write(&config, "[perception]\nlevels = 9\n").unwrap();
    let out = dir.join("eval");
    let (ok, _, err) = gamap(&[
        "eval",
        "--split",
        "val-mini",
        "--limit",
        "1",
        "--config",
        config.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(!ok, "{err}");
    assert!(
        err.contains("[perception] levels = 9 is out of range: use 1 to 4 (the default is 3)"),
        "{err}"
    );
    assert!(!out.exists(), "nothing was started: no result folder");
    let negative = dir.join("negative.toml");
    std::fs::write(&negative, "[policy]\ninspect_distance_m = -3\n").unwrap();
    let (ok, _, err) = gamap(&[
        "run",
        "--episode",
        "1000-0",
        "--config",
        negative.to_str().unwrap(),
    ]);
    assert!(
        !ok && err.contains("[policy] inspect_distance_m = -3 is out of range"),
        "{err}"
    );
    // A sweep axis gets the same sentence for its point.
    let sweep = dir.join("sweep");
    let (ok, _, err) = gamap(&[
        "sweep",
        "--axes",
        "levels=2,9",
        "--split",
        "val-mini",
        "--limit",
        "1",
        "--out",
        sweep.to_str().unwrap(),
    ]);
    assert!(
        !ok && err.contains("levels9") && err.contains("[perception] levels = 9 is out of range"),
        "{err}"
    );
    assert!(
        !err.contains("panicked") && err.lines().count() == 1,
        "{err}"
    );
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn a_closed_stdout_ends_quietly() {
    use std::io::Read;
    use std::process::Stdio;
    let mut child = Command::new(env!("CARGO_BIN_EXE_gamap"))
        .args(["sim", "episodes", "--split", "val"])
        .env_remove("RUST_BACKTRACE")
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // The reader goes away before gamap has loaded the split and printed anything (as `| head`
    // does after its line), so gamap's writes meet a closed pipe.
    drop(child.stdout.take());
    let mut stderr = String::new();
    child
        .stderr
        .take()
        .unwrap()
        .read_to_string(&mut stderr)
        .unwrap();
    let status = child.wait().unwrap();
    assert!(status.success(), "exit {status}: {stderr}");
    assert_eq!(stderr, "", "no message");
}

#[test]
fn eval_runs_exported_scene_files_through_episodes_and_scenes_dir() {
    let dir = temp_dir("scene-eval");
    let _ = std::fs::remove_dir_all(&dir);
    let out = dir.to_str().unwrap();
    let (ok, stdout, stderr) = gamap(&[
        "sim",
        "export",
        "--split",
        "val-mini",
        "--houses",
        "1004",
        "--texel-cm",
        "5",
        "--out",
        out,
    ]);
    assert!(ok, "{stderr}");
    assert!(stdout.contains("gamap eval --episodes"), "{stdout}");
    let episodes = dir.join("objectnav/val-mini/val-mini.json.gz");
    let scenes = dir.join("scene_datasets");
    let results = dir.join("results");
    // The first episode of the exported files, with oracle perception: what eval and sweep run.
    let on_files = [
        "--episodes",
        episodes.to_str().unwrap(),
        "--scenes-dir",
        scenes.to_str().unwrap(),
        "--perception",
        "oracle",
        "--detector",
        "oracle",
        "--limit",
        "1",
        "--quiet",
    ];
    let eval: Vec<&str> = [
        &["eval"][..],
        &on_files,
        &["--out", results.to_str().unwrap()],
    ]
    .concat();
    let (ok, stdout, stderr) = gamap(&eval);
    assert!(ok, "{stderr}");
    assert!(stdout.contains("1 episodes: 1 run now"), "{stdout}");
    let records = std::fs::read_to_string(results.join("episodes.jsonl")).unwrap();
    assert!(
        records.contains("\"scene_id\":\"gamap/val-mini/01004-house-1004/house-1004.glb\""),
        "{records}"
    );
    // The dataset without its scenes folder, and a scenes folder that does not exist.
    let (ok, _, stderr) = gamap(&["eval", "--episodes", episodes.to_str().unwrap()]);
    assert!(!ok);
    assert!(stderr.contains("needs --scenes-dir"), "{stderr}");
    assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
    let (ok, _, stderr) = gamap(&[
        "run",
        "--episodes",
        episodes.to_str().unwrap(),
        "--scenes-dir",
        dir.join("missing").to_str().unwrap(),
        "--episode",
        "house-1004/1004-0",
    ]);
    assert!(!ok);
    assert!(stderr.contains("is not a folder"), "{stderr}");
    // A sweep takes the same episode arguments: scene files, named so in its index.
    let sweep = dir.join("sweep");
    let sweep_args: Vec<&str> = [
        &["sweep", "--axes", "fusion=max,average"][..],
        &on_files,
        &["--out", sweep.to_str().unwrap()],
    ]
    .concat();
    let (ok, stdout, stderr) = gamap(&sweep_args);
    assert!(ok, "{stderr}");
    assert!(stdout.contains("fusion_average"), "{stdout}");
    let index = std::fs::read_to_string(sweep.join("sweep.json")).unwrap();
    assert!(index.contains("\"files-val-mini\""), "{index}");
    for point in ["fusion_max", "fusion_average"] {
        let records = std::fs::read_to_string(sweep.join(point).join("episodes.jsonl")).unwrap();
        assert_eq!(records.lines().count(), 1, "{point}: {records}");
        assert!(records.contains("house-1004.glb"), "{point}: {records}");
    }
    let (ok, _, stderr) = gamap(&[
        "sweep",
        "--axes",
        "fusion=max",
        "--episodes",
        episodes.to_str().unwrap(),
        "--out",
        dir.join("sweep-without-scenes").to_str().unwrap(),
    ]);
    assert!(!ok);
    assert!(stderr.contains("needs --scenes-dir"), "{stderr}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn eval_compare_pairs_the_committed_val_runs_episode_by_episode() {
    let root = env!("CARGO_MANIFEST_DIR");
    let dir = |m: &str| format!("{root}/docs/results/val/{m}");
    let (ok, stdout, stderr) = gamap(&[
        "eval",
        "compare",
        &dir("gamap"),
        &dir("nearest-frontier"),
        &dir("categorical"),
    ]);
    assert!(ok, "{stderr}");
    // The README's figures, computed before this command existed: GAMap solves 45 episodes
    // FbE does not and FbE 27 GAMap does not (exact McNemar p = 0.044); against CoW, 51 and 18.
    assert!(
        stdout.contains("| all | 300 | 60.3 | 54.3 | 45 | 27 | 0.044 |"),
        "{stdout}"
    );
    assert!(
        stdout.contains("| all | 300 | 60.3 | 49.3 | 51 | 18 | < 0.001 |"),
        "{stdout}"
    );
    // The held-out sofa apart: 7, 10 and 3 of 50.
    assert!(stdout.contains("| sofa | 50 | 14.0 | 20.0 |"), "{stdout}");
    assert!(stdout.contains("| sofa | 50 | 14.0 | 6.0 |"), "{stdout}");

    // Success within a step count, on the default's runs: GAMap against FbE, computed with
    // SciPy's binomtest from the committed records (GAMap 88 within 50 steps, FbE 71; p =
    // 0.0115); within the whole budget it is the plain pairing (23 vs 20, p = 0.761).
    let drop = |m: &str| format!("{root}/docs/results/val-drop-nearest/{m}");
    let (ok, stdout, stderr) = gamap(&[
        "eval",
        "compare",
        &drop("gamap"),
        &drop("nearest-frontier"),
        "--within-steps",
        "50,75,500",
    ]);
    assert!(ok, "{stderr}");
    assert!(
        stdout.contains("| 50 | 300 | 88 | 71 | 29 | 12 | 0.012 |"),
        "{stdout}"
    );
    assert!(
        stdout.contains("| 75 | 300 | 131 | 112 | 47 | 28 | 0.037 |"),
        "{stdout}"
    );
    assert!(
        stdout.contains("| 500 | 300 | 247 | 244 | 23 | 20 | 0.761 |"),
        "{stdout}"
    );
    assert!(
        stdout.contains("| all | 300 | 82.3 | 81.3 | 23 | 20 | 0.761 |"),
        "{stdout}"
    );

    // By storey change, on the multi-storey houses: the one-storey agent against the one on
    // every storey (counted with Python from the episode file's heights and the records: 11
    // goals on another storey, 0 and 8 solved; 19 on the start's, 18 and 18).
    let storeys =
        |k: &str| format!("{root}/docs/results/hm3d-like-val-mini-oracle{k}/nearest-frontier");
    let (ok, stdout, stderr) = gamap(&[
        "eval",
        "compare",
        &storeys(""),
        &storeys("-multi"),
        "--split",
        "hm3d-like-val-mini",
    ]);
    assert!(ok, "{stderr}");
    assert!(
        stdout.contains("| goal on another storey | 11 | 0.0 | 72.7 | 0 | 8 | 0.008 |"),
        "{stdout}"
    );
    assert!(
        stdout.contains("| goal on the start's storey | 19 | 94.7 | 94.7 | 0 | 0 | 1.000 |"),
        "{stdout}"
    );
    // Runs of another split: one sentence, no table.
    let (ok, _, stderr) = gamap(&[
        "eval",
        "compare",
        &storeys(""),
        &storeys("-multi"),
        "--split",
        "val-mini",
    ]);
    assert!(!ok);
    assert!(stderr.contains("is not in split val-mini"), "{stderr}");

    let empty = temp_dir("compare-empty");
    let (ok, _, stderr) = gamap(&["eval", "compare", &dir("gamap"), empty.to_str().unwrap()]);
    assert!(!ok);
    assert!(stderr.contains("episodes.jsonl"), "{stderr}");
}

#[test]
fn bench_detector_runs_the_detector_of_the_config_it_is_given() {
    let channels = |stdout: &str| -> (usize, usize) {
        let line = stdout
            .lines()
            .find(|l| l.starts_with("detector on "))
            .unwrap_or_else(|| panic!("{stdout}"));
        let words: Vec<&str> = line.split_whitespace().collect();
        let before = |word: &str| -> usize {
            let i = words.iter().position(|w| *w == word).unwrap();
            words[i - 1].parse().unwrap()
        };
        (before("query"), before("negative"))
    };
    let bench = |extra: &[&str]| {
        let mut args = vec!["bench", "detector", "--episode", "1000-0", "--reps", "1"];
        args.extend_from_slice(extra);
        let (ok, stdout, stderr) = gamap(&args);
        assert!(ok, "{stderr}");
        channels(&stdout)
    };
    // The default: the chair's name and N_a + N_g = 1 + 3 attributes; two affordances add one.
    let (query, negatives) = bench(&[]);
    assert_eq!(query, 1 + 1 + 3);
    assert!(negatives > 0);
    let na2 = bench(&["--config", "docs/results/sweep-val/na2-ng3/config.toml"]);
    assert_eq!(na2, (1 + 2 + 3, negatives));

    let (ok, _, stderr) = gamap(&["bench", "detector", "--config", "no/such/config.toml"]);
    assert!(!ok);
    assert!(stderr.contains("no/such/config.toml"), "{stderr}");
    assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
}

#[test]
fn the_demo_writes_the_committed_pictures_byte_for_byte() {
    // So `scripts/demo.sh` on a fresh clone leaves `git status` clean: the pictures committed in
    // recordings/demo/ are the ones today's demo writes (regenerate them with `gamap demo` and
    // commit them when the demo changes on purpose).
    let dir = temp_dir("demo");
    let (ok, stdout, stderr) = gamap(&[
        "demo",
        "--out",
        dir.to_str().unwrap(),
        "--record",
        dir.join("demo.rrd").to_str().unwrap(),
    ]);
    assert!(ok, "{stdout}\n{stderr}");
    let committed = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("recordings/demo");
    for name in [
        "map.png",
        "gamap.png",
        "first_view.png",
        "detection_view.png",
    ] {
        let written = std::fs::read(dir.join(name)).unwrap();
        let kept = std::fs::read(committed.join(name)).unwrap();
        assert!(
            written == kept,
            "recordings/demo/{name} is not what the demo writes now: run `gamap demo` and commit it"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_readmes_failed_episode_is_a_failure_of_the_committed_default_run() {
    // The README's "Step through a failed episode" opens an episode of a committed eval folder;
    // a new default that solves it must turn this red, not leave the README wrong.
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let readme = std::fs::read_to_string(root.join("README.md")).unwrap();
    let section = readme
        .split("## Step through a failed episode")
        .nth(1)
        .and_then(|s| s.split("\n## ").next())
        .expect("the README has a 'Step through a failed episode' section");
    let line = section
        .lines()
        .find(|l| l.starts_with("gamap ui") && l.contains("--eval docs/results/"))
        .expect("the section opens a committed eval folder in the panel");
    let word_after = |flag: &str| {
        line.split_whitespace()
            .skip_while(|w| *w != flag)
            .nth(1)
            .unwrap_or_else(|| panic!("no {flag} in: {line}"))
            .to_string()
    };
    let (folder, episode) = (word_after("--eval"), word_after("--episode"));
    let config = gamap::config::Config::load(&root.join(&folder).join("config.toml")).unwrap();
    assert_eq!(
        config.hash(),
        gamap::config::Config::default().hash(),
        "{folder} is not the run of today's default config"
    );
    let records = std::fs::read_to_string(root.join(&folder).join("episodes.jsonl")).unwrap();
    let record: serde_json::Value = records
        .lines()
        .map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap())
        .find(|r| r["episode_id"] == episode.as_str())
        .unwrap_or_else(|| panic!("{episode} is not in {folder}"));
    assert_eq!(record["success"], false, "{episode} succeeded in {folder}");
    assert!(
        section.contains(&format!("{episode}.rrd")),
        "the section records {episode}"
    );
}

#[test]
fn calibrate_scale_prints_a_score_scale_section_the_manifest_reads() {
    let (ok, out, err) = gamap(&[
        "eval",
        "calibrate-scale",
        "--split",
        "val-mini",
        "--limit",
        "1",
    ]);
    assert!(ok, "{err}");
    assert!(
        out.starts_with("[[score_scale]]\nscorer = \"patch\"\n"),
        "{out}"
    );
    assert!(
        out.contains("--model sim-clip-2: 1 episodes"),
        "the section names the model it was measured on: {out}"
    );
    // Pasted into a model.toml, the manifest reads it as the patch scorer's scale.
    let tiny = std::fs::read_to_string("tests/fixtures/clip-tiny/model.toml").unwrap();
    let manifest = gamap::perception::clip::Manifest::parse(
        &format!("{tiny}\n{out}"),
        std::path::Path::new("model.toml"),
    )
    .expect("the printed section parses");
    let scale = gamap::perception::scale::scale_of(&manifest, "patch");
    // The default model's cosines: a band inside -1..1, not 0..1.
    assert!(
        -1.0 < scale.lo && scale.lo < scale.hi && scale.hi < 1.0,
        "{scale:?}"
    );
    assert!(
        scale.lo < 0.0,
        "sim-clip-2's mapped scores reach below 0: {scale:?}"
    );
    // Bad percentiles, and the oracle, are one sentence each.
    let (ok, _, err) = gamap(&[
        "eval",
        "calibrate-scale",
        "--split",
        "val-mini",
        "--percentiles",
        "90",
        "10",
    ]);
    assert!(!ok);
    assert!(err.contains("percentiles must satisfy"), "{err}");
    let (ok, _, err) = gamap(&["eval", "calibrate-scale", "--perception", "oracle"]);
    assert!(!ok);
    assert!(err.contains("measure a CLIP model"), "{err}");
}
