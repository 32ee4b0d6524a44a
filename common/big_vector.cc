#include "common/big_vector.h"

#include <sys/mman.h>

#include <algorithm>
#include <mutex>
#include <utility>
#include <vector>

namespace mortar {
namespace {

// Freed blocks, best-fit; a request smaller than the block is carved from its front and the rest
// stays cached, so later phases' many small arrays reuse the memory of earlier phases' big ones.
struct Block {
  size_t bytes;
  void* p;
};
// Never destroyed: BigVectors in static objects may be freed after every destructor has run.
std::vector<Block>& Cache() {
  static auto* cache = new std::vector<Block>;
  return *cache;
}

std::mutex& CacheMutex() {
  static auto* mutex = new std::mutex;
  return *mutex;
}

}  // namespace

void* TakeCachedBlock(size_t bytes) {
  std::lock_guard<std::mutex> lock(CacheMutex());
  auto& cache = Cache();
  auto best = cache.end();
  for (auto it = cache.begin(); it != cache.end(); ++it) {
    if (it->bytes >= bytes && (best == cache.end() || it->bytes < best->bytes)) {
      best = it;
    }
  }
  if (best == cache.end()) return nullptr;
  void* p = best->p;
  if (best->bytes > bytes) {
    *best = {best->bytes - bytes, static_cast<char*>(p) + bytes};
  } else {
    cache.erase(best);
  }
  return p;
}

void CacheBlock(void* p, size_t bytes) {
  std::lock_guard<std::mutex> lock(CacheMutex());
  Cache().push_back({bytes, p});
}

uint64_t ReleaseCachedBlocks() {
  std::lock_guard<std::mutex> lock(CacheMutex());
  uint64_t released = 0;
  for (const Block& b : Cache()) {
    // Carved pieces are whole multiples of the mapping granule, so each unmaps on its own.
    if (::munmap(b.p, b.bytes) == 0) released += b.bytes;
  }
  Cache().clear();
  return released;
}

}  // namespace mortar
