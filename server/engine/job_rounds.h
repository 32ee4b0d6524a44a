// The engine's working set for one job on the gateway: its routes, the round being laid out, the
// answer being merged. The engine thread owns it from the job's admission to its completion (an
// arena task prepares it in between), so that nothing else reads or writes it; the gRPC side sees
// only the Job, and the answer once the job has finished. One kind of rounds per mode, chosen by
// MakeJobRounds:
//   - WholeRays (whole_rounds.h): one rank whose tracer takes whole rays, Intersect or Occluded:
//     one task traces every ray to the end of its route and writes the answers in place.
//   - OneRankRounds (routed_rounds.h): one rank, a tracer that takes items (IntersectAll, a test's
//     fake): one round, the tracer routing each ray itself.
//   - RoutedRounds (routed_rounds.h): several ranks: the gateway routes every ray, sends each owner
//   its
//     run of chunks, merges the answers and sends the rays that may still find a nearer hit on to
//     the next owner, round after round.
//   - ForwardedRays (forwarded_rays.h): several ranks, Intersect and Occluded: the gateway sends
//     each ray to the owner of its first chunk; owners pass it on and answer the gateway.
//   - OwnerFacetRounds (facet_rounds.h): FacetQuery at np > 1: round 1 sends each rank the facets
//     it owns, which makes and traces their rays; the gateway routes only the rays they pass on.
#pragma once

#include <atomic>
#include <chrono>
#include <cstdint>
#include <memory>
#include <span>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/string_view.h"
#include "raycast/chunk_router.h"
#include "raycast/trace_item.h"
#include "server/engine/buffer_shelf.h"
#include "server/engine/facet_work.h"
#include "server/engine/job.h"
#include "server/engine/rank_messages.h"
#include "server/engine/travel_messages.h"

namespace mortar::server {

// The shelf of the engine's large arrays (server/engine/buffer_shelf.h).
using WorkShelf = BufferShelf<char, uint32_t, raycast::TraceItem, raycast::RouteHint,
                              raycast::RouteEntry, raycast::TraceResult, raycast::Crossing>;

// One rank's part of a round: the items it traces, and with several ranks each item's route from
// its cursor (hints[i] into entries; both empty at one rank, whose tracer routes each item).
struct RoundWork {
  std::vector<raycast::TraceItem> items;
  std::vector<raycast::RouteHint> hints;
  std::vector<raycast::RouteEntry> entries;

  // Empty arrays from the shelf with room for `items` and `entries`, or its roomiest for a round
  // whose size is not known yet; and back to it.
  static RoundWork Take(WorkShelf& shelf, size_t items, size_t entries);
  static RoundWork TakeRoomiest(WorkShelf& shelf);
  void GiveBack(WorkShelf& shelf);
};

// One rank's answer to a round.
struct RoundAnswer {
  absl::Status status{};  // the rank's error: the job fails with it
  std::span<const raycast::TraceResult> results{};
  std::span<const raycast::Crossing> crossings{};  // kIntersectAll: results[i].found each, in order
  uint64_t extra_visits = 0;  // chunks traced for rays without a result (facet work, whole rays)
};

// Answers of rays that went from owner to owner (forwarded_rays.h), from one owner: from a
// kTagArrival message or from this rank.
struct Arrival {
  absl::Status status{};  // the owner's error: the job fails with it
  std::span<const raycast::TraceResult> answers{};
  uint64_t settled = 0;  // the rays of the job these answers (or the error) end
  uint32_t max_hops = 0;
  uint64_t ranks = 0;
};

// Where the rounds' work goes: the engine sends it to this rank's arena or to another rank.
class RoundSink {
 public:
  virtual ~RoundSink() = default;
  // Rays that go from owner to owner, their first hop: to `rank`'s relay (ray_relay.h). `work`'s
  // hints and entries give each ray's run on that rank when the gateway sends them (a rank on
  // its own host), else they are empty and the relay routes the rays.
  virtual absl::Status Travel(int rank, const TravelHeader& header, RoundWork work) = 0;
  virtual absl::Status TraceItems(int rank, const WorkHeader& header, RoundWork work) = 0;
  virtual absl::Status TraceFacets(int rank, uint64_t job, uint32_t round, const FacetWork& work,
                                   std::vector<FacetWorkItem> facets) = 0;
  // This rank's arena: every ray traced whole, its answer written to hits[i] (kIntersect) or
  // occluded[i] (kOccluded), which must live until the answer is back.
  virtual void TraceWhole(uint64_t job, uint32_t round, TraceKind kind, std::span<const Ray> rays,
                          std::span<Hit> hits, std::span<uint8_t> occluded) = 0;
};

// The room a job's route array starts with, from the entries a ray has had lately: the arrays then
// seldom grow by push_back. Any thread.
class RouteSizer {
 public:
  size_t Reserve(size_t rays) const;
  void Note(size_t rays, size_t entries);

