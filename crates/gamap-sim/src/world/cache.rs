//! Worlds shared across episodes and threads, loaded once per process.

use std::collections::VecDeque;
use std::sync::{Arc, Mutex, OnceLock, PoisonError};

use super::World;
use crate::episode::house_seed;
use crate::error::SimError;
use crate::house::generate_house;
use crate::house::storeyed::{generate_storeyed_house, storeyed_seed};
use crate::nav::{NavMeshParams, NavParams};
use crate::render::BakeParams;
use crate::scene::SceneSource;
use crate::scene::file::{ReadOptions, load_scene, resolve_scene};
use gamap_task::task::embodiment::SimConfig;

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

pub(super) static SCENES: std::sync::LazyLock<SceneCache> = std::sync::LazyLock::new(|| {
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
            // A multi-storey house runs as a scene file would: baked, on a navmesh.
            if let Some(seed) = storeyed_seed(scene_id) {
                let house = generate_storeyed_house(seed);
                let mesh = house.mesh_scene(&BakeParams::default());
                return World::mesh(scene_id, mesh, &navmesh_params(config));
            }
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
    NavMeshParams::for_agent(config)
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
}
