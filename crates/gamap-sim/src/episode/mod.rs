//! Habitat ObjectNav episode files: read, write, validate, and convert between frames.
//!
//! The file shape is Habitat's (`episodes[]` plus `goals_by_category`), so real HM3D episode files
//! load with the same code. Habitat's world frame is Y-up with the agent facing -Z at identity;
//! ours is Z-up with yaw measured from +X. The conversion lives here and only here:
//! `x_ours = x_h`, `y_ours = -z_h`, `z_ours = y_h`, and `yaw = φ + π/2` where `φ` is the rotation
//! about Habitat's +Y axis.

pub mod generate;

/// Half a storey's height, metres: a goal farther than this above or below the start is on
/// another storey (floor to floor is 2.7–2.9 m in the HM3D-like houses, about 3 m in HM3D).
pub const HALF_STOREY_M: f64 = 1.4;
pub mod objectnav_v1;
pub mod split_stats;

use std::collections::BTreeMap;
use std::io::{Read, Write};
use std::path::{Path, PathBuf};

use nalgebra::{Point2, Point3};
use serde::{Deserialize, Serialize};

use gamap_task::geometry::{Pose2, wrap_angle};
use gamap_task::task::Category;

/// Why an episode file could not be used.
#[derive(Debug, thiserror::Error)]
pub enum EpisodeError {
    /// The file could not be read or written.
    #[error(
        "cannot access episode file {path}: {source}; check the path (splits live in data/episodes/)"
    )]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// The file is not valid ObjectNav JSON.
    #[error("episode file {path} is not a valid Habitat ObjectNav episode file: {message}")]
    Malformed {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A split name that has no file.
    #[error("unknown split '{name}': no file {path}; use one of: {known}")]
    UnknownSplit {
        /// Requested split.
        name: String,
        /// Where it was looked for.
        path: PathBuf,
        /// Splits that exist.
        known: String,
    },
    /// An episode id that is not in the set.
    #[error("no episode '{id}' in this split; `gamap sim episodes --split NAME` lists them")]
    UnknownEpisode {
        /// Requested id.
        id: String,
    },
}

/// Position and rotation of an agent in Habitat's frame.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AgentState {
    /// `[x, y, z]`, Y up.
    pub position: [f64; 3],
    /// Quaternion `[x, y, z, w]`.
    pub rotation: [f64; 4],
}

/// A view point of a goal object.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ViewPoint {
    /// Where the agent stands.
    pub agent_state: AgentState,
    /// Habitat stores how much of the object is seen; kept when present.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub iou: Option<f64>,
}

/// One goal object instance.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ObjectGoal {
    /// Object id in the scene (for gamap houses: the `InstanceId`).
    pub object_id: u64,
    /// Category name.
    pub object_category: String,
    /// Object centre, Habitat frame.
    pub position: [f64; 3],
    /// Human-readable name, e.g. `chair_12`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub object_name: Option<String>,
    /// Navigable positions near the object from which it is visible.
    #[serde(default)]
    pub view_points: Vec<ViewPoint>,
}

/// Extra facts about an episode.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct EpisodeInfo {
    /// Geodesic distance from the start to the nearest view point, metres.
    #[serde(default)]
    pub geodesic_distance: f64,
    /// Euclidean distance from the start to the nearest goal object centre, metres.
    #[serde(default)]
    pub euclidean_distance: f64,
    /// The goal object whose view points are closest.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub closest_goal_object_id: Option<u64>,
}

/// One ObjectNav episode.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Episode {
    /// Unique within the file.
    pub episode_id: String,
    /// Scene path; gamap houses are `gamap/house-<seed>`.
    pub scene_id: String,
    /// Start position, Habitat frame.
    pub start_position: [f64; 3],
    /// Start rotation quaternion `[x, y, z, w]`, Habitat frame.
    pub start_rotation: [f64; 4],
    /// Target category name.
    pub object_category: String,
    /// Distances at the start.
    #[serde(default)]
    pub info: EpisodeInfo,
}

