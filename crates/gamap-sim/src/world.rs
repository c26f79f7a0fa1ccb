//! The scene a simulator runs in, built once and shared by every episode in it: what the
//! camera sees, where the agent may stand and walk, and the objects' categories.
//!
//! Two sources give one: a built-in procedural house (the primitive renderer and the
//! navigability grid, with which every committed result was made: they stay bit-identical)
//! and a scene file (the textured mesh renderer and a Recast navmesh, as habitat-sim). The
//! simulator, the metrics and the privileged side ask the world, never which source it is.

use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, OnceLock, PoisonError};

use nalgebra::{Point2, Point3};

use crate::env::{SimConfig, SimError};
use crate::episode::house_seed;
use crate::house::{House, generate_house};
use crate::mesh_scene::{MeshScene, UpAxis};
use crate::nav::{DistanceField, NavGrid, NavParams};
use crate::navmesh::{NavMesh, NavMeshParams};
use crate::render::{Frame, MeshRenderer, Renderer, ViewRenderer};
use crate::scene_file::{ReadOptions, load_scene, resolve_scene};
use gamap_task::geometry::Pose2;
use gamap_task::task::Category;

/// How far across a scene file's episode start may lie off the navmesh and still be moved onto
/// it. Starts a few centimetres off come from another navigability of the same scene (a grid,
/// or a navmesh of another Recast version: gamap's own exports are sampled on the built-in
/// grid, whose clearance is 4 cm less than Recast's); farther off, the episode is wrong.
pub const START_SNAP_M: f64 = 0.1;

/// Where an episode set's scenes come from.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub enum SceneSource {
    /// Built-in houses: scene ids `gamap/house-<seed>`.
    #[default]
    BuiltIn,
    /// Scene files under a folder (`--scenes-dir`): a scene id is a path below it, with
    /// habitat's `data/scene_datasets/` prefix dropped.
    Files {
        /// The scenes folder.
        dir: PathBuf,
        /// The files' up axis; `None` decides per file (HM3D-named files Z-up, others Y-up).
        up: Option<UpAxis>,
    },
}

impl SceneSource {
    /// Scene files under `dir`.
    pub fn files(dir: &Path, up: Option<UpAxis>) -> SceneSource {
        SceneSource::Files {
            dir: dir.to_path_buf(),
            up,
        }
    }
}

/// What the world is made of.
// One per loaded scene, held in an `Arc`: the variants' sizes do not matter.
#[allow(clippy::large_enum_variant)]
pub enum WorldKind {
    /// A built-in house.
    House {
        /// The house (its primitives and instances).
        house: Arc<House>,
        /// Its renderer.
        renderer: Renderer,
        /// Its navigability grid (obstacle footprints eroded by the agent's radius).
        nav: NavGrid,
    },
    /// A triangle-mesh scene from a file.
    Mesh {
        /// The scene.
        scene: MeshScene,
        /// Its renderer.
        renderer: MeshRenderer,
        /// The navmesh rebuilt from its render mesh with habitat's settings.
        navmesh: NavMesh,
    },
}

/// One scene, ready for episodes.
pub struct World {
    scene_id: String,
    kind: WorldKind,
    /// Category of each instance id (index 0, "no instance", is `None`).
    categories: Vec<Option<Category>>,
}

/// The goal view points of an episode, as the world measures distances to them.
pub enum GoalDistance {
    /// A geodesic distance field over the navigability grid (built-in houses).
    Field(DistanceField),
    /// View points on the navmesh; each query is a Detour path to the nearest.
    NavMesh(Vec<Point3<f64>>),
}

impl GoalDistance {
    /// The geodesic distance field, for built-in houses.
    pub fn field(&self) -> Option<&DistanceField> {
        match self {
            GoalDistance::Field(f) => Some(f),
            GoalDistance::NavMesh(_) => None,
        }
    }
}

