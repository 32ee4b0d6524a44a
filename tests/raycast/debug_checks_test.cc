// The tracers trust their callers: rays are validated once, where they enter the server
// (DecodeRays), and ChunkScene and LocalTracer only assert it with MORTAR_DCHECK, which compiles
// away in Release. This binary links raycast/ built again with MORTAR_DCHECK_ALWAYS_ON, so that
// it shows in any build that each of those checks fires, naming the broken precondition, before
// Embree (which aborts on its own on a NaN ray) ever sees the ray.
#include <gtest/gtest.h>

#include <cmath>
#include <memory>
#include <random>
#include <vector>

#include "common/check.h"
#include "partition/scene_chunk.h"
#include "raycast/chunk_router.h"
#include "raycast/chunk_scene.h"
#include "raycast/embree_device.h"
#include "raycast/local_tracer.h"

static_assert(MORTAR_DCHECK_IS_ON, "this test must be built with MORTAR_DCHECK_ALWAYS_ON");

namespace mortar::raycast {
namespace {

// The unit square at z = 0 as two facets, one chunk.
partition::SceneChunk Square() {
  partition::SceneChunk chunk;
  chunk.xyz.assign({0, 0, 0, 1, 0, 0, 0, 1, 0, 1, 1, 0});
  chunk.facets.assign({0, 1, 3, 0, 3, 2});
  chunk.global_ids.assign({0, 1});
  partition::ComputeAabb(chunk);
  return chunk;
}

Ray Down() {
  Ray r;
  r.origin[0] = r.origin[1] = 0.5;
  r.origin[2] = 1;
  r.dir[2] = -1;
  return r;
}

class DebugChecks : public ::testing::Test {
 protected:
  void SetUp() override {
    GTEST_FLAG_SET(death_test_style, "threadsafe");
    auto device = EmbreeDevice::Create();
    ASSERT_TRUE(device.ok()) << device.status();
    auto scene = ChunkScene::Create(*device, chunk_);
    ASSERT_TRUE(scene.ok()) << scene.status();
    scene_ = std::move(*scene);
    router_ = std::make_unique<ChunkRouter>(std::vector<Box>{scene_->bounds()});
  }
  partition::SceneChunk chunk_ = Square();
  std::unique_ptr<ChunkScene> scene_;
  std::unique_ptr<ChunkRouter> router_;
};

TEST_F(DebugChecks, AValidRayIsTracedAsInRelease) {
  const Ray r = Down();
  Hit h;
  scene_->Intersect(&r, 1, &h);
  EXPECT_TRUE(h.hit);
  EXPECT_NEAR(h.t, 1, 1e-6);  // Embree's f32 t
}

TEST_F(DebugChecks, ChunkSceneAssertsEveryRayIsValid) {
  std::vector<Ray> rays(3, Down());
  rays[2].dir[2] = std::nanf("");
  std::vector<Hit> hits(3);
  std::vector<uint8_t> occluded(3);
  EXPECT_DEATH(scene_->Intersect(rays.data(), 3, hits.data()), "check failed: IsValidRay");
  EXPECT_DEATH(scene_->Occluded(rays.data(), 3, occluded.data()), "check failed: IsValidRay");
  rays[2] = Down();
  rays[1].dir[2] = 0;  // zero direction
  EXPECT_DEATH(scene_->Intersect(rays.data(), 3, hits.data()), "check failed: IsValidRay");
}

TEST_F(DebugChecks, ChunkSceneAssertsNoWindowBoundIsNaN) {
  const std::vector<Ray> rays(2, Down());
  std::vector<TWindow> windows(2);
  windows[1].tfar = std::nan("");
  std::vector<Hit> hits(2);
  EXPECT_DEATH(scene_->IntersectWindows(rays.data(), windows.data(), 2, hits.data()),
               "check failed: .*isnan");
}

TEST_F(DebugChecks, LocalTracerAssertsRaysBestsAndHints) {
  const LocalTracer tracer(*router_, {scene_.get()});
  std::vector<TraceItem> items(2);
  items[0].ray = items[1].ray = Down();
  std::vector<TraceResult> results(2);
  ASSERT_TRUE(tracer.Intersect(items, {}, {}, results).ok());
  EXPECT_TRUE(results[0].found);

  items[1].ray.tnear = -1;
  EXPECT_DEATH((void)tracer.Intersect(items, {}, {}, results), "check failed: IsValidRay");
  EXPECT_DEATH((void)tracer.Occluded(items, {}, {}, results), "check failed: IsValidRay");
  items[1].ray = Down();
  items[1].t_best = std::nan("");
  EXPECT_DEATH((void)tracer.Intersect(items, {}, {}, results), "check failed: .*t_best");
  items[1].t_best = kInfinity;

  std::vector<RouteEntry> route;
  router_->Route(items[0].ray, route);
  ASSERT_EQ(route.size(), 1u);
  const std::vector<RouteHint> past = {{0, 1}, {0, 2}};  // the second leaves the one entry
  EXPECT_DEATH((void)tracer.Intersect(items, past, route, results), "check failed: .*entries");
  std::vector<RouteEntry> nan_entry = route;
  nan_entry[0].t_exit = std::nan("");
  const std::vector<RouteHint> both = {{0, 1}, {0, 1}};
  EXPECT_DEATH((void)tracer.Intersect(items, both, nan_entry, results), "check failed: .*isnan");
}

// Sizes are checked in every build (MORTAR_CHECK): a mismatch would write past the results.
TEST_F(DebugChecks, LocalTracerChecksSizesInEveryBuild) {
  const LocalTracer tracer(*router_, {scene_.get()});
  std::vector<TraceItem> items(2);
  items[0].ray = items[1].ray = Down();
  std::vector<TraceResult> results(1);
  EXPECT_DEATH((void)tracer.Intersect(items, {}, {}, results),
               "check failed: items.size\\(\\) == results.size\\(\\)");
  EXPECT_DEATH(LocalTracer(*router_, {}), "check failed: scenes_.size\\(\\) == router_");
}

// A scene whose layout lets go of its geometry once committed (quads or triangles, neither
// compact nor refined: KeepsGeometry) overwrites its buffers with NaN vertices and out-of-range
// indices first in this build, and then frees them, while Embree's shared buffers still point
// there. It still answers as the same scene that keeps them: Embree's Triangle4v and Quad4v
// leaves hold their own copy, and nothing reads the buffers after the build.
TEST(DebugChecksReleasedGeometry, TracesAsTheSceneThatKeepsIt) {
  // A 48 x 48 heightfield at UTM with a shuffled id per facet, and 20 single triangles above it.
  constexpr int kCells = 48;
  partition::SceneChunk chunk;
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> height(0, 2), unit(0, 1);
  for (int j = 0; j <= kCells; ++j) {
    for (int i = 0; i <= kCells; ++i) {
      chunk.xyz.insert(chunk.xyz.end(), {500000.0 + i, 4500000.0 + j, 120 + height(rng)});
    }
  }
  for (int j = 0; j < kCells; ++j) {
    for (int i = 0; i < kCells; ++i) {
      const uint32_t a = j * (kCells + 1) + i, b = a + 1, c = a + kCells + 1, d = c + 1;
      chunk.facets.insert(chunk.facets.end(), {a, b, d, a, d, c});
    }
  }
  for (int k = 0; k < 20; ++k) {
    const uint32_t v = static_cast<uint32_t>(chunk.xyz.size() / 3);
    const double x = 500000.0 + 48 * unit(rng), y = 4500000.0 + 48 * unit(rng);
    chunk.xyz.insert(chunk.xyz.end(), {x, y, 125.0, x + 1, y, 125.5, x, y + 1, 125.2});
    chunk.facets.insert(chunk.facets.end(), {v, v + 1, v + 2});
  }
  const uint64_t nf = chunk.facets.size() / 3;
  for (uint64_t f = 0; f < nf; ++f) chunk.global_ids.push_back(3 * f + 1);
  partition::ComputeAabb(chunk);

  auto device = EmbreeDevice::Create();
  ASSERT_TRUE(device.ok()) << device.status();
  for (bool quads : {true, false}) {
    SCOPED_TRACE(quads ? "quads" : "triangles");
    ChunkSceneOptions keeps, lets_go;
    keeps.quads = lets_go.quads = quads;
    keeps.robust = lets_go.robust = true;
    keeps.refine_hits = true;
    ASSERT_TRUE(KeepsGeometry(keeps));
    ASSERT_FALSE(KeepsGeometry(lets_go));
    auto kept = ChunkScene::Create(*device, chunk, keeps);
    auto released = ChunkScene::Create(*device, chunk, lets_go);
    ASSERT_TRUE(kept.ok()) << kept.status();
    ASSERT_TRUE(released.ok()) << released.status();
    EXPECT_EQ((*released)->resident_bytes().vertices, 0u);
    EXPECT_GT((*kept)->resident_bytes().vertices, 12 * chunk.xyz.size() / 3 - 1);
    std::vector<Ray> rays(4000);
    for (Ray& r : rays) {
      r.origin[0] = 500000.0 + 48 * unit(rng);
      r.origin[1] = 4500000.0 + 48 * unit(rng);
      r.origin[2] = 200;
      r.dir[0] = static_cast<float>(0.3 * (unit(rng) - 0.5));
      r.dir[1] = static_cast<float>(0.3 * (unit(rng) - 0.5));
      r.dir[2] = -1;
    }
    std::vector<Hit> a(rays.size()), b(rays.size());
    (*kept)->Intersect(rays.data(), rays.size(), a.data());
    (*released)->Intersect(rays.data(), rays.size(), b.data());
    size_t hits = 0;
    for (size_t i = 0; i < rays.size(); ++i) {
      ASSERT_EQ(a[i].hit, b[i].hit) << "ray " << i;
      if (!a[i].hit) continue;
      ++hits;
      EXPECT_EQ(a[i].facet, b[i].facet) << "ray " << i;
      EXPECT_NEAR(a[i].t, b[i].t, 1e-4) << "ray " << i;
      const double dot = a[i].normal[0] * b[i].normal[0] + a[i].normal[1] * b[i].normal[1] +
                         a[i].normal[2] * b[i].normal[2];
      EXPECT_GT(dot, 1 - 1e-6) << "ray " << i;
    }
    EXPECT_GT(hits, rays.size() * 3 / 4);  // the rest leave the grid sideways
    // The released scene cannot be saved: what it would save is gone.
    EXPECT_EQ((*released)->Save(::testing::TempDir() + "/released.scene", 1).code(),
              absl::StatusCode::kFailedPrecondition);
  }
}

}  // namespace
}  // namespace mortar::raycast
