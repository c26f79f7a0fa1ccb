// Reference MOVE_FORWARD trajectories of habitat-sim's no-sliding step, for gamap's parity test
// (tests/it/habitat_step.rs). gamap's own code (MIT OR Apache-2.0); it compiles against a
// Recast/Detour checkout it does not include (see README.md beside it).
//
// Reads a triangle mesh in Recast's frame (Y up) as OBJ `v`/`f` lines, builds the navmesh with
// habitat-sim's ObjectNav settings and steps (one tile, the three walkable filters, watershed
// regions, zero-area polygons disabled, islands by flood fill), then random-walks an agent with
// habitat-sim's tryStep(allowSliding = false) and writes every MOVE_FORWARD step as one record
// of nine little-endian f32: from (x, y, z), the requested end, the result, in Recast's frame.
//
// RULE selects the step: `fork` (habitat-sim 2021 to February 2026 on erikwijmans/recastnavigation
// 8eef00b: Detour's moveAlongSurface(..., allowSliding = false)), or `v2026` (habitat-sim since
// February 2026 on upstream Recast 1.6.0: moveAlongSurface with sliding, then the wall crossing
// nearest the requested end along the visited polygons' wall edges).
//
// usage: step_reference fork|v2026 MESH.obj SEED WALKS STEPS_PER_WALK > steps.f32

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "DetourCommon.h"
#include "DetourNavMesh.h"
#include "DetourNavMeshBuilder.h"
#include "DetourNavMeshQuery.h"
#include "Recast.h"

#ifndef RULE_V2026
#define RULE_V2026 0
#endif

