#include "raycast/ray_box.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

namespace mortar::raycast {
namespace {

const Box kUnit = {0, 0, 0, 1, 1, 1};

std::optional<TWindow> Clip(std::array<double, 3> o, std::array<double, 3> d, const Box& box,
                            double tnear = 0, double tfar = kInfinity) {
  return ClipRayToBox(o.data(), d.data(), box, tnear, tfar);
}

TEST(RayBox, ThroughTheMiddle) {
  const auto w = Clip({-1, 0.5, 0.5}, {1, 0, 0}, kUnit);
  ASSERT_TRUE(w);
  EXPECT_NEAR(w->tnear, 1, 1e-14);
  EXPECT_NEAR(w->tfar, 2, 1e-14);
  EXPECT_LE(w->tnear, 1);  // conservative: never later than the exact entry
  EXPECT_GE(w->tfar, 2);   // and never earlier than the exact exit
}

TEST(RayBox, TInUnitsOfTheGivenDirection) {
  const auto w = Clip({-1, 0.5, 0.5}, {4, 0, 0}, kUnit);
  ASSERT_TRUE(w);
  EXPECT_NEAR(w->tnear, 0.25, 1e-14);
  EXPECT_NEAR(w->tfar, 0.5, 1e-14);
}

TEST(RayBox, RayTouchingAFaceCountsAsInside) {
  // Along the top face z = 1, direction with no z component.
  const auto along = Clip({-1, 0.5, 1}, {1, 0, 0}, kUnit);
  ASSERT_TRUE(along);
  EXPECT_LE(along->tnear, 1);
  EXPECT_GE(along->tfar, 2);
  // Reaching the top face exactly at tfar.
  const auto touch = Clip({0.5, 0.5, 2}, {0, 0, -1}, kUnit, 0, 1);
  ASSERT_TRUE(touch);
  EXPECT_LE(touch->tnear, 1);
}

TEST(RayBox, RayStartingOnAFaceCountsAsInside) {
  // Leaving through the face it starts on: an interval of length zero at t = 0.
  const auto leaving = Clip({1, 0.5, 0.5}, {1, 0, 0}, kUnit);
  ASSERT_TRUE(leaving);
  EXPECT_EQ(leaving->tnear, 0);
  EXPECT_EQ(leaving->tfar, 0);
  const auto entering = Clip({1, 0.5, 0.5}, {-1, 0, 0}, kUnit);
  ASSERT_TRUE(entering);
  EXPECT_EQ(entering->tnear, 0);
  EXPECT_NEAR(entering->tfar, 1, 1e-14);
}

TEST(RayBox, RayThroughACornerHits) {
  const auto w = Clip({-1, -1, -1}, {1, 1, 1}, kUnit);
  ASSERT_TRUE(w);
  EXPECT_LE(w->tnear, 1);
  EXPECT_GE(w->tfar, 2);
  // Only touching the corner (1, 1, 1) from outside.
  const auto corner = Clip({2, 0, 1}, {-1, 1, 0}, kUnit);
  ASSERT_TRUE(corner);
  EXPECT_LE(corner->tnear, 1);
  EXPECT_GE(corner->tfar, 1);
  // Passing the corner just outside misses.
  EXPECT_FALSE(Clip({2.001, 0, 1}, {-1, 1, 0}, kUnit));
}

TEST(RayBox, ParallelToAFaceOutsideTheSlabMisses) {
  EXPECT_FALSE(Clip({-1, 0.5, 1.0000001}, {1, 0, 0}, kUnit));
  EXPECT_FALSE(Clip({-1, -1e-300, 0.5}, {1, 0, 0}, kUnit));
}

TEST(RayBox, ZeroComponentsWithOriginInsideTheirSlabs) {
  // Only z varies: the x and y slabs hold for every t.
  const auto w = Clip({0.25, 0.75, 5}, {0, 0, -2}, kUnit);
  ASSERT_TRUE(w);
  EXPECT_NEAR(w->tnear, 2, 1e-14);
  EXPECT_NEAR(w->tfar, 2.5, 1e-14);
  // Negative zero behaves as zero.
  const auto nz = Clip({0.25, 0.75, 5}, {-0.0, 0.0, -2}, kUnit);
  ASSERT_TRUE(nz);
  EXPECT_NEAR(nz->tnear, 2, 1e-14);
}

TEST(RayBox, ClipsToTnearAndTfar) {
  const auto inside = Clip({0.5, 0.5, 0.5}, {1, 0, 0}, kUnit, 0.1, 0.2);
  ASSERT_TRUE(inside);
  EXPECT_EQ(inside->tnear, 0.1);
  EXPECT_EQ(inside->tfar, 0.2);
  EXPECT_FALSE(Clip({-1, 0.5, 0.5}, {1, 0, 0}, kUnit, 0, 0.5));  // ends before the box
  EXPECT_FALSE(Clip({-1, 0.5, 0.5}, {1, 0, 0}, kUnit, 2.5, 9));  // starts after it
  EXPECT_FALSE(Clip({-1, 0.5, 0.5}, {-1, 0, 0}, kUnit));         // box behind the origin
}

TEST(RayBox, FlatBoxOfAHorizontalFacetIsHitFromAbove) {
  const Box flat = {5e5, 4.5e6, 100, 5e5 + 1, 4.5e6 + 1, 100};
  const auto w = Clip({5e5 + 0.3, 4.5e6 + 0.3, 200}, {0, 0, -1}, flat);
  ASSERT_TRUE(w);
  EXPECT_LE(w->tnear, 100);
  EXPECT_GE(w->tfar, 100);
}

// The interval in long double (11 more mantissa bits, so within ~1e-19 relative of exact).
std::optional<std::pair<long double, long double>> LongDoubleClip(const double* o, const double* d,
                                                                  const Box& box) {
  long double t0 = 0, t1 = INFINITY;
  for (int a = 0; a < 3; ++a) {
    if (d[a] == 0) {
      if (o[a] < box[a] || o[a] > box[a + 3]) return std::nullopt;
      continue;
    }
    long double lo = (static_cast<long double>(box[a]) - o[a]) / d[a];
    long double hi = (static_cast<long double>(box[a + 3]) - o[a]) / d[a];
    if (lo > hi) std::swap(lo, hi);
    t0 = std::max(t0, lo);
    t1 = std::min(t1, hi);
  }
  if (t0 > t1) return std::nullopt;
  return std::make_pair(t0, t1);
}

// Origins on faces, edges and inside, directions with tiny or zero components, at UTM scale: the
// f64 interval must contain the (near-)exact one whenever that is not empty.
TEST(RayBox, ConservativeAgainstLongDoubleAtUtmScale) {
  const Box box = {512345.125, 4501234.5, 98.25, 512845.5, 4501734.0, 163.75};
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> unit(0, 1);
  int hits = 0;
  for (int i = 0; i < 200000; ++i) {
    double o[3], d[3];
    for (int a = 0; a < 3; ++a) {
      const double ext = box[a + 3] - box[a];
      o[a] = box[a] - 0.5 * ext + 2 * ext * unit(rng);
      const int pick = static_cast<int>(8 * unit(rng));
      if (pick == 0) o[a] = box[a];
      if (pick == 1) o[a] = box[a + 3];
      const double mag = std::pow(10.0, -12 * unit(rng));
      d[a] = (unit(rng) < 0.5 ? -1 : 1) * mag;
      if (pick == 2) d[a] = 0;
    }
    if (d[0] == 0 && d[1] == 0 && d[2] == 0) d[2] = 1;
    const auto exact = LongDoubleClip(o, d, box);
    const auto w = ClipRayToBox(o, d, box, 0, kInfinity);
    if (!exact) continue;
    ++hits;
    ASSERT_TRUE(w) << i;
    EXPECT_LE(static_cast<long double>(w->tnear), exact->first) << i;
    EXPECT_GE(static_cast<long double>(w->tfar), exact->second) << i;
  }
  EXPECT_GT(hits, 20000);
}

TEST(RayBox, GammaMatchesPbrt) {
  const double u = std::ldexp(1.0, -53);
  EXPECT_DOUBLE_EQ(Gamma(3), 3 * u / (1 - 3 * u));
}

}  // namespace
}  // namespace mortar::raycast
