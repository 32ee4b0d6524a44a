// mortard's API behaviour on one live server (small limits: --max-batch-rays 1000,
// --max-message-bytes 1 MiB): bad rays and batches, limits, empty batches, deadlines,
// cancellation, concurrent clients, and mortar-query end to end. Every error case is followed by
// a good request on the same server. A DRIVER test run at MORTAR_TEST_NP = 1, 2, 3.
#include <grpcpp/generic/generic_stub.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include <array>
#include <atomic>
#include <cmath>
#include <filesystem>
#include <limits>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "client/client.h"
#include "client/ray_files.h"
#include "mesh/mesh_reader.h"
#include "raycast/trace_item.h"
#include "tests/common/test_support.h"
#include "tests/raycast/raycast_test_util.h"
#include "tests/server/server_process.h"
#include "tests/server/server_test_util.h"
#include "tests/server/shared_server.h"

namespace mortar::testing {
namespace {

constexpr uint64_t kMaxBatchRays = 1000;
constexpr uint64_t kMaxMessageBytes = 1 << 20;
constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();
constexpr float kInf = std::numeric_limits<float>::infinity();

SharedServerEnvironment* const kEnv = AddSharedServer(
    new SharedServerEnvironment({{40, 1, 1, 1.0, {0, 0, 0}, 3},
                                 800,
                                 {"--max-batch-rays", std::to_string(kMaxBatchRays),
                                  "--max-message-bytes", std::to_string(kMaxMessageBytes)}}));

class ServerApi : public ::testing::Test {
 protected:
  void SetUp() override {
    if (kEnv->shared() == nullptr) GTEST_FAIL() << "the server did not start";
    channel_ = grpc::CreateChannel(server().address(), grpc::InsecureChannelCredentials());
    stub_ = v1::RayService::NewStub(channel_);
  }
  ServerProcess& server() { return *kEnv->shared()->server; }
  const MeshReference& reference() { return kEnv->shared()->reference; }

  static v1::RayBatch Batch(const std::vector<Ray>& rays) {
    v1::RayBatch b;
    for (const Ray& r : rays) {
      b.add_origins(r.origin[0]);
      b.add_origins(r.origin[1]);
      b.add_origins(r.origin[2]);
      b.add_directions(static_cast<float>(r.dir[0]));
      b.add_directions(static_cast<float>(r.dir[1]));
      b.add_directions(static_cast<float>(r.dir[2]));
      b.add_tnear(static_cast<float>(r.tnear));
      b.add_tfar(static_cast<float>(r.tfar));
    }
    return b;
  }

  grpc::Status RawIntersect(const v1::RayBatch& batch, v1::HitBatch& out, double deadline_s = 30) {
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() +
                         std::chrono::milliseconds(static_cast<int64_t>(deadline_s * 1000)));
    return stub_->Intersect(&context, batch, &out);
  }
  grpc::Status RawOccluded(const v1::RayBatch& batch, v1::OcclusionBatch& out) {
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(30));
    return stub_->Occluded(&context, batch, &out);
  }

  // A good request after an error: the server still answers, and correctly.
  void ExpectServerStillAnswers() {
    const std::vector<Ray> rays = DownRays(reference().bounds, 500, 99);
    absl::StatusOr<std::vector<Hit>> hits = server().client().Intersect(rays);
    ASSERT_TRUE(hits.ok()) << hits.status() << "\n" << server().Logs();
    size_t agree = 0;
    for (size_t i = 0; i < rays.size(); ++i) {
      const Hit ref = reference().tracer->Intersect(rays[i]);
      agree += ref.hit == (*hits)[i].hit && (!ref.hit || std::abs(ref.t - (*hits)[i].t) < kServedTTolerance);
    }
    EXPECT_GE(agree, rays.size() - 1);
  }

  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<v1::RayService::Stub> stub_;
};

