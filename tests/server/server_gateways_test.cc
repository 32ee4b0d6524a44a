// Gateways (server/startup/gateway_plan.h): with --gateways all every rank serves gRPC, and each
// answers every call bit for bit as rank 0 does; SceneInfo.gateways lists them; a stop asked of
// any rank drains every gateway, calls in flight on each finishing, and every rank exits 0. On
// one host --gateways node is rank 0 alone. A DRIVER test run at MORTAR_TEST_NP = 2, 3.
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>
#include <signal.h>

#include <algorithm>
#include <cstring>
#include <string>
#include <thread>
#include <vector>

#include "client/client.h"
#include "tests/common/test_support.h"
#include "tests/raycast/raycast_test_util.h"
#include "tests/server/server_process.h"
#include "tests/server/server_test_util.h"

namespace mortar::testing {
namespace {

constexpr double kStopTimeoutS = 60;
const LandscapeSpec kSmall = {30, 1, 1, 1.0, {0, 0, 0}, 5};

bool SameHit(const Hit& a, const Hit& b) {
  return std::memcmp(&a.t, &b.t, sizeof(double)) == 0 && a.facet == b.facet &&
         std::memcmp(&a.u, &b.u, sizeof(float)) == 0 &&
         std::memcmp(&a.v, &b.v, sizeof(float)) == 0 &&
         std::memcmp(a.normal, b.normal, sizeof(a.normal)) == 0 && a.material == b.material &&
         a.hit == b.hit;
}

size_t CountDifferent(const std::vector<Hit>& a, const std::vector<Hit>& b) {
  if (a.size() != b.size()) return std::max(a.size(), b.size());
  size_t different = 0;
  for (size_t i = 0; i < a.size(); ++i) different += !SameHit(a[i], b[i]);
  return different;
}

// Every answer of one gateway, to compare with another's.
struct Answers {
  std::string info;
  std::vector<Hit> hits, camera, all_hits;
  std::vector<uint8_t> occluded;
  std::vector<uint32_t> all_counts;
  std::vector<double> skyview;
  uint32_t answered_by = 0;
};

class ServerGateways : public ::testing::Test {
 protected:
  void SetUp() override {
    mesh_ = dir_.File("small.mesh");
    absl::StatusOr<MeshReference> ref = WriteLandscapeAndReference(kSmall, mesh_);
    ASSERT_TRUE(ref.ok()) << ref.status();
    reference_ = std::move(*ref);
  }

  ServerConfig Config(const std::string& gateways) const {
    ServerConfig c;
    c.np = TestNp();
    c.mesh = mesh_;
    c.min_facets_per_chunk = 300;
    c.extra_args = {"--gateways", gateways};
    return c;
  }

  static std::unique_ptr<client::Client> ClientOf(const std::string& address) {
    client::ClientOptions options;
    options.target = address;
    options.deadline_seconds = 120;
    absl::StatusOr<std::unique_ptr<client::Client>> c = client::Client::Connect(options);
    EXPECT_TRUE(c.ok()) << c.status();
    if (!c.ok()) return nullptr;
    EXPECT_TRUE((*c)->WaitForServing(60).ok()) << address;
    return *std::move(c);
  }

  Answers AskEverything(const std::string& address) {
    Answers out;
    std::unique_ptr<client::Client> c = ClientOf(address);
    if (c == nullptr) return out;
    absl::StatusOr<v1::SceneInfo> info = c->GetSceneInfo();
    EXPECT_TRUE(info.ok()) << info.status();
    if (info.ok()) out.info = info->SerializeAsString();
    const std::vector<Ray> rays = MixedRays(reference_, 1500, 3);
    absl::StatusOr<std::vector<Hit>> hits = c->Intersect(rays);
    EXPECT_TRUE(hits.ok()) << hits.status();
    if (hits.ok()) out.hits = *hits;
    absl::StatusOr<std::vector<uint8_t>> occluded = c->Occluded(rays);
    EXPECT_TRUE(occluded.ok()) << occluded.status();
    if (occluded.ok()) out.occluded = *occluded;
    absl::StatusOr<client::MultiHits> all = c->IntersectAll(rays, 4);
    EXPECT_TRUE(all.ok()) << all.status();
    if (all.ok()) {
      out.all_counts = all->count;
      out.all_hits = all->hits;
    }
    CameraSpec camera;
    const auto& b = reference_.bounds;
    camera.eye = {b[0] - 5, b[1] - 5, b[5] + 20};
    camera.look_at = {(b[0] + b[3]) / 2, (b[1] + b[4]) / 2, b[2]};
    camera.width = 96;
    camera.height = 64;
    out.camera.resize(camera.width * camera.height);
    const absl::Status traced = c->TraceCamera(camera, out.camera);
    EXPECT_TRUE(traced.ok()) << traced;
    v1::FacetQueryRequest query;
    query.set_first(0);
    query.set_count(200);
    query.set_rays_per_facet(64);
    const absl::Status sky = c->FacetQuery(query, [&](const v1::FacetValues& values) {
      out.skyview.insert(out.skyview.end(), values.skyview().begin(), values.skyview().end());
      return absl::OkStatus();
    });
    EXPECT_TRUE(sky.ok()) << sky;
    auto channel = grpc::CreateChannel(address, grpc::InsecureChannelCredentials());
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(30));
    v1::ServerStats stats;
    const grpc::Status got = v1::RayService::NewStub(channel)->GetStats(&context, {}, &stats);
    EXPECT_TRUE(got.ok()) << got.error_message();
    out.answered_by = stats.answered_by();
    return out;
  }

