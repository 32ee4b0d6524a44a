// Unit tests of the equal-weight cut of the Morton curve (report §2.5.1): the ranges are checked
// for validity and each rank's load against the N/P + largest-chunk bound, computed here.
#include "partition/assign.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cstdint>
#include <random>
#include <vector>

#include "tests/partition/partition_test_util.h"

namespace mortar::partition {
namespace {

// Checks the ranges are valid and returns each rank's facet load.
std::vector<uint64_t> CheckRanges(const HeaderRanges& ranges, const std::vector<uint64_t>& hist,
                                  int ranks) {
  std::vector<uint64_t> load(ranks, 0);
  EXPECT_EQ(ranges.first.size(), static_cast<size_t>(ranks) + 1);
  if (ranges.first.size() != static_cast<size_t>(ranks) + 1) return load;
  EXPECT_EQ(ranges.first.front(), 0u);
  EXPECT_EQ(ranges.first.back(), hist.size());
  for (int r = 0; r < ranks; ++r) {
    EXPECT_LE(ranges.first[r], ranges.first[r + 1]) << "rank " << r << ": runs must be contiguous";
    for (uint64_t h = ranges.first[r]; h < ranges.first[r + 1] && h < hist.size(); ++h) {
      load[r] += hist[h];
    }
  }
  for (uint64_t h = 0; h < hist.size(); ++h) {
    const int owner = ranges.OwnerOf(h);
    EXPECT_GE(owner, 0);
    EXPECT_LT(owner, ranks);
    if (owner >= 0 && owner < ranks) {
      EXPECT_TRUE(ranges.first[owner] <= h && h < ranges.first[owner + 1])
          << "OwnerOf(" << h << ") = " << owner << " disagrees with the ranges";
    }
  }
  return load;
}

TEST(CutByWeight, EveryLoadIsAtMostNOverPPlusTheLargestChunk) {
  std::mt19937_64 rng(23);
  for (int round = 0; round < 300; ++round) {
    const int bits = static_cast<int>(rng() % 13);
    const int ranks = 1 + static_cast<int>(rng() % 17);
    std::vector<uint64_t> hist(size_t{1} << bits);
    const int style = round % 4;
    for (uint64_t& c : hist) {
      if (style == 0) c = rng() % 1000;                          // dense
      if (style == 1) c = rng() % 10 == 0 ? rng() % 100000 : 0;  // sparse, heavy
      if (style == 2) c = 1;                                     // uniform
      if (style == 3) c = (rng() % 3 == 0) ? 1 + rng() % 5 : 0;  // sparse, light
    }
    uint64_t total = 0, largest = 0;
    for (uint64_t c : hist) total += c, largest = std::max(largest, c);
    const std::vector<uint64_t> load = CheckRanges(CutByWeight(hist, ranks), hist, ranks);
    uint64_t sum = 0;
    for (int r = 0; r < ranks; ++r) {
      sum += load[r];
      // load <= N/P + largest, in integers: P·load <= N + P·largest.
      EXPECT_LE(static_cast<u128>(load[r]) * ranks,
                static_cast<u128>(total) + static_cast<u128>(largest) * ranks)
          << "rank " << r << " of " << ranks << " load " << load[r] << ", N " << total
          << ", largest " << largest << ", cells " << hist.size();
    }
    EXPECT_EQ(sum, total);
  }
}

TEST(CutByWeight, UniformCellsSplitExactly) {
  const std::vector<uint64_t> hist(64, 10);
  for (int ranks : {1, 2, 4, 8, 16, 32, 64}) {
    const std::vector<uint64_t> load = CheckRanges(CutByWeight(hist, ranks), hist, ranks);
    for (int r = 0; r < ranks; ++r) EXPECT_EQ(load[r], 640u / ranks) << r << "/" << ranks;
  }
}

TEST(CutByWeight, AllFacetsInOneCellGoToOneRank) {
  for (uint64_t cell : {uint64_t{0}, uint64_t{37}, uint64_t{127}}) {
    std::vector<uint64_t> hist(128, 0);
    hist[cell] = 1000;
    for (int ranks : {1, 2, 3, 4, 9}) {
      const HeaderRanges ranges = CutByWeight(hist, ranks);
      const std::vector<uint64_t> load = CheckRanges(ranges, hist, ranks);
      const int owner = ranges.OwnerOf(cell);
      for (int r = 0; r < ranks; ++r) EXPECT_EQ(load[r], r == owner ? 1000u : 0u);
    }
  }
}

TEST(CutByWeight, EmptyHistogram) {
  for (int ranks : {1, 2, 5}) {
    const std::vector<uint64_t> zeros(16, 0);
    const std::vector<uint64_t> load = CheckRanges(CutByWeight(zeros, ranks), zeros, ranks);
    for (uint64_t l : load) EXPECT_EQ(l, 0u);
    const std::vector<uint64_t> one_zero(1, 0);
    CheckRanges(CutByWeight(one_zero, ranks), one_zero, ranks);
  }
}

TEST(CutByWeight, MoreRanksThanCells) {
  const std::vector<uint64_t> hist = {5, 0, 3, 9};
  for (int ranks : {5, 10, 64}) {
    const std::vector<uint64_t> load = CheckRanges(CutByWeight(hist, ranks), hist, ranks);
    int busy = 0;
    for (int r = 0; r < ranks; ++r) {
      busy += load[r] > 0;
      EXPECT_TRUE(load[r] == 0 || load[r] == 5 || load[r] == 3 || load[r] == 9) << load[r];
    }
    EXPECT_EQ(busy, 3) << "each non-empty cell on its own rank";
  }
  const std::vector<uint64_t> single = {7};
  const std::vector<uint64_t> load = CheckRanges(CutByWeight(single, 4), single, 4);
  EXPECT_EQ(load[0] + load[1] + load[2] + load[3], 7u);
}

}  // namespace
}  // namespace mortar::partition
