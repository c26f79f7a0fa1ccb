//! ObjectNav episodes drawn as habitat-lab's HM3D v1 generator draws them, on any world with a
//! navmesh (the multi-storey houses, or a scene file with per-triangle instance ids).
//!
//! What is followed, from `habitat/datasets/object_nav/create/object_nav_generator.py` (the
//! copy in Ram81/pirlnav) and `pointnav_generator.py`:
//! - **Goals** (`build_goal`): candidates on a square grid over the object's axis-aligned box
//!   grown by `max_distance` = 1 m (`arange(-len, len + eps, cell)` from the grown box's edge),
//!   at the box centre's height; a candidate is kept when it is within 1 m of the box,
//!   something navigable lies under it within 2 m (`down_is_navigable`'s first test,
//!   `is_navigable(pt, 2)`), and after `snap_point` the object covers at least one pixel of the
//!   agent's view turned towards it (`compute_pixel_coverage > 0`). View points are sorted by
//!   coverage, best first; an object without any is not a goal. `down_is_navigable`'s second
//!   part (lowering the point 0.05 m at a time, up to 2 m, testing within 0.5 m) is left out:
//!   it reaches at most 0.5 m further down, and a goal's centre is never that high above a
//!   floor within 1 m of it in gamap's houses.
//! - **Episodes** (`generate_objectnav_episode`, `is_compatible_episode`): a start is a random
//!   navigable point (`sample_navigable_point`) on an island of radius ≥ 1.5 m
//!   (`ISLAND_RADIUS_LIMIT`), with a finite geodesic distance to every goal of the category
//!   (`np.inf in closest_goal_targets` rejects), the nearest within [near, far]; the ratio of
//!   that geodesic distance to the Euclidean distance from the start to the nearest goal's
//!   centre below 1.05 is kept only with probability `20 (ratio − 0.98)²`
//!   (`_ratio_sample_rate`); the heading is uniform; up to 1,000 tries per episode.
//!   There is no same-storey check (v1 has none).
//!
//! Where gamap departs, and why:
//! - The grid spacing: the function's default `cell_size` is 1.0 m, which with habitat's
//!   0.1 m success distance would leave few points to stop at; the published v1 goals carry
//!   dense view points, so gamap uses 0.1 m (its first generator's spacing). Said in the
//!   episode file's view points, which are what success is measured against.
//! - Coverage is counted in one level view (v1 sums three: looking down, level, up), at a
//!   quarter of the camera's resolution (same field of view): it decides only whether the
//!   object is seen at all.
//! - The near limit is 1.0 m (the function's default is 0.2 m; HM3D v1's episodes start about
//!   1-30 m away), the far limit 30 m as in v1.

use std::collections::BTreeMap;

use nalgebra::{Point2, Point3};

use crate::episode::{
    AgentState, Episode, EpisodeInfo, EpisodeSet, ObjectGoal, ViewPoint, goal_key,
    world_to_habitat, yaw_to_habitat_rotation,
};
use crate::error::SimError;
use crate::nav::{NavMesh, NavMeshParams};
use crate::render::{Frame, MeshRenderer, ViewRenderer};
use crate::scene::MeshScene;
use crate::scene::mesh::InstanceSource;
use gamap_task::geometry::Pose2;
use gamap_task::rng::SimRng;
use gamap_task::task::Category;
use gamap_task::task::embodiment::SimConfig;

/// The generator's settings (defaults: v1's, with the departures the module names).
#[derive(Clone, Debug, PartialEq)]
pub struct V1Params {
    /// Nearest geodesic start distance, metres.
    pub near: f64,
    /// Farthest geodesic start distance, metres.
    pub far: f64,
    /// Geodesic/Euclidean ratio under which starts are thinned out.
    pub min_ratio: f64,
    /// Smallest island radius a start may lie on, metres.
    pub island_radius: f64,
    /// Start draws per episode before the category is given up in this scene.
    pub retries: usize,
    /// View-point grid spacing, metres.
    pub view_cell: f64,
    /// Farthest view point from the object's box, metres.
    pub view_max_distance: f64,
}

