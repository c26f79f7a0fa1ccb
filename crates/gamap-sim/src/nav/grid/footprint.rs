//! Horizontal footprints of primitives and the planar distance tests the agent disc needs.
//!
//! A footprint is the XY region a primitive covers within a height band `[lo, hi]`:
//! - boxes (any orientation): the exact projection of the box clipped to the band (the convex
//!   hull of the corners inside the band and the box edges' crossings of the band planes), so an
//!   upright box rotated about z gives its exact oriented rectangle;
//! - upright cylinders / truncated cones: the exact disc of the largest radius inside the band;
//! - tilted cylinders: the band-clipped projection of the circumscribed 16-gon prism
//!   (conservative: it contains the cone);
//! - ellipsoids: the ellipse that contains the band section (exact horizontal section for an
//!   upright ellipsoid, the whole shadow for a tilted one), replaced by its circumscribed 32-gon
//!   (conservative by at most 0.5 % of the semi-axes) so all tests stay polygon tests.

use nalgebra::{Matrix2, Matrix3, Point2, Point3, Vector2, Vector3};

use crate::scene::{Primitive, Shape};

/// Sides of the polygon that replaces an ellipse.
const ELLIPSE_SIDES: usize = 32;
/// Sides of the prism that replaces a tilted cylinder (the renderer's tessellation).
const PRISM_SIDES: usize = 16;
/// Tolerance for "the local z axis is vertical".
const UPRIGHT_TOL: f64 = 1e-9;

/// The XY region a primitive occupies within a height band.
#[derive(Clone, Debug, PartialEq)]
pub enum Footprint {
    /// A disc.
    Disc {
        /// Centre (world XY).
        center: Point2<f64>,
        /// Radius in metres.
        radius: f64,
    },
    /// A convex polygon, counter-clockwise, with at least one vertex (one vertex is a point,
    /// two a segment).
    Polygon(Vec<Point2<f64>>),
}

impl Footprint {
    /// The footprint of `prim` within the world height band `[lo, hi]`, or `None` when the
    /// primitive does not reach into the band. Infinite bounds give the whole shadow.
    pub fn of_primitive(prim: &Primitive, lo: f64, hi: f64) -> Option<Footprint> {
        let (zmin, zmax) = z_extent(prim);
        if !(zmax > lo && zmin < hi) {
            return None;
        }
        let rot = prim.pose.rotation;
        let axis_z = rot * Vector3::z();
        let upright = (axis_z.z.abs() - 1.0).abs() < UPRIGHT_TOL;
        let c = prim.pose.translation.vector;
        match prim.shape {
            Shape::Box { half_extents: h } => {
                let verts: Vec<Point3<f64>> = (0..8)
                    .map(|i| {
                        let s = |bit: usize| if i & bit == 0 { -1.0 } else { 1.0 };
                        prim.pose * Point3::new(s(1) * h.x, s(2) * h.y, s(4) * h.z)
                    })
                    .collect();
                let mut edges = Vec::with_capacity(12);
                for i in 0..8usize {
                    for bit in [1usize, 2, 4] {
                        if i & bit == 0 {
                            edges.push((i, i | bit));
                        }
                    }
                }
                clipped_polygon(&verts, &edges, lo, hi)
            }
            Shape::Cylinder {
                radius_bottom,
                radius_top,
                half_height,
            } => {
                if upright {
                    // Local z maps to world ±z, so the radius is linear in world z.
                    let (z0, z1) = (c.z - half_height, c.z + half_height);
                    let (r_at_z0, r_at_z1) = if axis_z.z > 0.0 {
                        (radius_bottom, radius_top)
                    } else {
                        (radius_top, radius_bottom)
                    };
                    let a = lo.max(z0);
                    let b = hi.min(z1);
                    let r_at = |z: f64| {
                        if z1 > z0 {
                            r_at_z0 + (r_at_z1 - r_at_z0) * ((z - z0) / (z1 - z0)).clamp(0.0, 1.0)
                        } else {
                            r_at_z0.max(r_at_z1)
                        }
                    };
                    let radius = r_at(a).max(r_at(b)).max(0.0);
                    Some(Footprint::Disc {
                        center: Point2::new(c.x, c.y),
                        radius,
                    })
                } else {
                    let scale = 1.0 / (std::f64::consts::PI / PRISM_SIDES as f64).cos();
                    let mut verts = Vec::with_capacity(2 * PRISM_SIDES);
                    for (z, r) in [(-half_height, radius_bottom), (half_height, radius_top)] {
                        for k in 0..PRISM_SIDES {
                            let a = std::f64::consts::TAU * k as f64 / PRISM_SIDES as f64;
                            let rr = r.max(0.0) * scale;
                            verts.push(prim.pose * Point3::new(rr * a.cos(), rr * a.sin(), z));
                        }
                    }
                    let mut edges = Vec::with_capacity(3 * PRISM_SIDES);
                    for k in 0..PRISM_SIDES {
                        let next = (k + 1) % PRISM_SIDES;
                        edges.push((k, next));
                        edges.push((PRISM_SIDES + k, PRISM_SIDES + next));
                        edges.push((k, PRISM_SIDES + k));
                    }
                    clipped_polygon(&verts, &edges, lo, hi)
                }
            }
            Shape::Ellipsoid { radii } => {
                // World-from-unit-ball linear map M = R diag(radii); the shadow of the
                // ellipsoid is the ellipse {P M u : |u| <= 1} with shape matrix (PM)(PM)^T.
                let m = rot.to_rotation_matrix().into_inner() * Matrix3::from_diagonal(&radii);
                let pm = m.fixed_view::<2, 3>(0, 0).into_owned();
                let mut shape = pm * pm.transpose();
                if upright {
                    // The horizontal section at height z scales the ellipse by
                    // sqrt(1 - ((z - zc)/rz)^2); the band's widest section is nearest the centre.
                    let rz = (m.row(2).norm()).max(f64::MIN_POSITIVE);
                    let zn = c.z.clamp(lo, hi);
                    let u = ((zn - c.z) / rz).clamp(-1.0, 1.0);
                    shape *= (1.0 - u * u).max(0.0);
                }
                Some(ellipse_polygon(Point2::new(c.x, c.y), &shape))
            }
        }
    }

