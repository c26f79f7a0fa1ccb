//! Navigability of a scene file as habitat-sim computes it for ObjectNav: a Recast navmesh
//! rebuilt from the render mesh with habitat's settings, Detour's path queries for geodesic
//! distances, and MOVE_FORWARD without sliding. Upstream Recast/Detour 1.6.0 through
//! `recastnavigation-sys` (the library habitat-sim itself moved to), so the navmesh is the one
//! habitat builds from the same triangles, not a port's approximation.
//!
//! PRIVILEGED ground truth, like [`crate::nav`]: collision, metrics and episode checks.
//!
//! Frames: Recast is Y-up; gamap's world is Z-up. World `(x, y, z)` is Recast `(x, z, -y)`
//! (a rotation, so windings and therefore walkable faces are kept).

use std::collections::HashMap;
use std::sync::Mutex;

use nalgebra::{Point2, Point3};
use recastnavigation_sys as rc;

use crate::scene::mesh::TriangleMesh;
use gamap_task::rng::SimRng;
use gamap_task::task::embodiment::ForwardStepRule;

/// habitat-sim's `NavMeshSettings` as its ObjectNav agent uses them (REFERENCE.md, "Real
/// scenes"); sizes in metres, `region_*` in cells², `edge_max_len` in metres.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NavMeshParams {
    /// Horizontal voxel size.
    pub cell_size: f32,
    /// Vertical voxel size.
    pub cell_height: f32,
    /// Agent height.
    pub agent_height: f32,
    /// Agent radius.
    pub agent_radius: f32,
    /// Highest step the agent climbs.
    pub agent_max_climb: f32,
    /// Steepest walkable slope, degrees.
    pub agent_max_slope_deg: f32,
    /// Smallest region kept, cells (side; squared as habitat does).
    pub region_min_size: f32,
    /// Regions smaller than this are merged, cells (side; squared).
    pub region_merge_size: f32,
    /// Longest contour edge, metres.
    pub edge_max_len: f32,
    /// Contour simplification error, cells.
    pub edge_max_error: f32,
    /// Vertices per polygon.
    pub verts_per_poly: i32,
    /// Detail mesh sample spacing, cells.
    pub detail_sample_dist: f32,
    /// Detail mesh error, cells of height.
    pub detail_sample_max_error: f32,
}

impl Default for NavMeshParams {
    fn default() -> Self {
        NavMeshParams {
            cell_size: 0.05,
            cell_height: 0.2,
            agent_height: 0.88,
            agent_radius: 0.18,
            agent_max_climb: 0.2,
            agent_max_slope_deg: 45.0,
            region_min_size: 20.0,
            region_merge_size: 20.0,
            edge_max_len: 12.0,
            edge_max_error: 1.3,
            verts_per_poly: 6,
            detail_sample_dist: 6.0,
            detail_sample_max_error: 1.0,
        }
    }
}

impl NavMeshParams {
    /// habitat's ObjectNav navmesh settings with `config`'s agent body (radius, height).
    pub fn for_agent(config: &gamap_task::task::embodiment::SimConfig) -> NavMeshParams {
        NavMeshParams {
            agent_radius: config.navmesh_radius.unwrap_or(config.nav.agent_radius) as f32,
            agent_height: config.nav.agent_height as f32,
            ..NavMeshParams::default()
        }
    }
}

/// Why a navmesh could not be built.
#[derive(Debug, thiserror::Error)]
pub enum NavMeshError {
    /// A Recast or Detour step failed.
    #[error(
        "the navmesh could not be built ({step} failed); the scene may have no walkable floor, or more than 65,535 navmesh vertices in one tile"
    )]
    Build {
        /// The step.
        step: &'static str,
    },
}

/// habitat's polygon flags: walkable.
const WALK: u16 = 1;
/// habitat's polygon flags: disabled (zero-area polygons).
const DISABLED: u16 = 4;
/// Longest polygon corridor a path query follows (habitat: 256, which fails on long paths in
/// large scenes; 4,096 keeps those finite).
const MAX_PATH: usize = 4096;
/// Largest single-tile grid built, cells (1 km² at 5 cm).
const MAX_GRID_CELLS: f64 = 4e8;
/// Search box half-extents of point projection, Recast axes (habitat's `projectToPoly`).
const PROJECT_EXTENTS: [f32; 3] = [2.0, 4.0, 2.0];

fn to_recast(p: &Point3<f64>) -> [f32; 3] {
    [p.x as f32, p.z as f32, -p.y as f32]
}

fn from_recast(p: &[f32]) -> Point3<f64> {
    Point3::new(f64::from(p[0]), -f64::from(p[2]), f64::from(p[1]))
}

fn failed(status: rc::dtStatus) -> bool {
    status & rc::DT_FAILURE != 0
}

/// One navmesh polygon in the world frame.
#[derive(Clone, Debug)]
pub struct NavPolygon {
    /// Corners, counter-clockwise seen from above.
    pub vertices: Vec<Point3<f64>>,
    /// Connected component (island) index.
    pub island: usize,
    /// Horizontal area, m².
    pub area: f64,
}

struct Query(*mut rc::dtNavMeshQuery);

/// A built navmesh with its query object.
pub struct NavMesh {
    nav: *mut rc::dtNavMesh,
    query: Mutex<Query>,
    filter: rc::dtQueryFilter,
    polygons: Vec<NavPolygon>,
    island_of: HashMap<rc::dtPolyRef, usize>,
}

// The navmesh is read-only after `build`; the query object (which is not thread-safe) is only
// used under the mutex.
unsafe impl Send for NavMesh {}
unsafe impl Sync for NavMesh {}

impl Drop for NavMesh {
    fn drop(&mut self) {
        // SAFETY: both were allocated by Detour in `build` and are freed once; the query
        // refers to the navmesh, so it goes first.
        unsafe {
            let q = self
                .query
                .get_mut()
                .unwrap_or_else(std::sync::PoisonError::into_inner)
                .0;
            if !q.is_null() {
                rc::dtFreeNavMeshQuery(q);
            }
            rc::dtFreeNavMesh(self.nav);
        }
    }
}

