// Step 3 (report §2.5.1): chunk-to-rank assignment by an equal-weight cut of the Morton curve.
#pragma once

#include <cstdint>
#include <vector>

namespace mortar::partition {

// Above this many Morton cells the dense global histogram (8 bytes a cell on every rank) is
// refused: it would mean chunks of a handful of facets each.
inline constexpr int kMaxHeaderBits = 24;

// Contiguous runs of headers per rank: rank r owns headers [first[r], first[r + 1]).
struct HeaderRanges {
  std::vector<uint64_t> first;  // ranks + 1 entries; first[0] = 0, first[ranks] = 2^n

  int OwnerOf(uint64_t header) const;
};

// Cuts the curve where the running facet count crosses k·N/P: a cell goes to the rank whose share
// holds the cell's midpoint, so every rank's load is at most N/P + the largest chunk. `histogram`
// has 2^n facet counts (the same on every rank).
HeaderRanges CutByWeight(const std::vector<uint64_t>& histogram, int ranks);

}  // namespace mortar::partition
