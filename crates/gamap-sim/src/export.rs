//! Writing scenes as HM3D-shaped files: a textured GLB (PNG textures, or Basis Universal ones
//! through Binomial's own encoder as HM3D's `.basis.glb`: no Rust crate encodes Basis), a
//! texture-coded `.semantic.glb` and its `.semantic.txt`. The files are Z-up like HM3D's, so
//! [`crate::scene::file::load_scene`] reads them back with its default.

use std::collections::BTreeMap;
use std::io::Cursor;
use std::path::{Path, PathBuf};

use serde_json::{Value, json};

use crate::render::{BakeParams, bake_scene};
use crate::scene::Scene;
use crate::scene::file::{SemanticEntry, format_semantic_txt};
use crate::scene::mesh::{
    Filter, FlatMaterial, InstanceSource, MeshScene, Sampler, TextureImage, TriangleMesh, UpAxis,
};

/// How the render mesh's texture pages are written.
#[derive(Clone, Debug, Default)]
pub enum TextureFiles {
    /// PNG (lossless), in `<stem>.glb`.
    #[default]
    Png,
    /// Basis Universal, in `<stem>.basis.glb` as HM3D's habitat archive has them (magnum's
    /// `gltf2basis.py` layout: `GOOGLE_texture_basis`, `image/x-basis` images in buffer views).
    Basis(BasisEncoder),
}

/// Binomial's `basisu` command-line encoder (`scripts/basisu.sh` installs v1.15).
#[derive(Clone, Debug)]
pub struct BasisEncoder {
    /// The program.
    pub program: PathBuf,
    /// UASTC (high quality, larger) instead of ETC1S (the default, as HM3D's).
    pub uastc: bool,
}

impl BasisEncoder {
    /// The encoder at `$GAMAP_BASISU`, else the one `scripts/basisu.sh` installs in the
    /// checkout, else `basisu` on the PATH.
    pub fn find(uastc: bool) -> BasisEncoder {
        let installed = gamap_task::checkout_dir().join(".tools/basisu/basisu");
        let program = std::env::var_os("GAMAP_BASISU")
            .map(PathBuf::from)
            .or_else(|| installed.is_file().then_some(installed))
            .unwrap_or_else(|| PathBuf::from("basisu"));
        BasisEncoder { program, uastc }
    }

    /// One texture page as `.basis` bytes (opaque, no mipmaps: the loader reads level 0).
    pub fn encode(&self, texture: &TextureImage) -> Result<Vec<u8>, ExportError> {
        static NEXT: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
        let n = NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let dir = std::env::temp_dir().join(format!("gamap-basis-{}-{n}", std::process::id()));
        let fail = |why: String| ExportError::Basis {
            program: self.program.clone(),
            why,
        };
        std::fs::create_dir_all(&dir)
            .map_err(|e| fail(format!("cannot create {}: {e}", dir.display())))?;
        let (png, basis) = (dir.join("page.png"), dir.join("page.basis"));
        let result = (|| {
            std::fs::write(&png, png_bytes(texture)).map_err(|e| fail(e.to_string()))?;
            let mut command = std::process::Command::new(&self.program);
            command
                .arg("-file")
                .arg(&png)
                .arg("-output_file")
                .arg(&basis)
                .arg("-no_alpha");
            if self.uastc {
                command.arg("-uastc");
            }
            let out = command
                .stdin(std::process::Stdio::null())
                .output()
                .map_err(|e| fail(format!("it did not start ({e})")))?;
            if !out.status.success() {
                let said = String::from_utf8_lossy(&out.stdout);
                let last = said
                    .lines()
                    .rev()
                    .find(|l| !l.trim().is_empty())
                    .unwrap_or("");
                return Err(fail(format!("it failed ({}): {last}", out.status)));
            }
            std::fs::read(&basis)
                .map_err(|e| fail(format!("it wrote no {} ({e})", basis.display())))
        })();
        let _ = std::fs::remove_dir_all(&dir);
        result
    }
}

/// What [`export_house`] wrote.
#[derive(Clone, Debug)]
pub struct ExportedScene {
    /// `<stem>.glb` (`<stem>.basis.glb` with Basis textures).
    pub render: PathBuf,
    /// `<stem>.semantic.glb`.
    pub semantic: PathBuf,
    /// `<stem>.semantic.txt`.
    pub table: PathBuf,
    /// Triangles written.
    pub triangles: usize,
    /// Texture pages of the render mesh.
    pub pages: usize,
}