 private:
  std::atomic<uint64_t> entries_per_ray_16_{32};  // a running mean, in sixteenths
};

// What every job's rounds share: the engine's fixed parts.
struct RoundContext {
  int rank = 0;
  int ranks = 1;
  const raycast::ChunkRouter* router = nullptr;
  const std::vector<int>* owners = nullptr;  // chunk c's rank
  bool tracer_takes_whole_rays = false;      // ItemTracer::TracesWholeRays
  RouteSizer* route_sizer = nullptr;
  WorkShelf* shelf = nullptr;
  // Rank r is on this rank's host (1) or not (0): a first hop there carries its run of the
  // route, as bytes cost less than routing again there; across hosts it is routed again.
  const std::vector<uint8_t>* same_host = nullptr;
};

class JobRounds {
 public:
  JobRounds(std::shared_ptr<Job> job, int ranks);
  virtual ~JobRounds() = default;
  JobRounds(const JobRounds&) = delete;
  JobRounds& operator=(const JobRounds&) = delete;

  Job& job() const { return *job_; }

  // Whether the job's rays count against the routing window (RoutingWindow): all but those traced
  // whole, which route nothing on the gateway.
  virtual bool routed() const { return true; }
  // In the arena, before round 1 (nothing for a job that has given up): makes the rays unless
  // their owners do, sizes the answer and lays out round 1.
  virtual void Prepare() = 0;
  // Engine thread: hands each rank its part of the coming round (stats().rounds is its number),
  // counting each with Sent.
  virtual absl::Status SendRound(RoundSink& sink) = 0;
  // Engine thread: merges one rank's answer to the current round into the answer and the coming
  // round. An answer that does not fit what was sent fails the job.
  virtual void Merge(const RoundAnswer& answer) = 0;
  // The rays of the coming round so far (0 once the round is answered: the job is done).
  virtual uint64_t rays_going_on() const = 0;
  // Engine thread, rays that go from owner to owner: one owner's answers (outstanding then goes
  // down by arrival.settled). Other kinds of rounds get none: the job fails.
  virtual void Arrive(const Arrival& arrival);

  // Engine thread, once, when the job is complete: the working arrays go back to the shelf, and
  // what the job found is moved out.
  JobResult TakeResult();

  // Whether the caller gave up (abandoned) or its deadline passed by `now` (then failure() is
  // DEADLINE_EXCEEDED), so that nothing more is done for the job.
  bool GivenUp(std::chrono::steady_clock::time_point now = std::chrono::steady_clock::now());
  // The first error of the job's rounds (a rank's, an answer that does not fit); kept.
  void Fail(absl::Status status);
  const absl::Status& failure() const { return failure_; }
  // What the job finishes with now: its failure, CANCELLED if abandoned, else OK.
  absl::Status FinalStatus() const;

  JobStats& stats() { return result_.stats; }
  // Work messages and tasks of the current round not yet answered.
  int outstanding = 0;
  // The rays the job holds of the routing window (RoutingWindow).
  uint64_t window_rays = 0;

 protected:
  // Counts one message or task of the current round, to `rank`.
  void Sent(int rank);
  // The ranks (bit r % 64: rank r) that traced rays of the job, for ranks_used.
  void TracedOn(uint64_t ranks);
  // TakeResult's first step: the mode's working arrays go back to the shelf.
  virtual void ReleaseWork() {}

  JobResult result_;

 private:
  const std::shared_ptr<Job> job_;
  std::vector<uint8_t> rank_used_;  // per rank
  absl::Status failure_;
};

// The rounds of `job` in the mode its kind, its rays' source, the ranks and the tracer call for.
std::unique_ptr<JobRounds> MakeJobRounds(std::shared_ptr<Job> job, const RoundContext& context);

// An internal error of the serving loop (a message that does not fit, an answer for a ray that was
// never sent): the job fails with it, or the loop stops.
absl::Status Invariant(absl::string_view what);

}  // namespace mortar::server
