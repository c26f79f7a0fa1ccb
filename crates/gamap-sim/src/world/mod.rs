//! The scene a simulator runs in, built once and shared by every episode in it: what the
//! camera sees, where the agent may stand and walk, and the objects' categories — the surface
//! habitat-lab's `Simulator` offers (render, place, step, geodesic distance, navigable, a
//! random navigable point).
//!
//! Two sources give one: a built-in procedural house (the primitive renderer and the
//! navigability grid, with which every committed result was made: they stay bit-identical)
//! and a scene file (the textured mesh renderer and a Recast navmesh, as habitat-sim). The
//! simulator, the metrics and the privileged side ask the world, never which source it is.

mod cache;
mod top_down;

use std::sync::Arc;

use image::RgbImage;
use nalgebra::{Point2, Point3};

use crate::episode::{Episode, EpisodeSet};
use crate::error::SimError;
use crate::house::House;
use crate::nav::{GoalDistance, NavGrid, NavMesh, NavMeshParams, NavParams, Navigability};
use crate::render::{Frame, MeshRenderer, PrimitiveRenderer, ViewRenderer};
use crate::scene::{MeshScene, SceneSource};
use gamap_task::geometry::Pose2;
use gamap_task::rng::SimRng;
use gamap_task::task::Category;
use gamap_task::task::embodiment::{ForwardStepRule, SimConfig};

pub use cache::{SceneCache, navmesh_params};
pub use top_down::{episode_map, episode_map_legend, episode_map_with_path, navmesh_episode_map};

/// One scene, ready for episodes.
pub struct World {
    scene_id: String,
    renderer: Box<dyn ViewRenderer + Send + Sync>,
    navigability: Navigability,
    /// The built-in house it was made from (its plan is what top-down pictures draw).
    house: Option<Arc<House>>,
    /// Category of each instance id (index 0, "no instance", is `None`).
    categories: Vec<Option<Category>>,
}

impl World {
    /// A built-in house (its navigability grid is computed here).
    pub fn house(house: Arc<House>, nav: NavParams) -> World {
        World {
            scene_id: crate::episode::house_scene_id(house.seed),
            renderer: Box::new(PrimitiveRenderer::new(&house.scene)),
            navigability: Navigability::Grid(NavGrid::build(&house.scene, nav)),
            categories: house.scene.instance_categories(),
            house: Some(house),
        }
    }

    /// A scene from a file, called `scene_id` in episodes; the navmesh is built from its
    /// render mesh with `params`.
    pub fn mesh(
        scene_id: &str,
        scene: MeshScene,
        params: &NavMeshParams,
    ) -> Result<World, SimError> {
        let navmesh =
            NavMesh::build(&scene.render, params).map_err(|source| SimError::NavMesh {
                scene: scene_id.to_string(),
                source,
            })?;
        let top = scene
            .objects
            .iter()
            .map(|o| usize::from(o.id))
            .max()
            .unwrap_or(0);
        let mut categories = vec![None; top + 1];
        // Id 0 is "no object" whatever a table says (it would make the background a goal).
        for o in scene.objects.iter().filter(|o| o.id != 0) {
            categories[usize::from(o.id)] = o.category;
        }
        Ok(World {
            scene_id: scene_id.to_string(),
            renderer: Box::new(MeshRenderer::new(&scene)),
            navigability: Navigability::Mesh(navmesh),
            house: None,
            categories,
        })
    }

    /// The world of `scene_id` from `source`, loaded once and shared while it is in use
    /// (see [`SceneCache`]).
    pub fn load(
        source: &SceneSource,
        scene_id: &str,
        config: &SimConfig,
    ) -> Result<Arc<World>, SimError> {
        cache::SCENES.get(source, scene_id, config)
    }

    /// The scene id episodes call it by.
    pub fn scene_id(&self) -> &str {
        &self.scene_id
    }

    /// Category of each instance id, indexed by id (0 = no instance).
    pub fn categories(&self) -> &[Option<Category>] {
        &self.categories
    }

    /// Where the agent may stand and walk (privileged: metrics, episode generation, pictures).
    pub fn navigability(&self) -> &Navigability {
        &self.navigability
    }

    /// The built-in house this world was made from, `None` for a scene file (privileged: its
    /// plan and primitives are ground truth).
    pub fn built_in_house(&self) -> Option<&House> {
        self.house.as_deref()
    }

    /// Renders the agent's camera at `pose` with its feet at `floor_z`.
    pub fn render(&self, config: &SimConfig, pose: &Pose2, floor_z: f64, frame: &mut Frame) {
        self.renderer
            .render_agent_view(config, pose, floor_z, frame)
    }

