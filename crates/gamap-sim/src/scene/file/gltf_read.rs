//! glTF 2.0 / GLB into a [`TriangleMesh`].
//!
//! Parsing and index validation are the `gltf` crate's (the maintained glTF reader of the Rust
//! ecosystem, used by Bevy and others; 1.4 with `allow_empty_texture` accepts textures whose
//! image comes from an extension). What it does not do is done here, before it sees the file:
//! the GLB container (so a truncated file is one sentence, not a panic), the required-
//! extension check (HM3D's `GOOGLE_texture_basis` is pre-standard and unknown to the crate),
//! the bounds of every buffer view and accessor against the bytes actually present (the crate's
//! reader slices without checking), buffers and images from files or `data:` URIs, and image
//! decoding: PNG and JPEG with `image`, Basis Universal (`.basis` and KTX2) with `basisu`
//! (pure Rust, byte-exact against the reference transcoder by its tests; the alternative,
//! `basis-universal`, compiles the C++ encoder and reads no KTX2).

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

use base64::Engine as _;
use serde_json::Value;

use super::SceneFileError;
use crate::scene::mesh::{
    FlatMaterial, Sampler, SceneObject, TextureImage, TriangleMesh, UpAxis, category_of_name,
};

/// Required extensions this reader implements. `KHR_materials_unlit` changes nothing for the
/// flat shader; the two Basis extensions name the texture's image.
const SUPPORTED_REQUIRED: [&str; 3] = [
    "KHR_texture_basisu",
    "GOOGLE_texture_basis",
    "KHR_materials_unlit",
];

/// Largest buffer or image file read.
const MAX_RESOURCE_BYTES: u64 = 4 << 30;

/// Most vertices a scene may hold (HM3D's largest scans have a few million).
const MAX_VERTICES: usize = 1 << 26;

/// Most elements an accessor without a buffer view may declare (it reads as zeros).
const MAX_IMPLICIT_ELEMENTS: usize = 1 << 24;

/// Deepest node hierarchy followed (glTF has no limit; a cycle would recurse forever).
const MAX_NODE_DEPTH: usize = 256;

/// A glTF file's triangles, with one object per node that has a mesh.
#[derive(Debug)]
pub struct GltfMesh {
    /// The triangles, world frame.
    pub mesh: TriangleMesh,
    /// The object (1-based node-with-mesh number) of each triangle.
    pub node_of_triangle: Vec<u16>,
    /// One object per node with a mesh, named after the node (or its mesh).
    pub node_objects: Vec<SceneObject>,
}

/// Reads a `.glb` or `.gltf` file; external buffers and images are looked up beside it.
pub fn read_gltf(path: &Path, up: UpAxis) -> Result<GltfMesh, SceneFileError> {
    let bytes = std::fs::read(path).map_err(|error| SceneFileError::Io {
        path: path.to_path_buf(),
        error,
    })?;
    read_gltf_bytes(&bytes, path.parent(), path, up)
}

/// Reads glTF bytes; `base_dir` is where relative URIs point (`None`: only embedded data),
/// `path` names the file in messages.
pub fn read_gltf_bytes(
    bytes: &[u8],
    base_dir: Option<&Path>,
    path: &Path,
    up: UpAxis,
) -> Result<GltfMesh, SceneFileError> {
    let malformed = |message: String| SceneFileError::Malformed {
        path: path.to_path_buf(),
        message,
    };
    let (json_bytes, bin) = if bytes.starts_with(b"glTF") {
        split_glb(bytes).map_err(malformed)?
    } else {
        (bytes, None)
    };
    let mut json: Value = serde_json::from_slice(json_bytes)
        .map_err(|e| malformed(format!("its JSON does not parse ({e})")))?;
    let basis_sources = prepare_json(&mut json, path)?;
    let root: gltf::json::Root = serde_json::from_value(json)
        .map_err(|e| malformed(format!("its JSON is not a glTF document ({e})")))?;
    let doc = gltf::Document::from_json(root).map_err(|e| match e {
        gltf::Error::Validation(errors) => malformed(format!(
            "it fails glTF validation: {}",
            errors
                .iter()
                .take(3)
                .map(|(p, e)| format!("{} {e}", p.as_str()))
                .collect::<Vec<_>>()
                .join("; ")
        )),
        other => malformed(other.to_string()),
    })?;
    let buffers = load_buffers(&doc, bin, base_dir, path)?;
    check_bounds(&doc, &buffers).map_err(malformed)?;
    let mut images = ImageCache {
        doc: &doc,
        buffers: &buffers,
        base_dir,
        path,
        basis_sources: &basis_sources,
        decoded: HashMap::new(),
        textures: Vec::new(),
    };
    read_scene(&doc, &buffers, &mut images, up, path)
}

