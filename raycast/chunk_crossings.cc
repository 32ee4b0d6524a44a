// IntersectAll within one ChunkScene: Embree's traversal with a context filter that rejects
// every hit (so that traversal goes on past it) after keeping it in the ray's list of nearest
// crossings (crossings.h). Once that list is full the filter accepts the hit and moves the ray's
// tfar to the list's last entry, so Embree culls everything beyond it. The kept hits are then
// finished as Intersect's (global id, f64 t and normal), merged into the caller's list, and the
// f64 slivers' crossings join them.
#include <algorithm>
#include <cmath>
#include <vector>

#include "common/check.h"
#include "raycast/chunk_scene.h"

namespace mortar::raycast {
namespace {

// A hit as the filter keeps it: its crossing (Embree's t in world units, the facet id and
// whether it lies on an edge), what FinishHit needs, and its traced t.
struct Candidate {
  Crossing c;
  uint32_t slot = 0;
  float u = 0, v = 0;
  float ng[3] = {0, 0, 0};
  float t_local = 0;
};
const Crossing& CrossingOf(const Candidate& e) { return e.c; }
Crossing& CrossingOf(Candidate& e) { return e.c; }

}  // namespace

struct ChunkScene::CrossingFilter {
  RTCIntersectContext rtc;  // first: Embree hands the filter this pointer
  const ChunkScene* scene;
  const FrameRay* p;
  float tol;
  uint32_t capacity;
  uint32_t count;
  Candidate* list;

  static void Filter(const RTCFilterFunctionNArguments* args) {
    MORTAR_DCHECK(args->N == 1);
    const auto& f = *reinterpret_cast<const CrossingFilter*>(args->context);
    auto& self = const_cast<CrossingFilter&>(f);
    RTCRayN* ray = args->ray;
    RTCHitN* hit = args->hit;
    const float t_local = RTCRayN_tfar(ray, 1, 0);
    const float ng[3] = {RTCHitN_Ng_x(hit, 1, 0), RTCHitN_Ng_y(hit, 1, 0), RTCHitN_Ng_z(hit, 1, 0)};
    const PendingHit pending =
        f.scene->MakePending(0, *f.p, t_local, RTCHitN_geomID(hit, 1, 0), RTCHitN_primID(hit, 1, 0),
                             RTCHitN_u(hit, 1, 0), RTCHitN_v(hit, 1, 0), ng);
    Candidate e;
    e.c.hit.t = pending.t;
    e.c.hit.facet = f.scene->ids_[pending.slot];
    e.c.hit.hit = true;
    e.c.tol = f.tol;
    e.c.edge = OnFacetEdge(pending.u, pending.v) ? 1 : 0;
    e.slot = pending.slot;
    e.u = pending.u;
    e.v = pending.v;
    std::copy(pending.ng, pending.ng + 3, e.ng);
    e.t_local = t_local;
    AddCrossing(self.list, self.count, self.capacity, e);
    if (self.count == self.capacity) {
      // Full: accept, with tfar at the last entry, so that nothing farther is visited.
      RTCRayN_tfar(ray, 1, 0) = self.list[self.count - 1].t_local;
    } else {
      args->valid[0] = 0;  // reject, so that traversal goes on
    }
  }
};

void ChunkScene::IntersectCrossings(const Ray& ray, const TWindow* window, uint32_t capacity,
                                    Crossing* list, uint32_t& count) const {
  MORTAR_DCHECK(count <= capacity);
  DebugCheck(&ray, window, 1);
  if (ids_.size() == 0 || capacity == 0) return;
  FrameRay p;
  if (!Prepare(ray, window, p)) return;
  // The window ends at the caller's list limit (it merges into that list): farther crossings
  // would fall off it.
  const double limit = CrossingLimit(list, count, capacity, kInfinity);
  if (limit < kInfinity) {
    const double local = (limit - p.shift) / p.t_scale;
    if (local < 0) return;
    // One f32 ulp beyond, so that a hit exactly at the limit still reaches the tie rule.
    p.tfar = std::min(p.tfar, std::nextafter(static_cast<float>(local), kInfinityF));
  }
  thread_local std::vector<Candidate> candidates;
  if (candidates.size() < capacity) candidates.resize(capacity);
  CrossingFilter filter;
  rtcInitIntersectContext(&filter.rtc);
  filter.rtc.filter = &CrossingFilter::Filter;
  filter.scene = this;
  filter.p = &p;
  filter.tol = CrossingTolerance(reach_, ray.dir);
  filter.capacity = capacity;
  filter.count = 0;
  filter.list = candidates.data();
  RTCRayHit rh;
  rh.ray.org_x = p.org[0];
  rh.ray.org_y = p.org[1];
  rh.ray.org_z = p.org[2];
  rh.ray.dir_x = p.dir[0];
  rh.ray.dir_y = p.dir[1];
  rh.ray.dir_z = p.dir[2];
  rh.ray.tnear = 0;
  rh.ray.tfar = p.tfar;
  rh.ray.time = 0;
  rh.ray.mask = 0xFFFFFFFFu;
  rh.ray.id = 0;
  rh.ray.flags = 0;
  rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
  rh.hit.instID[0] = RTC_INVALID_GEOMETRY_ID;
  rtcIntersect1(scene_, &filter.rtc, &rh);
  for (uint32_t k = 0; k < filter.count; ++k) {
    const Candidate& e = candidates[k];
    Crossing c = e.c;
    FinishHit(ray, e.c.hit.t, e.slot, e.u, e.v, e.ng, c.hit);
    c.edge = OnFacetEdge(c.hit.u, c.hit.v) ? 1 : 0;
    AddCrossing(list, count, capacity, c);
  }
  if (slivers_ == nullptr) return;
  // The f64 slivers within the same clipped window, as IntersectSlivers tests them.
  const double hi = std::isinf(p.tfar) ? kInfinity : p.shift + double{p.tfar} * p.t_scale;
  thread_local std::vector<Crossing> slivers;
  if (slivers.size() < capacity) slivers.resize(capacity);
  const uint32_t found = slivers_->IntersectAll(ray, p.shift, hi, capacity, slivers.data());
  for (uint32_t k = 0; k < found; ++k) {
    Crossing c = slivers[k];
    const auto slot = static_cast<uint32_t>(c.hit.facet);
    c.hit.facet = ids_[slot];
    if (!materials_.empty()) c.hit.material = materials_[slot];
    c.tol = std::max(c.tol, filter.tol);
    AddCrossing(list, count, capacity, c);
  }
}

}  // namespace mortar::raycast
