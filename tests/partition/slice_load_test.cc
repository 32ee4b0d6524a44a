// Unit tests of the slice arithmetic of the parallel load (report eqs. 2.3–2.5), checked against
// the formulas written out here.
#include "partition/slice_load.h"

#include <gtest/gtest.h>

#include <cstdint>

namespace mortar::partition {
namespace {

TEST(SliceForRank, RankStartsAtRTimesFloorNOverPAndTheLastRunsToN) {
  for (uint64_t n : {uint64_t{0}, uint64_t{1}, uint64_t{7}, uint64_t{100}, uint64_t{1001},
                     (uint64_t{1} << 40) + 3}) {
    for (int p : {1, 2, 3, 4, 7, 16}) {
      const uint64_t per = n / static_cast<uint64_t>(p);
      uint64_t next = 0;
      for (int r = 0; r < p; ++r) {
        const FacetSlice s = SliceForRank(n, r, p);
        EXPECT_EQ(s.begin, static_cast<uint64_t>(r) * per) << n << " " << r << "/" << p;
        EXPECT_EQ(s.end, r == p - 1 ? n : (static_cast<uint64_t>(r) + 1) * per);
        EXPECT_EQ(s.begin, next) << "slices must tile [0, N)";
        EXPECT_EQ(s.size(), s.end - s.begin);
        next = s.end;
      }
      EXPECT_EQ(next, n);
    }
  }
}

TEST(SliceForRank, FewerFacetsThanRanksGoAllToTheLastRank) {
  for (int r = 0; r < 3; ++r) EXPECT_EQ(SliceForRank(3, r, 4).size(), 0u) << r;
  const FacetSlice last = SliceForRank(3, 3, 4);
  EXPECT_EQ(last.begin, 0u);
  EXPECT_EQ(last.end, 3u);
  EXPECT_EQ(SliceForRank(0, 0, 1).size(), 0u);
}

TEST(SliceForRank, VertexSlicesSplitTheSameWay) {
  for (int r = 0; r < 5; ++r) {
    const FacetSlice s = VertexSliceForRank(23, r, 5);
    EXPECT_EQ(s.begin, 4u * r);
    EXPECT_EQ(s.end, r == 4 ? 23u : 4u * (r + 1));
  }
}

}  // namespace
}  // namespace mortar::partition