/// An episode file: episodes and the goals of each (scene, category).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct EpisodeSet {
    /// The episodes, in order.
    pub episodes: Vec<Episode>,
    /// Goal objects keyed by `<scene basename>_<category>` (absent from the split file of
    /// Habitat's dataset layout, which keeps them in the content files).
    #[serde(default)]
    pub goals_by_category: BTreeMap<String, Vec<ObjectGoal>>,
    /// Where the episodes' scenes are: built-in houses unless loaded with a scenes folder
    /// (habitat-lab's `scenes_dir`). Not part of the file.
    #[serde(skip)]
    pub scenes: crate::scene::SceneSource,
}

/// Habitat `[x, y, z]` (Y up) to our world frame (Z up).
pub fn habitat_to_world(p: [f64; 3]) -> Point3<f64> {
    Point3::new(p[0], -p[2], p[1])
}

/// Our world frame (Z up) to Habitat `[x, y, z]` (Y up).
pub fn world_to_habitat(p: &Point3<f64>) -> [f64; 3] {
    [p.x, p.z, -p.y]
}

/// Our yaw to Habitat's rotation quaternion `[x, y, z, w]` (a rotation about Habitat's +Y).
pub fn yaw_to_habitat_rotation(yaw: f64) -> [f64; 4] {
    let phi = wrap_angle(yaw - std::f64::consts::FRAC_PI_2);
    [0.0, (phi / 2.0).sin(), 0.0, (phi / 2.0).cos()]
}

/// Habitat's rotation quaternion `[x, y, z, w]` to our yaw, from where it turns the agent's
/// forward axis (-Z); any tilt is ignored.
pub fn habitat_rotation_to_yaw(q: [f64; 4]) -> f64 {
    let quat = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
        q[3], q[0], q[1], q[2],
    ));
    let f = quat * nalgebra::Vector3::new(0.0, 0.0, -1.0);
    // Habitat forward (f.x, f.z) is ours (f.x, -f.z).
    wrap_angle((-f.z).atan2(f.x))
}

/// The scene id of the gamap house with this seed.
pub fn house_scene_id(seed: u64) -> String {
    format!("gamap/house-{seed}")
}

/// The house seed of a gamap scene id, `None` for other scenes.
pub fn house_seed(scene_id: &str) -> Option<u64> {
    scene_id.strip_prefix("gamap/house-")?.parse().ok()
}

/// The stem HM3D names a scene's files and content file by: `TEEsavR23oF` for
/// `hm3d/val/00800-TEEsavR23oF/TEEsavR23oF.basis.glb`, `house-1004` for `gamap/house-1004`.
pub fn scene_file_stem(scene_id: &str) -> String {
    let base = scene_id.rsplit('/').next().unwrap_or(scene_id);
    [".basis.glb", ".glb", ".gltf"]
        .iter()
        .find_map(|s| base.strip_suffix(s))
        .unwrap_or(base)
        .to_string()
}

/// Habitat's goal key: `<basename of scene_id>_<category>`.
pub fn goal_key(scene_id: &str, category: &str) -> String {
    let base = scene_id.rsplit('/').next().unwrap_or(scene_id);
    format!("{base}_{category}")
}

impl Episode {
    /// Start pose in our frame.
    pub fn start_pose(&self) -> Pose2 {
        let p = habitat_to_world(self.start_position);
        Pose2::new(p.x, p.y, habitat_rotation_to_yaw(self.start_rotation))
    }

    /// Target category, checked against the known categories.
    pub fn category(&self) -> Result<Category, gamap_task::task::UnknownName> {
        self.object_category.parse()
    }
}

impl ObjectGoal {
    /// View points as floor positions in our frame.
    pub fn view_points_world(&self) -> Vec<Point2<f64>> {
        self.view_points
            .iter()
            .map(|v| habitat_to_world(v.agent_state.position).xy())
            .collect()
    }
}

