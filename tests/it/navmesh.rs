//! The Recast navmesh of exported houses against the built-in navigability of the same houses:
//! navigable area (IoU) and every val-mini episode's geodesic start distance.
//!
//! Two navmesh settings are compared, each with the grid of the same clearance. Recast erodes
//! by whole cells after a conservative voxelisation, so habitat's agent (radius 0.18 m,
//! 4 cells) keeps about 0.22 m from walls (REFERENCE.md's measurement), and 3 cells (radius
//! 0.15 m) keep about the built-in agent's 0.18 m.

use nalgebra::{Point2, Point3};

use gamap::sim::episode::{habitat_to_world, load_split};
use gamap::sim::house::generate_house;
use gamap::sim::nav::navmesh::{NavMesh, NavMeshParams};
use gamap::sim::nav::{NavGrid, NavParams};
use gamap::sim::render::{BakeParams, bake_scene};

/// IoU of the navmesh's start island with the grid's navigable cells, at cell centres.
fn iou(nav: &NavMesh, grid: &NavGrid, start: &Point3<f64>) -> f64 {
    let island = nav.island_at(start).expect("the start is on the navmesh");
    let (mut both, mut either) = (0usize, 0usize);
    for row in 0..grid.rows() {
        for col in 0..grid.cols() {
            let c = grid.cell_center(row, col);
            let on_grid = grid.navigable_cells()[row * grid.cols() + col];
            let p = Point3::new(c.x, c.y, 0.0);
            let on_mesh = nav.is_navigable(&p) && nav.island_at(&p) == Some(island);
            both += usize::from(on_grid && on_mesh);
            either += usize::from(on_grid || on_mesh);
        }
    }
    both as f64 / either as f64
}

#[test]
fn the_navmesh_of_exported_houses_matches_the_built_in_navigability() {
    let set = load_split("val-mini").unwrap();
    let coarse = BakeParams {
        texel_m: 0.1,
        ..BakeParams::default()
    };
    let habitat = NavMeshParams::default();
    let builtin_agent = NavMeshParams {
        agent_radius: 0.15,
        ..NavMeshParams::default()
    };
    let (mut worst_iou, mut within, mut episodes, mut worst_excess) = ([1.0f64; 2], 0, 0, 0.0f64);
    let mut seeds: Vec<u64> = set
        .episodes
        .iter()
        .filter_map(|e| gamap::sim::episode::house_seed(&e.scene_id))
        .collect();
    seeds.dedup();
    for seed in seeds {
        let house = generate_house(seed);
        let mesh = bake_scene(&house.scene, "h", &coarse);
        let scene_id = format!("gamap/house-{seed}");
        let first = set
            .episodes
            .iter()
            .find(|e| e.scene_id == scene_id)
            .unwrap();
        let start = habitat_to_world(first.start_position);
        let mut ious = Vec::new();
        for (params, radius) in [(&habitat, 0.22), (&builtin_agent, 0.18)] {
            let nav = NavMesh::build(&mesh.render, params).unwrap();
            let grid = NavGrid::build(
                &house.scene,
                NavParams {
                    agent_radius: radius,
                    ..NavParams::default()
                },
            );
            ious.push(iou(&nav, &grid, &start));
        }
        worst_iou = [worst_iou[0].min(ious[0]), worst_iou[1].min(ious[1])];
        // Geodesics with the built-in agent's clearance against the committed episodes.
        let nav = NavMesh::build(&mesh.render, &builtin_agent).unwrap();
        for e in set.episodes.iter().filter(|e| e.scene_id == scene_id) {
            // View points off the navmesh would be snapped to the nearest polygon, possibly
            // across a wall; habitat's own view points lie on its navmesh.
            let targets: Vec<Point3<f64>> = set
                .goals(e)
                .iter()
                .flat_map(|g| &g.view_points)
                .map(|v| habitat_to_world(v.agent_state.position))
                .filter(|p| {
                    nav.snap(p)
                        .is_some_and(|q| Point2::new(q.x - p.x, q.y - p.y).coords.norm() < 0.02)
                })
                .collect();
            let start = habitat_to_world(e.start_position);
            let d = nav
                .geodesic_distance(&start, &targets)
                .unwrap_or_else(|| panic!("episode {}: no navmesh path", e.episode_id));
            let want = e.info.geodesic_distance;
            let excess = ((d - want).abs() - 0.05).max(0.0) / want;
            within += usize::from(excess <= 0.02);
            worst_excess = worst_excess.max(excess);
            episodes += 1;
            eprintln!("{}: navmesh {d:.3} m, built-in {want:.3} m", e.episode_id);
        }
        eprintln!(
            "house {seed}: IoU {:.3} (habitat's navmesh, 0.22 m grid), {:.3} (3-cell erosion, 0.18 m grid)",
            ious[0], ious[1]
        );
    }
    eprintln!(
        "{within} of {episodes} geodesics within 2 % + 5 cm of the built-in; worst excess over 5 cm {:.1} % of the distance",
        100.0 * worst_excess
    );
    // The bound, for the navmesh of the built-in agent's clearance; habitat's
    // settings against the 0.22 m grid come within a point of it (0.949 at worst here).
    assert!(
        worst_iou[1] >= 0.95,
        "navigable-area IoU {:.3}",
        worst_iou[1]
    );
    assert!(
        worst_iou[0] >= 0.94,
        "navigable-area IoU (habitat) {:.3}",
        worst_iou[0]
    );
    // Recast simplifies contours by up to 1.3 cells (6.5 cm) and so cuts corners: a path
    // around one obstacle can be ~15 cm shorter than the built-in polyline (1000-2: 1.59 m
    // against 1.74 m, 5.5 % over the 5 cm allowance).
    assert!(
        within * 10 >= episodes * 9,
        "{within} of {episodes} within 2 % + 5 cm"
    );
    assert!(worst_excess <= 0.06, "worst excess {worst_excess:.3}");
}
