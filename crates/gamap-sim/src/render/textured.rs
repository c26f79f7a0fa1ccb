//! Rendering a [`MeshScene`] as habitat-sim renders HM3D for ObjectNav: the `flat` shader
//! (the texel's colour times the base-colour factor, no lighting, no anti-aliasing), z-depth
//! with misses at 0 and the depth range applied, and the instance buffer from the semantic
//! mesh's texture (nearest texel of mip 0, exact colour lookup) or from per-triangle ids.
//!
//! The visibility pass is the built-in renderer's ([`super::raster`]): the triangles are
//! grouped into spatial clusters, which play the part of the built-in primitives in bounding-
//! sphere culling.

use std::collections::HashMap;

use nalgebra::{Isometry3, Point3, Vector3};

use crate::scene::mesh::{Filter, InstanceSource, MeshScene, Sampler, TextureImage, TriangleMesh};
use gamap_task::geometry::Intrinsics;

use super::mesh::{Mesh, PrimMesh, Tri};
use super::raster::{self, NO_TRI, View};
use super::{DepthRange, Frame, read_misses, take_depth, visibility_pass};

/// Edge of the cubic cells that group triangles for culling, metres: about a piece of
/// furniture, so a view culls most of a house and a cluster's vertices are transformed once.
const CLUSTER_M: f32 = 1.0;

/// Where a frame's time goes, summed over frames.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FrameProfile {
    /// Frames rendered.
    pub frames: usize,
    /// Cluster culling, vertex transform and rasterization of the render mesh, seconds.
    pub raster_s: f64,
    /// Texturing and depth of every pixel, seconds.
    pub shade_s: f64,
    /// The instance buffer (the semantic mesh's raster pass and colour lookup), seconds.
    pub semantic_s: f64,
    /// Clusters drawn (in the view and not hidden), summed over frames.
    pub clusters_drawn: usize,
    /// Clusters in the view but hidden behind nearer surfaces, summed over frames.
    pub clusters_occluded: usize,
    /// Clusters considered, summed over frames.
    pub clusters: usize,
}

/// Per raster triangle: the affine map from a world point on its plane to texture coordinates,
/// `uv = uv0 + (au · (q − p0), av · (q − p0))`, and its material.
#[derive(Clone, Copy, Debug)]
struct UvMap {
    p0: [f32; 3],
    au: [f32; 3],
    av: [f32; 3],
    uv0: [f32; 2],
    material: u32,
}

impl UvMap {
    /// The map along one image row's rays: the texture coordinates at pixel `x` and z-depth
    /// `z` are `base + z · (s0 + x · s1)` (the world point is `c + z · (d0 + x · dx)`).
    #[inline]
    fn along_row(&self, c: [f32; 3], d0: [f32; 3], dx: [f32; 3]) -> RowUv {
        let dot = |a: &[f32; 3], b: [f32; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
        let cp = [c[0] - self.p0[0], c[1] - self.p0[1], c[2] - self.p0[2]];
        RowUv {
            base: [
                self.uv0[0] + dot(&self.au, cp),
                self.uv0[1] + dot(&self.av, cp),
            ],
            s0: [dot(&self.au, d0), dot(&self.av, d0)],
            s1: [dot(&self.au, dx), dot(&self.av, dx)],
        }
    }

    #[cfg(test)]
    fn uv(&self, q: [f32; 3]) -> [f32; 2] {
        let d = [q[0] - self.p0[0], q[1] - self.p0[1], q[2] - self.p0[2]];
        [
            self.uv0[0] + self.au[0] * d[0] + self.au[1] * d[1] + self.au[2] * d[2],
            self.uv0[1] + self.av[0] * d[0] + self.av[1] * d[1] + self.av[2] * d[2],
        ]
    }
}

/// Texture coordinates along a row: `base + z · (s0 + x · s1)`.
struct RowUv {
    base: [f32; 2],
    s0: [f32; 2],
    s1: [f32; 2],
}

impl RowUv {
    #[inline(always)]
    fn at(&self, x: f32, z: f32) -> [f32; 2] {
        [
            self.base[0] + z * (self.s0[0] + x * self.s1[0]),
            self.base[1] + z * (self.s0[1] + x * self.s1[1]),
        ]
    }
}

/// A material as the shading loop uses it.
#[derive(Clone, Debug)]
struct ShadeMaterial {
    /// Texture index, `None` = the factor's colour alone.
    texture: Option<usize>,
    /// Linear RGB factor; `None` when it is white (the texel is written as it is).
    factor: Option<[f32; 3]>,
    /// sRGB colour of an untextured material.
    flat: [u8; 3],
}

/// A triangle mesh ready for the raster pass, with each raster triangle's texture map.
struct RasterMesh {
    mesh: Mesh,
    uv: Vec<UvMap>,
    /// Source triangle of each raster triangle.
    source: Vec<u32>,
}

impl RasterMesh {
    /// Clusters the triangles spatially and duplicates the vertices each cluster uses, so a
    /// cluster's vertices are one contiguous range (what the raster pass transforms).
    /// Degenerate triangles are dropped (they cover no pixel). `double_sided(t)` adds the
    /// reverse face, as glTF's `doubleSided` asks; the raster pass culls back faces.
    fn build(m: &TriangleMesh, double_sided: impl Fn(u32) -> bool) -> RasterMesh {
        let mut cells: HashMap<[i32; 3], Vec<u32>> = HashMap::new();
        for (t, tri) in m.triangles.iter().enumerate() {
            let c = tri.map(|i| m.positions[i as usize]);
            let key = [0, 1, 2]
                .map(|k| ((c[0][k] + c[1][k] + c[2][k]) / (3.0 * CLUSTER_M)).floor() as i32);
            cells.entry(key).or_default().push(t as u32);
        }
        let mut keys: Vec<[i32; 3]> = cells.keys().copied().collect();
        keys.sort_unstable();
        let mut out = RasterMesh {
            mesh: Mesh::default(),
            uv: Vec::new(),
            source: Vec::new(),
        };
        let mut local: HashMap<u32, u32> = HashMap::new();
        for key in keys {
            let v0 = out.mesh.verts.len();
            let t0 = out.mesh.tris.len();
            local.clear();
            for &t in &cells[&key] {
                let src = m.triangles[t as usize];
                let p = src.map(|i| {
                    let p = m.positions[i as usize];
                    Vector3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]))
                });
                let n = (p[1] - p[0]).cross(&(p[2] - p[0]));
                let scale = (p[1] - p[0])
                    .norm_squared()
                    .max((p[2] - p[0]).norm_squared());
                if n.norm_squared() <= 1e-18 * scale * scale || !n.norm_squared().is_finite() {
                    continue;
                }
                let idx = src.map(|i| {
                    *local.entry(i).or_insert_with(|| {
                        out.mesh
                            .verts
                            .push(Point3::from(m.positions[i as usize].map(f64::from)));
                        (out.mesh.verts.len() - 1) as u32
                    })
                });
                let material = m.triangle_materials[t as usize];
                let uv = uv_map(m, src, material);
                let faces = if double_sided(material) { 2 } else { 1 };
                for face in 0..faces {
                    let (idx, n) = if face == 0 {
                        (idx, n.normalize())
                    } else {
                        ([idx[0], idx[2], idx[1]], -n.normalize())
                    };
                    let n32 = [n.x as f32, n.y as f32, n.z as f32];
                    out.mesh.tris.push(Tri {
                        idx,
                        normal: n,
                        offset: n.dot(&p[0]),
                        normal32: n32,
                        local_normal: n32,
                        prim: t,
                        smooth: false,
                    });
                    out.uv.push(uv);
                    out.source.push(t);
                }
            }
            let verts = v0..out.mesh.verts.len();
            let n = verts.len().max(1) as f64;
            let centre = out.mesh.verts[verts.clone()]
                .iter()
                .fold(Vector3::zeros(), |a, p| a + p.coords)
                / n;
            let radius = out.mesh.verts[verts.clone()]
                .iter()
                .map(|p| (p.coords - centre).norm())
                .fold(0.0, f64::max);
            out.mesh.prims.push(PrimMesh {
                verts,
                tris: t0..out.mesh.tris.len(),
                centre: Point3::from(centre),
                radius,
            });
        }
        out
    }
}