impl World {
    /// A built-in house (its navigability grid is computed here).
    pub fn house(house: Arc<House>, nav: NavParams) -> World {
        let renderer = Renderer::new(&house.scene);
        let nav = NavGrid::build(&house.scene, nav);
        let categories = house.scene.instance_categories();
        World {
            scene_id: crate::episode::house_scene_id(house.seed),
            kind: WorldKind::House {
                house,
                renderer,
                nav,
            },
            categories,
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
        let renderer = MeshRenderer::new(&scene);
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
            kind: WorldKind::Mesh {
                scene,
                renderer,
                navmesh,
            },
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
        SCENES.get(source, scene_id, config)
    }

    /// The scene id episodes call it by.
    pub fn scene_id(&self) -> &str {
        &self.scene_id
    }

    /// What the world is made of (privileged views: top-down maps, the scene's objects).
    pub fn kind(&self) -> &WorldKind {
        &self.kind
    }

    /// Category of each instance id, indexed by id (0 = no instance).
    pub fn categories(&self) -> &[Option<Category>] {
        &self.categories
    }

    /// Renders the agent's camera at `pose` with its feet at `floor_z`.
    pub fn render(&self, config: &SimConfig, pose: &Pose2, floor_z: f64, frame: &mut Frame) {
        match &self.kind {
            WorldKind::House { renderer, .. } => {
                renderer.render_agent_view(config, pose, floor_z, frame)
            }
            WorldKind::Mesh { renderer, .. } => {
                renderer.render_agent_view(config, pose, floor_z, frame)
            }
        }
    }

    /// Where an agent put at `p` stands, `None` if it cannot stand there. A built-in house has
    /// one floor at 0 and `p` must be on its navigable grid. On a navmesh `p` is projected
    /// onto it, as habitat's first move does, and must lie within [`START_SNAP_M`] across and
    /// 0.5 m up or down of it.
    pub fn place(&self, p: &Point3<f64>) -> Option<Point3<f64>> {
        match &self.kind {
            WorldKind::House { nav, .. } => nav
                .is_navigable(p.xy())
                .then_some(Point3::new(p.x, p.y, 0.0)),
            WorldKind::Mesh { navmesh, .. } => navmesh
                .snap(p)
                .filter(|q| (q.z - p.z).abs() <= 0.5 && (q.xy() - p.xy()).norm() <= START_SNAP_M),
        }
    }

    /// Where MOVE_FORWARD from `from` towards `to` ends, without sliding: on the grid the move
    /// happens only if it is entirely free; on the navmesh it stops at the first boundary it
    /// crosses (habitat's `try_step` with `allow_sliding = false`), on the navmesh surface.
    pub fn step_forward(&self, from: &Point3<f64>, to: &Point3<f64>) -> Point3<f64> {
        match &self.kind {
            WorldKind::House { nav, .. } => {
                if nav.move_is_free(from.xy(), to.xy()) {
                    Point3::new(to.x, to.y, from.z)
                } else {
                    *from
                }
            }
            WorldKind::Mesh { navmesh, .. } => navmesh.try_step(from, to),
        }
    }

    /// The distance measure to an episode's goal view points.
    pub fn goal_distance(&self, view_points: &[Point3<f64>]) -> GoalDistance {
        match &self.kind {
            WorldKind::House { nav, .. } => {
                let points: Vec<Point2<f64>> = view_points.iter().map(|p| p.xy()).collect();
                GoalDistance::Field(nav.distance_field(&points))
            }
            // As starts: view points are moved onto the navmesh when a few centimetres off
            // it, and dropped when farther (a projection that far may land behind a wall).
            WorldKind::Mesh { .. } => {
                GoalDistance::NavMesh(view_points.iter().filter_map(|p| self.place(p)).collect())
            }
        }
    }

    /// Geodesic distance from `p` to the nearest goal view point, `None` if none is reachable.
    pub fn distance(&self, goals: &GoalDistance, p: &Point3<f64>) -> Option<f64> {
        match (&self.kind, goals) {
            (_, GoalDistance::Field(field)) => field.distance(p.xy()),
            (WorldKind::Mesh { navmesh, .. }, GoalDistance::NavMesh(points)) => {
                navmesh.geodesic_distance(p, points)
            }
            (WorldKind::House { .. }, GoalDistance::NavMesh(_)) => None,
        }
    }
}

/// Worlds shared across episodes and worker threads: a scene is loaded (file read, textures
/// decoded, navmesh built: seconds for an HM3D scan) once, kept while any simulator uses it,
/// and the most recently used few are kept after that, so a worker's next episode in the same
/// scene finds it. Process-wide, so every entry point (eval, sweep, run, the panel,
/// calibration) gets the reuse without passing a handle through the runner.
pub struct SceneCache {
    state: Mutex<CacheState>,
    keep: usize,
}

type Slot = Arc<OnceLock<Result<Arc<World>, String>>>;

#[derive(Default)]
struct CacheState {
    /// Scenes being or already loaded, most recently used last.
    slots: VecDeque<(CacheKey, Slot)>,
}

#[derive(Clone, Debug, PartialEq)]
struct CacheKey {
    source: SceneSource,
    scene_id: String,
    nav: NavParams,
    navmesh_radius: Option<f64>,
}

static SCENES: std::sync::LazyLock<SceneCache> = std::sync::LazyLock::new(|| {
    // Beyond the scenes in use (one per worker), two: an HM3D scan holds hundreds of MiB, and
    // the harness runs a scene's episodes one after another.
    SceneCache::new(2)
});

impl SceneCache {
    /// A cache that keeps the `keep` most recently used scenes beyond those in use.
    pub fn new(keep: usize) -> SceneCache {
        SceneCache {
            state: Mutex::new(CacheState::default()),
            keep: keep.max(1),
        }
    }

