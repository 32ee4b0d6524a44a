#include "partition/big_vector.h"

#include <sys/mman.h>

#include <algorithm>
#include <utility>
#include <vector>

namespace mortar::partition {
namespace {

// A cached block is reused for a request at least half its size, so a small array never pins a
// large block.
struct Block {
  size_t bytes;
  void* p;
};
std::vector<Block>& Cache() {
  static std::vector<Block> cache;
  return cache;
}

}  // namespace

void* TakeCachedBlock(size_t bytes) {
  auto& cache = Cache();
  auto best = cache.end();
  for (auto it = cache.begin(); it != cache.end(); ++it) {
    if (it->bytes >= bytes && it->bytes / 2 <= bytes &&
        (best == cache.end() || it->bytes < best->bytes)) {
      best = it;
    }
  }
  if (best == cache.end()) return nullptr;
  void* p = best->p;
  // The block's tail beyond `bytes` stays mapped; deallocate() returns the rounded request size,
  // so give the tail back now to keep the bookkeeping exact.
  if (best->bytes > bytes) ::munmap(static_cast<char*>(p) + bytes, best->bytes - bytes);
  cache.erase(best);
  return p;
}

void CacheBlock(void* p, size_t bytes) { Cache().push_back({bytes, p}); }

void ReleaseCachedBlocks() {
  for (const Block& b : Cache()) ::munmap(b.p, b.bytes);
  Cache().clear();
}

}  // namespace mortar::partition
