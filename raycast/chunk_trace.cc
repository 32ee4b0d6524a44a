// Tracing a ChunkScene: each ray is clipped to the (widened) chunk box in f64, its origin moved
// to the clipped entry and rebased to the chunk frame before the one rounding to f32, and each
// Embree hit is mapped back to a global facet id and an f64 t.
#include <algorithm>
#include <cmath>
#include <limits>

#include "absl/strings/str_cat.h"
#include "raycast/chunk_scene.h"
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

}  // namespace

struct ChunkScene::PendingHit {
  size_t ray;
  double t;  // world t from Embree's f32 t
  uint32_t local;
  float u, v;
};

bool ChunkScene::Prepare(const Ray& ray, const TWindow* window, FrameRay& p) const {
  return PrepareFrameRay(ray, window, widened_, origin_, margin_, p);
}

ChunkScene::PendingHit ChunkScene::Pend(size_t ray, const FrameRay& p, float t_local,
                                        unsigned geom, unsigned prim, float u, float v) const {
  return {ray, p.shift + static_cast<double>(t_local) * p.t_scale, LocalFacet(geom, prim), u, v};
}

inline void ChunkScene::FacetVertices(uint32_t slot, const double* v[3]) const {
  if (slot >= chunk_.facet_count()) {
    const HaloFacet& h = halo_[slot - chunk_.facet_count()];
    for (int k = 0; k < 3; ++k) v[k] = h.xyz + 3 * k;
    return;
  }
  const uint32_t* f = chunk_.facets.data() + 3 * static_cast<uint64_t>(slot);
  for (int k = 0; k < 3; ++k) v[k] = chunk_.xyz.data() + 3 * static_cast<uint64_t>(f[k]);
}

void ChunkScene::FinishHits(const Ray* rays, const PendingHit* pending, size_t count,
                            Hit* hits) const {
  for (size_t i = 0; i < count; ++i) PrefetchFacet(pending[i].local);
  for (size_t i = 0; i < count; ++i) PrefetchVertices(pending[i].local);
  for (size_t i = 0; i < count; ++i) {
    const PendingHit& h = pending[i];
    FinishHit(rays[h.ray], h.t, h.local, h.u, h.v, hits[h.ray]);
  }
}

