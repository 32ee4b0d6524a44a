#include "raycast/facet_ids.h"

#include <gtest/gtest.h>

#include <cstdint>
#include <random>
#include <vector>

namespace mortar::raycast {
namespace {

TEST(FacetIds, AscendingIdsAndAHaloAfterThemTakeFourBytesEachAndReadBack) {
  std::mt19937_64 rng(3);
  std::vector<uint64_t> ids;
  uint64_t id = uint64_t{7} << 40;  // past 2^32: only the offsets are narrow
  for (int i = 0; i < 5000; ++i) ids.push_back(id += 1 + rng() % 1000);
  for (int i = 0; i < 300; ++i) ids.push_back((uint64_t{7} << 40) + rng() % 4000000);  // a halo
  const FacetIds table(ids);
  ASSERT_EQ(table.size(), ids.size());
  EXPECT_TRUE(table.narrow());
  for (size_t i = 0; i < ids.size(); ++i) ASSERT_EQ(table[i], ids[i]) << i;
  const size_t blocks = (ids.size() + FacetIds::kBlock - 1) / FacetIds::kBlock;
  EXPECT_EQ(table.bytes(), 4 * ids.size() + 8 * blocks);
}

TEST(FacetIds, ABlockSpanningTwoToThe32IdsKeepsEveryIdWide) {
  std::vector<uint64_t> ids = {5, 6, 7, (uint64_t{1} << 32) + 6, 9};
  const FacetIds table(ids);
  EXPECT_FALSE(table.narrow());
  for (size_t i = 0; i < ids.size(); ++i) EXPECT_EQ(table[i], ids[i]);
  EXPECT_EQ(table.bytes(), 8 * ids.size());
  const FacetIds empty{std::vector<uint64_t>{}};
  EXPECT_EQ(empty.size(), 0u);
}

}  // namespace
}  // namespace mortar::raycast