const FLOAT: u32 = 5126;
const UNSIGNED_INT: u32 = 5125;
const ARRAY_BUFFER: u32 = 34962;
const ELEMENT_ARRAY_BUFFER: u32 = 34963;

/// A GLB under construction: the JSON arrays and the BIN chunk.
#[derive(Default)]
struct GlbWriter {
    bin: Vec<u8>,
    views: Vec<Value>,
    accessors: Vec<Value>,
}

impl GlbWriter {
    fn view(&mut self, bytes: &[u8], target: Option<u32>) -> usize {
        while !self.bin.len().is_multiple_of(4) {
            self.bin.push(0);
        }
        let mut v = json!({"buffer": 0, "byteOffset": self.bin.len(), "byteLength": bytes.len()});
        if let Some(t) = target {
            v["target"] = json!(t);
        }
        self.bin.extend_from_slice(bytes);
        self.views.push(v);
        self.views.len() - 1
    }

    fn floats<const N: usize>(&mut self, data: &[[f32; N]], kind: &str, bounds: bool) -> usize {
        let bytes: Vec<u8> = data
            .iter()
            .flatten()
            .flat_map(|v| v.to_le_bytes())
            .collect();
        let view = self.view(&bytes, Some(ARRAY_BUFFER));
        let mut a =
            json!({"bufferView": view, "componentType": FLOAT, "count": data.len(), "type": kind});
        if bounds && !data.is_empty() {
            let lo: Vec<f32> = (0..N)
                .map(|k| data.iter().map(|v| v[k]).fold(f32::INFINITY, f32::min))
                .collect();
            let hi: Vec<f32> = (0..N)
                .map(|k| data.iter().map(|v| v[k]).fold(f32::NEG_INFINITY, f32::max))
                .collect();
            a["min"] = json!(lo);
            a["max"] = json!(hi);
        }
        self.accessors.push(a);
        self.accessors.len() - 1
    }

    fn indices(&mut self, data: &[u32]) -> usize {
        let bytes: Vec<u8> = data.iter().flat_map(|v| v.to_le_bytes()).collect();
        let view = self.view(&bytes, Some(ELEMENT_ARRAY_BUFFER));
        self.accessors.push(json!({"bufferView": view, "componentType": UNSIGNED_INT, "count": data.len(), "type": "SCALAR"}));
        self.accessors.len() - 1
    }

    /// The GLB: header, JSON chunk (space-padded), BIN chunk (zero-padded).
    fn finish(mut self, mut doc: Value) -> Vec<u8> {
        while !self.bin.len().is_multiple_of(4) {
            self.bin.push(0);
        }
        doc["buffers"] = json!([{"byteLength": self.bin.len()}]);
        doc["bufferViews"] = Value::Array(self.views);
        doc["accessors"] = Value::Array(self.accessors);
        let mut text = serde_json::to_vec(&doc).expect("JSON values always serialise");
        while !text.len().is_multiple_of(4) {
            text.push(b' ');
        }
        let total = 12 + 8 + text.len() + 8 + self.bin.len();
        let mut out = Vec::with_capacity(total);
        out.extend_from_slice(b"glTF");
        out.extend(2u32.to_le_bytes());
        out.extend((total as u32).to_le_bytes());
        out.extend((text.len() as u32).to_le_bytes());
        out.extend(0x4E4F_534Au32.to_le_bytes());
        out.extend(text);
        out.extend((self.bin.len() as u32).to_le_bytes());
        out.extend(0x004E_4942u32.to_le_bytes());
        out.extend(self.bin);
        out
    }
}

fn png_bytes(t: &TextureImage) -> Vec<u8> {
    use image::ImageEncoder as _;
    let mut out = Vec::new();
    let encoder = image::codecs::png::PngEncoder::new_with_quality(
        Cursor::new(&mut out),
        image::codecs::png::CompressionType::Fast,
        image::codecs::png::FilterType::Adaptive,
    );
    encoder
        .write_image(&t.rgba, t.width, t.height, image::ExtendedColorType::Rgba8)
        .expect("an RGBA8 buffer of the stated size always encodes");
    out
}