// HitBatch.material on the wire (FORMATS.md §5.1): the generated landscape's materials, one per
// ray, the hit facet's, 2^32-1 on a miss; SceneInfo lists the names.
TEST_F(ServerApi, HitBatchCarriesEachHitsMaterialAndTheMissEncoding) {
  absl::StatusOr<mesh::MeshFile> file = mesh::MeshFile::Open(kEnv->shared()->mesh);
  ASSERT_TRUE(file.ok()) << file.status();
  ASSERT_TRUE(file->has_materials());
  std::vector<uint16_t> materials(file->header().facet_count);
  ASSERT_TRUE(file->ReadMaterials(0, materials.size(), materials.data()).ok());
  std::vector<Ray> rays = DownRays(reference().bounds, 300, 8);
  for (size_t i = 0; i < rays.size(); i += 3) rays[i].dir[2] = 1;  // up, into the sky: misses
  v1::HitBatch hits;
  ASSERT_TRUE(RawIntersect(Batch(rays), hits).ok());
  ASSERT_EQ(hits.material_size(), 300);
  size_t missed = 0;
  for (int i = 0; i < 300; ++i) {
    if (hits.facet(i) == kNoFacet) {
      ++missed;
      EXPECT_EQ(hits.material(i), 0xFFFFFFFFu) << "ray " << i;
    } else {
      EXPECT_EQ(hits.material(i), materials[hits.facet(i)]) << "ray " << i;
    }
  }
  EXPECT_GE(missed, 100u);
  EXPECT_LT(missed, 300u);
  v1::SceneInfo info;
  grpc::ClientContext context;
  ASSERT_TRUE(stub_->GetSceneInfo(&context, v1::SceneInfoRequest(), &info).ok());
  ASSERT_EQ(info.materials_size(), 4);
  EXPECT_EQ(info.materials(0), "soil");
  EXPECT_EQ(info.materials(3), "leaf");
}

// RayBatch.hit_fields (FORMATS.md §5.1): only the named fields come back, with the values of a
// full answer, unary and streamed; an unknown name is INVALID_ARGUMENT naming it, on Occluded too.
TEST_F(ServerApi, HitFieldsFillOnlyTheFieldsAskedFor) {
  std::vector<Ray> rays = DownRays(reference().bounds, 600, 12);
  for (size_t i = 0; i < rays.size(); i += 4) rays[i].dir[2] = 1;  // misses
  v1::HitBatch full, some;
  ASSERT_TRUE(RawIntersect(Batch(rays), full).ok());
  v1::RayBatch batch = Batch(rays);
  batch.mutable_hit_fields()->add_paths("facet");
  batch.mutable_hit_fields()->add_paths("t");
  ASSERT_TRUE(RawIntersect(batch, some).ok());
  ASSERT_EQ(some.t_size(), 600);
  ASSERT_EQ(some.facet_size(), 600);
  EXPECT_EQ(some.u_size() + some.v_size() + some.normals_size() + some.material_size(), 0);
  for (int i = 0; i < 600; ++i) {
    ASSERT_EQ(some.facet(i), full.facet(i)) << "ray " << i;
    ASSERT_EQ(some.t(i), full.t(i)) << "ray " << i;
  }
  EXPECT_LT(some.ByteSizeLong(), full.ByteSizeLong() / 2);
  EXPECT_EQ(some.stats().rays(), 600u);  // the statistics always come

  // Through the client library, streamed in messages of 128 rays.
  client::ClientOptions options;
  options.target = server().address();
  options.max_rays_per_message = 128;
  options.hit_fields = kHitFacet | kHitMaterial;
  absl::StatusOr<std::unique_ptr<client::Client>> c = client::Client::Connect(options);
  ASSERT_TRUE(c.ok()) << c.status();
  absl::StatusOr<std::vector<Hit>> hits = (*c)->Intersect(rays);
  ASSERT_TRUE(hits.ok()) << hits.status();
  for (size_t i = 0; i < rays.size(); ++i) {
    const Hit& h = (*hits)[i];
    ASSERT_EQ(h.facet, full.facet(static_cast<int>(i))) << "ray " << i;
    ASSERT_EQ(h.hit, h.facet != kNoFacet);
    if (h.hit) {
      ASSERT_EQ(uint32_t{h.material}, full.material(static_cast<int>(i))) << "ray " << i;
    }
    ASSERT_EQ(h.t, kInfinity) << "not asked for";
  }

  batch.mutable_hit_fields()->add_paths("normal");
  v1::HitBatch none;
  grpc::Status st = RawIntersect(batch, none);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_EQ(st.error_message(),
            "hit_fields: 'normal' is not a HitBatch field (t, facet, u, v, normals, material)");
  v1::OcclusionBatch occluded;
  st = RawOccluded(batch, occluded);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << st.error_message();
  ExpectServerStillAnswers();
}

// --- Bad rays: INVALID_ARGUMENT naming the first bad ray, from both unary RPCs ---

