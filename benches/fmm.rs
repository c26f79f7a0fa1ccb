//! FMM and planner timings, with scikit-fmm timed on the same grids in the same run.
//!
//! `cargo bench --bench fmm`. When `python3` can import scikit-fmm, `scripts/fmm_bench.py`
//! times `skfmm.distance` on identical grids and the ratio is printed; otherwise only our
//! numbers are shown. The comparison runs `FMM_BENCH_ROUNDS` (default 5) rounds, each timing
//! scikit-fmm and then ours, and reports per-round ratios' medians (the machine is shared).

use std::path::Path;
use std::process::Command;
use std::time::Instant;

use gamap::geometry::Pose2;
use gamap::mapping::grid::{Cell, GridSpec};
use gamap::planning::fixture::FmmCase;
use gamap::planning::{FmmOptions, FmmSolver, Planner, PlannerParams, Window};
use gamap::rng::SimRng;
use nalgebra::Point2;

/// Median wall time (ms) of `reps` calls.
fn median_ms(reps: usize, mut f: impl FnMut()) -> f64 {
    let mut t: Vec<f64> = (0..reps)
        .map(|_| {
            let s = Instant::now();
            f();
            s.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    t.sort_by(f64::total_cmp);
    t[reps / 2]
}

/// A 480×480 (24 m) house-like grid: outer walls, a 4×4 grid of rooms with doorways, and
/// random furniture blocks; deterministic.
fn house_480() -> Vec<bool> {
    let n = 480;
    let mut o = vec![false; n * n];
    let mut set = |r: usize, c: usize| o[r * n + c] = true;
    for k in 0..n {
        for w in 0..3 {
            set(w, k);
            set(n - 1 - w, k);
            set(k, w);
            set(k, n - 1 - w);
        }
    }
    for wall in [120, 240, 360] {
        for k in 0..n {
            let in_door = (k % 120) >= 50 && (k % 120) < 70;
            if !in_door {
                for w in 0..3 {
                    set(wall + w, k);
                    set(k, wall + w);
                }
            }
        }
    }
    let mut rng = SimRng::new(7);
    for _ in 0..60 {
        let (h, w) = (rng.below(15) + 5, rng.below(15) + 5);
        let (r, c) = (rng.below(n - h - 10) + 5, rng.below(n - w - 10) + 5);
        for rr in r..r + h {
            for cc in c..c + w {
                set(rr, cc);
            }
        }
    }
    o
}

fn main() -> anyhow::Result<()> {
    let mut cases = FmmCase::load_all(&FmmCase::fixture_dir())?;
    let n = 480;
    let mut house = house_480();
    let goal = (420, 420);
    let agent = (60, 60);
    for (r, c) in [goal, agent] {
        house[r * n + c] = false;
    }
    cases.push(FmmCase::from_mask(
        "house_480",
        &house,
        n,
        n,
        0.05,
        vec![goal],
    ));

    let mut solver = FmmSolver::new();
    // `FMM_BENCH_ONCE=1`: one solve per grid and nothing else, for instruction counts under
    // `valgrind --tool=callgrind` (repeatable where wall times on a shared machine are not).
    // A value other than `1` names the one case to solve. Each measured solve follows an
    // unmeasured warm-up solve of the same case (the per-step steady state: buffers sized) and
    // runs in `measured_solve`, so `--collect-atstart=no --toggle-collect='*measured_solve*'`
    // counts only it.
    if let Ok(only) = std::env::var("FMM_BENCH_ONCE") {
        for case in cases.iter().filter(|c| only == "1" || c.name == only) {
            let t = case.traversible();
            let warm = solver.solve(
                &t,
                case.rows,
                case.cols,
                &case.goals,
                case.cell_size,
                &FmmOptions::default(),
            )?;
            std::hint::black_box(warm);
            let s = Instant::now();
            let f = measured_solve(&mut solver, case, &t)?;
            let ms = s.elapsed().as_secs_f64() * 1e3;
            println!(
                "{:<24} accepted {:>7}  {ms:.3} ms ({:.1} ns per accepted cell)",
                case.name,
                f.accepted(),
                ms * 1e6 / f.accepted() as f64
            );
        }
        return Ok(());
    }
    println!("{:<24} {:>10} {:>10}", "case", "cells", "ours ms");
    let ours = time_ours(&mut solver, &cases);
    for (case, ms) in cases.iter().zip(&ours) {
        println!(
            "{:<24} {:>10} {:>10.3}",
            case.name,
            case.rows * case.cols,
            ms
        );
    }

    // The planner's own use: stop at the agent, solve only a window.
    let t = cases.last().expect("house case").traversible();
    for (label, stop, window) in [
        ("house_480 stop_at far", Some(agent), None),
        ("house_480 stop_at 3 m", Some((goal.0 - 60, goal.1)), None),
        (
            "house_480 window 12 m",
            Some((goal.0 - 60, goal.1)),
            Some(Window {
                row0: 240,
                col0: 240,
                rows: 240,
                cols: 240,
            }),
        ),
    ] {
        let opts = FmmOptions {
            stop_at: stop,
            window,
            ..FmmOptions::default()
        };
        let ms = median_ms(21, || {
            let f = solver.solve(&t, n, n, &[goal], 0.05, &opts).expect("valid");
            std::hint::black_box(f);
        });
        println!("{label:<24} {:>10} {:>10.3}", "", ms);
    }

    // One planner step on the 480×480 house (incremental dilation warmed up), goal 3 m away.
    let grid = GridSpec::new(0.05, Point2::origin(), n, n)?;
    let centre = |r: usize, c: usize| {
        let p = grid.cell_center(Cell::new(r, c));
        (p.x, p.y)
    };
    let mut planner = Planner::new(PlannerParams::default());
    let (ax, ay) = centre(goal.0 - 60, goal.1);
    let pose = Pose2::new(ax, ay, 0.0);
    let ms = median_ms(21, || {
        planner.reset();
        let p = planner
            .plan(&house, None, &grid, pose, &[goal])
            .expect("valid");
        std::hint::black_box(p);
    });
    println!("{:<24} {:>10} {:>10.3}", "planner step 3 m", "", ms);
    let (ax, ay) = centre(agent.0, agent.1);
    let pose = Pose2::new(ax, ay, 0.0);
    let ms = median_ms(21, || {
        planner.reset();
        let p = planner
            .plan(&house, None, &grid, pose, &[goal])
            .expect("valid");
        std::hint::black_box(p);
    });
    println!("{:<24} {:>10} {:>10.3}", "planner step far", "", ms);

    // scikit-fmm on the same grids, interleaved with ours round by round so machine load
    // hits both alike; ratios are per round, then the median over rounds.
    let rounds = std::env::var("FMM_BENCH_ROUNDS")
        .ok()
        .and_then(|v| v.parse::<usize>().ok())
        .unwrap_or(5)
        .max(1);
    let tmp = std::env::temp_dir().join(format!("gamap-fmm-bench-{}", std::process::id()));
    std::fs::create_dir_all(&tmp)?;
    let mut paths = Vec::new();
    for case in &cases {
        paths.push(case.save_header(&tmp)?);
    }
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("scripts/fmm_bench.py");
    // Per case: (ours, o2, o1, o2/ours, o1/ours) of each round.
    let mut per_case = vec![Vec::new(); cases.len()];
    for _ in 0..rounds {
        let output = Command::new("python3").arg(&script).args(&paths).output();
        let output = match output {
            Ok(o) if o.status.success() => o,
            _ => {
                std::fs::remove_dir_all(&tmp)?;
                println!("scikit-fmm not importable by python3; skipping the comparison");
                return Ok(());
            }
        };
        let ours = time_ours(&mut solver, &cases);
        let sk: serde_json::Value = serde_json::from_slice(&output.stdout)?;
        for ((case, ms), rows) in cases.iter().zip(&ours).zip(&mut per_case) {
            let o2 = sk[&case.name]["order2_ms"].as_f64().unwrap_or(f64::NAN);
            let o1 = sk[&case.name]["order1_ms"].as_f64().unwrap_or(f64::NAN);
            rows.push([*ms, o2, o1, o2 / ms, o1 / ms]);
        }
    }
    std::fs::remove_dir_all(&tmp)?;
    println!("\nmedians of {rounds} interleaved rounds (ratios per round; min ratio in brackets)");
    println!(
        "{:<24} {:>10} {:>10} {:>10} {:>15} {:>15}",
        "case", "ours ms", "skfmm o2", "skfmm o1", "o2/ours", "o1/ours"
    );
    for (case, rows) in cases.iter().zip(&per_case) {
        let col = |k: usize| {
            let mut v: Vec<f64> = rows.iter().map(|r| r[k]).collect();
            v.sort_by(f64::total_cmp);
            (v[v.len() / 2], v[0])
        };
        let (r2, r2min) = col(3);
        let (r1, r1min) = col(4);
        println!(
            "{:<24} {:>10.3} {:>10.3} {:>10.3} {:>7.1}x ({:.1}x) {:>7.1}x ({:.1}x)",
            case.name,
            col(0).0,
            col(1).0,
            col(2).0,
            r2,
            r2min,
            r1,
            r1min
        );
    }
    Ok(())
}

/// One full solve of `case`, out of line so callgrind can count just it.
#[inline(never)]
fn measured_solve(
    solver: &mut FmmSolver,
    case: &FmmCase,
    t: &[bool],
) -> anyhow::Result<gamap::planning::DistanceField> {
    Ok(solver.solve(
        t,
        case.rows,
        case.cols,
        &case.goals,
        case.cell_size,
        &FmmOptions::default(),
    )?)
}

/// Median time (ms) of our full solve on each case.
fn time_ours(solver: &mut FmmSolver, cases: &[FmmCase]) -> Vec<f64> {
    cases
        .iter()
        .map(|case| {
            let t = case.traversible();
            let reps = if case.rows * case.cols > 100_000 {
                21
            } else {
                101
            };
            median_ms(reps, || {
                let f = solver
                    .solve(
                        &t,
                        case.rows,
                        case.cols,
                        &case.goals,
                        case.cell_size,
                        &FmmOptions::default(),
                    )
                    .expect("valid case");
                std::hint::black_box(f);
            })
        })
        .collect()
}
