//! A scene as triangles: the form a scene file gives (HM3D, any glTF), and the form a built-in
//! house takes when exported (`render::bake`). Everything after loading — the textured
//! renderer, semantic ground truth, the exporter — reads this type and never the file.
//!
//! Frame: gamap's world (Z up, metres), which is also HM3D's file frame; a Y-up glTF is turned
//! into it at load ([`UpAxis`]).

use std::collections::HashMap;

use gamap_task::task::Category;

/// Which file axis points up. HM3D's scene files are Z-up (its scene-dataset config says
/// `up = +Z`); the glTF standard is Y-up.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum UpAxis {
    /// The file's +Z is up (HM3D, MP3D, gamap exports): coordinates are taken as they are.
    Z,
    /// The file's +Y is up (glTF's convention): file `(x, y, z)` becomes world `(x, -z, y)`.
    Y,
}

impl std::str::FromStr for UpAxis {
    type Err = String;

    /// `z` or `y` (either case), as `--up` takes it.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "z" | "Z" => Ok(UpAxis::Z),
            "y" | "Y" => Ok(UpAxis::Y),
            other => Err(format!("--up takes z or y, not '{other}'")),
        }
    }
}

impl UpAxis {
    /// World point of a file point.
    pub fn to_world(self, p: [f32; 3]) -> [f32; 3] {
        match self {
            UpAxis::Z => p,
            UpAxis::Y => [p[0], -p[2], p[1]],
        }
    }

    /// File point of a world point (the inverse of [`UpAxis::to_world`]).
    pub fn from_world(self, p: [f32; 3]) -> [f32; 3] {
        match self {
            UpAxis::Z => p,
            UpAxis::Y => [p[0], p[2], -p[1]],
        }
    }
}

/// How texels are read at one mip level, or which level(s) are read (glTF's sampler filters).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Filter {
    /// The nearest texel, or the nearest level.
    Nearest,
    /// The four nearest texels blended, or the two nearest levels blended.
    Linear,
}

/// How a texture is sampled: glTF's `sampler`, as habitat-sim reads it (Magnum's glTF importer;
/// `ResourceManager::loadTextures` passes its filters to the GPU texture).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Sampler {
    /// Where a texel covers more than a pixel (`magFilter`).
    pub magnify: Filter,
    /// Where a pixel covers more than a texel, within a level (`minFilter`'s first half).
    pub minify: Filter,
    /// Which mip levels a minified pixel reads; `None` = level 0 only (`minFilter` NEAREST or
    /// LINEAR, or a texture that has only level 0).
    pub mipmap: Option<Filter>,
}

impl Default for Sampler {
    /// Bilinear at level 0: how gamap's own textures are read (its exports write LINEAR).
    fn default() -> Self {
        Sampler {
            magnify: Filter::Linear,
            minify: Filter::Linear,
            mipmap: None,
        }
    }
}

impl Sampler {
    /// Trilinear: bilinear within the two nearest mip levels, blended (`LINEAR_MIPMAP_LINEAR`).
    pub const TRILINEAR: Sampler = Sampler {
        magnify: Filter::Linear,
        minify: Filter::Linear,
        mipmap: Some(Filter::Linear),
    };

    /// A texture that names no sampler: Magnum's importer gives it linear filters and linear
    /// mip selection (glTF leaves the choice to the implementation).
    pub const GLTF_UNSET: Sampler = Sampler::TRILINEAR;

    /// The sampler of glTF's `magFilter` / `minFilter` values (WebGL enums); an absent value
    /// is Magnum's default (linear, linear mip selection). `None` for a value glTF does not
    /// define.
    pub fn from_gltf(mag_filter: Option<u32>, min_filter: Option<u32>) -> Option<Sampler> {
        use Filter::{Linear, Nearest};
        let magnify = match mag_filter {
            None | Some(9729) => Linear,
            Some(9728) => Nearest,
            Some(_) => return None,
        };
        let (minify, mipmap) = match min_filter {
            None | Some(9987) => (Linear, Some(Linear)),
            Some(9728) => (Nearest, None),
            Some(9729) => (Linear, None),
            Some(9984) => (Nearest, Some(Nearest)),
            Some(9985) => (Linear, Some(Nearest)),
            Some(9986) => (Nearest, Some(Linear)),
            Some(_) => return None,
        };
        Some(Sampler {
            magnify,
            minify,
            mipmap,
        })
    }

