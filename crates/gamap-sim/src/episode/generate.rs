//! Deterministic ObjectNav episode generation on built-in houses, and the committed splits.

use std::collections::BTreeMap;

use nalgebra::{Point2, Point3};
use rayon::prelude::*;

use crate::episode::{
    AgentState, Episode, EpisodeInfo, EpisodeSet, ObjectGoal, ViewPoint, goal_key, house_scene_id,
    world_to_habitat, yaw_to_habitat_rotation,
};
use crate::house::{House, generate_house};
use crate::nav::{NavGrid, NavParams, ViewPointParams, view_points};
use crate::scene::{InstanceId, Scene};
use gamap_task::rng::SimRng;
use gamap_task::task::Category;

/// Geodesic start distances allowed for an episode, metres (HM3D's episodes span about 1–30 m).
pub const START_DISTANCE_RANGE: (f64, f64) = (1.0, 30.0);

/// A named split: which houses and how many episodes in each.
#[derive(Clone, Debug)]
pub struct SplitSpec {
    /// Split name.
    pub name: String,
    /// House seeds, in order.
    pub house_seeds: Vec<u64>,
    /// Episodes drawn per house.
    pub episodes_per_house: usize,
    /// Seed of the episode draws.
    pub seed: u64,
}

impl SplitSpec {
    /// The committed `val` split: 300 episodes over 50 houses (seeds 1000–1049), 6 per house.
    pub fn val() -> Self {
        Self {
            name: "val".into(),
            house_seeds: (1000..1050).collect(),
            episodes_per_house: 6,
            seed: 2024,
        }
    }

    /// Habitat-style `val-mini`: the first 3 episodes of the first 10 `val` houses (30 episodes).
    pub fn val_mini() -> Self {
        Self {
            name: "val-mini".into(),
            house_seeds: (1000..1010).collect(),
            episodes_per_house: 3,
            seed: 2024,
        }
    }

    /// `calib`: 60 episodes over houses 400–429, 2 per house, for tuning what must not be
    /// tuned on `val` (the zero-shot detector's threshold). The shipped sim-clip model trained
    /// on houses 0–399, and `val` is 1000–1049, so these houses are unseen by both.
    pub fn calib() -> Self {
        Self {
            name: "calib".into(),
            house_seeds: (400..430).collect(),
            episodes_per_house: 2,
            seed: 2025,
        }
    }

    /// The spec of a committed split by name.
    pub fn named(name: &str) -> Option<Self> {
        match name {
            "val" => Some(Self::val()),
            "val-mini" => Some(Self::val_mini()),
            "calib" => Some(Self::calib()),
            _ => None,
        }
    }
}

/// World-space centre of an instance's primitives' bounding boxes.
fn instance_center(scene: &Scene, id: InstanceId) -> Option<Point3<f64>> {
    let mut lo = Point3::new(f64::INFINITY, f64::INFINITY, f64::INFINITY);
    let mut hi = -lo;
    for p in scene.primitives_of(id) {
        let (a, b) = p.world_aabb();
        lo = lo.inf(&a);
        hi = hi.sup(&b);
    }
    lo.x.is_finite().then(|| nalgebra::center(&lo, &hi))
}

/// The goal objects of every goal category present in the house (objects without view points
/// are left out, as Habitat does).
fn house_goals(house: &House, nav: &NavGrid) -> BTreeMap<Category, Vec<ObjectGoal>> {
    let params = ViewPointParams::default();
    let mut goals = BTreeMap::new();
    for category in Category::GOALS {
        let mut list = Vec::new();
        for id in house.scene.instances_of(category) {
            let Some(center) = instance_center(&house.scene, id) else {
                continue;
            };
            let points = view_points(&house.scene, nav, id, &params);
            if points.is_empty() {
                continue;
            }
            let view_points = points
                .iter()
                .map(|p| {
                    let yaw = (center.y - p.y).atan2(center.x - p.x);
                    ViewPoint {
                        agent_state: AgentState {
                            position: round3(world_to_habitat(&Point3::new(p.x, p.y, 0.0))),
                            rotation: yaw_to_habitat_rotation(yaw).map(round6),
                        },
                        iou: None,
                    }
                })
                .collect();
            list.push(ObjectGoal {
                object_id: u64::from(id.0),
                object_category: category.name().into(),
                position: round3(world_to_habitat(&center)),
                object_name: Some(format!("{}_{}", category.name(), id.0)),
                view_points,
            });
        }
        if !list.is_empty() {
            goals.insert(category, list);
        }
    }
    goals
}