  TempDir dir_;
  std::string mesh_;
  MeshReference reference_;
};

TEST_F(ServerGateways, EveryRankAnswersEveryCallAsRank0Does) {
  ServerProcess server(Config("all"), dir_.path());
  std::string error;
  ASSERT_TRUE(server.StartServing(error)) << error;
  absl::StatusOr<v1::SceneInfo> info = server.client().GetSceneInfo();
  ASSERT_TRUE(info.ok()) << info.status();
  ASSERT_EQ(info->gateways_size(), TestNp()) << info->DebugString();
  EXPECT_EQ(info->gateways(0), server.address());
  const Answers first = AskEverything(info->gateways(0));
  ASSERT_FALSE(first.hits.empty());
  EXPECT_GT(std::count_if(first.hits.begin(), first.hits.end(), [](const Hit& h) { return h.hit; }),
            0);
  EXPECT_EQ(first.answered_by, 0u);
  for (int g = 1; g < info->gateways_size(); ++g) {
    SCOPED_TRACE("gateway " + info->gateways(g));
    const Answers other = AskEverything(info->gateways(g));
    EXPECT_EQ(other.answered_by, static_cast<uint32_t>(g));
    EXPECT_TRUE(other.info == first.info) << "SceneInfo differs";
    EXPECT_EQ(CountDifferent(other.hits, first.hits), 0u);
    EXPECT_EQ(other.occluded, first.occluded);
    EXPECT_EQ(other.all_counts, first.all_counts);
    EXPECT_EQ(CountDifferent(other.all_hits, first.all_hits), 0u);
    EXPECT_EQ(CountDifferent(other.camera, first.camera), 0u);
    EXPECT_EQ(other.skyview, first.skyview);
  }
  ExpectCleanStop(server);
}

// A stop asked of a rank other than 0 goes to rank 0, which drains every gateway: a stream in
// flight on another gateway still gets every answer, and the job ends with status 0.
TEST_F(ServerGateways, AStopAskedOfAnyRankDrainsEveryGateway) {
  ServerProcess server(Config("all"), dir_.path());
  std::string error;
  ASSERT_TRUE(server.StartServing(error)) << error;
  absl::StatusOr<v1::SceneInfo> info = server.client().GetSceneInfo();
  ASSERT_TRUE(info.ok()) << info.status();
  ASSERT_GE(info->gateways_size(), 2);
  std::unique_ptr<client::Client> c = ClientOf(info->gateways(info->gateways_size() - 1));
  ASSERT_NE(c, nullptr);
  const std::vector<Ray> rays = DownRays(reference_.bounds, 100000, 8);
  std::vector<Hit> hits;
  size_t given = 0;
  bool signalled = false;
  const absl::Status st = c->IntersectBlocks(
      [&]() -> absl::StatusOr<std::span<const Ray>> {
        if (given >= rays.size()) return std::span<const Ray>();
        const size_t n = std::min<size_t>(1000, rays.size() - given);
        given += n;
        return std::span<const Ray>(rays.data() + given - n, n);
      },
      [&](std::span<const Hit> block) {
        hits.insert(hits.end(), block.begin(), block.end());
        if (!signalled) {
          signalled = true;
          std::vector<pid_t> ranks = server.RankPids();
          std::erase(ranks, server.rank0_pid());
          EXPECT_FALSE(ranks.empty());
          if (!ranks.empty()) {
            EXPECT_EQ(kill(ranks.front(), SIGTERM), 0);
          }
        }
        return absl::OkStatus();
      });
  EXPECT_TRUE(st.ok()) << st << "\n" << server.Logs();
  EXPECT_EQ(hits.size(), rays.size());
  ASSERT_TRUE(server.WaitForExit(kStopTimeoutS, error)) << error << "\n" << server.Logs();
  EXPECT_EQ(server.exit_code(), 0) << server.Logs();
}

TEST_F(ServerGateways, NodeGatewaysOnOneHostAreRank0Alone) {
  ServerProcess server(Config("node"), dir_.path());
  std::string error;
  ASSERT_TRUE(server.StartServing(error)) << error;
  absl::StatusOr<v1::SceneInfo> info = server.client().GetSceneInfo();
  ASSERT_TRUE(info.ok()) << info.status();
  ASSERT_EQ(info->gateways_size(), 1);
  EXPECT_EQ(info->gateways(0), server.address());
  ExpectCleanStop(server);
}

}  // namespace
}  // namespace mortar::testing
