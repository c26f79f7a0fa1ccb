//! `gamap eval --record-failures` keeps exactly one complete recording per failed episode.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::process::Command;

use gamap::viz::rerun::external::re_log_encoding::DecoderApp;
use gamap::viz::rerun::log::{Chunk, LogMsg};

fn gamap() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_gamap"));
    c.current_dir(env!("CARGO_MANIFEST_DIR"));
    c
}

/// Episode id → success, from the results file.
fn outcomes(out: &Path) -> BTreeMap<String, (bool, usize)> {
    std::fs::read_to_string(out.join("episodes.jsonl"))
        .expect("the results file exists")
        .lines()
        .map(|line| {
            let v: serde_json::Value = serde_json::from_str(line).expect("a JSON line");
            (
                v["episode_id"].as_str().expect("an id").to_string(),
                (
                    v["success"].as_bool().expect("a success flag"),
                    v["steps"].as_u64().expect("a step count") as usize,
                ),
            )
        })
        .collect()
}

/// The steps a recording holds (distinct `step` values) and whether its outcome text names the
/// episode, read with Rerun's own decoder.
fn read_recording(path: &Path) -> (BTreeSet<i64>, String) {
    let file = std::fs::File::open(path).expect("the recording opens");
    let mut steps = BTreeSet::new();
    let mut outcome = String::new();
    for msg in DecoderApp::decode_eager(std::io::BufReader::new(file)).expect("an .rrd") {
        let LogMsg::ArrowMsg(_, arrow) = msg.expect("every message decodes") else {
            continue;
        };
        let chunk = Chunk::from_arrow_msg(&arrow).expect("a chunk");
        if let Some((_, col)) = chunk.timelines().iter().find(|(n, _)| n.as_str() == "step") {
            steps.extend(col.times_raw().iter().copied());
        }
        if chunk.entity_path().to_string() == "/episode/outcome" {
            for batch in chunk.iter_slices::<String>("TextDocument:text".into()) {
                for s in batch {
                    outcome.push_str(&s);
                }
            }
        }
    }
    (steps, outcome)
}

fn rerun_verifies(path: &Path) {
    let cli = Path::new(env!("CARGO_MANIFEST_DIR")).join(".venv/bin/rerun");
    if !cli.is_file() {
        eprintln!("skipping `rerun rrd verify`: no .venv/bin/rerun");
        return;
    }
    let out = Command::new(cli)
        .args(["rrd", "verify"])
        .arg(path)
        .env("RERUN_ANALYTICS", "0")
        .output()
        .expect("rerun runs");
    assert!(
        out.status.success(),
        "{}: {}",
        path.display(),
        String::from_utf8_lossy(&out.stderr)
    );
}

fn files_in(dir: &Path) -> BTreeSet<String> {
    std::fs::read_dir(dir)
        .map(|d| {
            d.map(|e| {
                e.expect("a dir entry")
                    .file_name()
                    .to_string_lossy()
                    .into_owned()
            })
            .collect()
        })
        .unwrap_or_default()
}

fn eval(config: &Path, out: &Path, record: Option<&Path>) {
    let mut c = gamap();
    c.args([
        "eval", "--split", "val-mini", "--limit", "6", "--jobs", "2", "--quiet",
    ])
    .arg("--config")
    .arg(config)
    .arg("--out")
    .arg(out)
    .arg("--record-failures");
    if let Some(dir) = record {
        c.arg(dir);
    }
    let output = c.output().expect("gamap runs");
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
}

#[test]
fn one_complete_recording_per_failed_episode() {
    let dir = std::env::temp_dir().join(format!("gamap-record-failures-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    // A 40-step budget: the first six val-mini episodes then split into successes and failures.
    let config = dir.join("config.toml");
    std::fs::write(&config, "[sim]\nmax_steps = 40\n[perception]\nbackend = \"oracle\"\n[detector]\nkind = \"oracle\"\n").unwrap();

    let runs: [(PathBuf, Option<PathBuf>); 2] = [
        (dir.join("default"), None),
        (dir.join("explicit"), Some(dir.join("failures"))),
    ];
    for (out, record) in &runs {
        eval(&config, out, record.as_deref());
        let recordings = record.clone().unwrap_or_else(|| out.join("recordings"));
        let results = outcomes(out);
        assert_eq!(results.len(), 6);
        let failed: BTreeMap<&String, usize> = results
            .iter()
            .filter(|(_, (success, _))| !success)
            .map(|(id, (_, steps))| (id, *steps))
            .collect();
        assert!(
            !failed.is_empty() && failed.len() < results.len(),
            "the test needs both outcomes: {results:?}"
        );
        let expected: BTreeSet<String> = failed
            .keys()
            .map(|id| gamap::viz::recording_file_name(id))
            .collect();
        // Exactly the failures, and no partial files left behind by the successes.
        assert_eq!(files_in(&recordings), expected);
        for (id, steps) in &failed {
            let path = recordings.join(gamap::viz::recording_file_name(id));
            rerun_verifies(&path);
            let (recorded, outcome) = read_recording(&path);
            // Complete: every step of the episode, and its own outcome.
            assert_eq!(recorded, (0..*steps as i64).collect(), "{id}");
            assert!(
                outcome.contains(&format!("Episode {id} ")),
                "{id}: {outcome}"
            );
            assert!(outcome.contains("| success | false |"), "{id}: {outcome}");
        }
    }
    std::fs::remove_dir_all(&dir).ok();
}