impl Default for V1Params {
    fn default() -> Self {
        V1Params {
            near: 1.0,
            far: 30.0,
            min_ratio: 1.05,
            island_radius: 1.5,
            retries: 1000,
            view_cell: 0.1,
            view_max_distance: 1.0,
        }
    }
}

/// habitat's `_ratio_sample_rate`: the chance a near-straight start is kept.
pub fn ratio_sample_rate(ratio: f64) -> f64 {
    20.0 * (ratio - 0.98) * (ratio - 0.98)
}

/// An axis-aligned box `(min, max)`.
pub type Bounds = (Point3<f64>, Point3<f64>);

/// Axis-aligned bounds of every instance's triangles, by instance id.
pub fn instance_bounds(scene: &MeshScene) -> Result<BTreeMap<u16, Bounds>, SimError> {
    let InstanceSource::Triangles(ids) = &scene.instances else {
        return Err(SimError::SceneLoad(format!(
            "{}: episodes can only be drawn on scenes with per-triangle instance ids (this one has a texture-coded semantic mesh)",
            scene.name
        )));
    };
    let mut out: BTreeMap<u16, Bounds> = BTreeMap::new();
    for (tri, &id) in scene.render.triangles.iter().zip(ids) {
        if id == 0 {
            continue;
        }
        for &v in tri {
            let p = scene.render.positions[v as usize];
            let p = Point3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]));
            let e = out.entry(id).or_insert((p, p));
            e.0 = e.0.inf(&p);
            e.1 = e.1.sup(&p);
        }
    }
    Ok(out)
}

fn box_distance(lo: &Point3<f64>, hi: &Point3<f64>, p: &Point3<f64>) -> f64 {
    let d = |a: f64, b: f64, x: f64| (a - x).max(0.0).max(x - b);
    let (dx, dy, dz) = (d(lo.x, hi.x, p.x), d(lo.y, hi.y, p.y), d(lo.z, hi.z, p.z));
    (dx * dx + dy * dy + dz * dz).sqrt()
}

fn round3(p: [f64; 3]) -> [f64; 3] {
    p.map(|v| (v * 1000.0).round() / 1000.0 + 0.0)
}

fn round6(v: f64) -> f64 {
    (v * 1e6).round() / 1e6 + 0.0
}

/// Radius of each navmesh island: the farthest polygon corner from the mean of its corners
/// (what habitat's `island_radius` measures).
pub fn island_radii(navmesh: &NavMesh) -> Vec<f64> {
    let n = navmesh
        .polygons()
        .iter()
        .map(|p| p.island + 1)
        .max()
        .unwrap_or(0);
    let mut sum = vec![nalgebra::Vector3::zeros(); n];
    let mut count = vec![0usize; n];
    for p in navmesh.polygons() {
        for v in &p.vertices {
            sum[p.island] += v.coords;
            count[p.island] += 1;
        }
    }
    let centre: Vec<_> = sum
        .iter()
        .zip(&count)
        .map(|(s, &c)| s / c.max(1) as f64)
        .collect();
    let mut radius = vec![0.0f64; n];
    for p in navmesh.polygons() {
        for v in &p.vertices {
            radius[p.island] = radius[p.island].max((v.coords - centre[p.island]).norm());
        }
    }
    radius
}

/// A scene as the generator sees it: its mesh (object boxes and categories), navmesh (as the
/// simulator builds it) and a renderer (for coverage).
pub struct GenerationScene {
    /// The scene id episodes call it by.
    pub scene_id: String,
    /// The mesh and its annotations.
    pub mesh: MeshScene,
    /// Where the agent may stand and walk.
    pub navmesh: NavMesh,
    /// What the camera sees.
    pub renderer: MeshRenderer,
}

impl GenerationScene {
    /// `mesh` with the navmesh the simulator builds for `config`'s agent.
    pub fn new(scene_id: &str, mesh: MeshScene, config: &SimConfig) -> Result<Self, SimError> {
        let navmesh =
            NavMesh::build(&mesh.render, &NavMeshParams::for_agent(config)).map_err(|source| {
                SimError::NavMesh {
                    scene: scene_id.to_string(),
                    source,
                }
            })?;
        let renderer = MeshRenderer::new(&mesh);
        Ok(GenerationScene {
            scene_id: scene_id.to_string(),
            mesh,
            navmesh,
            renderer,
        })
    }
}

