// Unit tests of dedup/remap and the radix sort, checked against std::map and std::stable_sort,
// not against the implementation's own helpers.
#include "partition/remap.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cstdint>
#include <map>
#include <random>
#include <vector>

#include "common/big_vector.h"

namespace mortar::partition {
namespace {

void ExpectRemapMatchesMap(const std::vector<uint64_t>& refs, uint64_t id_limit) {
  absl::StatusOr<Remap> remap = DedupAndRemap(refs.data(), refs.size(), id_limit);
  ASSERT_TRUE(remap.ok()) << remap.status();
  std::map<uint64_t, uint32_t> index;
  for (uint64_t id : refs) index.emplace(id, 0);
  uint32_t next = 0;
  for (auto& [id, slot] : index) slot = next++;
  ASSERT_EQ(remap->unique_ids.size(), index.size());
  size_t k = 0;
  for (const auto& [id, slot] : index) ASSERT_EQ(remap->unique_ids[k++], id);
  ASSERT_EQ(remap->local.size(), refs.size());
  for (size_t i = 0; i < refs.size(); ++i) {
    ASSERT_EQ(remap->local[i], index.at(refs[i])) << "ref " << i << " = " << refs[i];
  }
}

TEST(Remap, RandomReferencesWithDuplicatesMatchAMap) {
  std::mt19937_64 rng(5);
  for (int round = 0; round < 40; ++round) {
    const uint64_t id_limit = 1 + rng() % (round % 2 ? 100 : 1000000);
    const size_t count = 1 + rng() % 5000;
    std::vector<uint64_t> refs(count);
    for (uint64_t& r : refs) r = rng() % id_limit;
    ExpectRemapMatchesMap(refs, id_limit);
  }
}

TEST(Remap, EmptyInput) {
  absl::StatusOr<Remap> remap = DedupAndRemap(nullptr, 0, 10);
  ASSERT_TRUE(remap.ok()) << remap.status();
  EXPECT_TRUE(remap->unique_ids.empty());
  EXPECT_TRUE(remap->local.empty());
}

TEST(Remap, SingleAndAllEqualReferences) {
  ExpectRemapMatchesMap({0}, 1);
  ExpectRemapMatchesMap({41}, 42);
  ExpectRemapMatchesMap(std::vector<uint64_t>(999, 7), 8);
  ExpectRemapMatchesMap(std::vector<uint64_t>(10, 0), 1);
}

TEST(Remap, IdsNearTwoToThe40) {
  std::mt19937_64 rng(9);
  const uint64_t base = (uint64_t{1} << 40) - 50;
  const uint64_t id_limit = (uint64_t{1} << 40) + 100;
  std::vector<uint64_t> refs(30000);
  for (uint64_t& r : refs) r = base + rng() % 150;
  refs.push_back(id_limit - 1);
  refs.push_back(0);
  ExpectRemapMatchesMap(refs, id_limit);
}

TEST(Remap, IdsTooWideToPackWithTheirSlots) {
  // 64-bit ids leave no room for the slot: the comparison-sort path.
  std::mt19937_64 rng(13);
  std::vector<uint64_t> refs(5000);
  for (uint64_t& r : refs) r = (uint64_t{1} << 63) + rng() % 300;
  refs.push_back(~uint64_t{0} - 1);
  ExpectRemapMatchesMap(refs, ~uint64_t{0});
}

TEST(Remap, BitWidth) {
  EXPECT_EQ(BitWidth(0), 0);
  EXPECT_EQ(BitWidth(1), 1);
  EXPECT_EQ(BitWidth(2), 2);
  EXPECT_EQ(BitWidth(255), 8);
  EXPECT_EQ(BitWidth(256), 9);
  EXPECT_EQ(BitWidth(~uint64_t{0}), 64);
}

TEST(RadixSortBits, StableSortByTheBitRangeOnly) {
  std::mt19937_64 rng(17);
  struct Range {
    int lo, hi;
  };
  for (Range range : {Range{0, 64}, Range{0, 13}, Range{5, 17}, Range{20, 44}, Range{40, 41},
                      Range{0, 1}, Range{52, 64}, Range{7, 32}}) {
    const uint64_t mask = range.hi - range.lo == 64
                              ? ~uint64_t{0}
                              : ((uint64_t{1} << (range.hi - range.lo)) - 1) << range.lo;
    // Few distinct sort keys and random other bits: stability is visible in the other bits.
    BigVector<uint64_t> keys(20000), scratch;
    for (uint64_t& k : keys) k = (rng() & ~mask) | ((rng() % 37 * 0x9e3779b97f4a7c15ull) & mask);
    std::vector<uint64_t> want(keys.begin(), keys.end());
    std::stable_sort(want.begin(), want.end(),
                     [&](uint64_t a, uint64_t b) { return (a & mask) < (b & mask); });
    RadixSortBits(keys, range.lo, range.hi, scratch);
    EXPECT_TRUE(std::equal(keys.begin(), keys.end(), want.begin(), want.end()))
        << "bits [" << range.lo << ", " << range.hi << ")";
  }
}

TEST(RadixSortBits, EmptyRangeAndTinyInputsAreLeftAlone) {
  BigVector<uint64_t> keys = {5, 3, 9}, scratch;
  RadixSortBits(keys, 4, 4, scratch);
  EXPECT_EQ(std::vector<uint64_t>(keys.begin(), keys.end()), (std::vector<uint64_t>{5, 3, 9}));
  BigVector<uint64_t> one = {42}, none;
  RadixSortBits(one, 0, 64, scratch);
  RadixSortBits(none, 0, 64, scratch);
  EXPECT_EQ(one.size(), 1u);
  EXPECT_EQ(one[0], 42u);
  EXPECT_TRUE(none.empty());
}

}  // namespace
}  // namespace mortar::partition