impl std::fmt::Debug for NavMesh {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("NavMesh")
            .field("polygons", &self.polygons.len())
            .field("area_m2", &self.area())
            .finish_non_exhaustive()
    }
}

/// Frees Recast's intermediate objects however `build` leaves.
struct RecastScratch {
    ctx: *mut rc::rcContext,
    hf: *mut rc::rcHeightfield,
    chf: *mut rc::rcCompactHeightfield,
    cset: *mut rc::rcContourSet,
    pmesh: *mut rc::rcPolyMesh,
    dmesh: *mut rc::rcPolyMeshDetail,
}

impl Drop for RecastScratch {
    fn drop(&mut self) {
        // SAFETY: each pointer is null or came from its Recast allocator, freed once here.
        unsafe {
            if !self.hf.is_null() {
                rc::rcFreeHeightField(self.hf);
            }
            if !self.chf.is_null() {
                rc::rcFreeCompactHeightfield(self.chf);
            }
            if !self.cset.is_null() {
                rc::rcFreeContourSet(self.cset);
            }
            if !self.pmesh.is_null() {
                rc::rcFreePolyMesh(self.pmesh);
            }
            if !self.dmesh.is_null() {
                rc::rcFreePolyMeshDetail(self.dmesh);
            }
            if !self.ctx.is_null() {
                rc::DeleteContext(self.ctx);
            }
        }
    }
}

impl NavMesh {
    /// Builds the navmesh of a triangle mesh with habitat-sim's steps (`PathFinder::build`):
    /// one tile, the three walkable filters, watershed regions, then the island (connected
    /// component) table and zero-area polygons disabled.
    pub fn build(mesh: &TriangleMesh, params: &NavMeshParams) -> Result<NavMesh, NavMeshError> {
        let fail = |step| NavMeshError::Build { step };
        if mesh.validate().is_err() {
            return Err(fail("checking the mesh (an index or a vertex is invalid)"));
        }
        let verts: Vec<f32> = mesh
            .positions
            .iter()
            .flat_map(|p| [p[0], p[2], -p[1]])
            .collect();
        let tris: Vec<i32> = mesh.triangles.iter().flatten().map(|&i| i as i32).collect();
        if verts.is_empty() || tris.is_empty() {
            return Err(fail("reading the mesh (no triangles)"));
        }
        let (nv, nt) = ((verts.len() / 3) as i32, (tris.len() / 3) as i32);
        let mut bmin = [f32::INFINITY; 3];
        let mut bmax = [f32::NEG_INFINITY; 3];
        for v in verts.chunks_exact(3) {
            for k in 0..3 {
                bmin[k] = bmin[k].min(v[k]);
                bmax[k] = bmax[k].max(v[k]);
            }
        }
        let p = params;
        let walkable_height = (p.agent_height / p.cell_height).ceil() as i32;
        let walkable_climb = (p.agent_max_climb / p.cell_height).floor() as i32;
        let walkable_radius = (p.agent_radius / p.cell_size).ceil() as i32;
        let max_edge_len = (p.edge_max_len / p.cell_size) as i32;
        let min_region = (p.region_min_size * p.region_min_size) as i32;
        let merge_region = (p.region_merge_size * p.region_merge_size) as i32;
        let detail_dist = if p.detail_sample_dist < 0.9 {
            0.0
        } else {
            p.cell_size * p.detail_sample_dist
        };
        let detail_err = p.cell_height * p.detail_sample_max_error;

        // SAFETY: every pointer passed below is either a live Rust buffer of the stated length
        // or an object from the matching Recast/Detour allocator, checked for null first.
        unsafe {
            let s = RecastScratch {
                ctx: rc::CreateContext(false),
                hf: rc::rcAllocHeightfield(),
                chf: rc::rcAllocCompactHeightfield(),
                cset: rc::rcAllocContourSet(),
                pmesh: rc::rcAllocPolyMesh(),
                dmesh: rc::rcAllocPolyMeshDetail(),
            };
            if s.ctx.is_null()
                || s.hf.is_null()
                || s.chf.is_null()
                || s.cset.is_null()
                || s.pmesh.is_null()
                || s.dmesh.is_null()
            {
                return Err(fail("allocation"));
            }
            // One tile over the scene's bounds: refuse a grid no house needs (a stray vertex
            // kilometres away would ask Recast for gigabytes).
            let cells = f64::from((bmax[0] - bmin[0]) / p.cell_size)
                * f64::from((bmax[2] - bmin[2]) / p.cell_size);
            if !(cells.is_finite() && cells <= MAX_GRID_CELLS) {
                return Err(fail("sizing the grid (the scene spans more than 1 km²)"));
            }
            let (mut w, mut h) = (0, 0);
            rc::rcCalcGridSize(bmin.as_ptr(), bmax.as_ptr(), p.cell_size, &mut w, &mut h);
            if !rc::rcCreateHeightfield(
                s.ctx,
                s.hf,
                w,
                h,
                bmin.as_ptr(),
                bmax.as_ptr(),
                p.cell_size,
                p.cell_height,
            ) {
                return Err(fail("rcCreateHeightfield"));
            }
            let mut areas = vec![0u8; nt as usize];
            rc::rcMarkWalkableTriangles(
                s.ctx,
                p.agent_max_slope_deg,
                verts.as_ptr(),
                nv,
                tris.as_ptr(),
                nt,
                areas.as_mut_ptr(),
            );
            if !rc::rcRasterizeTriangles(
                s.ctx,
                verts.as_ptr(),
                nv,
                tris.as_ptr(),
                areas.as_ptr(),
                nt,
                s.hf,
                walkable_climb,
            ) {
                return Err(fail("rcRasterizeTriangles"));
            }
            rc::rcFilterLowHangingWalkableObstacles(s.ctx, walkable_climb, s.hf);
            rc::rcFilterLedgeSpans(s.ctx, walkable_height, walkable_climb, s.hf);
            rc::rcFilterWalkableLowHeightSpans(s.ctx, walkable_height, s.hf);
            if !rc::rcBuildCompactHeightfield(s.ctx, walkable_height, walkable_climb, s.hf, s.chf) {
                return Err(fail("rcBuildCompactHeightfield"));
            }
            if !rc::rcErodeWalkableArea(s.ctx, walkable_radius, s.chf) {
                return Err(fail("rcErodeWalkableArea"));
            }
            if !rc::rcBuildDistanceField(s.ctx, s.chf) {
                return Err(fail("rcBuildDistanceField"));
            }
            if !rc::rcBuildRegions(s.ctx, s.chf, 0, min_region, merge_region) {
                return Err(fail("rcBuildRegions"));
            }
            if !rc::rcBuildContours(
                s.ctx,
                s.chf,
                p.edge_max_error,
                max_edge_len,
                s.cset,
                rc::rcBuildContoursFlags_RC_CONTOUR_TESS_WALL_EDGES as i32,
            ) {
                return Err(fail("rcBuildContours"));
            }
            if !rc::rcBuildPolyMesh(s.ctx, s.cset, p.verts_per_poly, s.pmesh) {
                return Err(fail("rcBuildPolyMesh"));
            }
            if !rc::rcBuildPolyMeshDetail(s.ctx, s.pmesh, s.chf, detail_dist, detail_err, s.dmesh) {
                return Err(fail("rcBuildPolyMeshDetail"));
            }
            let pm = &mut *s.pmesh;
            let dm = &*s.dmesh;
            if pm.npolys == 0 {
                return Err(fail("rcBuildPolyMesh (no walkable polygon)"));
            }
            for i in 0..pm.npolys as usize {
                let area = pm.areas.add(i);
                if *area == rc::RC_WALKABLE_AREA {
                    *area = 0;
                }
                if *area == 0 {
                    *pm.flags.add(i) = WALK;
                }
            }
            let mut create: rc::dtNavMeshCreateParams = std::mem::zeroed();
            create.verts = pm.verts;
            create.vertCount = pm.nverts;
            create.polys = pm.polys;
            create.polyAreas = pm.areas;
            create.polyFlags = pm.flags;
            create.polyCount = pm.npolys;
            create.nvp = pm.nvp;
            create.detailMeshes = dm.meshes;
            create.detailVerts = dm.verts;
            create.detailVertsCount = dm.nverts;
            create.detailTris = dm.tris;
            create.detailTriCount = dm.ntris;
            create.walkableHeight = p.agent_height;
            create.walkableRadius = p.agent_radius;
            create.walkableClimb = p.agent_max_climb;
            create.bmin = pm.bmin;
            create.bmax = pm.bmax;
            create.cs = p.cell_size;
            create.ch = p.cell_height;
            create.buildBvTree = true;
            let mut data: *mut u8 = std::ptr::null_mut();
            let mut size = 0i32;
            if !rc::dtCreateNavMeshData(&mut create, &mut data, &mut size) {
                return Err(fail("dtCreateNavMeshData"));
            }
            drop(s);
            let nav = rc::dtAllocNavMesh();
            if nav.is_null() {
                rc::dtFree(data.cast());
                return Err(fail("dtAllocNavMesh"));
            }
            if failed((*nav).init1(data, size, rc::dtTileFlags_DT_TILE_FREE_DATA as i32)) {
                rc::dtFree(data.cast());
                rc::dtFreeNavMesh(nav);
                return Err(fail("dtNavMesh::init"));
            }
            let query = rc::dtAllocNavMeshQuery();
            if query.is_null() || failed((*query).init(nav, 2048)) {
                if !query.is_null() {
                    rc::dtFreeNavMeshQuery(query);
                }
                rc::dtFreeNavMesh(nav);
                return Err(fail("dtNavMeshQuery::init"));
            }
            let mut out = NavMesh {
                nav,
                query: Mutex::new(Query(query)),
                filter: rc::dtQueryFilter {
                    m_areaCost: [1.0; 64],
                    m_includeFlags: WALK,
                    m_excludeFlags: 0,
                },
                polygons: Vec::new(),
                island_of: HashMap::new(),
            };
            out.index_polygons();
            Ok(out)
        }
    }