/// The world-to-UV map of source triangle `tri` (least squares on its plane: exact at the
/// three vertices).
fn uv_map(m: &TriangleMesh, tri: [u32; 3], material: u32) -> UvMap {
    let p = tri.map(|i| m.positions[i as usize].map(f64::from));
    let t = tri.map(|i| m.uvs[i as usize].map(f64::from));
    let e1 = [0, 1, 2].map(|k| p[1][k] - p[0][k]);
    let e2 = [0, 1, 2].map(|k| p[2][k] - p[0][k]);
    let dot = |a: [f64; 3], b: [f64; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
    let (g11, g12, g22) = (dot(e1, e1), dot(e1, e2), dot(e2, e2));
    let det = g11 * g22 - g12 * g12;
    let inv = if det.abs() > 0.0 { 1.0 / det } else { 0.0 };
    // a(q) = α·(q − p0), b(q) = β·(q − p0) with q − p0 = a e1 + b e2 on the plane.
    let alpha = [0, 1, 2].map(|k| (g22 * e1[k] - g12 * e2[k]) * inv);
    let beta = [0, 1, 2].map(|k| (g11 * e2[k] - g12 * e1[k]) * inv);
    let du = [t[1][0] - t[0][0], t[2][0] - t[0][0]];
    let dv = [t[1][1] - t[0][1], t[2][1] - t[0][1]];
    UvMap {
        p0: p[0].map(|v| v as f32),
        au: [0, 1, 2].map(|k| (du[0] * alpha[k] + du[1] * beta[k]) as f32),
        av: [0, 1, 2].map(|k| (dv[0] * alpha[k] + dv[1] * beta[k]) as f32),
        uv0: t[0].map(|v| v as f32),
        material,
    }
}

/// Instance ids per pixel, by source.
enum SemanticPass {
    /// Id of each raster triangle of the render mesh.
    RenderTriangles(Vec<u16>),
    /// A semantic mesh with the render mesh's very vertices and triangles (gamap's exports):
    /// the render pass's triangle ids serve, with each raster triangle's semantic texture map.
    SharedGeometry(SemanticTexture),
    /// The semantic mesh, rasterized on its own.
    Mesh {
        geometry: Mesh,
        texture: SemanticTexture,
    },
}

/// How a texture-coded semantic mesh labels pixels: each raster triangle's texture map and
/// texture, the textures, and texel colour to instance id.
struct SemanticTexture {
    uv: Vec<UvMap>,
    texture_of: Vec<Option<usize>>,
    textures: Vec<TextureImage>,
    colours: HashMap<u32, u16>,
}

impl SemanticTexture {
    /// The lookup for `uv` (one map per raster triangle) on the semantic `mesh`.
    fn new(mesh: &TriangleMesh, uv: Vec<UvMap>, colours: &HashMap<u32, u16>) -> Self {
        let texture_of = uv
            .iter()
            .map(|u| {
                mesh.materials
                    .get(u.material as usize)
                    .and_then(|m| m.texture)
            })
            .collect();
        SemanticTexture {
            uv,
            texture_of,
            textures: mesh.textures.clone(),
            colours: colours.clone(),
        }
    }

    fn memory_bytes(&self) -> usize {
        self.uv.len() * size_of::<UvMap>()
            + texture_bytes(&self.textures)
            + self.texture_of.len() * size_of::<Option<usize>>()
    }
}

fn texture_bytes(textures: &[TextureImage]) -> usize {
    textures.iter().map(|t| t.rgba.len()).sum()
}

/// A [`MeshScene`] prepared for rendering from any camera.
pub struct MeshRenderer {
    render: RasterMesh,
    materials: Vec<ShadeMaterial>,
    textures: Vec<SampledTexture>,
    semantic: SemanticPass,
    /// sRGB byte to linear, for base-colour factors.
    to_linear: [f32; 256],
    /// Clusters front to back, skipping those hidden behind nearer surfaces.
    occlusion_culling: bool,
}

impl std::fmt::Debug for MeshRenderer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MeshRenderer")
            .field("triangles", &self.render.mesh.tris.len())
            .field("clusters", &self.render.mesh.prims.len())
            .finish_non_exhaustive()
    }
}

