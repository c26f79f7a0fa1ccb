//! Visibility pass: clips triangles against the near plane and a guard band, rasterizes them
//! with exact integer edge functions (top-left style tie rule, so shared edges are covered
//! exactly once) and keeps the nearest surface per pixel as `1/z` plus a triangle id.

use nalgebra::{Isometry3, Point3, Vector3};

use super::mesh::{Mesh, PrimMesh};

/// Near clipping distance in metres. Far below Habitat's 0.5 m depth minimum because labels
/// are reported for surfaces at any distance, and the camera can touch walls.
pub(super) const NEAR: f64 = 1e-3;
/// Guard band in pixels beyond each image border. Triangles inside it are rasterized without
/// clipping; it also bounds fixed-point coordinates so every product fits in `i64`.
const GUARD: f64 = 1024.0;
/// Sub-pixel bits of the fixed-point vertex coordinates.
const SUB_BITS: u32 = 8;
const ONE: i64 = 1 << SUB_BITS;
/// "No triangle" in the id buffer.
pub(super) const NO_TRI: u32 = u32::MAX;
/// At most 3 vertices plus one per clipping plane.
const MAX_POLY: usize = 8;

/// Camera model the raster pass needs, already validated.
pub(super) struct View {
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    pub width: usize,
    pub height: usize,
    pub camera_from_world: Isometry3<f64>,
    pub centre: Point3<f64>,
}

/// A vertex in the camera frame with its clip outcode (bit i set = outside plane i).
#[derive(Clone, Copy, Debug, Default)]
pub(super) struct CamVert {
    p: [f64; 3],
    code: u8,
}

impl View {
    /// Signed distances to the five clip half-spaces: near, and the four guard-band planes
    /// through the camera centre. All are genuine 3-D half-spaces, so outcodes are valid even
    /// behind the camera.
    fn plane_dists(&self, p: &[f64; 3]) -> [f64; 5] {
        let (x, y, z) = (p[0], p[1], p[2]);
        let umax = self.width as f64 - 1.0 + GUARD;
        let vmax = self.height as f64 - 1.0 + GUARD;
        [
            z - NEAR,
            self.fx * x + (self.cx + GUARD) * z,
            -self.fx * x + (umax - self.cx) * z,
            self.fy * y + (self.cy + GUARD) * z,
            -self.fy * y + (vmax - self.cy) * z,
        ]
    }

    fn outcode(&self, p: &[f64; 3]) -> u8 {
        let d = self.plane_dists(p);
        let mut c = 0;
        for (i, di) in d.iter().enumerate() {
            if *di < 0.0 {
                c |= 1 << i;
            }
        }
        c
    }

    /// Fixed-point pixel coordinates of a camera-frame point inside the clip volume.
    fn snap(&self, p: &[f64; 3]) -> (i64, i64) {
        let u = self.fx * p[0] / p[2] + self.cx;
        let v = self.fy * p[1] / p[2] + self.cy;
        (round_fixed(u * ONE as f64), round_fixed(v * ONE as f64))
    }
}

/// Nearest integer (ties away from zero) without a libm call; inputs are bounded by the guard
/// band, so the cast never saturates.
#[inline]
fn round_fixed(x: f64) -> i64 {
    let t = x as i64;
    let f = x - t as f64;
    if f >= 0.5 {
        t + 1
    } else if f <= -0.5 {
        t - 1
    } else {
        t
    }
}

/// The view frustum's side planes (camera frame, inward unit normals), slightly widened.
fn side_planes(view: &View) -> [Vector3<f64>; 4] {
    let tan_x = (view.cx.max(view.width as f64 - 1.0 - view.cx) + 1.0) / view.fx;
    let tan_y = (view.cy.max(view.height as f64 - 1.0 - view.cy) + 1.0) / view.fy;
    [
        Vector3::new(1.0, 0.0, tan_x).normalize(),
        Vector3::new(-1.0, 0.0, tan_x).normalize(),
        Vector3::new(0.0, 1.0, tan_y).normalize(),
        Vector3::new(0.0, -1.0, tan_y).normalize(),
    ]
}