    /// Reads the tile's polygons, labels islands by flood fill over their links (habitat's
    /// island system) and disables zero-area polygons, as habitat does after building.
    ///
    /// SAFETY: `self.nav` holds the one tile `build` added.
    unsafe fn index_polygons(&mut self) {
        unsafe {
            let nav = &mut *self.nav;
            let tile = nav.getTile(0);
            if tile.is_null() || (*tile).header.is_null() {
                return;
            }
            let t = &*tile;
            let header = &*t.header;
            let base = nav.getPolyRefBase(tile);
            let count = header.polyCount as usize;
            let tverts = std::slice::from_raw_parts(t.verts, 3 * header.vertCount as usize);
            let links = std::slice::from_raw_parts(t.links, header.maxLinkCount as usize);
            let ground = |p: &rc::dtPoly| p.areaAndtype >> 6 == 0;
            // Zero-area polygons are disabled first (habitat does so after building), so they
            // cannot join two islands.
            let mut shapes: Vec<Option<(Vec<Point3<f64>>, f64)>> = Vec::with_capacity(count);
            let mut zero_area = Vec::new();
            for (i, poly) in std::slice::from_raw_parts(t.polys, count)
                .iter()
                .enumerate()
            {
                if !ground(poly) {
                    shapes.push(None);
                    continue;
                }
                let vertices: Vec<Point3<f64>> = poly.verts[..poly.vertCount as usize]
                    .iter()
                    .map(|&v| from_recast(&tverts[3 * v as usize..3 * v as usize + 3]))
                    .collect();
                let area = polygon_area(&vertices);
                if area < 1e-5 {
                    zero_area.push(i);
                    shapes.push(None);
                } else {
                    shapes.push(Some((vertices, area)));
                }
            }
            // No slice of the polygons is alive while Detour writes their flags.
            for i in zero_area {
                nav.setPolyFlags(base | i as rc::dtPolyRef, DISABLED);
            }
            let polys = std::slice::from_raw_parts(t.polys, count);
            let mut island = vec![usize::MAX; count];
            let mut next_island = 0;
            for start in 0..count {
                if island[start] != usize::MAX || shapes[start].is_none() {
                    continue;
                }
                island[start] = next_island;
                let mut stack = vec![start];
                while let Some(i) = stack.pop() {
                    let mut k = polys[i].firstLink;
                    while k != rc::DT_NULL_LINK {
                        let link = &links[k as usize];
                        let j = (link.ref_ & !base) as usize;
                        if link.ref_ != 0
                            && j < count
                            && island[j] == usize::MAX
                            && shapes[j].is_some()
                            && polys[j].flags & WALK != 0
                        {
                            island[j] = next_island;
                            stack.push(j);
                        }
                        k = link.next;
                    }
                }
                next_island += 1;
            }
            for (i, shape) in shapes.into_iter().enumerate() {
                let Some((vertices, area)) = shape else {
                    continue;
                };
                self.island_of.insert(base | i as rc::dtPolyRef, island[i]);
                self.polygons.push(NavPolygon {
                    vertices,
                    island: island[i],
                    area,
                });
            }
        }
    }