/// The JSON and BIN chunks of a GLB, checked against the bytes present.
fn split_glb(bytes: &[u8]) -> Result<(&[u8], Option<&[u8]>), String> {
    let u32_at = |i: usize| -> Option<u32> {
        Some(u32::from_le_bytes(bytes.get(i..i + 4)?.try_into().ok()?))
    };
    let truncated = |what: &str| format!("the GLB is truncated ({what}); copy the file again");
    let version = u32_at(4).ok_or_else(|| truncated("no header"))?;
    if version != 2 {
        return Err(format!("GLB version {version} (only glTF 2.0 is read)"));
    }
    let declared = u32_at(8).ok_or_else(|| truncated("no header"))? as usize;
    if declared > bytes.len() {
        return Err(truncated(&format!(
            "its header says {declared} bytes, the file has {}",
            bytes.len()
        )));
    }
    let mut at = 12;
    let mut chunks = Vec::new();
    while at + 8 <= declared {
        let len = u32_at(at).ok_or_else(|| truncated("a chunk header"))? as usize;
        let kind = u32_at(at + 4).ok_or_else(|| truncated("a chunk header"))?;
        let body = bytes
            .get(at + 8..at + 8 + len)
            .filter(|_| at + 8 + len <= declared)
            .ok_or_else(|| truncated(&format!("a chunk of {len} bytes at byte {at}")))?;
        chunks.push((kind, body));
        at += 8 + len;
    }
    const JSON: u32 = 0x4E4F_534A;
    const BIN: u32 = 0x004E_4942;
    match chunks.first() {
        Some((JSON, json)) => Ok((json, chunks.get(1).filter(|c| c.0 == BIN).map(|c| c.1))),
        _ => Err("the GLB's first chunk is not JSON".into()),
    }
}