/// Whether a primitive's bounding sphere can be seen (near plane and frustum sides), with
/// `r`, `t` the camera-from-world rotation and translation.
#[inline]
fn sphere_visible(
    pm: &PrimMesh,
    r: &nalgebra::Rotation3<f64>,
    t: &Vector3<f64>,
    side: &[Vector3<f64>; 4],
) -> bool {
    let c = r * pm.centre.coords + t;
    !(c.z + pm.radius < NEAR || side.iter().any(|n| n.dot(&c) < -pm.radius))
}

/// `(primitives that pass culling, primitives with triangles)` for a view: the benchmark's
/// measure of how much the culling keeps.
pub(super) fn visible_clusters(mesh: &Mesh, view: &View) -> (usize, usize) {
    let side = side_planes(view);
    let r = view.camera_from_world.rotation.to_rotation_matrix();
    let t = view.camera_from_world.translation.vector;
    let with_tris = mesh.prims.iter().filter(|p| !p.tris.is_empty());
    let total = with_tris.clone().count();
    let drawn = with_tris
        .filter(|p| sphere_visible(p, &r, &t, &side))
        .count();
    (drawn, total)
}

/// Rasterizes every potentially visible triangle of `mesh` into `inv_z` / `ids`, in the
/// mesh's order (the built-in renderer: its frames stay bit-identical).
pub(super) fn rasterize(
    mesh: &Mesh,
    view: &View,
    verts: &mut Vec<CamVert>,
    inv_z: &mut [f32],
    ids: &mut [u32],
) {
    verts.clear();
    verts.resize(mesh.verts.len(), CamVert::default());
    let r = view.camera_from_world.rotation.to_rotation_matrix();
    let t = view.camera_from_world.translation.vector;
    let side = side_planes(view);
    for pm in &mesh.prims {
        // Bounding-sphere culling against near plane and the view frustum.
        if pm.tris.is_empty() || !sphere_visible(pm, &r, &t, &side) {
            continue;
        }
        draw_cluster(mesh, pm, view, &r, verts, inv_z, ids);
    }
}

/// Side of the occlusion tiles, pixels.
const TILE: usize = 16;
/// Scratch of [`rasterize_occluded`], kept in the frame to avoid reallocating.
#[derive(Clone, Debug, Default)]
pub(super) struct Occlusion {
    /// Per tile, the smallest `1/z` of its pixels (its farthest surface); 0 while any pixel
    /// is empty.
    tiles: Vec<f32>,
    /// Tiles a cluster may have drawn into since their value was computed.
    dirty: Vec<bool>,
    /// Frustum-visible clusters with their camera-frame centres, sorted near to far.
    order: Vec<(f64, usize, [f64; 3])>,
    /// Clusters culled as hidden in the last frame (the benchmark's measure).
    pub culled: usize,
    /// Clusters drawn in the last frame.
    pub drawn: usize,
}

/// [`rasterize`] for large scenes: clusters front to back, each skipped when its bounding
/// sphere's screen rectangle lies on tiles whose every pixel is already nearer than the
/// sphere's nearest point (what walls hide in a house). The same surfaces win every pixel;
/// only exact depth ties may resolve to another triangle than in mesh order.
pub(super) fn rasterize_occluded(
    mesh: &Mesh,
    view: &View,
    verts: &mut Vec<CamVert>,
    inv_z: &mut [f32],
    ids: &mut [u32],
    occ: &mut Occlusion,
) {
    verts.clear();
    verts.resize(mesh.verts.len(), CamVert::default());
    let r = view.camera_from_world.rotation.to_rotation_matrix();
    let t = view.camera_from_world.translation.vector;
    let side = side_planes(view);
    occ.order.clear();
    for (i, pm) in mesh.prims.iter().enumerate() {
        if pm.tris.is_empty() || !sphere_visible(pm, &r, &t, &side) {
            continue;
        }
        let c = r * pm.centre.coords + t;
        occ.order.push((c.z, i, [c.x, c.y, c.z]));
    }
    occ.order.sort_by(|a, b| a.0.total_cmp(&b.0));
    let (tw, th) = (view.width.div_ceil(TILE), view.height.div_ceil(TILE));
    occ.tiles.clear();
    occ.tiles.resize(tw * th, 0.0);
    occ.dirty.clear();
    occ.dirty.resize(tw * th, false);
    occ.culled = 0;
    occ.drawn = 0;
    let order = std::mem::take(&mut occ.order);
    for &(_, i, c) in &order {
        let pm = &mesh.prims[i];
        let rect = match screen_rect(view, c, pm.radius, tw, th) {
            // The sphere projects beside the image: nothing of it can be drawn.
            Footprint::Outside => continue,
            Footprint::Tiles(rect) => Some(rect),
            Footprint::Unknown => None,
        };
        if let Some((x0, x1, y0, y1)) = rect {
            // A margin over float rounding of the per-pixel 1/z.
            let nearest = (1.0 / (c[2] - pm.radius) * (1.0 + 1e-3)) as f32;
            // Tiles are brought up to date only where a test reads them.
            let hidden = (y0..=y1).all(|ty| {
                (x0..=x1).all(|tx| {
                    let k = ty * tw + tx;
                    if occ.dirty[k] {
                        occ.tiles[k] = farthest_in_tile(view, inv_z, tx, ty);
                        occ.dirty[k] = false;
                    }
                    occ.tiles[k] > nearest
                })
            });
            if hidden {
                occ.culled += 1;
                continue;
            }
        }
        draw_cluster(mesh, pm, view, &r, verts, inv_z, ids);
        occ.drawn += 1;
        // What the cluster drew lies inside its rectangle (or anywhere, if it reached the
        // near plane).
        let (x0, x1, y0, y1) = rect.unwrap_or((0, tw - 1, 0, th - 1));
        for ty in y0..=y1 {
            occ.dirty[ty * tw + x0..=ty * tw + x1].fill(true);
        }
    }
    occ.order = order;
}

