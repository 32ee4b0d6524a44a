// The serving loop of every rank. One thread per rank (the one that calls Run) makes every MPI
// call; tracing runs as tasks in a TBB arena (ArenaTasks), and on each gateway (the ranks that
// serve gRPC: server/startup/gateway_plan.h) the gRPC threads hand in jobs. A gateway coordinates
// its own jobs: each job's rounds (JobRounds, one kind per mode) route its rays to the owners of
// the chunks on their paths, merge the answers and send the rays that may still find a nearer hit
// on to the next owner, round after round, until every ray is done. An owner answers whichever
// gateway sent it work; rank 0 also leads the stop, once every gateway has drained.
#pragma once

#include <mpi.h>
#include <tbb/task_arena.h>

#include <atomic>
#include <chrono>
#include <cstdint>
#include <deque>
#include <functional>
#include <memory>
#include <span>
#include <unordered_map>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "raycast/chunk_router.h"
#include "raycast/trace_item.h"
#include "server/engine/arena_tasks.h"
#include "server/engine/job.h"
#include "server/engine/job_rounds.h"
#include "server/engine/peer_watch.h"
#include "server/engine/rank_counters.h"
#include "server/engine/rank_link.h"
#include "server/engine/rank_messages.h"
#include "server/engine/routing_window.h"

namespace mortar::server {

class Engine final : private RoundSink {
 public:
  // `router`, `tracer` and `arena` must outlive the engine; owners[c] is chunk c's rank. The
  // tracer traces what the gateway sends this rank (LocalTracer over its chunks, or a test's fake).
  // `routing_window`: the most rays the gateway routes at once (RoutingWindow); 0: no limit.
  // `peers`: how often each rank tells the others it is there, and how long a silence means a
  // rank is lost (PeerWatch). `gateways`: the ranks that submit jobs, ascending, rank 0 first.
  // Collective: every rank of `comm` makes its engine.
  Engine(MPI_Comm comm, const raycast::ChunkRouter& router, const raycast::ItemTracer& tracer,
         std::vector<int> owners, tbb::task_arena& arena, uint64_t routing_window = 0,
         PeerTimes peers = {}, std::vector<int> gateways = {0});

  // A gateway, any thread: the job's rounds are made for its mode, admitted to this gateway's
  // routing window (or wait for it), prepared in the arena and run; the job finishes through
  // Job::Finish.
  void Submit(std::shared_ptr<Job> job);

  // Any thread: this rank was asked to stop (a signal). The request goes to rank 0, which drains
  // every gateway: each runs the callback below on its engine thread, once.
  void RequestStop();
  // A gateway: runs once, on the engine thread, when the stop reaches it.
  void set_on_stop_requested(std::function<void()> callback) { on_stop_ = std::move(callback); }
  // Any thread: the token file is to be read again on every gateway (a SIGHUP here); each runs
  // the callback below on its engine thread, this rank included.
  void RequestReload();
  void set_on_reload(std::function<void()> callback) { on_reload_ = std::move(callback); }

  // A gateway, any thread: no more jobs will be submitted here. Once its jobs in flight
  // (abandoned ones included, whose answers are still on their way) are done, it tells rank 0,
  // which tells every rank to stop once every gateway has.
  void Finish();

  // Every rank: the loop. Returns when stopped, or with an MPI error or UNAVAILABLE for a rank
  // lost (PeerWatch), every job in flight then finished with that status; the caller aborts the
  // job, because the other ranks can't be told reliably.
  absl::Status Run();

  // Every rank's counters (this rank's live, the others' from their heartbeats). Any thread.
  const RankCounters& counters() const { return counters_; }

 private:
  // RoundSink: a rank's part of a round, to this rank's arena or in a message.
  absl::Status TraceItems(int rank, const WorkHeader& header, RoundWork work) override;
  absl::Status Travel(int rank, const TravelHeader& header, RoundWork work) override;
  absl::Status TraceFacets(int rank, uint64_t job, uint32_t round, const FacetWork& work,
                           std::vector<FacetWorkItem> facets) override;
  void TraceWhole(uint64_t job, uint32_t round, TraceKind kind, std::span<const Ray> rays,
                  std::span<Hit> hits, std::span<uint8_t> occluded) override;

