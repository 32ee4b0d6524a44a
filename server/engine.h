// The serving loop of every rank. One thread per rank (the one that calls Run) makes every MPI
// call; tracing runs as tasks in a TBB arena, and on rank 0 the gRPC threads hand in jobs. Rank 0
// also coordinates: it routes each ray to the owner of the next chunk on its path, merges the
// answers, and sends the rays that may still find a nearer hit on to the next owner, round after
// round, until every ray is done.
#pragma once

#include <mpi.h>
#include <tbb/task_arena.h>

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <list>
#include <memory>
#include <mutex>
#include <span>
#include <unordered_map>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "raycast/chunk_router.h"
#include "raycast/trace_item.h"
#include "server/job.h"
#include "server/rank_messages.h"

namespace mortar::server {

class Engine {
 public:
  // `router`, `tracer` and `arena` must outlive the engine; owners[c] is chunk c's rank. The
  // tracer traces what rank 0 sends this rank (LocalTracer over its chunks, or a test's fake).
  // `routing_window`: the most rays rank 0 routes at once (below); 0: no limit.
  Engine(MPI_Comm comm, const raycast::ChunkRouter& router, const raycast::ItemTracer& tracer,
         std::vector<int> owners, tbb::task_arena& arena, uint64_t routing_window = 0);

  // Rank 0, any thread: routes the job's rays (in the arena) and runs its rounds; the job
  // finishes through Job::Finish.
  //
  // The routing window. A ray rank 0 routes costs about 300 bytes while it is traced (route,
  // work item, messages, merge) besides the ray and its hit, so the rays being traced at once
  // are bounded: a job waits, in order of submission and holding only its rays, until the jobs
  // admitted before it leave room for it (a job larger than the window is admitted alone). A
  // job's rays leave the window round by round, as they are done.
  // A waiting job past its deadline finishes DEADLINE_EXCEEDED and one abandoned is dropped,
  // neither traced at all. Jobs traced whole (one rank, TracedWhole) route nothing here and do
  // not wait.
  void Submit(std::shared_ptr<Job> job);

  // Any thread: this rank was asked to stop (a signal). On rank 0 the callback below runs on the
  // engine thread; another rank forwards the request to rank 0.
  void RequestStop();
  // Rank 0: runs once, on the engine thread, when a stop is requested here or by any rank.
  void set_on_stop_requested(std::function<void()> callback) { on_stop_ = std::move(callback); }

  // Rank 0, any thread: no more jobs will be submitted. Once the jobs in flight (abandoned ones
  // included, whose answers are still on their way) are done, every rank is told to stop.
  void Finish();

  // Every rank: the loop. Returns when stopped, or with an MPI error (the caller aborts the job,
  // because the other ranks can't be told reliably).
  absl::Status Run();

 private:
  struct Completion {  // a local trace task's answer
    int reply_to;
    uint64_t job;
    uint32_t round;
    absl::Status status;
    std::vector<raycast::TraceResult> results;
    bool whole = false;   // ScheduleWhole's: the answers are in the job, `results` is empty
    uint64_t visits = 0;  // whole: chunks traced
    std::vector<raycast::Crossing> crossings{};  // kIntersectAll: what the results found
    uint64_t extra_visits = 0;  // facet work: chunks traced for the rays it did not report
  };
  struct PendingSend {
    MPI_Request request;
    std::vector<char> buffer;
  };

