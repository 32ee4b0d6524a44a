#include "raycast/chunk_router.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cstring>
#include <limits>
#include <random>
#include <vector>

#include "tests/raycast/raycast_test_util.h"

namespace mortar::raycast {
namespace {

using testing::MakeRay;

// The yardstick, independent of the router's traversal: clip every routing box, sort by entry
// then id.
std::vector<RouteEntry> BruteForce(const ChunkRouter& router, const Ray& ray) {
  std::vector<RouteEntry> out;
  for (uint32_t c = 0; c < router.chunk_count(); ++c) {
    const Box& b = router.box(c);
    if (!(b[0] <= b[3] && b[1] <= b[4] && b[2] <= b[5])) continue;
    if (const auto w = ClipRayToBox(ray, b)) out.push_back({c, w->tnear, w->tfar});
  }
  std::sort(out.begin(), out.end(), [](const RouteEntry& a, const RouteEntry& b) {
    return a.t_enter != b.t_enter ? a.t_enter < b.t_enter : a.chunk < b.chunk;
  });
  return out;
}

void ExpectSameRoute(const std::vector<RouteEntry>& got, const std::vector<RouteEntry>& want,
                     size_t ray) {
  ASSERT_EQ(got.size(), want.size()) << "ray " << ray;
  for (size_t k = 0; k < got.size(); ++k) {
    EXPECT_EQ(got[k].chunk, want[k].chunk) << "ray " << ray << " entry " << k;
    EXPECT_EQ(std::memcmp(&got[k].t_enter, &want[k].t_enter, sizeof(double)), 0);
    EXPECT_EQ(std::memcmp(&got[k].t_exit, &want[k].t_exit, sizeof(double)), 0);
  }
}

// Boxes of a Morton-like scatter: many small ones, some flat (zero thickness), some identical
// (entry ties), some empty, offset to UTM-like coordinates.
std::vector<Box> RandomBoxes(size_t n, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(0, 1);
  std::vector<Box> boxes(n);
  for (size_t i = 0; i < n; ++i) {
    Box& b = boxes[i];
    if (i % 13 == 5) {
      b = {kInfinity, kInfinity, kInfinity, -kInfinity, -kInfinity, -kInfinity};
      continue;
    }
    if (i % 17 == 3 && i > 0) {
      b = boxes[i - 1][0] <= boxes[i - 1][3] ? boxes[i - 1] : boxes[0];
      continue;
    }
    for (int a = 0; a < 3; ++a) {
      const double lo = testing::kUtm[a] + 100 * u(rng), size = (a == 2 ? 5 : 10) * u(rng);
      b[a] = lo;
      b[a + 3] = (i % 11 == 2 && a == 2) ? lo : lo + size;
    }
  }
  return boxes;
}

// Random rays, half of them aimed at a box centre (before the axis-parallel ones lose a
// component).
std::vector<Ray> RandomRays(const std::vector<Box>& boxes, size_t n, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(0, 1);
  std::vector<Ray> rays(n);
  for (size_t i = 0; i < n; ++i) {
    Ray& r = rays[i];
    for (int a = 0; a < 3; ++a) {
      r.origin[a] = testing::kUtm[a] + (i % 3 == 0 ? 50 : 140 * u(rng) - 20);
      r.dir[a] = static_cast<float>(u(rng) - 0.5);
    }
    const Box& aim = boxes[rng() % boxes.size()];
    if (i % 2 == 0 && aim[0] <= aim[3]) {
      for (int a = 0; a < 3; ++a) {
        r.dir[a] = static_cast<float>(0.5 * (aim[a] + aim[a + 3]) - r.origin[a]);
      }
    }
    if (i % 7 == 1) r.dir[i % 3] = 0;  // axis-parallel in one or two axes
    if (i % 7 == 2) r.dir[0] = r.dir[1] = 0;
    if (i % 5 == 3) r.tfar = static_cast<float>(40 * u(rng));
    if (i % 9 == 4) r.tnear = static_cast<float>(10 * u(rng));
    if (i % 5 == 3 && r.tfar < r.tnear) std::swap(r.tnear, r.tfar);
  }
  return rays;
}

TEST(ChunkRouter, RouteMatchesBruteForceBitForBitOnBothPaths) {
  for (size_t n : {1, 5, 16, 17, 18, 40, 1000, 20000}) {
    const std::vector<Box> boxes = RandomBoxes(n, n);
    const ChunkRouter router(boxes);
    EXPECT_EQ(router.chunk_count(), n);
    EXPECT_EQ(router.node_count() > 0, n >= 18) << n;  // box 5 is empty: 17 non-empty of 18
    std::vector<RouteEntry> got, linear;
    size_t routed = 0;
    const std::vector<Ray> rays = RandomRays(boxes, 2000, n + 1);
    for (size_t i = 0; i < rays.size(); ++i) {
      router.Route(rays[i], got);
      ExpectSameRoute(got, BruteForce(router, rays[i]), i);
      router.RouteLinear(rays[i], linear);
      ExpectSameRoute(linear, got, i);
      routed += got.size();
      if (HasFailure()) return;
    }
    EXPECT_GT(routed, 0u) << n;
  }
}

// RouteAll against Route ray by ray, bit for bit, for one span of rays.
size_t ExpectRouteAllMatches(const ChunkRouter& router, const std::vector<Ray>& rays) {
  std::vector<RouteEntry> all, one;
  std::vector<uint32_t> ends(rays.size());
  const size_t grouped = router.RouteAll(rays, all, ends.data());
  for (size_t i = 0; i < rays.size(); ++i) {
    const size_t begin = i == 0 ? 0 : ends[i - 1];
    router.Route(rays[i], one);
    ExpectSameRoute({all.begin() + begin, all.begin() + ends[i]}, one, i);
    if (::testing::Test::HasFailure()) return grouped;
  }
  return grouped;
}

// A camera's rays in raster order: one origin, neighbouring directions, so RouteAll groups them;
// some pixels with a zero component, some with a window, some starting on a box face.
std::vector<Ray> FrameRays(const std::vector<Box>& boxes, size_t side, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(0, 1);
  double lo[3] = {kInfinity, kInfinity, kInfinity}, hi[3] = {-kInfinity, -kInfinity, -kInfinity};
  for (const Box& b : boxes) {
    if (!(b[0] <= b[3])) continue;
    for (int a = 0; a < 3; ++a) lo[a] = std::min(lo[a], b[a]), hi[a] = std::max(hi[a], b[a + 3]);
  }
  const double eye[3] = {hi[0] + 30, hi[1] + 20, hi[2] + 40};
  std::vector<Ray> rays;
  for (size_t j = 0; j < side; ++j) {
    for (size_t i = 0; i < side; ++i) {
      Ray r;
      const double target[3] = {lo[0] + (hi[0] - lo[0]) * (i + 0.5) / side,
                                lo[1] + (hi[1] - lo[1]) * (j + 0.5) / side, lo[2]};
      for (int a = 0; a < 3; ++a) {
        r.origin[a] = eye[a];
        r.dir[a] = target[a] - eye[a];
      }
      const size_t k = rays.size();
      if (k % 97 == 7) r.dir[1] = 0;
      if (k % 89 == 3) r.tfar = 30 + 60 * u(rng);
      if (k % 83 == 5) r.tnear = 20 * u(rng);
      if (k % 101 == 9) {  // from a box's face, along a face plane
        const Box& b = boxes[rng() % boxes.size()];
        if (b[0] <= b[3]) {
          r.origin[0] = b[0];
          r.origin[1] = 0.5 * (b[1] + b[4]);
          r.origin[2] = b[5];
          r.dir[2] = 0;
        }
      }
      rays.push_back(r);
    }
  }
  return rays;
}

TEST(ChunkRouter, RouteAllMatchesRouteBitForBitGroupedOrNot) {
  for (size_t n : {5, 16, 40, 1000}) {
    const std::vector<Box> boxes = RandomBoxes(n, n);
    const ChunkRouter router(boxes);
    // Incoherent rays: mostly routed one by one.
    ExpectRouteAllMatches(router, RandomRays(boxes, 2000, n + 7));
    if (HasFailure()) return;
    // A frame: mostly grouped, and the groups give the same entries.
    const std::vector<Ray> frame = FrameRays(boxes, 61, n);
    const size_t grouped = ExpectRouteAllMatches(router, frame);
    if (HasFailure()) return;
    // Dense boxes (1000 in 100 m) leave no group under the candidate cap: the equality above
    // is then the fallback's.
    if (n <= 40) {
      EXPECT_GT(grouped, frame.size() / 4) << n << " boxes";
    }
    // Spans that end inside a group.
    ExpectRouteAllMatches(router, {frame.begin(), frame.begin() + 37});
    ExpectRouteAllMatches(router, {frame.begin() + 5, frame.begin() + 6});
  }
}

// Neighbouring rays of a frame that graze box faces: a group's bound is exact (monotone
// rounding), so a ray that its own clip keeps at a face is never culled by its group's.
TEST(ChunkRouter, RouteAllKeepsRaysGrazingFaces) {
  std::vector<Box> boxes;
  for (int i = 0; i < 40; ++i) {
    const double x = testing::kUtm[0] + 10 * i;
    boxes.push_back({x, testing::kUtm[1], testing::kUtm[2], x + 10, testing::kUtm[1] + 10,
                     testing::kUtm[2] + 3});
  }
  const ChunkRouter router(boxes);
  std::vector<Ray> rays;
  for (int k = 0; k < 320; ++k) {
    Ray r;
    r.origin[0] = testing::kUtm[0] - 5;
    r.origin[1] = testing::kUtm[1] + 5;
    r.origin[2] = testing::kUtm[2] + 3;  // in the top faces' plane
    r.dir[0] = 1;
    r.dir[1] = 0;
    r.dir[2] = k % 2 == 0 ? 0 : std::ldexp(k % 4 == 1 ? 1.0 : -1.0, -40 - k % 13);
    rays.push_back(r);
  }
  const size_t grouped = ExpectRouteAllMatches(router, rays);
  EXPECT_EQ(grouped, 0u);  // every ray runs along all 40 boxes: too many for a group
  for (Ray& r : rays) r.dir[1] = 1e-9;
  ExpectRouteAllMatches(router, rays);
}

TEST(ChunkRouter, IdenticalBoxesTieByChunkIdAndEmptyBoxesAreNeverRouted) {
  const Box unit = {0, 0, 0, 1, 1, 1};
  const Box empty = {kInfinity, kInfinity, kInfinity, -kInfinity, -kInfinity, -kInfinity};
  for (size_t n : {6, 60}) {  // linear scan and BVH
    std::vector<Box> boxes(n, unit);
    for (size_t c = 0; c < n; c += 3) boxes[c] = empty;
    const ChunkRouter router(boxes);
    std::vector<RouteEntry> route = {{99, 0, 0}};  // cleared by Route
    router.Route(MakeRay(0.5, 0.5, 5, 0, 0, -1), route);
    ASSERT_EQ(route.size(), n - (n + 2) / 3);
    for (size_t k = 0; k < route.size(); ++k) {
      EXPECT_NE(route[k].chunk % 3, 0u);
      if (k > 0) {
        EXPECT_LT(route[k - 1].chunk, route[k].chunk);
      }
      EXPECT_EQ(route[k].t_enter, route[0].t_enter);
      EXPECT_LE(route[k].t_enter, 4.0);
      EXPECT_GE(route[k].t_exit, 5.0);
    }
  }
}

// A row of unit boxes along x, and a second row above it sharing the face z = 1.
std::vector<Box> TwoRows(int n) {
  std::vector<Box> boxes;
  for (int z = 0; z < 2; ++z) {
    for (int i = 0; i < n; ++i) boxes.push_back({1.0 * i, 0, 1.0 * z, i + 1.0, 1, z + 1.0});
  }
  return boxes;
}

TEST(ChunkRouter, RaysAlongAndFromFacesReachBothSidesInEntryOrder) {
  for (int n : {4, 30}) {
    const ChunkRouter router(TwoRows(n));
    std::vector<RouteEntry> route;
    // Along the shared face z = 1: both rows, sorted along x.
    router.Route(MakeRay(-1, 0.5, 1, 1, 0, 0), route);
    ASSERT_EQ(route.size(), static_cast<size_t>(2 * n));
    for (size_t k = 0; k + 1 < route.size(); ++k) EXPECT_LE(route[k].t_enter, route[k + 1].t_enter);
    EXPECT_EQ(route[0].chunk, 0u);  // ties by id: the lower row first
    EXPECT_EQ(route[1].chunk, static_cast<uint32_t>(n));
    // Starting on the face x = 2 between boxes 1 and 2, going +x: box 1 is entered at t <= 0.
    router.Route(MakeRay(2, 0.5, 0.5, 1, 0, 0), route);
    ASSERT_GE(route.size(), 2u);
    EXPECT_EQ(route[0].chunk, 1u);
    EXPECT_EQ(route[0].t_enter, 0);
    EXPECT_EQ(route[1].chunk, 2u);
    // Starting inside box 0 with a finite tfar that ends inside box 2.
    Ray r = MakeRay(0.5, 0.5, 0.5, 1, 0, 0);
    r.tfar = 2.25f;
    router.Route(r, route);
    ASSERT_EQ(route.size(), 3u);
    EXPECT_EQ(route[2].chunk, 2u);
    EXPECT_EQ(route[2].t_exit, 2.25);
    // Ending just before box 1's face: box 1 is not routed.
    r.tfar = 0.25f;
    router.Route(r, route);
    ASSERT_EQ(route.size(), 1u);
    EXPECT_EQ(route[0].chunk, 0u);
  }
}

TEST(ChunkRouter, RoutingBoxesGrowByAPartOfTheLargestExtent) {
  const ChunkRouter router({{0, 0, 5, 4, 2, 5}, {1, 1, 1, 0, 0, 0}});
  const double m = 4 * ChunkRouter::kMarginPerExtent + std::numeric_limits<double>::min();
  EXPECT_EQ(router.box(0), (Box{-m, -m, 5 - m, 4 + m, 2 + m, 5 + m}));
  EXPECT_TRUE(router.empty(1));
  EXPECT_FALSE(router.empty(0));
  // A ray passing half a margin beside the flat box is routed; one two margins away is not.
  std::vector<RouteEntry> route;
  router.Route(MakeRay(1, 1, 5 + 0.5 * m, 1, 0, 0), route);
  EXPECT_EQ(route.size(), 1u);
  router.Route(MakeRay(1, 1, 5 + 2 * m, 1, 0, 0), route);
  EXPECT_TRUE(route.empty());
}

TEST(ChunkRouter, NoBoxesAndAllEmptyGiveEmptyRoutes) {
  std::vector<RouteEntry> route;
  ChunkRouter(std::vector<Box>{}).Route(MakeRay(0, 0, 0, 1, 1, 1), route);
  EXPECT_TRUE(route.empty());
  const Box empty = {1, 1, 1, 0, 0, 0};
  const ChunkRouter router(std::vector<Box>(100, empty));
  EXPECT_EQ(router.chunk_count(), 100u);
  router.Route(MakeRay(0.5, 0.5, 0.5, 1, 1, 1), route);
  EXPECT_TRUE(route.empty());
}

}  // namespace
}  // namespace mortar::raycast
