//! Tessellation of scene primitives into one world-space indexed triangle mesh, built once per
//! scene so a frame only transforms vertices.

use std::ops::Range;

use nalgebra::{Point3, Vector3};

use crate::scene::{Primitive, Scene, Shape};

/// Sides of the cylinder / truncated-cone prism (the scene docs promise 16).
pub(super) const CYLINDER_SIDES: usize = 16;
/// Longitude segments of the ellipsoid's UV sphere.
pub(super) const SPHERE_SLICES: usize = 12;
/// Latitude bands of the ellipsoid's UV sphere.
pub(super) const SPHERE_STACKS: usize = 8;

/// One triangle with its world-space supporting plane.
#[derive(Clone, Debug)]
pub(super) struct Tri {
    /// Vertex indices into `Mesh::verts`, counter-clockwise seen from outside the solid.
    pub idx: [u32; 3],
    /// Outward unit normal, world frame.
    pub normal: Vector3<f64>,
    /// Plane offset `normal · vertex`.
    pub offset: f64,
    /// `normal` in `f32` for shading.
    pub normal32: [f32; 3],
    /// Outward unit normal in the primitive's local frame (texture axis choice, flat shading).
    pub local_normal: [f32; 3],
    /// Index of the primitive.
    pub prim: u32,
    /// True where the shading normal comes from the analytic surface (curved parts).
    pub smooth: bool,
}

/// Where one primitive's vertices and triangles lie, and its bounding sphere for culling.
#[derive(Clone, Debug)]
pub(super) struct PrimMesh {
    /// Range in `Mesh::verts`.
    pub verts: Range<usize>,
    /// Range in `Mesh::tris`.
    pub tris: Range<usize>,
    /// Bounding-sphere centre (the primitive's origin).
    pub centre: Point3<f64>,
    /// Bounding-sphere radius.
    pub radius: f64,
}

/// The whole scene as triangles.
#[derive(Clone, Debug, Default)]
pub(super) struct Mesh {
    /// World-space vertices.
    pub verts: Vec<Point3<f64>>,
    /// Triangles.
    pub tris: Vec<Tri>,
    /// Per primitive, in scene order (skipped primitives get empty ranges).
    pub prims: Vec<PrimMesh>,
}

/// Local-frame vertices, and triangles as `(vertex indices, smooth)`.
type LocalMesh = (Vec<Vector3<f64>>, Vec<([usize; 3], bool)>);

