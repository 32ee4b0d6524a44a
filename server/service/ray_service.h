// mortar.v1.RayService on the gateway: decodes and checks each batch, hands it to the engine as a
// job with the call's deadline (or the server's own --request-timeout), and encodes the answer. No
// exception leaves a handler; every failure is a grpc::Status.
#pragma once

#include <grpcpp/grpcpp.h>

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>

#include "absl/status/statusor.h"
#include "mortar/v1/mortar.grpc.pb.h"
#include "server/engine/engine.h"
#include "server/engine/job.h"
#include "server/engine/ray_budget.h"
#include "server/service/facet_answer.h"
#include "server/service/facet_reader.h"
#include "server/service/ray_stream.h"
#include "server/startup/server_options.h"

namespace mortar::server {

// The streams use gRPC's callback API (server/service/ray_stream.h); the unary calls, the scene
// info and GetFacets are synchronous handlers.
using RayServiceBase = v1::RayService::WithCallbackMethod_IntersectStream<
    v1::RayService::WithCallbackMethod_OccludedStream<
        v1::RayService::WithCallbackMethod_TraceCamera<
            v1::RayService::WithCallbackMethod_IntersectAllStream<v1::RayService::Service>>>>;

class RayServiceImpl final : public RayServiceBase, private StreamHost {
 public:
  explicit RayServiceImpl(const ServerOptions& options);
  // Runs what the streams posted, then stops their thread.
  ~RayServiceImpl() override;

  // Calls are answered UNAVAILABLE until the scene is resident on every rank. `gateways`: the
  // ranks that serve gRPC (GetStats); `rank` this one.
  void SetReady(Engine* engine, v1::SceneInfo info, int rank, std::vector<int> gateways);
  // New calls are refused (UNAVAILABLE) from now on; calls in flight finish.
  void SetStopping() { stopping_.store(true); }
  // After SetStopping(): true once no RayService call is in flight, false if `until` came first.
  // grpc::Server::Shutdown(deadline) itself also waits for idle connections to close, which a
  // client holding its channel open may never do, so the daemon waits here and then shuts down
  // at once.
  bool WaitIdle(std::chrono::steady_clock::time_point until) const;
  const RayBudget& budget() const { return budget_; }

  grpc::Status Intersect(grpc::ServerContext* context, const v1::RayBatch* request,
                         v1::HitBatch* response) override;
  grpc::Status Occluded(grpc::ServerContext* context, const v1::RayBatch* request,
                        v1::OcclusionBatch* response) override;
  grpc::Status IntersectAll(grpc::ServerContext* context, const v1::RayBatch* request,
                            v1::MultiHitBatch* response) override;
  grpc::ServerBidiReactor<v1::RayBatch, v1::MultiHitBatch>* IntersectAllStream(
      grpc::CallbackServerContext* context) override;
  grpc::ServerBidiReactor<v1::RayBatch, v1::HitBatch>* IntersectStream(
      grpc::CallbackServerContext* context) override;
  grpc::ServerBidiReactor<v1::RayBatch, v1::OcclusionBatch>* OccludedStream(
      grpc::CallbackServerContext* context) override;
  // server/service/camera_stream.h: the frame generated here, band by band, and traced as jobs.
  grpc::ServerWriteReactor<v1::HitBatch>* TraceCamera(grpc::CallbackServerContext* context,
                                                      const v1::CameraRequest* request) override;
  grpc::Status GetSceneInfo(grpc::ServerContext* context, const v1::SceneInfoRequest* request,
                            v1::SceneInfo* response) override;
  grpc::Status GetStats(grpc::ServerContext* context, const v1::StatsRequest* request,
                        v1::ServerStats* response) override;
  // Read from the mesh file by the gateway, in blocks of kFacetsPerBatch.
  grpc::Status GetFacets(grpc::ServerContext* context, const v1::FacetRequest* request,
                         grpc::ServerWriter<v1::FacetBatch>* writer) override;
  static constexpr uint64_t kFacetsPerBatch = 65536;
  // server/service/facet_query.h: blocks of facets read by the gateway, their rays made and traced
  // as Occluded jobs, two blocks in flight.
  grpc::Status FacetQuery(grpc::ServerContext* context, const v1::FacetQueryRequest* request,
                          grpc::ServerWriter<v1::FacetValues>* writer) override;

