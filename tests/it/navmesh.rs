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

#[test]
fn random_navmesh_points_are_area_weighted_and_lie_on_the_surface_above_flat_floors() {
    use gamap::rng::SimRng;
    // Two rooms on one floor, 4 × 4 m and 8 × 4 m, apart: area-weighted sampling puts a third
    // of the points in the first.
    let mut mesh = gamap::sim::scene::mesh::TriangleMesh {
        positions: vec![],
        uvs: vec![],
        triangles: vec![],
        triangle_materials: vec![],
        materials: vec![gamap::sim::scene::mesh::FlatMaterial::default()],
        textures: vec![],
    };
    for (x0, x1) in [(0.0f32, 4.0f32), (6.0, 14.0)] {
        let base = mesh.positions.len() as u32;
        mesh.positions.extend([
            [x0, 0.0, 0.0],
            [x1, 0.0, 0.0],
            [x1, 4.0, 0.0],
            [x0, 4.0, 0.0],
        ]);
        mesh.triangles
            .extend([[base, base + 1, base + 2], [base, base + 2, base + 3]]);
    }
    mesh.uvs = vec![[0.0, 0.0]; mesh.positions.len()];
    mesh.triangle_materials = vec![0; mesh.triangles.len()];
    let nav = NavMesh::build(&mesh, &NavMeshParams::default()).unwrap();
    let mut rng = SimRng::new(11);
    let points: Vec<Point3<f64>> = (0..3000)
        .map(|_| nav.sample_navigable(&mut rng).unwrap())
        .collect();
    assert!(points.iter().all(|p| nav.is_navigable(p)));
    let first = points.iter().filter(|p| p.x < 5.0).count() as f64 / 3000.0;
    // The eroded rooms are (4 − 2r) × (4 − 2r) and (8 − 2r) × (4 − 2r), r ≈ 0.22 m.
    let (a, b) = ((4.0 - 0.44) * (4.0 - 0.44), (8.0 - 0.44) * (4.0 - 0.44));
    let expected = a / (a + b);
    assert!(
        (first - expected).abs() < 0.03,
        "{first:.3} against {expected:.3}"
    );

    // Over the exported houses' flat floors (z = 0), the surface an agent stands on lies on
    // Recast's 0.2 m height grid: above the floor by at most a cell.
    let mut heights = Vec::new();
    for seed in [1004, 1008] {
        let mesh = bake_scene(
            &generate_house(seed).scene,
            "h",
            &BakeParams {
                texel_m: 0.5,
                page_size: 64,
                ..BakeParams::default()
            },
        );
        let nav = NavMesh::build(&mesh.render, &NavMeshParams::default()).unwrap();
        let mut rng = SimRng::new(seed);
        // Furniture tops and the roof are navmesh islands too (habitat's navmesh would have
        // them): the floor's points are those below half a metre.
        heights.extend(
            (0..500)
                .filter_map(|_| nav.sample_navigable(&mut rng))
                .map(|p| p.z)
                .filter(|z| *z < 0.5),
        );
    }
    let (lo, hi) = heights
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), z| {
            (l.min(*z), h.max(*z))
        });
    eprintln!("navmesh surface over flat floors: {lo:.3} to {hi:.3} m above the floor");
    assert!(heights.len() > 200, "{} floor points", heights.len());
    assert!(lo > 0.0 && hi <= 0.2 + 1e-3, "{lo:.3} to {hi:.3} m");
}
