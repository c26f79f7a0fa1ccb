//! Fuzzing of every parser of outside input: episode files (JSON and gzip), config TOML, model
//! manifests, the model registry, LLM chat-completion bodies and their attribute answers,
//! glTF / GLB scene files and HM3D's semantic tables.
//!
//! The fuzzer is proptest on stable Rust: each case starts from a valid seed file and applies a
//! few structure-aware mutations (bit flips, byte edits, truncation, deletion, duplication,
//! splices of syntax tokens and extreme numbers). The property, for every parser: no panic, an
//! answer within [`TIME_PER_INPUT`], and either a value that passes its own validation (and,
//! for configs, round-trips) or an error of one line. CI runs [`cases`] per parser (a few
//! seconds each); `GAMAP_FUZZ_CASES=100000 cargo test --release fuzz` is the longer run whose
//! figures are in `docs/reliability.md`. Failures proptest finds are saved under
//! `proptest-regressions/fuzz.txt` and replayed first by every later run.

use std::path::Path;
use std::time::{Duration, Instant};

use proptest::prelude::*;
use proptest::sample::Index;

use crate::attributes::LlmConfig;
use crate::attributes::llm::LlmClient;
use crate::attributes::parse::parse_attributes;
use crate::config::Config;
use crate::models::Registry;
use crate::perception::clip::manifest::Manifest;
use crate::sim::episode::EpisodeSet;
use crate::sim::export::{glb_bytes, semantic_glb_bytes};
use crate::sim::scene::file::{
    SemanticEntry, format_semantic_txt, parse_semantic_txt, read_gltf_bytes,
};
use crate::sim::scene::mesh::{
    FlatMaterial, InstanceSource, MeshScene, SceneObject, TextureImage, TriangleMesh, UpAxis,
};

/// The longest any parser may take on one input (the seeds take well under a millisecond to
/// 30 ms; a mutation that makes one take seconds is a hang in waiting).
const TIME_PER_INPUT: Duration = Duration::from_secs(2);

/// Cases per parser: `GAMAP_FUZZ_CASES`, else 2,000.
fn cases() -> u32 {
    std::env::var("GAMAP_FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(2_000)
}

fn fuzz_config() -> ProptestConfig {
    ProptestConfig {
        cases: cases(),
        // Shrinking a failure of a 100 KB input is slow and rarely simpler to read.
        max_shrink_iters: 200,
        failure_persistence: Some(Box::new(
            proptest::test_runner::FileFailurePersistence::Direct("proptest-regressions/fuzz.txt"),
        )),
        ..ProptestConfig::default()
    }
}

/// Syntax and values that parsers of these formats trip on.
const TOKENS: &[&str] = &[
    "\"",
    "'",
    "{",
    "}",
    "[",
    "]",
    ",",
    ":",
    "=",
    "\n",
    "[[",
    "]]",
    "\\",
    "\\u0000",
    "null",
    "true",
    "-1",
    "0",
    "1e309",
    "-1e309",
    "NaN",
    "nan",
    "inf",
    "-0",
    "18446744073709551616",
    "9999999999",
    "0.0000001",
    "\u{feff}",
    "\u{fffd}",
    "\u{0}",
    "#",
    "\"\"\"",
    "[sim]",
    "[perception]",
    "levels = ",
    "episodes",
    "goals_by_category",
    "view_points",
    "choices",
    "content",
    "- ",
    "1. ",
    "<think>",
    "</think>",
    "```json\n",
    "```",
];

/// One edit of an input.
#[derive(Clone, Debug)]
enum Mutation {
    FlipBit(Index, u8),
    SetByte(Index, u8),
    Truncate(Index),
    Delete(Index, usize),
    Duplicate(Index, usize, Index),
    InsertToken(Index, Index),
    InsertBytes(Index, Vec<u8>),
}

fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        (any::<Index>(), 0u8..8).prop_map(|(i, b)| Mutation::FlipBit(i, b)),
        (any::<Index>(), any::<u8>()).prop_map(|(i, b)| Mutation::SetByte(i, b)),
        any::<Index>().prop_map(Mutation::Truncate),
        (any::<Index>(), 1usize..64).prop_map(|(i, n)| Mutation::Delete(i, n)),
        (any::<Index>(), 1usize..256, any::<Index>())
            .prop_map(|(i, n, j)| Mutation::Duplicate(i, n, j)),
        (any::<Index>(), any::<Index>()).prop_map(|(i, t)| Mutation::InsertToken(i, t)),
        (any::<Index>(), prop::collection::vec(any::<u8>(), 1..16))
            .prop_map(|(i, b)| Mutation::InsertBytes(i, b)),
    ]
}