    /// Axis-aligned bounds `(min, max)` of the footprint.
    pub fn aabb(&self) -> (Point2<f64>, Point2<f64>) {
        match self {
            Footprint::Disc { center, radius } => (
                Point2::new(center.x - radius, center.y - radius),
                Point2::new(center.x + radius, center.y + radius),
            ),
            // An empty polygon (never built here) gets an inverted box that meets nothing.
            Footprint::Polygon(v) => v.iter().fold(
                (
                    Point2::new(f64::INFINITY, f64::INFINITY),
                    Point2::new(f64::NEG_INFINITY, f64::NEG_INFINITY),
                ),
                |(lo, hi), p| (lo.inf(p), hi.sup(p)),
            ),
        }
    }

    /// Euclidean distance from `p` to the footprint (0 inside; infinite for an empty polygon).
    pub fn distance_to_point(&self, p: Point2<f64>) -> f64 {
        match self {
            Footprint::Disc { center, radius } => ((p - center).norm() - radius).max(0.0),
            Footprint::Polygon(v) => polygon_point_distance(v, p),
        }
    }

    /// Euclidean distance from the segment `a`–`b` to the footprint (0 if they touch).
    pub fn distance_to_segment(&self, a: Point2<f64>, b: Point2<f64>) -> f64 {
        match self {
            Footprint::Disc { center, radius } => {
                (point_segment_distance(*center, a, b) - radius).max(0.0)
            }
            Footprint::Polygon(v) => {
                if polygon_contains(v, a) || polygon_contains(v, b) {
                    return 0.0;
                }
                let n = v.len();
                if n == 1 {
                    return point_segment_distance(v[0], a, b);
                }
                let mut best = f64::INFINITY;
                for i in 0..n {
                    let (p, q) = (v[i], v[(i + 1) % n]);
                    best = best.min(segment_segment_distance(a, b, p, q));
                    if n == 2 {
                        break;
                    }
                }
                best
            }
        }
    }
}

/// Exact world z-extent of a primitive (ellipsoids and boxes exact; tilted cylinders use their
/// bounding box, which is slightly conservative).
fn z_extent(prim: &Primitive) -> (f64, f64) {
    let cz = prim.pose.translation.vector.z;
    match prim.shape {
        Shape::Ellipsoid { radii } => {
            let m = prim.pose.rotation.to_rotation_matrix().into_inner()
                * Matrix3::from_diagonal(&radii);
            let h = m.row(2).norm();
            (cz - h, cz + h)
        }
        _ => {
            let (lo, hi) = prim.world_aabb();
            (lo.z, hi.z)
        }
    }
}