    /// The query object (a panic elsewhere while it was held leaves it usable: Detour keeps
    /// no state between queries that a half-done one could corrupt).
    fn lock(&self) -> std::sync::MutexGuard<'_, Query> {
        self.query
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    /// The walkable polygons.
    pub fn polygons(&self) -> &[NavPolygon] {
        &self.polygons
    }

    /// Total walkable area, m² (horizontal).
    pub fn area(&self) -> f64 {
        self.polygons.iter().map(|p| p.area).sum()
    }

    /// The nearest navmesh point to `p` and its polygon (habitat's `snap_point`), `None` when
    /// no polygon lies within 2 m across and 4 m up or down.
    pub fn snap(&self, p: &Point3<f64>) -> Option<Point3<f64>> {
        self.project(p).map(|(_, q)| q)
    }

    fn project(&self, p: &Point3<f64>) -> Option<(rc::dtPolyRef, Point3<f64>)> {
        self.project_in(p, &PROJECT_EXTENTS)
    }

    /// The nearest navmesh point to `p` within `extent` metres along each axis.
    pub fn nearest_within(&self, p: &Point3<f64>, extent: f32) -> Option<Point3<f64>> {
        self.project_in(p, &[extent; 3]).map(|(_, q)| q)
    }

    fn project_in(
        &self,
        p: &Point3<f64>,
        extents: &[f32; 3],
    ) -> Option<(rc::dtPolyRef, Point3<f64>)> {
        let query = self.lock();
        let centre = to_recast(p);
        let mut poly: rc::dtPolyRef = 0;
        let mut nearest = [f32::NAN; 3];
        // SAFETY: the query belongs to this navmesh; all pointers are to live locals.
        let status = unsafe {
            (*query.0).findNearestPoly(
                centre.as_ptr(),
                extents.as_ptr(),
                &self.filter,
                &mut poly,
                nearest.as_mut_ptr(),
            )
        };
        // Detour 1.6 reports success with no polygon when nothing is in range.
        (!failed(status) && poly != 0 && !nearest[0].is_nan())
            .then(|| (poly, from_recast(&nearest)))
    }

    /// Whether `p` is on the navmesh: it projects within 1 cm horizontally and 0.5 m vertically
    /// (habitat's `is_navigable`).
    pub fn is_navigable(&self, p: &Point3<f64>) -> bool {
        self.snap(p).is_some_and(|q| {
            (q.z - p.z).abs() <= 0.5 && Point2::new(q.x - p.x, q.y - p.y).coords.norm() <= 1e-2
        })
    }

    /// The island of the polygon under `p`, `None` off the navmesh.
    pub fn island_at(&self, p: &Point3<f64>) -> Option<usize> {
        let (poly, _) = self.project(p)?;
        self.island_of.get(&poly).copied()
    }

    /// A point drawn at random on the navmesh (habitat's `get_random_navigable_point`): a
    /// polygon with probability proportional to its area, a uniform point in it (fan triangles
    /// weighted by area), lifted onto the detail surface. `None` when the navmesh is empty.
    pub fn sample_navigable(&self, rng: &mut SimRng) -> Option<Point3<f64>> {
        let total = self.area();
        if self.polygons.is_empty() || total <= 0.0 {
            return None;
        }
        let pick = |weights: &mut dyn Iterator<Item = f64>, total: f64, u: f64| {
            let mut left = u * total;
            let mut last = 0;
            for (i, w) in weights.enumerate() {
                last = i;
                if left < w {
                    return i;
                }
                left -= w;
            }
            last
        };
        let u = rng.unit();
        let polygon = &self.polygons[pick(&mut self.polygons.iter().map(|p| p.area), total, u)];
        let v = &polygon.vertices;
        let fan_area = |i: usize| {
            let (a, b) = (v[i] - v[0], v[i + 1] - v[0]);
            (a.x * b.y - a.y * b.x).abs() / 2.0
        };
        let fan_total: f64 = (1..v.len().saturating_sub(1)).map(fan_area).sum();
        let u = rng.unit();
        let i = 1 + pick(&mut (1..v.len() - 1).map(fan_area), fan_total, u);
        // Uniform in a triangle: fold the unit square onto it.
        let (mut s, mut t) = (rng.unit(), rng.unit());
        if s + t > 1.0 {
            (s, t) = (1.0 - s, 1.0 - t);
        }
        let p = v[0] + (v[i] - v[0]) * s + (v[i + 1] - v[0]) * t;
        self.snap(&p)
    }

    /// Geodesic distance from `a` to the nearest of `targets` (habitat's `geodesic_distance`
    /// with several end points): Detour's polygon corridor, then the straight path's summed 3D
    /// length; `None` when no target is reachable (another island, or off the navmesh).
    pub fn geodesic_distance(&self, a: &Point3<f64>, targets: &[Point3<f64>]) -> Option<f64> {
        // As habitat's multi-goal query: targets in order of straight-line distance, stopping
        // once that lower bound of the path length reaches the best path found (exact, and
        // most of an ObjectNav goal's hundred view points are never searched).
        let mut order: Vec<(f64, &Point3<f64>)> =
            targets.iter().map(|b| ((b - a).norm(), b)).collect();
        order.sort_by(|x, y| x.0.total_cmp(&y.0));
        let mut best: Option<f64> = None;
        for (bound, b) in order {
            if best.is_some_and(|d| bound >= d) {
                break;
            }
            if let Some(d) = self.path_length(a, b)
                && best.is_none_or(|x| d < x)
            {
                best = Some(d);
            }
        }
        best
    }