/// The goals of every goal category in the scene, with their view points.
pub fn scene_goals(
    scene: &GenerationScene,
    config: &SimConfig,
    params: &V1Params,
) -> Result<BTreeMap<Category, Vec<ObjectGoal>>, SimError> {
    let navmesh = &scene.navmesh;
    let bounds = instance_bounds(&scene.mesh)?;
    // A quarter of the camera's resolution, same field of view.
    let mut view = config.clone();
    view.width = (config.width / 4).max(16);
    view.height = (config.height / 4).max(12);
    let mut frame = Frame::new(view.width, view.height);
    let mut goals = BTreeMap::new();
    for category in Category::GOALS {
        let mut list = Vec::new();
        for object in scene
            .mesh
            .objects
            .iter()
            .filter(|o| o.category == Some(category))
        {
            let Some((lo, hi)) = bounds.get(&object.id) else {
                continue;
            };
            let centre = nalgebra::center(lo, hi);
            let reach = params.view_max_distance;
            // habitat's grid: `arange(-len, len + eps, cell) + centre` per axis, len = half
            // the box plus the reach (it starts at the grown box's edge).
            let (lx, ly) = ((hi.x - lo.x) / 2.0 + reach, (hi.y - lo.y) / 2.0 + reach);
            let steps = |len: f64| ((2.0 * len + 1e-5) / params.view_cell).floor() as i64;
            let (nx, ny) = (steps(lx), steps(ly));
            let mut seen: Vec<(usize, Point3<f64>)> = Vec::new();
            for i in 0..=nx {
                for j in 0..=ny {
                    let candidate = Point3::new(
                        centre.x - lx + i as f64 * params.view_cell,
                        centre.y - ly + j as f64 * params.view_cell,
                        centre.z,
                    );
                    if box_distance(lo, hi, &candidate) > reach {
                        continue;
                    }
                    // down_is_navigable: something to stand on within 2 m below or above.
                    let Some(q) = navmesh.snap(&candidate) else {
                        continue;
                    };
                    if (q.z - candidate.z).abs() > 2.0
                        || Point2::new(q.x - candidate.x, q.y - candidate.y)
                            .coords
                            .norm()
                            > 1e-2
                    {
                        continue;
                    }
                    let yaw = (centre.y - q.y).atan2(centre.x - q.x);
                    scene.renderer.render_agent_view(
                        &view,
                        &Pose2::new(q.x, q.y, yaw),
                        q.z,
                        &mut frame,
                    );
                    let coverage = frame.instance.iter().filter(|&&id| id == object.id).count();
                    if coverage > 0 {
                        seen.push((coverage, q));
                    }
                }
            }
            if seen.is_empty() {
                continue;
            }
            // Best coverage first (stable: grid order among equals).
            seen.sort_by_key(|v| std::cmp::Reverse(v.0));
            let view_points = seen
                .iter()
                .map(|(coverage, p)| {
                    let yaw = (centre.y - p.y).atan2(centre.x - p.x);
                    ViewPoint {
                        agent_state: AgentState {
                            position: round3(world_to_habitat(p)),
                            rotation: yaw_to_habitat_rotation(yaw).map(round6),
                        },
                        iou: Some(round6(*coverage as f64 / frame.instance.len() as f64)),
                    }
                })
                .collect();
            list.push(ObjectGoal {
                object_id: u64::from(object.id),
                object_category: category.name().into(),
                position: round3(world_to_habitat(&centre)),
                object_name: Some(format!("{}_{}", category.name(), object.id)),
                view_points,
            });
        }
        if !list.is_empty() {
            goals.insert(category, list);
        }
    }
    Ok(goals)
}