 private:
  // StreamHost, and the unary calls' own steps (server/service/ray_service_jobs.cc).
  absl::Status Admit() const override;
  // The call's deadline, or the server's --request-timeout from `from` when that comes sooner
  // (server_limit: the answer past it names --request-timeout, RequestTimeoutReason).
  struct CallLimit {
    std::chrono::steady_clock::time_point deadline;
    bool server_limit = false;
  };
  CallLimit CallDeadline(std::chrono::steady_clock::time_point client_deadline,
                         std::chrono::steady_clock::time_point from) const;
  std::string RequestTimeoutReason() const;
  // OK unless the call was cancelled or its time is up before its rays were decoded.
  absl::Status NotGivenUp(const CallLimit& limit, bool cancelled) const;
  // The rays of `batch` that a lease of --max-inflight-rays is taken for.
  uint64_t BatchRays(const v1::RayBatch& batch) const;
  // A unary call's batch: a lease of --max-inflight-rays (waiting within the deadline), then
  // DecodeHolding.
  absl::StatusOr<std::shared_ptr<Job>> StartWaiting(TraceKind kind, const v1::RayBatch& batch,
                                                    const grpc::ServerContext& context);
  std::optional<JobOutcome> Start(TraceKind kind, const v1::RayBatch& batch, const StreamCall& call,
                                  JobLater later) override;
  // The batch decoded and checked, and its job (holding `lease`) handed to the engine; null for
  // an empty batch.
  JobOutcome DecodeHolding(TraceKind kind, const v1::RayBatch& batch,
                           std::chrono::steady_clock::time_point client_deadline,
                           std::unique_ptr<RayBudget::Lease> lease);
  // IntersectAll's bounds on a batch of `rays` rays: max_hits within --max-hits, rays x max_hits
  // within --max-batch-hits.
  absl::Status CheckMaxHits(uint64_t rays, uint32_t max_hits) const;
  std::optional<JobOutcome> Submit(TraceKind kind, size_t count, Job::RayMaker make,
                                   uint32_t hit_fields, const StreamCall& call,
                                   JobLater later) override;
  // What the answer of a job needs: `hit_fields`, IntersectAll's `max_hits`, and whether the
  // scene has materials.
  JobOptions AnswerOptions(uint32_t hit_fields, uint32_t max_hits = 0) const;
  // Sets the job's deadline, and hands it to the engine.
  std::shared_ptr<Job> Launch(std::shared_ptr<Job> job,
                              std::chrono::steady_clock::time_point client_deadline);
  uint64_t max_batch_rays() const override { return options_.max_batch_rays; }
  void Post(std::function<void()> work) override;
  void CallStarted() override { active_calls_.fetch_add(1); }
  void CallEnded() override { active_calls_.fetch_sub(1); }
  // Waits for a unary call's job (the engine ends it at its deadline); abandons it when the call
  // is cancelled.
  absl::Status Await(grpc::ServerContext* context, Job& job) const;
  template <typename Answer>
  grpc::Status Unary(grpc::ServerContext* context, TraceKind kind, const v1::RayBatch& batch,
                     Answer* answer);
  void RunPosted();
  // FacetQuery's steps: read the next block of facets and hand its first round's job to the
  // engine; answer the oldest block once its rounds are done (handing each next round's jobs to
  // the engine); the whole call (on an error the caller abandons the blocks still in flight).
  struct FacetCall;
  absl::Status StartFacetBlock(FacetReader& reader, uint64_t done,
                               const grpc::ServerContext& context, FacetCall& call);
  // A round's job, holding its lease, handed to the engine; null for a round without rays.
  absl::StatusOr<std::shared_ptr<Job>> StartFacetJob(const FacetAnswer::Round& round,
                                                     const std::vector<double>& xyz,
                                                     const grpc::ServerContext& context,
                                                     const FacetCall& call);
  absl::Status AnswerFacetBlock(grpc::ServerContext* context,
                                grpc::ServerWriter<v1::FacetValues>* writer, FacetCall& call);
  absl::Status RunFacetQuery(grpc::ServerContext* context, FacetReader& reader,
                             grpc::ServerWriter<v1::FacetValues>* writer, FacetCall& call);

  const ServerOptions options_;
  RayBudget budget_;
  std::atomic<Engine*> engine_{nullptr};
  std::atomic<bool> stopping_{false};
  std::atomic<uint64_t> next_job_{1};
  mutable std::atomic<int> active_calls_{0};
  // Written once, before engine_ is set.
  v1::SceneInfo info_;
  int rank_ = 0;
  std::vector<int> gateways_;

  // What the streams post (answers to encode and write once a job is done), run in order by one
  // thread of its own: a job finishes on the engine thread, which only moves messages.
  std::mutex posted_mu_;
  std::condition_variable posted_cv_;
  std::deque<std::function<void()>> posted_;
  bool posted_stop_ = false;
  std::thread posted_thread_;
};

}  // namespace mortar::server
