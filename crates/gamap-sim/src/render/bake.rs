//! A built-in house as a [`MeshScene`]: the renderer's tessellation with each triangle's
//! procedural material (texture pattern and the view-independent part of the light rig) baked
//! into texture atlases, so a flat-shaded render of the file looks like the native render.
//! This is what `gamap sim export` writes to disk.

use std::collections::BTreeMap;

use nalgebra::Vector3;

use crate::scene::Scene;
use crate::scene::mesh::{
    FlatMaterial, InstanceSource, MeshScene, SceneObject, TextureImage, TriangleMesh,
    category_of_name,
};

use super::mesh::Mesh;
use super::shade::{self, PrimShade, SrgbLut};

/// How finely the procedural materials are baked.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BakeParams {
    /// Texel edge on the surface, metres.
    pub texel_m: f32,
    /// Side of a square atlas page, texels.
    pub page_size: u32,
    /// `n·v` the headlight term is baked at (the native render's varies with the view).
    pub typical_ndv: f32,
    /// Depth the light fall-off is baked at, metres.
    pub typical_depth_m: f32,
    /// Each triangle is split into `subdivide²` (same surface, same texture): a scene of
    /// HM3D's triangle count (about a million) for the rendering benchmark.
    pub subdivide: u32,
}

impl Default for BakeParams {
    /// 1 cm texels (a pixel covers 0.26 cm at 1 m and 1.3 cm at 5 m with Habitat's camera),
    /// 4096² pages; light as seen from 1.5 m, nearly head-on. The light terms were chosen by
    /// the RGB PSNR of file against native renders from val-mini's starts (houses 1004, 1007:
    /// 29.1 / 27.9 dB here, against 26.2 / 25.8 dB at n·v 0.5 and 2 m): the native render's
    /// highlights brighten what a view-independent bake can only match on average.
    fn default() -> Self {
        BakeParams {
            texel_m: 0.01,
            page_size: 4096,
            typical_ndv: 0.9,
            typical_depth_m: 1.5,
            subdivide: 1,
        }
    }
}

/// Texels of border around each chart, so bilinear sampling at a triangle's edge reads the
/// chart's own colours.
const PAD: u32 = 1;

/// A triangle's chart: its plane basis, extent and place in an atlas page.
struct Chart {
    tri: usize,
    origin: Vector3<f64>,
    e1: Vector3<f64>,
    e2: Vector3<f64>,
    /// Lower corner of the triangle's bounds in plane coordinates.
    lo: [f64; 2],
    /// Texel edge of this chart (larger than asked for a triangle that would not fit a page).
    texel: f64,
    /// Size in texels, border included.
    size: [u32; 2],
    page: usize,
    at: [u32; 2],
}

