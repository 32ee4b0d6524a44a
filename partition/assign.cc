#include "partition/assign.h"

#include <algorithm>

namespace mortar::partition {

int HeaderRanges::OwnerOf(uint64_t header) const {
  auto it = std::upper_bound(first.begin(), first.end(), header);
  return static_cast<int>(it - first.begin()) - 1;
}

HeaderRanges CutByWeight(const std::vector<uint64_t>& histogram, int ranks) {
  using u128 = unsigned __int128;
  const uint64_t cells = histogram.size();
  uint64_t total = 0;
  for (uint64_t c : histogram) total += c;
  HeaderRanges out;
  out.first.assign(static_cast<size_t>(ranks) + 1, cells);
  out.first[0] = 0;
  if (total == 0) return out;
  // owner(h) = floor(P·(2·S_h + c_h) / (2N)), monotone in h, so owners form contiguous runs.
  uint64_t before = 0;
  int next_rank = 1;
  for (uint64_t h = 0; h < cells && next_rank < ranks; ++h) {
    const uint64_t c = histogram[h];
    if (c > 0) {
      const u128 mid2 = static_cast<u128>(before) * 2 + c;
      const int owner = static_cast<int>(
          std::min<u128>(static_cast<u128>(ranks) * mid2 / (static_cast<u128>(total) * 2),
                         static_cast<u128>(ranks - 1)));
      while (next_rank <= owner) out.first[next_rank++] = h;
    }
    before += c;
  }
  return out;
}

}  // namespace mortar::partition