/// Projection onto XY of a convex polyhedron (vertices + edges) clipped to `z in [lo, hi]`.
fn clipped_polygon(
    verts: &[Point3<f64>],
    edges: &[(usize, usize)],
    lo: f64,
    hi: f64,
) -> Option<Footprint> {
    let mut pts: Vec<Point2<f64>> = verts
        .iter()
        .filter(|v| v.z >= lo && v.z <= hi)
        .map(|v| Point2::new(v.x, v.y))
        .collect();
    for &(i, j) in edges {
        let (a, b) = (verts[i], verts[j]);
        for plane in [lo, hi] {
            if !plane.is_finite() || (a.z - plane) * (b.z - plane) > 0.0 || a.z == b.z {
                continue;
            }
            let t = (plane - a.z) / (b.z - a.z);
            let p = a + (b - a) * t;
            pts.push(Point2::new(p.x, p.y));
        }
    }
    let hull = convex_hull(pts);
    if hull.is_empty() {
        None
    } else {
        Some(Footprint::Polygon(hull))
    }
}

/// The polygon circumscribing the ellipse `{c + L u : |u| <= 1}` with `L L^T = shape`: the
/// affine image of the unit circle's circumscribed regular polygon, which stays tangent and
/// contains the ellipse.
fn ellipse_polygon(c: Point2<f64>, shape: &Matrix2<f64>) -> Footprint {
    // Closed-form eigen decomposition of the symmetric 2×2 matrix.
    let (a, b, d) = (shape[(0, 0)], shape[(0, 1)], shape[(1, 1)]);
    let mean = 0.5 * (a + d);
    let diff = 0.5 * (a - d);
    let rad = (diff * diff + b * b).sqrt();
    let l1 = (mean + rad).max(0.0);
    let l2 = (mean - rad).max(0.0);
    let theta = 0.5 * (2.0 * b).atan2(a - d);
    let e1 = Vector2::new(theta.cos(), theta.sin());
    let e2 = Vector2::new(-theta.sin(), theta.cos());
    let scale = 1.0 / (std::f64::consts::PI / ELLIPSE_SIDES as f64).cos();
    let (s1, s2) = (l1.sqrt() * scale, l2.sqrt() * scale);
    let pts = (0..ELLIPSE_SIDES)
        .map(|k| {
            let t = std::f64::consts::TAU * k as f64 / ELLIPSE_SIDES as f64;
            c + e1 * (s1 * t.cos()) + e2 * (s2 * t.sin())
        })
        .collect();
    Footprint::Polygon(convex_hull(pts))
}

fn cross(o: Point2<f64>, a: Point2<f64>, b: Point2<f64>) -> f64 {
    (a.x - o.x) * (b.y - o.y) - (a.y - o.y) * (b.x - o.x)
}

/// Andrew's monotone chain; counter-clockwise, collinear and duplicate points dropped.
fn convex_hull(mut pts: Vec<Point2<f64>>) -> Vec<Point2<f64>> {
    pts.retain(|p| p.x.is_finite() && p.y.is_finite());
    pts.sort_by(|a, b| a.x.total_cmp(&b.x).then(a.y.total_cmp(&b.y)));
    pts.dedup_by(|a, b| (*a - *b).norm() < 1e-12);
    if pts.len() <= 2 {
        return pts;
    }
    let mut hull: Vec<Point2<f64>> = Vec::with_capacity(2 * pts.len());
    let forward: Vec<Point2<f64>> = pts.clone();
    let backward: Vec<Point2<f64>> = pts.iter().rev().copied().collect();
    for chain in [forward, backward] {
        let start = hull.len();
        for p in chain {
            while hull.len() >= start + 2
                && cross(hull[hull.len() - 2], hull[hull.len() - 1], p) <= 1e-15
            {
                hull.pop();
            }
            hull.push(p);
        }
        hull.pop();
    }
    if hull.len() < 3 {
        // All points collinear: keep the two extremes as a segment.
        return vec![pts[0], pts[pts.len() - 1]];
    }
    hull
}

/// True when `p` lies in the closed convex polygon (CCW, at least 3 vertices).
fn polygon_contains(v: &[Point2<f64>], p: Point2<f64>) -> bool {
    let n = v.len();
    if n < 3 {
        return false;
    }
    (0..n).all(|i| cross(v[i], v[(i + 1) % n], p) >= 0.0)
}

