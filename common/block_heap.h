// The block heap: a serving process's blocks of kMinHeapBlockBytes and more, kept apart from its
// small objects in an address range of their own, placed best fit (the smallest free extent that
// holds the block, the lowest address among equals) with free neighbours coalesced.
//
// Why: a serving rank allocates and frees a call's arrays (decoded rays, routes, work items,
// hits, messages) by the thousand a second, in sizes that follow each call's ray count. In glibc's
// heap they lie among gRPC's, protobuf's and the engine's small objects, some of which outlive the
// call that placed them, and those pin the free space around them into pieces too small for the
// next big array: under the soak's steady mix the heap kept growing for tens of minutes while the
// memory in use stayed flat (heaptrack: the highest in use +1.4 MiB after the first half minute,
// the heap +8 MiB). Here only big arrays share the space, so the free space between them stays
// fit for the next ones. Two things tried first did worse: a pool of exact size classes, each
// holding the most of its size the load ever held at once, and rounding sizes to classes within
// glibc's heap (README, Bounded memory).
//
// The range is reserved without committing memory (PROT_NONE) and made writable as the heap's top
// rises. Free extents keep their pages until ReleaseHeapBlocks gives them back (madvise), as
// mortard's glibc settings keep freed memory: refaulting a batch's pages on every batch cost a
// fifth of the serving time.
//
// Nothing is placed here before EnableBlockHeap (mortard calls it once its scene is resident, so
// that the scene's own arrays stay in glibc's heap) nor when the range cannot be reserved (an
// address-space limit); then, and for small sizes, HeapAllocate returns null and the caller uses
// malloc. server/tools/block_heap_malloc.cc routes mortard's malloc family here, and with it
// operator new and everything else that allocates, gRPC's buffers included.
#pragma once

#include <cstddef>
#include <cstdint>

namespace mortar {

inline constexpr size_t kMinHeapBlockBytes = size_t{64} << 10;

// Reserves the range and starts placing blocks; true if the heap is on (also when already on).
// Thread-safe.
bool EnableBlockHeap();
bool BlockHeapEnabled();

// A block of at least `bytes` aligned to `align` (<= 4096), or null when the heap does not serve
// it (not enabled, smaller than kMinHeapBlockBytes, the range full).
void* HeapAllocate(size_t bytes, size_t align = alignof(std::max_align_t)) noexcept;
// True if `p` is the heap's (it is then free); false: not the heap's, free it elsewhere.
bool HeapFree(void* p) noexcept;
// The length of the block at `p` if it is the heap's (its size rounded up to pages), else 0.
size_t HeapBlockBytes(const void* p) noexcept;

struct BlockHeapStats {
  uint64_t in_use_bytes = 0;       // blocks handed out (their sizes rounded up to pages)
  uint64_t peak_in_use_bytes = 0;  // the most in use at once so far
  uint64_t free_bytes = 0;         // free extents below the top
  uint64_t dirty_free_bytes = 0;   // of which freed since the last release: resident, at most
  uint64_t top_bytes = 0;          // the range used so far: in use plus free
  uint64_t free_extents = 0;
};
BlockHeapStats ReadBlockHeapStats();

// Gives the pages of every free extent freed since the last release back to the kernel; returns
// the bytes.
uint64_t ReleaseHeapBlocks();

}  // namespace mortar