/// Where a cluster's bounding sphere can appear on the image.
enum Footprint {
    /// On the tiles `(x0, x1, y0, y1)`, inclusive.
    Tiles((usize, usize, usize, usize)),
    /// Nowhere on the image.
    Outside,
    /// Not bounded: the sphere reaches the near plane.
    Unknown,
}

/// The tiles a sphere at camera-frame `c` with radius `radius` can cover, with a pixel of
/// margin for vertex snapping.
fn screen_rect(view: &View, c: [f64; 3], radius: f64, tw: usize, th: usize) -> Footprint {
    let (z_near, z_far) = (c[2] - radius, c[2] + radius);
    if z_near <= NEAR {
        return Footprint::Unknown;
    }
    // x/z over the sphere is at most (x + r) / z_near for a positive numerator and at most
    // (x + r) / z_far for a negative one; taking both bounds covers either case.
    let bound = |a: f64| [a / z_near, a / z_far];
    let [ux0, ux1] = bound(c[0] - radius);
    let [uy0, uy1] = bound(c[1] - radius);
    let [vx0, vx1] = bound(c[0] + radius);
    let [vy0, vy1] = bound(c[1] + radius);
    let u0 = view.fx * ux0.min(ux1) + view.cx - 1.0;
    let u1 = view.fx * vx0.max(vx1) + view.cx + 1.0;
    let v0 = view.fy * uy0.min(uy1) + view.cy - 1.0;
    let v1 = view.fy * vy0.max(vy1) + view.cy + 1.0;
    if u1 < 0.0 || v1 < 0.0 || u0 >= view.width as f64 || v0 >= view.height as f64 {
        return Footprint::Outside;
    }
    let tile = |p: f64, n: usize| ((p.floor().max(0.0) as usize) / TILE).min(n - 1);
    Footprint::Tiles((tile(u0, tw), tile(u1, tw), tile(v0, th), tile(v1, th)))
}

/// The smallest `1/z` (farthest surface, 0 for an empty pixel) of tile `(tx, ty)`.
fn farthest_in_tile(view: &View, inv_z: &[f32], tx: usize, ty: usize) -> f32 {
    let cols = tx * TILE..((tx + 1) * TILE).min(view.width);
    let mut far = f32::INFINITY;
    for y in ty * TILE..((ty + 1) * TILE).min(view.height) {
        for &z in &inv_z[y * view.width + cols.start..y * view.width + cols.end] {
            far = far.min(z);
        }
    }
    far
}