fn round3(p: [f64; 3]) -> [f64; 3] {
    p.map(|v| (v * 1000.0).round() / 1000.0 + 0.0)
}

fn round6(v: f64) -> f64 {
    (v * 1e6).round() / 1e6 + 0.0
}

/// Draws `count` episodes in one house. Targets cycle through the present goal categories in a
/// seeded order, so each house's episodes cover its categories evenly; starts are uniform over
/// the navigable floor with a geodesic start distance in [`START_DISTANCE_RANGE`].
fn house_episodes(house: &House, nav: &NavGrid, count: usize, seed: u64) -> EpisodeSet {
    let scene_id = house_scene_id(house.seed);
    let goals = house_goals(house, nav);
    let mut set = EpisodeSet::default();
    if goals.is_empty() {
        return set;
    }
    let mut rng = SimRng::stream(seed ^ house.seed.rotate_left(32), "episodes");
    let mut categories: Vec<Category> = goals.keys().copied().collect();
    rng.shuffle(&mut categories);
    let fields: BTreeMap<Category, _> = goals
        .iter()
        .map(|(c, list)| {
            let points: Vec<Point2<f64>> = list
                .iter()
                .flat_map(ObjectGoal::view_points_world)
                .collect();
            (*c, nav.distance_field(&points))
        })
        .collect();
    let mut k = 0;
    let mut attempts = 0;
    while set.episodes.len() < count && attempts < count * 400 {
        attempts += 1;
        let category = categories[k % categories.len()];
        let Some(start) = nav.sample_navigable(&mut rng) else {
            break;
        };
        let yaw = rng.range(-std::f64::consts::PI, std::f64::consts::PI);
        let Some(d0) = fields[&category].distance(start) else {
            continue;
        };
        if !(START_DISTANCE_RANGE.0..=START_DISTANCE_RANGE.1).contains(&d0) {
            continue;
        }
        let list = &goals[&category];
        let (closest, euclid) = list
            .iter()
            .map(|g| {
                let c = crate::episode::habitat_to_world(g.position);
                (g.object_id, (c.xy() - start).norm())
            })
            .fold(
                (0, f64::INFINITY),
                |best, x| if x.1 < best.1 { x } else { best },
            );
        let episode_id = format!("{}-{}", house.seed, set.episodes.len());
        set.episodes.push(Episode {
            episode_id,
            scene_id: scene_id.clone(),
            start_position: round3(world_to_habitat(&Point3::new(start.x, start.y, 0.0))),
            start_rotation: yaw_to_habitat_rotation(yaw).map(round6),
            object_category: category.name().into(),
            info: EpisodeInfo {
                geodesic_distance: (d0 * 1000.0).round() / 1000.0,
                euclidean_distance: (euclid * 1000.0).round() / 1000.0,
                closest_goal_object_id: Some(closest),
            },
        });
        k += 1;
    }
    // Only goals of categories that have episodes go into the file.
    for e in &set.episodes {
        let category: Category = e.object_category.parse().expect("generated from Category");
        set.goals_by_category
            .entry(goal_key(&scene_id, category.name()))
            .or_insert_with(|| goals[&category].clone());
    }
    set
}

/// Generates a whole split (houses in parallel, merged in seed order).
pub fn generate_split(spec: &SplitSpec) -> EpisodeSet {
    let parts: Vec<EpisodeSet> = spec
        .house_seeds
        .par_iter()
        .map(|&seed| {
            let house = generate_house(seed);
            let nav = NavGrid::build(&house.scene, NavParams::default());
            house_episodes(&house, &nav, spec.episodes_per_house, spec.seed)
        })
        .collect();
    let mut set = EpisodeSet::default();
    for part in parts {
        set.episodes.extend(part.episodes);
        set.goals_by_category.extend(part.goals_by_category);
    }
    set
}