fn apply(seed: &[u8], mutations: &[Mutation]) -> Vec<u8> {
    let mut b = seed.to_vec();
    for m in mutations {
        let at = |i: &Index, b: &Vec<u8>| i.index(b.len() + 1);
        match m {
            Mutation::FlipBit(i, bit) if !b.is_empty() => {
                let k = i.index(b.len());
                b[k] ^= 1 << bit;
            }
            Mutation::SetByte(i, v) if !b.is_empty() => {
                let k = i.index(b.len());
                b[k] = *v;
            }
            Mutation::Truncate(i) => b.truncate(at(i, &b)),
            Mutation::Delete(i, n) => {
                let k = at(i, &b).min(b.len());
                let end = (k + n).min(b.len());
                b.drain(k..end);
            }
            Mutation::Duplicate(i, n, j) => {
                let k = at(i, &b).min(b.len());
                let piece: Vec<u8> = b[k..(k + n).min(b.len())].to_vec();
                let to = at(j, &b);
                b.splice(to..to, piece);
            }
            Mutation::InsertToken(i, t) => {
                let token = TOKENS[t.index(TOKENS.len())].as_bytes();
                let to = at(i, &b);
                b.splice(to..to, token.iter().copied());
            }
            Mutation::InsertBytes(i, bytes) => {
                let to = at(i, &b);
                b.splice(to..to, bytes.iter().copied());
            }
            _ => {}
        }
    }
    b
}

/// An input: one of the seeds with 1–6 mutations.
fn input(seeds: &'static [Vec<u8>]) -> impl Strategy<Value = Vec<u8>> {
    (any::<Index>(), prop::collection::vec(mutation(), 1..6))
        .prop_map(move |(s, ms)| apply(&seeds[s.index(seeds.len())], &ms))
}

/// Runs `parse`, checks the time bound, and checks an error is one line.
fn timed<T, E: std::fmt::Display>(what: &str, parse: impl FnOnce() -> Result<T, E>) -> Option<T> {
    let t0 = Instant::now();
    let result = parse();
    let took = t0.elapsed();
    assert!(
        took <= TIME_PER_INPUT,
        "{what} took {took:?} on one input (bound {TIME_PER_INPUT:?})"
    );
    match result {
        Ok(v) => Some(v),
        Err(e) => {
            let message = e.to_string();
            assert!(!message.trim().is_empty(), "{what}: an empty error");
            assert!(
                !message.contains('\n'),
                "{what}: the error is not one line: {message:?}"
            );
            None
        }
    }
}

fn read(path: &str) -> Vec<u8> {
    std::fs::read(Path::new(env!("CARGO_MANIFEST_DIR")).join(path))
        .unwrap_or_else(|e| panic!("fuzz seed {path}: {e}"))
}

fn seeds(make: impl FnOnce() -> Vec<Vec<u8>>) -> &'static [Vec<u8>] {
    Box::leak(make().into_boxed_slice())
}

fn episode_seeds() -> &'static [Vec<u8>] {
    static SEEDS: std::sync::OnceLock<&'static [Vec<u8>]> = std::sync::OnceLock::new();
    SEEDS.get_or_init(|| {
        seeds(|| {
            let gz = read("data/episodes/val-mini.json.gz");
            let set = EpisodeSet::from_bytes(&gz, Path::new("val-mini.json.gz")).unwrap();
            // A small plain-JSON seed (two episodes) keeps mutations near the structure.
            let mut small = set.clone();
            small.episodes.truncate(2);
            let keep: std::collections::BTreeSet<String> = small
                .episodes
                .iter()
                .map(|e| crate::sim::episode::goal_key(&e.scene_id, &e.object_category))
                .collect();
            small.goals_by_category.retain(|k, _| keep.contains(k));
            vec![
                serde_json::to_vec(&small).unwrap(),
                serde_json::to_vec(&set).unwrap(),
                gz,
            ]
        })
    })
}