/// Transforms one cluster's vertices and rasterizes its front-facing triangles.
fn draw_cluster(
    mesh: &Mesh,
    pm: &PrimMesh,
    view: &View,
    r: &nalgebra::Rotation3<f64>,
    verts: &mut [CamVert],
    inv_z: &mut [f32],
    ids: &mut [u32],
) {
    let t = view.camera_from_world.translation.vector;
    for vi in pm.verts.clone() {
        let p = r * mesh.verts[vi].coords + t;
        let p = [p.x, p.y, p.z];
        verts[vi] = CamVert {
            p,
            code: view.outcode(&p),
        };
    }
    for ti in pm.tris.clone() {
        let tri = &mesh.tris[ti];
        // Back-face culling in world space: the camera must be strictly in front.
        let d_cam = tri.offset - tri.normal.dot(&view.centre.coords);
        if d_cam >= -1e-12 {
            continue;
        }
        let [a, b, c] = tri.idx.map(|i| verts[i as usize]);
        if a.code & b.code & c.code != 0 {
            continue;
        }
        // 1/z over the image: for the camera-frame plane n·p = d and pixel ray r(u, v),
        // z = d / (n·r), so 1/z is affine in (u, v) and exact for the unclipped triangle.
        let n = r * tri.normal;
        let plane = [
            n.x / (view.fx * d_cam),
            n.y / (view.fy * d_cam),
            (n.z - n.x * view.cx / view.fx - n.y * view.cy / view.fy) / d_cam,
        ];
        let mut poly = [(0i64, 0i64); MAX_POLY];
        let count;
        if a.code | b.code | c.code == 0 {
            poly[0] = view.snap(&a.p);
            poly[1] = view.snap(&b.p);
            poly[2] = view.snap(&c.p);
            count = 3;
        } else {
            let mut pts = [[0.0; 3]; MAX_POLY];
            let n = clip(view, [a.p, b.p, c.p], &mut pts);
            for k in 0..n {
                poly[k] = view.snap(&pts[k]);
            }
            count = n;
        }
        fill_polygon(&mut poly, count, plane, ti as u32, view, inv_z, ids);
    }
}

/// Sutherland–Hodgman clipping against the five half-spaces. Intersections are always
/// interpolated from the inside endpoint to the outside one, so two triangles sharing an edge
/// compute bit-identical new vertices and stay watertight.
fn clip(view: &View, tri: [[f64; 3]; 3], out: &mut [[f64; 3]; MAX_POLY]) -> usize {
    let mut buf_a = [[0.0; 3]; MAX_POLY];
    let mut n = 3;
    buf_a[..3].copy_from_slice(&tri);
    let mut buf_b = [[0.0; 3]; MAX_POLY];
    for plane in 0..5 {
        let (src, dst) = if plane % 2 == 0 {
            (&buf_a, &mut buf_b)
        } else {
            (&buf_b, &mut buf_a)
        };
        let mut m = 0;
        for i in 0..n {
            let p = src[i];
            let q = src[(i + 1) % n];
            let dp = view.plane_dists(&p)[plane];
            let dq = view.plane_dists(&q)[plane];
            if dp >= 0.0 && m < MAX_POLY {
                dst[m] = p;
                m += 1;
            }
            if (dp >= 0.0) != (dq >= 0.0) {
                let (inside, outside, di, dout) = if dp >= 0.0 {
                    (p, q, dp, dq)
                } else {
                    (q, p, dq, dp)
                };
                let s = di / (di - dout);
                if m < MAX_POLY {
                    dst[m] = [
                        inside[0] + (outside[0] - inside[0]) * s,
                        inside[1] + (outside[1] - inside[1]) * s,
                        inside[2] + (outside[2] - inside[2]) * s,
                    ];
                    m += 1;
                }
            }
        }
        n = m;
        if n < 3 {
            return 0;
        }
    }
    // Five planes: the last pass wrote into buf_b.
    out[..n].copy_from_slice(&buf_b[..n]);
    n
}

/// Smallest `x` in `[lo, hi + 1]` with `a·x + c ≥ 0`, for `a > 0`.
fn first_inside(a: i64, c: i64, lo: i64, hi: i64) -> i64 {
    // Truncating estimate; the exact integer loops below fix the last step.
    let est = -(c as f64) / a as f64;
    let mut x = est.clamp(lo as f64, (hi + 1) as f64) as i64;
    while x > lo && a * (x - 1) + c >= 0 {
        x -= 1;
    }
    while x <= hi && a * x + c < 0 {
        x += 1;
    }
    x
}