fn srgb_to_linear(c: f32) -> f32 {
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

fn linear_to_srgb_byte(c: f32) -> u8 {
    let c = c.clamp(0.0, 1.0);
    let s = if c <= 0.003_130_8 {
        12.92 * c
    } else {
        1.055 * c.powf(1.0 / 2.4) - 0.055
    };
    (s * 255.0 + 0.5) as u8
}

impl MeshRenderer {
    /// Prepares a scene: clusters, texture maps, materials. The scene must pass
    /// [`MeshScene::validate`] (loaders and the baker guarantee it).
    pub fn new(scene: &MeshScene) -> MeshRenderer {
        Self::build(scene, true)
    }

    /// The same renderer with occlusion culling on or off (on by default; off draws every
    /// cluster in the view in file order: the benchmark's baseline, the tests' reference).
    pub fn with_occlusion_culling(mut self, on: bool) -> MeshRenderer {
        self.occlusion_culling = on;
        self
    }

    /// [`MeshRenderer::new`] that rasterizes a semantic mesh on its own even when it shares
    /// the render mesh's geometry: HM3D's case, for the benchmark.
    pub fn with_separate_semantic_pass(scene: &MeshScene) -> MeshRenderer {
        Self::build(scene, false)
    }

    fn build(scene: &MeshScene, share_geometry: bool) -> MeshRenderer {
        let sided = |m: &TriangleMesh| {
            let flags: Vec<bool> = m.materials.iter().map(|m| m.double_sided).collect();
            move |i: u32| flags.get(i as usize).copied().unwrap_or(false)
        };
        let render = RasterMesh::build(&scene.render, sided(&scene.render));
        let materials = scene
            .render
            .materials
            .iter()
            .map(|m| {
                let white = m.base_color[..3].iter().all(|&c| c == 1.0);
                let f = [m.base_color[0], m.base_color[1], m.base_color[2]];
                ShadeMaterial {
                    texture: m.texture,
                    factor: (!white).then_some(f),
                    flat: f.map(linear_to_srgb_byte),
                }
            })
            .collect();
        let semantic = match &scene.instances {
            InstanceSource::Triangles(ids) => SemanticPass::RenderTriangles(
                render
                    .source
                    .iter()
                    .map(|&t| ids.get(t as usize).copied().unwrap_or(0))
                    .collect(),
            ),
            InstanceSource::SemanticMesh { mesh, colours }
                if share_geometry
                    && mesh.positions == scene.render.positions
                    && mesh.triangles == scene.render.triangles =>
            {
                let uv = render
                    .source
                    .iter()
                    .map(|&t| {
                        uv_map(
                            mesh,
                            mesh.triangles[t as usize],
                            mesh.triangle_materials[t as usize],
                        )
                    })
                    .collect();
                SemanticPass::SharedGeometry(SemanticTexture::new(mesh, uv, colours))
            }
            InstanceSource::SemanticMesh { mesh, colours } => {
                let raster = RasterMesh::build(mesh, sided(mesh));
                SemanticPass::Mesh {
                    geometry: raster.mesh,
                    texture: SemanticTexture::new(mesh, raster.uv, colours),
                }
            }
        };
        let mut to_linear = [0.0; 256];
        for (i, v) in to_linear.iter_mut().enumerate() {
            *v = srgb_to_linear(i as f32 / 255.0);
        }
        MeshRenderer {
            render,
            materials,
            textures: scene
                .render
                .textures
                .iter()
                .map(SampledTexture::new)
                .collect(),
            semantic,
            to_linear,
            occlusion_culling: true,
        }
    }

    /// Triangles the raster pass draws (render mesh, after dropping degenerate ones).
    pub fn triangle_count(&self) -> usize {
        self.render.mesh.tris.len()
    }

    /// Bytes held by the prepared scene (vertices, triangles, maps, textures), for the
    /// memory figure of the benchmark.
    pub fn memory_bytes(&self) -> usize {
        let geometry = |m: &Mesh| {
            m.verts.len() * size_of::<Point3<f64>>()
                + m.tris.len() * size_of::<Tri>()
                + m.prims.len() * size_of::<PrimMesh>()
        };
        let render = geometry(&self.render.mesh)
            + self.render.uv.len() * size_of::<UvMap>()
            + self.render.source.len() * 4;
        render
            + self
                .textures
                .iter()
                .map(|t| texture_bytes(&t.levels))
                .sum::<usize>()
            + match &self.semantic {
                SemanticPass::RenderTriangles(ids) => ids.len() * 2,
                SemanticPass::SharedGeometry(texture) => texture.memory_bytes(),
                SemanticPass::Mesh {
                    geometry: g,
                    texture,
                } => geometry(g) + texture.memory_bytes(),
            }
    }

    /// Renders the view of a camera at `world_from_camera` (OpenCV axes) into `frame`, as
    /// [`super::PrimitiveRenderer::render`] does; the part buffer is 0 (scene files have no parts).
    pub fn render(
        &self,
        intrinsics: &Intrinsics,
        world_from_camera: &Isometry3<f64>,
        depth_range: DepthRange,
        frame: &mut Frame,
    ) {
        self.render_profiled(intrinsics, world_from_camera, depth_range, frame, None);
    }

    /// [`MeshRenderer::render`], adding each pass's time to `profile` when given (the
    /// benchmark's breakdown).
    pub fn render_profiled(
        &self,
        intrinsics: &Intrinsics,
        world_from_camera: &Isometry3<f64>,
        depth_range: DepthRange,
        frame: &mut Frame,
        profile: Option<&mut FrameProfile>,
    ) {
        let clock = std::time::Instant::now;
        let t0 = clock();
        let Some(view) = visibility_pass(
            &self.render.mesh,
            intrinsics,
            world_from_camera,
            self.occlusion_culling,
            frame,
        ) else {
            read_misses(frame, depth_range);
            return;
        };
        let t1 = clock();
        if matches!(self.semantic, SemanticPass::SharedGeometry { .. }) {
            frame.scratch_inv_z.clear();
            frame.scratch_inv_z.extend_from_slice(&frame.depth);
        }
        frame.part.fill(0);
        let rays = Rays::new(&view, world_from_camera);
        self.shade(&view, &rays, depth_range, frame);
        read_misses(frame, depth_range);
        let t2 = clock();
        self.label(&view, &rays, frame);
        if let Some(p) = profile {
            p.frames += 1;
            p.raster_s += (t1 - t0).as_secs_f64();
            p.shade_s += (t2 - t1).as_secs_f64();
            p.semantic_s += t2.elapsed().as_secs_f64();
            let (in_view, total) = raster::visible_clusters(&self.render.mesh, &view);
            if self.occlusion_culling {
                p.clusters_drawn += frame.occlusion.drawn;
                p.clusters_occluded += frame.occlusion.culled;
            } else {
                p.clusters_drawn += in_view;
            }
            p.clusters += total;
        }
    }

    /// Colour and depth of every pixel from the render mesh's raster pass, in runs of pixels
    /// that see the same triangle (the texture map along the row is set up once per run).
    fn shade(&self, view: &View, rays: &Rays, range: DepthRange, frame: &mut Frame) {
        let w = view.width;
        for y in 0..view.height {
            let row = y * w..(y + 1) * w;
            let tri = &frame.tri[row.clone()];
            let depth = &mut frame.depth[row.clone()];
            let rgb = &mut frame.rgb[3 * row.start..3 * row.end];
            let d0 = rays.row_start(y);
            for run in runs(tri) {
                let rgb = &mut rgb[3 * run.start..3 * run.end];
                let depth = &mut depth[run.clone()];
                let Some(map) = self.render.uv.get(tri[run.start] as usize) else {
                    // No triangle: `read_misses` writes the no-return reading afterwards.
                    rgb.fill(0);
                    continue;
                };
                let material = &self.materials[map.material as usize];
                let Some(tex) = material.texture.and_then(|t| self.textures.get(t)) else {
                    for (dz, px) in depth.iter_mut().zip(rgb.chunks_exact_mut(3)) {
                        take_depth(dz, range);
                        px.copy_from_slice(&material.flat);
                    }
                    continue;
                };
                let uv = map.along_row(rays.centre, d0, rays.dx);
                let mut xf = run.start as f32;
                if tex.sampler == Sampler::default() {
                    // Bilinear at level 0: no footprint needed.
                    let level0 = &tex.levels[0];
                    for (dz, px) in depth.iter_mut().zip(rgb.chunks_exact_mut(3)) {
                        let z = take_depth(dz, range);
                        let c = bilinear(level0, uv.at(xf, z));
                        px.copy_from_slice(&self.tint(c, material.factor));
                        xf += 1.0;
                    }
                } else {
                    let footprint = Footprint::along_row(map, &uv, rays, d0, &tex.levels[0]);
                    let trilinear = tex.sampler == Sampler::TRILINEAR;
                    for (dz, px) in depth.iter_mut().zip(rgb.chunks_exact_mut(3)) {
                        let z = take_depth(dz, range);
                        let (at, lod) = (uv.at(xf, z), footprint.lod(xf, z));
                        let c = if trilinear {
                            tex.trilinear(at, lod)
                        } else {
                            tex.sample(at, lod)
                        };
                        px.copy_from_slice(&self.tint(c, material.factor));
                        xf += 1.0;
                    }
                }
            }
        }
    }

    /// A texel times the material's base-colour factor.
    #[inline(always)]
    fn tint(&self, c: [u8; 3], factor: Option<[f32; 3]>) -> [u8; 3] {
        match factor {
            None => c,
            Some(f) => [0, 1, 2].map(|k| linear_to_srgb_byte(self.to_linear[c[k] as usize] * f[k])),
        }
    }

    /// The instance buffer.
    fn label(&self, view: &View, rays: &Rays, frame: &mut Frame) {
        match &self.semantic {
            SemanticPass::RenderTriangles(ids) => {
                for (inst, &t) in frame.instance.iter_mut().zip(&frame.tri) {
                    *inst = ids.get(t as usize).copied().unwrap_or(0);
                }
            }
            SemanticPass::SharedGeometry(texture) => {
                // `render` kept the raster pass's 1/z in the scratch buffer (depth now holds
                // the clipped z; instances ignore the depth range).
                label_rows(
                    view,
                    rays,
                    &frame.tri,
                    &frame.scratch_inv_z,
                    texture,
                    &mut frame.instance,
                );
            }
            SemanticPass::Mesh { geometry, texture } => {
                // The semantic mesh has its own geometry: its own raster pass, into the
                // frame's scratch buffers (the colour pass is done with `tri`).
                let n = frame.tri.len();
                frame.scratch_inv_z.clear();
                frame.scratch_inv_z.resize(n, 0.0);
                frame.tri.fill(NO_TRI);
                // The colour pass's counts are the profile's; the semantic pass culls alike.
                if self.occlusion_culling {
                    let mut occlusion = std::mem::take(&mut frame.semantic_occlusion);
                    raster::rasterize_occluded(
                        geometry,
                        view,
                        &mut frame.verts,
                        &mut frame.scratch_inv_z,
                        &mut frame.tri,
                        &mut occlusion,
                    );
                    frame.semantic_occlusion = occlusion;
                } else {
                    raster::rasterize(
                        geometry,
                        view,
                        &mut frame.verts,
                        &mut frame.scratch_inv_z,
                        &mut frame.tri,
                    );
                }
                label_rows(
                    view,
                    rays,
                    &frame.tri,
                    &frame.scratch_inv_z,
                    texture,
                    &mut frame.instance,
                );
            }
        }
    }
}

/// Maximal runs of equal values in a row.
fn runs(row: &[u32]) -> impl Iterator<Item = std::ops::Range<usize>> + '_ {
    let mut x0 = 0;
    std::iter::from_fn(move || {
        if x0 >= row.len() {
            return None;
        }
        let t = row[x0];
        let mut x1 = x0 + 1;
        while x1 < row.len() && row[x1] == t {
            x1 += 1;
        }
        let run = x0..x1;
        x0 = x1;
        Some(run)
    })
}