fn config_seeds() -> &'static [Vec<u8>] {
    static SEEDS: std::sync::OnceLock<&'static [Vec<u8>]> = std::sync::OnceLock::new();
    SEEDS.get_or_init(|| {
        seeds(|| {
            let mut edited = Config::default();
            edited
                .attributes
                .sets
                .push(crate::attributes::AttributeListConfig {
                    target: "chair".into(),
                    affordances: vec!["sitting".into()],
                    geometric: vec!["backrest".into(), "seat".into()],
                });
            edited.detector.threshold = Some(0.25);
            edited.detector.negatives = vec!["a wall".into()];
            vec![
                Config::default().to_toml().into_bytes(),
                edited.to_toml().into_bytes(),
                b"[policy]\nmethod = \"fbe\"\n[perception]\nlevels = 2\n".to_vec(),
            ]
        })
    })
}

fn manifest_seeds() -> &'static [Vec<u8>] {
    static SEEDS: std::sync::OnceLock<&'static [Vec<u8>]> = std::sync::OnceLock::new();
    SEEDS.get_or_init(|| {
        seeds(|| {
            vec![
                read("models/sim-clip-2/model.toml"),
                read("tests/fixtures/clip-tiny/model.toml"),
            ]
        })
    })
}

fn registry_seeds() -> &'static [Vec<u8>] {
    static SEEDS: std::sync::OnceLock<&'static [Vec<u8>]> = std::sync::OnceLock::new();
    SEEDS.get_or_init(|| seeds(|| vec![read("models/registry.toml")]))
}

fn completion_seeds() -> &'static [Vec<u8>] {
    static SEEDS: std::sync::OnceLock<&'static [Vec<u8>]> = std::sync::OnceLock::new();
    SEEDS.get_or_init(|| {
        seeds(|| {
            [
                r#"{"model":"m","choices":[{"message":{"role":"assistant","content":"1. sitting\n2. resting"},"finish_reason":"stop"}]}"#,
                r#"{"choices":[{"message":{"content":[{"type":"text","text":"[\"backrest\", \"seat\", \"legs\"]"}]}}]}"#,
                r#"{"choices":[{"message":{"content":"","refusal":"I can't"},"finish_reason":"content_filter"}]}"#,
                r#"{"choices":[{"text":"<think>chairs</think>- seat\n- backrest"}]}"#,
            ]
            .iter()
            .map(|s| s.as_bytes().to_vec())
            .collect()
        })
    })
}

/// A small textured scene: two triangles of two instances on a 4 × 4 texture.
fn small_scene() -> MeshScene {
    let mut texture = TextureImage::filled(4, 4, [200, 40, 40, 255]);
    texture.rgba[..4].copy_from_slice(&[10, 220, 30, 255]);
    MeshScene {
        name: "fuzz".into(),
        render: TriangleMesh {
            positions: vec![
                [0.0, 0.0, 0.0],
                [1.0, 0.0, 0.0],
                [0.0, 1.0, 0.0],
                [1.0, 1.0, 0.5],
            ],
            uvs: vec![[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [1.0, 1.0]],
            triangles: vec![[0, 1, 2], [1, 3, 2]],
            triangle_materials: vec![0, 0],
            materials: vec![FlatMaterial {
                texture: Some(0),
                ..FlatMaterial::default()
            }],
            textures: vec![texture],
        },
        instances: InstanceSource::Triangles(vec![1, 2]),
        objects: vec![
            SceneObject {
                id: 1,
                name: "chair".into(),
                category: None,
                region: 0,
            },
            SceneObject {
                id: 2,
                name: "table, coffee".into(),
                category: None,
                region: 1,
            },
        ],
    }
}

fn gltf_seeds() -> &'static [Vec<u8>] {
    static SEEDS: std::sync::OnceLock<&'static [Vec<u8>]> = std::sync::OnceLock::new();
    SEEDS.get_or_init(|| {
        seeds(|| {
            let scene = small_scene();
            let (semantic, _) = semantic_glb_bytes(&scene).unwrap();
            // A JSON glTF with its buffer as a data URI, the other container.
            let json = br#"{"asset":{"version":"2.0"},"scene":0,"scenes":[{"nodes":[0]}],"nodes":[{"mesh":0,"children":[1]},{"mesh":0,"matrix":[1,0,0,0,0,1,0,0,0,0,-1,0,1,2,3,1]}],"meshes":[{"primitives":[{"attributes":{"POSITION":0},"mode":5}]}],"buffers":[{"byteLength":36,"uri":"data:application/octet-stream;base64,AAAAAAAAAAAAAAAAAACAPwAAAAAAAAAAAAAAAAAAgD8AAAAA"}],"bufferViews":[{"buffer":0,"byteLength":36}],"accessors":[{"bufferView":0,"componentType":5126,"count":3,"type":"VEC3","min":[0,0,0],"max":[1,1,0]}]}"#;
            vec![glb_bytes(&scene), semantic, json.to_vec()]
        })
    })
}

