// Tracing a ChunkScene: each ray is clipped to the (widened) chunk box in f64, its origin moved
// to the clipped entry and rebased to the chunk frame before the one rounding to f32, and each
// Embree hit is mapped back to a global facet id and an f64 t. Closest-hit and any-hit queries
// have paths of their own; they share the ray preparation and the Embree ray fill.
#include <algorithm>
#include <cmath>
#include <limits>

#include "common/check.h"
#include "raycast/chunk_scene.h"
#include "raycast/quad_pairs.h"
#include "raycast/triangle.h"

namespace mortar::raycast {
namespace {

constexpr float kFloatInf = std::numeric_limits<float>::infinity();
// Refined barycentrics may fall this far outside the facet before Embree's own hit is kept.
constexpr double kRefineSlack = 1e-3;
// Below this |det| / (|e1| |e2| |d|) the ray is too close to the facet plane to refine.
constexpr double kRefineMinSine = 1e-9;
// Hits are finished in blocks so that the f64 facet data of a whole block is prefetched at once:
// those reads miss the cache and cost as much as the Embree trace when taken one by one.
constexpr size_t kFinishBlock = 64;

// The Embree ray of a prepared ray (tnear 0: its origin is the clipped entry).
void SetRtcRay(const FrameRay& p, RTCRay& r) {
  r.org_x = p.org[0];
  r.org_y = p.org[1];
  r.org_z = p.org[2];
  r.dir_x = p.dir[0];
  r.dir_y = p.dir[1];
  r.dir_z = p.dir[2];
  r.tnear = 0;
  r.tfar = p.tfar;
  r.time = 0;
  r.mask = 0xFFFFFFFFu;
  r.id = 0;
  r.flags = 0;
}

void SetRtcLane(const FrameRay& p, int lane, RTCRay16& r) {
  r.org_x[lane] = p.org[0];
  r.org_y[lane] = p.org[1];
  r.org_z[lane] = p.org[2];
  r.dir_x[lane] = p.dir[0];
  r.dir_y[lane] = p.dir[1];
  r.dir_z[lane] = p.dir[2];
  r.tnear[lane] = 0;
  r.tfar[lane] = p.tfar;
  r.time[lane] = 0;
  r.mask[lane] = 0xFFFFFFFFu;
  r.id[lane] = static_cast<unsigned>(lane);
  r.flags[lane] = 0;
}

// rtcOccluded sets tfar to -inf when it finds a hit.
bool WasOccluded(float tfar) { return tfar == -kFloatInf; }

}  // namespace

void ChunkScene::DebugCheck(const Ray* rays, const TWindow* windows, size_t n) const {
  if (!MORTAR_DCHECK_IS_ON) return;
  MORTAR_DCHECK(n == 0 || rays != nullptr);
  for (size_t i = 0; i < n; ++i) {
    MORTAR_DCHECK(IsValidRay(rays[i]));
    if (windows != nullptr) {
      MORTAR_DCHECK(!std::isnan(windows[i].tnear) && !std::isnan(windows[i].tfar));
    }
  }
}

bool ChunkScene::Prepare(const Ray& ray, const TWindow* window, FrameRay& p) const {
  return PrepareFrameRay(ray, window, widened_, origin_, margin_, p);
}

ChunkScene::PendingHit ChunkScene::MakePending(size_t ray, const FrameRay& p, float t_local,
                                               unsigned geom, unsigned prim, float u, float v,
                                               const float ng[3]) const {
  const double t = p.shift + static_cast<double>(t_local) * p.t_scale;
  if (geom == kTriangleGeometry) {
    return {ray, t, triangle_begin_ + prim, u, v, {ng[0], ng[1], ng[2]}};
  }
  // A grid reports (u, v) across the whole patch: the cell is their integer part in cells, and
  // the fractions are the cell's (u, v) as a quad's.
  uint32_t cell = 0;
  uint8_t rotations = 0;
  if (geom == kGridGeometry) {
    const RTCGrid& grid = grids_[prim];
    const uint32_t w = grid.width - 1u, h = grid.height - 1u;
    const float su = u * static_cast<float>(w), sv = v * static_cast<float>(h);
    const uint32_t i = std::min(static_cast<uint32_t>(std::max(su, 0.0f)), w - 1);
    const uint32_t j = std::min(static_cast<uint32_t>(std::max(sv, 0.0f)), h - 1);
    u = std::clamp(su - static_cast<float>(i), 0.0f, 1.0f);
    v = std::clamp(sv - static_cast<float>(j), 0.0f, 1.0f);
    cell = grid_first_cell_[prim] + j * w + i;
    rotations = cell_rotations_[cell];
  } else {
    cell = prim;
    rotations = quad_rotations_[prim];
  }
  // Embree's quad parametrisation: u + v <= 1 on the first triangle (v0, v1, v3) with weights
  // (1 - u - v, u, v), else on the second (v2, v3, v1) with weights (u + v - 1, 1 - u, 1 - v);
  // the facet's stored vertices are that half's, rotated.
  const int half = u + v > 1 ? 1 : 0;
  const float w[3] = {half ? u + v - 1 : 1 - u - v, half ? 1 - u : u, half ? 1 - v : v};
  const int r = (rotations >> (2 * half)) & 3;
  const uint32_t first = geom == kGridGeometry ? 0 : quad_begin_;
  return {ray,
          t,
          first + 2 * cell + half,
          w[(1 - r + 3) % 3],
          w[(2 - r + 3) % 3],
          {ng[0], ng[1], ng[2]}};
}

void ChunkScene::CellCorners(uint32_t cell, uint32_t out[4]) const {
  const size_t p = static_cast<size_t>(
      std::upper_bound(grid_first_cell_.begin(), grid_first_cell_.end(), cell) -
      grid_first_cell_.begin() - 1);
  const RTCGrid& grid = grids_[p];
  const uint32_t w = grid.width - 1u, local = cell - grid_first_cell_[p];
  const uint32_t base = grid.startVertexID + (local / w) * grid.stride + local % w;
  out[0] = base;
  out[1] = base + 1;
  out[2] = base + grid.stride + 1;
  out[3] = base + grid.stride;
}

void ChunkScene::SlotVertices(uint32_t slot, uint32_t out[3]) const {
  if (slot < quad_begin_) {
    uint32_t corners[4];
    CellCorners(slot / 2, corners);
    HalfVertices(corners, cell_rotations_[slot / 2], static_cast<int>(slot % 2), out);
    return;
  }
  if (slot < triangle_begin_) {
    HalfVertices(SlotIndices(slot), quad_rotations_[(slot - quad_begin_) / 2],
                 static_cast<int>(slot % 2), out);
    return;
  }
  const uint32_t* f = SlotIndices(slot);
  for (int k = 0; k < 3; ++k) out[k] = f[k];
}

void ChunkScene::FinishHits(const Ray* rays, const PendingHit* pending, size_t count,
                            Hit* hits) const {
  for (size_t i = 0; i < count; ++i) PrefetchFacet(pending[i].slot);
  if (geometry_resident_) {
    for (size_t i = 0; i < count; ++i) PrefetchVertices(pending[i].slot);
  }
  for (size_t i = 0; i < count; ++i) {
    const PendingHit& h = pending[i];
    FinishHit(rays[h.ray], h.t, h.slot, h.u, h.v, h.ng, hits[h.ray]);
  }
}

void ChunkScene::FinishHit(const Ray& ray, double t_embree, uint32_t slot, float u, float v,
                           const float ng[3], Hit& hit) const {
  if (!geometry_resident_) {
    // Embree's leaves hold the only copy of the geometry: its t, (u, v) and normal as they are.
    // Its Ng of a triangle (v0, v1, v2) points as (v1 - v0) x (v2 - v0) does (a test checks),
    // and a quad half's vertices are its facet's rotated, so Ng is the stored order's normal.
    const double n[3] = {ng[0], ng[1], ng[2]};
    StoreHit(t_embree, slot, u, v, n, hit);
    return;
  }
  // The facet in the chunk's frame, its f32 vertices exact in f64; the ray's origin rebased in
  // f64 (t does not change with the frame).
  uint32_t f[3];
  SlotVertices(slot, f);
  double a[3], b[3], c[3];
  for (int k = 0; k < 3; ++k) {
    a[k] = vertices_[3 * static_cast<uint64_t>(f[0]) + k];
    b[k] = vertices_[3 * static_cast<uint64_t>(f[1]) + k];
    c[k] = vertices_[3 * static_cast<uint64_t>(f[2]) + k];
  }
  double e1[3], e2[3], n[3];
  Sub3(b, a, e1);
  Sub3(c, a, e2);
  Cross3(e1, e2, n);
  double t = t_embree, uu = u, vv = v;
  if (options_.refine_hits) {
    // Möller–Trumbore in f64 on the facet Embree found.
    const double d[3] = {ray.dir[0], ray.dir[1], ray.dir[2]};
    const double o[3] = {ray.origin[0] - origin_[0], ray.origin[1] - origin_[1],
                         ray.origin[2] - origin_[2]};
    double pv[3], tv[3], qv[3];
    Cross3(d, e2, pv);
    const double det = Dot3(e1, pv);
    const double scale = std::sqrt(Dot3(e1, e1) * Dot3(e2, e2) * Dot3(d, d));
    if (std::abs(det) > kRefineMinSine * scale) {
      const double inv = 1.0 / det;
      Sub3(o, a, tv);
      Cross3(tv, e1, qv);
      const double ru = Dot3(tv, pv) * inv, rv = Dot3(d, qv) * inv, rt = Dot3(e2, qv) * inv;
      if (ru >= -kRefineSlack && rv >= -kRefineSlack && ru + rv <= 1 + kRefineSlack &&
          std::isfinite(rt)) {
        t = rt;
        uu = ru;
        vv = rv;
      }
    }
  }
  StoreHit(t, slot, uu, vv, n, hit);
}

void ChunkScene::StoreHit(double t, uint32_t slot, double uu, double vv, const double n[3],
                                 Hit& hit) const {
  uu = std::clamp(uu, 0.0, 1.0);
  vv = std::clamp(vv, 0.0, 1.0);
  if (uu + vv > 1) {
    const double sum = uu + vv;
    uu /= sum;
    vv /= sum;
  }
  hit.t = t;
  hit.facet = ids_[slot];
  if (!materials_.empty()) hit.material = materials_[slot];
  hit.u = static_cast<float>(uu);
  hit.v = static_cast<float>(vv);
  if (const float* sliver = sliver_normals_.empty() ? nullptr : SliverNormalOf(slot)) {
    std::copy(sliver, sliver + 3, hit.normal);
  } else {
    StoreUnitNormal(n, hit.normal);
  }
  hit.hit = true;
}

void ChunkScene::Intersect(const Ray* rays, size_t n, Hit* hits) const {
  IntersectWindows(rays, nullptr, n, hits);
}

void ChunkScene::Occluded(const Ray* rays, size_t n, uint8_t* occluded) const {
  OccludedWindows(rays, nullptr, n, occluded);
}

void ChunkScene::IntersectWindows(const Ray* rays, const TWindow* windows, size_t n,
                                  Hit* hits) const {
  DebugCheck(rays, windows, n);
  if (ids_.size() == 0) {
    for (size_t i = 0; i < n; ++i) SetMiss(hits[i]);
  } else if (options_.mode == TraceMode::kPacket16) {
    IntersectPacket16(rays, windows, n, hits);
  } else {
    IntersectSingle(rays, windows, n, hits);
  }
  if (slivers_ != nullptr) IntersectSlivers(rays, windows, n, hits);
}

void ChunkScene::OccludedWindows(const Ray* rays, const TWindow* windows, size_t n,
                                 uint8_t* occluded) const {
  DebugCheck(rays, windows, n);
  if (ids_.size() == 0) {
    std::fill(occluded, occluded + n, uint8_t{0});
  } else if (options_.mode == TraceMode::kPacket16) {
    OccludedPacket16(rays, windows, n, occluded);
  } else {
    OccludedSingle(rays, windows, n, occluded);
  }
  if (slivers_ != nullptr) OccludedSlivers(rays, windows, n, occluded);
}

void ChunkScene::IntersectSingle(const Ray* rays, const TWindow* windows, size_t n,
                                 Hit* hits) const {
  RTCIntersectContext context;
  rtcInitIntersectContext(&context);
  PendingHit pending[kFinishBlock];
  size_t count = 0;
  for (size_t i = 0; i < n; ++i) {
    SetMiss(hits[i]);
    FrameRay p;
    if (!Prepare(rays[i], windows ? windows + i : nullptr, p)) continue;
    RTCRayHit rh;
    SetRtcRay(p, rh.ray);
    rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
    rh.hit.instID[0] = RTC_INVALID_GEOMETRY_ID;
    rtcIntersect1(scene_, &context, &rh);
    if (rh.hit.geomID == RTC_INVALID_GEOMETRY_ID) continue;
    const float ng[3] = {rh.hit.Ng_x, rh.hit.Ng_y, rh.hit.Ng_z};
    pending[count++] =
        MakePending(i, p, rh.ray.tfar, rh.hit.geomID, rh.hit.primID, rh.hit.u, rh.hit.v, ng);
    if (count == kFinishBlock) {
      FinishHits(rays, pending, count, hits);
      count = 0;
    }
  }
  FinishHits(rays, pending, count, hits);
}

void ChunkScene::OccludedSingle(const Ray* rays, const TWindow* windows, size_t n,
                                uint8_t* occluded) const {
  RTCIntersectContext context;
  rtcInitIntersectContext(&context);
  for (size_t i = 0; i < n; ++i) {
    occluded[i] = 0;
    FrameRay p;
    if (!Prepare(rays[i], windows ? windows + i : nullptr, p)) continue;
    RTCRay r;
    SetRtcRay(p, r);
    rtcOccluded1(scene_, &context, &r);
    occluded[i] = WasOccluded(r.tfar) ? 1 : 0;
  }
}

template <typename Reset>
int ChunkScene::FillPacket16(const Ray* rays, const TWindow* windows, size_t n, size_t& next,
                             Reset reset, FrameRay* prepared, size_t* index, int* valid,
                             RTCRay16& packet) const {
  int lanes = 0;
  while (next < n && lanes < 16) {
    const size_t i = next++;
    reset(i);
    if (Prepare(rays[i], windows ? windows + i : nullptr, prepared[lanes])) index[lanes++] = i;
  }
  for (int l = 0; l < 16; ++l) {
    valid[l] = l < lanes ? -1 : 0;
    SetRtcLane(prepared[l < lanes ? l : 0], l, packet);
  }
  return lanes;
}

void ChunkScene::IntersectPacket16(const Ray* rays, const TWindow* windows, size_t n,
                                   Hit* hits) const {
  RTCIntersectContext context;
  rtcInitIntersectContext(&context);
  context.flags = RTC_INTERSECT_CONTEXT_FLAG_COHERENT;
  alignas(64) RTCRayHit16 rh;
  alignas(64) int valid[16];
  FrameRay prepared[16];
  size_t index[16];
  PendingHit pending[kFinishBlock];
  size_t count = 0, next = 0;
  while (next < n) {
    const int lanes = FillPacket16(
        rays, windows, n, next, [&](size_t i) { SetMiss(hits[i]); }, prepared, index, valid,
        rh.ray);
    if (lanes == 0) break;
    for (int l = 0; l < 16; ++l) {
      rh.hit.geomID[l] = RTC_INVALID_GEOMETRY_ID;
      rh.hit.instID[0][l] = RTC_INVALID_GEOMETRY_ID;
    }
    rtcIntersect16(valid, scene_, &context, &rh);
    if (count + 16 > kFinishBlock) {
      FinishHits(rays, pending, count, hits);
      count = 0;
    }
    for (int l = 0; l < lanes; ++l) {
      if (rh.hit.geomID[l] == RTC_INVALID_GEOMETRY_ID) continue;
      const float ng[3] = {rh.hit.Ng_x[l], rh.hit.Ng_y[l], rh.hit.Ng_z[l]};
      pending[count++] = MakePending(index[l], prepared[l], rh.ray.tfar[l], rh.hit.geomID[l],
                                     rh.hit.primID[l], rh.hit.u[l], rh.hit.v[l], ng);
    }
  }
  FinishHits(rays, pending, count, hits);
}

void ChunkScene::OccludedPacket16(const Ray* rays, const TWindow* windows, size_t n,
                                  uint8_t* occluded) const {
  RTCIntersectContext context;
  rtcInitIntersectContext(&context);
  context.flags = RTC_INTERSECT_CONTEXT_FLAG_COHERENT;
  alignas(64) RTCRay16 packet;
  alignas(64) int valid[16];
  FrameRay prepared[16];
  size_t index[16];
  size_t next = 0;
  while (next < n) {
    const int lanes = FillPacket16(
        rays, windows, n, next, [&](size_t i) { occluded[i] = 0; }, prepared, index, valid,
        packet);
    if (lanes == 0) break;
    rtcOccluded16(valid, scene_, &context, &packet);
    for (int l = 0; l < lanes; ++l) occluded[index[l]] = WasOccluded(packet.tfar[l]) ? 1 : 0;
  }
}

}  // namespace mortar::raycast