struct BadRayCase {
  const char* name;
  void (*spoil)(Ray&);
};

class ServerBadRay : public ServerApi, public ::testing::WithParamInterface<BadRayCase> {};

TEST_P(ServerBadRay, IsInvalidArgumentNamingTheRayThenServerAnswers) {
  std::vector<Ray> rays = DownRays(reference().bounds, 100, 5);
  GetParam().spoil(rays[37]);
  GetParam().spoil(rays[60]);  // a later bad ray must not be the one named
  v1::HitBatch hits;
  grpc::Status st = RawIntersect(Batch(rays), hits);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << st.error_message();
  EXPECT_NE(st.error_message().find("ray 37"), std::string::npos) << st.error_message();
  EXPECT_EQ(st.error_message().find("ray 60"), std::string::npos) << st.error_message();
  v1::OcclusionBatch occluded;
  st = RawOccluded(Batch(rays), occluded);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << st.error_message();
  EXPECT_NE(st.error_message().find("ray 37"), std::string::npos) << st.error_message();
  // Through the client library too (the same status, unchanged).
  absl::StatusOr<std::vector<Hit>> c = server().client().Intersect(rays);
  EXPECT_EQ(c.status().code(), absl::StatusCode::kInvalidArgument) << c.status();
  ExpectServerStillAnswers();
}

INSTANTIATE_TEST_SUITE_P(
    Cases, ServerBadRay,
    ::testing::Values(
        BadRayCase{"NanOrigin", [](Ray& r) { r.origin[1] = std::nan(""); }},
        BadRayCase{"InfOrigin", [](Ray& r) { r.origin[2] = -kInfinity; }},
        BadRayCase{"NanDirection", [](Ray& r) { r.dir[0] = kNaN; }},
        BadRayCase{"InfDirection", [](Ray& r) { r.dir[2] = kInf; }},
        BadRayCase{"ZeroDirection", [](Ray& r) { r.dir[0] = r.dir[1] = r.dir[2] = 0; }},
        BadRayCase{"NegativeTnear", [](Ray& r) { r.tnear = -1; }},
        BadRayCase{"TnearAboveTfar", [](Ray& r) { r.tnear = 5, r.tfar = 4; }},
        BadRayCase{"NanTfar", [](Ray& r) { r.tfar = kNaN; }},
        BadRayCase{"InfTnear", [](Ray& r) { r.tnear = kInf; }}),
    [](const ::testing::TestParamInfo<BadRayCase>& p) { return std::string(p.param.name); });

// --- Malformed batches and limits ---

TEST_F(ServerApi, MismatchedArrayLengthsAreInvalidArgument) {
  const v1::RayBatch good = Batch(DownRays(reference().bounds, 10, 6));
  std::vector<v1::RayBatch> bad(5, good);
  bad[0].mutable_directions()->RemoveLast();             // 29 direction values for 10 rays
  bad[1].mutable_origins()->RemoveLast();                // origins not a multiple of 3
  bad[2].mutable_tnear()->RemoveLast();                  // 9 tnear for 10 rays
  bad[3].add_tfar(1.0f);                                 // 11 tfar for 10 rays
  for (int k = 0; k < 3; ++k) bad[4].add_directions(0);  // 11 directions, 10 origins
  for (size_t i = 0; i < bad.size(); ++i) {
    v1::HitBatch hits;
    const grpc::Status st = RawIntersect(bad[i], hits);
    EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT)
        << "case " << i << ": " << st.error_message();
  }
  v1::HitBatch hits;
  const grpc::Status st = RawIntersect(good, hits);
  ASSERT_TRUE(st.ok()) << st.error_message();
  EXPECT_EQ(hits.t_size(), 10);
  // Empty tnear/tfar mean the defaults.
  v1::RayBatch defaults = good;
  defaults.clear_tnear();
  defaults.clear_tfar();
  v1::HitBatch default_hits;
  ASSERT_TRUE(RawIntersect(defaults, default_hits).ok());
  EXPECT_EQ(default_hits.t_size(), 10);
  ExpectServerStillAnswers();
}

