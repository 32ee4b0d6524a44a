// The tracers trust their callers: rays are validated once, where they enter the server
// (DecodeRays), and ChunkScene and LocalTracer only assert it with MORTAR_DCHECK, which compiles
// away in Release. This binary links raycast/ built again with MORTAR_DCHECK_ALWAYS_ON, so that
// it shows in any build that each of those checks fires, naming the broken precondition, before
// Embree (which aborts on its own on a NaN ray) ever sees the ray.
#include <gtest/gtest.h>

#include <cmath>
#include <memory>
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
  EXPECT_EQ(h.t, 1);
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

}  // namespace
}  // namespace mortar::raycast
