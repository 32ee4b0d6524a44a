// IntersectAll on a live server at UTM coordinates: every crossing of each ray against the f64
// reference's own crossings (raycast/crossings.h, with the f32 scenes' tolerance), rays aimed at
// shared edges and vertices and through the canopy, the first hit against Intersect, max_hits
// and the more flag, the stream against the unary call, hit_fields, and bad input refused
// naming the field. A DRIVER test run at MORTAR_TEST_NP = 1, 2, 3.
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include <bit>
#include <cmath>
#include <iostream>
#include <map>
#include <random>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include "client/client.h"
#include "client/ray_files.h"
#include "mesh/mesh_reader.h"
#include "mortar/v1/mortar.grpc.pb.h"
#include "raycast/crossings.h"
#include "tests/common/test_support.h"
#include "tests/server/server_process.h"
#include "tests/server/server_test_util.h"
#include "tests/server/shared_server.h"

namespace mortar::testing {
namespace {

constexpr uint32_t kMaxHits = 16;
constexpr uint64_t kMaxBatchHits = 200000;

SharedServerEnvironment* const kEnv = AddSharedServer(new SharedServerEnvironment(
    {{48, 1, 1, 1.0, {500000, 4500000, 100}, 5},
     1000,
     {"--max-hits", std::to_string(kMaxHits), "--max-batch-hits", std::to_string(kMaxBatchHits)}}));

double Length(const Ray& r) {
  return std::sqrt(r.dir[0] * r.dir[0] + r.dir[1] * r.dir[1] + r.dir[2] * r.dir[2]);
}

// Rays down through the canopy aimed exactly at interior edges' midpoints and interior vertices
// of the mesh (on an open rim, hit or miss is each tracer's convention).
std::vector<Ray> EdgeRays(const std::string& mesh_path, size_t count, uint64_t seed) {
  auto file = mesh::MeshFile::Open(mesh_path);
  if (!file.ok()) return {};
  std::vector<double> xyz(3 * file->header().vertex_count);
  std::vector<uint64_t> facets(3 * file->header().facet_count);
  if (!file->ReadVertices(0, file->header().vertex_count, xyz.data()).ok() ||
      !file->ReadFacets(0, file->header().facet_count, facets.data()).ok()) {
    return {};
  }
  const uint64_t n = facets.size() / 3;
  auto edge = [&](uint64_t f, int k) {
    const uint64_t a = facets[3 * f + k], b = facets[3 * f + (k + 1) % 3];
    return std::make_pair(std::min(a, b), std::max(a, b));
  };
  std::map<std::pair<uint64_t, uint64_t>, int> sharing;
  for (uint64_t f = 0; f < n; ++f) {
    for (int k = 0; k < 3; ++k) ++sharing[edge(f, k)];
  }
  std::vector<uint8_t> rim(xyz.size() / 3, 0);
  for (const auto& [e, c] : sharing) {
    if (c != 2) rim[e.first] = rim[e.second] = 1;
  }
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> slant(-0.4, 0.4);
  std::vector<Ray> rays;
  while (rays.size() < count) {
    const uint64_t f = rng() % n;
    const int k = static_cast<int>(rng() % 3);
    const uint64_t a = facets[3 * f + k], b = facets[3 * f + (k + 1) % 3];
    const bool vertex = rays.size() % 2;
    if (vertex ? rim[a] != 0 : sharing[edge(f, k)] != 2) continue;
    Ray r;
    r.dir[0] = slant(rng);
    r.dir[1] = slant(rng);
    r.dir[2] = -1;
    for (int x = 0; x < 3; ++x) {
      const double at = vertex ? xyz[3 * a + x] : 0.5 * (xyz[3 * a + x] + xyz[3 * b + x]);
      r.origin[x] = at - 40 * r.dir[x];
    }
    rays.push_back(r);
  }
  return rays;
}

class ServerIntersectAll : public ::testing::Test {
 protected:
  void SetUp() override {
    if (kEnv->shared() == nullptr) GTEST_FAIL() << "the server did not start";
  }
  ServerProcess& server() { return *kEnv->shared()->server; }
  const MeshReference& reference() { return kEnv->shared()->reference; }
  // MixedRays first (mixed() of them), then rays aimed at edges and vertices.
  size_t mixed() { return MixedRays(reference(), 300, 77).size(); }
  std::vector<Ray> Rays() {
    std::vector<Ray> rays = MixedRays(reference(), 300, 77);
    const std::vector<Ray> edges = EdgeRays(kEnv->shared()->mesh, 1500, 78);
    rays.insert(rays.end(), edges.begin(), edges.end());
    return rays;
  }
};

TEST_F(ServerIntersectAll, CrossingsAgreeWithTheReferenceAndTheFirstWithIntersect) {
  auto client = server().Connect();
  const std::vector<Ray> rays = Rays();
  ASSERT_GT(rays.size(), 2000u);
  absl::StatusOr<client::MultiHits> all = client->IntersectAll(rays, 8);
  ASSERT_TRUE(all.ok()) << all.status();
  ASSERT_EQ(all->count.size(), rays.size());
  absl::StatusOr<std::vector<Hit>> first = client->Intersect(rays);
  ASSERT_TRUE(first.ok()) << first.status();
  // The scenes' crossing tolerance for the largest frame a chunk of this mesh can have.
  const auto& b = reference().bounds;
  const double reach = 0.5 * std::max({b[3] - b[0], b[4] - b[1], b[5] - b[2]});
  const size_t mixed_rays = mixed();
  size_t other_count = 0, far = 0, crossings = 0, several = 0, first_same = 0, hits = 0;
  std::vector<raycast::Crossing> want(9);
  for (size_t i = 0; i < rays.size(); ++i) {
    const uint32_t n =
        reference().tracer->IntersectAll(rays[i], rays[i].tnear, rays[i].tfar, 9, want.data(),
                                         raycast::CrossingTolerance(reach, rays[i].dir));
    const uint32_t shown = std::min<uint32_t>(n, 8);
    crossings += shown;
    several += shown > 1;
    const std::span<const Hit> got = all->of(i);
    EXPECT_EQ(all->more[i], n > 8 ? 1 : 0) << "ray " << i;
    if (got.size() != shown) {
      ++other_count;
      continue;
    }
    for (uint32_t k = 0; k < shown; ++k) {
      far += std::abs(got[k].t - want[k].hit.t) * Length(rays[i]) > 1e-3;
      if (k > 0) {
        EXPECT_LE(got[k - 1].t, got[k].t) << "ray " << i;
      }
    }
    // The nearest crossing is Intersect's hit. Where facets meet at the point (the rays aimed at
    // edges and vertices) the tie rule may pick another of them than Embree's traversal did.
    ASSERT_EQ(got.empty(), !(*first)[i].hit) << "ray " << i;
    if (!got.empty()) {
      EXPECT_LT(std::abs(got[0].t - (*first)[i].t) * Length(rays[i]), 1e-3) << "ray " << i;
    }
    if (!got.empty() && i < mixed_rays) {
      ++hits;
      first_same += got[0].facet == (*first)[i].facet &&
                    std::bit_cast<uint64_t>(got[0].t) == std::bit_cast<uint64_t>((*first)[i].t);
    }
  }
  std::cout << rays.size() << " rays: " << crossings << " reference crossings (" << several
            << " rays with several), " << other_count << " rays with another count, " << far
            << " crossings more than 1 mm off; first crossing = Intersect's hit bit for bit on "
            << first_same << " of the " << hits << " mixed rays that hit\n";
  EXPECT_GT(several, rays.size() / 50);
  EXPECT_LE(other_count, rays.size() / 500);
  EXPECT_LE(far, crossings / 1000);
  EXPECT_GE(first_same, hits - hits / 100);
}

TEST_F(ServerIntersectAll, MaxHitsCutsTheListAndFlagsTheRest) {
  auto client = server().Connect();
  const std::vector<Ray> rays = Rays();
  absl::StatusOr<client::MultiHits> wide = client->IntersectAll(rays, kMaxHits);
  const uint64_t wide_visits = client->last_stats().chunk_visits();
  absl::StatusOr<client::MultiHits> two = client->IntersectAll(rays, 2);
  const uint64_t two_visits = client->last_stats().chunk_visits();
  ASSERT_TRUE(wide.ok()) << wide.status();
  ASSERT_TRUE(two.ok()) << two.status();
  ASSERT_TRUE(client->Intersect(rays).ok());
  const uint64_t first_visits = client->last_stats().chunk_visits();
  // Ordered traversal: a chunk is visited only while it may hold one of the nearest.
  std::cout << "chunk visits: Intersect " << first_visits << ", IntersectAll max_hits 2 "
            << two_visits << ", " << kMaxHits << " " << wide_visits << "\n";
  EXPECT_LT(two_visits, wide_visits);
  EXPECT_LE(first_visits, two_visits);
  size_t flagged = 0;
  for (size_t i = 0; i < rays.size(); ++i) {
    const std::span<const Hit> w = wide->of(i), t = two->of(i);
    ASSERT_EQ(t.size(), std::min<size_t>(w.size(), 2)) << "ray " << i;
    EXPECT_EQ(two->more[i], w.size() > 2 ? 1 : 0) << "ray " << i;
    flagged += two->more[i];
    for (size_t k = 0; k < t.size(); ++k) {
      EXPECT_EQ(t[k].facet, w[k].facet) << "ray " << i << " hit " << k;
      EXPECT_EQ(std::bit_cast<uint64_t>(t[k].t), std::bit_cast<uint64_t>(w[k].t));
    }
  }
  EXPECT_GT(flagged, 0u);
}

TEST_F(ServerIntersectAll, StreamAndFieldsGiveTheSameHits) {
  auto unary = server().Connect();
  const std::vector<Ray> rays = Rays();
  absl::StatusOr<client::MultiHits> one = unary->IntersectAll(rays, 4);
  ASSERT_TRUE(one.ok()) << one.status();
  client::ClientOptions options;
  options.target = server().address();
  options.max_rays_per_message = 97;  // many messages: IntersectAllStream
  options.hit_fields = kHitT | kHitFacet;
  auto streamed = client::Client::Connect(options).value();
  absl::StatusOr<client::MultiHits> many = streamed->IntersectAll(rays, 4);
  ASSERT_TRUE(many.ok()) << many.status();
  ASSERT_EQ(many->hits.size(), one->hits.size());
  ASSERT_EQ(many->count, one->count);
  ASSERT_EQ(many->more, one->more);
  for (size_t k = 0; k < one->hits.size(); ++k) {
    ASSERT_EQ(many->hits[k].facet, one->hits[k].facet) << k;
    ASSERT_EQ(std::bit_cast<uint64_t>(many->hits[k].t), std::bit_cast<uint64_t>(one->hits[k].t));
    ASSERT_EQ(many->hits[k].u, 0.0f);  // not asked for
  }
}

TEST_F(ServerIntersectAll, BadMaxHitsAndOversizedBatchesAreRefusedNamingThem) {
  auto channel = grpc::CreateChannel(server().address(), grpc::InsecureChannelCredentials());
  auto stub = v1::RayService::NewStub(channel);
  v1::RayBatch batch;
  for (int i = 0; i < 3; ++i) {
    batch.add_origins(500010);
    batch.add_origins(4500010);
    batch.add_origins(500);
    batch.add_directions(0);
    batch.add_directions(0);
    batch.add_directions(-1);
  }
  auto call = [&](uint32_t max_hits, v1::MultiHitBatch* out) {
    grpc::ClientContext context;
    batch.set_max_hits(max_hits);
    return stub->IntersectAll(&context, batch, out);
  };
  v1::MultiHitBatch out;
  grpc::Status st = call(0, &out);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(st.error_message().find("max_hits is 0"), std::string::npos) << st.error_message();
  st = call(kMaxHits + 1, &out);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(st.error_message().find("--max-hits"), std::string::npos) << st.error_message();
  st = call(kMaxHits, &out);
  ASSERT_TRUE(st.ok()) << st.error_message();
  EXPECT_EQ(out.count_size(), 3);
  EXPECT_EQ(out.more().size(), 3u);
  // Over --max-batch-hits: RESOURCE_EXHAUSTED naming it.
  const int rays = static_cast<int>(kMaxBatchHits / kMaxHits) + 1;
  batch.clear_origins();
  batch.clear_directions();
  for (int i = 0; i < rays; ++i) {
    for (double o : {500010.0, 4500010.0, 500.0}) batch.add_origins(o);
    for (float d : {0.0f, 0.0f, -1.0f}) batch.add_directions(d);
  }
  st = call(kMaxHits, &out);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  EXPECT_NE(st.error_message().find("--max-batch-hits"), std::string::npos) << st.error_message();
  // The client splits such an input into messages the server takes.
  std::vector<Ray> many(static_cast<size_t>(rays));
  for (Ray& r : many) {
    r.origin[0] = 500010;
    r.origin[1] = 4500010;
    r.origin[2] = 500;
    r.dir[2] = -1;
  }
  auto client = server().Connect();
  absl::StatusOr<client::MultiHits> split = client->IntersectAll(many, kMaxHits);
  ASSERT_TRUE(split.ok()) << split.status();
  EXPECT_EQ(split->count.size(), many.size());
  EXPECT_FALSE(client->IntersectAll(many, 0).ok());
}

TEST_F(ServerIntersectAll, MortarQueryWritesEveryHitAsTheClientLibraryGetsIt) {
  const std::vector<Ray> rays = Rays();
  auto client = server().Connect();
  absl::StatusOr<client::MultiHits> expected = client->IntersectAll(rays, 3);
  ASSERT_TRUE(expected.ok()) << expected.status();
  TempDir dir;
  const std::string in = dir.File("in.rays"), out = dir.File("out.csv");
  ASSERT_TRUE(client::WriteAllRays(in, rays).ok());
  CommandResult r = RunCommand({ToolPath("mortar-query"), "--server", server().address(),
                                "intersect-all", "--max-hits", "3", "--rays", in, "--out", out});
  ASSERT_EQ(r.exit_code, 0) << r.output;
  std::istringstream text(ReadFileBytes(out));
  std::string line;
  std::getline(text, line);
  EXPECT_EQ(line, "ray,k,t,facet,u,v,nx,ny,nz,more");
  size_t lines = 0;
  while (std::getline(text, line)) {
    std::vector<std::string> f;
    std::stringstream fields(line);
    for (std::string x; std::getline(fields, x, ',');) f.push_back(x);
    ASSERT_EQ(f.size(), 10u) << line;
    const uint64_t ray = std::stoull(f[0]), k = std::stoull(f[1]);
    ASSERT_LT(ray, rays.size());
    const std::span<const Hit> want = expected->of(ray);
    ASSERT_LT(k, want.size()) << line;
    EXPECT_EQ(std::bit_cast<uint64_t>(std::stod(f[2])), std::bit_cast<uint64_t>(want[k].t)) << line;
    EXPECT_EQ(std::stoull(f[3]), want[k].facet) << line;
    EXPECT_EQ(f[9], k + 1 == want.size() && expected->more[ray] ? "1" : "0") << line;
    ++lines;
  }
  EXPECT_EQ(lines, expected->hits.size());
  // One ray, printed; a binary output and --max-hits 0 are refused.
  r = RunCommand({ToolPath("mortar-query"), "--server", server().address(), "intersect-all",
                  "--ray", "500010,4500010,500,0.01,0.02,-1"});
  EXPECT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("hit"), std::string::npos) << r.output;
  r = RunCommand({ToolPath("mortar-query"), "--server", server().address(), "intersect-all",
                  "--rays", in, "--out", dir.File("out.hits")});
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("no binary form"), std::string::npos) << r.output;
  r = RunCommand({ToolPath("mortar-query"), "--server", server().address(), "intersect-all",
                  "--max-hits", "0", "--rays", in, "--out", out});
  EXPECT_NE(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("max_hits is 0"), std::string::npos) << r.output;
}

}  // namespace
}  // namespace mortar::testing
