//! Navigability: where an agent may stand and walk, and how far it is to a goal.
//!
//! Two backends side by side, one interface ([`Navigability`], the queries habitat-sim's
//! `PathFinder` answers): the built-in houses' exact grid ([`grid`]), with which every
//! committed result was made, and a Recast navmesh built as habitat-sim builds it
//! ([`navmesh`]), for scene files. Ground truth: the simulator, metrics and episode
//! generation ask it; the agent never does.

pub mod grid;
pub mod navmesh;

use nalgebra::{Point2, Point3};

use gamap_task::rng::SimRng;
use gamap_task::task::embodiment::ForwardStepRule;

pub use grid::{
    DistanceField, Footprint, NavError, NavGrid, NavParams, RayCaster, RayHit, ViewPointParams,
    ray_cast, view_points,
};
pub use navmesh::{NavMesh, NavMeshError, NavMeshParams, NavPolygon};

/// A scene's navigability, whichever backend holds it.
// One per loaded scene, held by its `World`: the variants' sizes do not matter.
#[allow(clippy::large_enum_variant)]
pub enum Navigability {
    /// A built-in house's grid: one floor at z = 0, obstacle footprints eroded by the radius.
    Grid(NavGrid),
    /// A scene file's navmesh, rebuilt from its render mesh with habitat's settings.
    Mesh(NavMesh),
}

/// The goal view points of an episode, as a [`Navigability`] measures distances to them.
pub enum GoalDistance {
    /// A geodesic distance field over the grid.
    Field(DistanceField),
    /// View points on the navmesh; each query is a Detour path to the nearest.
    NavMesh(Vec<Point3<f64>>),
}

impl Navigability {
    /// Where an agent put at `p` stands, `None` if it cannot stand there. On the grid the floor
    /// is at 0 and `p` must be navigable. On a navmesh the agent stands at `p` as given, as
    /// habitat-lab puts it, when `p` projects onto the navmesh within habitat's box (2 m across,
    /// 4 m up or down): its first move projects it, and distances are measured from it.
    pub fn place(&self, p: &Point3<f64>) -> Option<Point3<f64>> {
        match self {
            Navigability::Grid(nav) => nav
                .is_navigable(p.xy())
                .then_some(Point3::new(p.x, p.y, 0.0)),
            Navigability::Mesh(navmesh) => navmesh.snap(p).map(|_| *p),
        }
    }

    /// How far `p` is from the nearest navigable point, metres, searched up to 50 m around it on
    /// a navmesh (for the sentence that refuses a point [`Navigability::place`] cannot place).
    pub fn distance_off(&self, p: &Point3<f64>) -> Option<f64> {
        match self {
            // The grid's floor has no projection: a point is on it or not.
            Navigability::Grid(_) => None,
            Navigability::Mesh(navmesh) => navmesh.nearest_within(p, 50.0).map(|q| (q - p).norm()),
        }
    }

    /// Whether an agent can stand at `p` as it is (habitat's `is_navigable`).
    pub fn is_navigable(&self, p: &Point3<f64>) -> bool {
        match self {
            Navigability::Grid(nav) => p.z.abs() <= 0.5 && nav.is_navigable(p.xy()),
            Navigability::Mesh(navmesh) => navmesh.is_navigable(p),
        }
    }

    /// Where MOVE_FORWARD from `from` towards `to` ends, without sliding: on the grid the move
    /// happens only if it is entirely free; on the navmesh as habitat-sim's `try_step_no_sliding`
    /// of the era `rule` names ([`NavMesh::try_step`]), on the navmesh surface.
    pub fn step_forward(
        &self,
        from: &Point3<f64>,
        to: &Point3<f64>,
        rule: ForwardStepRule,
    ) -> Point3<f64> {
        match self {
            Navigability::Grid(nav) => {
                if nav.move_is_free(from.xy(), to.xy()) {
                    Point3::new(to.x, to.y, from.z)
                } else {
                    *from
                }
            }
            Navigability::Mesh(navmesh) => navmesh.try_step(from, to, rule),
        }
    }

    /// A navigable point drawn at random (habitat's `get_random_navigable_point`): uniform over
    /// the grid's main component, area-weighted over the navmesh's polygons. `None` when nothing
    /// is navigable.
    pub fn sample_navigable_point(&self, rng: &mut SimRng) -> Option<Point3<f64>> {
        match self {
            Navigability::Grid(nav) => nav
                .sample_navigable(rng)
                .map(|p: Point2<f64>| Point3::new(p.x, p.y, 0.0)),
            Navigability::Mesh(navmesh) => navmesh.sample_navigable(rng),
        }
    }

    /// The distance measure to an episode's goal view points. On the navmesh, as habitat's
    /// multi-goal path: every view point that projects within habitat's box is kept as given
    /// (its stored height counts in the path's 3D length), the others are skipped.
    pub fn goal_distance(&self, view_points: &[Point3<f64>]) -> GoalDistance {
        match self {
            Navigability::Grid(nav) => {
                let points: Vec<Point2<f64>> = view_points.iter().map(|p| p.xy()).collect();
                GoalDistance::Field(nav.distance_field(&points))
            }
            Navigability::Mesh(navmesh) => GoalDistance::NavMesh(
                view_points
                    .iter()
                    .filter(|p| navmesh.snap(p).is_some())
                    .copied()
                    .collect(),
            ),
        }
    }

    /// Geodesic distance from `p` to the nearest goal view point, `None` if none is reachable.
    pub fn geodesic_distance(&self, goals: &GoalDistance, p: &Point3<f64>) -> Option<f64> {
        match (self, goals) {
            (_, GoalDistance::Field(field)) => field.distance(p.xy()),
            (Navigability::Mesh(navmesh), GoalDistance::NavMesh(points)) => {
                navmesh.geodesic_distance(p, points)
            }
            (Navigability::Grid(_), GoalDistance::NavMesh(_)) => None,
        }
    }
}
