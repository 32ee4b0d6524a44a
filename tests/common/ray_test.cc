#include "common/ray.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <vector>

namespace mortar {
namespace {

constexpr float kFInf = std::numeric_limits<float>::infinity();
constexpr float kFNaN = std::numeric_limits<float>::quiet_NaN();

std::vector<Ray> GoodRays(size_t n) {
  std::vector<Ray> rays(n);
  for (size_t i = 0; i < n; ++i) {
    rays[i].origin[0] = 5e5 + i;
    rays[i].origin[1] = 4.5e6;
    rays[i].origin[2] = 100;
    rays[i].dir[2] = -1;
  }
  return rays;
}

// Breaks ray 3 of 5 with `mutate` and expects an InvalidArgument naming it and `what`.
void ExpectRejected(void (*mutate)(Ray&), const char* what) {
  std::vector<Ray> rays = GoodRays(5);
  mutate(rays[3]);
  const absl::Status st = ValidateRays(rays);
  EXPECT_EQ(st.code(), absl::StatusCode::kInvalidArgument) << what;
  EXPECT_NE(st.message().find("ray 3:"), absl::string_view::npos) << st;
  EXPECT_NE(st.message().find(what), absl::string_view::npos) << st;
  EXPECT_FALSE(IsValidRay(rays[3]));
}

TEST(ValidateRays, AcceptsGoodRaysAndInfiniteTfar) {
  std::vector<Ray> rays = GoodRays(4);
  rays[1].tfar = kFInf;
  rays[2].tnear = 2;
  rays[2].tfar = 2;         // an empty-length window is still a valid ray
  rays[3].dir[0] = 1e-40f;  // a subnormal component only
  rays[3].dir[2] = 0;
  EXPECT_TRUE(ValidateRays(rays).ok());
  EXPECT_TRUE(ValidateRays({}).ok());
}

TEST(ValidateRays, RejectsNaNOrigin) {
  ExpectRejected([](Ray& r) { r.origin[1] = std::nan(""); }, "origin[1]");
}

TEST(ValidateRays, RejectsInfiniteOrigin) {
  ExpectRejected([](Ray& r) { r.origin[0] = -std::numeric_limits<double>::infinity(); },
                 "origin[0]");
}

TEST(ValidateRays, RejectsNaNDirection) {
  ExpectRejected([](Ray& r) { r.dir[2] = kFNaN; }, "dir[2]");
}

TEST(ValidateRays, RejectsInfiniteDirection) {
  ExpectRejected([](Ray& r) { r.dir[0] = kFInf; }, "dir[0]");
}

TEST(ValidateRays, RejectsZeroDirection) {
  ExpectRejected([](Ray& r) { r.dir[0] = r.dir[1] = r.dir[2] = 0; }, "direction is zero");
  ExpectRejected([](Ray& r) { r.dir[0] = r.dir[1] = 0, r.dir[2] = -0.0f; }, "direction is zero");
}

TEST(ValidateRays, RejectsNegativeTnear) {
  ExpectRejected([](Ray& r) { r.tnear = -1e-30f; }, "tnear");
}

TEST(ValidateRays, RejectsNaNOrInfiniteTnear) {
  ExpectRejected([](Ray& r) { r.tnear = kFNaN; }, "tnear");
  ExpectRejected([](Ray& r) { r.tnear = kFInf; }, "tnear is not finite");
}

TEST(ValidateRays, RejectsTnearAboveTfar) {
  ExpectRejected(
      [](Ray& r) {
        r.tnear = 2;
        r.tfar = 1;
      },
      "tnear = 2 > tfar = 1");
}

TEST(ValidateRays, RejectsNaNTfar) {
  ExpectRejected([](Ray& r) { r.tfar = kFNaN; }, "tfar is NaN");
}

TEST(ValidateRays, NamesTheFirstBadRay) {
  std::vector<Ray> rays = GoodRays(10);
  rays[7].tfar = kFNaN;
  rays[4].dir[0] = rays[4].dir[1] = rays[4].dir[2] = 0;
  const absl::Status st = ValidateRays(rays);
  EXPECT_NE(st.message().find("ray 4:"), absl::string_view::npos) << st;
}

TEST(RayTypes, DefaultHitIsTheMissEncoding) {
  Hit h;
  h.t = 3;
  h.facet = 9;
  h.hit = true;
  SetMiss(h);
  EXPECT_EQ(h.t, std::numeric_limits<double>::infinity());
  EXPECT_EQ(h.facet, UINT64_MAX);
  EXPECT_FALSE(h.hit);
  EXPECT_EQ(h.u, 0);
  EXPECT_EQ(h.normal[2], 0);
}

}  // namespace
}  // namespace mortar