/// Instance ids from texture-coded triangles: the nearest texel of mip 0 at each pixel's
/// surface point, its exact colour looked up (the last lookup is kept: neighbours mostly
/// share a colour).
fn label_rows(
    view: &View,
    rays: &Rays,
    tri: &[u32],
    inv_z: &[f32],
    semantic: &SemanticTexture,
    instance: &mut [u16],
) {
    let SemanticTexture {
        uv,
        texture_of,
        textures,
        colours,
    } = semantic;
    let w = view.width;
    let mut last: Option<(u32, u16)> = None;
    for y in 0..view.height {
        let d0 = rays.row_start(y);
        let row = y * w..(y + 1) * w;
        let (tri, inv_z, out) = (&tri[row.clone()], &inv_z[row.clone()], &mut instance[row]);
        for run in runs(tri) {
            let t = tri[run.start] as usize;
            let (Some(map), Some(Some(tex))) = (uv.get(t), texture_of.get(t)) else {
                out[run].fill(0);
                continue;
            };
            let tex = &textures[*tex];
            let row_uv = map.along_row(rays.centre, d0, rays.dx);
            for x in run {
                let z = 1.0 / inv_z[x];
                let c = nearest(tex, row_uv.at(x as f32, z));
                let key = u32::from_be_bytes([0, c[0], c[1], c[2]]);
                out[x] = match last {
                    Some((k, id)) if k == key => id,
                    _ => {
                        let id = colours.get(&key).copied().unwrap_or(0);
                        last = Some((key, id));
                        id
                    }
                };
            }
        }
    }
}

