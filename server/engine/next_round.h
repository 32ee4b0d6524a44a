// The coming round of a job as the gateway lays it out: for each rank, the items it will trace,
// each with the run of its route that rank holds (RouteHint into the rank's entries), so that the
// owner need not route it again.
#pragma once

#include <cstdint>
#include <span>
#include <vector>

#include "absl/status/status.h"
#include "raycast/chunk_router.h"
#include "raycast/trace_item.h"
#include "server/engine/job_rounds.h"
#include "server/engine/route_rays.h"

namespace mortar::server {

class NextRound {
 public:
  NextRound(int ranks, const std::vector<int>& owners, WorkShelf& shelf);

  // route_rays.h's OwnerRunEnd over this round's owners.
  uint32_t OwnerRunEnd(std::span<const raycast::RouteEntry> route, uint32_t begin, uint32_t end,
                       int owner) const {
    return server::OwnerRunEnd(route, begin, end, owner, owners_);
  }
  int OwnerOf(const raycast::RouteEntry& entry) const { return owners_[entry.chunk]; }

  // Room for exactly `items` items and `entries` entries for `rank` (the first round, counted
  // before it is filled: push_back's growth would hold up to twice the items).
  void Reserve(int rank, size_t items, size_t entries);
  // Queues `item` for the owner of route[0], the entry at the item's cursor, with its run of
  // `route` (the ray's route from its cursor on).
  void Queue(const raycast::TraceItem& item, std::span<const raycast::RouteEntry> route) {
    const int owner = OwnerOf(route[0]);
    const uint32_t run = OwnerRunEnd(route, 0, static_cast<uint32_t>(route.size()), owner);
    RoundWork& work = work_[owner];
    if (work.items.capacity() == 0) work = RoundWork::TakeRoomiest(shelf_);  // room a round left
    work.hints.push_back(raycast::RouteHint{static_cast<uint32_t>(work.entries.size()), run});
    work.entries.insert(work.entries.end(), route.begin(), route.begin() + run);
    work.items.push_back(item);
    ++rays_;
  }
  // Items queued for `rank` so far, and in all.
  size_t items(int rank) const { return work_[rank].items.size(); }
  size_t entries(int rank) const { return work_[rank].entries.size(); }
  uint64_t rays() const { return rays_; }

  // Hands each rank its items (header: all but the count and entries, which are each rank's);
  // `sent` counts each one.
  template <typename Sent>
  absl::Status Send(WorkHeader header, RoundSink& sink, Sent sent) {
    for (int r = 0; r < static_cast<int>(work_.size()); ++r) {
      if (work_[r].items.empty()) continue;
      sent(r);
      header.count = work_[r].items.size();
      header.entries = work_[r].entries.size();
      RoundWork work = std::move(work_[r]);
      work_[r] = RoundWork{};
      if (absl::Status st = sink.TraceItems(r, header, std::move(work)); !st.ok()) return st;
    }
    rays_ = 0;
    return absl::OkStatus();
  }
  // The arrays still held go back to the shelf.
  void Release();

 private:
  const std::vector<int>& owners_;
  WorkShelf& shelf_;
  std::vector<RoundWork> work_;  // per rank
  uint64_t rays_ = 0;
};

}  // namespace mortar::server
