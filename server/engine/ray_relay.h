// An owner's part of the rays that go from owner to owner (docs/design.md, Serving: rounds): it
// traces the rays another rank passed it (or its own gateway's first hop) from each one's cursor
// through its resident chunks, keeps each ray's best hit by the tracer's rule (the tracer reports
// only a hit nearer than the ray's best, by IsNearer), and decides where each goes: on to the
// owner of the next chunk of its route that may still hold a nearer hit, or, done, back to its
// gateway as an answer. Each ray is routed here once (bit for bit the gateway's route), and the
// run of the route it traces here goes to the tracer as its hint, which then routes nothing.
#pragma once

#include <cstdint>
#include <vector>

#include "absl/status/status.h"
#include "raycast/chunk_router.h"
#include "raycast/trace_item.h"
#include "server/engine/travel_messages.h"

namespace mortar::server {

inline constexpr int32_t kRelayDone = -1;

// One message's rays (or one gateway's first hop to itself) and, once run, where each goes.
struct RelayWork {
  TravelHeader header;  // whose rays: origin, job, kind
  std::vector<raycast::TraceItem> items;
  std::vector<TravelState> states;
  // Filled by RayRelay::Run.
  absl::Status status;
  std::vector<int32_t> next;                  // per item: the rank it goes to, or kRelayDone
  std::vector<raycast::TraceResult> answers;  // per item (when done): its answer
  std::vector<raycast::TraceResult> results;  // the tracer's, kept for the shelf
  std::vector<raycast::RouteHint> hints;      // each ray's run here, into `entries`
  std::vector<raycast::RouteEntry> entries;
};

class RayRelay {
 public:
  // All must outlive the relay; owners[c] is chunk c's rank.
  RayRelay(int rank, const raycast::ItemTracer& tracer, const raycast::ChunkRouter& router,
           const std::vector<int>& owners)
      : rank_(rank), tracer_(tracer), router_(router), owners_(owners) {}

  // In the arena: traces, merges and decides, as above. A tracer's error, or a result for a ray
  // it was not given, goes to work.status (every ray of the work then fails with it).
  void Run(RelayWork& work) const;

 private:
  // Every ray's run of its route here, from its cursor up to and including the first chunk held
  // elsewhere: work.hints and work.entries.
  absl::Status RouteRuns(RelayWork& work) const;
  // Ray i after its trace here: its state merged, then its next rank or its answer; false when
  // the tracer's result does not fit the ray (another ray's, or a cursor outside its run here).
  bool Decide(RelayWork& work, size_t i) const;

  const int rank_;
  const raycast::ItemTracer& tracer_;
  const raycast::ChunkRouter& router_;
  const std::vector<int>& owners_;
};

}  // namespace mortar::server