/// A mesh as a GLB: one node, one primitive per material (sharing the vertex arrays), unlit
/// materials, the texture pages as `images` gives them (PNG, or `.basis` under HM3D's
/// `GOOGLE_texture_basis`). `up` is the file's up axis; `sampler` the texture sampling the
/// file asks for of every texture (nearest for texture-coded semantics), `None` = each
/// texture's own.
fn mesh_glb(
    mesh: &TriangleMesh,
    up: UpAxis,
    sampler: Option<Sampler>,
    name: &str,
    images: &PageImages,
) -> Vec<u8> {
    // One glTF sampler per distinct sampler, in the order textures first use them.
    let mut samplers: Vec<Sampler> = Vec::new();
    let sampler_of: Vec<usize> = mesh
        .textures
        .iter()
        .map(|t| {
            let s = sampler.unwrap_or(t.sampler);
            samplers.iter().position(|&k| k == s).unwrap_or_else(|| {
                samplers.push(s);
                samplers.len() - 1
            })
        })
        .collect();
    if samplers.is_empty() {
        samplers.push(sampler.unwrap_or_default());
    }
    let sampler_index = |i: usize| sampler_of.get(i).copied().unwrap_or(0);
    let sampler_values: Vec<Value> = samplers
        .iter()
        .map(|s| {
            let (mag, min) = s.gltf_filters();
            json!({"magFilter": mag, "minFilter": min})
        })
        .collect();
    let mut w = GlbWriter::default();
    let positions: Vec<[f32; 3]> = mesh.positions.iter().map(|p| up.from_world(*p)).collect();
    let pos = w.floats(&positions, "VEC3", true);
    let uv = w.floats(&mesh.uvs, "VEC2", false);
    let mut by_material: BTreeMap<u32, Vec<u32>> = BTreeMap::new();
    for (t, m) in mesh.triangles.iter().zip(&mesh.triangle_materials) {
        by_material.entry(*m).or_default().extend_from_slice(t);
    }
    let primitives: Vec<Value> = by_material
        .iter()
        .map(|(m, idx)| {
            let indices = w.indices(idx);
            json!({"attributes": {"POSITION": pos, "TEXCOORD_0": uv}, "indices": indices, "material": m, "mode": 4})
        })
        .collect();
    let (image_values, textures, basis): (Vec<Value>, Vec<Value>, bool) = match images {
        PageImages::Png => (
            mesh.textures
                .iter()
                .map(|t| json!({"bufferView": w.view(&png_bytes(t), None), "mimeType": "image/png"}))
                .collect(),
            (0..mesh.textures.len())
                .map(|i| json!({"source": i, "sampler": sampler_index(i)}))
                .collect(),
            false,
        ),
        PageImages::Basis(pages) => (
            pages
                .iter()
                .map(|b| json!({"bufferView": w.view(b, None), "mimeType": "image/x-basis"}))
                .collect(),
            (0..pages.len())
                .map(|i| json!({"sampler": sampler_index(i), "extensions": {"GOOGLE_texture_basis": {"source": i}}}))
                .collect(),
            true,
        ),
    };
    let materials: Vec<Value> = mesh
        .materials
        .iter()
        .map(|m: &FlatMaterial| {
            let mut pbr = json!({"baseColorFactor": m.base_color, "metallicFactor": 0.0, "roughnessFactor": 1.0});
            if let Some(t) = m.texture {
                pbr["baseColorTexture"] = json!({"index": t});
            }
            json!({"pbrMetallicRoughness": pbr, "doubleSided": m.double_sided, "extensions": {"KHR_materials_unlit": {}}})
        })
        .collect();
    let mut extensions = vec!["KHR_materials_unlit"];
    if basis {
        extensions.push("GOOGLE_texture_basis");
    }
    let mut doc = json!({
        "asset": {"version": "2.0", "generator": "gamap sim export"},
        "extensionsUsed": extensions,
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0, "name": name}],
        "meshes": [{"primitives": primitives, "name": name}],
        "materials": materials,
        "textures": textures,
        "images": image_values,
        "samplers": sampler_values,
    });
    if basis {
        doc["extensionsRequired"] = json!(["GOOGLE_texture_basis"]);
    }
    w.finish(doc)
}

/// The encoded texture pages of a GLB.
enum PageImages {
    /// PNG, encoded as the GLB is written.
    Png,
    /// `.basis` files, one per page.
    Basis(Vec<Vec<u8>>),
}

/// The render mesh of a scene as a Z-up GLB.
pub fn glb_bytes(scene: &MeshScene) -> Vec<u8> {
    mesh_glb(
        &scene.render,
        UpAxis::Z,
        None,
        &scene.name,
        &PageImages::Png,
    )
}

