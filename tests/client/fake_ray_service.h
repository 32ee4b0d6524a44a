// An in-process stand-in for mortard: a RayService on 127.0.0.1 that answers with hits computed
// from the rays themselves, so tests can check order and content without a scene.
//   hit iff oy >= 0; t = ox; facet = (uint64) ox; u = tnear; v = min(tfar, 1e30); normal = dir;
//   occluded = (uint64) ox odd.
//   IntersectAll: (uint64) ox % 3 hits a ray (up to max_hits; more past them), hit k at
//   t = ox + k, facet 10 ox + k.
//   TraceCamera: pixel i (row-major) hit at t = i, facet i; one row a message unless asked.
//   FacetQuery and GetFacets: facet id's values and vertices are functions of id alone, 5 facets
//   a block unless asked (FakeFacetValues, FakeFacetVertices).
// Knobs inject failures (a ray the server rejects, a wrong answer shape, a delay, UNAVAILABLE
// after some answers, as a gateway that goes away).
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
  // After this many answers (unary answers, streamed answers, camera bands, facet blocks, over
  // the fake's life), every call ends UNAVAILABLE "fake: gone" with its messages unanswered;
  // -1: never.
  int unavailable_after = -1;
  uint32_t rank = 0;  // GetStats' answered_by
};

struct FakeCounters {
  std::atomic<int> unary_calls{0};
  std::atomic<int> stream_calls{0};
  std::atomic<int> messages{0};
  std::atomic<int> messages_with_windows{0};  // tnear/tfar present
  std::atomic<int> messages_f64{0};           // directions_f64 (FORMATS.md §5.1)
  std::atomic<int> max_outstanding{0};        // stream: messages read minus answers written
  std::atomic<uint64_t> max_message_rays{0};
  std::atomic<int> answers{0};    // as unavailable_after counts them
  std::atomic<uint64_t> rays{0};  // of the answered ray messages
  std::atomic<int> camera_calls{0}, facet_query_calls{0}, get_facets_calls{0};
  // The first facet asked for by the last FacetQuery or GetFacets call: its first id, or the
  // range's first.
  std::atomic<uint64_t> last_first_facet{0};
};

// What the fake answers for facet `id`: sky view (rays_per_facet > 0), its standard error and
// rays, lit per sun direction; and its vertices (9 doubles).
void FakeFacetValues(uint64_t id, const mortar::v1::FacetQueryRequest& request,
                     mortar::v1::FacetValues& out);
void FakeFacetVertices(uint64_t id, mortar::v1::FacetBatch& out);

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
  grpc::Status IntersectAll(grpc::ServerContext*, const mortar::v1::RayBatch* request,
                            mortar::v1::MultiHitBatch* reply) override;
  grpc::Status IntersectAllStream(
      grpc::ServerContext*,
      grpc::ServerReaderWriter<mortar::v1::MultiHitBatch, mortar::v1::RayBatch>* stream) override;
  grpc::Status GetSceneInfo(grpc::ServerContext*, const mortar::v1::SceneInfoRequest*,
                            mortar::v1::SceneInfo* reply) override;
  grpc::Status GetStats(grpc::ServerContext*, const mortar::v1::StatsRequest*,
                        mortar::v1::ServerStats* reply) override;
  // fake_camera_facets.cc
  grpc::Status TraceCamera(grpc::ServerContext*, const mortar::v1::CameraRequest* request,
                           grpc::ServerWriter<mortar::v1::HitBatch>* writer) override;
  grpc::Status FacetQuery(grpc::ServerContext*, const mortar::v1::FacetQueryRequest* request,
                          grpc::ServerWriter<mortar::v1::FacetValues>* writer) override;
  grpc::Status GetFacets(grpc::ServerContext*, const mortar::v1::FacetRequest* request,
                         grpc::ServerWriter<mortar::v1::FacetBatch>* writer) override;

 private:
  // UNAVAILABLE once unavailable_after answers were given, else OK (counting one more answer
  // when `count`: the calls about the server rather than rays do not count).
  grpc::Status CountAnswer(bool count = true);
  grpc::Status Answer(const mortar::v1::RayBatch& request, mortar::v1::HitBatch* reply);
  grpc::Status Answer(const mortar::v1::RayBatch& request, mortar::v1::OcclusionBatch* reply);
  grpc::Status Answer(const mortar::v1::RayBatch& request, mortar::v1::MultiHitBatch* reply);
  template <typename Reply>
  grpc::Status Stream(grpc::ServerReaderWriter<Reply, mortar::v1::RayBatch>* stream);

  FakeBehaviour behaviour_;
  FakeCounters counters_;
};

// A grpc::Server on 127.0.0.1:<free port> with the service and the default health service.
class FakeServer {
 public:
  // On `port` (0: a free one).
  explicit FakeServer(FakeBehaviour behaviour = {}, int port = 0);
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
