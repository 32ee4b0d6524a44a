// Every ray of a job routed through the chunk boxes (ChunkRouter::RouteAll) in parallel blocks,
// for the routed rounds and for the rays that go from owner to owner alike, so that the two
// cannot route differently.
#pragma once

#include <cstdint>
#include <span>
#include <vector>

#include "server/engine/job_rounds.h"

namespace mortar::server {

// Ray i's chunks in entry order are entries[begin[i], begin[i + 1]); both arrays come from the
// context's shelf.
struct RayRoutes {
  std::vector<uint32_t> begin;
  std::vector<raycast::RouteEntry> entries;
};
RayRoutes RouteRays(std::span<const Ray> rays, const RoundContext& context);

// The end of the run of route[begin, end) that `owner` traces (owners[c]: chunk c's rank): up to
// and including the first entry it does not hold (so that it knows where the ray goes next), or
// `end`.
inline uint32_t OwnerRunEnd(std::span<const raycast::RouteEntry> route, uint32_t begin,
                            uint32_t end, int owner, const std::vector<int>& owners) {
  for (uint32_t k = begin; k < end; ++k) {
    if (owners[route[k].chunk] != owner) return k + 1;
  }
  return end;
}

}  // namespace mortar::server