TEST_F(ServerApi, BatchOverMaxBatchRaysIsResourceExhaustedNamingTheLimit) {
  const std::vector<Ray> rays = DownRays(reference().bounds, kMaxBatchRays + 1, 7);
  v1::HitBatch hits;
  grpc::Status st = RawIntersect(Batch(rays), hits);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED) << st.error_message();
  EXPECT_NE(st.error_message().find(std::to_string(kMaxBatchRays)), std::string::npos)
      << st.error_message();
  // Exactly the limit is fine, and the client library splits larger inputs on its own.
  const std::vector<Ray> at_limit(rays.begin(), rays.begin() + kMaxBatchRays);
  st = RawIntersect(Batch(at_limit), hits);
  EXPECT_TRUE(st.ok()) << st.error_message();
  EXPECT_EQ(hits.t_size(), static_cast<int>(kMaxBatchRays));
  absl::StatusOr<std::vector<Hit>> split = server().client().Intersect(rays);
  ASSERT_TRUE(split.ok()) << split.status();
  EXPECT_EQ(split->size(), rays.size());
  ExpectServerStillAnswers();
}

TEST_F(ServerApi, MessageOverMaxMessageBytesIsResourceExhausted) {
  // 10 rays, but padded past 1 MiB with an unknown field (proto3 keeps and counts it).
  v1::RayBatch batch = Batch(DownRays(reference().bounds, 10, 8));
  batch.GetReflection()->MutableUnknownFields(&batch)->AddLengthDelimited(
      99, std::string(kMaxMessageBytes + 100, 'x'));
  ASSERT_GT(batch.ByteSizeLong(), kMaxMessageBytes);
  v1::HitBatch hits;
  const grpc::Status st = RawIntersect(batch, hits);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED) << st.error_message();
  ExpectServerStillAnswers();
}

// Server reflection, through a generic call with a hand-encoded ServerReflectionRequest
// {list_services: ""} (field 7, length 0): libgrpc++_reflection ships no client headers.
TEST_F(ServerApi, ReflectionListsTheRayServiceAndHealth) {
  grpc::GenericStub generic(channel_);
  grpc::CompletionQueue cq;
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(30));
  auto call = generic.PrepareCall(
      &context, "/grpc.reflection.v1alpha.ServerReflection/ServerReflectionInfo", &cq);
  void* tag = nullptr;
  bool ok = false;
  auto step = [&](intptr_t want) {
    ASSERT_TRUE(cq.Next(&tag, &ok));
    EXPECT_EQ(reinterpret_cast<intptr_t>(tag), want);
  };
  call->StartCall(reinterpret_cast<void*>(1));
  step(1);
  ASSERT_TRUE(ok);
  const char request[] = {0x3a, 0x00};
  grpc::Slice slice(request, sizeof(request));
  grpc::ByteBuffer out(&slice, 1);
  call->Write(out, reinterpret_cast<void*>(2));
  step(2);
  ASSERT_TRUE(ok);
  grpc::ByteBuffer in;
  call->Read(&in, reinterpret_cast<void*>(3));
  step(3);
  ASSERT_TRUE(ok) << "no reflection answer";
  std::vector<grpc::Slice> slices;
  ASSERT_TRUE(in.Dump(&slices).ok());
  std::string answer;
  for (const grpc::Slice& s : slices)
    answer.append(reinterpret_cast<const char*>(s.begin()), s.size());
  EXPECT_NE(answer.find("mortar.v1.RayService"), std::string::npos);
  EXPECT_NE(answer.find("grpc.health.v1.Health"), std::string::npos);
  call->WritesDone(reinterpret_cast<void*>(4));
  step(4);
  grpc::Status status;
  call->Finish(&status, reinterpret_cast<void*>(5));
  step(5);
  EXPECT_TRUE(status.ok()) << status.error_message();
  cq.Shutdown();
  while (cq.Next(&tag, &ok)) {
  }
}

