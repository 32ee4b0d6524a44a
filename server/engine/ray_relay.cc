#include "server/engine/ray_relay.h"

#include <tbb/parallel_for.h>

#include <algorithm>
#include <atomic>

#include "server/engine/job_rounds.h"
#include "server/engine/route_rays.h"

namespace mortar::server {
namespace {

using raycast::RouteEntry;
using raycast::RouteHint;
using raycast::TraceItem;
using raycast::TraceResult;

// Rays routed or decided by one task.
constexpr size_t kBlock = 256;

}  // namespace

void RayRelay::Run(RelayWork& work) const {
  const size_t n = work.items.size();
  // A first hop from a gateway on this host comes with its runs; others are routed here.
  if (!work.header.with_runs) {
    work.status = RouteRuns(work);
    if (!work.status.ok()) return;
  }
  work.results.resize(n);
  work.status = work.header.kind == TraceKind::kOccluded
                    ? tracer_.Occluded(work.items, work.hints, work.entries, work.results)
                    : tracer_.Intersect(work.items, work.hints, work.entries, work.results);
  if (!work.status.ok()) return;
  work.next.assign(n, kRelayDone);
  work.answers.resize(n);
  std::atomic<bool> failed{false};
  tbb::parallel_for(size_t{0}, (n + kBlock - 1) / kBlock, [&](size_t b) {
    const size_t last = std::min(n, (b + 1) * kBlock);
    for (size_t i = b * kBlock; i < last; ++i) {
      if (!Decide(work, i)) failed.store(true);
    }
  });
  if (failed.load()) work.status = Invariant("a rank answered for a ray it was not sent");
}

absl::Status RayRelay::RouteRuns(RelayWork& work) const {
  const size_t n = work.items.size(), blocks = (n + kBlock - 1) / kBlock;
  work.hints.resize(n);
  std::vector<std::vector<RouteEntry>> runs(blocks);
  std::atomic<bool> past_the_end{false};
  tbb::parallel_for(size_t{0}, blocks, [&](size_t b) {
    // The block's rays routed together (ChunkRouter::RouteAll: the same entries as one by one).
    const size_t begin = b * kBlock, last = std::min(n, begin + kBlock);
    Ray rays[kBlock];
    uint32_t ends[kBlock];
    for (size_t i = begin; i < last; ++i) rays[i - begin] = work.items[i].ray;
    std::vector<RouteEntry> routes;
    router_.RouteAll(std::span<const Ray>(rays, last - begin), routes, ends);
    for (size_t i = begin; i < last; ++i) {
      const TraceItem& item = work.items[i];
      const size_t start = i == begin ? 0 : ends[i - begin - 1], end = ends[i - begin];
      if (item.cursor >= end - start) {
        past_the_end.store(true);
        work.hints[i] = RouteHint{static_cast<uint32_t>(runs[b].size()), 0};
        continue;
      }
      const uint32_t from = static_cast<uint32_t>(start + item.cursor);
      const uint32_t to = OwnerRunEnd(routes, from, static_cast<uint32_t>(end), rank_, owners_);
      work.hints[i] = RouteHint{static_cast<uint32_t>(runs[b].size()), to - from};
      runs[b].insert(runs[b].end(), routes.begin() + from, routes.begin() + to);
    }
  });
  if (past_the_end.load()) return Invariant("a ray sent on with a cursor past its route");
  size_t total = 0;
  for (const auto& run : runs) total += run.size();
  work.entries.clear();
  work.entries.reserve(total);
  for (size_t b = 0; b < blocks; ++b) {
    const uint32_t offset = static_cast<uint32_t>(work.entries.size());
    const size_t last = std::min(n, (b + 1) * kBlock);
    for (size_t i = b * kBlock; i < last; ++i) work.hints[i].first += offset;
    work.entries.insert(work.entries.end(), runs[b].begin(), runs[b].end());
  }
  return absl::OkStatus();
}

bool RayRelay::Decide(RelayWork& work, size_t i) const {
  const TraceResult& r = work.results[i];
  TraceItem& item = work.items[i];
  TravelState& state = work.states[i];
  if (r.ray_index != item.ray_index) return false;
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
    return true;
  }
  // The tracer stopped at the first chunk held elsewhere: the last entry of the ray's run here.
  const raycast::RouteHint& hint = work.hints[i];
  if (r.cursor < item.cursor || r.cursor - item.cursor >= hint.count) return false;
  work.next[i] = owners_[work.entries[hint.first + (r.cursor - item.cursor)].chunk];
  item.cursor = r.cursor;
  return true;
}

}  // namespace mortar::server
