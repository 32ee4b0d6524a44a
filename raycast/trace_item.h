// A ray's state as it travels between ranks (DESIGN.md §6 Serve), and the interface of what
// traces it on a rank. Rank 0 routes each ray through the chunk AABBs, sends it with the run of
// its route a rank holds (RouteHint) to that rank's ItemTracer, merges the answers with IsNearer
// and forwards the ray to the owner of its next chunk until its cursor is kRouteDone.
#pragma once

#include <cstdint>
#include <limits>
#include <span>
#include <type_traits>
#include <vector>

#include "absl/status/status.h"
#include "common/ray.h"
#include "raycast/chunk_router.h"
#include "raycast/crossings.h"

namespace mortar::raycast {

// A cursor past which no chunk on the route may hold a nearer hit (or, Occluded, the ray is
// occluded): the ray is done.
inline constexpr uint32_t kRouteDone = std::numeric_limits<uint32_t>::max();

// One ray's state between ranks (sent over MPI as bytes).
struct TraceItem {
  Ray ray;
  uint32_t ray_index = 0;     // caller's tag, carried through unchanged
  uint32_t cursor = 0;        // index into Route(ray) of the next chunk to trace
  double t_best = kInfinity;  // nearest hit so far (+inf or ray.tfar when none); Intersect only
  uint64_t facet_best = kNoFacet;  // its facet id (kNoFacet when none): the tie rule needs it
};

struct TraceResult {
  uint32_t ray_index = 0;
  // Index of the next route entry still to trace (owned by a chunk not resident here), or
  // kRouteDone when no chunk left on the route may hold a nearer hit (or, Occluded, when occluded).
  uint32_t cursor = kRouteDone;
  uint32_t visits = 0;  // chunks traced here for this ray
  // 1 when this rank found something: a hit nearer than the item's best (Intersect, then `hit`
  // holds it), or an occluder (Occluded).
  uint32_t found = 0;
  Hit hit;  // Intersect: the best hit found here when `found`, else a miss. Occluded: a miss.
};

// What a caller that already routed an item tells the tracer instead of routing it again:
// entries[first, first + count) of a flat array are the item's route from its cursor on, up to
// and including the first entry not resident here (or to the route's end).
struct RouteHint {
  uint32_t first = 0;
  uint32_t count = 0;
};

// Ray `ray_index` before any rank traced it: from the start of its route, no hit yet (t_best its
// tfar).
inline TraceItem FirstItem(const Ray& ray, uint32_t ray_index) {
  return TraceItem{ray, ray_index, 0, double(ray.tfar), kNoFacet};
}

static_assert(std::is_trivially_copyable_v<TraceItem>);
static_assert(std::is_trivially_copyable_v<RouteHint>);
static_assert(std::is_trivially_copyable_v<TraceResult>);

// A route entry may still hold a nearer hit (or one that wins the tie): entry.t_enter <= t_best.
inline bool MayHoldNearer(const RouteEntry& entry, double t_best) {
  return entry.t_enter <= t_best;
}

// What traces the items sent to one rank: LocalTracer over its resident chunks, or a test's fake.
// results.size() == items.size(); with hints, hints.size() == items.size() and every hint lies
// in `entries` (empty hints: the tracer routes each item itself). The rays were validated where
// they entered the server. An error fails the whole call: the server answers it to the client.
class ItemTracer {
 public:
  virtual ~ItemTracer() = default;
  virtual absl::Status Intersect(std::span<const TraceItem> items,
                                 std::span<const RouteHint> hints,
                                 std::span<const RouteEntry> entries,
                                 std::span<TraceResult> results) const = 0;
  virtual absl::Status Occluded(std::span<const TraceItem> items, std::span<const RouteHint> hints,
                                std::span<const RouteEntry> entries,
                                std::span<TraceResult> results) const = 0;

  // IntersectAll (crossings.h): each item's crossings in the run of its route from item.cursor
  // that is resident here, visiting a chunk only while it may hold one of the ray's `capacity`
  // nearest crossings (item.t_best: the caller's limit so far, CrossingLimit of what it holds).
  // results[i].found is how many crossings item i appended to `crossings` (items in order, each
  // one's in the tie rule's order); cursor and visits as Intersect's, `hit` unused. The default
  // (a test's fake) is Unimplemented.
  virtual absl::Status IntersectCrossings(std::span<const TraceItem> items,
                                          std::span<const RouteHint> hints,
                                          std::span<const RouteEntry> entries, uint32_t capacity,
                                          std::span<TraceResult> results,
                                          std::vector<Crossing>& crossings) const;

  // Whole rays, for a caller that holds every chunk (one rank): when TracesWholeRays(), each ray
  // is traced from cursor 0 to its route's end and its answer written in place, exactly as
  // Intersect / Occluded items starting at cursor 0 with t_best = tfar would end: the closest hit
  // (IntersectWholeRays) or whether anything is hit (OccludedWholeRays) of every ray, into every
  // element of `hits` or `occluded`, misses too (the server passes them unwritten). `visits` is
  // summed. Tracers that cannot (a test's fake) keep the defaults, and callers use items.
  virtual bool TracesWholeRays() const { return false; }
  virtual absl::Status IntersectWholeRays(std::span<const Ray> rays, std::span<Hit> hits,
                                          uint64_t* visits = nullptr) const;
  virtual absl::Status OccludedWholeRays(std::span<const Ray> rays, std::span<uint8_t> occluded,
                                         uint64_t* visits = nullptr) const;
};

}  // namespace mortar::raycast