/// The render mesh of a scene as HM3D's `.basis.glb`: every texture page through `encoder`.
pub fn basis_glb_bytes(scene: &MeshScene, encoder: &BasisEncoder) -> Result<Vec<u8>, ExportError> {
    let pages = scene
        .render
        .textures
        .iter()
        .map(|t| encoder.encode(t))
        .collect::<Result<Vec<_>, _>>()?;
    Ok(basis_glb_of_pages(scene, pages))
}

/// The render mesh of a scene as a `.basis.glb` whose texture pages are `pages` (`.basis`
/// files, one per texture of the mesh, in order).
pub fn basis_glb_of_pages(scene: &MeshScene, pages: Vec<Vec<u8>>) -> Vec<u8> {
    mesh_glb(
        &scene.render,
        UpAxis::Z,
        None,
        &scene.name,
        &PageImages::Basis(pages),
    )
}

/// A distinct, non-black colour per instance id (HM3D's tables use arbitrary colours too).
fn instance_colours(ids: &[u16]) -> BTreeMap<u16, u32> {
    let mut used = std::collections::HashSet::new();
    let mut out = BTreeMap::new();
    for &id in ids {
        let mut h = u32::from(id).wrapping_mul(0x9E37_79B9) ^ 0x5BD1_E995;
        loop {
            h ^= h >> 15;
            h = h.wrapping_mul(0x2C1B_3C6D);
            let c = h & 0xFF_FFFF;
            if c != 0 && used.insert(c) {
                out.insert(id, c);
                break;
            }
        }
    }
    out
}

/// The scene's texture-coded semantic mesh (the render geometry, each triangle's texture
/// coordinates on its instance's texel of a palette; id 0 on black) and its table. `None`
/// for a scene whose instances already come from a semantic mesh.
pub fn semantic_glb_bytes(scene: &MeshScene) -> Option<(Vec<u8>, Vec<SemanticEntry>)> {
    let InstanceSource::Triangles(ids) = &scene.instances else {
        return None;
    };
    let listed: Vec<u16> = scene
        .objects
        .iter()
        .map(|o| o.id)
        .filter(|&i| i != 0)
        .collect();
    let colours = instance_colours(&listed);
    // Palette: texel k + 1 holds object k's colour, texel 0 black.
    const WIDTH: u32 = 256;
    let height = (listed.len() as u32 + 1).div_ceil(WIDTH);
    let mut palette = TextureImage::filled(WIDTH, height, [0, 0, 0, 255]);
    let mut slot: BTreeMap<u16, u32> = BTreeMap::new();
    for (k, id) in listed.iter().enumerate() {
        let s = k as u32 + 1;
        let [_, r, g, b] = colours[id].to_be_bytes();
        let i = 4 * s as usize;
        palette.rgba[i..i + 3].copy_from_slice(&[r, g, b]);
        slot.insert(*id, s);
    }
    let uv_of = |s: u32| {
        [
            ((s % WIDTH) as f32 + 0.5) / WIDTH as f32,
            ((s / WIDTH) as f32 + 0.5) / height as f32,
        ]
    };
    let mut mesh = TriangleMesh {
        materials: vec![FlatMaterial {
            texture: Some(0),
            ..FlatMaterial::default()
        }],
        textures: vec![palette],
        ..TriangleMesh::default()
    };
    // The render mesh's vertices, each with its instance's palette texel; a vertex shared by
    // triangles of two instances is duplicated (a baked house has none, so its semantic mesh
    // keeps the render geometry exactly, which the renderer then rasterizes once).
    mesh.positions = scene.render.positions.clone();
    let mut slot_of_vertex: Vec<Option<u32>> = vec![None; mesh.positions.len()];
    mesh.uvs = vec![[0.0, 0.0]; mesh.positions.len()];
    // In the order the render GLB stores its triangles (grouped by material, see `mesh_glb`),
    // so that both files read back with the same triangle list.
    let mut order: Vec<usize> = (0..scene.render.triangles.len()).collect();
    order.sort_by_key(|&t| scene.render.triangle_materials[t]);
    for t in order {
        let (t, id) = (&scene.render.triangles[t], &ids[t]);
        let s = slot.get(id).copied().unwrap_or(0);
        let tri = t.map(|i| match slot_of_vertex[i as usize] {
            None => {
                slot_of_vertex[i as usize] = Some(s);
                mesh.uvs[i as usize] = uv_of(s);
                i
            }
            Some(own) if own == s => i,
            Some(_) => {
                mesh.positions.push(scene.render.positions[i as usize]);
                mesh.uvs.push(uv_of(s));
                slot_of_vertex.push(Some(s));
                (mesh.positions.len() - 1) as u32
            }
        });
        mesh.triangles.push(tri);
        mesh.triangle_materials.push(0);
    }
    let entries = scene
        .objects
        .iter()
        .filter(|o| o.id != 0)
        .map(|o| SemanticEntry {
            id: o.id,
            colour: colours[&o.id],
            name: o.name.clone(),
            region: o.region,
        })
        .collect();
    Some((
        mesh_glb(
            &mesh,
            UpAxis::Z,
            Some(Sampler {
                magnify: Filter::Nearest,
                minify: Filter::Nearest,
                mipmap: None,
            }),
            &scene.name,
            &PageImages::Png,
        ),
        entries,
    ))
}

