//! MOVE_FORWARD on a navmesh, step for step as habitat-sim: every step of the reference
//! trajectories in `tests/fixtures/habitat-step/` (written by `scripts/habitat-step/`, a C++
//! harness built on each era's own Detour: erikwijmans/recastnavigation 8eef00b for habitat-sim
//! 2021 – February 2026, upstream Recast 1.6.0 for habitat-sim since) is replayed through
//! `NavMesh::try_step` on the navmesh gamap builds from the same triangles.

use std::path::PathBuf;

use nalgebra::Point3;

use gamap::sim::nav::{NavMesh, NavMeshParams};
use gamap::task::embodiment::ForwardStepRule;

use crate::support::step_scenes::step_scenes;

/// How far a replayed step may end from the reference's, metres.
const TOLERANCE_M: f64 = 1e-4;

fn fixture(scene: &str, rule: ForwardStepRule) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/habitat-step")
        .join(format!("{scene}.{}.f32", rule.name()))
}

/// The reference steps: (from, requested end, result), world frame.
fn reference(scene: &str, rule: ForwardStepRule) -> Vec<[Point3<f64>; 3]> {
    let path = fixture(scene, rule);
    let bytes = std::fs::read(&path).unwrap_or_else(|e| {
        panic!(
            "{}: {e}; regenerate with scripts/habitat-step/run.sh",
            path.display()
        )
    });
    assert_eq!(bytes.len() % 36, 0, "{}: not whole records", path.display());
    let floats: Vec<f32> = bytes
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .collect();
    // Recast's frame (x, y up, z) is gamap's (x, -z, y).
    let world = |p: &[f32]| Point3::new(f64::from(p[0]), -f64::from(p[2]), f64::from(p[1]));
    floats
        .chunks_exact(9)
        .map(|r| [world(&r[0..3]), world(&r[3..6]), world(&r[6..9])])
        .collect()
}

/// Replays one rule over every scene: (steps, steps that differ, steps the reference blocks or
/// cuts), with the first few differences described.
fn replay(rule: ForwardStepRule) -> (usize, Vec<String>, usize) {
    let (mut steps, mut differ, mut stopped) = (0, Vec::new(), 0);
    for (name, mesh) in step_scenes() {
        let navmesh = NavMesh::build(&mesh, &NavMeshParams::default()).unwrap();
        for (k, [from, to, expected]) in reference(name, rule).into_iter().enumerate() {
            steps += 1;
            stopped += usize::from((expected.xy() - to.xy()).norm() > 1e-3);
            let got = navmesh.try_step(&from, &to, rule);
            if (got - expected).norm() > TOLERANCE_M {
                differ.push(format!(
                    "{name} step {k}: from {from:?} to {to:?}: habitat {expected:?}, gamap {got:?}"
                ));
            }
        }
    }
    (steps, differ, stopped)
}

fn assert_replays(rule: ForwardStepRule) {
    let (steps, differ, stopped) = replay(rule);
    eprintln!(
        "{}: {steps} steps, {stopped} stopped or cut by a wall, {} differ",
        rule.name(),
        differ.len()
    );
    assert!(steps >= 10_000, "only {steps} reference steps");
    // The walks meet walls: a replay of free space alone would prove little.
    assert!(
        stopped * 20 > steps,
        "only {stopped} of {steps} steps were stopped by a wall"
    );
    assert!(
        differ.is_empty(),
        "{} of {steps} steps differ from habitat's {}:\n{}",
        differ.len(),
        rule.name(),
        differ[..differ.len().min(10)].join("\n")
    );
}

#[test]
fn forward_steps_replay_habitats_fork_era_rule() {
    assert_replays(ForwardStepRule::Fork2021);
}

#[test]
fn forward_steps_replay_habitats_2026_rule() {
    assert_replays(ForwardStepRule::Habitat2026);
}

#[test]
fn the_two_rules_differ_where_a_move_meets_a_wall_at_a_slant() {
    // The reference walks of one rule, replayed with the other: they part on some steps, so
    // each test above can tell the rules apart.
    let (steps, differ, _) = {
        let mut steps = 0;
        let mut differ = 0;
        for (name, mesh) in step_scenes() {
            let navmesh = NavMesh::build(&mesh, &NavMeshParams::default()).unwrap();
            for [from, to, expected] in reference(name, ForwardStepRule::Fork2021) {
                steps += 1;
                let other = navmesh.try_step(&from, &to, ForwardStepRule::Habitat2026);
                differ += usize::from((other - expected).norm() > TOLERANCE_M);
            }
        }
        (steps, differ, ())
    };
    eprintln!(
        "fork-2021 walks replayed with habitat-2026's rule: {differ} of {steps} steps differ"
    );
    assert!(differ > 0 && differ < steps / 4, "{differ} of {steps}");
}

#[test]
fn the_harness_reads_back_exactly_the_floats_the_navmesh_is_built_from() {
    use crate::support::step_scenes::recast_obj;
    for (name, mesh) in step_scenes() {
        let obj = recast_obj(&mesh);
        let verts: Vec<[f32; 3]> = obj
            .lines()
            .filter_map(|l| l.strip_prefix("v "))
            .map(|l| {
                let v: Vec<f32> = l.split(' ').map(|x| x.parse().unwrap()).collect();
                [v[0], v[1], v[2]]
            })
            .collect();
        let faces = obj.lines().filter(|l| l.starts_with("f ")).count();
        assert_eq!(faces, mesh.triangles.len(), "{name}");
        assert_eq!(verts.len(), mesh.positions.len(), "{name}");
        for (v, p) in verts.iter().zip(&mesh.positions) {
            // NavMesh::build's frame turn, to the bit.
            assert_eq!(
                v.map(f32::to_bits),
                [p[0], p[2], -p[1]].map(f32::to_bits),
                "{name}"
            );
        }
    }
}