impl EpisodeSet {
    /// Reads a `.json` or `.json.gz` file and validates it.
    pub fn load(path: &Path) -> Result<Self, EpisodeError> {
        let raw = std::fs::read(path).map_err(|source| EpisodeError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_bytes(&raw, path)
    }

    /// Parses the bytes of a `.json` or `.json.gz` file (gzip is recognised by its magic
    /// number) and validates the set; `path` only names the file in messages.
    pub fn from_bytes(raw: &[u8], path: &Path) -> Result<Self, EpisodeError> {
        let malformed = |message: String| EpisodeError::Malformed {
            path: path.to_path_buf(),
            message,
        };
        let text = if raw.starts_with(&[0x1f, 0x8b]) {
            let mut s = String::new();
            flate2::read::GzDecoder::new(raw)
                .read_to_string(&mut s)
                .map_err(|e| malformed(format!("the gzip stream is damaged ({e})")))?;
            s
        } else {
            String::from_utf8(raw.to_vec())
                .map_err(|_| malformed("the file is neither UTF-8 JSON nor gzip".into()))?
        };
        let set: EpisodeSet = serde_json::from_str(&text).map_err(|e| malformed(e.to_string()))?;
        set.validate().map_err(malformed)?;
        Ok(set)
    }

    /// Reads Habitat's dataset layout: the split file (`val/val.json.gz`, whose `episodes` is
    /// empty in the official ObjectNav releases) merged with every `content/<scene>.json.gz`
    /// beside it, in file-name order, each episode id prefixed `<scene>/`. A file without a
    /// `content` folder is read as it is.
    pub fn load_dataset(path: &Path) -> Result<Self, EpisodeError> {
        let mut set = Self::load(path)?;
        let content = path.parent().unwrap_or(Path::new("")).join("content");
        if !content.is_dir() {
            return Ok(set);
        }
        let io = |source| EpisodeError::Io {
            path: content.clone(),
            source,
        };
        let mut files: Vec<PathBuf> = std::fs::read_dir(&content)
            .map_err(io)?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.to_string_lossy().ends_with(".json.gz"))
            .collect();
        files.sort();
        for file in files {
            let part = Self::load(&file)?;
            // Content files number their episodes per scene ("0", "1", …), so a merged id is
            // `<content file stem>/<id>`: unique, and traceable to its file.
            let stem = file
                .file_name()
                .map(|n| n.to_string_lossy().trim_end_matches(".json.gz").to_string())
                .unwrap_or_default();
            set.episodes.extend(part.episodes.into_iter().map(|mut e| {
                e.episode_id = format!("{stem}/{}", e.episode_id);
                e
            }));
            set.goals_by_category.extend(part.goals_by_category);
        }
        set.validate().map_err(|message| EpisodeError::Malformed {
            path: path.to_path_buf(),
            message,
        })?;
        Ok(set)
    }

    /// Writes the set in Habitat's dataset layout: `path` (the split file: no episodes, the
    /// category-to-id maps) and `content/<scene stem>.json.gz` per scene beside it.
    pub fn save_dataset(&self, path: &Path) -> Result<(), EpisodeError> {
        let dir = path.parent().unwrap_or(Path::new(""));
        let mut by_scene: BTreeMap<String, EpisodeSet> = BTreeMap::new();
        for e in &self.episodes {
            let part = by_scene.entry(scene_file_stem(&e.scene_id)).or_default();
            let key = goal_key(&e.scene_id, &e.object_category);
            if let Some(goals) = self.goals_by_category.get(&key) {
                part.goals_by_category.insert(key, goals.clone());
            }
            part.episodes.push(e.clone());
        }
        for (stem, part) in &by_scene {
            part.save(&dir.join("content").join(format!("{stem}.json.gz")))?;
        }
        let ids: serde_json::Map<String, serde_json::Value> = Category::GOALS
            .iter()
            .enumerate()
            .map(|(i, c)| (c.name().to_string(), serde_json::json!(i)))
            .collect();
        let split = serde_json::json!({
            "episodes": [],
            "category_to_task_category_id": ids,
            "category_to_scene_annotation_category_id": ids,
        });
        let io = |source| EpisodeError::Io {
            path: path.to_path_buf(),
            source,
        };
        let mut enc = flate2::GzBuilder::new()
            .mtime(0)
            .write(Vec::new(), flate2::Compression::new(9));
        enc.write_all(split.to_string().as_bytes()).map_err(io)?;
        std::fs::create_dir_all(dir).map_err(io)?;
        std::fs::write(path, enc.finish().map_err(io)?).map_err(io)
    }

    /// The set with every scene id replaced by `rename(old)` and the goals re-keyed to match
    /// (`<basename of the new id>_<category>`).
    pub fn with_scene_ids(&self, rename: impl Fn(&str) -> String) -> EpisodeSet {
        let mut out = EpisodeSet::default();
        for e in &self.episodes {
            let mut e = e.clone();
            let old_key = goal_key(&e.scene_id, &e.object_category);
            e.scene_id = rename(&e.scene_id);
            if let Some(goals) = self.goals_by_category.get(&old_key) {
                out.goals_by_category
                    .insert(goal_key(&e.scene_id, &e.object_category), goals.clone());
            }
            out.episodes.push(e);
        }
        out
    }

