//! Exact ray casting against the scene's solids (privileged visibility ground truth).
//!
//! Boxes use the slab test in their local frame, ellipsoids are mapped to the unit sphere, and
//! cylinders / truncated cones are intersected exactly as cones with flat caps. The renderer
//! draws cones as 16-sided prisms; the exact cone differs from that by at most
//! `r (1 - cos(π/16))`, about 2 % of the radius, which is irrelevant for visibility.
//!
//! Every solid is treated as filled: a ray that starts inside a solid hits it at `t = 0`.

use nalgebra::{Point3, Vector3};

use crate::scene::{InstanceId, PartKind, Primitive, Scene, Shape};

/// The first surface a ray meets.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RayHit {
    /// Ray parameter of the hit: the point is `origin + t * direction` (a distance in metres
    /// when `direction` is a unit vector).
    pub t: f64,
    /// Instance of the primitive hit.
    pub instance: InstanceId,
    /// Part label of the primitive hit.
    pub part: PartKind,
    /// Index of the primitive in `Scene::primitives`.
    pub primitive: usize,
}

/// The first hit of the ray `origin + t * direction`, `t in [0, max_t]`, against every
/// primitive of the scene; `None` for a miss or a zero / non-finite direction.
pub fn ray_cast(
    scene: &Scene,
    origin: Point3<f64>,
    direction: Vector3<f64>,
    max_t: f64,
) -> Option<RayHit> {
    cast_over(
        scene.primitives.iter().enumerate(),
        origin,
        direction,
        max_t,
    )
}

/// A ray caster over a subset of the scene with precomputed bounds, for many rays in one
/// region (view point search).
#[derive(Clone, Debug)]
pub struct RayCaster<'a> {
    prims: Vec<(usize, &'a Primitive, Point3<f64>, Point3<f64>)>,
}

impl<'a> RayCaster<'a> {
    /// A caster over all primitives whose bounding box meets the box `[lo, hi]`; it answers
    /// exactly like [`ray_cast`] for rays that stay inside that box.
    pub fn for_region(scene: &'a Scene, lo: Point3<f64>, hi: Point3<f64>) -> Self {
        let prims = scene
            .primitives
            .iter()
            .enumerate()
            .filter_map(|(i, p)| {
                let (a, b) = p.world_aabb();
                let meets = a.x <= hi.x
                    && b.x >= lo.x
                    && a.y <= hi.y
                    && b.y >= lo.y
                    && a.z <= hi.z
                    && b.z >= lo.z;
                meets.then_some((i, p, a, b))
            })
            .collect();
        Self { prims }
    }

    /// The first hit of the ray within `[0, max_t]`, as [`ray_cast`].
    pub fn cast(&self, origin: Point3<f64>, direction: Vector3<f64>, max_t: f64) -> Option<RayHit> {
        let candidates = self
            .prims
            .iter()
            .filter(|(_, _, lo, hi)| aabb_overlaps_ray(*lo, *hi, origin, direction, max_t))
            .map(|&(i, p, _, _)| (i, p));
        cast_over(candidates, origin, direction, max_t)
    }
}

fn cast_over<'a>(
    prims: impl Iterator<Item = (usize, &'a Primitive)>,
    origin: Point3<f64>,
    direction: Vector3<f64>,
    max_t: f64,
) -> Option<RayHit> {
    let ok = direction.iter().all(|v| v.is_finite())
        && direction.norm_squared() > 0.0
        && origin.iter().all(|v| v.is_finite());
    if !ok {
        return None;
    }
    let mut best: Option<RayHit> = None;
    let mut limit = max_t;
    for (i, p) in prims {
        let Some(t) = primitive_hit(p, origin, direction, limit) else {
            continue;
        };
        if best.is_none_or(|b| t < b.t) {
            limit = t;
            best = Some(RayHit {
                t,
                instance: p.instance,
                part: p.part,
                primitive: i,
            });
        }
    }
    best
}

fn aabb_overlaps_ray(
    lo: Point3<f64>,
    hi: Point3<f64>,
    o: Point3<f64>,
    d: Vector3<f64>,
    max_t: f64,
) -> bool {
    slab_interval(lo.coords, hi.coords, o.coords, d)
        .is_some_and(|(t0, t1)| t1 >= 0.0 && t0 <= max_t)
}

/// The parameter interval `[t0, t1]` where the line is inside the axis-aligned box.
fn slab_interval(
    lo: Vector3<f64>,
    hi: Vector3<f64>,
    o: Vector3<f64>,
    d: Vector3<f64>,
) -> Option<(f64, f64)> {
    let mut t0 = f64::NEG_INFINITY;
    let mut t1 = f64::INFINITY;
    for k in 0..3 {
        if d[k] == 0.0 {
            if o[k] < lo[k] || o[k] > hi[k] {
                return None;
            }
        } else {
            let inv = 1.0 / d[k];
            let (a, b) = ((lo[k] - o[k]) * inv, (hi[k] - o[k]) * inv);
            let (a, b) = if a <= b { (a, b) } else { (b, a) };
            t0 = t0.max(a);
            t1 = t1.min(b);
            if t0 > t1 {
                return None;
            }
        }
    }
    Some((t0, t1))
}

