#include "server/engine/ray_relay.h"

#include <tbb/parallel_for.h>

#include <algorithm>
#include <atomic>

#include "server/engine/job_rounds.h"

namespace mortar::server {
namespace {

using raycast::RouteEntry;
using raycast::TraceItem;
using raycast::TraceResult;

// Rays decided by one task: a block routes its continuing rays with one route array.
constexpr size_t kDecideBlock = 256;

}  // namespace

void RayRelay::Run(RelayWork& work) const {
  const size_t n = work.items.size();
  work.results.resize(n);
  work.status = work.header.kind == TraceKind::kOccluded
                    ? tracer_.Occluded(work.items, {}, {}, work.results)
                    : tracer_.Intersect(work.items, {}, {}, work.results);
  if (!work.status.ok()) return;
  work.next.assign(n, kRelayDone);
  work.answers.resize(n);
  std::atomic<bool> failed{false};
  tbb::parallel_for(size_t{0}, (n + kDecideBlock - 1) / kDecideBlock, [&](size_t b) {
    std::vector<RouteEntry> route;
    const size_t last = std::min(n, (b + 1) * kDecideBlock);
    for (size_t i = b * kDecideBlock; i < last; ++i) {
      if (!Decide(work, i, route).ok()) failed.store(true);
    }
  });
  if (failed.load()) work.status = Invariant("a rank answered for a ray it was not sent");
}

absl::Status RayRelay::Decide(RelayWork& work, size_t i, std::vector<RouteEntry>& route) const {
  const TraceResult& r = work.results[i];
  TraceItem& item = work.items[i];
  TravelState& state = work.states[i];
  if (r.ray_index != item.ray_index) return Invariant("stranger");
  state.visits += r.visits;
  state.hops = static_cast<uint8_t>(std::min(255, state.hops + 1));
  state.ranks |= uint64_t{1} << (rank_ % 64);
  const bool occluded = work.header.kind == TraceKind::kOccluded;
  if (!occluded && r.found) SetBest(r.hit, item, state);
  if (r.cursor == raycast::kRouteDone || (occluded && r.found)) {
    TraceResult& answer = work.answers[i];
    answer = TraceResult{item.ray_index, raycast::kRouteDone, state.visits, 0, Hit{}};
    if (occluded) {
      answer.found = r.found;
    } else {
      answer.hit = BestHit(item, state);
      answer.found = answer.hit.hit ? 1 : 0;
    }
    return absl::OkStatus();
  }
  router_.Route(item.ray, route);
  if (r.cursor >= route.size()) return Invariant("a cursor past the route");
  item.cursor = r.cursor;
  work.next[i] = owners_[route[r.cursor].chunk];
  return absl::OkStatus();
}

}  // namespace mortar::server
