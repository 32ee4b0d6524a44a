#include "partition/morton.h"

#include <cmath>

namespace mortar::partition {
namespace {

// Spreads the low 32 bits of v to the even bit positions of a u64 (bit i -> bit 2i).
uint64_t Spread32(uint64_t v) {
  v &= 0xffffffffull;
  v = (v | (v << 16)) & 0x0000ffff0000ffffull;
  v = (v | (v << 8)) & 0x00ff00ff00ff00ffull;
  v = (v | (v << 4)) & 0x0f0f0f0f0f0f0f0full;
  v = (v | (v << 2)) & 0x3333333333333333ull;
  v = (v | (v << 1)) & 0x5555555555555555ull;
  return v;
}

}  // namespace

uint64_t QuantizeAxis(double c, double lo, double extent) {
  if (!(extent > 0)) return 0;
  const double scaled = std::floor((c - lo) / extent * 4398046511104.0);  // 2^42
  // The centroid of in-box vertices can round a hair outside [lo, lo + extent]; clamp both ends.
  if (!(scaled > 0)) return 0;
  if (scaled >= 4398046511103.0) return kMortonAxisMax;
  return static_cast<uint64_t>(scaled);
}

MortonCode InterleaveBits(uint64_t xi, uint64_t yi) {
  // Low 32 bits of each axis fill code bits 0..63; the high 10 fill bits 64..83.
  const uint64_t low = (Spread32(xi) << 1) | Spread32(yi);
  const uint64_t high = (Spread32(xi >> 32) << 1) | Spread32(yi >> 32);
  return (static_cast<MortonCode>(high) << 64) | low;
}

int HeaderBits(uint64_t facet_count, uint64_t min_facets_per_chunk) {
  if (min_facets_per_chunk == 0 || facet_count <= min_facets_per_chunk) return 0;
  int n = 0;
  // Smallest n with m * 2^n >= N, the exact form of ceil(log2(N / m)).
  while (n < kMortonCodeBits &&
         (static_cast<MortonCode>(min_facets_per_chunk) << n) < facet_count) {
    ++n;
  }
  return n;
}

}  // namespace mortar::partition