    /// glTF's `magFilter` and `minFilter` values of this sampler.
    pub fn gltf_filters(&self) -> (u32, u32) {
        use Filter::{Linear, Nearest};
        let mag = match self.magnify {
            Nearest => 9728,
            Linear => 9729,
        };
        let min = match (self.minify, self.mipmap) {
            (Nearest, None) => 9728,
            (Linear, None) => 9729,
            (Nearest, Some(Nearest)) => 9984,
            (Linear, Some(Nearest)) => 9985,
            (Nearest, Some(Linear)) => 9986,
            (Linear, Some(Linear)) => 9987,
        };
        (mag, min)
    }
}

/// An RGBA8 image in sRGB, mip level 0, rows top to bottom (glTF's UV origin is the top-left),
/// and how it is sampled.
#[derive(Clone, Debug, PartialEq)]
pub struct TextureImage {
    /// Width in texels.
    pub width: u32,
    /// Height in texels.
    pub height: u32,
    /// `4 · width · height` bytes.
    pub rgba: Vec<u8>,
    /// Filters (the renderer makes the mip levels a mip-mapped sampler reads).
    pub sampler: Sampler,
}

impl TextureImage {
    /// A `width × height` image of one colour.
    pub fn filled(width: u32, height: u32, rgba: [u8; 4]) -> TextureImage {
        TextureImage {
            width,
            height,
            rgba: rgba.repeat(width as usize * height as usize),
            sampler: Sampler::default(),
        }
    }

    /// The next mip level: each texel the mean of the 2 × 2 it covers (a 1-texel dimension
    /// stays 1; an odd one drops its last row or column, as a box filter of half the size).
    pub fn half(&self) -> TextureImage {
        let (w, h) = ((self.width / 2).max(1), (self.height / 2).max(1));
        let (sx, sy) = (usize::from(self.width > 1), usize::from(self.height > 1));
        let mut rgba = Vec::with_capacity(4 * w as usize * h as usize);
        let src_w = self.width as usize;
        for y in 0..h as usize {
            for x in 0..w as usize {
                let (x0, y0) = (x * (1 + sx), y * (1 + sy));
                let at = |xx: usize, yy: usize| 4 * (yy * src_w + xx);
                let idx = [
                    at(x0, y0),
                    at(x0 + sx, y0),
                    at(x0, y0 + sy),
                    at(x0 + sx, y0 + sy),
                ];
                for k in 0..4 {
                    let sum: u32 = idx.iter().map(|&i| u32::from(self.rgba[i + k])).sum();
                    rgba.push(((sum + 2) / 4) as u8);
                }
            }
        }
        TextureImage {
            width: w,
            height: h,
            rgba,
            sampler: self.sampler,
        }
    }

    /// The texel at integer coordinates (clamped into the image).
    pub fn texel(&self, x: i64, y: i64) -> [u8; 4] {
        let x = x.clamp(0, i64::from(self.width) - 1) as usize;
        let y = y.clamp(0, i64::from(self.height) - 1) as usize;
        let i = 4 * (y * self.width as usize + x);
        [
            self.rgba[i],
            self.rgba[i + 1],
            self.rgba[i + 2],
            self.rgba[i + 3],
        ]
    }
}

/// What a triangle's surface looks like under habitat's `flat` shader: the base-colour texture
/// (if any) times the base-colour factor, no lighting.
#[derive(Clone, Debug, PartialEq)]
pub struct FlatMaterial {
    /// glTF `baseColorFactor`, linear RGBA.
    pub base_color: [f32; 4],
    /// Index into [`TriangleMesh::textures`].
    pub texture: Option<usize>,
    /// glTF `doubleSided`: both faces are drawn (otherwise back faces are culled, as habitat).
    pub double_sided: bool,
}

impl Default for FlatMaterial {
    /// glTF's default material: white, untextured.
    fn default() -> Self {
        FlatMaterial {
            base_color: [1.0; 4],
            texture: None,
            double_sided: false,
        }
    }
}

/// An indexed triangle mesh with one material per triangle.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TriangleMesh {
    /// Vertex positions, world frame.
    pub positions: Vec<[f32; 3]>,
    /// Texture coordinates, one per vertex (`[0, 0]` where the file has none).
    pub uvs: Vec<[f32; 2]>,
    /// Vertex indices of each triangle.
    pub triangles: Vec<[u32; 3]>,
    /// Index into `materials` of each triangle.
    pub triangle_materials: Vec<u32>,
    /// Materials.
    pub materials: Vec<FlatMaterial>,
    /// Textures.
    pub textures: Vec<TextureImage>,
}