/// Refuses unknown required extensions, hides the Basis ones from the validator (their
/// textures have no core `source`), and returns each texture's Basis image index.
fn prepare_json(json: &mut Value, path: &Path) -> Result<BTreeMap<usize, usize>, SceneFileError> {
    if let Some(required) = json.get("extensionsRequired").and_then(Value::as_array) {
        for ext in required {
            let name = ext.as_str().unwrap_or_default();
            if !SUPPORTED_REQUIRED.contains(&name) {
                return Err(SceneFileError::UnsupportedExtension {
                    path: path.to_path_buf(),
                    extension: name.to_string(),
                });
            }
        }
    }
    for key in ["extensionsRequired", "extensionsUsed"] {
        if let Some(list) = json.get_mut(key).and_then(Value::as_array_mut) {
            list.retain(|e| e.as_str() != Some("GOOGLE_texture_basis"));
        }
    }
    // gltf-json's validation hooks index accessors by these references before checking them.
    let accessor_count = json
        .get("accessors")
        .and_then(Value::as_array)
        .map_or(0, Vec::len);
    let primitives: Vec<&Value> = json
        .get("meshes")
        .and_then(Value::as_array)
        .into_iter()
        .flatten()
        .filter_map(|m| m.get("primitives").and_then(Value::as_array))
        .flatten()
        .collect();
    let positions: Vec<u64> = primitives
        .iter()
        .filter_map(|p| p.pointer("/attributes/POSITION").and_then(Value::as_u64))
        .collect();
    for p in &primitives {
        let refs = p
            .get("attributes")
            .and_then(Value::as_object)
            .into_iter()
            .flat_map(|a| a.values())
            .chain(p.get("indices"));
        for r in refs {
            if r.as_u64().is_none_or(|i| (i as usize) >= accessor_count) {
                return Err(SceneFileError::Malformed {
                    path: path.to_path_buf(),
                    message: format!(
                        "a mesh primitive names accessor {r}, and the file has {accessor_count}"
                    ),
                });
            }
        }
    }
    // The crate's `Image::source` unwraps these: an image from a buffer view names its MIME
    // type (images are recognised by their bytes here, so any name serves), and an image has
    // one of the two sources.
    if let Some(images) = json.get_mut("images").and_then(Value::as_array_mut) {
        for (i, image) in images.iter_mut().enumerate() {
            let Some(image) = image.as_object_mut() else {
                continue;
            };
            match (image.contains_key("bufferView"), image.contains_key("uri")) {
                (true, _) => {
                    image
                        .entry("mimeType")
                        .or_insert_with(|| Value::from("application/octet-stream"));
                }
                (false, true) => {}
                (false, false) => {
                    return Err(SceneFileError::Malformed {
                        path: path.to_path_buf(),
                        message: format!("image {i} has neither a uri nor a bufferView"),
                    });
                }
            }
        }
    }
    // The spec requires POSITION accessors to carry min/max and the validator enforces it;
    // files in the wild omit them (assimp's test files do) and nothing here reads them, so
    // missing bounds are filled with a placeholder rather than refusing the file.
    if let Some(accessors) = json.get_mut("accessors").and_then(Value::as_array_mut) {
        for i in positions {
            if let Some(a) = accessors.get_mut(i as usize).and_then(Value::as_object_mut) {
                for key in ["min", "max"] {
                    a.entry(key)
                        .or_insert_with(|| serde_json::json!([0.0, 0.0, 0.0]));
                }
            }
        }
    }
    let mut sources = BTreeMap::new();
    if let Some(textures) = json.get("textures").and_then(Value::as_array) {
        for (i, t) in textures.iter().enumerate() {
            for ext in ["KHR_texture_basisu", "GOOGLE_texture_basis"] {
                if let Some(s) = t
                    .pointer(&format!("/extensions/{ext}/source"))
                    .and_then(Value::as_u64)
                {
                    sources.insert(i, s as usize);
                }
            }
        }
    }
    Ok(sources)
}

/// Bytes of a `data:` URI, or of a file relative to `base_dir`.
fn uri_bytes(uri: &str, base_dir: Option<&Path>) -> Result<Vec<u8>, String> {
    if let Some(rest) = uri.strip_prefix("data:") {
        let (_, data) = rest
            .split_once(";base64,")
            .ok_or("a data URI that is not base64")?;
        return base64::engine::general_purpose::STANDARD
            .decode(data)
            .map_err(|e| format!("its base64 does not decode ({e})"));
    }
    let base = base_dir.ok_or("an external file, and the bytes came without a folder")?;
    let relative = PathBuf::from(percent_decode(uri));
    // glTF URIs are relative references; an absolute path or `..` would read files the
    // scene does not own (and /dev/zero forever).
    if relative.is_absolute()
        || relative.components().any(|c| {
            !matches!(
                c,
                std::path::Component::Normal(_) | std::path::Component::CurDir
            )
        })
    {
        return Err(format!(
            "'{uri}' is not a relative path inside the scene's folder"
        ));
    }
    let file = base.join(relative);
    let meta = std::fs::metadata(&file).map_err(|e| format!("{}: {e}", file.display()))?;
    if !meta.is_file() || meta.len() > MAX_RESOURCE_BYTES {
        return Err(format!(
            "{} is not a regular file of at most 4 GiB",
            file.display()
        ));
    }
    std::fs::read(&file).map_err(|e| format!("{}: {e}", file.display()))
}

/// `%20` and the like in URIs (glTF URIs are percent-encoded).
fn percent_decode(s: &str) -> String {
    let b = s.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        let hex = b
            .get(i + 1..i + 3)
            .and_then(|h| std::str::from_utf8(h).ok())
            .and_then(|h| u8::from_str_radix(h, 16).ok());
        match (b[i], hex) {
            (b'%', Some(v)) => {
                out.push(v);
                i += 3;
            }
            (c, _) => {
                out.push(c);
                i += 1;
            }
        }
    }
    String::from_utf8_lossy(&out).into_owned()
}