// GetStats' counters are counts the engine keeps, not estimates: one Intersect call's rays, once
// every rank's heartbeat has brought its figures (polled until two answers a beat apart agree).
TEST_F(ServerApi, GetStatsCountsOneCallsRaysOnEveryRank) {
  auto stats = [&] {
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(30));
    v1::ServerStats out;
    const grpc::Status status = stub_->GetStats(&context, v1::StatsRequest(), &out);
    EXPECT_TRUE(status.ok()) << status.error_message();
    return out;
  };
  auto rays_of = [](const v1::ServerStats& s) {
    std::vector<std::array<uint64_t, 4>> rays;
    for (const v1::RankCounters& r : s.ranks()) {
      rays.push_back({r.rays_accepted(), r.rays_traced(), r.rays_forwarded(), r.answers_sent()});
    }
    return rays;
  };
  auto settled = [&] {
    v1::ServerStats last = stats();
    for (int tries = 0; tries < 100; ++tries) {
      std::this_thread::sleep_for(std::chrono::milliseconds(600));  // a beat is 0.5 s here
      v1::ServerStats now = stats();
      if (rays_of(now) == rays_of(last)) return now;
      last = std::move(now);
    }
    ADD_FAILURE() << "the counters never settled: " << last.DebugString();
    return last;
  };
  const v1::ServerStats before = settled();
  ASSERT_EQ(before.ranks_size(), TestNp());
  const size_t n = 900;
  const std::vector<Ray> rays = DownRays(reference().bounds, n, 7);
  size_t hits = 0;
  for (const Ray& ray : rays) hits += reference().tracer->Intersect(ray).hit;
  ASSERT_TRUE(server().client().Intersect(rays).ok());
  const v1::ServerStats after = settled();
  ASSERT_EQ(after.ranks_size(), TestNp());
  EXPECT_EQ(after.answered_by(), 0u);
  uint64_t traced = 0, traced_elsewhere = 0, answers_elsewhere = 0, forwarded = 0;
  for (int r = 0; r < TestNp(); ++r) {
    const v1::RankCounters& a = after.ranks(r);
    const v1::RankCounters& b = before.ranks(r);
    EXPECT_EQ(a.rank(), static_cast<uint32_t>(r));
    EXPECT_FALSE(a.host().empty());
    EXPECT_EQ(a.gateway(), r == 0);
    EXPECT_EQ(a.mpi_bytes_sent_off_host(), 0u) << "one host";
    EXPECT_GE(a.mpi_bytes_sent(), b.mpi_bytes_sent());
    traced += a.rays_traced() - b.rays_traced();
    forwarded += a.rays_forwarded() - b.rays_forwarded();
    if (r == 0) continue;
    EXPECT_EQ(a.rays_accepted(), b.rays_accepted()) << "rank " << r << " is no gateway";
    traced_elsewhere += a.rays_traced() - b.rays_traced();
    answers_elsewhere += a.answers_sent() - b.answers_sent();
  }
  const v1::RankCounters& a0 = after.ranks(0);
  const v1::RankCounters& b0 = before.ranks(0);
  EXPECT_EQ(a0.rays_accepted() - b0.rays_accepted(), n);
  EXPECT_GE(traced, hits) << "every ray that hits is traced at least once";
  // Every trace on another rank is of a ray sent there; every ray sent is traced.
  EXPECT_LE(traced_elsewhere, forwarded);
  EXPECT_GE(traced, forwarded);
  EXPECT_LE(answers_elsewhere, n) << "a ray is answered once";
  if (TestNp() == 1) {
    EXPECT_EQ(forwarded, 0u);
    EXPECT_EQ(answers_elsewhere, 0u);
  } else {
    EXPECT_GT(forwarded, 0u);
    EXPECT_GT(answers_elsewhere, 0u);
    EXPECT_GE(a0.mpi_bytes_sent() - b0.mpi_bytes_sent(),
              (a0.rays_forwarded() - b0.rays_forwarded()) * sizeof(raycast::TraceItem));
  }
}

TEST_F(ServerApi, EmptyBatchGetsAnEmptyAnswer) {
  v1::HitBatch hits;
  grpc::Status st = RawIntersect(v1::RayBatch(), hits);
  ASSERT_TRUE(st.ok()) << st.error_message();
  EXPECT_EQ(hits.t_size(), 0);
  EXPECT_EQ(hits.facet_size(), 0);
  v1::OcclusionBatch occluded;
  st = RawOccluded(v1::RayBatch(), occluded);
  ASSERT_TRUE(st.ok()) << st.error_message();
  EXPECT_TRUE(occluded.occluded().empty());
  absl::StatusOr<std::vector<Hit>> c = server().client().Intersect({});
  ASSERT_TRUE(c.ok()) << c.status();
  EXPECT_TRUE(c->empty());
  ExpectServerStillAnswers();
}

// --- Deadlines, cancellation, concurrency ---