    fn path_length(&self, a: &Point3<f64>, b: &Point3<f64>) -> Option<f64> {
        let (ra, pa) = self.project(a)?;
        let (rb, pb) = self.project(b)?;
        if pa == pb {
            return Some(0.0);
        }
        if self.island_of.get(&ra)? != self.island_of.get(&rb)? {
            return None;
        }
        let query = self.lock();
        let (sa, sb) = (to_recast(&pa), to_recast(&pb));
        // habitat's straight path runs between the requested points (Detour clamps each to its
        // end polygon's boundary across, keeping its height), the corridor between projections.
        let (ra3, rb3) = (to_recast(a), to_recast(b));
        let mut corridor = vec![0 as rc::dtPolyRef; MAX_PATH];
        let mut n = 0i32;
        // SAFETY: the buffers hold MAX_PATH entries, as the calls are told.
        unsafe {
            let status = (*query.0).findPath(
                ra,
                rb,
                sa.as_ptr(),
                sb.as_ptr(),
                &self.filter,
                corridor.as_mut_ptr(),
                &mut n,
                MAX_PATH as i32,
            );
            if status != rc::DT_SUCCESS || n <= 0 {
                return None;
            }
            let mut points = vec![0f32; 3 * MAX_PATH];
            let mut count = 0i32;
            let status = (*query.0).findStraightPath(
                ra3.as_ptr(),
                rb3.as_ptr(),
                corridor.as_ptr(),
                n,
                points.as_mut_ptr(),
                std::ptr::null_mut(),
                std::ptr::null_mut(),
                &mut count,
                MAX_PATH as i32,
                0,
            );
            if status != rc::DT_SUCCESS || count <= 0 {
                return None;
            }
            let pts: Vec<Point3<f64>> = points[..3 * count as usize]
                .chunks_exact(3)
                .map(from_recast)
                .collect();
            Some(pts.windows(2).map(|w| (w[1] - w[0]).norm()).sum())
        }
    }

    /// Where a move from `from` towards `to` ends without sliding, as habitat-sim's
    /// `PathFinder::tryStep(start, end, allowSliding = false)` of the era `rule` names: both
    /// project the two points (the agent stays put when either is off the navmesh or they lie
    /// on different islands), move along the surface by that era's rule, set the height on the
    /// last polygon visited, and nudge an end that lands on another island 0.1 mm back into
    /// that polygon. Replayed step for step against habitat's Detour in `tests/it/habitat_step.rs`.
    pub fn try_step(
        &self,
        from: &Point3<f64>,
        to: &Point3<f64>,
        rule: ForwardStepRule,
    ) -> Point3<f64> {
        self.step(&to_recast(from), &to_recast(to), rule)
            .map_or(*from, |p| from_recast(&p))
    }

    fn project_recast(&self, p: &[f32; 3]) -> Option<(rc::dtPolyRef, [f32; 3])> {
        self.project(&from_recast(p))
            .map(|(r, q)| (r, to_recast(&q)))
    }

    fn step(&self, start: &[f32; 3], end: &[f32; 3], rule: ForwardStepRule) -> Option<[f32; 3]> {
        let (start_ref, path_start) = self.project_recast(start)?;
        let (end_ref, _) = self.project_recast(end)?;
        let island = |r: rc::dtPolyRef| self.island_of.get(&r).copied();
        if island(start_ref).is_none() || island(start_ref) != island(end_ref) {
            return None;
        }
        let (mut end_point, visited) = match rule {
            ForwardStepRule::Fork2021 => {
                self.move_without_sliding_2021(start_ref, &path_start, end)
            }
            ForwardStepRule::Habitat2026 => self.move_then_cut_2026(start_ref, &path_start, end),
        };
        let last = *visited.last()?;
        let query = self.lock();
        // SAFETY: `last` is a polygon of this navmesh; the pointers are to live locals.
        unsafe {
            let mut height = end_point[1];
            if !failed((*query.0).getPolyHeight(last, end_point.as_ptr(), &mut height)) {
                end_point[1] = height;
            }
        }
        drop(query);
        let landed = self.project_recast(&end_point).map(|(r, _)| r);
        if landed.and_then(island) != island(start_ref) {
            // An end on an edge two islands share: 0.1 mm into the last polygon visited.
            let verts = self.poly_verts(last);
            let n = verts.len() as f32;
            let mut centre = [0f32; 3];
            for v in &verts {
                for k in 0..3 {
                    centre[k] += v[k];
                }
            }
            let dir = [0, 1, 2].map(|k| centre[k] / n - end_point[k]);
            let inv = 1.0 / (dir[0] * dir[0] + dir[1] * dir[1] + dir[2] * dir[2]).sqrt();
            end_point = [0, 1, 2].map(|k| end_point[k] + dir[k] * inv * 1e-4);
        }
        Some(end_point)
    }

    /// The corners of a polygon, Recast frame.
    fn poly_verts(&self, poly_ref: rc::dtPolyRef) -> Vec<[f32; 3]> {
        // SAFETY: `poly_ref` came from a query of this navmesh; its tile's vertex array holds
        // every index the polygon names.
        unsafe {
            let mut tile: *const rc::dtMeshTile = std::ptr::null();
            let mut poly: *const rc::dtPoly = std::ptr::null();
            (*self.nav).getTileAndPolyByRefUnsafe(poly_ref, &mut tile, &mut poly);
            let (t, p) = (&*tile, &*poly);
            p.verts[..p.vertCount as usize]
                .iter()
                .map(|&v| {
                    let q = std::slice::from_raw_parts(t.verts.add(3 * v as usize), 3);
                    [q[0], q[1], q[2]]
                })
                .collect()
        }
    }

