// An in-process stand-in for mortard: a RayService on 127.0.0.1 that answers with hits computed
// from the rays themselves, so tests can check order and content without a scene.
//   hit iff oy >= 0; t = ox; facet = (uint64) ox; u = tnear; v = min(tfar, 1e30); normal = dir;
//   occluded = (uint64) ox odd.
// Knobs inject failures (a ray the server rejects, a wrong answer shape, a delay).
#pragma once

#include <grpcpp/server.h>

#include <atomic>
#include <cstdint>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "common/ray.h"
#include "mortar/v1/mortar.grpc.pb.h"

namespace mortar::testing {

struct FakeBehaviour {
  // A ray with ox == reject_ox gets INVALID_ARGUMENT "ray <index in message>: rejected by fake".
  double reject_ox = -1;
  bool drop_one_t = false;     // answer with one t value too few
  int delay_ms = 0;            // sleep before each answer
  int hold_answers_until = 0;  // stream: read this many messages before the first answer
  uint64_t max_batch_rays = 1000000;
  uint64_t max_message_bytes = 64 << 20;
};

struct FakeCounters {
  std::atomic<int> unary_calls{0};
  std::atomic<int> stream_calls{0};
  std::atomic<int> messages{0};
  std::atomic<int> messages_with_windows{0};  // tnear/tfar present
  std::atomic<int> messages_f64{0};           // directions_f64 (FORMATS.md §5.1)
  std::atomic<int> max_outstanding{0};        // stream: messages read minus answers written
  std::atomic<uint64_t> max_message_rays{0};
};

class FakeRayService final : public mortar::v1::RayService::Service {
 public:
  explicit FakeRayService(FakeBehaviour behaviour = {}) : behaviour_(behaviour) {}
  FakeCounters& counters() { return counters_; }

  grpc::Status Intersect(grpc::ServerContext*, const mortar::v1::RayBatch* request,
                         mortar::v1::HitBatch* reply) override;
  grpc::Status Occluded(grpc::ServerContext*, const mortar::v1::RayBatch* request,
                        mortar::v1::OcclusionBatch* reply) override;
  grpc::Status IntersectStream(
      grpc::ServerContext*,
      grpc::ServerReaderWriter<mortar::v1::HitBatch, mortar::v1::RayBatch>* stream) override;
  grpc::Status OccludedStream(
      grpc::ServerContext*,
      grpc::ServerReaderWriter<mortar::v1::OcclusionBatch, mortar::v1::RayBatch>* stream) override;
  grpc::Status GetSceneInfo(grpc::ServerContext*, const mortar::v1::SceneInfoRequest*,
                            mortar::v1::SceneInfo* reply) override;

 private:
  grpc::Status Answer(const mortar::v1::RayBatch& request, mortar::v1::HitBatch* reply);
  grpc::Status Answer(const mortar::v1::RayBatch& request, mortar::v1::OcclusionBatch* reply);
  template <typename Reply>
  grpc::Status Stream(grpc::ServerReaderWriter<Reply, mortar::v1::RayBatch>* stream);

  FakeBehaviour behaviour_;
  FakeCounters counters_;
};

// A grpc::Server on 127.0.0.1:<free port> with the service and the default health service.
class FakeServer {
 public:
  explicit FakeServer(FakeBehaviour behaviour = {});
  ~FakeServer();
  int port() const { return port_; }
  std::string target() const { return "127.0.0.1:" + std::to_string(port_); }
  FakeRayService& service() { return service_; }
  void SetServing(bool serving);

 private:
  FakeRayService service_;
  std::unique_ptr<grpc::Server> server_;
  int port_ = 0;
};

// The ray the fake answers with a hit at t = index (ox = index, a +z direction).
Ray IndexRay(uint64_t index);

}  // namespace mortar::testing
