#include "raycast/facet_ids.h"

#include <algorithm>
#include <limits>

namespace mortar::raycast {

FacetIds::FacetIds(std::span<const uint64_t> ids) : size_(ids.size()) {
  const size_t blocks = (ids.size() + kBlock - 1) / kBlock;
  std::vector<uint64_t> lows(blocks), spans(blocks);
  size_t narrow_ids = 0;
  for (size_t b = 0; b < blocks; ++b) {
    const auto first = ids.begin() + static_cast<std::ptrdiff_t>(b * kBlock);
    const auto last =
        ids.begin() + static_cast<std::ptrdiff_t>(std::min(ids.size(), (b + 1) * kBlock));
    const auto [lo, hi] = std::minmax_element(first, last);
    if (*hi - *lo > std::numeric_limits<uint32_t>::max()) {
      wide_.assign(ids.begin(), ids.end());
      return;
    }
    lows[b] = *lo;
    spans[b] = *hi - *lo;
    if (spans[b] <= std::numeric_limits<uint16_t>::max()) {
      narrow_ids += static_cast<size_t>(last - first);
    }
  }
  blocks_.reserve(blocks);
  offset16_.reserve(narrow_ids);
  offset32_.reserve(ids.size() - narrow_ids);
  for (size_t b = 0; b < blocks; ++b) {
    const size_t first = b * kBlock, last = std::min(ids.size(), (b + 1) * kBlock);
    const bool narrow = spans[b] <= std::numeric_limits<uint16_t>::max();
    blocks_.push_back({lows[b],
                       static_cast<uint32_t>(narrow ? offset16_.size() : offset32_.size()),
                       narrow ? 1u : 0u});
    blocks16_ += narrow ? 1 : 0;
    for (size_t i = first; i < last; ++i) {
      if (narrow) {
        offset16_.push_back(static_cast<uint16_t>(ids[i] - lows[b]));
      } else {
        offset32_.push_back(static_cast<uint32_t>(ids[i] - lows[b]));
      }
    }
  }
}

}  // namespace mortar::raycast
