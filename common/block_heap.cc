#include "common/block_heap.h"

#include <sys/mman.h>
#include <sys/resource.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <map>
#include <mutex>
#include <new>
#include <set>
#include <utility>

namespace mortar {
namespace {

constexpr uintptr_t kPage = 4096;
constexpr uintptr_t kCommitStep = uintptr_t{2} << 20;  // the top is made writable 2 MiB at a time
constexpr uint64_t kMinReserve = uint64_t{64} << 30;

uintptr_t RoundUp(uintptr_t x, uintptr_t to) { return (x + to - 1) / to * to; }

struct Extent {
  uintptr_t length;
  bool dirty;  // freed since the last release
};

// What the mutex guards. Its maps' nodes are small objects, from malloc.
struct State {
  std::map<uintptr_t, Extent> free_by_address;
  std::set<std::pair<uintptr_t, uintptr_t>> free_by_size;  // (length, address)
  std::map<uintptr_t, uintptr_t> live;                     // address -> length
  uintptr_t top = 0, committed = 0;
  uint64_t in_use = 0, peak_in_use = 0, free = 0, dirty = 0;
};

std::mutex g_mu;
std::atomic<uintptr_t> g_base{0};
uintptr_t g_end = 0;  // the range's end: written before g_base is published
// Made in EnableBlockHeap and never destroyed: blocks are freed until the process's last moment.
alignas(State) unsigned char g_state_storage[sizeof(State)];
State* g_state = nullptr;

void AddFree(State& s, uintptr_t address, Extent e) {
  s.free_by_address.emplace(address, e);
  s.free_by_size.emplace(e.length, address);
  s.free += e.length;
  if (e.dirty) s.dirty += e.length;
}

void RemoveFree(State& s, std::map<uintptr_t, Extent>::iterator it) {
  s.free_by_size.erase({it->second.length, it->first});
  s.free -= it->second.length;
  if (it->second.dirty) s.dirty -= it->second.length;
  s.free_by_address.erase(it);
}

// Takes `length` bytes at the top; false when the range is full or cannot be made writable.
bool Extend(State& s, uintptr_t length) {
  if (length > g_end - s.top) return false;
  if (s.top + length > s.committed) {
    const uintptr_t to = std::min(g_end, RoundUp(s.top + length, kCommitStep));
    if (mprotect(reinterpret_cast<void*>(s.committed), to - s.committed, PROT_READ | PROT_WRITE) !=
        0) {
      return false;
    }
    s.committed = to;
  }
  s.top += length;
  return true;
}

// Whether `address` lies in the range (false while the heap is off).
bool InRange(uintptr_t address) {
  const uintptr_t base = g_base.load(std::memory_order_acquire);
  return base != 0 && address >= base && address < g_end;
}

// The live block at `address`, which lies in the range; aborts when the heap handed out none
// there, as a corrupt free does in glibc.
std::map<uintptr_t, uintptr_t>::iterator LiveBlock(State& s, uintptr_t address) {
  auto live = s.live.find(address);
  if (live == s.live.end()) std::abort();
  return live;
}

}  // namespace

bool EnableBlockHeap() {
  std::lock_guard<std::mutex> lock(g_mu);
  if (g_base.load(std::memory_order_relaxed) != 0) return true;
  // Under an address-space limit the reservation would take what the process needs elsewhere.
  rlimit as{};
  if (getrlimit(RLIMIT_AS, &as) == 0 && as.rlim_cur != RLIM_INFINITY) return false;
  const uint64_t memory =
      static_cast<uint64_t>(sysconf(_SC_PHYS_PAGES)) * static_cast<uint64_t>(sysconf(_SC_PAGESIZE));
  const uint64_t reserve = RoundUp(std::max(kMinReserve, 2 * memory), kCommitStep);
  void* range =
      mmap(nullptr, reserve, PROT_NONE, MAP_PRIVATE | MAP_ANONYMOUS | MAP_NORESERVE, -1, 0);
  if (range == MAP_FAILED) return false;
  g_state = new (g_state_storage) State;
  const uintptr_t base = reinterpret_cast<uintptr_t>(range);
  g_state->top = g_state->committed = base;
  g_end = base + reserve;
  g_base.store(base, std::memory_order_release);
  return true;
}

bool BlockHeapEnabled() { return g_base.load(std::memory_order_acquire) != 0; }

void* HeapAllocate(size_t bytes, size_t align) noexcept {
  if (bytes < kMinHeapBlockBytes || align > kPage) return nullptr;
  if (g_base.load(std::memory_order_acquire) == 0) return nullptr;
  const uintptr_t length = RoundUp(bytes, kPage);
  std::lock_guard<std::mutex> lock(g_mu);
  State& s = *g_state;
  uintptr_t address = 0;
  try {
    auto fit = s.free_by_size.lower_bound({length, 0});
    if (fit != s.free_by_size.end()) {
      address = fit->second;
      auto it = s.free_by_address.find(address);
      const Extent e = it->second;
      RemoveFree(s, it);
      if (e.length > length) AddFree(s, address + length, {e.length - length, e.dirty});
    } else if (!s.free_by_address.empty() &&
               s.free_by_address.rbegin()->first + s.free_by_address.rbegin()->second.length ==
                   s.top) {
      // The last free extent reaches the top: the block starts there and the top rises the rest.
      auto last = std::prev(s.free_by_address.end());
      const uintptr_t start = last->first, have = last->second.length;
      if (!Extend(s, length - have)) return nullptr;
      RemoveFree(s, last);
      address = start;
    } else {
      address = s.top;
      if (!Extend(s, length)) return nullptr;
    }
    s.live.emplace(address, length);
  } catch (const std::bad_alloc&) {
    return nullptr;  // no node for the maps: no block (what was taken from the free lists is lost)
  }
  s.in_use += length;
  s.peak_in_use = std::max(s.peak_in_use, s.in_use);
  return reinterpret_cast<void*>(address);
}

bool HeapFree(void* p) noexcept {
  const uintptr_t address = reinterpret_cast<uintptr_t>(p);
  if (!InRange(address)) return false;
  std::lock_guard<std::mutex> lock(g_mu);
  State& s = *g_state;
  const auto live = LiveBlock(s, address);
  uintptr_t start = address, length = live->second;
  s.live.erase(live);
  s.in_use -= length;
  // Coalesce with the free neighbours on either side.
  auto next = s.free_by_address.lower_bound(address);
  if (next != s.free_by_address.end() && next->first == address + length) {
    length += next->second.length;
    auto gone = next++;
    RemoveFree(s, gone);
  }
  if (next != s.free_by_address.begin()) {
    auto prev = std::prev(next);
    if (prev->first + prev->second.length == start) {
      start = prev->first;
      length += prev->second.length;
      RemoveFree(s, prev);
    }
  }
  try {
    AddFree(s, start, {length, true});
  } catch (const std::bad_alloc&) {
    // No node for the extent: its memory is lost to reuse, but the heap stays consistent.
  }
  return true;
}

size_t HeapBlockBytes(const void* p) noexcept {
  const uintptr_t address = reinterpret_cast<uintptr_t>(p);
  if (!InRange(address)) return 0;
  std::lock_guard<std::mutex> lock(g_mu);
  return LiveBlock(*g_state, address)->second;
}

BlockHeapStats ReadBlockHeapStats() {
  BlockHeapStats st;
  if (!BlockHeapEnabled()) return st;
  std::lock_guard<std::mutex> lock(g_mu);
  const State& s = *g_state;
  st.in_use_bytes = s.in_use;
  st.peak_in_use_bytes = s.peak_in_use;
  st.free_bytes = s.free;
  st.dirty_free_bytes = s.dirty;
  st.top_bytes = s.top - g_base.load(std::memory_order_relaxed);
  st.free_extents = s.free_by_address.size();
  return st;
}

uint64_t ReleaseHeapBlocks() {
  if (!BlockHeapEnabled()) return 0;
  std::lock_guard<std::mutex> lock(g_mu);
  State& s = *g_state;
  uint64_t released = 0;
  for (auto& [address, e] : s.free_by_address) {
    if (!e.dirty) continue;
    madvise(reinterpret_cast<void*>(address), e.length, MADV_DONTNEED);
    e.dirty = false;
    released += e.length;
  }
  s.dirty = 0;
  return released;
}

}  // namespace mortar
