// One ray batch on the gateway as the gRPC side holds it: what it asks (kind, rays, options,
// deadline), the handshake with the engine thread that answers it, and, once it has finished, its
// answer, read-only. The engine's working set for the job (routes, rounds, merges) is not here:
// it is the job's JobRounds (server/engine/job_rounds.h), which only the engine thread touches.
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
#include "raycast/crossings.h"
#include "server/engine/rank_messages.h"
#include "server/engine/ray_budget.h"

namespace mortar::server {

struct FacetWork;  // server/engine/facet_work.h

struct JobStats {
  uint64_t chunk_candidates = 0;
  uint64_t chunk_visits = 0;
  uint32_t rounds = 0;
  uint32_t ranks_used = 0;
};

// What a finished job found. The engine fills it and hands it over when the job finishes; after
// that it is read-only. Only the kind's arrays are sized.
struct JobResult {
  UnwrittenVector<Hit> hits;      // kIntersect: ray i's nearest hit, or a miss
  std::vector<uint8_t> occluded;  // kOccluded: 1 when something lies on ray i within tfar
  // kIntersectAll: Job::capacity() crossings a ray, nearest first, and how many ray i holds.
  std::vector<raycast::Crossing> crossings;
  std::vector<uint32_t> crossing_count;
  JobStats stats;
};

// Where a job's rays come from; the engine picks its rounds by it (MakeJobRounds).
enum class RaySource {
  kGiven,        // decoded from a call
  kMadeOnRank0,  // written by a RayMaker on the gateway's tracing threads (TraceCamera, FacetQuery)
  kMadeByOwners,  // FacetQuery at np > 1: each facet's owner makes its rays
                  // (server/engine/facet_work.h)
};

// What the answer needs besides the kind, fixed when the job is made.
struct JobOptions {
  uint32_t max_hits = 0;                // kIntersectAll: the hits reported a ray, at least 1
  uint32_t hit_fields = kAllHitFields;  // the HitBatch fields asked for (the encoder's)
  bool materials = false;               // the scene has materials (HitBatch.material)
};

class Job {
 public:
  // Writes rays [first, first + n) of a job made on the server to out[0, n), each one as the
  // same call would make it alone (valid rays, independent of the blocks asked for).
  using RayMaker = std::function<void(size_t first, size_t n, Ray* out)>;

  Job(uint64_t id, TraceKind kind, UnwrittenVector<Ray> rays, JobOptions options = {});
  // `count` rays that `make` writes when the engine prepares the job (MakeRays), in parallel on
  // its tracing threads rather than on the thread that submits it; unwritten until then.
  Job(uint64_t id, TraceKind kind, size_t count, RayMaker make, JobOptions options = {});
  // FacetQuery's Occluded job at np > 1: round 1 sends each rank the facets of `work` it owns,
  // which it makes the rays of and traces; the gateway makes (MakeRayAt) only the rays they
  // forward.
  Job(uint64_t id, size_t count, RayMaker make, std::shared_ptr<const FacetWork> work);
  Job(const Job&) = delete;
  Job& operator=(const Job&) = delete;

  uint64_t id() const { return id_; }
  TraceKind kind() const { return kind_; }
  RaySource ray_source() const { return source_; }
  const JobOptions& options() const { return options_; }
  // kIntersectAll: the crossings kept a ray, one more than reported, so that the answer can say
  // whether more lay beyond.
  uint32_t capacity() const { return options_.max_hits + 1; }
  std::span<const Ray> rays() const { return rays_; }
  size_t ray_count() const { return rays_.size(); }
  std::chrono::steady_clock::time_point start() const { return start_; }
  // kMadeByOwners: the facets and their owners.
  const FacetWork& owner_work() const { return *owner_work_; }

  // Engine, once, in its arena before anything reads rays(): runs the RayMaker, if any, over
  // blocks of rays in parallel (tbb::parallel_for), then lets it go.
  void MakeRays();
  // kMadeByOwners, instead of MakeRays: ray i alone, when the gateway needs it to forward it.
  const Ray& MakeRayAt(size_t i);

  // The rays of --max-inflight-rays this job holds, given back when it is destroyed (after its
  // answer is encoded, and after the engine is done with it).
  void HoldLease(std::unique_ptr<RayBudget::Lease> lease) { lease_ = std::move(lease); }

  // Set before Submit: past `deadline` the engine finishes the job as DEADLINE_EXCEEDED with
  // `reason` (the call's deadline, or the server's --request-timeout) and abandons it.
  void SetDeadline(std::chrono::steady_clock::time_point deadline, std::string reason);
  std::chrono::steady_clock::time_point deadline() const { return deadline_; }
  const std::string& deadline_reason() const { return deadline_reason_; }

  // The waiting side gives up (deadline, cancellation): the engine stops issuing rounds for it
  // and drops it once the ranks' answers already in flight are back.
  void Abandon() { abandoned_.store(true, std::memory_order_relaxed); }
  bool abandoned() const { return abandoned_.load(std::memory_order_relaxed); }

  // Engine side, once: the answer is final (`result` is kept only when `status` is OK). Runs the
  // OnFinish callbacks.
  void Finish(absl::Status status, JobResult result = {});
  // Waiting side: true when finished by `until` (then status() and result() are final).
  bool WaitUntil(std::chrono::steady_clock::time_point until);
  // Waiting side: runs `callback` once the job is finished, at once on this thread when it
  // already is, else on the thread that finishes it (the engine's: hand real work elsewhere).
  void OnFinish(std::function<void()> callback);
  bool finished() const;
  // After finished(): how it ended, and what it found.
  const absl::Status& status() const { return status_; }
  const JobResult& result() const { return result_; }

 private:
  const uint64_t id_;
  const TraceKind kind_;
  const RaySource source_;
  const JobOptions options_;
  UnwrittenVector<Ray> rays_;  // fixed once MakeRays has run
  RayMaker make_;
  const std::shared_ptr<const FacetWork> owner_work_;
  const std::chrono::steady_clock::time_point start_;
  std::chrono::steady_clock::time_point deadline_ = std::chrono::steady_clock::time_point::max();
  std::string deadline_reason_;
  std::unique_ptr<RayBudget::Lease> lease_;
  std::atomic<bool> abandoned_{false};
  mutable std::mutex mu_;
  std::condition_variable cv_;
  bool finished_ = false;
  absl::Status status_;
  JobResult result_;
  std::vector<std::function<void()>> on_finish_;
};

}  // namespace mortar::server
