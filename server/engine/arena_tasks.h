// What this rank's tracing threads (a TBB arena) do for the engine thread, and what they hand
// back to it: jobs prepared for their first round (the gateway), and the answers of trace tasks.
// Every task ends by queueing its outcome and waking the engine thread, which takes them all
// at once (TakeDone).
#pragma once

#include <tbb/task_arena.h>

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <memory>
#include <mutex>
#include <span>
#include <vector>

#include "absl/status/status.h"
#include "raycast/trace_item.h"
#include "server/engine/facet_work.h"
#include "server/engine/job_rounds.h"
#include "server/engine/rank_messages.h"
#include "server/engine/ray_relay.h"

namespace mortar::server {

// A trace task's answer, for this rank (reply_to == rank) or to be sent to reply_to.
struct TaskAnswer {
  int reply_to = 0;
  uint64_t job = 0;
  uint32_t round = 0;
  absl::Status status{};
  std::vector<raycast::TraceResult> results{};
  std::vector<raycast::Crossing> crossings{};  // kIntersectAll: what the results found
  uint64_t extra_visits = 0;  // chunks traced for rays without a result (facet work, whole rays)
  RoundWork work{};           // the task's items, for the shelf
  uint64_t rays = 0;          // rays the task traced (RankCounters)
};

// The engine thread's sleep: whatever has work for it (a task, a submitted job, a signal)
// notifies it; it sleeps until then or a timeout. Any thread.
class Wakeup {
 public:
  void Notify();
  // Sleeps until notified since the last return, or `timeout`.
  void SleepFor(std::chrono::microseconds timeout);

 private:
  std::mutex mu_;
  std::condition_variable cv_;
  bool pending_ = false;
};

class ArenaTasks {
 public:
  // `tracer` and `arena` must outlive this; `wakeup` is notified when a task is done.
  ArenaTasks(int rank, const raycast::ItemTracer& tracer, tbb::task_arena& arena, Wakeup& wakeup)
      : rank_(rank), tracer_(tracer), arena_(arena), wakeup_(wakeup) {}

  // The gateway: rounds->Prepare() in the arena, then the rounds go to the engine thread.
  void Prepare(std::unique_ptr<JobRounds> rounds);
  // A round's items for this rank's chunks; `results` and `crossings` are arrays to fill (the
  // shelf's). `header.capacity`: kIntersectAll's crossings a ray.
  void TraceItems(int reply_to, const WorkHeader& header, RoundWork work,
                  std::vector<raycast::TraceResult> results,
                  std::vector<raycast::Crossing> crossings);
  // Facet work (server/engine/facet_work.h): the facets' rays made and traced here.
  void TraceFacets(int reply_to, UnpackedFacetWork work, std::vector<raycast::TraceResult> results);
  // Rays passed from owner to owner (ray_relay.h): `relay` runs `work` in the arena.
  void Relay(const RayRelay& relay, RelayWork work);
  // Whole rays (ItemTracer::IntersectWholeRays / OccludedWholeRays), answers written in place
  // into `hits` or `occluded`, which must live until the answer is taken; the chunks traced come
  // back as extra_visits.
  void TraceWhole(uint64_t job, uint32_t round, TraceKind kind, std::span<const Ray> rays,
                  std::span<Hit> hits, std::span<uint8_t> occluded);

  // Engine thread: what is done since the last call (swapped into the caller's, which must be
  // empty); whether there was anything.
  bool TakeDone(std::deque<std::unique_ptr<JobRounds>>& prepared, std::deque<TaskAnswer>& answers,
                std::deque<RelayWork>& relayed);
  // Nothing being prepared or traced, and nothing done left to take.
  bool idle() const;

 private:
  void Push(TaskAnswer answer);

  const int rank_;
  const raycast::ItemTracer& tracer_;
  tbb::task_arena& arena_;
  Wakeup& wakeup_;
  mutable std::mutex mu_;
  std::deque<std::unique_ptr<JobRounds>> prepared_;
  std::deque<TaskAnswer> answers_;
  std::deque<RelayWork> relayed_;
  int preparing_ = 0, tracing_ = 0;  // under mu_
};

}  // namespace mortar::server