    /// Where an agent put at `p` stands, `None` if it cannot stand there
    /// ([`Navigability::place`]).
    pub fn place(&self, p: &Point3<f64>) -> Option<Point3<f64>> {
        self.navigability.place(p)
    }

    /// Whether an agent can stand at `p` as it is.
    pub fn is_navigable(&self, p: &Point3<f64>) -> bool {
        self.navigability.is_navigable(p)
    }

    /// A navigable point drawn at random ([`Navigability::sample_navigable_point`]).
    pub fn sample_navigable_point(&self, rng: &mut SimRng) -> Option<Point3<f64>> {
        self.navigability.sample_navigable_point(rng)
    }

    /// Where MOVE_FORWARD from `from` towards `to` ends, without sliding
    /// ([`Navigability::step_forward`]).
    pub fn step_forward(
        &self,
        from: &Point3<f64>,
        to: &Point3<f64>,
        rule: ForwardStepRule,
    ) -> Point3<f64> {
        self.navigability.step_forward(from, to, rule)
    }

    /// The distance measure to an episode's goal view points.
    pub fn goal_distance(&self, view_points: &[Point3<f64>]) -> GoalDistance {
        self.navigability.goal_distance(view_points)
    }

    /// Geodesic distance from `p` to the nearest goal view point, `None` if none is reachable.
    pub fn geodesic_distance(&self, goals: &GoalDistance, p: &Point3<f64>) -> Option<f64> {
        self.navigability.geodesic_distance(goals, p)
    }

    /// What the colours of [`Self::episode_map`] mean, for a legend beside it.
    pub fn episode_map_legend(&self, target: Category) -> Vec<([u8; 3], String)> {
        episode_map_legend(
            matches!(
                (&self.house, &self.navigability),
                (Some(_), Navigability::Grid(_))
            ),
            target,
        )
    }

    /// The top-down picture of an episode with its trajectory: the house plan for a built-in
    /// house, the navmesh of the start's storey for a scene file.
    pub fn episode_map(
        &self,
        set: &EpisodeSet,
        episode: &Episode,
        path: &[Point2<f64>],
        pixels_per_metre: f64,
    ) -> RgbImage {
        match (&self.house, &self.navigability) {
            (Some(house), Navigability::Grid(nav)) => {
                episode_map_with_path(house, nav, set, episode, path, pixels_per_metre)
            }
            (_, Navigability::Mesh(navmesh)) => {
                navmesh_episode_map(navmesh, set, episode, path, pixels_per_metre)
            }
            // A grid is only ever built from a house.
            (None, Navigability::Grid(_)) => RgbImage::new(1, 1),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::house::generate_house;

    #[test]
    fn a_built_in_world_places_the_agent_on_its_grid_only() {
        let world = World::house(Arc::new(generate_house(1004)), NavParams::default());
        assert_eq!(world.categories()[0], None);
        assert!(world.categories()[1..].iter().all(Option::is_some));
        assert!(world.place(&Point3::new(-50.0, -50.0, 0.0)).is_none());
        // A blocked move leaves the agent where it was; a free one takes it all the way.
        let set = crate::episode::load_split("val-mini").unwrap();
        let e = set
            .episodes
            .iter()
            .find(|e| e.scene_id == crate::episode::house_scene_id(1004))
            .unwrap();
        let start = crate::episode::habitat_to_world(e.start_position);
        let placed = world.place(&start).unwrap();
        assert_eq!((placed.x, placed.y, placed.z), (start.x, start.y, 0.0));
        let through_wall = Point3::new(start.x + 40.0, start.y, 0.0);
        assert_eq!(
            world.step_forward(&placed, &through_wall, ForwardStepRule::default()),
            placed
        );
        let free = (0..12)
            .map(|k| {
                let a = f64::from(k) * std::f64::consts::PI / 6.0;
                Point3::new(start.x + 0.25 * a.cos(), start.y + 0.25 * a.sin(), 0.0)
            })
            .find(|p| {
                world.place(p).is_some()
                    && world.step_forward(&placed, p, ForwardStepRule::default()) != placed
            })
            .expect("some 0.25 m step from the start is free");
        assert_eq!(
            world.step_forward(&placed, &free, ForwardStepRule::default()),
            free
        );
    }

    #[test]
    fn random_navigable_points_are_navigable_and_seeded() {
        let world = World::house(Arc::new(generate_house(1004)), NavParams::default());
        let draw = |seed| {
            let mut rng = SimRng::new(seed);
            (0..50)
                .map(|_| world.sample_navigable_point(&mut rng).unwrap())
                .collect::<Vec<_>>()
        };
        let points = draw(3);
        assert!(points.iter().all(|p| world.is_navigable(p) && p.z == 0.0));
        assert_eq!(points, draw(3));
        assert_ne!(points, draw(4));
    }
}