void ChunkScene::FinishHit(const Ray& ray, double t_embree, uint32_t slot, float u, float v,
                           Hit& hit) const {
  const double* vertex[3];
  FacetVertices(slot, vertex);
  const double *a = vertex[0], *b = vertex[1], *c = vertex[2];
  double e1[3], e2[3], n[3];
  Sub3(b, a, e1);
  Sub3(c, a, e2);
  Cross3(e1, e2, n);
  double t = t_embree, uu = u, vv = v;
  if (options_.refine_hits) {
    // Möller–Trumbore in f64 on the facet Embree found, from the f64 world origin.
    const double d[3] = {ray.dir[0], ray.dir[1], ray.dir[2]};
    double pv[3], tv[3], qv[3];
    Cross3(d, e2, pv);
    const double det = Dot3(e1, pv);
    const double scale = std::sqrt(Dot3(e1, e1) * Dot3(e2, e2) * Dot3(d, d));
    if (std::abs(det) > kRefineMinSine * scale) {
      const double inv = 1.0 / det;
      Sub3(ray.origin, a, tv);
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
  uu = std::clamp(uu, 0.0, 1.0);
  vv = std::clamp(vv, 0.0, 1.0);
  if (uu + vv > 1) {
    const double sum = uu + vv;
    uu /= sum;
    vv /= sum;
  }
  hit.t = t;
  hit.facet = slot < chunk_.facet_count() ? chunk_.global_ids[slot]
                                          : halo_[slot - chunk_.facet_count()].id;
  hit.u = static_cast<float>(uu);
  hit.v = static_cast<float>(vv);
  StoreUnitNormal(n, hit.normal);
  hit.hit = true;
}

absl::Status ChunkScene::Trace(const Ray* rays, const TWindow* windows, size_t n, Hit* hits,
                               uint8_t* occluded) const {
  if (n == 0) return absl::OkStatus();
  if (rays == nullptr || (hits == nullptr && occluded == nullptr)) {
    return absl::InvalidArgumentError("ChunkScene: null ray or result array");
  }
  if (absl::Status st = ValidateRays({rays, n}); !st.ok()) return st;
  if (windows != nullptr) {
    for (size_t i = 0; i < n; ++i) {
      if (std::isnan(windows[i].tnear) || std::isnan(windows[i].tfar)) {
        return absl::InvalidArgumentError(absl::StrCat("ray ", i, ": window bound is NaN"));
      }
    }
  }
  TraceChecked(rays, windows, n, hits, occluded);
  return absl::OkStatus();
}

void ChunkScene::TraceChecked(const Ray* rays, const TWindow* windows, size_t n, Hit* hits,
                              uint8_t* occluded) const {
  if (prim_count_ == 0) {
    for (size_t i = 0; i < n; ++i) {
      if (hits) SetMiss(hits[i]);
      if (occluded) occluded[i] = 0;
    }
  } else if (options_.mode == TraceMode::kPacket16) {
    TracePacket16(rays, windows, n, hits, occluded);
  } else {
    TraceSingle(rays, windows, n, hits, occluded);
  }
  if (slivers_ != nullptr) SliverPass(rays, windows, n, hits, occluded);
}

void ChunkScene::TraceSingle(const Ray* rays, const TWindow* windows, size_t n, Hit* hits,
                             uint8_t* occluded) const {
  RTCIntersectContext context;
  rtcInitIntersectContext(&context);
  PendingHit pending[kFinishBlock];
  size_t count = 0;
  for (size_t i = 0; i < n; ++i) {
    if (hits) SetMiss(hits[i]);
    if (occluded) occluded[i] = 0;
    FrameRay p;
    if (!Prepare(rays[i], windows ? windows + i : nullptr, p)) continue;
    RTCRayHit rh;
    RTCRay& r = rh.ray;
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
    if (occluded) {
      rtcOccluded1(scene_, &context, &r);
      occluded[i] = r.tfar == -kFloatInf ? 1 : 0;
      continue;
    }
    rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
    rh.hit.instID[0] = RTC_INVALID_GEOMETRY_ID;
    rtcIntersect1(scene_, &context, &rh);
    if (rh.hit.geomID == RTC_INVALID_GEOMETRY_ID) continue;
    pending[count++] = Pend(i, p, r.tfar, rh.hit.geomID, rh.hit.primID, rh.hit.u, rh.hit.v);
    if (count == kFinishBlock) {
      FinishHits(rays, pending, count, hits);
      count = 0;
    }
  }
  if (hits) FinishHits(rays, pending, count, hits);
}

void ChunkScene::TracePacket16(const Ray* rays, const TWindow* windows, size_t n, Hit* hits,
                               uint8_t* occluded) const {
  RTCIntersectContext context;
  rtcInitIntersectContext(&context);
  context.flags = RTC_INTERSECT_CONTEXT_FLAG_COHERENT;
  alignas(64) RTCRayHit16 rh;
  alignas(64) int valid[16];
  FrameRay prepared[16];
  size_t index[16];
  PendingHit pending[kFinishBlock];
  size_t count = 0;
  size_t next = 0;
  while (next < n) {
    // Fill a packet with up to 16 rays that reach the box; inactive lanes stay benign.
    int lanes = 0;
    while (next < n && lanes < 16) {
      const size_t i = next++;
      if (hits) SetMiss(hits[i]);
      if (occluded) occluded[i] = 0;
      if (Prepare(rays[i], windows ? windows + i : nullptr, prepared[lanes])) index[lanes++] = i;
    }
    if (lanes == 0) break;
    RTCRay16& r = rh.ray;
    for (int l = 0; l < 16; ++l) {
      const bool on = l < lanes;
      const FrameRay& p = prepared[on ? l : 0];
      valid[l] = on ? -1 : 0;
      r.org_x[l] = p.org[0];
      r.org_y[l] = p.org[1];
      r.org_z[l] = p.org[2];
      r.dir_x[l] = p.dir[0];
      r.dir_y[l] = p.dir[1];
      r.dir_z[l] = p.dir[2];
      r.tnear[l] = 0;
      r.tfar[l] = p.tfar;
      r.time[l] = 0;
      r.mask[l] = 0xFFFFFFFFu;
      r.id[l] = static_cast<unsigned>(l);
      r.flags[l] = 0;
      rh.hit.geomID[l] = RTC_INVALID_GEOMETRY_ID;
      rh.hit.instID[0][l] = RTC_INVALID_GEOMETRY_ID;
    }
    if (occluded) {
      rtcOccluded16(valid, scene_, &context, &r);
      for (int l = 0; l < lanes; ++l) occluded[index[l]] = r.tfar[l] == -kFloatInf ? 1 : 0;
      continue;
    }
    rtcIntersect16(valid, scene_, &context, &rh);
    if (count + 16 > kFinishBlock) {
      FinishHits(rays, pending, count, hits);
      count = 0;
    }
    for (int l = 0; l < lanes; ++l) {
      if (rh.hit.geomID[l] == RTC_INVALID_GEOMETRY_ID) continue;
      pending[count++] =
          Pend(index[l], prepared[l], r.tfar[l], rh.hit.geomID[l], rh.hit.primID[l], rh.hit.u[l],
               rh.hit.v[l]);
    }
  }
  if (hits) FinishHits(rays, pending, count, hits);
}

absl::Status ChunkScene::Intersect(const Ray* rays, size_t n, Hit* hits) const {
  return Trace(rays, nullptr, n, hits, nullptr);
}

absl::Status ChunkScene::Occluded(const Ray* rays, size_t n, uint8_t* occluded) const {
  return Trace(rays, nullptr, n, nullptr, occluded);
}

absl::Status ChunkScene::IntersectWindows(const Ray* rays, const TWindow* windows, size_t n,
                                          Hit* hits) const {
  if (n > 0 && windows == nullptr) return absl::InvalidArgumentError("ChunkScene: null windows");
  return Trace(rays, windows, n, hits, nullptr);
}

absl::Status ChunkScene::OccludedWindows(const Ray* rays, const TWindow* windows, size_t n,
                                         uint8_t* occluded) const {
  if (n > 0 && windows == nullptr) return absl::InvalidArgumentError("ChunkScene: null windows");
  return Trace(rays, windows, n, nullptr, occluded);
}

}  // namespace mortar::raycast