/// Ray parameter of the first contact with one primitive within `[0, max_t]`.
fn primitive_hit(
    prim: &Primitive,
    origin: Point3<f64>,
    direction: Vector3<f64>,
    max_t: f64,
) -> Option<f64> {
    // The local frame is an isometry of the world, so t is the same in both frames.
    let o = prim.pose.inverse_transform_point(&origin).coords;
    let d = prim.pose.inverse_transform_vector(&direction);
    let (t0, t1) = match prim.shape {
        Shape::Box { half_extents } => slab_interval(-half_extents, half_extents, o, d)?,
        Shape::Ellipsoid { radii } => {
            if radii.iter().any(|r| *r <= 0.0) {
                return None;
            }
            let os = o.component_div(&radii);
            let ds = d.component_div(&radii);
            let a = ds.norm_squared();
            let b = os.dot(&ds);
            let c = os.norm_squared() - 1.0;
            let disc = b * b - a * c;
            if disc < 0.0 {
                return None;
            }
            let s = disc.sqrt();
            ((-b - s) / a, (-b + s) / a)
        }
        Shape::Cylinder {
            radius_bottom,
            radius_top,
            half_height,
        } => cone_interval(radius_bottom, radius_top, half_height, o, d)?,
    };
    if t1 < 0.0 || t0 > max_t {
        return None;
    }
    Some(t0.max(0.0))
}