impl TriangleMesh {
    /// Checks that every index points at something; the renderer relies on it.
    pub fn validate(&self) -> Result<(), String> {
        if self.uvs.len() != self.positions.len() {
            return Err(format!(
                "{} texture coordinates for {} vertices",
                self.uvs.len(),
                self.positions.len()
            ));
        }
        if self.triangle_materials.len() != self.triangles.len() {
            return Err(format!(
                "{} triangle materials for {} triangles",
                self.triangle_materials.len(),
                self.triangles.len()
            ));
        }
        let n = self.positions.len();
        if let Some(t) = self
            .triangles
            .iter()
            .position(|t| t.iter().any(|&i| i as usize >= n))
        {
            return Err(format!(
                "triangle {t} names a vertex beyond the {n} the mesh has"
            ));
        }
        if let Some(t) = self
            .triangle_materials
            .iter()
            .position(|&m| m as usize >= self.materials.len())
        {
            return Err(format!("triangle {t} names a material the mesh lacks"));
        }
        if let Some(m) = self
            .materials
            .iter()
            .position(|m| m.texture.is_some_and(|t| t >= self.textures.len()))
        {
            return Err(format!("material {m} names a texture the mesh lacks"));
        }
        if let Some(t) = self.textures.iter().position(|t| {
            t.width == 0
                || t.height == 0
                || t.rgba.len() != 4 * t.width as usize * t.height as usize
        }) {
            return Err(format!(
                "texture {t} is empty or its size disagrees with its pixels"
            ));
        }
        if self
            .positions
            .iter()
            .flatten()
            .chain(self.uvs.iter().flatten())
            .any(|v| !v.is_finite())
        {
            return Err("a vertex position or texture coordinate is not finite".into());
        }
        Ok(())
    }

    /// Appends `other`, keeping its materials and textures its own.
    pub fn append(&mut self, other: TriangleMesh) {
        let v0 = self.positions.len() as u32;
        let m0 = self.materials.len() as u32;
        let t0 = self.textures.len();
        self.positions.extend(other.positions);
        self.uvs.extend(other.uvs);
        self.triangles
            .extend(other.triangles.into_iter().map(|t| t.map(|i| i + v0)));
        self.triangle_materials
            .extend(other.triangle_materials.into_iter().map(|m| m + m0));
        self.materials
            .extend(other.materials.into_iter().map(|mut m| {
                m.texture = m.texture.map(|t| t + t0);
                m
            }));
        self.textures.extend(other.textures);
    }

    /// World-space bounds `(min, max)`, `None` for a mesh without vertices.
    pub fn bounds(&self) -> Option<([f32; 3], [f32; 3])> {
        let first = *self.positions.first()?;
        Some(self.positions.iter().fold((first, first), |(lo, hi), p| {
            (
                [0, 1, 2].map(|i| lo[i].min(p[i])),
                [0, 1, 2].map(|i| hi[i].max(p[i])),
            )
        }))
    }
}

/// One annotated object of a scene.
#[derive(Clone, Debug, PartialEq)]
pub struct SceneObject {
    /// Instance id (HM3D: the semantic.txt line's id; ObjectNav goals' `object_id`).
    pub id: u16,
    /// The annotator's name ("kitchen chair", "tv").
    pub name: String,
    /// The gamap category the name maps to, `None` for names outside the vocabulary.
    pub category: Option<Category>,
    /// Region (room) index from the annotation, -1 where unknown.
    pub region: i32,
}

/// Where a pixel's instance id comes from.
#[derive(Clone, Debug, PartialEq)]
pub enum InstanceSource {
    /// One id per render triangle (built-in houses; glTF files without annotations: a node's
    /// triangles are its instance).
    Triangles(Vec<u16>),
    /// HM3D's texture-coded semantic mesh: a pixel's id is the exact colour (nearest texel of
    /// mip 0) of the semantic mesh's texture, looked up in `colours`; unlisted colours are 0.
    SemanticMesh {
        /// The semantic mesh (its own geometry).
        mesh: TriangleMesh,
        /// Texel RGB (`0xRRGGBB`) to instance id.
        colours: HashMap<u32, u16>,
    },
}

/// A scene made of triangles with object annotations.
#[derive(Clone, Debug, PartialEq)]
pub struct MeshScene {
    /// What the scene is called (HM3D: the scan id, e.g. `TEEsavR23oF`).
    pub name: String,
    /// What the RGB-D camera sees.
    pub render: TriangleMesh,
    /// Where instance ids come from.
    pub instances: InstanceSource,
    /// The annotated objects, by id.
    pub objects: Vec<SceneObject>,
}

