#include "raycast/facet_ids.h"

#include <gtest/gtest.h>

#include <cstdint>
#include <random>
#include <vector>

namespace mortar::raycast {
namespace {

// A chunk's ids: a run of nearby ascending ids (a block of them spans fewer than 2^16), a run
// of ids spread wider (a grid patch over many mesh rows), and a halo from anywhere near.
TEST(FacetIds, BlocksTakeTwoOrFourBytesAnIdByTheirSpanAndReadBack) {
  std::mt19937_64 rng(3);
  std::vector<uint64_t> ids;
  uint64_t id = uint64_t{7} << 40;  // past 2^32: only the offsets are narrow
  for (size_t i = 0; i < 2 * FacetIds::kBlock; ++i) ids.push_back(id += 1 + rng() % 30);
  for (size_t i = 0; i < 2 * FacetIds::kBlock; ++i) ids.push_back(id += 1 + rng() % 1000);
  for (int i = 0; i < 300; ++i) ids.push_back((uint64_t{7} << 40) + rng() % 4000000);  // a halo
  const FacetIds table(ids);
  ASSERT_EQ(table.size(), ids.size());
  EXPECT_TRUE(table.narrow());
  for (size_t i = 0; i < ids.size(); ++i) ASSERT_EQ(table[i], ids[i]) << i;
  EXPECT_EQ(table.blocks_of_u16(), 2u);
  const size_t blocks = (ids.size() + FacetIds::kBlock - 1) / FacetIds::kBlock;
  EXPECT_EQ(table.bytes(), 2 * (2 * FacetIds::kBlock) + 4 * (ids.size() - 2 * FacetIds::kBlock) +
                               16 * blocks);
  for (size_t i : {size_t{0}, FacetIds::kBlock + 5, ids.size() - 1}) {
    EXPECT_NE(table.address(i), nullptr);
  }
}

TEST(FacetIds, ABlockSpanningTwoToThe32IdsKeepsEveryIdWide) {
  std::vector<uint64_t> ids = {5, 6, 7, (uint64_t{1} << 32) + 6, 9};
  const FacetIds table(ids);
  EXPECT_FALSE(table.narrow());
  for (size_t i = 0; i < ids.size(); ++i) EXPECT_EQ(table[i], ids[i]);
  EXPECT_EQ(table.bytes(), 8 * ids.size());
  const FacetIds empty{std::vector<uint64_t>{}};
  EXPECT_EQ(empty.size(), 0u);
  EXPECT_EQ(empty.bytes(), 0u);
}

}  // namespace
}  // namespace mortar::raycast
