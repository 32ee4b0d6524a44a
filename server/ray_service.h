// mortar.v1.RayService on rank 0: decodes and checks each batch, hands it to the engine as a job,
// waits for it within the call's deadline (or the server's own), and encodes the answer. No
// exception leaves a handler; every failure is a grpc::Status.
#pragma once

#include <grpcpp/grpcpp.h>

#include <atomic>
#include <chrono>
#include <cstdint>
#include <memory>
#include <mutex>

#include "absl/status/statusor.h"
#include "mortar/v1/mortar.grpc.pb.h"
#include "server/engine.h"
#include "server/job.h"
#include "server/server_options.h"

namespace mortar::server {

class RayServiceImpl final : public v1::RayService::Service {
 public:
  explicit RayServiceImpl(const ServerOptions& options) : options_(options) {}

  // Calls are answered UNAVAILABLE until the scene is resident on every rank.
  void SetReady(Engine* engine, v1::SceneInfo info);
  // New calls are refused (UNAVAILABLE) from now on; calls in flight finish.
  void SetStopping() { stopping_.store(true); }
  // After SetStopping(): true once no RayService call is in flight, false if `until` came first.
  // grpc::Server::Shutdown(deadline) itself also waits for idle connections to close, which a
  // client holding its channel open may never do, so the daemon waits here and then shuts down
  // at once.
  bool WaitIdle(std::chrono::steady_clock::time_point until) const;

  grpc::Status Intersect(grpc::ServerContext* context, const v1::RayBatch* request,
                         v1::HitBatch* response) override;
  grpc::Status Occluded(grpc::ServerContext* context, const v1::RayBatch* request,
                        v1::OcclusionBatch* response) override;
  grpc::Status IntersectStream(
      grpc::ServerContext* context,
      grpc::ServerReaderWriter<v1::HitBatch, v1::RayBatch>* stream) override;
  grpc::Status OccludedStream(
      grpc::ServerContext* context,
      grpc::ServerReaderWriter<v1::OcclusionBatch, v1::RayBatch>* stream) override;
  grpc::Status GetSceneInfo(grpc::ServerContext* context, const v1::SceneInfoRequest* request,
                            v1::SceneInfo* response) override;
  // Read from the mesh file by rank 0 alone, in blocks of kFacetsPerBatch.
  grpc::Status GetFacets(grpc::ServerContext* context, const v1::FacetRequest* request,
                         grpc::ServerWriter<v1::FacetBatch>* writer) override;
  static constexpr uint64_t kFacetsPerBatch = 65536;

 private:
  // OK when the server takes calls now.
  absl::Status Admit() const;
  // Decodes and submits one batch: a job, or null for an empty batch.
  absl::StatusOr<std::shared_ptr<Job>> Start(TraceKind kind, const v1::RayBatch& batch);
  // Waits for the job within the call's deadline and the server's --request-timeout; abandons it
  // on deadline or cancellation.
  absl::Status Await(grpc::ServerContext* context, Job& job) const;
  template <typename Answer>
  grpc::Status Unary(grpc::ServerContext* context, TraceKind kind, const v1::RayBatch& batch,
                     Answer* answer);
  template <typename Answer>
  grpc::Status Stream(grpc::ServerContext* context, TraceKind kind,
                      grpc::ServerReaderWriter<Answer, v1::RayBatch>* stream);

  const ServerOptions options_;
  std::atomic<Engine*> engine_{nullptr};
  std::atomic<bool> stopping_{false};
  std::atomic<uint64_t> next_job_{1};
  mutable std::atomic<int> active_calls_{0};
  v1::SceneInfo info_;  // written once, before engine_ is set
};

}  // namespace mortar::server