fn semantic_table_seeds() -> &'static [Vec<u8>] {
    static SEEDS: std::sync::OnceLock<&'static [Vec<u8>]> = std::sync::OnceLock::new();
    SEEDS.get_or_init(|| {
        seeds(|| {
            let entries = [
                (1, 0xC9C373, "door", 0),
                (17, 0x0A0B0C, "table, coffee", 3),
                (65535, 0xFFFFFF, "wall tv", -1),
            ]
            .map(|(id, colour, name, region)| SemanticEntry {
                id,
                colour,
                name: name.into(),
                region,
            });
            vec![format_semantic_txt(&entries).into_bytes()]
        })
    })
}

proptest! {
    #![proptest_config(fuzz_config())]

    #[test]
    fn fuzz_gltf_files(bytes in input(gltf_seeds())) {
        if let Some(mesh) = timed("glTF file", || {
            read_gltf_bytes(&bytes, None, Path::new("fuzzed.glb"), UpAxis::Z)
        }) {
            prop_assert_eq!(mesh.mesh.validate(), Ok(()));
            prop_assert_eq!(mesh.node_of_triangle.len(), mesh.mesh.triangles.len());
        }
    }

    #[test]
    fn fuzz_semantic_tables(bytes in input(semantic_table_seeds())) {
        let text = String::from_utf8_lossy(&bytes).into_owned();
        if let Some(entries) = timed("semantic table", || parse_semantic_txt(&text)) {
            // A table that parses keeps its ids and colours through writing and reading.
            let again = parse_semantic_txt(&format_semantic_txt(&entries)).unwrap();
            let key = |e: &Vec<SemanticEntry>| e.iter().map(|e| (e.id, e.colour, e.region)).collect::<Vec<_>>();
            prop_assert_eq!(key(&again), key(&entries));
        }
    }

    #[test]
    fn fuzz_episode_files(bytes in input(episode_seeds())) {
        if let Some(set) = timed("episode file", || {
            EpisodeSet::from_bytes(&bytes, Path::new("fuzzed.json"))
        }) {
            prop_assert_eq!(set.validate(), Ok(()));
        }
    }

    #[test]
    fn fuzz_config_toml(bytes in input(config_seeds())) {
        let text = String::from_utf8_lossy(&bytes).into_owned();
        if let Some(config) = timed("config", || Config::from_toml(&text)) {
            prop_assert!(config.validate().is_ok());
            prop_assert_eq!(Config::from_toml(&config.to_toml()), Ok(config));
        }
    }

    #[test]
    fn fuzz_model_manifests(bytes in input(manifest_seeds())) {
        let text = String::from_utf8_lossy(&bytes).into_owned();
        timed("model manifest", || Manifest::parse(&text, Path::new("model.toml")));
    }

    #[test]
    fn fuzz_the_model_registry(bytes in input(registry_seeds())) {
        let text = String::from_utf8_lossy(&bytes).into_owned();
        timed("registry", || Registry::from_toml(&text, "registry.toml"));
    }

    #[test]
    fn fuzz_llm_answers(bytes in input(completion_seeds()), n in 0usize..8) {
        // One client for every case (a blocking client owns a runtime thread); a loopback
        // server needs no key; the body is what is fuzzed, not the request.
        static CLIENT: std::sync::OnceLock<LlmClient> = std::sync::OnceLock::new();
        let client = CLIENT.get_or_init(|| {
            let llm = LlmConfig {
                base_url: "http://127.0.0.1:8000/v1".into(),
                ..LlmConfig::default()
            };
            LlmClient::with_api_key(&llm, None).unwrap()
        });
        if let Some(answer) = timed("chat completion", || {
            client.read_completion("http://127.0.0.1:8000/v1/chat/completions", &bytes)
        }) && let Some(items) = timed("attribute answer", || parse_attributes(&answer.content, n))
        {
            prop_assert!(items.len() <= n);
            prop_assert!(items.iter().all(|i| !i.trim().is_empty() && !i.contains('\n')));
        }
    }
}
