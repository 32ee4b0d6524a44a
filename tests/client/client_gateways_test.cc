// Two real mortards (np 1) on loopback serving the same landscape, as two gateways of one server
// would: a client given both answers bit for bit as a client of one, through every call and
// through mortar-query, and a stream keeps going when one of them is killed half way.
#include <gtest/gtest.h>
#include <signal.h>

#include <chrono>
#include <cstring>
#include <memory>
#include <string>
#include <vector>

#include "client/ray_files.h"
#include "tests/common/test_support.h"
#include "tests/server/server_process.h"
#include "tests/server/server_test_util.h"

namespace mortar::testing {
namespace {

struct Gateways {
  TempDir dir;
  std::string mesh;
  std::unique_ptr<ServerProcess> a, b;
  MeshReference reference;
};

// Both servers for the whole binary: starting mortard is the slow part.
class GatewaysEnvironment : public ::testing::Environment {
 public:
  static Gateways* Get() { return gateways_.get(); }

  void SetUp() override {
    auto g = std::make_unique<Gateways>();
    g->mesh = g->dir.File("land.mesh");
    std::string error;
    ASSERT_TRUE(WriteLandscape(LandscapeSpec{}, g->mesh, error)) << error;
    ServerConfig config;
    config.np = 1;
    config.mesh = g->mesh;
    g->a = std::make_unique<ServerProcess>(config, g->dir.path());
    g->b = std::make_unique<ServerProcess>(config, g->dir.path());
    ASSERT_TRUE(g->a->StartServing(error)) << error;
    ASSERT_TRUE(g->b->StartServing(error)) << error;
    absl::StatusOr<MeshReference> ref = LoadReference(g->mesh);
    ASSERT_TRUE(ref.ok()) << ref.status();
    g->reference = std::move(*ref);
    gateways_ = std::move(g);
  }

  void TearDown() override {
    if (gateways_ == nullptr) return;
    for (ServerProcess* s : {gateways_->a.get(), gateways_->b.get()}) {
      if (s->running()) ExpectCleanStop(*s);
    }
    gateways_.reset();
  }

