// Unit tests of the partition pipeline's pure parts: Morton codes and header length
// (FORMATS.md §2), slice arithmetic (report eqs. 2.3–2.5), dedup/remap and the radix sort, the
// equal-weight cut, and chunk files (FORMATS.md §3). Each is checked against an independent
// reference written here, not against the implementation's own helpers.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <map>
#include <random>
#include <string>
#include <vector>

#include "partition/assign.h"
#include "partition/morton.h"
#include "partition/remap.h"
#include "partition/scene_chunk.h"
#include "partition/slice_load.h"
#include "tests/common/test_support.h"

namespace mortar::partition {
namespace {

using u128 = unsigned __int128;
constexpr uint64_t kAxisMask = (uint64_t{1} << 42) - 1;

bool Contains(const std::string& haystack, const std::string& needle) {
  return haystack.find(needle) != std::string::npos;
}

// FORMATS.md §2 literally: code bit 2k+1 is Xi bit k, code bit 2k is Yi bit k.
u128 ReferenceInterleave(uint64_t xi, uint64_t yi) {
  u128 code = 0;
  for (int k = 0; k < 42; ++k) {
    code |= static_cast<u128>((xi >> k) & 1) << (2 * k + 1);
    code |= static_cast<u128>((yi >> k) & 1) << (2 * k);
  }
  return code;
}

// FORMATS.md §2 literally: Xi = min(floor(2^42 · Xn), 2^42 - 1), Xn = 0 on a zero-extent axis.
uint64_t ReferenceQuantize(double c, double lo, double extent) {
  if (extent == 0) return 0;
  const double scaled = std::floor(std::ldexp((c - lo) / extent, 42));
  if (scaled <= 0) return 0;
  return scaled >= std::ldexp(1.0, 42) - 1 ? kAxisMask : static_cast<uint64_t>(scaled);
}

// n = ceil(log2(N / m)) in exact integers: the smallest n with m · 2^n >= N, clamped to [0, 84].
int ReferenceHeaderBits(uint64_t n_facets, uint64_t m) {
  int n = 0;
  while (n < 84 && (static_cast<u128>(m) << n) < n_facets) ++n;
  return n;
}

// --- Morton codes ---

TEST(Morton, InterleaveMatchesBitByBitReferenceOnRandomPairs) {
  std::mt19937_64 rng(42);
  for (int i = 0; i < 20000; ++i) {
    const uint64_t xi = rng() & kAxisMask, yi = rng() & kAxisMask;
    ASSERT_TRUE(InterleaveBits(xi, yi) == ReferenceInterleave(xi, yi)) << xi << ", " << yi;
  }
}

TEST(Morton, InterleaveOfZeroAllOnesAndSingleBits) {
  EXPECT_TRUE(InterleaveBits(0, 0) == 0);
  const u128 all84 = (static_cast<u128>(1) << 84) - 1;
  EXPECT_TRUE(InterleaveBits(kAxisMask, kAxisMask) == all84);
  EXPECT_TRUE(InterleaveBits(kAxisMask, 0) == ReferenceInterleave(kAxisMask, 0));
  EXPECT_TRUE(InterleaveBits(0, kAxisMask) == ReferenceInterleave(0, kAxisMask));
  // Code bit 83 is Xi bit 41, bit 82 is Yi bit 41, bit 1 is Xi bit 0, bit 0 is Yi bit 0.
  EXPECT_TRUE(InterleaveBits(uint64_t{1} << 41, 0) == static_cast<u128>(1) << 83);
  EXPECT_TRUE(InterleaveBits(0, uint64_t{1} << 41) == static_cast<u128>(1) << 82);
  EXPECT_TRUE(InterleaveBits(1, 0) == 2);
  EXPECT_TRUE(InterleaveBits(0, 1) == 1);
  for (int k = 0; k < 42; ++k) {
    EXPECT_TRUE(InterleaveBits(uint64_t{1} << k, 0) == static_cast<u128>(1) << (2 * k + 1)) << k;
    EXPECT_TRUE(InterleaveBits(0, uint64_t{1} << k) == static_cast<u128>(1) << (2 * k)) << k;
  }
}

TEST(Morton, HeaderIsTheTopBitsOfTheCode) {
  std::mt19937_64 rng(7);
  for (int i = 0; i < 2000; ++i) {
    const u128 code = ReferenceInterleave(rng() & kAxisMask, rng() & kAxisMask);
    for (int n : {0, 1, 2, 3, 7, 12, 24, 40, 63, 64}) {
      const uint64_t want = n == 0 ? 0 : static_cast<uint64_t>(code >> (84 - n));
      ASSERT_EQ(MortonHeader(code, n), want) << "n=" << n;
    }
  }
  const u128 all84 = (static_cast<u128>(1) << 84) - 1;
  EXPECT_EQ(MortonHeader(all84, 6), 63u);
  EXPECT_EQ(MortonHeader(all84, 64), ~uint64_t{0});
}

TEST(Morton, QuantizeAxisEndsOfTheBox) {
  EXPECT_EQ(QuantizeAxis(10.0, 10.0, 5.0), 0u);
  // The max face maps inside 42 bits: 2^42 · 1 is clamped to 2^42 - 1.
  EXPECT_EQ(QuantizeAxis(15.0, 10.0, 5.0), kAxisMask);
  EXPECT_EQ(QuantizeAxis(12.5, 10.0, 5.0), uint64_t{1} << 41);
  EXPECT_EQ(QuantizeAxis(500000.0 + 1000.0, 500000.0, 1000.0), kAxisMask);
}

TEST(Morton, QuantizeAxisOfZeroExtentIsZero) {
  for (double c : {-1e300, -1.0, 0.0, 3.0, 1e300}) {
    EXPECT_EQ(QuantizeAxis(c, 3.0, 0.0), 0u) << c;
  }
}

TEST(Morton, QuantizeAxisClampsValuesSlightlyOutsideTheBox) {
  const double lo = 0.1, hi = 0.7, extent = hi - lo;
  EXPECT_EQ(QuantizeAxis(std::nextafter(lo, -1.0), lo, extent), 0u);
  EXPECT_EQ(QuantizeAxis(std::nextafter(lo + extent, 2.0), lo, extent), kAxisMask);
  EXPECT_EQ(QuantizeAxis(lo - 10 * extent, lo, extent), 0u);
  EXPECT_EQ(QuantizeAxis(lo + 10 * extent, lo, extent), kAxisMask);
}

TEST(Morton, CentroidOfVerticesOnTheBoxFaceRoundsOutsideAndIsClamped) {
  // (v + v + v) / 3 in f64 is not always v: find values where it lands just above or below.
  double above = 0, below = 0;
  for (int k = 1; k < 100000 && (above == 0 || below == 0); ++k) {
    const double v = 0.001 * k + 0.0001;
    const double c = (v + v + v) / 3.0;
    if (c > v && above == 0) above = v;
    if (c < v && below == 0) below = v;
  }
  ASSERT_NE(above, 0.0);
  ASSERT_NE(below, 0.0);
  // A box whose max face is `above`: the centroid of three vertices on that face lies outside.
  const double c_hi = (above + above + above) / 3.0;
  ASSERT_GT(c_hi, above);
  EXPECT_EQ(QuantizeAxis(c_hi, 0.0, above), kAxisMask);
  // A box whose min face is `below`: the centroid falls under lo and must give 0, not wrap.
  const double c_lo = (below + below + below) / 3.0;
  ASSERT_LT(c_lo, below);
  EXPECT_EQ(QuantizeAxis(c_lo, below, 1.0), 0u);
  // Through the facet path: all three vertices at the max corner give the all-ones header.
  const double box[6] = {0.0, 0.0, 0.0, above, above, 1.0};
  const MortonFrame frame = MortonFrame::FromBox(box);
  const double v[3] = {above, above, 0.5};
  EXPECT_EQ(frame.FacetHeader(v, v, v, 10), 1023u);
  const double w[3] = {0.0, 0.0, 0.5};
  EXPECT_EQ(frame.FacetHeader(w, w, w, 10), 0u);
}

TEST(Morton, QuantizeAxisMatchesTheFormulaOnRandomValues) {
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  for (int i = 0; i < 20000; ++i) {
    const double lo = i % 2 ? 500000.0 + unit(rng) : -unit(rng) * 10;
    const double extent = i % 3 ? unit(rng) * 1000 + 1e-9 : 1.0;
    const double c = lo + unit(rng) * extent;
    ASSERT_EQ(QuantizeAxis(c, lo, extent), ReferenceQuantize(c, lo, extent))
        << c << " in [" << lo << ", +" << extent << "]";
  }
}

// --- Header length ---

TEST(HeaderBits, ZeroWhenFacetsFitOneChunk) {
  EXPECT_EQ(HeaderBits(0, 1), 0);
  EXPECT_EQ(HeaderBits(1, 1), 0);
  EXPECT_EQ(HeaderBits(100, 100), 0);
  EXPECT_EQ(HeaderBits(5, 100), 0);
  EXPECT_EQ(HeaderBits(~uint64_t{0}, ~uint64_t{0}), 0);
}

TEST(HeaderBits, OneFacetMoreThanMNeedsOneBit) {
  EXPECT_EQ(HeaderBits(101, 100), 1);
  EXPECT_EQ(HeaderBits(2, 1), 1);
  EXPECT_EQ(HeaderBits(100001, 100000), 1);
}

TEST(HeaderBits, ExactPowersOfTwo) {
  for (int k = 0; k < 60; ++k) {
    for (uint64_t m : {uint64_t{1}, uint64_t{3}, uint64_t{100}, uint64_t{100000}}) {
      const u128 n_facets = static_cast<u128>(m) << k;
      if (n_facets >> 64) continue;
      const uint64_t n = static_cast<uint64_t>(n_facets);
      EXPECT_EQ(HeaderBits(n, m), k) << "N = " << m << "·2^" << k;
      if (n < ~uint64_t{0}) {
        EXPECT_EQ(HeaderBits(n + 1, m), k + 1) << "N = " << m << "·2^" << k << "+1";
      }
    }
  }
}

TEST(HeaderBits, HugeCountsStayInRange) {
  EXPECT_EQ(HeaderBits(~uint64_t{0}, 1), 64);
  EXPECT_EQ(HeaderBits(uint64_t{1} << 63, 1), 63);
  EXPECT_EQ(HeaderBits((uint64_t{1} << 63) + 1, 1), 64);
  EXPECT_EQ(HeaderBits(~uint64_t{0}, uint64_t{1} << 63), 1);
  EXPECT_EQ(HeaderBits(~uint64_t{0}, (uint64_t{1} << 62) + 1), 2);
}

TEST(HeaderBits, MatchesTheExactReferenceAndTheClamp) {
  std::mt19937_64 rng(11);
  for (int i = 0; i < 20000; ++i) {
    const uint64_t n_facets = rng() >> (rng() % 64);
    const uint64_t m = std::max<uint64_t>(1, rng() >> (rng() % 64));
    const int n = HeaderBits(n_facets, m);
    ASSERT_EQ(n, ReferenceHeaderBits(n_facets, m)) << n_facets << " / " << m;
    ASSERT_GE(n, 0);
    ASSERT_LE(n, 84);
  }
}

// --- Slices (report eqs. 2.3–2.5) ---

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

// --- Dedup, remap and radix sort ---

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

// --- Equal-weight cut ---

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

// --- Chunk files ---

SceneChunk MakeChunk(uint32_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> coord(-1000.0, 1000.0);
  SceneChunk c;
  c.header_bits = 6;
  c.header = 37;
  const uint64_t nv = 50, nf = 80;
  std::vector<double> xyz(3 * nv);
  for (double& v : xyz) v = 500000.0 + coord(rng);
  std::vector<uint32_t> facets(3 * nf);
  for (uint32_t& f : facets) f = static_cast<uint32_t>(rng() % nv);
  std::vector<uint64_t> ids(nf);
  uint64_t id = rng() % 100;
  for (uint64_t& g : ids) g = (id += 1 + rng() % 1000);
  c.xyz.assign(xyz.begin(), xyz.end());
  c.facets.assign(facets.begin(), facets.end());
  c.global_ids.assign(ids.begin(), ids.end());
  ComputeAabb(c);
  return c;
}

template <class V>
std::vector<typename V::value_type> Plain(const V& v) {
  return {v.begin(), v.end()};
}

TEST(ChunkFile, NamesAreLowercaseHexPaddedToCeilNOverFour) {
  EXPECT_EQ(ChunkFileName(0, 0), "chunk-0.mchunk");
  EXPECT_EQ(ChunkFileName(1, 1), "chunk-1.mchunk");
  EXPECT_EQ(ChunkFileName(5, 6), "chunk-05.mchunk");
  EXPECT_EQ(ChunkFileName(0xab, 8), "chunk-ab.mchunk");
  EXPECT_EQ(ChunkFileName(0x1ab, 9), "chunk-1ab.mchunk");
  EXPECT_EQ(ChunkFileName(3, 9), "chunk-003.mchunk");
  EXPECT_EQ(ChunkFileName(~uint64_t{0}, 64), "chunk-ffffffffffffffff.mchunk");
}

TEST(ChunkFile, AabbBoundsTheVerticesExactly) {
  SceneChunk c = MakeChunk(1);
  for (int axis = 0; axis < 3; ++axis) {
    double lo = c.xyz[axis], hi = c.xyz[axis];
    for (size_t i = axis; i < c.xyz.size(); i += 3)
      lo = std::min(lo, c.xyz[i]), hi = std::max(hi, c.xyz[i]);
    EXPECT_EQ(c.aabb[axis], lo);
    EXPECT_EQ(c.aabb[axis + 3], hi);
  }
}

TEST(ChunkFile, RoundTripsExactlyAndHasTheFormatsLayout) {
  testing::TempDir dir;
  const SceneChunk c = MakeChunk(2);
  const std::string path = dir.File(ChunkFileName(c.header, c.header_bits));
  ASSERT_TRUE(WriteChunkFile(path, c).ok());
  const std::string bytes = testing::ReadFileBytes(path);
  ASSERT_EQ(bytes.size(), c.FileBytes());
  ASSERT_EQ(bytes.size(), 128 + 24 * c.vertex_count() + 20 * c.facet_count());
  EXPECT_EQ(bytes.substr(0, 8), "MORTCHNK");
  uint32_t u32;
  uint64_t u64;
  std::memcpy(&u32, bytes.data() + 8, 4);
  EXPECT_EQ(u32, 1u);
  std::memcpy(&u32, bytes.data() + 12, 4);
  EXPECT_EQ(u32, 6u);
  std::memcpy(&u64, bytes.data() + 16, 8);
  EXPECT_EQ(u64, 37u);
  std::memcpy(&u64, bytes.data() + 24, 8);
  EXPECT_EQ(u64, c.vertex_count());
  std::memcpy(&u64, bytes.data() + 32, 8);
  EXPECT_EQ(u64, c.facet_count());
  EXPECT_EQ(bytes.substr(88, 40), std::string(40, '\0')) << "reserved bytes must be zero";
  EXPECT_EQ(std::memcmp(bytes.data() + 40, c.aabb.data(), 48), 0);
  EXPECT_EQ(std::memcmp(bytes.data() + 128, c.xyz.data(), 24 * c.vertex_count()), 0);

  absl::StatusOr<SceneChunk> back = ReadChunkFile(path);
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(back->header_bits, c.header_bits);
  EXPECT_EQ(back->header, c.header);
  EXPECT_EQ(back->aabb, c.aabb);
  EXPECT_EQ(Plain(back->xyz), Plain(c.xyz));
  EXPECT_EQ(Plain(back->facets), Plain(c.facets));
  EXPECT_EQ(Plain(back->global_ids), Plain(c.global_ids));
}

TEST(ChunkFile, WriteRefusesAnExistingPath) {
  testing::TempDir dir;
  const std::string path = dir.File("chunk-25.mchunk");
  testing::WriteFileBytes(path, "keep me");
  EXPECT_FALSE(WriteChunkFile(path, MakeChunk(3)).ok());
  EXPECT_EQ(testing::ReadFileBytes(path), "keep me");
}

class CorruptChunk : public ::testing::Test {
 protected:
  void SetUp() override {
    chunk_ = MakeChunk(4);
    ASSERT_TRUE(WriteChunkFile(dir_.File("good.mchunk"), chunk_).ok());
    good_ = testing::ReadFileBytes(dir_.File("good.mchunk"));
  }
  // Writes `bytes` as a chunk file and returns ReadChunkFile's error message ("" if it was read).
  std::string ReadBack(const std::string& bytes) {
    const std::string path = dir_.File("bad-" + std::to_string(files_++) + ".mchunk");
    testing::WriteFileBytes(path, bytes);
    absl::StatusOr<SceneChunk> c = ReadChunkFile(path);
    if (c.ok()) return "";
    std::string message(c.status().message());
    EXPECT_TRUE(Contains(message, path)) << "the error must name the file: " << message;
    return message;
  }
  template <class T>
  std::string With(size_t offset, T value) {
    std::string b = good_;
    std::memcpy(b.data() + offset, &value, sizeof value);
    return b;
  }
  testing::TempDir dir_;
  SceneChunk chunk_;
  std::string good_;
  int files_ = 0;
};

TEST_F(CorruptChunk, TheGoodFileReads) { EXPECT_EQ(ReadBack(good_), ""); }

TEST_F(CorruptChunk, WrongMagic) {
  std::string b = good_;
  b[3] = 'X';
  EXPECT_TRUE(Contains(ReadBack(b), "magic"));
}

TEST_F(CorruptChunk, WrongVersionAndHeaderBits) {
  EXPECT_TRUE(Contains(ReadBack(With<uint32_t>(8, 2)), "version 2"));
  EXPECT_TRUE(Contains(ReadBack(With<uint32_t>(12, 65)), "header_bits 65"));
}

TEST_F(CorruptChunk, SizesThatDisagreeWithTheHeader) {
  EXPECT_TRUE(Contains(ReadBack(good_.substr(0, good_.size() - 1)), "header implies"));
  EXPECT_TRUE(Contains(ReadBack(good_ + "x"), "header implies"));
  EXPECT_TRUE(Contains(ReadBack(With<uint64_t>(24, chunk_.vertex_count() + 1)), "header implies"));
  EXPECT_TRUE(Contains(ReadBack(With<uint64_t>(32, chunk_.facet_count() - 1)), "header implies"));
  // Counts whose byte size overflows 64 bits must be caught before any allocation.
  EXPECT_FALSE(ReadBack(With<uint64_t>(24, uint64_t{1} << 62)).empty());
  EXPECT_FALSE(ReadBack(With<uint64_t>(32, ~uint64_t{0})).empty());
  EXPECT_TRUE(Contains(ReadBack(good_.substr(0, 100)), "128-byte header"));
  EXPECT_FALSE(ReadBack("").empty());
}

TEST_F(CorruptChunk, LocalIndexOutOfRange) {
  const size_t facets_at = 128 + 24 * chunk_.vertex_count();
  const std::string msg =
      ReadBack(With<uint32_t>(facets_at + 4 * 7, static_cast<uint32_t>(chunk_.vertex_count())));
  EXPECT_TRUE(Contains(msg, "local index")) << msg;
  EXPECT_TRUE(Contains(msg, "offset " + std::to_string(facets_at + 28))) << msg;
}

TEST_F(CorruptChunk, GlobalIdsNotAscending) {
  const size_t ids_at = 128 + 24 * chunk_.vertex_count() + 12 * chunk_.facet_count();
  EXPECT_TRUE(
      Contains(ReadBack(With<uint64_t>(ids_at + 8 * 5, chunk_.global_ids[3])), "not ascending"));
  // A repeated id is as wrong as a smaller one.
  EXPECT_TRUE(
      Contains(ReadBack(With<uint64_t>(ids_at + 8 * 5, chunk_.global_ids[4])), "not ascending"));
}

TEST_F(CorruptChunk, MissingFile) {
  absl::StatusOr<SceneChunk> c = ReadChunkFile(dir_.File("nope.mchunk"));
  ASSERT_FALSE(c.ok());
  EXPECT_TRUE(Contains(std::string(c.status().message()), "nope.mchunk"));
}

}  // namespace
}  // namespace mortar::partition