/// Writes a built-in house scene as an HM3D scene folder `dir/<stem>.{glb,semantic.glb,
/// semantic.txt}` (`<stem>.basis.glb` with Basis textures).
pub fn export_house(
    scene: &Scene,
    stem: &str,
    dir: &Path,
    params: &BakeParams,
    textures: &TextureFiles,
) -> Result<ExportedScene, ExportError> {
    write_scene(&bake_scene(scene, stem, params), stem, dir, textures)
}

/// Writes a baked scene as `dir/<stem>.{glb or basis.glb,semantic.glb,semantic.txt}`.
fn write_scene(
    mesh: &MeshScene,
    stem: &str,
    dir: &Path,
    textures: &TextureFiles,
) -> Result<ExportedScene, ExportError> {
    let io = |source| ExportError::Scene {
        dir: dir.to_path_buf(),
        source,
    };
    std::fs::create_dir_all(dir).map_err(io)?;
    let (render_name, render_bytes) = match textures {
        TextureFiles::Png => (format!("{stem}.glb"), glb_bytes(mesh)),
        TextureFiles::Basis(encoder) => {
            (format!("{stem}.basis.glb"), basis_glb_bytes(mesh, encoder)?)
        }
    };
    let out = ExportedScene {
        render: dir.join(render_name),
        semantic: dir.join(format!("{stem}.semantic.glb")),
        table: dir.join(format!("{stem}.semantic.txt")),
        triangles: mesh.render.triangles.len(),
        pages: mesh.render.textures.len(),
    };
    std::fs::write(&out.render, render_bytes).map_err(io)?;
    let (semantic, entries) =
        semantic_glb_bytes(mesh).expect("a baked house has per-triangle instances");
    std::fs::write(&out.semantic, semantic).map_err(io)?;
    std::fs::write(&out.table, format_semantic_txt(&entries)).map_err(io)?;
    Ok(out)
}

/// A split's built-in houses written as a habitat dataset: HM3D-shaped scene folders and the
/// episodes in the official layout, ready for `gamap eval --episodes … --scenes-dir …`.
#[derive(Debug)]
pub struct ExportedSplit {
    /// The folder the episodes' scene ids are paths in (`<out>/scene_datasets`).
    pub scenes_dir: PathBuf,
    /// The split file (`<out>/objectnav/<split>/<split>.json.gz`, content files beside it).
    pub split_file: PathBuf,
    /// Each house's seed and files, in seed order.
    pub scenes: Vec<(u64, ExportedScene)>,
    /// How many episodes were written.
    pub episodes: usize,
}

/// Why a split could not be exported.
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    /// A scene folder could not be written.
    #[error("cannot write the scene folder {dir}: {source}")]
    Scene {
        /// The folder.
        dir: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// The episode files could not be written.
    #[error(transparent)]
    Episodes(#[from] crate::episode::EpisodeError),
    /// The Basis encoder could not encode a texture page.
    #[error(
        "the Basis Universal encoder {} could not encode a texture: {why}; install it with scripts/basisu.sh, or name it with --basisu PATH (or GAMAP_BASISU)",
        .program.display()
    )]
    Basis {
        /// The encoder program.
        program: PathBuf,
        /// What went wrong.
        why: String,
    },
}

/// HM3D's scene id for an exported house: `gamap/<split>/<5-digit seed>-house-<seed>/house-<seed>.glb`
/// (HM3D names folders `<index>-<scan id>/<scan id>.glb`; `.basis.glb` with Basis textures).
fn exported_scene_id(split_name: &str, seed: u64, kind: &str, textures: &TextureFiles) -> String {
    let ext = match textures {
        TextureFiles::Png => "glb",
        TextureFiles::Basis(_) => "basis.glb",
    };
    format!("gamap/{split_name}/{seed:05}-{kind}-{seed}/{kind}-{seed}.{ext}")
}