namespace {

const unsigned short kWalk = 1;
const unsigned short kDisabled = 4;

struct Mesh {
  std::vector<float> verts;
  std::vector<int> tris;
};

Mesh read_obj(const char* path) {
  Mesh m;
  std::ifstream in(path);
  std::string line;
  while (std::getline(in, line)) {
    std::istringstream s(line);
    std::string tag;
    s >> tag;
    if (tag == "v") {
      float x, y, z;
      s >> x >> y >> z;
      m.verts.insert(m.verts.end(), {x, y, z});
    } else if (tag == "f") {
      int a, b, c;
      s >> a >> b >> c;
      m.tris.insert(m.tris.end(), {a - 1, b - 1, c - 1});
    }
  }
  return m;
}

// habitat-sim's ObjectNav NavMeshSettings (REFERENCE.md), as gamap's NavMeshParams::default().
struct Settings {
  float cs = 0.05f, ch = 0.2f, agentHeight = 0.88f, agentRadius = 0.18f, agentMaxClimb = 0.2f,
        agentMaxSlope = 45.0f, regionMinSize = 20.0f, regionMergeSize = 20.0f,
        edgeMaxLen = 12.0f, edgeMaxError = 1.3f, detailSampleDist = 6.0f,
        detailSampleMaxError = 1.0f;
  int vertsPerPoly = 6;
};

dtNavMesh* build(const Mesh& m, const Settings& p) {
  const int nv = static_cast<int>(m.verts.size() / 3), nt = static_cast<int>(m.tris.size() / 3);
  float bmin[3], bmax[3];
  rcCalcBounds(m.verts.data(), nv, bmin, bmax);
  const int walkableHeight = static_cast<int>(std::ceil(p.agentHeight / p.ch));
  const int walkableClimb = static_cast<int>(std::floor(p.agentMaxClimb / p.ch));
  const int walkableRadius = static_cast<int>(std::ceil(p.agentRadius / p.cs));
  const int maxEdgeLen = static_cast<int>(p.edgeMaxLen / p.cs);
  const int minRegion = static_cast<int>(p.regionMinSize * p.regionMinSize);
  const int mergeRegion = static_cast<int>(p.regionMergeSize * p.regionMergeSize);
  const float detailDist = p.detailSampleDist < 0.9f ? 0 : p.cs * p.detailSampleDist;
  const float detailErr = p.ch * p.detailSampleMaxError;
  rcContext ctx(false);
  int w = 0, h = 0;
  rcCalcGridSize(bmin, bmax, p.cs, &w, &h);
  rcHeightfield* hf = rcAllocHeightfield();
  rcCompactHeightfield* chf = rcAllocCompactHeightfield();
  rcContourSet* cset = rcAllocContourSet();
  rcPolyMesh* pm = rcAllocPolyMesh();
  rcPolyMeshDetail* dm = rcAllocPolyMeshDetail();
  std::vector<unsigned char> areas(nt, 0);
  bool ok = rcCreateHeightfield(&ctx, *hf, w, h, bmin, bmax, p.cs, p.ch);
  rcMarkWalkableTriangles(&ctx, p.agentMaxSlope, m.verts.data(), nv, m.tris.data(), nt,
                          areas.data());
  ok = ok && rcRasterizeTriangles(&ctx, m.verts.data(), nv, m.tris.data(), areas.data(), nt, *hf,
                                  walkableClimb);
  rcFilterLowHangingWalkableObstacles(&ctx, walkableClimb, *hf);
  rcFilterLedgeSpans(&ctx, walkableHeight, walkableClimb, *hf);
  rcFilterWalkableLowHeightSpans(&ctx, walkableHeight, *hf);
  ok = ok && rcBuildCompactHeightfield(&ctx, walkableHeight, walkableClimb, *hf, *chf);
  ok = ok && rcErodeWalkableArea(&ctx, walkableRadius, *chf);
  ok = ok && rcBuildDistanceField(&ctx, *chf);
  ok = ok && rcBuildRegions(&ctx, *chf, 0, minRegion, mergeRegion);
  ok = ok && rcBuildContours(&ctx, *chf, p.edgeMaxError, maxEdgeLen, *cset,
                             RC_CONTOUR_TESS_WALL_EDGES);
  ok = ok && rcBuildPolyMesh(&ctx, *cset, p.vertsPerPoly, *pm);
  ok = ok && rcBuildPolyMeshDetail(&ctx, *pm, *chf, detailDist, detailErr, *dm);
  if (!ok) {
    std::fprintf(stderr, "the navmesh build failed\n");
    std::exit(1);
  }
  for (int i = 0; i < pm->npolys; ++i) {
    if (pm->areas[i] == RC_WALKABLE_AREA) pm->areas[i] = 0;
    if (pm->areas[i] == 0) pm->flags[i] = kWalk;
  }
  dtNavMeshCreateParams c;
  std::memset(&c, 0, sizeof(c));
  c.verts = pm->verts;
  c.vertCount = pm->nverts;
  c.polys = pm->polys;
  c.polyAreas = pm->areas;
  c.polyFlags = pm->flags;
  c.polyCount = pm->npolys;
  c.nvp = pm->nvp;
  c.detailMeshes = dm->meshes;
  c.detailVerts = dm->verts;
  c.detailVertsCount = dm->nverts;
  c.detailTris = dm->tris;
  c.detailTriCount = dm->ntris;
  c.walkableHeight = p.agentHeight;
  c.walkableRadius = p.agentRadius;
  c.walkableClimb = p.agentMaxClimb;
  rcVcopy(c.bmin, pm->bmin);
  rcVcopy(c.bmax, pm->bmax);
  c.cs = p.cs;
  c.ch = p.ch;
  c.buildBvTree = true;
  unsigned char* data = nullptr;
  int size = 0;
  if (!dtCreateNavMeshData(&c, &data, &size)) {
    std::fprintf(stderr, "dtCreateNavMeshData failed\n");
    std::exit(1);
  }
  dtNavMesh* nav = dtAllocNavMesh();
  if (dtStatusFailed(nav->init(data, size, DT_TILE_FREE_DATA))) {
    std::fprintf(stderr, "dtNavMesh::init failed\n");
    std::exit(1);
  }
  rcFreeHeightField(hf);
  rcFreeCompactHeightfield(chf);
  rcFreeContourSet(cset);
  rcFreePolyMesh(pm);
  rcFreePolyMeshDetail(dm);
  return nav;
}

// Zero-area polygons disabled (habitat does so after building), then islands by flood fill over
// the links of walkable polygons.
std::vector<int> islands(dtNavMesh* nav) {
  const dtMeshTile* tile = static_cast<const dtNavMesh*>(nav)->getTile(0);
  const dtPolyRef base = nav->getPolyRefBase(tile);
  const int count = tile->header->polyCount;
  std::vector<bool> usable(count, false);
  for (int i = 0; i < count; ++i) {
    const dtPoly& poly = tile->polys[i];
    if (poly.getType() != DT_POLYTYPE_GROUND) continue;
    double area = 0;
    for (int j = 2; j < poly.vertCount; ++j) {
      const float* a = &tile->verts[poly.verts[0] * 3];
      const float* b = &tile->verts[poly.verts[j - 1] * 3];
      const float* c = &tile->verts[poly.verts[j] * 3];
      area += std::fabs(static_cast<double>(dtTriArea2D(a, b, c))) / 2.0;
    }
    if (area < 1e-5) {
      nav->setPolyFlags(base | static_cast<dtPolyRef>(i), kDisabled);
    } else {
      usable[i] = true;
    }
  }
  std::vector<int> island(count, -1);
  int next = 0;
  for (int start = 0; start < count; ++start) {
    if (island[start] >= 0 || !usable[start]) continue;
    island[start] = next;
    std::vector<int> stack{start};
    while (!stack.empty()) {
      const int i = stack.back();
      stack.pop_back();
      for (unsigned int k = tile->polys[i].firstLink; k != DT_NULL_LINK; k = tile->links[k].next) {
        const dtPolyRef r = tile->links[k].ref;
        if (!r) continue;
        const int j = static_cast<int>(r & ~base);
        if (j < count && island[j] < 0 && usable[j] && (tile->polys[j].flags & kWalk)) {
          island[j] = next;
          stack.push_back(j);
        }
      }
    }
    ++next;
  }
  return island;
}

struct Walker {
  dtNavMesh* nav;
  dtNavMeshQuery* query;
  dtQueryFilter filter;
  std::vector<int> island;
  dtPolyRef base;