fn polygon_point_distance(v: &[Point2<f64>], p: Point2<f64>) -> f64 {
    if polygon_contains(v, p) {
        return 0.0;
    }
    let n = v.len();
    if n == 1 {
        return (p - v[0]).norm();
    }
    let mut best = f64::INFINITY;
    for i in 0..n {
        best = best.min(point_segment_distance(p, v[i], v[(i + 1) % n]));
    }
    best
}

/// Distance from `p` to the segment `a`–`b`.
fn point_segment_distance(p: Point2<f64>, a: Point2<f64>, b: Point2<f64>) -> f64 {
    let ab = b - a;
    let len2 = ab.norm_squared();
    if len2 == 0.0 {
        return (p - a).norm();
    }
    let t = ((p - a).dot(&ab) / len2).clamp(0.0, 1.0);
    (p - (a + ab * t)).norm()
}

fn segments_intersect(a: Point2<f64>, b: Point2<f64>, c: Point2<f64>, d: Point2<f64>) -> bool {
    let d1 = cross(c, d, a);
    let d2 = cross(c, d, b);
    let d3 = cross(a, b, c);
    let d4 = cross(a, b, d);
    ((d1 > 0.0 && d2 < 0.0) || (d1 < 0.0 && d2 > 0.0))
        && ((d3 > 0.0 && d4 < 0.0) || (d3 < 0.0 && d4 > 0.0))
}