impl MeshScene {
    /// Checks the meshes and that the instance source matches the render mesh.
    pub fn validate(&self) -> Result<(), String> {
        self.render
            .validate()
            .map_err(|e| format!("render mesh: {e}"))?;
        match &self.instances {
            InstanceSource::Triangles(ids) if ids.len() != self.render.triangles.len() => {
                Err(format!(
                    "{} triangle instance ids for {} triangles",
                    ids.len(),
                    self.render.triangles.len()
                ))
            }
            InstanceSource::Triangles(_) => Ok(()),
            InstanceSource::SemanticMesh { mesh, .. } => {
                mesh.validate().map_err(|e| format!("semantic mesh: {e}"))
            }
        }
    }

    /// The object with this id.
    pub fn object(&self, id: u16) -> Option<&SceneObject> {
        self.objects.iter().find(|o| o.id == id)
    }
}

/// The gamap category of an annotator's object name: the name itself (or with `_` for spaces),
/// or one of HM3D's raw names for the six goal categories. Habitat maps raw names through
/// mpcat40 (`hm3dsem_category_mappings.tsv`, not shipped here); this table holds the common
/// raw names of the goal classes and leaves the rest unmapped, which only makes an object not
/// a goal. Said where it matters: `wall tv` is not a `tv_monitor` in habitat's mapping.
pub fn category_of_name(name: &str) -> Option<Category> {
    let n = name.trim().to_ascii_lowercase();
    let goal = match n.as_str() {
        "chair" | "armchair" | "office chair" | "dining chair" | "kitchen chair" | "desk chair"
        | "rocking chair" | "high chair" | "folding chair" => Some(Category::Chair),
        "bed" | "double bed" | "single bed" | "bunk bed" | "crib" => Some(Category::Bed),
        "plant" | "potted plant" | "flower pot" | "house plant" | "indoor plant" => {
            Some(Category::Plant)
        }
        "toilet" | "toilet seat" => Some(Category::Toilet),
        "tv" | "television" | "monitor" | "computer monitor" | "tv monitor" | "tv_monitor" => {
            Some(Category::TvMonitor)
        }
        "sofa" | "couch" | "sofa chair" | "sectional sofa" | "loveseat" => Some(Category::Sofa),
        _ => None,
    };
    goal.or_else(|| n.replace(' ', "_").parse().ok())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn y_up_files_turn_into_the_z_up_world_and_back() {
        // glTF's up (+Y) must become world up (+Z), its forward (-Z) world +Y.
        assert_eq!(UpAxis::Y.to_world([0.0, 1.0, 0.0]), [0.0, 0.0, 1.0]);
        assert_eq!(UpAxis::Y.to_world([0.0, 0.0, -1.0]), [0.0, 1.0, 0.0]);
        let p = [1.5, -2.0, 3.25];
        for up in [UpAxis::Y, UpAxis::Z] {
            assert_eq!(up.from_world(up.to_world(p)), p);
        }
    }

    #[test]
    fn raw_names_map_to_goal_categories_and_others_stay_unmapped() {
        assert_eq!(category_of_name("Kitchen Chair"), Some(Category::Chair));
        assert_eq!(category_of_name("tv"), Some(Category::TvMonitor));
        assert_eq!(category_of_name("couch"), Some(Category::Sofa));
        assert_eq!(category_of_name("tv_stand"), Some(Category::TvStand));
        assert_eq!(category_of_name("tv stand"), Some(Category::TvStand));
        assert_eq!(category_of_name("wall tv"), None);
        assert_eq!(category_of_name("ceiling vent"), None);
    }

    #[test]
    fn validation_names_the_first_broken_index() {
        let mut m = TriangleMesh {
            positions: vec![[0.0; 3]; 3],
            uvs: vec![[0.0; 2]; 3],
            triangles: vec![[0, 1, 2]],
            triangle_materials: vec![0],
            materials: vec![FlatMaterial::default()],
            textures: vec![],
        };
        assert_eq!(m.validate(), Ok(()));
        m.triangles.push([0, 1, 3]);
        m.triangle_materials.push(0);
        assert!(m.validate().unwrap_err().contains("triangle 1"));
        m.triangles.pop();
        m.triangle_materials.pop();
        m.materials[0].texture = Some(0);
        assert!(m.validate().unwrap_err().contains("material 0"));
    }
}
