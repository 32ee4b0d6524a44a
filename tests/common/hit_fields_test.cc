// The HitBatch field masks of RayBatch.hit_fields (common/hit_fields.h): names to bits and back,
// and unknown names refused by name.
#include "common/hit_fields.h"

#include <gtest/gtest.h>

#include <string>
#include <vector>

namespace mortar {
namespace {

TEST(HitFields, NamesMapToTheirBitsAndBack) {
  const std::vector<std::string> names = {"facet", "t"};
  absl::StatusOr<uint32_t> mask = ParseHitFields(names, "hit_fields");
  ASSERT_TRUE(mask.ok()) << mask.status();
  EXPECT_EQ(*mask, kHitT | kHitFacet);
  EXPECT_EQ(HitFieldList(*mask), "t,facet");  // bit order, whatever the order asked
  EXPECT_EQ(HitFieldList(kAllHitFields), "t,facet,u,v,normals,material");
  EXPECT_EQ(*ParseHitFields({}, "hit_fields"), kAllHitFields);  // none named: all
  const std::vector<std::string> twice = {"u", "u", "material"};
  EXPECT_EQ(*ParseHitFields(twice, "x"), kHitU | kHitMaterial);
  ASSERT_EQ(HitFieldNames().size(), 6u);
  for (size_t k = 0; k < HitFieldNames().size(); ++k) {
    const std::vector<std::string> one = {std::string(HitFieldNames()[k])};
    EXPECT_EQ(*ParseHitFields(one, "x"), 1u << k) << HitFieldNames()[k];
  }
}

TEST(HitFields, AnUnknownNameIsRefusedByName) {
  for (const char* bad : {"normal", "T", "stats", ""}) {
    const std::vector<std::string> names = {"t", bad};
    const absl::StatusOr<uint32_t> mask = ParseHitFields(names, "--fields");
    ASSERT_EQ(mask.status().code(), absl::StatusCode::kInvalidArgument) << bad;
    EXPECT_EQ(mask.status().message(),
              std::string("--fields: '") + bad +
                  "' is not a HitBatch field (t, facet, u, v, normals, material)");
  }
}

}  // namespace
}  // namespace mortar
