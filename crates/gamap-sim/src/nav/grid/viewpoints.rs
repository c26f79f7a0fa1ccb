//! Goal view points: navigable positions near an object from which it can be seen, as in
//! Habitat ObjectNav's success criterion (stop within 1 m of a view point of the goal).

use nalgebra::{Point2, Point3};

use super::footprint::Footprint;
use super::lattice::NavGrid;
use super::raycast::RayCaster;
use crate::scene::{InstanceId, Scene};

/// How view points are searched.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ViewPointParams {
    /// Largest horizontal distance (metres) from the point to the object's footprint.
    pub max_distance: f64,
    /// Spacing of the candidate grid (metres).
    pub spacing: f64,
    /// Eye height for the visibility rays (metres).
    pub eye_height: f64,
}

impl Default for ViewPointParams {
    fn default() -> Self {
        Self {
            max_distance: 1.0,
            spacing: 0.1,
            eye_height: 0.88,
        }
    }
}

/// Fraction of the local half extents at which side and top sample points sit, so they lie
/// inside every shape (an ellipsoid's axis points at 0.9 are inside it).
const SAMPLE_INSET: f64 = 0.9;
/// Most candidates a search may test, so an absurd spacing cannot hang the caller.
const MAX_CANDIDATES: f64 = 4.0e6;

/// Points on the grid `scene.bounds_min + (i + ½, j + ½)·spacing`, in row-major order (rows
/// along +Y), that are in the main navigable component, lie within `max_distance` of the
/// union of the instance's primitives' full footprints (blocking or not), and see the
/// instance: from the eye `(p, eye_height)` a ray to one of its sample points (each
/// primitive's centre, its top and its four sides, inset by 10 %) first hits a primitive of
/// that instance. Empty for an unknown instance or unusable parameters.
pub fn view_points(
    scene: &Scene,
    nav: &NavGrid,
    instance: InstanceId,
    params: &ViewPointParams,
) -> Vec<Point2<f64>> {
    let ok = params.spacing.is_finite()
        && params.spacing > 0.0
        && params.max_distance.is_finite()
        && params.max_distance >= 0.0
        && params.eye_height.is_finite();
    if !ok || scene.instance(instance).is_none() {
        return Vec::new();
    }
    let mut footprints = Vec::new();
    let mut targets = Vec::new();
    let (mut zlo, mut zhi) = (params.eye_height, params.eye_height);
    for p in scene.primitives_of(instance) {
        if let Some(f) = Footprint::of_primitive(p, f64::NEG_INFINITY, f64::INFINITY) {
            footprints.push(f);
        }
        let h = p.shape.local_half_extents() * SAMPLE_INSET;
        for local in [
            Point3::origin(),
            Point3::new(0.0, 0.0, h.z),
            Point3::new(h.x, 0.0, 0.0),
            Point3::new(-h.x, 0.0, 0.0),
            Point3::new(0.0, h.y, 0.0),
            Point3::new(0.0, -h.y, 0.0),
        ] {
            let w = p.pose * local;
            zlo = zlo.min(w.z);
            zhi = zhi.max(w.z);
            targets.push(w);
        }
    }
    if footprints.is_empty() {
        return Vec::new();
    }
    let (mut lo, mut hi) = footprints[0].aabb();
    for f in &footprints[1..] {
        let (a, b) = f.aabb();
        lo = lo.inf(&a);
        hi = hi.sup(&b);
    }
    let m = params.max_distance;
    let (lo, hi) = (
        Point2::new(lo.x - m, lo.y - m).sup(&scene.bounds_min),
        Point2::new(hi.x + m, hi.y + m).inf(&scene.bounds_max),
    );
    if !(lo.x <= hi.x && lo.y <= hi.y) {
        return Vec::new();
    }
    let s = params.spacing;
    let b0 = scene.bounds_min;
    let i0 = ((lo.x - b0.x) / s - 0.5).ceil().max(0.0);
    let i1 = ((hi.x - b0.x) / s - 0.5).floor();
    let j0 = ((lo.y - b0.y) / s - 0.5).ceil().max(0.0);
    let j1 = ((hi.y - b0.y) / s - 0.5).floor();
    if i1 < i0 || j1 < j0 || (i1 - i0 + 1.0) * (j1 - j0 + 1.0) > MAX_CANDIDATES {
        return Vec::new();
    }
    // Every visibility ray runs between an eye in the search box and a target inside the
    // instance, so only primitives meeting the box spanning both can be hit.
    let (mut a, mut b) = (Point3::new(lo.x, lo.y, zlo), Point3::new(hi.x, hi.y, zhi));
    for t in &targets {
        a = a.inf(t);
        b = b.sup(t);
    }
    let caster = RayCaster::for_region(scene, a, b);
    let mut out = Vec::new();
    for j in (j0 as usize)..=(j1 as usize) {
        for i in (i0 as usize)..=(i1 as usize) {
            let p = Point2::new(b0.x + (i as f64 + 0.5) * s, b0.y + (j as f64 + 0.5) * s);
            let near = footprints.iter().any(|f| f.distance_to_point(p) <= m);
            if !near || !nav.in_main_component(p) {
                continue;
            }
            let eye = Point3::new(p.x, p.y, params.eye_height);
            let sees = targets.iter().any(|t| {
                let d = t - eye;
                let len = d.norm();
                if len <= 0.0 {
                    return true;
                }
                caster
                    .cast(eye, d / len, len)
                    .is_some_and(|h| h.instance == instance)
            });
            if sees {
                out.push(p);
            }
        }
    }
    out
}