/// Bakes `scene` into a mesh scene named `name`: one material per atlas page, per-triangle
/// instance ids, and one object per instance with its category's name.
pub fn bake_scene(scene: &Scene, name: &str, params: &BakeParams) -> MeshScene {
    let mesh = Mesh::build(scene);
    let shades: Vec<PrimShade> = scene.primitives.iter().map(PrimShade::new).collect();
    let lut = SrgbLut::new();
    let page = params.page_size.max(2 * PAD + 2);
    let usable = f64::from(page - 2 * PAD);
    let texel = f64::from(params.texel_m.max(1e-4));

    let mut charts: Vec<Chart> = mesh
        .tris
        .iter()
        .enumerate()
        .map(|(t, tri)| {
            let p = tri.idx.map(|i| mesh.verts[i as usize].coords);
            let e1 = (p[1] - p[0]).normalize();
            let e2 = tri.normal.cross(&e1);
            let ab = p.map(|v| [(v - p[0]).dot(&e1), (v - p[0]).dot(&e2)]);
            let lo = [0, 1].map(|k| ab.iter().map(|c| c[k]).fold(f64::INFINITY, f64::min));
            let hi = [0, 1].map(|k| ab.iter().map(|c| c[k]).fold(f64::NEG_INFINITY, f64::max));
            let extent = [hi[0] - lo[0], hi[1] - lo[1]];
            // Two texels of slack so rounding cannot make a chart wider than a page.
            let t_edge = texel.max(extent[0].max(extent[1]) / (usable - 2.0));
            let size = extent.map(|e| ((e / t_edge).ceil() as u32 + 1 + 2 * PAD).min(page));
            Chart {
                tri: t,
                origin: p[0],
                e1,
                e2,
                lo,
                texel: t_edge,
                size,
                page: 0,
                at: [0, 0],
            }
        })
        .collect();

    // Shelf packing, tallest first: rows of charts across each page.
    let mut order: Vec<usize> = (0..charts.len()).collect();
    order.sort_by_key(|&i| (std::cmp::Reverse(charts[i].size[1]), i));
    let (mut page_no, mut x, mut y, mut shelf) = (0usize, 0u32, 0u32, 0u32);
    for &i in &order {
        let [w, h] = charts[i].size;
        if x + w > page {
            (x, y) = (0, y + shelf);
            shelf = 0;
        }
        if y + h > page {
            (page_no, x, y, shelf) = (page_no + 1, 0, 0, 0);
        }
        charts[i].page = page_no;
        charts[i].at = [x, y];
        x += w;
        shelf = shelf.max(h);
    }
    let pages = if charts.is_empty() { 0 } else { page_no + 1 };
    // The last page is cut to the height it uses.
    let mut heights = vec![0u32; pages];
    for c in &charts {
        heights[c.page] = heights[c.page].max(c.at[1] + c.size[1]);
    }
    let mut textures: Vec<TextureImage> = heights
        .iter()
        .enumerate()
        .map(|(p, &h)| {
            let h = if p + 1 == pages { h.max(1) } else { page };
            TextureImage::filled(page, h, [0, 0, 0, 255])
        })
        .collect();

    let mut render = TriangleMesh {
        materials: (0..pages)
            .map(|p| FlatMaterial {
                texture: Some(p),
                ..FlatMaterial::default()
            })
            .collect(),
        ..TriangleMesh::default()
    };
    let mut instance_of_triangle = Vec::with_capacity(charts.len());
    for c in &charts {
        let tri = &mesh.tris[c.tri];
        let ps = &shades[tri.prim as usize];
        let tex = &mut textures[c.page];
        let (tw, th) = (f64::from(tex.width), f64::from(tex.height));
        bake_chart(c, tri, ps, &lut, params, tex);
        let corner = tri.idx.map(|i| mesh.verts[i as usize].coords);
        let n = params.subdivide.max(1);
        // Barycentric grid: vertex (i, j) = p0 + (i/n)(p1 − p0) + (j/n)(p2 − p0), i + j ≤ n.
        let v0 = render.positions.len() as u32;
        let at = |i: u32, j: u32| v0 + j * (n + 1) - j * (j.saturating_sub(1)) / 2 + i;
        for j in 0..=n {
            for i in 0..=n - j {
                let (fi, fj) = (f64::from(i) / f64::from(n), f64::from(j) / f64::from(n));
                let v = corner[0] + (corner[1] - corner[0]) * fi + (corner[2] - corner[0]) * fj;
                let a = (v - c.origin).dot(&c.e1);
                let b = (v - c.origin).dot(&c.e2);
                let px = f64::from(c.at[0] + PAD) + (a - c.lo[0]) / c.texel + 0.5;
                let py = f64::from(c.at[1] + PAD) + (b - c.lo[1]) / c.texel + 0.5;
                render.positions.push([v.x as f32, v.y as f32, v.z as f32]);
                render.uvs.push([(px / tw) as f32, (py / th) as f32]);
            }
        }
        for j in 0..n {
            for i in 0..n - j {
                let mut sub = vec![[at(i, j), at(i + 1, j), at(i, j + 1)]];
                if i + j + 1 < n {
                    sub.push([at(i + 1, j), at(i + 1, j + 1), at(i, j + 1)]);
                }
                for t in sub {
                    render.triangles.push(t);
                    render.triangle_materials.push(c.page as u32);
                    instance_of_triangle.push(ps.instance);
                }
            }
        }
    }
    render.textures = textures;

    let mut objects: BTreeMap<u16, SceneObject> = BTreeMap::new();
    for inst in &scene.instances {
        let name = inst.category.name().replace('_', " ");
        objects.insert(
            inst.id.0,
            SceneObject {
                id: inst.id.0,
                category: category_of_name(&name),
                name,
                region: inst.room.map_or(-1, |r| r as i32),
            },
        );
    }
    MeshScene {
        name: name.to_string(),
        render,
        instances: InstanceSource::Triangles(instance_of_triangle),
        objects: objects.into_values().collect(),
    }
}

/// Fills one chart: each texel is the material at the surface point under the texel's centre,
/// extrapolated on the triangle's plane into the border.
fn bake_chart(
    c: &Chart,
    tri: &super::mesh::Tri,
    ps: &PrimShade,
    lut: &SrgbLut,
    params: &BakeParams,
    tex: &mut TextureImage,
) {
    let footprint = c.texel as f32;
    for j in 0..c.size[1] {
        for i in 0..c.size[0] {
            // Texel (i, j)'s centre is half a texel past its corner; the chart's plane
            // coordinate `lo` sits at the corner of texel PAD.
            let a = c.lo[0] + (f64::from(i) - f64::from(PAD)) * c.texel;
            let b = c.lo[1] + (f64::from(j) - f64::from(PAD)) * c.texel;
            let q = c.origin + c.e1 * a + c.e2 * b;
            let ql = ps.to_local([q.x as f32, q.y as f32, q.z as f32]);
            let (local_n, world_n) = if tri.smooth {
                let nl = normalize(ps.smooth_normal(ql, tri.local_normal));
                (nl, ps.to_world(nl))
            } else {
                (tri.local_normal, tri.normal32)
            };
            let surf = shade::texture(ps, ps.texture, ql, shade::Axes::of(local_n), footprint);
            let rgb = shade::bake_light(
                lut,
                &surf,
                world_n,
                params.typical_ndv,
                params.typical_depth_m,
            );
            let x = (c.at[0] + i) as usize;
            let y = (c.at[1] + j) as usize;
            let k = 4 * (y * tex.width as usize + x);
            tex.rgba[k..k + 3].copy_from_slice(&rgb);
        }
    }
}

fn normalize(v: [f32; 3]) -> [f32; 3] {
    let l = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    if l > 0.0 {
        v.map(|x| x / l)
    } else {
        [0.0, 0.0, 1.0]
    }
}