TEST_F(ServerApi, StreamPastItsDeadlineIsDeadlineExceeded) {
  // The message size is given, so no SceneInfo call has to beat the 1 ms deadline first.
  std::unique_ptr<client::Client> c =
      server().Connect(/*deadline_seconds=*/0.001, /*max_rays_per_message=*/kMaxBatchRays);
  ASSERT_NE(c, nullptr);
  const std::vector<Ray> block = DownRays(reference().bounds, 1 << 16, 9);
  size_t blocks = 0;  // 2M rays in all
  const absl::Status st = c->IntersectBlocks(
      [&]() -> absl::StatusOr<std::span<const Ray>> {
        if (blocks++ == 32) return std::span<const Ray>();
        return std::span<const Ray>(block);
      },
      [](std::span<const Hit>) { return absl::OkStatus(); });
  EXPECT_EQ(st.code(), absl::StatusCode::kDeadlineExceeded) << st;
  ExpectServerStillAnswers();
}

TEST_F(ServerApi, CancelledStreamIsCancelledAndServerGoesOn) {
  grpc::ClientContext context;
  auto stream = stub_->IntersectStream(&context);
  const v1::RayBatch batch = Batch(DownRays(reference().bounds, kMaxBatchRays, 10));
  std::atomic<int> written{0};
  std::thread writer([&] {
    while (written.load() < 5000 && stream->Write(batch)) written.fetch_add(1);
  });
  v1::HitBatch answer;
  ASSERT_TRUE(stream->Read(&answer));  // the call is under way
  EXPECT_EQ(answer.t_size(), static_cast<int>(kMaxBatchRays));
  context.TryCancel();
  while (stream->Read(&answer)) {
  }
  writer.join();
  const grpc::Status st = stream->Finish();
  EXPECT_EQ(st.error_code(), grpc::StatusCode::CANCELLED) << st.error_message();
  EXPECT_LT(written.load(), 5000);
  ExpectServerStillAnswers();
}

// A refused batch ends the stream with its own status, naming the ray, even while the client
// is still writing (a handler blocked in Read could only cancel the call), after the answers of
// the batches before it, in order.
TEST_F(ServerApi, ABadBatchEndsAStreamWithItsStatusWhileTheClientStillWrites) {
  for (bool occluded : {false, true}) {
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(60));
    const v1::RayBatch good = Batch(DownRays(reference().bounds, 1000, 11));
    v1::RayBatch bad = good;
    bad.set_directions(3 * 17 + 2, std::nanf(""));
    std::atomic<bool> stop{false};
    int answers = 0;
    grpc::Status st;
    auto run = [&](auto& stream, auto answer) {
      std::thread writer([&] {
        for (int k = 0; !stop.load() && stream->Write(k == 3 ? bad : good); ++k) {
        }
      });
      while (stream->Read(&answer)) ++answers;
      stop.store(true);
      writer.join();
      st = stream->Finish();
    };
    if (occluded) {
      auto stream = stub_->OccludedStream(&context);
      run(stream, v1::OcclusionBatch());
    } else {
      auto stream = stub_->IntersectStream(&context);
      run(stream, v1::HitBatch());
    }
    EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << st.error_message();
    EXPECT_NE(st.error_message().find("ray 17: dir[2] = nan"), std::string::npos)
        << st.error_message();
    EXPECT_EQ(answers, 3) << "the answers of the three good batches before it";
  }
  ExpectServerStillAnswers();
}

TEST_F(ServerApi, ConcurrentClientsGetTheSameAnswersAsOneAtATime) {
  constexpr int kThreads = 6, kCalls = 3;
  std::vector<std::vector<Ray>> rays(kThreads);
  std::vector<std::vector<Hit>> expected_hits(kThreads);
  std::vector<std::vector<uint8_t>> expected_occluded(kThreads);
  for (int t = 0; t < kThreads; ++t) {
    rays[t] = raycast::testing::LandscapeRays(reference().bounds, 2500, 100 + t);
    absl::StatusOr<std::vector<Hit>> h = server().client().Intersect(rays[t]);
    absl::StatusOr<std::vector<uint8_t>> o = server().client().Occluded(rays[t]);
    ASSERT_TRUE(h.ok() && o.ok()) << h.status() << o.status();
    expected_hits[t] = std::move(*h);
    expected_occluded[t] = std::move(*o);
    const std::vector<Hit> ref = raycast::testing::ReferenceHits(
        *reference().tracer, raycast::testing::LandscapeRays(reference().bounds, 2500, 100 + t));
    size_t mismatch = 0;
    for (size_t i = 0; i < ref.size(); ++i) mismatch += ref[i].hit != expected_hits[t][i].hit;
    EXPECT_LE(mismatch, ref.size() / 1000);
  }
  std::atomic<int> failures{0};
  std::vector<std::thread> threads;
  for (int t = 0; t < kThreads; ++t) {
    threads.emplace_back([&, t] {
      std::unique_ptr<client::Client> c = server().Connect(60);
      if (c == nullptr) return (void)failures.fetch_add(1);
      for (int k = 0; k < kCalls; ++k) {
        absl::StatusOr<std::vector<Hit>> h = c->Intersect(rays[t]);
        if (!h.ok() || FirstDifference(*h, expected_hits[t]) != -1) failures++;
        absl::StatusOr<std::vector<uint8_t>> o = c->Occluded(rays[t]);
        if (!o.ok() || *o != expected_occluded[t]) failures++;
      }
    });
  }
  for (std::thread& t : threads) t.join();
  EXPECT_EQ(failures.load(), 0);
}