fn load_buffers(
    doc: &gltf::Document,
    bin: Option<&[u8]>,
    base_dir: Option<&Path>,
    path: &Path,
) -> Result<Vec<Vec<u8>>, SceneFileError> {
    doc.buffers()
        .map(|b| {
            let missing = |message: String| SceneFileError::MissingResource {
                path: path.to_path_buf(),
                what: format!("buffer {}", b.index()),
                message,
            };
            let data = match b.source() {
                gltf::buffer::Source::Bin => bin
                    .map(<[u8]>::to_vec)
                    .ok_or_else(|| missing("the GLB has no BIN chunk".into()))?,
                gltf::buffer::Source::Uri(uri) => uri_bytes(uri, base_dir).map_err(missing)?,
            };
            if data.len() < b.length() {
                return Err(missing(format!(
                    "it declares {} bytes and has {}",
                    b.length(),
                    data.len()
                )));
            }
            Ok(data)
        })
        .collect()
}

/// Every buffer view inside its buffer and every accessor inside its view, so reading cannot
/// slice past the data.
fn check_bounds(doc: &gltf::Document, buffers: &[Vec<u8>]) -> Result<(), String> {
    for v in doc.views() {
        let end = v.offset().checked_add(v.length());
        if end.is_none_or(|e| e > buffers[v.buffer().index()].len()) {
            return Err(format!(
                "buffer view {} reaches past the end of buffer {}",
                v.index(),
                v.buffer().index()
            ));
        }
    }
    for a in doc.accessors() {
        let check = |view: gltf::buffer::View, offset: usize, count: usize, size: usize| {
            let stride = view.stride().unwrap_or(size);
            if stride < size {
                return Err(format!(
                    "accessor {} has {size}-byte elements in buffer view {} of stride {stride}",
                    a.index(),
                    view.index()
                ));
            }
            let need = if count == 0 {
                Some(0)
            } else {
                stride
                    .checked_mul(count - 1)
                    .and_then(|s| s.checked_add(size))
                    .and_then(|s| s.checked_add(offset))
            };
            if need.is_none_or(|n| n > view.length()) {
                Err(format!(
                    "accessor {} reaches past the end of buffer view {}",
                    a.index(),
                    view.index()
                ))
            } else {
                Ok(())
            }
        };
        if let Some(view) = a.view() {
            check(view, a.offset(), a.count(), a.size())?;
        } else if a.count() > MAX_IMPLICIT_ELEMENTS {
            // An accessor without data is all zeros, as many as it says: bound what it may
            // make the reader allocate.
            return Err(format!(
                "accessor {} declares {} elements and holds no data",
                a.index(),
                a.count()
            ));
        }
        if let Some(sparse) = a.sparse() {
            let idx = sparse.indices();
            let idx_size = match idx.index_type() {
                gltf::accessor::sparse::IndexType::U8 => 1,
                gltf::accessor::sparse::IndexType::U16 => 2,
                gltf::accessor::sparse::IndexType::U32 => 4,
            };
            check(idx.view(), idx.offset(), sparse.count(), idx_size)?;
            let values = sparse.values();
            check(values.view(), values.offset(), sparse.count(), a.size())?;
        }
    }
    Ok(())
}

/// Decodes each image once, on first use, and numbers the textures of the mesh.
struct ImageCache<'a> {
    doc: &'a gltf::Document,
    buffers: &'a [Vec<u8>],
    base_dir: Option<&'a Path>,
    path: &'a Path,
    basis_sources: &'a BTreeMap<usize, usize>,
    /// (glTF image index, sampler) → mesh texture index.
    decoded: HashMap<(usize, Sampler), usize>,
    textures: Vec<TextureImage>,
}