/// The world rays of the pixels: `centre + z · (row_start(y) + x · dx)` is the point at
/// z-depth `z` of pixel `(x, y)`.
struct Rays {
    centre: [f32; 3],
    rx: [f32; 3],
    ry: [f32; 3],
    rz: [f32; 3],
    dx: [f32; 3],
    fy: f32,
    cx_over_fx: f32,
    cy: f32,
}

impl Rays {
    fn new(view: &View, world_from_camera: &Isometry3<f64>) -> Rays {
        let r = world_from_camera.rotation.to_rotation_matrix();
        let m = r.matrix();
        let col = |j: usize| [m[(0, j)] as f32, m[(1, j)] as f32, m[(2, j)] as f32];
        let (rx, ry, rz) = (col(0), col(1), col(2));
        let fx = view.fx as f32;
        Rays {
            centre: [
                view.centre.x as f32,
                view.centre.y as f32,
                view.centre.z as f32,
            ],
            rx,
            ry,
            rz,
            dx: rx.map(|v| v / fx),
            fy: view.fy as f32,
            cx_over_fx: view.cx as f32 / fx,
            cy: view.cy as f32,
        }
    }

    #[inline]
    fn row_start(&self, y: usize) -> [f32; 3] {
        self.row_start_f(y as f32)
    }

    /// [`Rays::row_start`] at any (also fractional) row.
    #[inline]
    fn row_start_f(&self, y: f32) -> [f32; 3] {
        let yn = (y - self.cy) / self.fy;
        [0, 1, 2].map(|i| self.rz[i] + self.ry[i] * yn - self.rx[i] * self.cx_over_fx)
    }
}

/// A texture as the shading pass reads it: its mip levels (0 = the image; the rest only when
/// its sampler reads them, each half the last, down to 1 × 1, as a GPU's generated mip-maps)
/// and its sampler.
struct SampledTexture {
    levels: Vec<TextureImage>,
    sampler: Sampler,
}

impl SampledTexture {
    fn new(image: &TextureImage) -> SampledTexture {
        let mut levels = vec![image.clone()];
        if image.sampler.mipmap.is_some() {
            while let Some(last) = levels.last().filter(|l| l.width > 1 || l.height > 1) {
                let next = last.half();
                levels.push(next);
            }
        }
        SampledTexture {
            levels,
            sampler: image.sampler,
        }
    }

    /// The colour at `uv` for a pixel whose footprint has level of detail `lod` (log2 of the
    /// texels it spans), as OpenGL samples: the magnification filter at `lod ≤ 0`, else the
    /// minification filter within the level(s) the mipmap filter picks.
    #[inline]
    fn sample(&self, uv: [f32; 2], lod: f32) -> [u8; 3] {
        let read = |level: &TextureImage, filter: Filter| match filter {
            Filter::Linear => bilinear_f(level, uv),
            Filter::Nearest => nearest(level, uv).map(f32::from),
        };
        let last = self.levels.len() - 1;
        let c = if lod.is_nan() || lod <= 0.0 {
            read(&self.levels[0], self.sampler.magnify)
        } else {
            match self.sampler.mipmap {
                None => read(&self.levels[0], self.sampler.minify),
                Some(Filter::Nearest) => {
                    // OpenGL's nearest level: ⌈lod + ½⌉ − 1.
                    let d = ((lod + 0.5).ceil() as usize).saturating_sub(1).min(last);
                    read(&self.levels[d], self.sampler.minify)
                }
                Some(Filter::Linear) => {
                    let d = lod.floor();
                    let t = lod - d;
                    let d = (d as usize).min(last);
                    let a = read(&self.levels[d], self.sampler.minify);
                    if d == last || t == 0.0 {
                        a
                    } else {
                        let b = read(&self.levels[d + 1], self.sampler.minify);
                        [0, 1, 2].map(|k| a[k] + (b[k] - a[k]) * t)
                    }
                }
            }
        };
        c.map(|v| (v + 0.5) as u8)
    }

    /// [`SampledTexture::sample`] for [`Sampler::TRILINEAR`], the common mip-mapped case,
    /// without the per-pixel choice of filters.
    #[inline(always)]
    fn trilinear(&self, uv: [f32; 2], lod: f32) -> [u8; 3] {
        if lod.is_nan() || lod <= 0.0 {
            return bilinear(&self.levels[0], uv);
        }
        let last = self.levels.len() - 1;
        let d = lod as usize; // floor: lod > 0
        if d >= last {
            return bilinear(&self.levels[last], uv);
        }
        let t = lod - d as f32;
        let (a, b) = (
            bilinear_f(&self.levels[d], uv),
            bilinear_f(&self.levels[d + 1], uv),
        );
        [0, 1, 2].map(|k| (a[k] + (b[k] - a[k]) * t + 0.5) as u8)
    }
}

/// log2 of a positive finite `x`, to within 0.01: the exponent plus a quadratic in the
/// mantissa (the level of detail needs no more; GPUs keep a few bits of it).
#[inline(always)]
fn fast_log2(x: f32) -> f32 {
    let bits = x.to_bits();
    let exponent = ((bits >> 23) & 0xff) as i32 - 127;
    let m = f32::from_bits((bits & 0x007f_ffff) | 0x3f80_0000) - 1.0;
    exponent as f32 + m * (1.346_5 - 0.346_5 * m)
}

/// How many texels one pixel spans along a row of a triangle, from the exact derivatives of
/// its texture coordinates across the pixel grid (a GPU takes finite differences of 2 × 2
/// quads; the same quantity): the level of detail is log2 of the longer of the two.
///
/// With the pixel's ray `r = d0 + x · dx` (camera z = 1), the plane point `q = c + z · r`, the
/// plane normal `n` and the texture map `uv = A · q + b`, a step `e` of the ray (`dx` along
/// the row, `ey = ry / fy` down the column) moves the point by `z · (e − r · (n·e)/(n·r))`,
/// so `∂uv = z · (A·e − A·r · (n·e)/(n·r))`.
struct Footprint {
    /// `A · r` at x = 0 and its change per pixel (the row's texture-coordinate terms).
    s0: [f32; 2],
    s1: [f32; 2],
    /// `A · ey`.
    sy: [f32; 2],
    /// `n · d0`, `n · dx`, `n · ey`.
    n_d0: f32,
    n_dx: f32,
    n_ey: f32,
    /// Texels per unit of texture coordinate.
    size: [f32; 2],
}

