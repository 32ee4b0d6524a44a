#include "raycast/facet_ids.h"

#include <algorithm>
#include <limits>

namespace mortar::raycast {

FacetIds::FacetIds(std::span<const uint64_t> ids) {
  const size_t blocks = (ids.size() + kBlock - 1) / kBlock;
  base_.reserve(blocks);
  for (size_t b = 0; b < blocks; ++b) {
    const auto first = ids.begin() + static_cast<std::ptrdiff_t>(b * kBlock);
    const auto last = ids.begin() + static_cast<std::ptrdiff_t>(std::min(ids.size(), (b + 1) * kBlock));
    const auto [lo, hi] = std::minmax_element(first, last);
    if (*hi - *lo > std::numeric_limits<uint32_t>::max()) {
      std::vector<uint64_t>().swap(base_);
      wide_.assign(ids.begin(), ids.end());
      return;
    }
    base_.push_back(*lo);
  }
  offset_.resize(ids.size());
  for (size_t i = 0; i < ids.size(); ++i) {
    offset_[i] = static_cast<uint32_t>(ids[i] - base_[i >> kBlockBits]);
  }
}

}  // namespace mortar::raycast