impl ImageCache<'_> {
    /// The mesh texture of glTF texture `texture`, decoding its image if needed; `None` for a
    /// texture without an image.
    fn texture(&mut self, texture: &gltf::Texture) -> Result<Option<usize>, SceneFileError> {
        let image = match texture.source() {
            Some(img) => img.index(),
            None => match self.basis_sources.get(&texture.index()) {
                Some(&i) => i,
                None => return Ok(None),
            },
        };
        let gltf_sampler = texture.sampler();
        let sampler = Sampler::from_gltf(
            gltf_sampler.mag_filter().map(|f| f.as_gl_enum()),
            gltf_sampler.min_filter().map(|f| f.as_gl_enum()),
        )
        .ok_or_else(|| SceneFileError::Malformed {
            path: self.path.to_path_buf(),
            message: format!(
                "texture {}'s sampler has a filter glTF does not define",
                texture.index()
            ),
        })?;
        if let Some(&t) = self.decoded.get(&(image, sampler)) {
            return Ok(Some(t));
        }
        let img = self
            .doc
            .images()
            .nth(image)
            .ok_or_else(|| SceneFileError::Malformed {
                path: self.path.to_path_buf(),
                message: format!(
                    "texture {} names image {image}, which it lacks",
                    texture.index()
                ),
            })?;
        let (bytes, label) = match img.source() {
            gltf::image::Source::View { view, .. } => {
                let b = &self.buffers[view.buffer().index()];
                (
                    b[view.offset()..view.offset() + view.length()].to_vec(),
                    format!("image {image}"),
                )
            }
            gltf::image::Source::Uri { uri, .. } => {
                let label = if uri.starts_with("data:") {
                    format!("image {image}")
                } else {
                    format!("image {image} ({uri})")
                };
                let bytes = uri_bytes(uri, self.base_dir).map_err(|message| {
                    SceneFileError::MissingResource {
                        path: self.path.to_path_buf(),
                        what: label.clone(),
                        message,
                    }
                })?;
                (bytes, label)
            }
        };
        let (mut decoded, file_levels) =
            decode_image_levels(&bytes).map_err(|message| SceneFileError::MissingResource {
                path: self.path.to_path_buf(),
                what: label,
                message,
            })?;
        decoded.sampler = sampler;
        if file_levels == Some(1) {
            // A compressed texture of one level is all habitat-sim uploads (it makes mip-maps
            // only for uncompressed images), so every filter reads level 0.
            decoded.sampler.mipmap = None;
        }
        self.textures.push(decoded);
        let t = self.textures.len() - 1;
        self.decoded.insert((image, sampler), t);
        Ok(Some(t))
    }
}

/// PNG, JPEG, `.basis` or KTX2 bytes to RGBA8 (mip 0), by their magic numbers, with the
/// number of mip levels a compressed (Basis) file holds; `None` for PNG and JPEG (one level,
/// from which a renderer makes the rest). For a Basis file of several levels the renderer
/// makes its own from level 0, box-filtered (the encoder's filter differs slightly).
fn decode_image_levels(bytes: &[u8]) -> Result<(TextureImage, Option<u32>), String> {
    const KTX2: &[u8] = &[0xAB, b'K', b'T', b'X', b' ', b'2', b'0', 0xBB];
    let basis = bytes.starts_with(b"sB") || bytes.starts_with(KTX2);
    if basis {
        let t = basisu::Transcoder::new(bytes)
            .map_err(|e| format!("the Basis texture does not decode ({e:?})"))?;
        let levels = t.level_count();
        let info = t
            .image_level_info(0)
            .map_err(|e| format!("the Basis texture has no level 0 ({e:?})"))?;
        let rgba = t
            .transcode(0, basisu::TargetFormat::Rgba32, basisu::DecodeFlags::NONE)
            .map_err(|e| format!("the Basis texture does not transcode ({e:?})"))?;
        return Ok((checked_image(info.width, info.height, rgba)?, Some(levels)));
    }
    let img = image::load_from_memory(bytes)
        .map_err(|e| format!("the image does not decode as PNG or JPEG ({e})"))?;
    let rgba = img.to_rgba8();
    Ok((
        checked_image(rgba.width(), rgba.height(), rgba.into_raw())?,
        None,
    ))
}

fn checked_image(width: u32, height: u32, rgba: Vec<u8>) -> Result<TextureImage, String> {
    if width == 0 || height == 0 || rgba.len() != 4 * width as usize * height as usize {
        return Err(format!(
            "the image decodes to {width}×{height} with {} bytes",
            rgba.len()
        ));
    }
    Ok(TextureImage {
        width,
        height,
        rgba,
        sampler: Sampler::default(),
    })
}