  // This rank's part of a round (from the gateway or `reply_to`), to the arena.
  void TraceHere(int reply_to, const WorkHeader& header, RoundWork work);
  // Engine thread: the job's next round (the first once prepared), or its completion.
  absl::Status StartRound(JobRounds& rounds);
  // Engine thread: one rank's answer to a round of job `job_id`.
  absl::Status OnAnswer(uint64_t job_id, uint32_t round, const RoundAnswer& answer);
  // Engine thread: the job is done; it finishes and its rounds go.
  void Complete(JobRounds& rounds);
  void Prepare(std::vector<std::unique_ptr<JobRounds>> admitted);

  // One turn of the loop each: messages from other ranks, what the arena finished.
  absl::StatusOr<bool> DrainMpi();
  absl::StatusOr<bool> DrainLocal();
  absl::Status HandleMessage(RankLink::Message& message);
  absl::Status HandleWork(int source, const std::vector<char>& buffer);
  absl::Status HandleResult(const std::vector<char>& buffer);
  absl::Status HandleFacetWork(int source, const std::vector<char>& buffer);
  // A trace task's answer, to this rank's jobs or in a result message.
  absl::Status Answer(TaskAnswer& done);
  // Rays that go from owner to owner: a message of them to trace here; what the relay decided
  // (each ray on to its next owner, or its answer to its gateway); answers for this gateway.
  absl::Status HandleTravel(int source, const std::vector<char>& buffer);
  absl::Status Relayed(RelayWork& work);
  absl::Status SendArrival(int origin, uint64_t job, const Arrival& arrival);
  absl::Status HandleArrival(int source, const std::vector<char>& buffer);
  absl::Status OnArrival(uint64_t job_id, const Arrival& arrival);
  // Forwards the stop request to rank 0, or on rank 0 drains every gateway; once.
  absl::Status HandleStopRequest();
  // A gateway: the stop callback, once.
  void Drain();
  // A gateway other than rank 0, finished and idle: tells rank 0, once.
  absl::Status ReportDrained();
  // The reload callback here, and a reload message to the other gateways.
  absl::Status HandleReloadRequest();
  // Heartbeats to the other ranks when due; UNAVAILABLE once one is lost.
  absl::Status WatchPeers();
  // Every job in flight or waiting finishes with `status` (the engine is failing).
  void FailAll(const absl::Status& status);
  // Finishes every job in flight past its deadline as DEADLINE_EXCEEDED (its late answers are
  // dropped when they come); returns the nearest deadline still to come.
  std::chrono::steady_clock::time_point ExpireLateJobs();
  // Whether the loop is done: rank 0 finished, idle and every other gateway drained, or another
  // rank told to stop and idle.
  bool Stopped() const;
  bool Idle() const;
  absl::Status StopAll();
  // A message with `tag` and `payload` to every other rank, or to every other gateway.
  absl::Status SendToOthers(MessageTag tag, const std::vector<char>& payload = {});
  absl::Status SendToOtherGateways(MessageTag tag);
  absl::Status HandleHeartbeat(int source, const std::vector<char>& buffer);
  // The job finishes now with `status` (its statistics so far) and is abandoned: its answers
  // still on their way are dropped when they come.
  static void GiveUp(JobRounds& rounds, absl::Status status);

  const int rank_, ranks_;
  const std::vector<int> owners_;
  const std::vector<int> gateways_;
  const bool gateway_;                    // this rank is one
  const std::vector<std::string> hosts_;  // rank r's host
  const std::vector<uint8_t> same_host_;  // rank r is on this rank's host
  std::function<void()> on_stop_, on_reload_;

  WorkShelf shelf_;
  RouteSizer route_sizer_;
  const RoundContext context_;
  RankCounters counters_;
  RankLink link_;
  PeerWatch peers_;
  Wakeup wakeup_;
  ArenaTasks tasks_;
  const RayRelay relay_;
  RoutingWindow window_;

  std::atomic<bool> stop_requested_{false};
  std::atomic<bool> reload_requested_{false};
  std::atomic<bool> finish_{false};
  // Engine thread only.
  std::unordered_map<uint64_t, std::unique_ptr<JobRounds>> jobs_;
  // DrainLocal's, kept: a std::deque allocates even empty, and this runs on every turn.
  std::deque<std::unique_ptr<JobRounds>> prepared_;
  std::deque<TaskAnswer> answers_;
  std::deque<RelayWork> relayed_;
  bool stop_handled_ = false;
  bool drained_ = false;  // a gateway: its stop callback ran
  bool drain_reported_ = false;
  size_t gateways_drained_ = 0;  // rank 0: the other gateways that reported
  bool stop_received_ = false;
};

}  // namespace mortar::server