    /// The walkable neighbours across edge `j` of a polygon (Detour's neighbour lookup of
    /// `moveAlongSurface`: at most 8 across a tile border, the internal one otherwise).
    ///
    /// SAFETY: `tile` and `poly` are a tile and one of its polygons of this navmesh.
    unsafe fn walkable_neighbours(
        &self,
        tile: &rc::dtMeshTile,
        poly: &rc::dtPoly,
        j: usize,
    ) -> Vec<rc::dtPolyRef> {
        let nav = unsafe { &*self.nav };
        let walkable = |r: rc::dtPolyRef| {
            let mut flags = 0u16;
            // SAFETY: a reference of this navmesh (a link target or a tile's own polygon).
            !failed(unsafe { nav.getPolyFlags(r, &mut flags) }) && flags & WALK != 0
        };
        let mut out = Vec::new();
        if poly.neis[j] & rc::DT_EXT_LINK != 0 {
            // SAFETY: the tile's link list, followed as Detour lays it out.
            unsafe {
                let mut k = poly.firstLink;
                while k != rc::DT_NULL_LINK {
                    let link = &*tile.links.add(k as usize);
                    if link.edge as usize == j
                        && link.ref_ != 0
                        && walkable(link.ref_)
                        && out.len() < 8
                    {
                        out.push(link.ref_);
                    }
                    k = link.next;
                }
            }
        } else if poly.neis[j] != 0 {
            // SAFETY: `tile` is this navmesh's.
            let base = unsafe { nav.getPolyRefBase(tile) };
            let r = base | rc::dtPolyRef::from(poly.neis[j] - 1);
            if walkable(r) {
                out.push(r);
            }
        }
        out
    }

    /// habitat-sim 2021's step: Detour's `moveAlongSurface(…, allowSliding = false)` of
    /// erikwijmans/recastnavigation 8eef00b, in the same f32 operations. A breadth-first walk
    /// from the start polygon through the portals the straight move crosses (within the
    /// move's circle, at most 48 queued and 64 polygons touched); it ends in the polygon
    /// holding `end`, or else at the wall crossing nearest `end`. No polygon is visited when
    /// neither is found (the agent stays put).
    fn move_without_sliding_2021(
        &self,
        start_ref: rc::dtPolyRef,
        start: &[f32; 3],
        end: &[f32; 3],
    ) -> ([f32; 3], Vec<rc::dtPolyRef>) {
        const MAX_STACK: usize = 48;
        const MAX_NODES: usize = 64;
        // Detour's tiny node pool: (polygon, parent node), every node closed once queued.
        let mut nodes: Vec<(rc::dtPolyRef, Option<usize>)> = vec![(start_ref, None)];
        let mut stack = std::collections::VecDeque::from([0usize]);
        let mut best_pos = *start;
        let mut best_dist = f32::MAX;
        let mut best_node = None;
        let search_pos = lerp(start, end, 0.5);
        let half = dist(start, end) / 2.0 + 0.001;
        let search_rad_sqr = half * half;
        let crosses = |vj: &[f32; 3], vi: &[f32; 3]| {
            intersect_seg_seg_2d(vj, vi, start, end)
                .filter(|&(s, t)| (0.0..=1.0).contains(&t) && (0.0..=1.0).contains(&s))
        };
        while let Some(cur) = stack.pop_front() {
            let cur_ref = nodes[cur].0;
            // SAFETY: `cur_ref` is a polygon of this navmesh (the start, or a neighbour found
            // through its links).
            let (tile, poly) = unsafe {
                let mut tile: *const rc::dtMeshTile = std::ptr::null();
                let mut poly: *const rc::dtPoly = std::ptr::null();
                (*self.nav).getTileAndPolyByRefUnsafe(cur_ref, &mut tile, &mut poly);
                (&*tile, &*poly)
            };
            let verts = self.poly_verts(cur_ref);
            if point_in_polygon(end, &verts) {
                best_node = Some(cur);
                best_pos = *end;
                break;
            }
            let nv = verts.len();
            for i in 0..nv {
                let j = (i + nv - 1) % nv;
                let (vj, vi) = (&verts[j], &verts[i]);
                // SAFETY: `tile` holds `poly`.
                let neis = unsafe { self.walkable_neighbours(tile, poly, j) };
                if neis.is_empty() {
                    if let Some((s, _)) = crosses(vj, vi) {
                        let cut = lerp(vj, vi, s);
                        let d = dist_2d_sqr(&cut, end);
                        if d < best_dist {
                            (best_pos, best_dist, best_node) = (cut, d, Some(cur));
                        }
                    }
                    continue;
                }
                for nei in neis {
                    // A node is taken from the pool before the checks, as Detour does.
                    let node = match nodes.iter().position(|(r, _)| *r == nei) {
                        Some(k) => k,
                        None if nodes.len() < MAX_NODES => {
                            nodes.push((nei, Some(usize::MAX)));
                            nodes.len() - 1
                        }
                        None => continue,
                    };
                    // Closed: queued before (the start, or a parent already set).
                    if node == 0 || nodes[node].1 != Some(usize::MAX) {
                        continue;
                    }
                    if dist_pt_seg_sqr_2d(&search_pos, vj, vi) > search_rad_sqr
                        || crosses(vj, vi).is_none()
                    {
                        continue;
                    }
                    if stack.len() < MAX_STACK {
                        nodes[node].1 = Some(cur);
                        stack.push_back(node);
                    }
                }
            }
        }
        let mut visited = Vec::new();
        let mut node = best_node;
        while let Some(k) = node {
            visited.push(nodes[k].0);
            node = nodes[k].1;
        }
        visited.reverse();
        visited.truncate(256);
        (best_pos, visited)
    }

