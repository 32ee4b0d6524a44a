// The global facet id of each primitive of a scene, in 4 bytes a primitive instead of 8: ids are
// grouped in blocks of kBlock primitives, each block keeps the smallest of its ids and every id
// as a u32 offset from it. The ids of a chunk ascend (its own facets, then its halo's), so a
// block spans far less than 2^32 ids; a scene whose block would not fit keeps them as u64.
#pragma once

#include <cstddef>
#include <cstdint>
#include <span>
#include <vector>

namespace mortar::raycast {

class FacetIds {
 public:
  static constexpr int kBlockBits = 10;
  static constexpr size_t kBlock = size_t{1} << kBlockBits;

  FacetIds() = default;
  explicit FacetIds(std::span<const uint64_t> ids);

  uint64_t operator[](size_t i) const {
    return wide_.empty() ? base_[i >> kBlockBits] + offset_[i] : wide_[i];
  }
  // The address holding entry i, for a cache prefetch.
  const void* address(size_t i) const {
    return wide_.empty() ? static_cast<const void*>(offset_.data() + i)
                         : static_cast<const void*>(wide_.data() + i);
  }
  size_t size() const { return wide_.empty() ? offset_.size() : wide_.size(); }
  bool narrow() const { return wide_.empty(); }
  uint64_t bytes() const {
    return base_.capacity() * sizeof(uint64_t) + offset_.capacity() * sizeof(uint32_t) +
           wide_.capacity() * sizeof(uint64_t);
  }

 private:
  std::vector<uint64_t> base_;    // per block: its smallest id
  std::vector<uint32_t> offset_;  // per id: id - base of its block
  std::vector<uint64_t> wide_;    // every id, when some block spans 2^32 ids or more
};

}  // namespace mortar::raycast
