#include "tests/client/fake_ray_service.h"

#include <grpcpp/health_check_service_interface.h>
#include <grpcpp/server_builder.h>

#include <algorithm>
#include <chrono>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/str_cat.h"
#include "common/hit_fields.h"

namespace mortar::testing {
namespace {

void AtLeast(std::atomic<int>& a, int v) {
  int cur = a.load();
  while (v > cur && !a.compare_exchange_weak(cur, v)) {
  }
}

grpc::Status CheckShape(const mortar::v1::RayBatch& r) {
  const int n = r.origins_size() / 3;
  const bool f64 = r.directions_f64_size() > 0;
  const int directions = f64 ? r.directions_f64_size() : r.directions_size();
  const int tnear = f64 ? r.tnear_f64_size() : r.tnear_size();
  const int tfar = f64 ? r.tfar_f64_size() : r.tfar_size();
  const bool mixed = f64 && (r.directions_size() || r.tnear_size() || r.tfar_size());
  if (r.origins_size() != 3 * n || directions != 3 * n || mixed || (tnear != 0 && tnear != n) ||
      (tfar != 0 && tfar != n)) {
    return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT, "fake: bad RayBatch shape");
  }
  return grpc::Status::OK;
}

}  // namespace

Ray IndexRay(uint64_t index) {
  Ray r;
  r.origin[0] = static_cast<double>(index);
  r.origin[1] = 0.5;
  r.origin[2] = -3;
  r.dir[2] = 1;
  return r;
}

grpc::Status FakeRayService::CountAnswer(bool count) {
  if (behaviour_.unavailable_after >= 0 && counters_.answers >= behaviour_.unavailable_after) {
    return grpc::Status(grpc::StatusCode::UNAVAILABLE, "fake: gone");
  }
  if (count) counters_.answers++;
  return grpc::Status::OK;
}

grpc::Status FakeRayService::Answer(const mortar::v1::RayBatch& r, mortar::v1::HitBatch* reply) {
  if (grpc::Status s = CheckShape(r); !s.ok()) return s;
  if (grpc::Status s = CountAnswer(); !s.ok()) return s;
  counters_.rays += static_cast<uint64_t>(r.origins_size() / 3);
  const int n = r.origins_size() / 3;
  const bool f64 = r.directions_f64_size() > 0;
  counters_.messages++;
  if (f64) counters_.messages_f64++;
  if (r.tnear_size() > 0 || r.tnear_f64_size() > 0) counters_.messages_with_windows++;
  // The ray's direction and window as sent, in f32 (u, v and the normal echo them).
  auto dir = [&](int k) { return f64 ? static_cast<float>(r.directions_f64(k)) : r.directions(k); };
  const bool has_tnear = f64 ? r.tnear_f64_size() > 0 : r.tnear_size() > 0;
  const bool has_tfar = f64 ? r.tfar_f64_size() > 0 : r.tfar_size() > 0;
  auto tnear = [&](int i) { return f64 ? static_cast<float>(r.tnear_f64(i)) : r.tnear(i); };
  auto tfar = [&](int i) {
    return f64 ? static_cast<float>(std::min(r.tfar_f64(i), 1e30)) : std::min(r.tfar(i), 1e30f);
  };
  if (uint64_t(n) > counters_.max_message_rays) counters_.max_message_rays = uint64_t(n);
  if (behaviour_.delay_ms > 0) {
    std::this_thread::sleep_for(std::chrono::milliseconds(behaviour_.delay_ms));
  }
  // Only the fields asked for (RayBatch.hit_fields), as the server does.
  const std::vector<std::string> names(r.hit_fields().paths().begin(),
                                       r.hit_fields().paths().end());
  const absl::StatusOr<uint32_t> fields = ParseHitFields(names, "hit_fields");
  if (!fields.ok()) {
    return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT, std::string(fields.status().message()));
  }
  for (int i = 0; i < n; ++i) {
    const double ox = r.origins(3 * i);
    if (ox == behaviour_.reject_ox) {
      return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT,
                          absl::StrCat("ray ", i, ": rejected by fake"));
    }
    const bool hit = r.origins(3 * i + 1) >= 0;
    if (*fields & kHitT) reply->add_t(hit ? ox : kInfinity);
    if (*fields & kHitFacet) reply->add_facet(hit ? static_cast<uint64_t>(ox) : kNoFacet);
    if (*fields & kHitU) reply->add_u(hit && has_tnear ? tnear(i) : 0.f);
    if (*fields & kHitV) reply->add_v(hit && has_tfar ? tfar(i) : 0.f);
    if (*fields & kHitNormals) {
      for (int k = 0; k < 3; ++k) reply->add_normals(hit ? dir(3 * i + k) : 0.f);
    }
  }
  if (behaviour_.drop_one_t && reply->t_size() > 0) reply->mutable_t()->RemoveLast();
  reply->mutable_stats()->set_rays(uint64_t(n));
  reply->mutable_stats()->set_chunk_visits(2 * uint64_t(n));
  reply->mutable_stats()->set_rounds(1);
  reply->mutable_stats()->set_ranks_used(3);
  return grpc::Status::OK;
}