 private:
  static std::unique_ptr<Gateways> gateways_;
};
std::unique_ptr<Gateways> GatewaysEnvironment::gateways_;
const ::testing::Environment* const kEnv =
    ::testing::AddGlobalTestEnvironment(new GatewaysEnvironment);

std::unique_ptr<client::Client> Connect(std::vector<std::string> targets,
                                        uint64_t per_message = 0) {
  client::ClientOptions options;
  if (targets.size() == 1) {
    options.target = targets[0];
  } else {
    options.targets = std::move(targets);
  }
  options.deadline_seconds = 120;
  options.max_rays_per_message = per_message;
  absl::StatusOr<std::unique_ptr<client::Client>> c = client::Client::Connect(options);
  EXPECT_TRUE(c.ok()) << c.status();
  return c.ok() ? std::move(*c) : nullptr;
}

void ExpectSameHits(const std::vector<Hit>& got, const std::vector<Hit>& want) {
  ASSERT_EQ(got.size(), want.size());
  const int64_t first = FirstDifference(got, want);
  ASSERT_EQ(first, -1) << "ray " << first << ": " << DescribeHit(got[first]) << " vs "
                       << DescribeHit(want[first]);
}

class TwoGateways : public ::testing::Test {
 protected:
  void SetUp() override {
    if (GatewaysEnvironment::Get() == nullptr) GTEST_FAIL() << "the servers did not start";
  }
  Gateways& g() { return *GatewaysEnvironment::Get(); }
  std::vector<std::string> both() { return {g().a->address(), g().b->address()}; }
};

TEST_F(TwoGateways, RayCallsEqualThoseOfOneGatewayBitForBit) {
  const std::vector<Ray> rays = MixedRays(g().reference, 1500, 77);
  auto one = Connect({g().b->address()}, 500);
  auto two = Connect(both(), 500);  // many messages: both streams carry some
  ExpectSameHits(two->Intersect(rays).value(), one->Intersect(rays).value());
  const std::vector<Ray> few(rays.begin(), rays.begin() + 200);  // one message: the unary call
  ExpectSameHits(two->Intersect(few).value(), one->Intersect(few).value());
  EXPECT_EQ(two->Occluded(rays).value(), one->Occluded(rays).value());
  const client::MultiHits want = one->IntersectAll(rays, 4).value();
  const client::MultiHits got = two->IntersectAll(rays, 4).value();
  EXPECT_EQ(got.count, want.count);
  EXPECT_EQ(got.more, want.more);
  ExpectSameHits(got.hits, want.hits);
  EXPECT_GT(want.hits.size(), rays.size() / 3);  // the rays do cross the landscape
}

TEST_F(TwoGateways, CameraFrameAndFacetQueryEqualThoseOfOneGateway) {
  auto one = Connect({g().a->address()});
  auto two = Connect(both());
  const auto& box = g().reference.bounds;
  CameraSpec camera;
  camera.eye = {box[0] - 5, box[1] - 5, box[5] + 20};
  camera.look_at = {(box[0] + box[3]) / 2, (box[1] + box[4]) / 2, box[2]};
  camera.width = 96;
  camera.height = 64;
  std::vector<Hit> want(96 * 64), got(96 * 64);
  ASSERT_TRUE(one->TraceCamera(camera, want, 8).ok());
  ASSERT_TRUE(two->TraceCamera(camera, got, 8).ok());
  ExpectSameHits(got, want);
  v1::FacetQueryRequest request;
  request.set_first(10);
  request.set_count(400);
  request.set_rays_per_facet(64);
  request.add_sun_directions()->set_z(1);
  auto values = [&](client::Client& client) {
    std::string bytes;
    const absl::Status s = client.FacetQuery(request, [&](const v1::FacetValues& v) {
      v1::FacetValues without_stats = v;
      without_stats.clear_stats();
      bytes += without_stats.SerializeAsString();
      return absl::OkStatus();
    });
    EXPECT_TRUE(s.ok()) << s;
    return bytes;
  };
  const std::string from_one = values(*one);
  EXPECT_FALSE(from_one.empty());
  EXPECT_EQ(values(*two), from_one);
}

TEST_F(TwoGateways, MortarQueryWithAServerListWritesTheSameFiles) {
  TempDir dir;
  ASSERT_TRUE(client::WriteAllRays(dir.File("r.rays"), MixedRays(g().reference, 1000, 5)).ok());
  const std::string query = ToolPath("mortar-query");
  for (const char* out : {"h.hits", "h.csv", "o.bin"}) {
    const std::string sub = out[0] == 'o' ? "occluded" : "intersect";
    std::vector<std::string> outputs;
    for (const std::string& server :
         {g().a->address(), g().a->address() + "," + g().b->address()}) {
      const std::string path = dir.File(std::to_string(outputs.size()) + out);
      CommandResult r = RunCommand({query, "--server", server, "--max-rays-per-message", "700", sub,
                                    "--rays", dir.File("r.rays"), "--out", path});
      ASSERT_EQ(r.exit_code, 0) << server << ": " << r.output;
      outputs.push_back(ReadFileBytes(path));
    }
    EXPECT_FALSE(outputs[0].empty()) << out;
    EXPECT_TRUE(outputs[0] == outputs[1]) << out << " differs with two servers";
  }
}

// Last: it kills one of the servers.
TEST_F(TwoGateways, AServerKilledMidStreamLeavesTheCallToTheOther) {
  const std::vector<Ray> rays = DownRays(g().reference.bounds, 400000, 9);
  auto one = Connect({g().a->address()}, 2000);
  const std::vector<Hit> want = one->Intersect(rays).value();
  client::ClientOptions options;
  options.targets = both();
  options.deadline_seconds = 120;
  options.max_rays_per_message = 2000;
  uint64_t killed_at = 0;
  options.progress = [&](uint64_t done, uint64_t total) {
    if (killed_at == 0 && done >= total / 4) {
      killed_at = done;
      EXPECT_TRUE(g().b->SignalAllRanks(SIGKILL));
    }
  };
  auto two = client::Client::Connect(options).value();
  const auto t0 = std::chrono::steady_clock::now();
  absl::StatusOr<std::vector<Hit>> got = two->Intersect(rays);
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  ASSERT_TRUE(got.ok()) << got.status();
  ExpectSameHits(*got, want);
  EXPECT_GT(killed_at, 0u);
  EXPECT_LT(killed_at, rays.size() / 2);  // the kill came while the stream ran
  std::string error;
  EXPECT_TRUE(g().b->WaitForExit(30, error)) << error;
  std::fprintf(stderr, "[client_gateways] %zu rays, one of two killed after %llu: %.2f s\n",
               rays.size(), static_cast<unsigned long long>(killed_at), seconds);
}

}  // namespace
}  // namespace mortar::testing