type Mat4 = [[f32; 4]; 4];

fn mul(a: &Mat4, b: &Mat4) -> Mat4 {
    // Column-major: (a·b)[c][r] = Σ_k a[k][r] · b[c][k].
    let mut m = [[0.0; 4]; 4];
    for (c, col) in m.iter_mut().enumerate() {
        for (r, v) in col.iter_mut().enumerate() {
            *v = (0..4).map(|k| a[k][r] * b[c][k]).sum();
        }
    }
    m
}

fn apply(m: &Mat4, p: [f32; 3]) -> [f32; 3] {
    [0, 1, 2].map(|r| m[0][r] * p[0] + m[1][r] * p[1] + m[2][r] * p[2] + m[3][r])
}

fn det3(m: &Mat4) -> f32 {
    m[0][0] * (m[1][1] * m[2][2] - m[2][1] * m[1][2])
        - m[1][0] * (m[0][1] * m[2][2] - m[2][1] * m[0][2])
        + m[2][0] * (m[0][1] * m[1][2] - m[1][1] * m[0][2])
}

const IDENTITY: Mat4 = [
    [1.0, 0.0, 0.0, 0.0],
    [0.0, 1.0, 0.0, 0.0],
    [0.0, 0.0, 1.0, 0.0],
    [0.0, 0.0, 0.0, 1.0],
];

