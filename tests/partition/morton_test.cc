// Unit tests of Morton codes and the header length (FORMATS.md §2), each checked against an
// independent reference written here, not against the implementation's own helpers.
#include "partition/morton.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <random>

#include "tests/partition/partition_test_util.h"

namespace mortar::partition {
namespace {

constexpr uint64_t kAxisMask = (uint64_t{1} << 42) - 1;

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

}  // namespace
}  // namespace mortar::partition