    /// habitat-sim 2026's step: upstream Detour's sliding `moveAlongSurface`, then, among the
    /// wall edges of the polygons it visited, the crossing of the straight move nearest `end`
    /// (the slid position when the move crosses none).
    fn move_then_cut_2026(
        &self,
        start_ref: rc::dtPolyRef,
        start: &[f32; 3],
        end: &[f32; 3],
    ) -> ([f32; 3], Vec<rc::dtPolyRef>) {
        let query = self.lock();
        let mut result = [0f32; 3];
        let mut visited = [0 as rc::dtPolyRef; 256];
        let mut n = 0i32;
        // SAFETY: buffers of the sizes passed; the navmesh outlives the query.
        let status = unsafe {
            (*query.0).moveAlongSurface(
                start_ref,
                start.as_ptr(),
                end.as_ptr(),
                &self.filter,
                result.as_mut_ptr(),
                visited.as_mut_ptr(),
                &mut n,
                visited.len() as i32,
            )
        };
        drop(query);
        if failed(status) || n <= 0 {
            return (*start, Vec::new());
        }
        let visited = visited[..n as usize].to_vec();
        let mut best_dist = f32::MAX;
        for &poly_ref in &visited {
            // SAFETY: a polygon Detour just visited.
            let (tile, poly) = unsafe {
                let mut tile: *const rc::dtMeshTile = std::ptr::null();
                let mut poly: *const rc::dtPoly = std::ptr::null();
                (*self.nav).getTileAndPolyByRefUnsafe(poly_ref, &mut tile, &mut poly);
                (&*tile, &*poly)
            };
            let verts = self.poly_verts(poly_ref);
            let nv = verts.len();
            for j in 0..nv {
                // SAFETY: `tile` holds `poly`.
                if !unsafe { is_wall(tile, poly, j, &*self.nav) } {
                    continue;
                }
                let (vj, vi) = (&verts[j], &verts[(j + 1) % nv]);
                if let Some((s, t)) = intersect_seg_seg_2d(vj, vi, start, end)
                    && (0.0..=1.0).contains(&t)
                    && (0.0..=1.0).contains(&s)
                {
                    let cut = lerp(vj, vi, s);
                    let d = dist_2d_sqr(&cut, end);
                    if d < best_dist {
                        best_dist = d;
                        result = cut;
                    }
                }
            }
        }
        (result, visited)
    }
}

/// Whether edge `j` of a polygon is a navmesh boundary: no neighbour, or an external link
/// with no passable link across it.
unsafe fn is_wall(tile: &rc::dtMeshTile, poly: &rc::dtPoly, j: usize, nav: &rc::dtNavMesh) -> bool {
    let nei = poly.neis[j];
    if nei == 0 {
        return true;
    }
    if nei & rc::DT_EXT_LINK == 0 {
        return false;
    }
    // SAFETY: links of this tile, followed as Detour lays them out.
    unsafe {
        let mut k = poly.firstLink;
        while k != rc::DT_NULL_LINK {
            let link = &*tile.links.add(k as usize);
            if link.edge as usize == j && link.ref_ != 0 {
                let mut flags = 0u16;
                if !failed(nav.getPolyFlags(link.ref_, &mut flags)) && flags & WALK != 0 {
                    return false;
                }
            }
            k = link.next;
        }
    }
    true
}

// Detour's 2D primitives (`DetourCommon`), in its f32 operations and order, so a step ends
// where habitat's does to the last bit the compilers allow. The plane is Recast's XZ.

