// The global facet id of each primitive of a scene, in 2 or 4 bytes a primitive instead of 8:
// ids are grouped in blocks of kBlock primitives; each block keeps the smallest of its ids and
// every id as an offset from it, a u16 where the block spans fewer than 2^16 ids (a run of a
// chunk's facets in mesh order, such as the leaves of its plants), else a u32 (a grid patch spans
// its rows). A scene whose block would span 2^32 ids or more keeps them all as u64.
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
    if (!wide_.empty()) return wide_[i];
    const Block& b = blocks_[i >> kBlockBits];
    const size_t k = b.start + (i & (kBlock - 1));
    return b.base + (b.narrow ? offset16_[k] : offset32_[k]);
  }
  // The address holding entry i, for a cache prefetch.
  const void* address(size_t i) const {
    if (!wide_.empty()) return wide_.data() + i;
    const Block& b = blocks_[i >> kBlockBits];
    const size_t k = b.start + (i & (kBlock - 1));
    return b.narrow ? static_cast<const void*>(offset16_.data() + k)
                    : static_cast<const void*>(offset32_.data() + k);
  }
  size_t size() const { return size_; }
  bool narrow() const { return wide_.empty(); }  // offsets, not u64 ids
  uint64_t blocks_of_u16() const { return blocks16_; }
  uint64_t bytes() const {
    return blocks_.capacity() * sizeof(Block) + offset16_.capacity() * sizeof(uint16_t) +
           offset32_.capacity() * sizeof(uint32_t) + wide_.capacity() * sizeof(uint64_t);
  }

 private:
  struct Block {
    uint64_t base;    // its smallest id
    uint32_t start;   // its first offset in offset16_ or offset32_
    uint32_t narrow;  // 1: its offsets are u16
  };
  size_t size_ = 0;
  uint64_t blocks16_ = 0;
  std::vector<Block> blocks_;
  std::vector<uint16_t> offset16_;
  std::vector<uint32_t> offset32_;
  std::vector<uint64_t> wide_;  // every id, when some block spans 2^32 ids or more
};

}  // namespace mortar::raycast