/// Draws `count` episodes in one scene: the target categories cycle through those present in
/// a seeded order (so a scene's episodes cover its categories evenly), each start drawn as v1
/// does. Episode ids are `<episode_prefix>-<k>`.
pub fn draw_episodes(
    scene: &GenerationScene,
    goals: &BTreeMap<Category, Vec<ObjectGoal>>,
    count: usize,
    seed: u64,
    episode_prefix: &str,
    params: &V1Params,
) -> EpisodeSet {
    let mut set = EpisodeSet::default();
    let navmesh = &scene.navmesh;
    if goals.is_empty() {
        return set;
    }
    let radii = island_radii(navmesh);
    let scene_id = scene.scene_id.clone();
    let mut rng = SimRng::stream(seed, &format!("v1-episodes/{scene_id}"));
    let mut categories: Vec<Category> = goals.keys().copied().collect();
    rng.shuffle(&mut categories);
    // Per category, each goal's view points in the world frame.
    let targets: BTreeMap<Category, Vec<Vec<Point3<f64>>>> = goals
        .iter()
        .map(|(c, list)| {
            let per_goal = list
                .iter()
                .map(|g| {
                    g.view_points
                        .iter()
                        .map(|v| crate::episode::habitat_to_world(v.agent_state.position))
                        .collect()
                })
                .collect();
            (*c, per_goal)
        })
        .collect();
    let mut k = 0;
    while set.episodes.len() < count && !categories.is_empty() {
        let category = categories[k % categories.len()];
        k += 1;
        let mut found = None;
        for _ in 0..params.retries {
            let Some(start) = navmesh.sample_navigable(&mut rng) else {
                break;
            };
            let Some(island) = navmesh.island_at(&start) else {
                continue;
            };
            if radii.get(island).copied().unwrap_or(0.0) < params.island_radius {
                continue;
            }
            // Every goal must be reachable; the nearest decides the distances.
            let mut nearest: Option<(f64, usize)> = None;
            let mut unreachable = false;
            for (g, points) in targets[&category].iter().enumerate() {
                match navmesh.geodesic_distance(&start, points) {
                    Some(d) => {
                        if nearest.is_none_or(|(best, _)| d < best) {
                            nearest = Some((d, g));
                        }
                    }
                    None => {
                        unreachable = true;
                        break;
                    }
                }
            }
            let Some((d0, g)) = nearest.filter(|_| !unreachable) else {
                continue;
            };
            if !(params.near..=params.far).contains(&d0) {
                continue;
            }
            let goal = &goals[&category][g];
            let euclid = (crate::episode::habitat_to_world(goal.position) - start).norm();
            let ratio = d0 / euclid.max(1e-9);
            if ratio < params.min_ratio && rng.unit() > ratio_sample_rate(ratio) {
                continue;
            }
            found = Some((start, d0, euclid, goal.object_id));
            break;
        }
        let Some((start, d0, euclid, closest)) = found else {
            // No start in `retries` draws: this category has no episodes in this scene.
            categories.retain(|c| *c != category);
            continue;
        };
        let yaw = rng.range(-std::f64::consts::PI, std::f64::consts::PI);
        set.episodes.push(Episode {
            episode_id: format!("{episode_prefix}-{}", set.episodes.len()),
            scene_id: scene_id.clone(),
            start_position: round3(world_to_habitat(&start)),
            start_rotation: yaw_to_habitat_rotation(yaw).map(round6),
            object_category: category.name().into(),
            info: EpisodeInfo {
                geodesic_distance: (d0 * 1000.0).round() / 1000.0,
                euclidean_distance: (euclid * 1000.0).round() / 1000.0,
                closest_goal_object_id: Some(closest),
            },
        });
    }
    for e in &set.episodes {
        let category: Category = e.object_category.parse().expect("generated from Category");
        set.goals_by_category
            .entry(goal_key(&scene_id, category.name()))
            .or_insert_with(|| goals[&category].clone());
    }
    set
}

/// A committed split of multi-storey houses: which houses, how many episodes in each.
#[derive(Clone, Debug, PartialEq)]
pub struct StoreyedSplitSpec {
    /// Split name.
    pub name: String,
    /// House seeds, in order.
    pub house_seeds: Vec<u64>,
    /// Episodes drawn per house.
    pub episodes_per_house: usize,
    /// Seed of the episode draws.
    pub seed: u64,
}

/// Houses of the HM3D-like evaluation splits (`hm3d-like-val`; `-val-mini` is inside it).
pub const HM3D_LIKE_VAL_HOUSES: std::ops::Range<u64> = 20_000..20_100;
/// Houses of `hm3d-like-calib`.
pub const HM3D_LIKE_CALIB_HOUSES: std::ops::Range<u64> = 21_000..21_030;