/// Largest `x` in `[lo - 1, hi]` with `a·x + c ≥ 0`, for `a < 0`.
fn last_inside(a: i64, c: i64, lo: i64, hi: i64) -> i64 {
    let est = c as f64 / -(a as f64);
    let mut x = est.clamp((lo - 1) as f64, hi as f64) as i64;
    while x < hi && a * (x + 1) + c >= 0 {
        x += 1;
    }
    while x >= lo && a * x + c < 0 {
        x -= 1;
    }
    x
}

/// Fills a convex polygon in fixed-point pixel coordinates, testing pixel centres.
fn fill_polygon(
    poly: &mut [(i64, i64); MAX_POLY],
    count: usize,
    plane: [f64; 3],
    id: u32,
    view: &View,
    inv_z: &mut [f32],
    ids: &mut [u32],
) {
    // Drop repeated vertices (snapping can merge them); a zero-length edge would reject all.
    let mut n = 0;
    for i in 0..count {
        if n == 0 || poly[i] != poly[n - 1] {
            poly[n] = poly[i];
            n += 1;
        }
    }
    while n > 1 && poly[n - 1] == poly[0] {
        n -= 1;
    }
    if n < 3 {
        return;
    }
    let mut area2 = 0i64;
    for i in 0..n {
        let (p, q) = (poly[i], poly[(i + 1) % n]);
        area2 += p.0 * q.1 - q.0 * p.1;
    }
    // Front faces wind negatively in the y-down image (outward normal towards the camera).
    if area2 >= 0 {
        return;
    }
    let (mut xmin, mut xmax, mut ymin, mut ymax) = (i64::MAX, i64::MIN, i64::MAX, i64::MIN);
    for p in &poly[..n] {
        xmin = xmin.min(p.0);
        xmax = xmax.max(p.0);
        ymin = ymin.min(p.1);
        ymax = ymax.max(p.1);
    }
    let w = view.width as i64;
    let h = view.height as i64;
    let px0 = ((xmin + ONE - 1) >> SUB_BITS).max(0);
    let px1 = (xmax >> SUB_BITS).min(w - 1);
    let py0 = ((ymin + ONE - 1) >> SUB_BITS).max(0);
    let py1 = (ymax >> SUB_BITS).min(h - 1);
    if px0 > px1 || py0 > py1 {
        return;
    }
    // Edge i: E(P) = dy·(Px − Vx) − dx·(Py − Vy) > 0 inside. Ties (E = 0) belong to the edge
    // only for one of the two directions a shared edge has, so neighbours never both draw a
    // pixel and never both skip it.
    let mut ea = [0i64; MAX_POLY];
    let mut ec = [0i64; MAX_POLY];
    let mut estep = [0i64; MAX_POLY];
    for i in 0..n {
        let (p, q) = (poly[i], poly[(i + 1) % n]);
        let (dx, dy) = (q.0 - p.0, q.1 - p.1);
        let owned = dy > 0 || (dy == 0 && dx < 0);
        let bias = if owned { 0 } else { 1 };
        ea[i] = dy * ONE;
        ec[i] = -dy * p.0 - dx * (py0 * ONE - p.1) - bias;
        estep[i] = -dx * ONE;
    }
    let a32 = plane[0] as f32;
    for y in py0..=py1 {
        let mut lo = px0;
        let mut hi = px1;
        for i in 0..n {
            let (a, c) = (ea[i], ec[i]);
            if a > 0 {
                lo = lo.max(first_inside(a, c, px0, px1));
            } else if a < 0 {
                hi = hi.min(last_inside(a, c, px0, px1));
            } else if c < 0 {
                hi = lo - 1;
            }
            ec[i] += estep[i];
        }
        if lo > hi {
            continue;
        }
        let base = (plane[1] * y as f64 + plane[2]) as f32;
        let row = y as usize * view.width;
        let zs = &mut inv_z[row + lo as usize..=row + hi as usize];
        let is = &mut ids[row + lo as usize..=row + hi as usize];
        let mut xf = lo as f32;
        for (z, t) in zs.iter_mut().zip(is.iter_mut()) {
            let iz = base + a32 * xf;
            if iz > *z {
                *z = iz;
                *t = id;
            }
            xf += 1.0;
        }
    }
}
