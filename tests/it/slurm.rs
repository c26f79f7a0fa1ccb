//! gamap on a real Slurm: a one-node cluster of Debian's slurm-wlm and munge in a temporary
//! folder (`scripts/slurm/local-cluster.sh`, on 127.0.0.1), the user's scripts
//! (`scripts/slurm/submit.sh`) submitting val-mini with oracle perception as an array of shards
//! and a merge. The merged run must equal one process's run record for record; a task cancelled
//! mid-shard and resubmitted must complete the same records; a merge before every shard is
//! finished must be refused.
//!
//! Where Slurm is not installed (scripts/slurm/install.sh needs apt-get as root) the test says
//! so and returns; scripts/test.sh sets GAMAP_REQUIRE_SLURM once it installed Slurm, and then a
//! missing Slurm fails the test instead.

use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use serde_json::Value;

const ROOT: &str = env!("CARGO_MANIFEST_DIR");
const GAMAP: &str = env!("CARGO_BIN_EXE_gamap");
/// The eval every run here makes: val-mini (30 episodes) with privileged perception, fast.
const EVAL: [&str; 6] = [
    "--split",
    "val-mini",
    "--perception",
    "oracle",
    "--detector",
    "oracle",
];

fn slurm_installed() -> bool {
    [
        "slurmctld",
        "slurmd",
        "sbatch",
        "squeue",
        "scancel",
        "munged",
        "mungekey",
    ]
    .iter()
    .all(|tool| {
        Command::new("sh")
            .args(["-c", &format!("command -v {tool}")])
            .output()
            .is_ok_and(|o| o.status.success())
    })
}

/// A cluster started in `dir`, stopped (its daemons ended by their pids) when dropped.
struct Cluster {
    dir: PathBuf,
    conf: PathBuf,
}