  int islandOf(dtPolyRef r) const { return island[static_cast<int>(r & ~base)]; }

  // habitat-sim's projectToPoly: the nearest polygon within (2, 4, 2) half-extents.
  bool project(const float* p, dtPolyRef* ref, float* out) const {
    const float ext[3] = {2, 4, 2};
    *ref = 0;
    out[0] = out[1] = out[2] = NAN;
    const dtStatus s = query->findNearestPoly(p, ext, &filter, ref, out);
    return !dtStatusFailed(s) && *ref != 0 && !std::isnan(out[0]);
  }

  bool isWall(const dtMeshTile* tile, const dtPoly* poly, int j) const {
    if (poly->neis[j] == 0) return true;
    if (!(poly->neis[j] & DT_EXT_LINK)) return false;
    for (unsigned int k = poly->firstLink; k != DT_NULL_LINK; k = tile->links[k].next) {
      if (tile->links[k].edge == j && tile->links[k].ref != 0) {
        const dtMeshTile* nt = nullptr;
        const dtPoly* np = nullptr;
        nav->getTileAndPolyByRefUnsafe(tile->links[k].ref, &nt, &np);
        // dtQueryFilter::passFilter with the default filter (not inline in every Detour).
        if ((np->flags & filter.getIncludeFlags()) && !(np->flags & filter.getExcludeFlags()))
          return false;
      }
    }
    return true;
  }