/// `dtIntersectSegSeg2D(ap, aq, bp, bq)`: the parameters `(s on a, t on b)` where the lines
/// cross, `None` when they are parallel.
fn intersect_seg_seg_2d(
    ap: &[f32; 3],
    aq: &[f32; 3],
    bp: &[f32; 3],
    bq: &[f32; 3],
) -> Option<(f32, f32)> {
    let perp = |a: [f32; 3], b: [f32; 3]| a[0] * b[2] - a[2] * b[0];
    let sub = |a: &[f32; 3], b: &[f32; 3]| [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
    let (u, v, w) = (sub(aq, ap), sub(bq, bp), sub(ap, bp));
    let d = perp(u, v);
    if d.abs() < 1e-6 {
        return None;
    }
    Some((perp(v, w) / d, perp(u, w) / d))
}

/// `dtPointInPolygon`: whether `pt` lies inside the polygon, seen from above.
fn point_in_polygon(pt: &[f32; 3], verts: &[[f32; 3]]) -> bool {
    let n = verts.len();
    let mut inside = false;
    let mut j = n - 1;
    for i in 0..n {
        let (vi, vj) = (&verts[i], &verts[j]);
        if (vi[2] > pt[2]) != (vj[2] > pt[2])
            && pt[0] < (vj[0] - vi[0]) * (pt[2] - vi[2]) / (vj[2] - vi[2]) + vi[0]
        {
            inside = !inside;
        }
        j = i;
    }
    inside
}

/// `dtDistancePtSegSqr2D`: squared distance from `pt` to the segment `p q`.
fn dist_pt_seg_sqr_2d(pt: &[f32; 3], p: &[f32; 3], q: &[f32; 3]) -> f32 {
    let (pqx, pqz) = (q[0] - p[0], q[2] - p[2]);
    let (dx, dz) = (pt[0] - p[0], pt[2] - p[2]);
    let d = pqx * pqx + pqz * pqz;
    let mut t = pqx * dx + pqz * dz;
    if d > 0.0 {
        t /= d;
    }
    t = t.clamp(0.0, 1.0);
    let (dx, dz) = (p[0] + t * pqx - pt[0], p[2] + t * pqz - pt[2]);
    dx * dx + dz * dz
}

/// `dtVlerp`.
fn lerp(a: &[f32; 3], b: &[f32; 3], t: f32) -> [f32; 3] {
    [0, 1, 2].map(|k| a[k] + (b[k] - a[k]) * t)
}

/// `dtVdist`.
fn dist(a: &[f32; 3], b: &[f32; 3]) -> f32 {
    let (dx, dy, dz) = (b[0] - a[0], b[1] - a[1], b[2] - a[2]);
    (dx * dx + dy * dy + dz * dz).sqrt()
}

/// `dtVdist2DSqr`.
fn dist_2d_sqr(a: &[f32; 3], b: &[f32; 3]) -> f32 {
    let (dx, dz) = (b[0] - a[0], b[2] - a[2]);
    dx * dx + dz * dz
}

/// Horizontal (XY) area of a planar polygon.
fn polygon_area(v: &[Point3<f64>]) -> f64 {
    let n = v.len();
    (0..n)
        .map(|i| {
            let (a, b) = (v[i], v[(i + 1) % n]);
            a.x * b.y - b.x * a.y
        })
        .sum::<f64>()
        .abs()
        / 2.0
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::mesh::FlatMaterial;

    /// Appends an axis-aligned box `lo..hi` (outward-facing triangles).
    fn add_box(m: &mut TriangleMesh, lo: [f32; 3], hi: [f32; 3]) {
        let v0 = m.positions.len() as u32;
        for i in 0..8 {
            m.positions.push([
                if i & 1 == 0 { lo[0] } else { hi[0] },
                if i & 2 == 0 { lo[1] } else { hi[1] },
                if i & 4 == 0 { lo[2] } else { hi[2] },
            ]);
            m.uvs.push([0.0, 0.0]);
        }
        // Faces as quads (corner bits), counter-clockwise seen from outside.
        for q in [
            [0, 2, 3, 1], // -z
            [4, 5, 7, 6], // +z
            [0, 1, 5, 4], // -y
            [2, 6, 7, 3], // +y
            [0, 4, 6, 2], // -x
            [1, 3, 7, 5], // +x
        ] {
            for t in [[q[0], q[1], q[2]], [q[0], q[2], q[3]]] {
                m.triangles.push(t.map(|i| v0 + i));
                m.triangle_materials.push(0);
            }
        }
    }

    /// REFERENCE.md's measured case: a 6 × 5 m room, 0.1 m walls, a 0.5 × 0.5 m box.
    fn room(with_box: bool) -> TriangleMesh {
        let mut m = TriangleMesh {
            materials: vec![FlatMaterial::default()],
            ..TriangleMesh::default()
        };
        add_box(&mut m, [-0.1, -0.1, -0.1], [6.1, 5.1, 0.0]);
        add_box(&mut m, [-0.1, -0.1, 0.0], [0.0, 5.1, 2.5]);
        add_box(&mut m, [6.0, -0.1, 0.0], [6.1, 5.1, 2.5]);
        add_box(&mut m, [0.0, -0.1, 0.0], [6.0, 0.0, 2.5]);
        add_box(&mut m, [0.0, 5.0, 0.0], [6.0, 5.1, 2.5]);
        if with_box {
            add_box(&mut m, [2.75, 2.25, 0.0], [3.25, 2.75, 1.0]);
        }
        m
    }

    #[test]
    fn a_room_with_a_box_has_the_area_recast_gives() {
        // Measured with habitat's settings on this library (REFERENCE.md): 24.40 m², i.e.
        // about 0.22 m clearance from walls and the box (6 − 0.44)(5 − 0.44) − 0.94².
        let nav = NavMesh::build(&room(true), &NavMeshParams::default()).unwrap();
        let floor: f64 = nav
            .polygons()
            .iter()
            .filter(|p| p.vertices.iter().all(|v| v.z.abs() < 0.3))
            .map(|p| p.area)
            .sum();
        assert!((floor - 24.40).abs() < 0.3, "floor navmesh {floor:.2} m²");
    }

    #[test]
    fn geodesics_are_straight_in_the_open_and_bend_around_obstacles() {
        let open = NavMesh::build(&room(false), &NavMeshParams::default()).unwrap();
        let (a, b) = (Point3::new(1.0, 1.0, 0.0), Point3::new(5.0, 4.0, 0.0));
        let d = open.geodesic_distance(&a, &[b]).unwrap();
        assert!((d - 5.0).abs() < 0.02, "{d}");
        let boxed = NavMesh::build(&room(true), &NavMeshParams::default()).unwrap();
        let (a, b) = (Point3::new(1.0, 2.5, 0.0), Point3::new(5.0, 2.5, 0.0));
        let d = boxed.geodesic_distance(&a, &[b]).unwrap();
        // Around the box's eroded corner: at least the path through (3, 2.25 − 0.22).
        let corner = (2.0f64.powi(2) + (0.25f64 + 0.22).powi(2)).sqrt();
        assert!(d > 2.0 * corner - 0.05 && d < 4.6, "{d}");
        // The nearest of several targets counts.
        let near = boxed
            .geodesic_distance(&a, &[b, Point3::new(1.0, 1.0, 0.0)])
            .unwrap();
        assert!((near - 1.5).abs() < 0.02, "{near}");
    }

    #[test]
    fn a_forward_step_stops_at_the_boundary_and_points_off_the_mesh_are_refused() {
        let nav = NavMesh::build(&room(false), &NavMeshParams::default()).unwrap();
        let free = nav.try_step(
            &Point3::new(3.0, 2.5, 0.0),
            &Point3::new(3.25, 2.5, 0.0),
            ForwardStepRule::Fork2021,
        );
        assert!(
            (free.x - 3.25).abs() < 1e-3 && (free.y - 2.5).abs() < 1e-3,
            "{free}"
        );
        assert!(free.z.abs() < 0.25, "on the floor surface: {free}");
        // Towards the +x wall from 0.1 m inside the navmesh edge (~5.78): stops at the edge.
        let start = Point3::new(5.65, 2.5, 0.0);
        let end = nav.try_step(
            &start,
            &Point3::new(5.9, 2.5, 0.0),
            ForwardStepRule::Fork2021,
        );
        assert!(end.x < 5.85 && end.x > 5.7, "{end}");
        // From the boundary, pushing on does not move, and stepping away (even at a slant) does.
        let again = nav.try_step(
            &end,
            &Point3::new(end.x + 0.25, 2.5, end.z),
            ForwardStepRule::Fork2021,
        );
        assert!((again - end).norm() < 1e-3, "{again} from {end}");
        let back = nav.try_step(
            &end,
            &Point3::new(end.x - 0.2, 2.65, end.z),
            ForwardStepRule::Fork2021,
        );
        assert!(
            back.x < end.x - 0.19 && (back.y - 2.65).abs() < 1e-3,
            "{back} from {end}"
        );
        // A slanted push into the wall stops where the move meets it: no sliding along it.
        let slant = nav.try_step(
            &start,
            &Point3::new(5.9, 2.75, 0.0),
            ForwardStepRule::Fork2021,
        );
        let at_wall = 2.5 + 0.25 * (end.x - start.x) / (5.9 - start.x);
        assert!(
            (slant.x - end.x).abs() < 0.02 && (slant.y - at_wall).abs() < 0.02,
            "{slant}"
        );
        assert!(nav.is_navigable(&Point3::new(3.0, 2.5, free.z)));
        assert!(!nav.is_navigable(&Point3::new(5.95, 2.5, 0.0)));
        assert!(nav.snap(&Point3::new(30.0, 30.0, 0.0)).is_none());
        assert_eq!(
            nav.geodesic_distance(&Point3::new(30.0, 30.0, 0.0), &[start]),
            None
        );
    }
}