impl Cluster {
    fn start(dir: &Path) -> Cluster {
        // Two free ports in a row, from the kernel.
        let port = (0..50)
            .find_map(|_| {
                let a = std::net::TcpListener::bind("127.0.0.1:0").ok()?;
                let p = a.local_addr().ok()?.port();
                let b = std::net::TcpListener::bind(("127.0.0.1", p.checked_add(1)?)).ok()?;
                drop((a, b));
                Some(p)
            })
            .expect("two free ports");
        let out = Command::new(Path::new(ROOT).join("scripts/slurm/local-cluster.sh"))
            .args(["start", &dir.to_string_lossy(), &port.to_string()])
            .output()
            .unwrap();
        let cluster = Cluster {
            dir: dir.to_path_buf(),
            conf: dir.join("slurm.conf"),
        };
        assert!(
            out.status.success(),
            "the local cluster did not start: {}{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
        cluster
    }

    /// A Slurm or gamap command with this cluster's config.
    fn command(&self, program: impl AsRef<std::ffi::OsStr>) -> Command {
        let mut c = Command::new(program);
        c.env("SLURM_CONF", &self.conf);
        c
    }

    /// Runs `submit.sh` with `args`; the array's job id and the merge's, if any.
    fn submit(&self, args: &[&str]) -> (String, Option<String>) {
        let out = self
            .command(Path::new(ROOT).join("scripts/slurm/submit.sh"))
            .args(args)
            .output()
            .unwrap();
        let text = String::from_utf8_lossy(&out.stdout).to_string();
        assert!(
            out.status.success(),
            "submit.sh failed: {text}{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let id = |what: &str| {
            text.lines()
                .find_map(|l| l.strip_prefix(what).map(|s| s.trim().to_string()))
        };
        (
            id("array ").expect("submit.sh prints the array id"),
            id("merge "),
        )
    }

    /// `submit.sh` of the test's eval (`EVAL`) in `shards` shards into `run`, one CPU a task;
    /// `only` resubmits that shard alone.
    fn submit_eval(
        &self,
        run: &Path,
        shards: usize,
        only: Option<usize>,
    ) -> (String, Option<String>) {
        let (shards, only) = (shards.to_string(), only.map(|k| k.to_string()));
        let run = run.to_string_lossy();
        let mut args = vec![
            "--shards", &shards, "--run", &run, "--cpus", "1", "--gamap", GAMAP,
        ];
        if let Some(k) = &only {
            args.extend(["--only", k]);
        }
        args.push("--");
        args.extend(EVAL);
        self.submit(&args)
    }

    /// Jobs of `ids` still queued or running.
    fn pending(&self, ids: &[&str]) -> usize {
        let out = self
            .command("squeue")
            .args(["-h", "-o", "%i", "-j", &ids.join(",")])
            .output()
            .unwrap();
        String::from_utf8_lossy(&out.stdout).lines().count()
    }

    fn wait_for(&self, ids: &[&str], limit: Duration) {
        let t = Instant::now();
        while self.pending(ids) > 0 {
            assert!(
                t.elapsed() < limit,
                "jobs {ids:?} did not finish in {limit:?}; see {}",
                self.dir.display()
            );
            std::thread::sleep(Duration::from_millis(500));
        }
    }
}

impl Drop for Cluster {
    fn drop(&mut self) {
        let _ = Command::new(Path::new(ROOT).join("scripts/slurm/local-cluster.sh"))
            .args(["stop", &self.dir.to_string_lossy()])
            .status();
    }
}

/// Records of a folder by episode id, wall-clock timings aside.
fn records(dir: &Path) -> Vec<Value> {
    let text = std::fs::read_to_string(dir.join("episodes.jsonl"))
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
    let mut out: Vec<Value> = text
        .lines()
        .map(|l| {
            let mut v: Value = serde_json::from_str(l).unwrap();
            for key in ["seconds", "perception_ms_mean", "step_ms_mean"] {
                v.as_object_mut().unwrap().remove(key);
            }
            v
        })
        .collect();
    out.sort_by(|a, b| a["episode_id"].as_str().cmp(&b["episode_id"].as_str()));
    out
}

fn summary(dir: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap()
}

fn merge(cluster: &Cluster, run: &Path, shards: usize, out: &str) -> std::process::Output {
    let dirs: Vec<String> = (1..=shards)
        .map(|k| {
            run.join(format!("shard-{k}-of-{shards}"))
                .to_string_lossy()
                .into_owned()
        })
        .collect();
    cluster
        .command(GAMAP)
        .args(["eval", "merge", "--out", &run.join(out).to_string_lossy()])
        .args(&dirs)
        .output()
        .unwrap()
}

#[test]
fn a_slurm_array_of_shards_gives_the_single_process_result_and_survives_a_cancelled_task() {
    if !slurm_installed() {
        assert!(
            std::env::var_os("GAMAP_REQUIRE_SLURM").is_none(),
            "scripts/test.sh installed Slurm, but slurmctld, slurmd, sbatch or munged is not on PATH"
        );
        let _ = writeln!(
            std::io::stderr(),
            "SKIPPED: Slurm is not installed (scripts/slurm/install.sh needs apt-get as root); the cluster test did not run"
        );
        return;
    }
    let dir = std::env::temp_dir().join(format!("gamap-slurm-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let cluster = Cluster::start(&dir.join("cluster"));

    // One process, the reference.
    let single = dir.join("single");
    let t = Instant::now();
    let status = Command::new(GAMAP)
        .args(["eval", "--quiet", "--jobs", "2", "--out"])
        .arg(&single)
        .args(EVAL)
        .output()
        .unwrap();
    assert!(
        status.status.success(),
        "{}",
        String::from_utf8_lossy(&status.stderr)
    );
    let single_s = t.elapsed().as_secs_f64();

    // Four shards on the cluster, then the merge the submit script chains after them.
    let run = dir.join("run");
    let t = Instant::now();
    let (array, merge_job) = cluster.submit_eval(&run, 4, None);
    let merge_job = merge_job.expect("a merge job");
    cluster.wait_for(&[&array, &merge_job], Duration::from_secs(900));
    // Straight to the test's stderr (not captured by the harness): CI's log shows the figures
    // and the merge job's own last line.
    let merge_log = std::fs::read_dir(&run)
        .unwrap()
        .flatten()
        .find(|e| e.file_name().to_string_lossy().starts_with("slurm-merge-"))
        .map(|e| std::fs::read_to_string(e.path()).unwrap_or_default())
        .unwrap_or_default();
    let merged_line = merge_log
        .lines()
        .rfind(|l| l.starts_with("merged "))
        .unwrap_or("(the merge job printed no summary line)")
        .to_string();
    let _ = writeln!(
        std::io::stderr(),
        "slurm: 4 shards + merge on the one-node cluster {:.1} s, one process with 2 workers {single_s:.1} s; merge job: {merged_line}",
        t.elapsed().as_secs_f64()
    );
    assert!(merged_line.starts_with("merged 30 records"), "{merge_log}");
    let merged = run.join("merged");
    assert_eq!(records(&merged).len(), 30, "see {}", run.display());
    assert_eq!(records(&merged), records(&single));
    assert_eq!(summary(&merged), summary(&single));
    for k in 1..=4 {
        let manifest: Value = serde_json::from_str(
            &std::fs::read_to_string(run.join(format!("shard-{k}-of-4/shard.json"))).unwrap(),
        )
        .unwrap();
        assert_eq!(manifest["shard"], format!("{k}/4"));
    }

    // Without every shard the merge is refused, naming the missing one.
    let partial = cluster
        .command(GAMAP)
        .args(["eval", "merge", "--out"])
        .arg(run.join("partial"))
        .args((1..=3).map(|k| run.join(format!("shard-{k}-of-4"))))
        .output()
        .unwrap();
    let why = String::from_utf8_lossy(&partial.stderr);
    assert!(
        !partial.status.success() && why.contains("shard 4/4 is missing"),
        "{why}"
    );

    // A second run of two shards: the first task is cancelled once it has written a record,
    // and the merge is refused while it is unfinished; resubmitted, it completes its shard.
    let run2 = dir.join("run2");
    let (array2, merge2) = cluster.submit_eval(&run2, 2, None);
    let first = run2.join("shard-1-of-2/episodes.jsonl");
    let t = Instant::now();
    while std::fs::read_to_string(&first).map_or(0, |s| s.lines().count()) == 0 {
        assert!(
            t.elapsed() < Duration::from_secs(300),
            "shard 1 wrote nothing"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
    let cancel = cluster
        .command("scancel")
        .arg(format!("{array2}_1"))
        .status()
        .unwrap();
    assert!(cancel.success());
    cluster.wait_for(&[&format!("{array2}_1")], Duration::from_secs(120));
    let kept = std::fs::read_to_string(&first).unwrap().lines().count();
    assert!(
        kept < 15,
        "the task was cancelled before it finished ({kept} of 15)"
    );
    // The merge job depended on every task succeeding: it can never run now.
    let merge2 = merge2.expect("a merge job");
    let _ = cluster.command("scancel").arg(&merge2).status();
    cluster.wait_for(&[&array2, &merge2], Duration::from_secs(900));
    let refused = merge(&cluster, &run2, 2, "merged");
    let why = String::from_utf8_lossy(&refused.stderr);
    assert!(
        !refused.status.success() && why.contains("shard 1/2") && why.contains("not finished"),
        "{why}"
    );
    let (again, none) = cluster.submit_eval(&run2, 2, Some(1));
    assert!(none.is_none(), "--only submits no merge");
    cluster.wait_for(&[&again], Duration::from_secs(900));
    let done = merge(&cluster, &run2, 2, "merged");
    assert!(
        done.status.success(),
        "{}",
        String::from_utf8_lossy(&done.stderr)
    );
    assert_eq!(records(&run2.join("merged")), records(&single));

    // A sweep: one array task per point, then the index job; the same points as one process's.
    let sweep_args = [
        "--split",
        "val-mini",
        "--limit",
        "4",
        "--perception",
        "oracle",
        "--detector",
        "oracle",
        "--axes",
        "na=0,ng=0..1",
    ];
    let local = dir.join("sweep-local");
    let out = Command::new(GAMAP)
        .args(["sweep", "--quiet", "--jobs", "2", "--out"])
        .arg(&local)
        .args(sweep_args)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let run3 = dir.join("run3");
    let out = cluster
        .command(Path::new(ROOT).join("scripts/slurm/submit-sweep.sh"))
        .args([
            "--run",
            &run3.to_string_lossy(),
            "--cpus",
            "1",
            "--gamap",
            GAMAP,
            "--",
        ])
        .args(sweep_args)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout).to_string();
    assert!(
        out.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(text.contains("(2 points)"), "{text}");
    let ids: Vec<String> = text
        .lines()
        .filter_map(|l| l.split_whitespace().nth(1).map(str::to_string))
        .collect();
    let ids: Vec<&str> = ids.iter().map(String::as_str).collect();
    cluster.wait_for(&ids, Duration::from_secs(900));
    let points = |root: &Path| -> Vec<(Value, Value, Value)> {
        let index: Value =
            serde_json::from_str(&std::fs::read_to_string(root.join("sweep.json")).unwrap())
                .unwrap();
        index["points"]
            .as_array()
            .unwrap()
            .iter()
            .map(|p| (p["name"].clone(), p["sr"].clone(), p["spl"].clone()))
            .collect()
    };
    assert_eq!(points(&run3.join("sweep")), points(&local));
    for point in ["na0-ng0", "na0-ng1"] {
        assert_eq!(
            records(&run3.join("sweep").join(point)),
            records(&local.join(point))
        );
    }
    drop(cluster);
    let _ = std::fs::remove_dir_all(&dir);
}