  // habitat-sim's PathFinder::Impl::tryStep(start, end, allowSliding = false).
  void tryStep(const float* start, const float* end, float* result) const {
    dtPolyRef startRef = 0, endRef = 0;
    float pathStart[3], ignored[3];
    dtVcopy(result, start);
    if (!project(start, &startRef, pathStart) || !project(end, &endRef, ignored)) return;
    if (islandOf(startRef) != islandOf(endRef)) return;
    static const int kMaxPolys = 256;
    dtPolyRef polys[kMaxPolys];
    int numPolys = 0;
    float endPoint[3];
#if RULE_V2026
    query->moveAlongSurface(startRef, pathStart, end, &filter, endPoint, polys, &numPolys,
                            kMaxPolys);
    if (numPolys == 0) return;
    float bestDist = 3.4e38f;
    for (int iPoly = 0; iPoly < numPolys; ++iPoly) {
      const dtMeshTile* tile = nullptr;
      const dtPoly* poly = nullptr;
      nav->getTileAndPolyByRefUnsafe(polys[iPoly], &tile, &poly);
      for (int j = 0, nv = poly->vertCount; j < nv; ++j) {
        if (!isWall(tile, poly, j)) continue;
        const float* vj = &tile->verts[poly->verts[j] * 3];
        const float* vi = &tile->verts[poly->verts[(j + 1) % nv] * 3];
        float s, t;
        if (dtIntersectSegSeg2D(vj, vi, pathStart, end, s, t) && t >= 0 && t <= 1 && s >= 0 &&
            s <= 1) {
          float cut[3];
          dtVlerp(cut, vj, vi, s);
          const float d = dtVdist2DSqr(cut, end);
          if (d < bestDist) {
            bestDist = d;
            dtVcopy(endPoint, cut);
          }
        }
      }
    }
#else
    query->moveAlongSurface(startRef, pathStart, end, &filter, endPoint, polys, &numPolys,
                            kMaxPolys, /*allowSliding=*/false);
    if (numPolys == 0) return;
#endif
    query->getPolyHeight(polys[numPolys - 1], endPoint, &endPoint[1]);
    dtPolyRef landed = 0;
    float projected[3];
    project(endPoint, &landed, projected);
    if (landed == 0 || islandOf(startRef) != islandOf(landed)) {
      // An end on an edge two islands share: nudged 0.1 mm into the last visited polygon.
      const dtMeshTile* tile = nullptr;
      const dtPoly* poly = nullptr;
      nav->getTileAndPolyByRefUnsafe(polys[numPolys - 1], &tile, &poly);
      float centre[3] = {0, 0, 0};
      for (int k = 0; k < poly->vertCount; ++k) dtVadd(centre, centre, &tile->verts[poly->verts[k] * 3]);
      for (int k = 0; k < 3; ++k) centre[k] /= static_cast<float>(poly->vertCount);
      float dir[3];
      dtVsub(dir, centre, endPoint);
      dtVnormalize(dir);
      dtVmad(endPoint, endPoint, dir, 1e-4f);
    }
    dtVcopy(result, endPoint);
  }
};

uint64_t rngState = 1;
float frand() {
  // SplitMix64, the top 24 bits as a float in [0, 1).
  uint64_t z = (rngState += 0x9E3779B97F4A7C15ull);
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  z ^= z >> 31;
  return static_cast<float>(z >> 40) / 16777216.0f;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 6) {
    std::fprintf(stderr, "usage: %s fork|v2026 MESH.obj SEED WALKS STEPS_PER_WALK\n", argv[0]);
    return 2;
  }
  const bool wantV2026 = std::strcmp(argv[1], "v2026") == 0;
  if (wantV2026 != static_cast<bool>(RULE_V2026)) {
    std::fprintf(stderr, "this binary was built for the other rule\n");
    return 2;
  }
  const Mesh mesh = read_obj(argv[2]);
  rngState = std::strtoull(argv[3], nullptr, 10);
  const int walks = std::atoi(argv[4]), steps = std::atoi(argv[5]);
  Walker w;
  w.nav = build(mesh, Settings{});
  w.island = islands(w.nav);
  w.base = w.nav->getPolyRefBase(static_cast<const dtNavMesh*>(w.nav)->getTile(0));
  w.query = dtAllocNavMeshQuery();
  w.query->init(w.nav, 2048);
  w.filter.setIncludeFlags(kWalk);
  w.filter.setExcludeFlags(0);
  for (int walk = 0; walk < walks; ++walk) {
    dtPolyRef ref = 0;
    float pos[3];
    if (dtStatusFailed(w.query->findRandomPoint(&w.filter, frand, &ref, pos))) continue;
    float yaw = frand() * 6.2831853f;
    for (int k = 0; k < steps; ++k) {
      const float u = frand();
      if (u < 0.2f) {
        yaw += 0.5235988f;  // TURN_LEFT, 30 degrees
      } else if (u < 0.4f) {
        yaw -= 0.5235988f;
      } else {
        // MOVE_FORWARD 0.25 m; the agent's heading is -Z at yaw 0 (habitat's).
        const float end[3] = {pos[0] - 0.25f * std::sin(yaw), pos[1], pos[2] - 0.25f * std::cos(yaw)};
        float result[3];
        w.tryStep(pos, end, result);
        const float record[9] = {pos[0], pos[1], pos[2], end[0], end[1], end[2],
                                 result[0], result[1], result[2]};
        std::fwrite(record, sizeof(float), 9, stdout);
        dtVcopy(pos, result);
      }
    }
  }
  return 0;
}