// --- mortar-query against the live server ---

CommandResult Query(const std::vector<std::string>& args) {
  std::vector<std::string> argv = {ToolPath("mortar-query")};
  argv.insert(argv.end(), args.begin(), args.end());
  return RunCommand(argv, 60);
}

std::vector<uint8_t> ReadOcclusionCsv(const std::string& path) {
  std::istringstream in(ReadFileBytes(path));
  std::string line;
  std::vector<uint8_t> out;
  std::getline(in, line);  // header
  while (std::getline(in, line)) {
    if (!line.empty()) out.push_back(line.substr(line.find(',') + 1) == "1");
  }
  return out;
}

TEST_F(ServerApi, MortarQueryIntersectCsvAndBinaryMatchTheClientLibrary) {
  const std::vector<Ray> rays =
      raycast::testing::LandscapeRays(reference().bounds, 2500, 11);
  absl::StatusOr<std::vector<Hit>> expected = server().client().Intersect(rays);
  ASSERT_TRUE(expected.ok()) << expected.status();
  TempDir dir;
  for (const char* ext : {"csv", "rays"}) {
    const std::string in = dir.File(std::string("in.") + ext);
    const std::string out =
        dir.File(std::string("out.") + (ext == std::string("csv") ? "csv" : "hits"));
    ASSERT_TRUE(client::WriteAllRays(in, rays).ok());
    const CommandResult r =
        Query({"--server", server().address(), "intersect", "--rays", in, "--out", out});
    ASSERT_EQ(r.exit_code, 0) << r.output;
    absl::StatusOr<std::vector<Hit>> got = client::ReadAllHits(out);
    ASSERT_TRUE(got.ok()) << got.status();
    // The text ray file round-trips exactly (origins %.17g, directions and windows in shortest
    // exact text), so both match bit for bit.
    const int64_t diff = FirstDifference(*got, *expected);
    EXPECT_EQ(diff, -1) << ext << " ray " << diff;
  }
}

TEST_F(ServerApi, MortarQueryOccludedMatchesTheClientLibrary) {
  const std::vector<Ray> rays =
      raycast::testing::LandscapeRays(reference().bounds, 1500, 12);
  absl::StatusOr<std::vector<uint8_t>> expected = server().client().Occluded(rays);
  ASSERT_TRUE(expected.ok()) << expected.status();
  TempDir dir;
  ASSERT_TRUE(client::WriteAllRays(dir.File("in.rays"), rays).ok());
  CommandResult r = Query({"--server", server().address(), "occluded", "--rays",
                           dir.File("in.rays"), "--out", dir.File("occ.csv")});
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_EQ(ReadOcclusionCsv(dir.File("occ.csv")), *expected);
  r = Query({"--server", server().address(), "occluded", "--rays", dir.File("in.rays"), "--out",
             dir.File("occ.bin")});
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const std::string bin = ReadFileBytes(dir.File("occ.bin"));
  ASSERT_GE(bin.size(), expected->size());
  EXPECT_EQ(std::vector<uint8_t>(bin.end() - static_cast<long>(expected->size()), bin.end()),
            *expected);
}

