// One ray batch in flight on rank 0: its rays, their routes through the chunks, the best answer
// so far, and the handshake between the gRPC thread that waits for it and the engine thread.
#pragma once

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <span>
#include <string>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "common/hit_fields.h"
#include "common/ray.h"
#include "common/unwritten_vector.h"
#include "raycast/chunk_router.h"
#include "raycast/trace_item.h"
#include "server/rank_messages.h"
#include "server/ray_budget.h"

namespace mortar::server {

struct JobStats {
  uint64_t chunk_candidates = 0;
  uint64_t chunk_visits = 0;
  uint32_t rounds = 0;  // also the number of the round in progress
  uint32_t ranks_used = 0;
};

class Job {
 public:
  // Writes rays [first, first + n) of a job made on the server to out[0, n), each one as the
  // same call would make it alone (valid rays, independent of the blocks asked for).
  using RayMaker = std::function<void(size_t first, size_t n, Ray* out)>;

  Job(uint64_t id, TraceKind kind, UnwrittenVector<Ray> rays)
      : id_(id), kind_(kind), rays_(std::move(rays)), start_(std::chrono::steady_clock::now()) {}
  // `count` rays that `make` writes when the engine prepares the job (MakeRays), in parallel on
  // its tracing threads rather than on the thread that submits it; unwritten until then.
  Job(uint64_t id, TraceKind kind, size_t count, RayMaker make)
      : id_(id),
        kind_(kind),
        rays_(count),
        make_(std::move(make)),
        start_(std::chrono::steady_clock::now()) {}

  uint64_t id() const { return id_; }
  TraceKind kind() const { return kind_; }
  std::span<const Ray> rays() const { return rays_; }
  // Engine, once, in its arena before anything reads rays(): runs the RayMaker, if any, over
  // blocks of rays in parallel (tbb::parallel_for), then lets it go.
  void MakeRays();
  // Instead of MakeRays, for a job whose rays its owners make (owner_work): ray i alone, when
  // rank 0 needs it to forward it (the RayMaker makes any ray alone as in a block).
  const Ray& MakeRayAt(size_t i);
  std::chrono::steady_clock::time_point start() const { return start_; }

  // The rays of --max-inflight-rays this job holds, given back when it is destroyed (after its
  // answer is encoded); null for jobs the server makes itself.
  std::unique_ptr<RayBudget::Lease> lease;

  // Set before Submit: past `deadline` the engine finishes the job as DEADLINE_EXCEEDED with
  // `reason` (the call's deadline, or the server's --request-timeout) and abandons it.
  void SetDeadline(std::chrono::steady_clock::time_point deadline, std::string reason) {
    deadline_ = deadline;
    deadline_reason_ = std::move(reason);
  }
  std::chrono::steady_clock::time_point deadline() const { return deadline_; }
  const std::string& deadline_reason() const { return deadline_reason_; }

  // The waiting side gives up (deadline, cancellation): the engine stops issuing rounds for it
  // and drops it once the ranks' answers already in flight are back.
  void Abandon() { abandoned_.store(true, std::memory_order_relaxed); }
  bool abandoned() const { return abandoned_.load(std::memory_order_relaxed); }

  // Engine side, before Finish: frees what only the engine reads (routes, next round, route_at),
  // which would otherwise live on while the answer is encoded and written.
  void ReleaseRouting();
  // Engine side, once: the answer is final. Runs the OnFinish callbacks.
  void Finish(absl::Status status);
  // Waiting side: true when finished by `until` (then status() is final).
  bool WaitUntil(std::chrono::steady_clock::time_point until);
  // Waiting side: runs `callback` once the job is finished, at once on this thread when it
  // already is, else on the thread that finishes it (the engine's: hand real work elsewhere).
  void OnFinish(std::function<void()> callback);
  bool finished() const;
  const absl::Status& status() const { return status_; }

  // Owned by the engine thread until Finish(); read by the waiting side after it.
  std::vector<uint32_t> route_begin;                        // rays + 1 offsets into routes
  std::vector<raycast::RouteEntry> routes;                  // every ray's chunks in entry order
  // Intersect: the best hit so far. Unwritten for a job traced whole (its tracer writes each).
  UnwrittenVector<Hit> hits;
  bool materials = false;  // set before Submit: the scene has materials (HitBatch.material)
  uint32_t hit_fields = kAllHitFields;  // set before Submit: the HitBatch fields asked for
  std::vector<uint8_t> occluded;                            // Occluded: 1 once any chunk occludes
  // IntersectAll: set before Submit, the hits to report a ray; each ray keeps one more crossing
  // (capacity()), so that its answer can say whether more lay beyond.
  uint32_t max_hits = 0;
  uint32_t capacity() const { return max_hits + 1; }
  std::vector<raycast::Crossing> crossings;  // IntersectAll: capacity() per ray, its nearest
  std::vector<uint32_t> crossing_count;      // IntersectAll: how many of them ray i holds
  std::vector<std::vector<raycast::TraceItem>> next_round;  // per rank: the coming round's work
  // With more than one rank: each item's route from its cursor (LocalTracer's hints), per rank.
  std::vector<std::vector<raycast::RouteHint>> next_hints;
  std::vector<std::vector<raycast::RouteEntry>> next_entries;
  std::vector<uint8_t> rank_used;                           // per rank
  // Occluded jobs of FacetQuery at np > 1 (server/facet_work.h), set before Submit: round 1
  // sends each rank the facets whose chunks it owns, and that rank makes and traces their rays;
  // rank 0 makes and routes only the rays it forwards (route_at: their spans of `routes`).
  std::shared_ptr<const struct FacetWork> owner_work;
  std::vector<std::pair<uint32_t, uint32_t>> route_at;
  JobStats stats;
  uint64_t window_rays = 0;  // engine: the rays it holds of the routing window (Engine::Submit)
  int outstanding = 0;   // work messages of the current round not yet answered
  absl::Status failure;  // the first rank error seen; the job finishes with it

 private:
  const uint64_t id_;
  const TraceKind kind_;
  UnwrittenVector<Ray> rays_;  // fixed once MakeRays has run
  RayMaker make_;
  const std::chrono::steady_clock::time_point start_;
  std::chrono::steady_clock::time_point deadline_ = std::chrono::steady_clock::time_point::max();
  std::string deadline_reason_;
  std::atomic<bool> abandoned_{false};
  mutable std::mutex mu_;
  std::condition_variable cv_;
  bool finished_ = false;
  absl::Status status_;
  std::vector<std::function<void()>> on_finish_;
};

}  // namespace mortar::server