/// Writes the houses `seeds` of `set` (a built-in split called `split_name`) and their
/// episodes under `out`: `scene_datasets/<scene id>` and `objectnav/<split>/`.
pub fn export_split(
    set: &crate::episode::EpisodeSet,
    split_name: &str,
    seeds: &[u64],
    out: &Path,
    params: &BakeParams,
    textures: &TextureFiles,
) -> Result<ExportedSplit, ExportError> {
    use crate::episode::{
        EpisodeSet, habitat_to_world, house_seed, scene_file_stem, world_to_habitat,
    };
    use crate::house::storeyed::storeyed_seed;
    use crate::nav::{NavMesh, NavMeshParams};
    use nalgebra::Point3;
    let scenes_dir = out.join("scene_datasets");
    let mut scenes = Vec::new();
    let mut surfaces = Vec::new();
    // A seed is a multi-storey house where the split's episodes say so.
    let storeyed = |seed: u64| {
        set.episodes
            .iter()
            .any(|e| storeyed_seed(&e.scene_id) == Some(seed))
    };
    let scene_seed = |id: &str| house_seed(id).or_else(|| storeyed_seed(id));
    let kind_of = |seed: u64| if storeyed(seed) { "storeyed" } else { "house" };
    for &seed in seeds {
        let id = exported_scene_id(split_name, seed, kind_of(seed), textures);
        let file = scenes_dir.join(&id);
        let dir = file.parent().unwrap_or(&scenes_dir).to_path_buf();
        let stem = scene_file_stem(&id);
        if storeyed(seed) {
            // Its episodes were drawn on this navmesh already: nothing to lift.
            let house = crate::house::storeyed::generate_storeyed_house(seed);
            let mesh = bake_scene(&house.scene, &stem, params);
            scenes.push((seed, write_scene(&mesh, &stem, &dir, textures)?));
            surfaces.push((id, None));
            continue;
        }
        let house = crate::house::generate_house(seed);
        let mesh = bake_scene(&house.scene, &stem, params);
        let written = write_scene(&mesh, &stem, &dir, textures)?;
        scenes.push((seed, written));
        // HM3D's episode points lie on habitat's navmesh (its generator samples them there):
        // the heights of the built-in points, which stand on the floor, become the navmesh
        // surface's under them (the radius gamap's exports are run with, docs/scene-files.md).
        let surface = NavMesh::build(
            &mesh.render,
            &NavMeshParams {
                agent_radius: 0.15,
                ..NavMeshParams::default()
            },
        )
        .ok();
        surfaces.push((id, surface));
    }
    let subset = EpisodeSet {
        episodes: set
            .episodes
            .iter()
            .filter(|e| scene_seed(&e.scene_id).is_some_and(|s| seeds.contains(&s)))
            .cloned()
            .collect(),
        goals_by_category: set.goals_by_category.clone(),
        scenes: Default::default(),
    };
    let mut exported = subset.with_scene_ids(|old| {
        scene_seed(old).map_or(old.to_string(), |seed| {
            exported_scene_id(split_name, seed, kind_of(seed), textures)
        })
    });
    for (id, surface) in &surfaces {
        let Some(navmesh) = surface else { continue };
        let lift = |p: &mut [f64; 3]| {
            let world = habitat_to_world(*p);
            if let Some(q) = navmesh.snap(&world) {
                *p = world_to_habitat(&Point3::new(world.x, world.y, q.z));
            }
        };
        for e in exported.episodes.iter_mut().filter(|e| e.scene_id == *id) {
            lift(&mut e.start_position);
        }
        let prefix = format!("{}_", id.rsplit('/').next().unwrap_or(id));
        for (_, goals) in exported
            .goals_by_category
            .iter_mut()
            .filter(|(k, _)| k.starts_with(&prefix))
        {
            for v in goals.iter_mut().flat_map(|g| g.view_points.iter_mut()) {
                lift(&mut v.agent_state.position);
            }
        }
    }
    let split_file = out
        .join("objectnav")
        .join(split_name)
        .join(format!("{split_name}.json.gz"));
    exported.save_dataset(&split_file)?;
    Ok(ExportedSplit {
        scenes_dir,
        split_file,
        scenes,
        episodes: exported.episodes.len(),
    })
}
