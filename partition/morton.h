// 2D Morton codes of facet centroids (FORMATS.md §2): 42 bits per axis, 84-bit codes, and the
// n-bit header that names a facet's Scene Chunk.
#pragma once

#include <cstdint>

namespace mortar::partition {

using MortonCode = unsigned __int128;

inline constexpr int kMortonAxisBits = 42;
inline constexpr int kMortonCodeBits = 2 * kMortonAxisBits;
inline constexpr uint64_t kMortonAxisMax = (uint64_t{1} << kMortonAxisBits) - 1;

// Normalises coordinate `c` into the box axis [lo, lo + extent] and quantises it to 42 bits:
// min(floor(2^42 · (c - lo) / extent), 2^42 - 1); an axis of zero extent gives 0.
uint64_t QuantizeAxis(double c, double lo, double extent);

// Interleaves two 42-bit integers, most significant first, x before y (code bit 83 is x bit 41,
// code bit 0 is y bit 0).
MortonCode InterleaveBits(uint64_t xi, uint64_t yi);

// The top `header_bits` bits of an 84-bit code.
inline uint64_t MortonHeader(MortonCode code, int header_bits) {
  return header_bits == 0 ? 0 : static_cast<uint64_t>(code >> (kMortonCodeBits - header_bits));
}

// The top 64 bits of an 84-bit code: every cell prefix up to 64 bits (FORMATS.md §2.1) is a
// prefix of it.
inline uint64_t Code64(MortonCode code) {
  return static_cast<uint64_t>(code >> (kMortonCodeBits - 64));
}
// The `bits`-bit prefix of a code's top 64 bits, and where a cell of `bits` bits and prefix
// `prefix` starts on the 64-bit curve (cells in curve order are cells in order of their start).
inline uint64_t CellPrefix(uint64_t code64, int bits) {
  return bits == 0 ? 0 : code64 >> (64 - bits);
}
inline uint64_t CellStart(uint64_t prefix, int bits) {
  return bits == 0 ? 0 : prefix << (64 - bits);
}

// n = ceil(log2(N / m)) clamped to [0, 84]; 0 when N <= m. Exact integer arithmetic; m >= 1.
// N < 2^64 keeps n <= 64, so a header always fits in a u64.
int HeaderBits(uint64_t facet_count, uint64_t min_facets_per_chunk);

// The Morton frame of a global bounding box: origin and extent of the x and y axes.
struct MortonFrame {
  double lo_x = 0, lo_y = 0, extent_x = 0, extent_y = 0;

  static MortonFrame FromBox(const double box[6]) {
    return {box[0], box[1], box[3] - box[0], box[4] - box[1]};
  }
  // The top 64 bits of a centroid's code (Code64); a facet's centroid is (a + b + c) / 3 in f64,
  // summed in vertex order, as FacetHeader does.
  uint64_t CentroidCode64(double cx, double cy) const {
    return Code64(
        InterleaveBits(QuantizeAxis(cx, lo_x, extent_x), QuantizeAxis(cy, lo_y, extent_y)));
  }
  // Header of `header_bits` <= 64 bits of a centroid (cx, cy): its code's prefix.
  uint64_t CentroidHeader(double cx, double cy, int header_bits) const {
    return CellPrefix(CentroidCode64(cx, cy), header_bits);
  }
  // Header of the facet with vertices a, b, c (xyz each).
  uint64_t FacetHeader(const double* a, const double* b, const double* c, int header_bits) const {
    return CentroidHeader((a[0] + b[0] + c[0]) / 3.0, (a[1] + b[1] + c[1]) / 3.0, header_bits);
  }
};

}  // namespace mortar::partition