    /// Writes the set; gzip-compressed when the path ends in `.gz`.
    pub fn save(&self, path: &Path) -> Result<(), EpisodeError> {
        let io = |source| EpisodeError::Io {
            path: path.to_path_buf(),
            source,
        };
        let json = serde_json::to_vec(self).expect("episode sets always serialise");
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(io)?;
        }
        let bytes = if path.extension().is_some_and(|e| e == "gz") {
            // A fixed compression level and no timestamp keep the bytes reproducible.
            let mut enc = flate2::GzBuilder::new()
                .mtime(0)
                .write(Vec::new(), flate2::Compression::new(9));
            enc.write_all(&json).map_err(io)?;
            enc.finish().map_err(io)?
        } else {
            json
        };
        std::fs::write(path, bytes).map_err(io)
    }

    /// Checks what the runner relies on: unique ids, known categories, finite numbers, and goals
    /// with view points for every episode.
    pub fn validate(&self) -> Result<(), String> {
        let mut seen = std::collections::BTreeSet::new();
        for e in &self.episodes {
            if !seen.insert(&e.episode_id) {
                return Err(format!("episode id '{}' appears twice", e.episode_id));
            }
            e.category()
                .map_err(|err| format!("episode '{}': {err}", e.episode_id))?;
            if e.start_position
                .iter()
                .chain(e.start_rotation.iter())
                .any(|v| !v.is_finite())
            {
                return Err(format!(
                    "episode '{}' has a non-finite start pose",
                    e.episode_id
                ));
            }
            let key = goal_key(&e.scene_id, &e.object_category);
            let goals = self.goals_by_category.get(&key).ok_or_else(|| {
                format!(
                    "episode '{}' needs goals under '{key}' in goals_by_category",
                    e.episode_id
                )
            })?;
            if let Some(g) = goals.iter().find(|g| g.object_id > u64::from(u16::MAX)) {
                return Err(format!(
                    "goal object id {} under '{key}' is above 65535, the largest instance id gamap's 16-bit instance buffers hold",
                    g.object_id
                ));
            }
            if goals.iter().all(|g| g.view_points.is_empty()) {
                return Err(format!(
                    "the goals under '{key}' have no view points, so episode '{}' cannot be scored",
                    e.episode_id
                ));
            }
        }
        Ok(())
    }

    /// The episode with this id.
    pub fn episode(&self, id: &str) -> Result<&Episode, EpisodeError> {
        self.episodes
            .iter()
            .find(|e| e.episode_id == id)
            .ok_or_else(|| EpisodeError::UnknownEpisode { id: id.to_string() })
    }

    /// The goal objects of an episode's target category in its scene.
    pub fn goals(&self, episode: &Episode) -> &[ObjectGoal] {
        self.goals_by_category
            .get(&goal_key(&episode.scene_id, &episode.object_category))
            .map(Vec::as_slice)
            .unwrap_or(&[])
    }

    /// Whether every view point of the episode's goals lies more than half a storey
    /// ([`HALF_STOREY_M`]) above or below its start: the goal is on another storey, and an
    /// agent that keeps its start's storey cannot reach it. `false` for an episode without
    /// goals.
    pub fn goal_on_another_storey(&self, episode: &Episode) -> bool {
        let start_z = habitat_to_world(episode.start_position).z;
        let heights = self.view_points_3d(episode);
        !heights.is_empty()
            && heights
                .iter()
                .all(|p| (p.z - start_z).abs() > HALF_STOREY_M)
    }

    /// All view points of an episode's goals, in our frame.
    pub fn view_points(&self, episode: &Episode) -> Vec<Point2<f64>> {
        self.goals(episode)
            .iter()
            .flat_map(ObjectGoal::view_points_world)
            .collect()
    }

    /// [`EpisodeSet::view_points`] with their floor heights (scenes of several storeys).
    pub fn view_points_3d(&self, episode: &Episode) -> Vec<Point3<f64>> {
        self.goals(episode)
            .iter()
            .flat_map(|g| &g.view_points)
            .map(|v| habitat_to_world(v.agent_state.position))
            .collect()
    }
}