TEST_F(ServerApi, MortarQueryOneRayPrintsTheHit) {
  const std::array<double, 6>& b = reference().bounds;
  // Off the grid's vertices and edges: a ray through a shared vertex may leak in Embree's f32.
  const double x = 0.5 * (b[0] + b[3]) + 0.37, y = 0.5 * (b[1] + b[4]) + 0.21, z = b[5] + 10;
  Ray ray;
  ray.origin[0] = x, ray.origin[1] = y, ray.origin[2] = z, ray.dir[2] = -1;
  absl::StatusOr<std::vector<Hit>> expected =
      server().client().Intersect(std::vector<Ray>{ray});
  ASSERT_TRUE(expected.ok()) << expected.status();
  ASSERT_TRUE((*expected)[0].hit);
  char text[256];
  std::snprintf(text, sizeof text, "%.17g,%.17g,%.17g,0,0,-1", x, y, z);
  CommandResult r = Query({"--server", server().address(), "intersect", "--ray", text});
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("hit"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("facet   " + std::to_string((*expected)[0].facet)), std::string::npos)
      << r.output;
  r = Query({"--server", server().address(), "occluded", "--ray", text});
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("occluded"), std::string::npos);
  EXPECT_EQ(r.output.find("not occluded"), std::string::npos) << r.output;
  std::snprintf(text, sizeof text, "%.17g,%.17g,%.17g,0,0,1", x, y, z);  // upwards: a miss
  r = Query({"--server", server().address(), "intersect", "--ray", text});
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("miss"), std::string::npos) << r.output;
}

uint64_t JsonU64(const nlohmann::json& j) {
  return j.is_string() ? std::stoull(j.get<std::string>()) : j.get<uint64_t>();
}

TEST_F(ServerApi, MortarQueryInfoPrintsSceneInfoJson) {
  const CommandResult r = Query({"--server", server().address(), "info"});
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const nlohmann::json j = nlohmann::json::parse(r.output, nullptr, /*allow_exceptions=*/false);
  ASSERT_FALSE(j.is_discarded()) << r.output;
  EXPECT_EQ(JsonU64(j.at("facet_count")), reference().facet_count);
  EXPECT_GT(JsonU64(j.at("chunk_count")), 1u);
  EXPECT_EQ(JsonU64(j.at("chunk_count")), j.at("chunks").size());
  EXPECT_EQ(JsonU64(j.at("ranks")), static_cast<uint64_t>(TestNp()));
  EXPECT_EQ(JsonU64(j.at("max_batch_rays")), kMaxBatchRays);
}

TEST_F(ServerApi, MortarQueryExitsThreeWithTheServersMessageOnRejectedRays) {
  TempDir dir;
  const std::string in = dir.File("bad.csv");
  WriteFileBytes(in, "0,0,50,0,0,-1\n1,1,50,0,0,-1\n2,2,50,0,0,0\n");  // ray 2: zero direction
  const CommandResult r = Query(
      {"--server", server().address(), "intersect", "--rays", in, "--out", dir.File("o.csv")});
  EXPECT_EQ(r.exit_code, 3) << r.output;
  EXPECT_NE(r.output.find("INVALID_ARGUMENT"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("ray 2"), std::string::npos) << r.output;
  EXPECT_FALSE(std::filesystem::exists(dir.File("o.csv")));
  ExpectServerStillAnswers();
}

TEST_F(ServerApi, MortarQueryExitsTwoOnUsageErrors) {
  const std::string addr = server().address();
  TempDir dir;
  WriteFileBytes(dir.File("in.csv"), "0,0,50,0,0,-1\n");
  const std::vector<std::vector<std::string>> cases = {
      {},                                                 // no subcommand
      {"--server", addr, "frobnicate"},                   // unknown subcommand
      {"--server", addr, "intersect"},                    // neither --rays nor --ray
      {"--server", addr, "intersect", "--ray", "1,2,3"},  // too few fields
      {"--server", addr, "intersect", "--rays", dir.File("missing.csv"), "--out",
       dir.File("o.csv")},  // no such file
      {"--server", addr, "intersect", "--rays", dir.File("in.csv"), "--out",
       dir.File("o.txt")},  // unknown extension
      {"--server", addr, "intersect", "--ray", "0,0,1,0,0,-1", "--rays", dir.File("in.csv")},
  };
  for (const auto& args : cases) {
    const CommandResult r = Query(args);
    std::string joined;
    for (const std::string& a : args) joined += a + " ";
    EXPECT_EQ(r.exit_code, 2) << joined << "\n" << r.output;
  }
}

}  // namespace
}  // namespace mortar::testing