impl Footprint {
    fn along_row(
        map: &UvMap,
        row: &RowUv,
        rays: &Rays,
        d0: [f32; 3],
        level0: &TextureImage,
    ) -> Footprint {
        let dot = |a: [f32; 3], b: [f32; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
        // The gradients of u and v lie in the plane, so their cross product is its normal
        // (zero for a degenerate mapping: every footprint is then level 0).
        let (a, b) = (map.au, map.av);
        let n = [
            a[1] * b[2] - a[2] * b[1],
            a[2] * b[0] - a[0] * b[2],
            a[0] * b[1] - a[1] * b[0],
        ];
        let ey = rays.ry.map(|v| v / rays.fy);
        Footprint {
            s0: row.s0,
            s1: row.s1,
            sy: [dot(map.au, ey), dot(map.av, ey)],
            n_d0: dot(n, d0),
            n_dx: dot(n, rays.dx),
            n_ey: dot(n, ey),
            size: [level0.width as f32, level0.height as f32],
        }
    }

    /// The level of detail at pixel `x` of the row, whose surface lies at z-depth `z`.
    #[inline(always)]
    fn lod(&self, x: f32, z: f32) -> f32 {
        let n_r = self.n_d0 + x * self.n_dx;
        if n_r == 0.0 || !z.is_finite() {
            return 0.0;
        }
        let sr = [self.s0[0] + x * self.s1[0], self.s0[1] + x * self.s1[1]];
        let (kx, ky) = (self.n_dx / n_r, self.n_ey / n_r);
        let gx = [
            z * (self.s1[0] - sr[0] * kx) * self.size[0],
            z * (self.s1[1] - sr[1] * kx) * self.size[1],
        ];
        let gy = [
            z * (self.sy[0] - sr[0] * ky) * self.size[0],
            z * (self.sy[1] - sr[1] * ky) * self.size[1],
        ];
        let rho2 = (gx[0] * gx[0] + gx[1] * gx[1]).max(gy[0] * gy[0] + gy[1] * gy[1]);
        if rho2.is_normal() {
            0.5 * fast_log2(rho2)
        } else if rho2.is_infinite() {
            f32::MAX
        } else {
            // Zero, subnormal or NaN: no footprint to speak of.
            -1.0
        }
    }
}

/// Texel coordinate with glTF's default REPEAT wrap.
#[inline(always)]
fn wrap(i: i64, n: u32) -> i64 {
    i.rem_euclid(i64::from(n))
}

/// Bilinear RGB sample at `uv` (texel centres at half-integers), REPEAT wrap.
#[inline(always)]
fn bilinear(tex: &TextureImage, uv: [f32; 2]) -> [u8; 3] {
    bilinear_f(tex, uv).map(|v| (v + 0.5) as u8)
}

/// [`bilinear`] before rounding to bytes.
#[inline(always)]
fn bilinear_f(tex: &TextureImage, uv: [f32; 2]) -> [f32; 3] {
    // Reduced into one period first (REPEAT), so no coordinate overflows an integer.
    let (wf, hf) = (tex.width as f32, tex.height as f32);
    let x = (uv[0] * wf - 0.5).rem_euclid(wf);
    let y = (uv[1] * hf - 0.5).rem_euclid(hf);
    if !(x.is_finite() && y.is_finite()) {
        return [0.0; 3];
    }
    let (x0, y0) = (x.floor(), y.floor());
    let (fx, fy) = (x - x0, y - y0);
    let (x0, y0) = (x0 as i64, y0 as i64);
    let w = tex.width as usize;
    let (i00, i10, i01, i11) =
        if x0 >= 0 && y0 >= 0 && x0 + 1 < i64::from(tex.width) && y0 + 1 < i64::from(tex.height) {
            // Inside the texture: no wrapping (the common case, without integer division).
            let i = 4 * (y0 as usize * w + x0 as usize);
            (i, i + 4, i + 4 * w, i + 4 * w + 4)
        } else {
            let at = |xi: i64, yi: i64| {
                4 * (wrap(yi, tex.height) as usize * w + wrap(xi, tex.width) as usize)
            };
            (
                at(x0, y0),
                at(x0 + 1, y0),
                at(x0, y0 + 1),
                at(x0 + 1, y0 + 1),
            )
        };
    let px = |i: usize| &tex.rgba[i..i + 3];
    let (a, b, c, d) = (px(i00), px(i10), px(i01), px(i11));
    [0, 1, 2].map(|k| {
        let top = f32::from(a[k]) + (f32::from(b[k]) - f32::from(a[k])) * fx;
        let bottom = f32::from(c[k]) + (f32::from(d[k]) - f32::from(c[k])) * fx;
        top + (bottom - top) * fy
    })
}

/// Nearest texel's RGB at `uv`, REPEAT wrap.
#[inline]
fn nearest(tex: &TextureImage, uv: [f32; 2]) -> [u8; 3] {
    let x = (uv[0] * tex.width as f32).floor();
    let y = (uv[1] * tex.height as f32).floor();
    if !(x.is_finite() && y.is_finite()) {
        return [0; 3];
    }
    let i = 4
        * (wrap(y as i64, tex.height) as usize * tex.width as usize
            + wrap(x as i64, tex.width) as usize);
    [tex.rgba[i], tex.rgba[i + 1], tex.rgba[i + 2]]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::mesh::FlatMaterial;

    fn one_triangle() -> TriangleMesh {
        TriangleMesh {
            positions: vec![[1.0, 2.0, 0.5], [3.0, 2.0, 0.5], [1.0, 2.0, 2.5]],
            uvs: vec![[0.25, 0.75], [0.75, 0.75], [0.25, 0.25]],
            triangles: vec![[0, 1, 2]],
            triangle_materials: vec![0],
            materials: vec![FlatMaterial::default()],
            textures: vec![],
        }
    }

    #[test]
    fn the_uv_map_is_exact_at_the_vertices_and_affine_between() {
        let m = one_triangle();
        let map = uv_map(&m, [0, 1, 2], 0);
        for (p, t) in m.positions.iter().zip(&m.uvs) {
            let uv = map.uv(*p);
            assert!((uv[0] - t[0]).abs() < 1e-6 && (uv[1] - t[1]).abs() < 1e-6);
        }
        // The centroid maps to the mean texture coordinate; points off the plane map as their
        // projection onto it.
        let uv = map.uv([5.0 / 3.0, 2.0, 3.5 / 3.0]);
        assert!((uv[0] - 5.0 / 12.0).abs() < 1e-6 && (uv[1] - 7.0 / 12.0).abs() < 1e-6);
        let off = map.uv([5.0 / 3.0, 7.0, 3.5 / 3.0]);
        assert!((off[0] - uv[0]).abs() < 1e-6 && (off[1] - uv[1]).abs() < 1e-6);
    }

    #[test]
    fn the_row_form_of_the_map_agrees_with_the_point_form() {
        let m = one_triangle();
        let map = uv_map(&m, [0, 1, 2], 0);
        let (c, d0, dx) = ([0.5, -1.0, 1.0], [0.3, 1.0, 0.2], [0.01, 0.0, -0.004]);
        let row = map.along_row(c, d0, dx);
        for (x, z) in [(0.0f32, 1.0f32), (17.0, 2.5), (300.0, 0.7)] {
            let q = [0, 1, 2].map(|k| c[k] + z * (d0[k] + x * dx[k]));
            let (a, b) = (row.at(x, z), map.uv(q));
            assert!(
                (a[0] - b[0]).abs() < 1e-4 && (a[1] - b[1]).abs() < 1e-4,
                "{a:?} {b:?}"
            );
        }
    }

    #[test]
    fn bilinear_sampling_blends_texel_centres_and_wraps() {
        let mut t = TextureImage::filled(2, 2, [0, 0, 0, 255]);
        t.rgba[4..7].copy_from_slice(&[200, 100, 50]); // texel (1, 0)
        // Texel centres read exactly; halfway between (0,0) and (1,0) is the mean.
        assert_eq!(bilinear(&t, [0.25, 0.25]), [0, 0, 0]);
        assert_eq!(bilinear(&t, [0.75, 0.25]), [200, 100, 50]);
        assert_eq!(bilinear(&t, [0.5, 0.25]), [100, 50, 25]);
        // REPEAT: u = 1.25 is u = 0.25.
        assert_eq!(bilinear(&t, [1.25, 0.25]), [0, 0, 0]);
        assert_eq!(nearest(&t, [0.99, 0.4]), [200, 100, 50]);
        assert_eq!(nearest(&t, [-0.01, 0.4]), [200, 100, 50]);
    }

    #[test]
    fn a_mip_level_is_the_mean_of_the_texels_it_covers() {
        // 4 × 2 → 2 × 1: each texel the rounded mean of a 2 × 2 block; then 1 × 1.
        let mut t = TextureImage::filled(4, 2, [0, 0, 0, 255]);
        for (i, v) in [10u8, 20, 30, 41, 50, 60, 70, 80].iter().enumerate() {
            t.rgba[4 * i] = *v;
        }
        let h = t.half();
        assert_eq!((h.width, h.height), (2, 1));
        assert_eq!((h.rgba[0], h.rgba[4]), (35, 55)); // (10+20+50+60)/4, (30+41+70+80)/4 = 55.25
        assert_eq!(h.rgba[3], 255);
        let one = h.half();
        assert_eq!((one.width, one.height, one.rgba[0]), (1, 1, 45));
        let mut tri = t.clone();
        tri.sampler = Sampler::TRILINEAR;
        let sampled = SampledTexture::new(&tri);
        assert_eq!(sampled.levels.len(), 3, "4 × 2, 2 × 1, 1 × 1");
        assert_eq!(
            SampledTexture::new(&t).levels.len(),
            1,
            "no mip-maps unless read"
        );
    }

    #[test]
    fn samplers_read_levels_as_opengl_does() {
        // Level 0 a 2 × 2 checker of 0 and 255 in red; level 1 its mean, 128.
        let mut t = TextureImage::filled(2, 2, [0, 0, 0, 255]);
        t.rgba[4] = 255;
        t.rgba[8] = 255;
        let centre00 = [0.25, 0.25];
        let with = |sampler: Sampler| {
            let mut t = t.clone();
            t.sampler = sampler;
            SampledTexture::new(&t)
        };
        let tri = with(Sampler::TRILINEAR);
        assert_eq!(tri.sample(centre00, -1.0)[0], 0, "magnified: level 0");
        assert_eq!(tri.sample(centre00, 1.0)[0], 128);
        assert_eq!(
            tri.sample(centre00, 5.0)[0],
            128,
            "clamped to the last level"
        );
        assert_eq!(
            tri.sample(centre00, 0.5)[0],
            64,
            "halfway between the levels"
        );
        let nearest_level = with(Sampler {
            mipmap: Some(Filter::Nearest),
            ..Sampler::TRILINEAR
        });
        assert_eq!(nearest_level.sample(centre00, 0.4)[0], 0);
        assert_eq!(nearest_level.sample(centre00, 0.6)[0], 128);
        // LINEAR (no mip-maps) reads level 0 however far; NEAREST magnification snaps.
        let level0 = with(Sampler::default());
        assert_eq!(level0.sample(centre00, 4.0)[0], 0);
        assert_eq!(level0.sample([0.5, 0.25], 4.0)[0], 128);
        let snap = with(Sampler {
            magnify: Filter::Nearest,
            ..Sampler::default()
        });
        assert_eq!(snap.sample([0.6, 0.25], -1.0)[0], 255);
    }

    #[test]
    fn gltf_filters_map_to_samplers_and_back() {
        for mag in [9728, 9729] {
            for min in [9728, 9729, 9984, 9985, 9986, 9987] {
                let s = Sampler::from_gltf(Some(mag), Some(min)).unwrap();
                assert_eq!(s.gltf_filters(), (mag, min));
            }
        }
        assert_eq!(Sampler::from_gltf(None, None), Some(Sampler::TRILINEAR));
        assert_eq!(
            Sampler::from_gltf(Some(9987), None),
            None,
            "9987 is no magFilter"
        );
        assert_eq!(Sampler::from_gltf(None, Some(1)), None);
        assert_eq!(Sampler::default().gltf_filters(), (9729, 9729));
    }

    #[test]
    fn the_footprint_is_the_texel_distance_between_neighbouring_pixels() {
        // A tilted textured plane seen by a pitched camera; the level of detail from the
        // analytic derivatives against the texel distance to the next pixel right and below,
        // each found by intersecting that pixel's own ray with the plane.
        let m = TriangleMesh {
            positions: vec![[0.0, 0.0, 0.0], [8.0, 0.0, 0.5], [0.0, 6.0, 0.0]],
            uvs: vec![[0.0, 0.0], [3.0, 0.5], [-1.0, 2.0]],
            triangles: vec![[0, 1, 2]],
            triangle_materials: vec![0],
            materials: vec![FlatMaterial::default()],
            textures: vec![],
        };
        let map = uv_map(&m, [0, 1, 2], 0);
        let level0 = TextureImage::filled(256, 128, [0; 4]);
        let k = Intrinsics::from_hfov(64, 48, 79f64.to_radians());
        let pose = Isometry3::from_parts(
            nalgebra::Translation3::new(-1.0, 1.0, 1.2),
            nalgebra::UnitQuaternion::from_euler_angles(-2.0, 0.15, -1.2),
        );
        let view = super::super::camera_view(&k, &pose).unwrap();
        let rays = Rays::new(&view, &pose);
        let plane_n = {
            let (a, b) = (
                nalgebra::Vector3::from(m.positions[1]) - nalgebra::Vector3::from(m.positions[0]),
                nalgebra::Vector3::from(m.positions[2]) - nalgebra::Vector3::from(m.positions[0]),
            );
            a.cross(&b).normalize()
        };
        let c = nalgebra::Vector3::from(rays.centre);
        // z-depth along pixel (x, y)'s ray (camera z = 1) to the plane through the origin.
        let hit = |x: f32, y: f32| {
            let d0 = nalgebra::Vector3::from(rays.row_start_f(y));
            let r = d0 + nalgebra::Vector3::from(rays.dx) * x;
            let z = -plane_n.dot(&c) / plane_n.dot(&r);
            let q = c + r * z;
            (z, map.uv([q.x, q.y, q.z]))
        };
        let mut checked = 0;
        for (x, y) in [(5.0f32, 30.0f32), (32.0, 40.0), (60.0, 44.0), (20.0, 25.0)] {
            let (z, _) = hit(x, y);
            if z.is_nan() || z <= 0.0 {
                continue;
            }
            let row = map.along_row(rays.centre, rays.row_start_f(y), rays.dx);
            let f = Footprint::along_row(&map, &row, &rays, rays.row_start_f(y), &level0);
            // Half-pixel steps either way: the central difference of the derivative.
            let central = |dx: f32, dy: f32| {
                let (a, b) = (
                    hit(x + dx / 2.0, y + dy / 2.0),
                    hit(x - dx / 2.0, y - dy / 2.0),
                );
                let (du, dv) = ((a.1[0] - b.1[0]) * 256.0, (a.1[1] - b.1[1]) * 128.0);
                du * du + dv * dv
            };
            let want = 0.5 * central(1.0, 0.0).max(central(0.0, 1.0)).log2();
            let got = f.lod(x, z);
            assert!(
                (got - want).abs() < 0.01,
                "pixel ({x}, {y}): {got} vs {want}"
            );
            assert!(want > 1.0, "the view is minified there ({want})");
            checked += 1;
        }
        assert!(checked >= 3, "the plane is in front of the camera");
    }

    /// A 40 × 40 m floor under a 1 cm checker (texture 256² repeated every 2.56 m), seen from
    /// 0.88 m: beyond a few metres each pixel spans many texels.
    fn checker_floor(sampler: Sampler) -> MeshScene {
        let mut tex = TextureImage::filled(256, 256, [0, 0, 0, 255]);
        let mut rng = gamap_task::rng::SimRng::stream(3, "checker");
        for i in 0..256 * 256 {
            let v = rng.range(0.0, 255.0) as u8;
            tex.rgba[4 * i..4 * i + 3].copy_from_slice(&[v, 255 - v, v / 2]);
        }
        tex.sampler = sampler;
        let reps = 40.0 / 2.56;
        let render = TriangleMesh {
            positions: vec![
                [-20.0, -20.0, 0.0],
                [20.0, -20.0, 0.0],
                [20.0, 20.0, 0.0],
                [-20.0, 20.0, 0.0],
            ],
            uvs: vec![[0.0, 0.0], [reps, 0.0], [reps, reps], [0.0, reps]],
            triangles: vec![[0, 1, 2], [0, 2, 3]],
            triangle_materials: vec![0, 0],
            materials: vec![FlatMaterial {
                texture: Some(0),
                ..FlatMaterial::default()
            }],
            textures: vec![tex],
        };
        MeshScene {
            name: "checker".into(),
            render,
            instances: InstanceSource::Triangles(vec![1, 1]),
            objects: vec![],
        }
    }

    fn psnr(a: &[u8], b: &[f64]) -> f64 {
        let mse = a
            .iter()
            .zip(b)
            .map(|(&x, &y)| (f64::from(x) - y).powi(2))
            .sum::<f64>()
            / a.len() as f64;
        10.0 * (255.0f64.powi(2) / mse).log10()
    }

    #[test]
    fn trilinear_sampling_is_nearer_a_supersampled_render_than_level_0() {
        let (w, h, ss) = (96u32, 72u32, 4u32);
        let hfov = 79f64.to_radians();
        let (k, big) = (
            Intrinsics::from_hfov(w, h, hfov),
            Intrinsics::from_hfov(w * ss, h * ss, hfov),
        );
        // Looking along the floor, slightly down: near rows magnified, far rows minified.
        let camera = gamap_task::geometry::camera_from_agent(
            &gamap_task::geometry::Pose2::new(0.0, 0.0, 0.3),
            0.88,
            -0.2,
        );
        let range = DepthRange::default();
        let render = |scene: &MeshScene, k: &Intrinsics| {
            let mut f = Frame::new(k.width, k.height);
            MeshRenderer::new(scene).render(k, &camera, range, &mut f);
            f.rgb
        };
        let reference_big = render(&checker_floor(Sampler::default()), &big);
        let reference: Vec<f64> = (0..(3 * w * h) as usize)
            .map(|i| {
                let (px, c) = (i / 3, i % 3);
                let (x, y) = (px % w as usize, px / w as usize);
                let sum: u32 = (0..ss as usize)
                    .flat_map(|dy| (0..ss as usize).map(move |dx| (dx, dy)))
                    .map(|(dx, dy)| {
                        let (bx, by) = (x * ss as usize + dx, y * ss as usize + dy);
                        u32::from(reference_big[3 * (by * (w * ss) as usize + bx) + c])
                    })
                    .sum();
                f64::from(sum) / f64::from(ss * ss)
            })
            .collect();
        let level0 = psnr(&render(&checker_floor(Sampler::default()), &k), &reference);
        let trilinear = psnr(&render(&checker_floor(Sampler::TRILINEAR), &k), &reference);
        assert!(
            trilinear > level0 + 3.0,
            "trilinear {trilinear:.2} dB, level 0 {level0:.2} dB"
        );
        eprintln!(
            "PSNR against 4 x 4 supersampling: level 0 {level0:.2} dB, trilinear {trilinear:.2} dB"
        );
    }

    #[test]
    fn the_fast_log2_is_within_a_hundredth() {
        let mut x = 1e-6f32;
        while x < 1e6 {
            assert!((fast_log2(x) - x.log2()).abs() < 0.01, "{x}");
            x *= 1.0137;
        }
    }
}
