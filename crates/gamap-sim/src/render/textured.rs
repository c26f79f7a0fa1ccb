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

use crate::scene::mesh::{InstanceSource, MeshScene, TextureImage, TriangleMesh};
use gamap_task::geometry::Intrinsics;

use super::mesh::{Mesh, PrimMesh, Tri};
use super::raster::{self, NO_TRI, View};
use super::{DepthRange, Frame, take_depth, visibility_pass};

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
    textures: Vec<TextureImage>,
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
            textures: scene.render.textures.clone(),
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
            + texture_bytes(&self.textures)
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
                for (dz, px) in depth.iter_mut().zip(rgb.chunks_exact_mut(3)) {
                    let z = take_depth(dz, range);
                    let c = bilinear(tex, uv.at(xf, z));
                    let c = match material.factor {
                        None => c,
                        Some(f) => [0, 1, 2]
                            .map(|k| linear_to_srgb_byte(self.to_linear[c[k] as usize] * f[k])),
                    };
                    px.copy_from_slice(&c);
                    xf += 1.0;
                }
            }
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
        let yn = (y as f32 - self.cy) / self.fy;
        [0, 1, 2].map(|i| self.rz[i] + self.ry[i] * yn - self.rx[i] * self.cx_over_fx)
    }
}

/// Texel coordinate with glTF's default REPEAT wrap.
#[inline(always)]
fn wrap(i: i64, n: u32) -> i64 {
    i.rem_euclid(i64::from(n))
}

/// Bilinear RGB sample at `uv` (texel centres at half-integers), REPEAT wrap.
#[inline]
fn bilinear(tex: &TextureImage, uv: [f32; 2]) -> [u8; 3] {
    // Reduced into one period first (REPEAT), so no coordinate overflows an integer.
    let (wf, hf) = (tex.width as f32, tex.height as f32);
    let x = (uv[0] * wf - 0.5).rem_euclid(wf);
    let y = (uv[1] * hf - 0.5).rem_euclid(hf);
    if !(x.is_finite() && y.is_finite()) {
        return [0; 3];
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
        (top + (bottom - top) * fy + 0.5) as u8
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
}