grpc::Status FakeRayService::Answer(const mortar::v1::RayBatch& r,
                                    mortar::v1::OcclusionBatch* reply) {
  mortar::v1::HitBatch hits;
  if (grpc::Status s = Answer(r, &hits); !s.ok()) return s;
  std::string* bytes = reply->mutable_occluded();
  for (int i = 0; i < r.origins_size() / 3; ++i) {
    bytes->push_back(static_cast<uint64_t>(r.origins(3 * i)) % 2 == 1 ? 1 : 0);
  }
  if (behaviour_.drop_one_t && !bytes->empty()) bytes->pop_back();
  *reply->mutable_stats() = hits.stats();
  return grpc::Status::OK;
}

grpc::Status FakeRayService::Answer(const mortar::v1::RayBatch& r,
                                    mortar::v1::MultiHitBatch* reply) {
  if (grpc::Status s = CheckShape(r); !s.ok()) return s;
  if (grpc::Status s = CountAnswer(); !s.ok()) return s;
  const int n = r.origins_size() / 3;
  counters_.messages++;
  counters_.rays += static_cast<uint64_t>(n);
  mortar::v1::HitBatch* hits = reply->mutable_hits();
  for (int i = 0; i < n; ++i) {
    const double ox = r.origins(3 * i);
    const uint32_t crossings = static_cast<uint32_t>(static_cast<uint64_t>(ox) % 3);
    const uint32_t count = std::min(crossings, r.max_hits());
    reply->add_count(count);
    reply->mutable_more()->push_back(crossings > count ? 1 : 0);
    for (uint32_t k = 0; k < count; ++k) {
      hits->add_t(ox + k);
      hits->add_facet(10 * static_cast<uint64_t>(ox) + k);
      hits->add_u(0.25f);
      hits->add_v(0.5f);
      for (int c = 0; c < 3; ++c) hits->add_normals(c == 2 ? 1.f : 0.f);
    }
  }
  reply->mutable_stats()->set_rays(uint64_t(n));
  return grpc::Status::OK;
}

grpc::Status FakeRayService::Intersect(grpc::ServerContext*, const mortar::v1::RayBatch* request,
                                       mortar::v1::HitBatch* reply) {
  counters_.unary_calls++;
  return Answer(*request, reply);
}

grpc::Status FakeRayService::Occluded(grpc::ServerContext*, const mortar::v1::RayBatch* request,
                                      mortar::v1::OcclusionBatch* reply) {
  counters_.unary_calls++;
  return Answer(*request, reply);
}

