// IntersectAll over the resident chunks: each item walks its route from its cursor, merging
// every chunk's crossings into one list, and stops at the first chunk that cannot hold one of
// the nearest `capacity` (MayHoldNearer against the list's limit) or is not resident here.
#include <tbb/parallel_for.h>

#include <algorithm>
#include <vector>

#include "common/check.h"
#include "raycast/local_tracer.h"

namespace mortar::raycast {
namespace {

constexpr size_t kCrossingBlock = 256;  // items one task walks

}  // namespace

absl::Status LocalTracer::IntersectCrossings(std::span<const TraceItem> items,
                                             std::span<const RouteHint> hints,
                                             std::span<const RouteEntry> entries, uint32_t capacity,
                                             std::span<TraceResult> results,
                                             std::vector<Crossing>& crossings) const {
  MORTAR_CHECK(items.size() == results.size());
  MORTAR_CHECK(hints.empty() || hints.size() == items.size());
  DebugCheck(items, Routed{hints, entries});
  const size_t blocks = (items.size() + kCrossingBlock - 1) / kCrossingBlock;
  std::vector<std::vector<Crossing>> found(blocks);
  tbb::parallel_for(size_t{0}, blocks, [&](size_t b) {
    std::vector<RouteEntry> route;
    std::vector<Crossing> list(capacity);
    const size_t first = b * kCrossingBlock, last = std::min(items.size(), first + kCrossingBlock);
    for (size_t i = first; i < last; ++i) {
      const TraceItem& item = items[i];
      std::span<const RouteEntry> path;
      size_t k = 0, base = 0;  // path[k] is route entry base + k
      if (hints.empty()) {
        router_.Route(item.ray, route);
        path = route;
        k = item.cursor;
      } else {
        path = entries.subspan(hints[i].first, hints[i].count);
        base = item.cursor;
      }
      uint32_t count = 0, visits = 0;
      double limit = item.t_best;
      TraceResult& r = results[i];
      r = TraceResult{};
      r.ray_index = item.ray_index;
      r.cursor = kRouteDone;
      for (; k < path.size(); ++k) {
        const RouteEntry& e = path[k];
        if (!MayHoldNearer(e, limit)) break;
        const ChunkScene* scene = scenes_[e.chunk];
        if (scene == nullptr) {
          r.cursor = static_cast<uint32_t>(base + k);
          break;
        }
        const TWindow window{e.t_enter, std::min(e.t_exit, limit)};
        scene->IntersectCrossings(item.ray, &window, capacity, list.data(), count);
        ++visits;
        limit = std::min(limit, CrossingLimit(list.data(), count, capacity, kInfinity));
      }
      r.visits = visits;
      r.found = count;
      found[b].insert(found[b].end(), list.begin(), list.begin() + count);
    }
  });
  for (const std::vector<Crossing>& f : found)
    crossings.insert(crossings.end(), f.begin(), f.end());
  return absl::OkStatus();
}

}  // namespace mortar::raycast