/// Walks the default scene (or the first, or every root node when the file has no scene) and
/// gathers each mesh primitive's triangles in world coordinates.
fn read_scene(
    doc: &gltf::Document,
    buffers: &[Vec<u8>],
    images: &mut ImageCache,
    up: UpAxis,
    path: &Path,
) -> Result<GltfMesh, SceneFileError> {
    let malformed = |message: String| SceneFileError::Malformed {
        path: path.to_path_buf(),
        message,
    };
    let roots: Vec<gltf::Node> = match doc.default_scene().or_else(|| doc.scenes().next()) {
        Some(scene) => scene.nodes().collect(),
        None => {
            let children: std::collections::HashSet<usize> = doc
                .nodes()
                .flat_map(|n| n.children().map(|c| c.index()).collect::<Vec<_>>())
                .collect();
            doc.nodes()
                .filter(|n| !children.contains(&n.index()))
                .collect()
        }
    };
    let mut out = GltfMesh {
        mesh: TriangleMesh::default(),
        node_of_triangle: Vec::new(),
        node_objects: Vec::new(),
    };
    let mut material_index: HashMap<Option<usize>, u32> = HashMap::new();
    let mut shared_vertices: HashMap<(usize, Option<usize>, Option<usize>), u32> = HashMap::new();
    let mut visited = vec![false; doc.nodes().count()];
    let mut stack: Vec<(gltf::Node, Mat4, usize)> =
        roots.into_iter().rev().map(|n| (n, IDENTITY, 0)).collect();
    while let Some((node, parent, depth)) = stack.pop() {
        if std::mem::replace(&mut visited[node.index()], true) {
            return Err(malformed(format!(
                "node {} appears twice in the hierarchy (glTF nodes form trees)",
                node.index()
            )));
        }
        if depth > MAX_NODE_DEPTH {
            return Err(malformed(format!(
                "the node hierarchy is deeper than {MAX_NODE_DEPTH}"
            )));
        }
        let world = mul(&parent, &node.transform().matrix());
        for child in node.children().collect::<Vec<_>>().into_iter().rev() {
            stack.push((child, world, depth + 1));
        }
        let Some(mesh) = node.mesh() else { continue };
        let object = u16::try_from(out.node_objects.len() + 1)
            .map_err(|_| malformed("more than 65,535 nodes with meshes".into()))?;
        let name = node
            .name()
            .or(mesh.name())
            .map_or_else(|| format!("node {}", node.index()), str::to_string);
        out.node_objects.push(SceneObject {
            id: object,
            category: category_of_name(&name),
            name,
            region: -1,
        });
        let flip = det3(&world) < 0.0;
        for prim in mesh.primitives() {
            let mode = prim.mode();
            if !matches!(
                mode,
                gltf::mesh::Mode::Triangles
                    | gltf::mesh::Mode::TriangleStrip
                    | gltf::mesh::Mode::TriangleFan
            ) {
                continue; // points and lines have no surface to see
            }
            check_attribute_types(&prim)
                .map_err(|m| malformed(format!("mesh {}: {m}", mesh.index())))?;
            let reader = prim.reader(|b| buffers.get(b.index()).map(Vec::as_slice));
            let Some(positions) = reader.read_positions() else {
                return Err(malformed(format!(
                    "a primitive of mesh {} has no POSITION attribute",
                    mesh.index()
                )));
            };
            let positions: Vec<[f32; 3]> = positions.collect();
            let material = prim.material();
            let info = material.pbr_metallic_roughness().base_color_texture();
            let uv_set = info.as_ref().map_or(0, |i| i.tex_coord());
            let uvs: Vec<[f32; 2]> = match reader.read_tex_coords(uv_set) {
                Some(t) => t.into_f32().collect(),
                None => vec![[0.0, 0.0]; positions.len()],
            };
            if uvs.iter().flatten().any(|v| !v.is_finite()) {
                return Err(malformed(format!(
                    "mesh {} has a texture coordinate that is not a finite number",
                    mesh.index()
                )));
            }
            if uvs.len() != positions.len() {
                return Err(malformed(format!(
                    "mesh {}: {} texture coordinates for {} positions",
                    mesh.index(),
                    uvs.len(),
                    positions.len()
                )));
            }
            let indices: Vec<u32> = match reader.read_indices() {
                Some(i) => i.into_u32().collect(),
                None => (0..positions.len() as u32).collect(),
            };
            if let Some(bad) = indices.iter().find(|&&i| i as usize >= positions.len()) {
                return Err(malformed(format!(
                    "mesh {} has index {bad}, beyond its {} vertices",
                    mesh.index(),
                    positions.len()
                )));
            }
            let key = material.index();
            let mat = match material_index.get(&key) {
                Some(&m) => m,
                None => {
                    let texture = match &info {
                        Some(i) => images.texture(&i.texture())?,
                        None => None,
                    };
                    out.mesh.materials.push(FlatMaterial {
                        base_color: material.pbr_metallic_roughness().base_color_factor(),
                        texture,
                        double_sided: material.double_sided(),
                    });
                    let m = (out.mesh.materials.len() - 1) as u32;
                    material_index.insert(key, m);
                    m
                }
            };
            // Primitives of one node that share their vertex accessors share the vertices
            // (exporters write one vertex array and an index list per material).
            let key = (
                node.index(),
                prim.get(&gltf::Semantic::Positions).map(|a| a.index()),
                prim.get(&gltf::Semantic::TexCoords(uv_set))
                    .map(|a| a.index()),
            );
            let v0 = match shared_vertices.get(&key) {
                Some(&v0) => v0,
                None => {
                    if out.mesh.positions.len() + positions.len() > MAX_VERTICES {
                        return Err(malformed(format!(
                            "the scene has more than {MAX_VERTICES} vertices"
                        )));
                    }
                    let v0 = out.mesh.positions.len() as u32;
                    for p in &positions {
                        let w = up.to_world(apply(&world, *p));
                        if !w.iter().all(|v| v.is_finite()) {
                            return Err(malformed(format!(
                                "mesh {} has a vertex that is not a finite point",
                                mesh.index()
                            )));
                        }
                        out.mesh.positions.push(w);
                    }
                    out.mesh.uvs.extend(uvs);
                    shared_vertices.insert(key, v0);
                    v0
                }
            };
            for mut t in triangles(mode, &indices) {
                if flip {
                    t.swap(1, 2);
                }
                out.mesh.triangles.push(t.map(|i| i + v0));
                out.mesh.triangle_materials.push(mat);
                out.node_of_triangle.push(object);
            }
        }
    }
    out.mesh.textures = std::mem::take(&mut images.textures);
    Ok(out)
}