template <typename Reply>
grpc::Status FakeRayService::Stream(grpc::ServerReaderWriter<Reply, mortar::v1::RayBatch>* stream) {
  counters_.stream_calls++;
  std::vector<mortar::v1::RayBatch> held;
  int read = 0, written = 0;
  mortar::v1::RayBatch request;
  bool more = true;
  while (more) {
    more = stream->Read(&request);
    if (more) {
      held.push_back(request);
      ++read;
      AtLeast(counters_.max_outstanding, read - written);
      if (read < behaviour_.hold_answers_until) continue;
    }
    for (const mortar::v1::RayBatch& r : held) {
      Reply reply;
      if (grpc::Status s = Answer(r, &reply); !s.ok()) return s;
      if (!stream->Write(reply)) return grpc::Status(grpc::StatusCode::UNAVAILABLE, "write");
      ++written;
    }
    held.clear();
  }
  return grpc::Status::OK;
}

grpc::Status FakeRayService::IntersectStream(
    grpc::ServerContext*,
    grpc::ServerReaderWriter<mortar::v1::HitBatch, mortar::v1::RayBatch>* stream) {
  return Stream(stream);
}

grpc::Status FakeRayService::OccludedStream(
    grpc::ServerContext*,
    grpc::ServerReaderWriter<mortar::v1::OcclusionBatch, mortar::v1::RayBatch>* stream) {
  return Stream(stream);
}

grpc::Status FakeRayService::IntersectAll(grpc::ServerContext*, const mortar::v1::RayBatch* request,
                                          mortar::v1::MultiHitBatch* reply) {
  counters_.unary_calls++;
  return Answer(*request, reply);
}

grpc::Status FakeRayService::IntersectAllStream(
    grpc::ServerContext*,
    grpc::ServerReaderWriter<mortar::v1::MultiHitBatch, mortar::v1::RayBatch>* stream) {
  return Stream(stream);
}

grpc::Status FakeRayService::GetStats(grpc::ServerContext*, const mortar::v1::StatsRequest*,
                                      mortar::v1::ServerStats* reply) {
  if (grpc::Status s = CountAnswer(false); !s.ok()) return s;
  reply->set_answered_by(behaviour_.rank);
  reply->set_uptime_seconds(1.5);
  mortar::v1::RankCounters* rank = reply->add_ranks();
  rank->set_rank(behaviour_.rank);
  rank->set_host("fake");
  rank->set_gateway(true);
  rank->set_rays_accepted(counters_.rays);
  return grpc::Status::OK;
}

grpc::Status FakeRayService::GetSceneInfo(grpc::ServerContext*, const mortar::v1::SceneInfoRequest*,
                                          mortar::v1::SceneInfo* reply) {
  if (grpc::Status s = CountAnswer(false); !s.ok()) return s;
  reply->set_facet_count(12);
  reply->set_vertex_count(8);
  reply->set_chunk_count(2);
  reply->set_ranks(3);
  reply->set_mesh_path("fake.mesh");
  reply->set_max_batch_rays(behaviour_.max_batch_rays);
  reply->set_max_message_bytes(behaviour_.max_message_bytes);
  reply->set_max_batch_hits(1 << 20);
  reply->set_max_hits(16);
  reply->mutable_mode()->set_vertex_frame("chunk-f32");
  return grpc::Status::OK;
}

FakeServer::FakeServer(FakeBehaviour behaviour, int port) : service_(behaviour) {
  grpc::EnableDefaultHealthCheckService(true);
  grpc::ServerBuilder builder;
  builder.AddListeningPort("127.0.0.1:" + std::to_string(port), grpc::InsecureServerCredentials(),
                           &port_);
  builder.RegisterService(&service_);
  builder.SetMaxReceiveMessageSize(256 << 20);
  server_ = builder.BuildAndStart();
}

FakeServer::~FakeServer() {
  if (server_) server_->Shutdown(std::chrono::system_clock::now() + std::chrono::seconds(2));
}

void FakeServer::SetServing(bool serving) {
  server_->GetHealthCheckService()->SetServingStatus("", serving);
}

}  // namespace mortar::testing