/// Distance between segments `a`–`b` and `c`–`d` (0 when they cross).
fn segment_segment_distance(a: Point2<f64>, b: Point2<f64>, c: Point2<f64>, d: Point2<f64>) -> f64 {
    if segments_intersect(a, b, c, d) {
        return 0.0;
    }
    point_segment_distance(a, c, d)
        .min(point_segment_distance(b, c, d))
        .min(point_segment_distance(c, a, b))
        .min(point_segment_distance(d, a, b))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::{InstanceId, Material, PartKind, Texture};
    use nalgebra::{Isometry3, Translation3, UnitQuaternion};

    fn prim(shape: Shape, pose: Isometry3<f64>) -> Primitive {
        Primitive {
            shape,
            pose,
            instance: InstanceId(1),
            part: PartKind::Body,
            material: Material::new(Texture::Plain, [0.5; 3], 0),
        }
    }

    #[test]
    fn rotated_box_gives_its_exact_rectangle() {
        let pose = Isometry3::from_parts(
            Translation3::new(1.0, 2.0, 0.5),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::FRAC_PI_4),
        );
        let p = prim(
            Shape::Box {
                half_extents: Vector3::new(0.5, 0.5, 0.5),
            },
            pose,
        );
        let fp = Footprint::of_primitive(&p, 0.1, 0.88).expect("box reaches the band");
        let Footprint::Polygon(v) = &fp else {
            panic!("box footprint is a polygon")
        };
        assert_eq!(v.len(), 4);
        // A diamond with half-diagonal 0.5·√2 around (1, 2).
        let h = 0.5 * 2f64.sqrt();
        assert!(fp.distance_to_point(Point2::new(1.0 + h - 1e-6, 2.0)) == 0.0);
        assert!((fp.distance_to_point(Point2::new(1.0 + h + 0.1, 2.0)) - 0.1).abs() < 1e-9);
        // Distance along a face normal (direction 45°).
        let n = Vector2::new(1.0, 1.0).normalize();
        let q = Point2::new(1.0, 2.0) + n * 0.8;
        assert!((fp.distance_to_point(q) - 0.3).abs() < 1e-9);
    }

    #[test]
    fn bands_exclude_floors_and_ceilings_and_clip_tilted_boxes() {
        let floor = prim(
            Shape::Box {
                half_extents: Vector3::new(5.0, 5.0, 0.05),
            },
            Isometry3::translation(0.0, 0.0, -0.05),
        );
        assert!(Footprint::of_primitive(&floor, 0.1, 0.88).is_none());
        let lintel = prim(
            Shape::Box {
                half_extents: Vector3::new(0.5, 0.05, 0.2),
            },
            Isometry3::translation(0.0, 0.0, 2.2),
        );
        assert!(Footprint::of_primitive(&lintel, 0.1, 0.88).is_none());
        // A plank tilted 45° about y: 2 m long, through the origin at z = 1. Within the band
        // z in [0.1, 0.88] only the part with x in [0.12, 0.9] (± half thickness) remains.
        let tilt = prim(
            Shape::Box {
                half_extents: Vector3::new(2.0, 0.1, 1e-3),
            },
            Isometry3::from_parts(
                Translation3::new(0.0, 0.0, 1.0),
                UnitQuaternion::from_axis_angle(&Vector3::y_axis(), std::f64::consts::FRAC_PI_4),
            ),
        );
        let fp = Footprint::of_primitive(&tilt, 0.1, 0.88).expect("plank crosses the band");
        let (lo, hi) = fp.aabb();
        // Rotating +x by +45° about y sends local x = s to (s cos, 0, 1 - s sin), so the band
        // keeps world x = 1 - z in [0.12, 0.9].
        assert!((lo.x - 0.12).abs() < 2e-3, "{lo:?}");
        assert!((hi.x - 0.9).abs() < 2e-3, "{hi:?}");
        assert!((lo.y + 0.1).abs() < 1e-9 && (hi.y - 0.1).abs() < 1e-9);
    }

    #[test]
    fn cone_section_uses_the_widest_radius_inside_the_band() {
        // Cone from r = 0.4 at z = 0 to r = 0 at z = 2: inside [0.1, 0.88] the widest is at 0.1.
        let p = prim(
            Shape::Cylinder {
                radius_bottom: 0.4,
                radius_top: 0.0,
                half_height: 1.0,
            },
            Isometry3::translation(0.0, 0.0, 1.0),
        );
        let Some(Footprint::Disc { radius, .. }) = Footprint::of_primitive(&p, 0.1, 0.88) else {
            panic!("upright cone gives a disc")
        };
        assert!((radius - 0.38).abs() < 1e-12);
        // The whole shadow is the base.
        let Some(Footprint::Disc { radius, .. }) =
            Footprint::of_primitive(&p, f64::NEG_INFINITY, f64::INFINITY)
        else {
            panic!("upright cone gives a disc")
        };
        assert!((radius - 0.4).abs() < 1e-12);
    }

    #[test]
    fn ellipsoid_section_contains_the_true_section_and_is_tight() {
        // Sphere-like ellipsoid, semi-axes (0.5, 0.3, 0.4), centre at z = 1.1: the band top
        // 0.88 is 0.22 below the centre, so the section scale is sqrt(1 - (0.22/0.4)^2).
        let p = prim(
            Shape::Ellipsoid {
                radii: Vector3::new(0.5, 0.3, 0.4),
            },
            Isometry3::translation(0.0, 0.0, 1.1),
        );
        let fp = Footprint::of_primitive(&p, 0.1, 0.88).expect("reaches the band");
        let s = (1.0 - (0.22f64 / 0.4).powi(2)).sqrt();
        let (lo, hi) = fp.aabb();
        assert!(hi.x >= 0.5 * s - 1e-12 && hi.x <= 0.5 * s * 1.006, "{hi:?}");
        assert!(hi.y >= 0.3 * s - 1e-12 && hi.y <= 0.3 * s * 1.006, "{hi:?}");
        assert!((lo.x + hi.x).abs() < 1e-9);
        // Entirely above the band: no footprint.
        let high = prim(
            Shape::Ellipsoid {
                radii: Vector3::new(0.5, 0.3, 0.4),
            },
            Isometry3::translation(0.0, 0.0, 1.3),
        );
        assert!(Footprint::of_primitive(&high, 0.1, 0.88).is_none());
    }

    #[test]
    fn segment_distances_match_hand_cases() {
        let sq = Footprint::Polygon(convex_hull(vec![
            Point2::new(0.0, 0.0),
            Point2::new(1.0, 0.0),
            Point2::new(1.0, 1.0),
            Point2::new(0.0, 1.0),
        ]));
        // Passing 0.2 above the top face.
        let d = sq.distance_to_segment(Point2::new(-1.0, 1.2), Point2::new(2.0, 1.2));
        assert!((d - 0.2).abs() < 1e-12);
        // Crossing through.
        assert_eq!(
            sq.distance_to_segment(Point2::new(-1.0, 0.5), Point2::new(2.0, 0.5)),
            0.0
        );
        // Diagonal near the corner (1, 1): closest approach is the corner, at distance 0.3.
        let n = Vector2::new(1.0, 1.0).normalize();
        let c = Point2::new(1.0, 1.0) + n * 0.3;
        let t = Vector2::new(-1.0, 1.0).normalize();
        let d = sq.distance_to_segment(c - t, c + t);
        assert!((d - 0.3).abs() < 1e-12);
    }
}
