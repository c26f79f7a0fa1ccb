//! Statistics of a split's scenes and episodes, measured the way HM3D reports its scenes
//! (`scale_comparison/metrics.py` in facebookresearch/habitat-matterport3d-dataset) and its
//! ObjectNav v1 episodes, so a benchmark can be set beside HM3D's figures.
//!
//! Per scene, from the mesh, its annotations and navmeshes alone (no generator ground truth):
//! - **rooms**: the distinct regions the objects are annotated with (HM3D's semantic regions;
//!   a generated house's floors and ceilings carry their room, so every room counts);
//! - **storeys**: `get_floor_navigable_extents`: 20,000 random navigable points (of the main
//!   island), heights rounded to 0.1 m, clustered by DBSCAN (eps 0.2 m, 500 points per core
//!   sample);
//! - **navigable area**: `compute_navigable_area` measures habitat's navmesh for HM3D's robot
//!   (radius 0.1 m, height 1.5 m). Here only the scene's main island counts (the one the
//!   episodes start on): a generated house's roof and furniture tops face up and are walkable
//!   islands, where a scan's single-sided ceilings are not;
//! - **navigation complexity**: `compute_navigation_complexity`: the largest geodesic /
//!   Euclidean ratio over random pairs on one floor (|Δh| ≤ 0.5 m), disconnected pairs skipped
//!   (2,000 first points × up to 10 partners here; HM3D draws 20,000);
//! - **clutter**: `compute_scene_clutter`: mesh area within 0.5 m of the navmesh over the
//!   navigable area, a triangle counting when its nearest corner or centroid is that close
//!   (to the main island: the area is the main island's);
//!   The generated houses' triangles are large (a wall is two), so each is first cut into
//!   pieces of at most 0.2 m, as a scan's mesh is; a piece must also face the navmesh point
//!   (a scan has no inward faces). Faces hidden between two solids that face the room, as the
//!   top of a ceiling slab under the next floor, still count: the figure runs high.
//!
//! Per episode: geodesic start distance, whether the start and the nearest goal's first view
//! point lie on different storeys (by the storey clusters), goal instances per episode.

use std::collections::BTreeMap;

use nalgebra::Point3;
use serde::Serialize;

use crate::episode::{EpisodeSet, habitat_to_world};
use crate::nav::{NavMesh, NavMeshParams};
use crate::scene::MeshScene;
use gamap_task::rng::SimRng;

/// One scene's figures.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct SceneStats {
    /// Scene id.
    pub scene_id: String,
    /// Storeys found by clustering navigable heights.
    pub storeys: usize,
    /// Mean height of each storey's navigable points, bottom first.
    pub storey_heights: Vec<f64>,
    /// Rooms: distinct annotated regions of the scene's objects (HM3D's semantic regions).
    pub rooms: usize,
    /// Main-island navmesh area for HM3D's robot (radius 0.1 m, height 1.5 m), m².
    pub navigable_area: f64,
    /// Main-island navmesh area for the ObjectNav agent (radius 0.18 m, height 0.88 m), m².
    pub navigable_area_agent: f64,
    /// Largest geodesic / Euclidean ratio between same-floor point pairs.
    pub navigation_complexity: f64,
    /// Mesh area near the navmesh per navigable area.
    pub clutter: f64,
}

/// The storey clusters of navigable heights (HM3D's `get_floor_navigable_extents`).
/// Points are drawn on the main island only (see the module's note on roofs).
pub fn storey_heights(navmesh: &NavMesh, starts: &[Point3<f64>], seed: u64) -> Vec<f64> {
    let (main, _) = main_island_area(navmesh, starts);
    let mut rng = SimRng::stream(seed, "split-stats/storeys");
    let mut ys: Vec<f64> = Vec::with_capacity(20_000);
    for _ in 0..200_000 {
        if ys.len() == 20_000 {
            break;
        }
        let Some(p) = navmesh.sample_navigable(&mut rng) else {
            break;
        };
        if navmesh.island_at(&p) == Some(main) {
            ys.push((p.z * 10.0).round() / 10.0);
        }
    }
    ys.sort_by(f64::total_cmp);
    dbscan_1d(&ys, 0.2 + 1e-9, 500)
}