    /// The world of `scene_id`, loading it unless it is cached. Concurrent requests for one
    /// scene wait for a single load. A failed load is not kept (the next request retries).
    pub fn get(
        &self,
        source: &SceneSource,
        scene_id: &str,
        config: &SimConfig,
    ) -> Result<Arc<World>, SimError> {
        let key = CacheKey {
            source: source.clone(),
            scene_id: scene_id.to_string(),
            nav: config.nav,
            navmesh_radius: config.navmesh_radius,
        };
        let slot = {
            let mut state = self.state.lock().unwrap_or_else(PoisonError::into_inner);
            let slot = match state.slots.iter().position(|(k, _)| *k == key) {
                Some(i) => state.slots.remove(i).expect("position is in range").1,
                None => Slot::default(),
            };
            state.slots.push_back((key.clone(), slot.clone()));
            // Drop the least recently used scenes nobody holds, beyond `keep`. A slot is held
            // while anyone has its handle (a load in progress, a caller between the lock and
            // its clone of the world: the one just pushed is held by this call) or its world.
            let mut excess = state.slots.len().saturating_sub(self.keep);
            state.slots.retain(|(_, s)| {
                let held = Arc::strong_count(s) > 1
                    || s.get()
                        .is_some_and(|r| r.as_ref().is_ok_and(|w| Arc::strong_count(w) > 1));
                if excess > 0 && !held {
                    excess -= 1;
                    false
                } else {
                    true
                }
            });
            slot
        };
        let loaded = slot.get_or_init(|| {
            load_world(source, scene_id, config)
                .map(Arc::new)
                .map_err(|e| e.to_string())
        });
        match loaded {
            Ok(world) => Ok(world.clone()),
            Err(message) => {
                // Only this slot: a retry may already have put a new one under the same key.
                let mut state = self.state.lock().unwrap_or_else(PoisonError::into_inner);
                state.slots.retain(|(_, s)| !Arc::ptr_eq(s, &slot));
                Err(SimError::SceneLoad(message.clone()))
            }
        }
    }

    /// How many scenes are held now.
    pub fn len(&self) -> usize {
        self.state
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .slots
            .len()
    }

