//! The command line on good and bad input.

use std::process::Command;

fn gamap(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_gamap"))
        .args(args)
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