/// One-dimensional DBSCAN on sorted values: the mean of each cluster's core points.
fn dbscan_1d(sorted: &[f64], eps: f64, min_samples: usize) -> Vec<f64> {
    let n = sorted.len();
    // Neighbours within eps (the point itself included), by two moving bounds.
    let mut core = vec![false; n];
    let (mut lo, mut hi) = (0usize, 0usize);
    for i in 0..n {
        while sorted[i] - sorted[lo] > eps {
            lo += 1;
        }
        while hi < n && sorted[hi] - sorted[i] <= eps {
            hi += 1;
        }
        core[i] = hi - lo >= min_samples;
    }
    // Core points closer than eps chain into one cluster.
    let mut clusters: Vec<(f64, usize)> = Vec::new();
    let mut last: Option<f64> = None;
    for i in (0..n).filter(|&i| core[i]) {
        match last {
            Some(prev) if sorted[i] - prev <= eps => {
                let c = clusters.last_mut().expect("a cluster is open");
                c.0 += sorted[i];
                c.1 += 1;
            }
            _ => clusters.push((sorted[i], 1)),
        }
        last = Some(sorted[i]);
    }
    clusters.iter().map(|(s, k)| s / *k as f64).collect()
}

/// The scene's main island and its area: the island most of `starts` (the episodes' start
/// points) lie on, or the largest without starts. A generated house's roof can be larger
/// than its eroded interior, so size alone would pick it.
fn main_island_area(navmesh: &NavMesh, starts: &[Point3<f64>]) -> (usize, f64) {
    let mut area: BTreeMap<usize, f64> = BTreeMap::new();
    for p in navmesh.polygons() {
        *area.entry(p.island).or_default() += p.area;
    }
    let mut votes: BTreeMap<usize, usize> = BTreeMap::new();
    for s in starts {
        if let Some(i) = navmesh.island_at(s) {
            *votes.entry(i).or_default() += 1;
        }
    }
    match votes
        .into_iter()
        .max_by_key(|v| (v.1, std::cmp::Reverse(v.0)))
    {
        Some((i, _)) => (i, area.get(&i).copied().unwrap_or(0.0)),
        None => area
            .into_iter()
            .max_by(|a, b| a.1.total_cmp(&b.1))
            .unwrap_or((0, 0.0)),
    }
}

/// HM3D's navigation complexity on `navmesh` (`pairs` first points, 10 partners each).
pub fn navigation_complexity(navmesh: &NavMesh, pairs: usize, seed: u64) -> f64 {
    let mut rng = SimRng::stream(seed, "split-stats/complexity");
    let mut best: f64 = 0.0;
    for _ in 0..pairs {
        let Some(a) = navmesh.sample_navigable(&mut rng) else {
            return 0.0;
        };
        for _ in 0..10 {
            let Some(b) = navmesh.sample_navigable(&mut rng) else {
                continue;
            };
            if (a.z - b.z).abs() > 0.5 {
                continue;
            }
            if let Some(d) = navmesh.geodesic_distance(&a, &[b]) {
                best = best.max(d / ((b - a).norm() + 1e-10));
            }
        }
    }
    best
}

/// HM3D's scene clutter: mesh area whose pieces come within 0.5 m of the navmesh's island
/// `main`, per navigable area (`navigable_area`, that island's m²).
pub fn clutter(scene: &MeshScene, navmesh: &NavMesh, main: usize, navigable_area: f64) -> f64 {
    const PIECE: f64 = 0.2;
    const NEAR: f64 = 0.5;
    // A piece counts when a corner or its centroid is within 0.5 m of the navmesh and it faces
    // that navmesh point: a scan has only surfaces seen from the rooms, while a generated
    // house's solids also have faces turned inwards (a floor slab's underside).
    let near = |p: &Point3<f64>, normal: &nalgebra::Vector3<f64>| {
        navmesh.nearest_within(p, NEAR as f32).is_some_and(|q| {
            (q - p).norm() < NEAR
                && (q - p).dot(normal) >= -1e-3
                && navmesh.island_at(&q) == Some(main)
        })
    };
    let mut area = 0.0;
    for tri in &scene.render.triangles {
        let [a, b, c] = tri.map(|i| {
            let p = scene.render.positions[i as usize];
            Point3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]))
        });
        let longest = (b - a).norm().max((c - b).norm()).max((a - c).norm());
        let n = ((longest / PIECE).ceil() as usize).clamp(1, 200);
        // Barycentric grid of n² pieces; each piece is tested at its corners and centroid.
        let at = |i: usize, j: usize| {
            a + (b - a) * (i as f64 / n as f64) + (c - a) * (j as f64 / n as f64)
        };
        let cross = (b - a).cross(&(c - a));
        let piece_area = cross.norm() / 2.0 / (n * n) as f64;
        let normal = cross.normalize();
        for j in 0..n {
            for i in 0..n - j {
                let mut pieces = vec![[at(i, j), at(i + 1, j), at(i, j + 1)]];
                if i + j + 1 < n {
                    pieces.push([at(i + 1, j), at(i + 1, j + 1), at(i, j + 1)]);
                }
                for [p, q, r] in pieces {
                    let centroid = Point3::from((p.coords + q.coords + r.coords) / 3.0);
                    if [p, q, r, centroid].iter().any(|x| near(x, &normal)) {
                        area += piece_area;
                    }
                }
            }
        }
    }
    area / (navigable_area + 1e-10)
}