/// The folder of the committed splits.
fn splits_dir() -> PathBuf {
    let local = PathBuf::from("data/episodes");
    if local.is_dir() {
        local
    } else {
        gamap_task::checkout_dir().join("data/episodes")
    }
}

/// The file of a named split (`val-mini`, `val`), or the name itself when it is a path.
pub fn split_path(name: &str) -> Result<PathBuf, EpisodeError> {
    let as_path = PathBuf::from(name);
    if name.ends_with(".json") || name.ends_with(".json.gz") {
        return Ok(as_path);
    }
    let dir = splits_dir();
    let path = dir.join(format!("{name}.json.gz"));
    if path.is_file() {
        return Ok(path);
    }
    let mut known: Vec<String> = std::fs::read_dir(&dir)
        .into_iter()
        .flatten()
        .flatten()
        .filter_map(|e| {
            e.file_name()
                .to_str()
                .and_then(|n| n.strip_suffix(".json.gz"))
                .map(str::to_string)
        })
        .collect();
    known.sort();
    Err(EpisodeError::UnknownSplit {
        name: name.to_string(),
        path,
        known: if known.is_empty() {
            "(none found)".into()
        } else {
            known.join(", ")
        },
    })
}

/// Loads a named split or an episode file path.
pub fn load_split(name: &str) -> Result<EpisodeSet, EpisodeError> {
    EpisodeSet::load(&split_path(name)?)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::{FRAC_PI_2, PI};

    fn sample_set() -> EpisodeSet {
        let scene = house_scene_id(7);
        let mut set = EpisodeSet::default();
        set.episodes.push(Episode {
            episode_id: "7-0".into(),
            scene_id: scene.clone(),
            start_position: [1.0, 0.0, -2.0],
            start_rotation: yaw_to_habitat_rotation(0.3),
            object_category: "chair".into(),
            info: EpisodeInfo {
                geodesic_distance: 3.0,
                euclidean_distance: 2.5,
                closest_goal_object_id: Some(4),
            },
        });
        set.goals_by_category.insert(
            goal_key(&scene, "chair"),
            vec![ObjectGoal {
                object_id: 4,
                object_category: "chair".into(),
                position: [3.0, 0.45, -4.0],
                object_name: Some("chair_4".into()),
                view_points: vec![ViewPoint {
                    agent_state: AgentState {
                        position: [2.5, 0.0, -3.5],
                        rotation: [0.0, 0.0, 0.0, 1.0],
                    },
                    iou: None,
                }],
            }],
        );
        set
    }

    #[test]
    fn goal_ids_beyond_the_instance_buffers_are_refused() {
        let mut set = sample_set();
        for goals in set.goals_by_category.values_mut() {
            goals[0].object_id = 70_000;
        }
        let e = set.validate().unwrap_err();
        assert!(e.contains("70000") && e.contains("above 65535"), "{e}");
        let mut fine = sample_set();
        for goals in fine.goals_by_category.values_mut() {
            goals[0].object_id = 65_535;
        }
        assert_eq!(fine.validate(), Ok(()));
    }

    #[test]
    fn frames_convert_both_ways() {
        let p = Point3::new(1.0, 2.0, 3.0);
        assert_eq!(world_to_habitat(&p), [1.0, 3.0, -2.0]);
        assert_eq!(habitat_to_world(world_to_habitat(&p)), p);
        // Habitat's identity rotation faces -Z, which is our +Y.
        assert!((habitat_rotation_to_yaw([0.0, 0.0, 0.0, 1.0]) - FRAC_PI_2).abs() < 1e-12);
        // A quarter turn left about +Y faces -X in both frames.
        let q = [0.0, (PI / 4.0).sin(), 0.0, (PI / 4.0).cos()];
        assert!((habitat_rotation_to_yaw(q).abs() - PI).abs() < 1e-12);
        for yaw in [-3.0, -1.0, 0.0, 0.5, 2.0, 3.1] {
            let back = habitat_rotation_to_yaw(yaw_to_habitat_rotation(yaw));
            assert!(wrap_angle(back - yaw).abs() < 1e-12, "{yaw} -> {back}");
        }
    }

    #[test]
    fn habitat_json_shape_round_trips_through_gzip() {
        let set = sample_set();
        let dir = std::env::temp_dir().join(format!("gamap-ep-{}", std::process::id()));
        let path = dir.join("s.json.gz");
        set.save(&path).unwrap();
        let back = EpisodeSet::load(&path).unwrap();
        assert_eq!(back, set);
        // The JSON uses Habitat's field names.
        let json = serde_json::to_value(&set).unwrap();
        assert!(json["episodes"][0]["start_rotation"].is_array());
        assert!(json["goals_by_category"]["house-7_chair"][0]["view_points"][0]["agent_state"]["position"].is_array());
        assert_eq!(
            set.view_points(&set.episodes[0]),
            vec![Point2::new(2.5, 3.5)]
        );
        std::fs::remove_dir_all(dir).ok();
    }

    #[test]
    fn reads_a_habitat_hm3d_style_file() {
        // Field set as in HM3D ObjectNav v1 content files, with extra fields we ignore.
        let json = r#"{"episodes":[{"episode_id":"0","scene_id":"hm3d/val/00800-TEEsavR23oF/TEEsavR23oF.basis.glb",
          "scene_dataset_config":"./data/scene_datasets/hm3d/hm3d_annotated_basis.scene_dataset_config.json",
          "additional_obj_config_paths":[],"start_position":[-2.5,0.05,1.2],"start_rotation":[0,0.7,0,0.71],
          "info":{"geodesic_distance":6.1,"euclidean_distance":4.2,"closest_goal_object_id":331},
          "goals":[],"start_room":null,"shortest_paths":null,"object_category":"sofa"}],
          "goals_by_category":{"TEEsavR23oF.basis.glb_sofa":[{"position":[1,0.4,2],"radius":null,"object_id":331,
          "object_name":"sofa_331","object_name_id":null,"object_category":"sofa","room_id":null,"room_name":null,
          "view_points":[{"agent_state":{"position":[1.5,0.05,2.5],"rotation":[0,0,0,1]},"iou":0.3}]}]},
          "category_to_task_category_id":{"sofa":5}}"#;
        let dir = std::env::temp_dir().join(format!("gamap-hm3d-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("content.json");
        std::fs::write(&path, json).unwrap();
        let set = EpisodeSet::load(&path).unwrap();
        assert_eq!(set.goals(&set.episodes[0])[0].object_id, 331);
        assert_eq!(set.episodes[0].category().unwrap(), Category::Sofa);
        std::fs::remove_dir_all(dir).ok();
    }

    #[test]
    fn bad_files_get_one_clear_sentence() {
        let dir = std::env::temp_dir().join(format!("gamap-bad-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let missing = EpisodeSet::load(&dir.join("nope.json"))
            .unwrap_err()
            .to_string();
        assert!(missing.contains("cannot access episode file"), "{missing}");
        std::fs::write(dir.join("bad.json"), "{ not json").unwrap();
        let bad = EpisodeSet::load(&dir.join("bad.json"))
            .unwrap_err()
            .to_string();
        assert!(
            bad.contains("not a valid Habitat ObjectNav episode file"),
            "{bad}"
        );
        let mut set = sample_set();
        set.episodes[0].object_category = "spaceship".into();
        set.save(&dir.join("cat.json")).unwrap();
        let cat = EpisodeSet::load(&dir.join("cat.json"))
            .unwrap_err()
            .to_string();
        assert!(cat.contains("unknown category 'spaceship'"), "{cat}");
        let mut set = sample_set();
        set.goals_by_category.clear();
        set.save(&dir.join("goals.json")).unwrap();
        let goals = EpisodeSet::load(&dir.join("goals.json"))
            .unwrap_err()
            .to_string();
        assert!(
            goals.contains("needs goals under 'house-7_chair'"),
            "{goals}"
        );
        let split = split_path("no-such-split").unwrap_err().to_string();
        assert!(split.contains("unknown split 'no-such-split'"), "{split}");
        std::fs::remove_dir_all(dir).ok();
    }

    #[test]
    fn gamap_scene_ids_carry_the_seed() {
        assert_eq!(house_seed(&house_scene_id(1234)), Some(1234));
        assert_eq!(house_seed("hm3d/val/x.glb"), None);
        assert_eq!(
            goal_key("hm3d/val/00800-TEEsavR23oF/TEEsavR23oF.basis.glb", "bed"),
            "TEEsavR23oF.basis.glb_bed"
        );
    }
}