  // Hands the job to the arena to be prepared (routed), then to the engine thread.
  void StartPreparing(std::shared_ptr<Job> job);
  // The room a route array of `rays` rays starts with, from the entries a ray has had lately
  // (NoteRouteEntries): Prepare's arrays then seldom grow by push_back.
  size_t RouteReserve(size_t rays) const;
  void NoteRouteEntries(size_t rays, size_t entries);
  // Under mu_: whether `rays` more fit in the routing window now.
  bool RoomFor(uint64_t rays) const;
  // Engine thread: the job's rays but `keep` (those going on to its next round) leave the
  // window; the waiting jobs that now fit are prepared.
  void LeaveWindow(Job& job, uint64_t keep = 0);
  // Engine thread: finishes the waiting jobs past their deadline or abandoned; returns the
  // nearest deadline of those still waiting.
  std::chrono::steady_clock::time_point ExpireWaitingJobs(
      std::chrono::steady_clock::time_point now);
  // Whether the job's call gave up (abandoned) or its deadline has passed (then its failure is
  // DEADLINE_EXCEEDED), so that nothing more is done for it.
  static bool GivenUp(Job& job,
                      std::chrono::steady_clock::time_point now = std::chrono::steady_clock::now());
  // What a job that ends now finishes with: its failure, CANCELLED if abandoned, else OK.
  static absl::Status FinalStatus(const Job& job);
  void Prepare(const std::shared_ptr<Job>& job);
  // `capacity`: kIntersectAll's crossings a ray (Job::capacity()).
  void ScheduleTrace(int reply_to, uint64_t job, uint32_t round, TraceKind kind, uint32_t capacity,
                     std::vector<raycast::TraceItem> items, std::vector<raycast::RouteHint> hints,
                     std::vector<raycast::RouteEntry> entries);
  // The job goes to ScheduleWhole: one rank, a tracer that takes whole rays, and a first-hit or
  // any-hit query.
  bool TracedWhole(const Job& job) const;
  // Facet work (server/facet_work.h) for this rank's tracer; the answer goes to `reply_to`.
  void ScheduleFacetWork(int reply_to, struct UnpackedFacetWork work);
  // Round 1 of a job with owner_work: each rank gets its facets.
  absl::Status StartFacetRound(Job& job);
  // A job with owner_work: the owners' answers; rank 0 makes and routes the rays that go on.
  void MergeFacetResults(Job& job, const std::vector<raycast::TraceResult>& results);
  // The span of job.routes holding ray i's route.
  static std::pair<uint32_t, uint32_t> RouteSpan(const Job& job, uint32_t i);
  // A trace task's last step: its answer to the engine thread, which it wakes.
  void PushCompletion(Completion done);
  // One rank with a tracer that TracesWholeRays: the job's rays traced whole, in one task, the
  // answers written into the job.
  void ScheduleWhole(std::shared_ptr<Job> job);
  // The end of the run of routes[begin, end) that `owner` traces: up to and including the
  // first entry it does not hold (so that it knows where the ray goes next), or `end`.
  uint32_t OwnerRunEnd(const Job& job, uint32_t begin, uint32_t end, int owner) const;
  // Puts `item` into the coming round of the owner of its cursor's chunk, with its route from
  // there up to the first chunk that owner does not hold, so the owner need not route it again.
  void QueueForOwner(Job& job, const raycast::TraceItem& item);
  // Sends each rank its part of the job's next round (this rank's goes to the arena).
  absl::Status StartRound(Job& job);
  // `whole`: a ScheduleWhole answer, with the chunks it traced.
  // `crossings`: kIntersectAll's, in the results' order.
  absl::Status OnResults(uint64_t job_id, uint32_t round, const absl::Status& status,
                         const std::vector<raycast::TraceResult>& results,
                         const uint64_t* whole = nullptr,
                         std::span<const raycast::Crossing> crossings = {},
                         uint64_t extra_visits = 0);
  void Merge(Job& job, const std::vector<raycast::TraceResult>& results,
             std::span<const raycast::Crossing> crossings);
  void Complete(Job& job);
  absl::Status Send(int dest, int tag, std::vector<char> buffer);
  // A buffer to pack the next message into: one a completed send left, or an empty one.
  std::vector<char> SpareBuffer();
  absl::StatusOr<bool> DrainMpi();
  absl::StatusOr<bool> DrainLocal();
  absl::StatusOr<bool> TestSends();
  absl::Status HandleWork(int source, const std::vector<char>& buffer);
  absl::Status HandleResult(const std::vector<char>& buffer);
  absl::Status HandleFacetWork(int source, const std::vector<char>& buffer);
  absl::Status StopAll();
  bool Idle() const;
  // Finishes every job in flight past its deadline as DEADLINE_EXCEEDED (its late answers are
  // dropped when they come); returns the nearest deadline still to come.
  std::chrono::steady_clock::time_point ExpireLateJobs();

  const MPI_Comm comm_;
  const int rank_, ranks_;
  const raycast::ChunkRouter& router_;
  const raycast::ItemTracer& tracer_;
  const std::vector<int> owners_;
  tbb::task_arena& arena_;
  std::function<void()> on_stop_;

  // Shared with other threads, under mu_.
  mutable std::mutex mu_;
  std::condition_variable wake_;
  std::deque<std::shared_ptr<Job>> prepared_;
  std::deque<Completion> completions_;
  std::atomic<int> preparing_{0};
  std::atomic<int> tasks_in_flight_{0};
  std::atomic<bool> stop_requested_{false};
  std::atomic<bool> finish_{false};
  // The routing window (Submit): its size (0: none), the rays of the jobs admitted to it and
  // not yet complete, and the jobs waiting for room, in order (their count also outside mu_).
  const uint64_t window_;
  uint64_t window_rays_ = 0;
  std::deque<std::shared_ptr<Job>> waiting_;
  std::atomic<size_t> waiting_count_{0};
  std::atomic<bool> rescan_waiting_{false};  // a job began to wait: look at its deadline

  // Route entries a ray, in sixteenths: a running mean over the jobs prepared (RouteReserve).
  std::atomic<uint64_t> route_entries_per_ray_16_{32};

  // Engine thread only.
  std::unordered_map<uint64_t, std::shared_ptr<Job>> jobs_;
  // Reused from message to message (DrainMpi, HandleResult), and dropped when a message left
  // one larger than this, so that one large batch does not pin its size for the server's life.
  static constexpr size_t kKeepBufferBytes = size_t{16} << 20;
  std::vector<char> recv_buffer_;
  std::deque<std::shared_ptr<Job>> drained_prepared_;  // DrainLocal's, swapped with prepared_
  std::deque<Completion> drained_completions_;         // and with completions_
  std::vector<raycast::TraceResult> recv_results_;
  std::vector<raycast::Crossing> recv_crossings_;
  // The buffers of sends that completed, for the next messages packed (SpareBuffer).
  static constexpr size_t kSpareBuffers = 8;
  std::vector<std::vector<char>> spare_buffers_;
  std::list<PendingSend> sends_;
  bool stop_handled_ = false;
  bool stop_received_ = false;
  // ExpireWaitingJobs: the nearest deadline of the jobs waiting, and when to look again.
  std::chrono::steady_clock::time_point waiting_deadline_ =
      std::chrono::steady_clock::time_point::max();
  std::chrono::steady_clock::time_point next_waiting_scan_{};
};

}  // namespace mortar::server
