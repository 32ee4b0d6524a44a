// Tracing a ChunkScene: each ray is clipped to the (widened) chunk box in f64, its origin moved
// to the clipped entry and rebased to the chunk frame before the one rounding to f32, and each
// Embree hit is mapped back to a global facet id and an f64 t.
#include <algorithm>
#include <bit>
#include <cfloat>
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

// 2^e as a double, for |e| < 1000 (exact, and cheaper than std::ldexp).
inline double Pow2(int e) { return std::bit_cast<double>(static_cast<uint64_t>(1023 + e) << 52); }

// floor(log2 |x|) of a non-zero finite float.
inline int FloatExponent(float x) {
  const int biased = static_cast<int>((std::bit_cast<uint32_t>(x) >> 23) & 0xff);
  return biased != 0 ? biased - 127 : std::ilogb(x);  // subnormals take the slow path
}

}  // namespace

// A ray as Embree sees it: f32 origin in the scene frame, direction scaled by a power of two
// (exact) so its largest component is in [1, 2), and the f64 terms that map t back.
struct ChunkScene::Prepared {
  float org[3];
  float dir[3];
  float tfar;
  double shift;    // world t of the traced origin
  double t_scale;  // world t per traced t
};

struct ChunkScene::PendingHit {
  size_t ray;
  double t;  // world t from Embree's f32 t
  uint32_t local;
  float u, v;
};

bool ChunkScene::Prepare(const Ray& ray, const TWindow* window, Prepared& p) const {
  const double d[3] = {ray.dir[0], ray.dir[1], ray.dir[2]};
  double lo = ray.tnear, hi = ray.tfar;
  if (window != nullptr) {
    // The window is soft: widen it by the margin, but the ray's own limits are hard.
    const double margin_t = margin_ / std::sqrt(Dot3(d, d));
    lo = std::max(lo, window->tnear - margin_t);
    hi = std::min(hi, window->tfar + margin_t);
  }
  const std::optional<TWindow> clip = SlabRay(ray.origin, d).Clip(widened_.data(), lo, hi);
  if (!clip) return false;
  const double s = clip->tnear;
  const float big = std::max({std::abs(ray.dir[0]), std::abs(ray.dir[1]), std::abs(ray.dir[2])});
  const int k = FloatExponent(big);
  const double down = Pow2(-k);
  for (int a = 0; a < 3; ++a) {
    p.org[a] = static_cast<float>((ray.origin[a] - origin_[a]) + s * d[a]);
    p.dir[a] = static_cast<float>(d[a] * down);
  }
  const double span = (clip->tfar - s) * Pow2(k);
  p.tfar = span > FLT_MAX ? kFloatInf : static_cast<float>(span);
  p.shift = s;
  p.t_scale = down;
  return true;
}

ChunkScene::PendingHit ChunkScene::Pend(size_t ray, const Prepared& p, float t_local, unsigned prim,
                                        float u, float v) const {
  const uint32_t local = prim_to_local_.empty() ? prim : prim_to_local_[prim];
  return {ray, p.shift + static_cast<double>(t_local) * p.t_scale, local, u, v};
}

void ChunkScene::FinishHits(const Ray* rays, const PendingHit* pending, size_t count,
                            Hit* hits) const {
  const uint32_t* facets = chunk_.facets.data();
  const double* xyz = chunk_.xyz.data();
  for (size_t i = 0; i < count; ++i) {
    __builtin_prefetch(facets + 3 * pending[i].local);
    __builtin_prefetch(chunk_.global_ids.data() + pending[i].local);
  }
  for (size_t i = 0; i < count; ++i) {
    const uint32_t* f = facets + 3 * pending[i].local;
    for (int k = 0; k < 3; ++k) __builtin_prefetch(xyz + 3 * f[k]);
  }
  for (size_t i = 0; i < count; ++i) Finish(rays[pending[i].ray], pending[i], hits[pending[i].ray]);
}

void ChunkScene::Finish(const Ray& ray, const PendingHit& pending, Hit& hit) const {
  const uint32_t* f = chunk_.facets.data() + 3 * static_cast<uint64_t>(pending.local);
  const double* a = chunk_.xyz.data() + 3 * static_cast<uint64_t>(f[0]);
  const double* b = chunk_.xyz.data() + 3 * static_cast<uint64_t>(f[1]);
  const double* c = chunk_.xyz.data() + 3 * static_cast<uint64_t>(f[2]);
  double e1[3], e2[3], n[3];
  Sub3(b, a, e1);
  Sub3(c, a, e2);
  Cross3(e1, e2, n);
  double t = pending.t, uu = pending.u, vv = pending.v;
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
  hit.facet = chunk_.global_ids[pending.local];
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
  return absl::OkStatus();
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
    Prepared p;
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
    pending[count++] = Pend(i, p, r.tfar, rh.hit.primID, rh.hit.u, rh.hit.v);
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
  Prepared prepared[16];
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
      const Prepared& p = prepared[on ? l : 0];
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
          Pend(index[l], prepared[l], r.tfar[l], rh.hit.primID[l], rh.hit.u[l], rh.hit.v[l]);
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