/// The accessor types the reader can read (glTF 2.0 §3.7.2.1): POSITION VEC3 float; texture
/// coordinates VEC2 float or normalized unsigned byte/short; indices unsigned scalars. The
/// `gltf` reader assumes them and would panic on others.
fn check_attribute_types(prim: &gltf::Primitive) -> Result<(), String> {
    use gltf::accessor::{DataType, Dimensions};
    for (semantic, a) in prim.attributes() {
        let ok = match semantic {
            gltf::Semantic::Positions => {
                a.dimensions() == Dimensions::Vec3 && a.data_type() == DataType::F32
            }
            gltf::Semantic::TexCoords(_) => {
                a.dimensions() == Dimensions::Vec2
                    && match a.data_type() {
                        DataType::F32 => true,
                        DataType::U8 | DataType::U16 => a.normalized(),
                        _ => false,
                    }
            }
            _ => true,
        };
        if !ok {
            return Err(format!(
                "its {semantic:?} accessor {} is {:?} {:?}, which glTF does not allow",
                a.index(),
                a.dimensions(),
                a.data_type()
            ));
        }
    }
    if let Some(a) = prim.indices()
        && !(a.dimensions() == Dimensions::Scalar
            && matches!(a.data_type(), DataType::U8 | DataType::U16 | DataType::U32))
    {
        return Err(format!(
            "its index accessor {} is {:?} {:?}, not unsigned integers",
            a.index(),
            a.dimensions(),
            a.data_type()
        ));
    }
    Ok(())
}

/// The triangles of a primitive's index list.
fn triangles(mode: gltf::mesh::Mode, idx: &[u32]) -> Vec<[u32; 3]> {
    match mode {
        gltf::mesh::Mode::TriangleStrip => (2..idx.len())
            .map(|i| {
                if i % 2 == 0 {
                    [idx[i - 2], idx[i - 1], idx[i]]
                } else {
                    [idx[i - 1], idx[i - 2], idx[i]]
                }
            })
            .collect(),
        gltf::mesh::Mode::TriangleFan => (2..idx.len())
            .map(|i| [idx[0], idx[i - 1], idx[i]])
            .collect(),
        _ => idx.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn strips_and_fans_become_the_triangles_the_spec_draws() {
        // glTF 2.0 §3.7.2.1: strip triangle i is (i, i+1, i+2) with every other one reversed
        // to keep the winding; fan triangle i is (0, i+1, i+2).
        let idx = [0, 1, 2, 3, 4];
        assert_eq!(
            triangles(gltf::mesh::Mode::TriangleStrip, &idx),
            vec![[0, 1, 2], [2, 1, 3], [2, 3, 4]]
        );
        assert_eq!(
            triangles(gltf::mesh::Mode::TriangleFan, &idx),
            vec![[0, 1, 2], [0, 2, 3], [0, 3, 4]]
        );
        assert_eq!(
            triangles(gltf::mesh::Mode::Triangles, &idx),
            vec![[0, 1, 2]]
        );
    }

    #[test]
    fn node_transforms_compose_parent_first() {
        // Parent translates by (1, 0, 0); child scales by 2: a child point (1, 0, 0) lands at 3.
        let mut t = IDENTITY;
        t[3][0] = 1.0;
        let mut s = IDENTITY;
        s[0][0] = 2.0;
        assert_eq!(apply(&mul(&t, &s), [1.0, 0.0, 0.0]), [3.0, 0.0, 0.0]);
        assert!(det3(&s) > 0.0);
        s[1][1] = -1.0;
        assert!(det3(&s) < 0.0);
    }

    #[test]
    fn percent_escapes_decode_and_bad_ones_stay() {
        assert_eq!(percent_decode("my%20wall.png"), "my wall.png");
        assert_eq!(percent_decode("100%"), "100%");
        assert_eq!(percent_decode("%zz"), "%zz");
    }

    #[test]
    fn truncated_and_foreign_glb_containers_are_refused_with_a_reason() {
        assert!(split_glb(b"glTF").unwrap_err().contains("truncated"));
        let mut glb = b"glTF".to_vec();
        glb.extend(2u32.to_le_bytes());
        glb.extend(1000u32.to_le_bytes());
        assert!(split_glb(&glb).unwrap_err().contains("says 1000 bytes"));
        let mut v1 = b"glTF".to_vec();
        v1.extend(1u32.to_le_bytes());
        v1.extend(12u32.to_le_bytes());
        assert!(split_glb(&v1).unwrap_err().contains("version 1"));
    }
}