    /// Whether no scene is held.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

fn load_world(source: &SceneSource, scene_id: &str, config: &SimConfig) -> Result<World, SimError> {
    match source {
        SceneSource::BuiltIn => {
            let seed =
                house_seed(scene_id).ok_or_else(|| SimError::UnknownScene(scene_id.into()))?;
            Ok(World::house(Arc::new(generate_house(seed)), config.nav))
        }
        SceneSource::Files { dir, up } => {
            let path = resolve_scene(dir, scene_id)?;
            let scene = load_scene(&path, ReadOptions { up: *up })?;
            World::mesh(scene_id, scene, &navmesh_params(config))
        }
    }
}

/// habitat's ObjectNav navmesh settings with this config's agent body (radius, height).
pub fn navmesh_params(config: &SimConfig) -> NavMeshParams {
    NavMeshParams {
        agent_radius: config.navmesh_radius.unwrap_or(config.nav.agent_radius) as f32,
        agent_height: config.nav.agent_height as f32,
        ..NavMeshParams::default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn id(seed: u64) -> String {
        crate::episode::house_scene_id(seed)
    }

    #[test]
    fn a_scene_is_loaded_once_and_shared_while_in_use() {
        let cache = SceneCache::new(1);
        let config = SimConfig::default();
        let source = SceneSource::BuiltIn;
        // Two threads asking at once wait for one load.
        let (a, b) = std::thread::scope(|s| {
            let t = s.spawn(|| cache.get(&source, &id(7), &config).unwrap());
            let b = cache.get(&source, &id(7), &config).unwrap();
            (t.join().unwrap(), b)
        });
        assert!(Arc::ptr_eq(&a, &b));
        assert_eq!(a.scene_id(), id(7));
        // Scenes in use are never evicted, however small `keep` is.
        let c = cache.get(&source, &id(8), &config).unwrap();
        let d = cache.get(&source, &id(9), &config).unwrap();
        assert_eq!(cache.len(), 3);
        assert!(Arc::ptr_eq(
            &a,
            &cache.get(&source, &id(7), &config).unwrap()
        ));
        // Once released, all but the most recently used `keep` go.
        drop((a, b, c, d));
        let e = cache.get(&source, &id(10), &config).unwrap();
        assert_eq!(cache.len(), 1);
        assert_eq!(e.scene_id(), id(10));
        // Another agent body is another world.
        let mut wide = config.clone();
        wide.nav.agent_radius = 0.3;
        let f = cache.get(&source, &id(10), &wide).unwrap();
        assert!(!Arc::ptr_eq(&e, &f));
    }

    #[test]
    fn the_scene_asked_for_is_never_the_one_evicted() {
        let cache = SceneCache::new(1);
        let config = SimConfig::default();
        let source = SceneSource::BuiltIn;
        let held = [7, 8].map(|seed| cache.get(&source, &id(seed), &config).unwrap());
        // Loaded, released, asked for again while two others are held and `keep` is 1: it is
        // the least recently used unheld scene only after this call, never during it.
        drop(cache.get(&source, &id(9), &config).unwrap());
        let again = Arc::downgrade(&cache.get(&source, &id(9), &config).unwrap());
        assert_eq!(cache.len(), 3);
        assert!(again.upgrade().is_some(), "the cache still holds it");
        drop(held);
    }

    #[test]
    fn a_failed_load_is_a_sentence_and_is_not_kept() {
        let cache = SceneCache::new(4);
        let e = cache
            .get(
                &SceneSource::BuiltIn,
                "hm3d/val/x.basis.glb",
                &SimConfig::default(),
            )
            .err()
            .unwrap()
            .to_string();
        assert!(e.contains("--scenes-dir"), "{e}");
        assert!(cache.is_empty());
        let dir = std::env::temp_dir().join(format!("gamap-world-{}", std::process::id()));
        let e = cache
            .get(
                &SceneSource::files(&dir, None),
                "data/scene_datasets/a/b.glb",
                &SimConfig::default(),
            )
            .err()
            .unwrap()
            .to_string();
        assert!(e.contains("a/b.glb"), "{e}");
        assert!(cache.is_empty());
    }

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
            .find(|e| e.scene_id == id(1004))
            .unwrap();
        let start = crate::episode::habitat_to_world(e.start_position);
        let placed = world.place(&start).unwrap();
        assert_eq!((placed.x, placed.y, placed.z), (start.x, start.y, 0.0));
        let through_wall = Point3::new(start.x + 40.0, start.y, 0.0);
        assert_eq!(world.step_forward(&placed, &through_wall), placed);
        let free = (0..12)
            .map(|k| {
                let a = f64::from(k) * std::f64::consts::PI / 6.0;
                Point3::new(start.x + 0.25 * a.cos(), start.y + 0.25 * a.sin(), 0.0)
            })
            .find(|p| world.place(p).is_some() && world.step_forward(&placed, p) != placed)
            .expect("some 0.25 m step from the start is free");
        assert_eq!(world.step_forward(&placed, &free), free);
    }
}