/// Every figure of one scene; `starts` are its episodes' start points (they pick the main
/// island).
pub fn scene_stats(
    scene_id: &str,
    scene: &MeshScene,
    starts: &[Point3<f64>],
    seed: u64,
) -> Result<SceneStats, crate::nav::NavMeshError> {
    let robot = NavMesh::build(
        &scene.render,
        &NavMeshParams {
            agent_radius: 0.1,
            agent_height: 1.5,
            ..NavMeshParams::default()
        },
    )?;
    let agent = NavMesh::build(&scene.render, &NavMeshParams::default())?;
    let (main, navigable_area) = main_island_area(&robot, starts);
    let (_, navigable_area_agent) = main_island_area(&agent, starts);
    let heights = storey_heights(&robot, starts, seed);
    Ok(SceneStats {
        scene_id: scene_id.to_string(),
        storeys: heights.len(),
        storey_heights: heights,
        rooms: scene
            .objects
            .iter()
            .filter(|o| o.region >= 0)
            .map(|o| o.region)
            .collect::<std::collections::BTreeSet<_>>()
            .len(),
        navigable_area,
        navigable_area_agent,
        navigation_complexity: navigation_complexity(&robot, 2000, seed),
        clutter: clutter(scene, &robot, main, navigable_area),
    })
}

/// The episode figures of a split: per episode, its geodesic distance, whether its goal is on
/// another storey than its start (by `storeys`, each scene's storey heights), and its goals.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct EpisodeStats {
    /// Episode id.
    pub episode_id: String,
    /// Geodesic start distance, metres.
    pub geodesic_distance: f64,
    /// Whether the nearest goal's first view point is on another storey than the start.
    pub cross_storey: bool,
    /// Goal instances of the episode's category.
    pub goal_instances: usize,
}

/// The storey of height `z` among `heights` (the nearest cluster).
pub fn storey_of(heights: &[f64], z: f64) -> usize {
    heights
        .iter()
        .enumerate()
        .min_by(|a, b| (a.1 - z).abs().total_cmp(&(b.1 - z).abs()))
        .map_or(0, |(i, _)| i)
}

/// Per-episode figures, given each scene's storey heights.
pub fn episode_stats(set: &EpisodeSet, storeys: &BTreeMap<String, Vec<f64>>) -> Vec<EpisodeStats> {
    set.episodes
        .iter()
        .map(|e| {
            let goals = set.goals(e);
            let heights = storeys.get(&e.scene_id).map_or(&[][..], Vec::as_slice);
            let start = habitat_to_world(e.start_position);
            let goal_z = goals
                .iter()
                .find(|g| Some(g.object_id) == e.info.closest_goal_object_id)
                .and_then(|g| g.view_points.first())
                .map(|v| habitat_to_world(v.agent_state.position).z);
            EpisodeStats {
                episode_id: e.episode_id.clone(),
                geodesic_distance: e.info.geodesic_distance,
                cross_storey: goal_z
                    .is_some_and(|z| storey_of(heights, z) != storey_of(heights, start.z)),
                goal_instances: goals.len(),
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dbscan_finds_dense_height_bands_and_drops_sparse_ones() {
        // 1,000 points at 0.0 ± 0.1, 800 at 2.8, 100 scattered at 1.4 (a staircase).
        let mut v: Vec<f64> = (0..1000).map(|i| [-0.1, 0.0, 0.1][i % 3]).collect();
        v.extend((0..800).map(|i| [2.8, 2.9][i % 2]));
        v.extend((0..100).map(|i| 0.6 + 0.1 * (i % 16) as f64));
        v.sort_by(f64::total_cmp);
        let c = dbscan_1d(&v, 0.2 + 1e-9, 500);
        assert_eq!(c.len(), 2, "{c:?}");
        assert!(c[0].abs() < 0.05 && (c[1] - 2.85).abs() < 0.05, "{c:?}");
        assert_eq!(storey_of(&c, 1.3), 0);
        assert_eq!(storey_of(&c, 1.5), 1);
    }
}
