// RayBatch in, HitBatch and OcclusionBatch out (FORMATS.md §5): the one place where the server
// checks a client's rays, so every kind of bad ray must be refused here, by index.
#include "server/batch_codec.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <string>

namespace mortar::server {
namespace {

// n rays straight down from (i, 0, 10).
v1::RayBatch Batch(int n) {
  v1::RayBatch b;
  for (int i = 0; i < n; ++i) {
    b.add_origins(i);
    b.add_origins(0);
    b.add_origins(10);
    b.add_directions(0);
    b.add_directions(0);
    b.add_directions(-1);
  }
  return b;
}

void ExpectInvalid(const v1::RayBatch& batch, const std::string& why) {
  const absl::StatusOr<std::vector<Ray>> rays = DecodeRays(batch, 1000);
  ASSERT_FALSE(rays.ok()) << "accepted a batch with " << why;
  EXPECT_EQ(rays.status().code(), absl::StatusCode::kInvalidArgument) << rays.status();
  EXPECT_NE(rays.status().message().find(why), std::string::npos) << rays.status();
}

TEST(DecodeRays, DecodesOriginsDirectionsAndTheDefaultOrGivenWindows) {
  v1::RayBatch b = Batch(3);
  absl::StatusOr<std::vector<Ray>> rays = DecodeRays(b, 3);
  ASSERT_TRUE(rays.ok()) << rays.status();
  ASSERT_EQ(rays->size(), 3u);
  EXPECT_EQ((*rays)[2].origin[0], 2);
  EXPECT_EQ((*rays)[2].origin[2], 10);
  EXPECT_EQ((*rays)[2].dir[2], -1);
  EXPECT_EQ((*rays)[2].tnear, 0);
  EXPECT_EQ((*rays)[2].tfar, kInfinityF);
  for (int i = 0; i < 3; ++i) {
    b.add_tnear(0.5f * i);
    b.add_tfar(5 + i);
  }
  rays = DecodeRays(b, 3);
  ASSERT_TRUE(rays.ok()) << rays.status();
  EXPECT_EQ((*rays)[1].tnear, 0.5f);
  EXPECT_EQ((*rays)[1].tfar, 6);
  EXPECT_TRUE(DecodeRays(v1::RayBatch(), 3).value().empty());
}

TEST(DecodeRays, RefusesArraysThatDisagree) {
  v1::RayBatch b = Batch(2);
  b.add_origins(1);
  ExpectInvalid(b, "origins holds 7 values, not a multiple of 3");
  b = Batch(2);
  b.add_directions(1);
  ExpectInvalid(b, "origins holds 2 rays but directions 7 values (expected 6)");
  b = Batch(2);
  b.add_tnear(0);
  ExpectInvalid(b, "tnear holds 1 values for 2 rays");
  b = Batch(2);
  b.add_tfar(1);
  b.add_tfar(1);
  b.add_tfar(1);
  ExpectInvalid(b, "tfar holds 3 values for 2 rays");
}

TEST(DecodeRays, RefusesEachKindOfBadRayNamingItsIndex) {
  const float nan = std::numeric_limits<float>::quiet_NaN();
  const float inf = std::numeric_limits<float>::infinity();
  struct Case {
    const char* why;
    void (*spoil)(v1::RayBatch&, float nan, float inf);
  };
  const Case cases[] = {
      {"ray 2: origin[1] = nan is not finite",
       [](v1::RayBatch& b, float n, float) { b.set_origins(7, n); }},
      {"ray 2: origin[0] = inf is not finite",
       [](v1::RayBatch& b, float, float i) { b.set_origins(6, i); }},
      {"ray 2: dir[2] = nan is not finite",
       [](v1::RayBatch& b, float n, float) { b.set_directions(8, n); }},
      {"ray 2: dir[0] = -inf is not finite",
       [](v1::RayBatch& b, float, float i) { b.set_directions(6, -i); }},
      {"ray 2: direction is zero", [](v1::RayBatch& b, float, float) { b.set_directions(8, 0); }},
      {"ray 2: tnear = -1 is not >= 0",
       [](v1::RayBatch& b, float, float) {
         for (int i = 0; i < 4; ++i) b.add_tnear(i == 2 ? -1.0f : 0.0f);
       }},
      {"ray 2: tnear is not finite",
       [](v1::RayBatch& b, float, float i) {
         for (int k = 0; k < 4; ++k) b.add_tnear(k == 2 ? i : 0.0f);
       }},
      {"ray 2: tfar is NaN",
       [](v1::RayBatch& b, float n, float) {
         for (int k = 0; k < 4; ++k) b.add_tfar(k == 2 ? n : 1.0f);
       }},
      {"ray 2: tnear = 3 > tfar = 2",
       [](v1::RayBatch& b, float, float) {
         for (int k = 0; k < 4; ++k) {
           b.add_tnear(k == 2 ? 3.0f : 0.0f);
           b.add_tfar(2);
         }
       }},
  };
  for (const Case& c : cases) {
    v1::RayBatch b = Batch(4);
    c.spoil(b, nan, inf);
    ExpectInvalid(b, c.why);
  }
}

TEST(DecodeRays, ABatchOverTheLimitIsResourceExhaustedWithTheLimit) {
  const absl::StatusOr<std::vector<Ray>> rays = DecodeRays(Batch(5), 4);
  ASSERT_FALSE(rays.ok());
  EXPECT_EQ(rays.status().code(), absl::StatusCode::kResourceExhausted);
  EXPECT_NE(rays.status().message().find("batch of 5 rays is over the server's limit of 4"),
            std::string::npos)
      << rays.status();
}

TEST(EncodeHits, WritesHitsAndTheMissEncoding) {
  std::vector<Hit> hits(2);
  hits[0].hit = true;
  hits[0].t = 2.5;
  hits[0].facet = 77;
  hits[0].u = 0.25f;
  hits[0].v = 0.5f;
  hits[0].normal[2] = 1;
  hits[0].material = 3;
  hits[1].u = 0.9f;  // a miss: nothing of it may leak out
  hits[1].material = 2;
  v1::HitBatch out;
  EncodeHits(hits, /*materials=*/false, out);
  EXPECT_EQ(out.material_size(), 0);  // a scene without materials sends none
  ASSERT_EQ(out.t_size(), 2);
  EXPECT_EQ(out.t(0), 2.5);
  EXPECT_EQ(out.facet(0), 77u);
  EXPECT_EQ(out.u(0), 0.25f);
  EXPECT_EQ(out.v(0), 0.5f);
  ASSERT_EQ(out.normals_size(), 6);
  EXPECT_EQ(out.normals(2), 1);
  EXPECT_EQ(out.t(1), std::numeric_limits<double>::infinity());
  EXPECT_EQ(out.facet(1), std::numeric_limits<uint64_t>::max());
  EXPECT_EQ(out.u(1), 0);
  EXPECT_EQ(out.v(1), 0);
  for (int k = 3; k < 6; ++k) EXPECT_EQ(out.normals(k), 0);

  v1::HitBatch with;
  EncodeHits(hits, /*materials=*/true, with);
  ASSERT_EQ(with.material_size(), 2);
  EXPECT_EQ(with.material(0), 3u);
  EXPECT_EQ(with.material(1), 0xFFFFFFFFu);  // the miss encoding, whatever the hit held
  EXPECT_EQ(with.facet(0), 77u);
}

TEST(EncodeOcclusion, OneByteARay) {
  v1::OcclusionBatch out;
  EncodeOcclusion({1, 0, 1}, out);
  EXPECT_EQ(out.occluded(), std::string("\x01\x00\x01", 3));
}

}  // namespace
}  // namespace mortar::server