/// Interval of a line inside a truncated cone (convex, so the boundary crossings bound it).
fn cone_interval(rb: f64, rt: f64, h: f64, o: Vector3<f64>, d: Vector3<f64>) -> Option<(f64, f64)> {
    if h <= 0.0 || rb < 0.0 || rt < 0.0 || (rb == 0.0 && rt == 0.0) {
        return None;
    }
    let r0 = 0.5 * (rb + rt);
    let k = (rt - rb) / (2.0 * h);
    let radius_at = |z: f64| r0 + k * z;
    let mut lo = f64::INFINITY;
    let mut hi = f64::NEG_INFINITY;
    let mut take = |t: f64| {
        lo = lo.min(t);
        hi = hi.max(t);
    };
    // Caps.
    if d.z != 0.0 {
        for (z, r) in [(-h, rb), (h, rt)] {
            let t = (z - o.z) / d.z;
            let x = o.x + t * d.x;
            let y = o.y + t * d.y;
            if x * x + y * y <= r * r {
                take(t);
            }
        }
    }
    // Lateral surface: x² + y² = (r0 + k z)², on the nappe with r >= 0 and |z| <= h.
    let ro = r0 + k * o.z;
    let a = d.x * d.x + d.y * d.y - k * k * d.z * d.z;
    let b = 2.0 * (o.x * d.x + o.y * d.y - k * ro * d.z);
    let c = o.x * o.x + o.y * o.y - ro * ro;
    let mut lateral = |t: f64| {
        let z = o.z + t * d.z;
        if z.abs() <= h && radius_at(z) >= 0.0 {
            take(t);
        }
    };
    if a.abs() > 1e-15 {
        let disc = b * b - 4.0 * a * c;
        if disc >= 0.0 {
            let s = disc.sqrt();
            lateral((-b - s) / (2.0 * a));
            lateral((-b + s) / (2.0 * a));
        }
    } else if b.abs() > 1e-15 {
        lateral(-c / b);
    }
    (lo <= hi).then_some((lo, hi))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::{Material, Texture};
    use gamap_task::task::Category;
    use nalgebra::{Isometry3, Point2, Translation3, UnitQuaternion};

    fn scene_with(shape: Shape, pose: Isometry3<f64>) -> Scene {
        let mut s = Scene::new(Point2::new(-5.0, -5.0), Point2::new(5.0, 5.0), 2.5);
        let id = s.add_instance(Category::Table, None, Point2::origin(), 0.0);
        s.add_primitive(
            id,
            PartKind::Body,
            shape,
            pose,
            Material::new(Texture::Plain, [0.5; 3], 1),
        );
        s
    }

    #[test]
    fn box_hits_at_the_face_and_rotated_box_at_the_corner() {
        let s = scene_with(
            Shape::Box {
                half_extents: Vector3::new(0.5, 0.3, 0.2),
            },
            Isometry3::translation(2.0, 0.0, 1.0),
        );
        let h = ray_cast(&s, Point3::new(0.0, 0.0, 1.0), Vector3::x(), 10.0).expect("hit");
        assert!((h.t - 1.5).abs() < 1e-12);
        assert_eq!(h.primitive, 0);
        assert_eq!(h.part, PartKind::Body);
        // Short of the face: miss.
        assert!(ray_cast(&s, Point3::new(0.0, 0.0, 1.0), Vector3::x(), 1.4).is_none());
        // Passing above the top (z = 1.2).
        assert!(ray_cast(&s, Point3::new(0.0, 0.0, 1.25), Vector3::x(), 10.0).is_none());
        // Non-unit direction: t scales inversely.
        let h = ray_cast(&s, Point3::new(0.0, 0.0, 1.0), Vector3::x() * 2.0, 10.0).expect("hit");
        assert!((h.t - 0.75).abs() < 1e-12);
        // A unit cube rotated 45° about z presents its corner at distance √2/2 from its centre.
        let s = scene_with(
            Shape::Box {
                half_extents: Vector3::new(0.5, 0.5, 0.5),
            },
            Isometry3::from_parts(
                Translation3::new(3.0, 0.0, 0.5),
                UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::FRAC_PI_4),
            ),
        );
        let h = ray_cast(&s, Point3::new(0.0, 0.0, 0.5), Vector3::x(), 10.0).expect("hit");
        assert!((h.t - (3.0 - 0.5 * 2f64.sqrt())).abs() < 1e-12);
    }

    #[test]
    fn ellipsoid_hit_is_analytic() {
        let s = scene_with(
            Shape::Ellipsoid {
                radii: Vector3::new(0.4, 0.2, 0.3),
            },
            Isometry3::translation(0.0, 2.0, 1.0),
        );
        // Along +y through the centre: the near surface is at y = 2 - 0.2.
        let h = ray_cast(&s, Point3::new(0.0, 0.0, 1.0), Vector3::y(), 10.0).expect("hit");
        assert!((h.t - 1.8).abs() < 1e-12);
        // Offset by x = 0.2 (half the x semi-axis): y half-chord = 0.2·sqrt(1 - 0.25).
        let h = ray_cast(&s, Point3::new(0.2, 0.0, 1.0), Vector3::y(), 10.0).expect("hit");
        assert!((h.t - (2.0 - 0.2 * 0.75f64.sqrt())).abs() < 1e-12);
        // Just outside the x extent: miss.
        assert!(ray_cast(&s, Point3::new(0.41, 0.0, 1.0), Vector3::y(), 10.0).is_none());
    }

    #[test]
    fn cylinder_and_cone_hits_are_analytic() {
        let s = scene_with(
            Shape::Cylinder {
                radius_bottom: 0.25,
                radius_top: 0.25,
                half_height: 0.5,
            },
            Isometry3::translation(2.0, 0.0, 0.5),
        );
        let h = ray_cast(&s, Point3::new(0.0, 0.0, 0.5), Vector3::x(), 10.0).expect("hit");
        assert!((h.t - 1.75).abs() < 1e-12);
        // From above, straight down onto the top cap at z = 1.
        let h = ray_cast(&s, Point3::new(2.1, 0.0, 3.0), -Vector3::z(), 10.0).expect("hit");
        assert!((h.t - 2.0).abs() < 1e-12);
        // Above the top: miss.
        assert!(ray_cast(&s, Point3::new(0.0, 0.0, 1.01), Vector3::x(), 10.0).is_none());
        // Cone r = 0.4 at z = 0 to 0 at z = 1: at height 0.5 the radius is 0.2.
        let s = scene_with(
            Shape::Cylinder {
                radius_bottom: 0.4,
                radius_top: 0.0,
                half_height: 0.5,
            },
            Isometry3::translation(2.0, 0.0, 0.5),
        );
        let h = ray_cast(&s, Point3::new(0.0, 0.0, 0.5), Vector3::x(), 10.0).expect("hit");
        assert!((h.t - 1.8).abs() < 1e-12);
        // Horizontal ray above the apex misses (the upper nappe of the double cone is not solid).
        assert!(ray_cast(&s, Point3::new(0.0, 0.0, 1.2), Vector3::x(), 10.0).is_none());
    }

    #[test]
    fn nearest_of_several_wins_and_caster_agrees() {
        let mut s = scene_with(
            Shape::Box {
                half_extents: Vector3::new(0.1, 1.0, 1.0),
            },
            Isometry3::translation(3.0, 0.0, 1.0),
        );
        let id = s.add_instance(Category::Chair, None, Point2::origin(), 0.0);
        s.add_primitive(
            id,
            PartKind::Seat,
            Shape::Ellipsoid {
                radii: Vector3::new(0.2, 0.2, 0.2),
            },
            Isometry3::translation(1.5, 0.0, 1.0),
            Material::new(Texture::Plain, [0.5; 3], 2),
        );
        let h = ray_cast(&s, Point3::new(0.0, 0.0, 1.0), Vector3::x(), 10.0).expect("hit");
        assert_eq!((h.instance, h.primitive), (id, 1));
        assert!((h.t - 1.3).abs() < 1e-12);
        let caster =
            RayCaster::for_region(&s, Point3::new(-1.0, -1.0, 0.0), Point3::new(4.0, 1.0, 2.0));
        let h2 = caster
            .cast(Point3::new(0.0, 0.0, 1.0), Vector3::x(), 10.0)
            .expect("hit");
        assert_eq!(h, h2);
        // Zero direction: no hit rather than a panic.
        assert!(ray_cast(&s, Point3::new(0.0, 0.0, 1.0), Vector3::zeros(), 10.0).is_none());
        // Starting inside the wall: hit at 0.
        let h = ray_cast(&s, Point3::new(3.0, 0.0, 1.0), Vector3::x(), 10.0).expect("hit");
        assert_eq!(h.t, 0.0);
    }
}