impl StoreyedSplitSpec {
    /// `hm3d-like-val`: 1,000 episodes over 100 houses, 10 per house (HM3D v1 val has 2,000
    /// over 20 scenes; more houses and fewer episodes each resolve a 5-point SR difference
    /// with less dependence on any one house).
    pub fn val() -> Self {
        Self {
            name: "hm3d-like-val".into(),
            house_seeds: HM3D_LIKE_VAL_HOUSES.collect(),
            episodes_per_house: 10,
            seed: 2026,
        }
    }

    /// `hm3d-like-val-mini`: the first 3 episodes of the first 10 `hm3d-like-val` houses.
    pub fn val_mini() -> Self {
        Self {
            name: "hm3d-like-val-mini".into(),
            house_seeds: HM3D_LIKE_VAL_HOUSES.take(10).collect(),
            episodes_per_house: 3,
            seed: 2026,
        }
    }

    /// `hm3d-like-calib`: 60 episodes over 30 houses for tuning (never on val).
    pub fn calib() -> Self {
        Self {
            name: "hm3d-like-calib".into(),
            house_seeds: HM3D_LIKE_CALIB_HOUSES.collect(),
            episodes_per_house: 2,
            seed: 2027,
        }
    }

    /// The spec of a committed split by name.
    pub fn named(name: &str) -> Option<Self> {
        match name {
            "hm3d-like-val" => Some(Self::val()),
            "hm3d-like-val-mini" => Some(Self::val_mini()),
            "hm3d-like-calib" => Some(Self::calib()),
            _ => None,
        }
    }
}

/// Whether a multi-storey house seed belongs to an evaluation or calibration split (training
/// data must come from other seeds).
pub fn is_hm3d_like_eval_house(seed: u64) -> bool {
    HM3D_LIKE_VAL_HOUSES.contains(&seed) || HM3D_LIKE_CALIB_HOUSES.contains(&seed)
}

/// A multi-storey house as the generator sees it: the render mesh is the one the simulator
/// uses (so the navmesh is the same); its textures are baked coarsely, since only instance ids
/// are looked at.
pub fn storeyed_scene_for_episodes(
    seed: u64,
    config: &SimConfig,
) -> Result<GenerationScene, SimError> {
    let house = crate::house::storeyed::generate_storeyed_house(seed);
    let coarse = crate::render::BakeParams {
        texel_m: 0.25,
        page_size: 1024,
        ..crate::render::BakeParams::default()
    };
    GenerationScene::new(&house.scene_id(), house.mesh_scene(&coarse), config)
}

/// Generates a split of multi-storey houses (houses in parallel, merged in seed order).
pub fn generate_storeyed_split(spec: &StoreyedSplitSpec) -> Result<EpisodeSet, SimError> {
    use rayon::prelude::*;
    let config = SimConfig::default();
    let params = V1Params::default();
    let parts: Vec<Result<EpisodeSet, SimError>> = spec
        .house_seeds
        .par_iter()
        .map(|&seed| {
            let scene = storeyed_scene_for_episodes(seed, &config)?;
            let goals = scene_goals(&scene, &config, &params)?;
            Ok(draw_episodes(
                &scene,
                &goals,
                spec.episodes_per_house,
                spec.seed ^ seed.rotate_left(32),
                &format!("s{seed}"),
                &params,
            ))
        })
        .collect();
    let mut set = EpisodeSet::default();
    for part in parts {
        let part = part?;
        set.episodes.extend(part.episodes);
        set.goals_by_category.extend(part.goals_by_category);
    }
    Ok(set)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn near_straight_starts_are_kept_at_habitats_rate() {
        // 20 (r − 0.98)², by hand: 0.008 at 1.0, 0.288 at 1.1, 0 at 0.98.
        assert!((ratio_sample_rate(1.0) - 0.008).abs() < 1e-12);
        assert!((ratio_sample_rate(1.1) - 0.288).abs() < 1e-12);
        assert_eq!(ratio_sample_rate(0.98), 0.0);
        let p = V1Params::default();
        assert_eq!(
            (p.near, p.far, p.min_ratio, p.island_radius),
            (1.0, 30.0, 1.05, 1.5)
        );
    }
}
