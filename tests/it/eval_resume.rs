//! `gamap eval` killed mid-run and started again finishes the split with each episode once.

use std::collections::BTreeSet;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn gamap() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_gamap"));
    c.current_dir(env!("CARGO_MANIFEST_DIR"));
    c
}

fn lines(path: &std::path::Path) -> Vec<String> {
    std::fs::read_to_string(path)
        .unwrap_or_default()
        .lines()
        .map(str::to_string)
        .collect()
}

#[test]
fn killed_eval_resumes_without_losing_or_repeating_episodes() {
    let dir = std::env::temp_dir().join(format!("gamap-resume-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    // Short episodes keep the test quick; the resume logic does not care how long they are.
    let config = dir.join("config.toml");
    std::fs::write(
        &config,
        "[sim]\nmax_steps = 25\n[policy]\nmethod = \"random\"\n[perception]\nbackend = \"oracle\"\n[detector]\nkind = \"oracle\"\n",
    )
    .unwrap();
    let out = dir.join("run");
    let args = |c: &mut Command| {
        c.args([
            "eval", "--split", "val-mini", "--limit", "8", "--jobs", "1", "--quiet",
        ])
        .arg("--config")
        .arg(&config)
        .arg("--out")
        .arg(&out);
    };
    let mut first = gamap();
    args(&mut first);
    let mut child = first
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let results = out.join("episodes.jsonl");
    let deadline = Instant::now() + Duration::from_secs(120);
    while lines(&results).len() < 3 {
        assert!(Instant::now() < deadline, "no results appeared");
        if child.try_wait().unwrap().is_some() {
            break;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    child.kill().ok();
    child.wait().unwrap();
    let done_before = lines(&results).len();
    assert!(
        done_before < 8,
        "the first run finished before it could be killed"
    );

    let mut second = gamap();
    args(&mut second);
    let output = second.output().unwrap();
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let records = lines(&results);
    assert_eq!(records.len(), 8, "{records:?}");
    let ids: BTreeSet<String> = records
        .iter()
        .map(|l| {
            serde_json::from_str::<serde_json::Value>(l).unwrap()["episode_id"]
                .as_str()
                .unwrap()
                .to_string()
        })
        .collect();
    assert_eq!(ids.len(), 8, "an episode was recorded twice");
    assert!(stdout.contains("already done"), "{stdout}");
    assert!(out.join("summary.md").is_file());
    std::fs::remove_dir_all(&dir).ok();
}

/// A shard folder refuses another run's shard before anything in it changes: its config,
/// manifest and records stay as the first run left them.
#[test]
fn a_shard_folder_refuses_another_shard_and_keeps_what_it_holds() {
    let dir = std::env::temp_dir().join(format!("gamap-shard-folder-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.join("run");
    let run = |shard: &str, method: &str| {
        gamap()
            .args([
                "eval",
                "--split",
                "val-mini",
                "--limit",
                "2",
                "--jobs",
                "1",
                "--quiet",
                "--perception",
                "oracle",
                "--detector",
                "oracle",
                "--method",
                method,
                "--shard",
                shard,
                "--out",
            ])
            .arg(&out)
            .output()
            .unwrap()
    };
    let first = run("1/2", "random");
    assert!(
        first.status.success(),
        "{}",
        String::from_utf8_lossy(&first.stderr)
    );
    let kept = ["config.toml", "shard.json", "episodes.jsonl"]
        .map(|f| std::fs::read(out.join(f)).unwrap());
    for (shard, method, what) in [
        ("2/2", "random", "the shard differs"),
        ("1/2", "nearest-frontier", "the config differs"),
    ] {
        let again = run(shard, method);
        let why = String::from_utf8_lossy(&again.stderr);
        assert!(!again.status.success(), "{why}");
        assert!(
            why.contains("holds shard 1/2 of another run") && why.contains(what),
            "{why}"
        );
        let now = ["config.toml", "shard.json", "episodes.jsonl"]
            .map(|f| std::fs::read(out.join(f)).unwrap());
        assert_eq!(now, kept, "nothing changed");
    }
    // The same shard resumes (nothing left to run).
    let resumed = run("1/2", "random");
    assert!(
        resumed.status.success(),
        "{}",
        String::from_utf8_lossy(&resumed.stderr)
    );
    std::fs::remove_dir_all(&dir).ok();
}