/// Local-frame vertices and triangles `(indices, smooth)` of a shape; `None` for a shape with
/// non-finite or negative dimensions (it is not drawn rather than crashing the renderer).
pub(super) fn local_mesh(shape: &Shape) -> Option<LocalMesh> {
    let h = shape.local_half_extents();
    if !h.iter().all(|v| v.is_finite() && *v >= 0.0) {
        return None;
    }
    let mut v = Vec::new();
    let mut t = Vec::new();
    match *shape {
        Shape::Box { half_extents: e } => {
            for i in 0..8 {
                let sx = if i & 1 == 0 { -e.x } else { e.x };
                let sy = if i & 2 == 0 { -e.y } else { e.y };
                let sz = if i & 4 == 0 { -e.z } else { e.z };
                v.push(Vector3::new(sx, sy, sz));
            }
            // Each face as a quad of corner indices; orientation is fixed up below.
            let faces = [
                [0, 2, 6, 4],
                [1, 3, 7, 5],
                [0, 1, 5, 4],
                [2, 3, 7, 6],
                [0, 1, 3, 2],
                [4, 5, 7, 6],
            ];
            for f in faces {
                t.push(([f[0], f[1], f[2]], false));
                t.push(([f[0], f[2], f[3]], false));
            }
        }
        Shape::Cylinder {
            radius_bottom,
            radius_top,
            half_height,
        } => {
            let n = CYLINDER_SIDES;
            for (r, z) in [(radius_bottom, -half_height), (radius_top, half_height)] {
                for k in 0..n {
                    let a = std::f64::consts::TAU * k as f64 / n as f64;
                    v.push(Vector3::new(r * a.cos(), r * a.sin(), z));
                }
            }
            for k in 0..n {
                let k1 = (k + 1) % n;
                t.push(([k, k1, n + k1], true));
                t.push(([k, n + k1, n + k], true));
            }
            for k in 1..n - 1 {
                t.push(([0, k, k + 1], false));
                t.push(([n, n + k, n + k + 1], false));
            }
        }
        Shape::Ellipsoid { radii } => {
            let (ns, nt) = (SPHERE_SLICES, SPHERE_STACKS);
            v.push(Vector3::new(0.0, 0.0, radii.z));
            for j in 1..nt {
                let th = std::f64::consts::PI * j as f64 / nt as f64;
                for k in 0..ns {
                    let ph = std::f64::consts::TAU * k as f64 / ns as f64;
                    v.push(Vector3::new(
                        radii.x * th.sin() * ph.cos(),
                        radii.y * th.sin() * ph.sin(),
                        radii.z * th.cos(),
                    ));
                }
            }
            v.push(Vector3::new(0.0, 0.0, -radii.z));
            let south = v.len() - 1;
            let ring = |j: usize, k: usize| 1 + (j - 1) * ns + k % ns;
            for k in 0..ns {
                t.push(([0, ring(1, k), ring(1, k + 1)], true));
                t.push(([south, ring(nt - 1, k), ring(nt - 1, k + 1)], true));
                for j in 1..nt - 1 {
                    t.push(([ring(j, k), ring(j + 1, k), ring(j + 1, k + 1)], true));
                    t.push(([ring(j, k), ring(j + 1, k + 1), ring(j, k + 1)], true));
                }
            }
        }
    }
    Some((v, t))
}

impl Mesh {
    /// Tessellates every primitive of the scene.
    pub(super) fn build(scene: &Scene) -> Mesh {
        let mut mesh = Mesh::default();
        for (pi, prim) in scene.primitives.iter().enumerate() {
            mesh.add(pi, prim);
        }
        mesh
    }

    fn add(&mut self, pi: usize, prim: &Primitive) {
        let v0 = self.verts.len();
        let t0 = self.tris.len();
        let centre = Point3::from(prim.pose.translation.vector);
        let mut radius: f64 = 0.0;
        let finite_pose = prim.pose.translation.vector.iter().all(|x| x.is_finite())
            && prim.pose.rotation.coords.iter().all(|x| x.is_finite());
        if let (true, Some((lv, lt))) = (finite_pose, local_mesh(&prim.shape)) {
            for p in &lv {
                radius = radius.max(p.norm());
                self.verts.push(prim.pose * Point3::from(*p));
            }
            for (mut idx, smooth) in lt {
                let (a, b, c) = (lv[idx[0]], lv[idx[1]], lv[idx[2]]);
                let mut n = (b - a).cross(&(c - a));
                let scale = (b - a).norm_squared().max((c - a).norm_squared());
                // Drop slivers (cone apex, zero radii): they cover nothing and have no normal.
                if n.norm_squared() <= 1e-18 * scale * scale || scale == 0.0 {
                    continue;
                }
                // All shapes are convex around the local origin, so outward = away from it.
                if n.dot(&(a + b + c)) < 0.0 {
                    idx.swap(1, 2);
                    n = -n;
                }
                let ln = n.normalize();
                let wn = prim.pose.rotation * ln;
                let wa = self.verts[v0 + idx[0]];
                self.tris.push(Tri {
                    idx: idx.map(|i| (v0 + i) as u32),
                    normal: wn,
                    normal32: [wn.x as f32, wn.y as f32, wn.z as f32],
                    offset: wn.dot(&wa.coords),
                    local_normal: [ln.x as f32, ln.y as f32, ln.z as f32],
                    prim: pi as u32,
                    smooth,
                });
            }
        }
        self.prims.push(PrimMesh {
            verts: v0..self.verts.len(),
            tris: t0..self.tris.len(),
            centre,
            radius,
        });
    }
}
