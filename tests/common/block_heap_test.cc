// The block heap (common/block_heap.h): nothing placed until it is enabled; only big blocks,
// page-aligned; best fit, the lowest address among equals; freed neighbours coalesced, and a
// block at the top grows the top only by what the last free extent lacks; the free extents'
// pages given back on release and served again after; many threads at once never share a block.
// This binary calls the heap directly; mortard routes its malloc family to it
// (server/tools/block_heap_malloc.cc). CTest runs each case in a process of its own.
#include "common/block_heap.h"

#include <gtest/gtest.h>

#include <cstdint>
#include <cstring>
#include <random>
#include <thread>
#include <vector>

#include "common/process_memory.h"

namespace mortar {
namespace {

constexpr size_t KiB = 1024, MiB = 1024 * 1024;

uintptr_t At(void* p) { return reinterpret_cast<uintptr_t>(p); }

TEST(BlockHeap, PlacesNothingUntilEnabled) {
  ASSERT_FALSE(BlockHeapEnabled()) << "another test in this process enabled the heap first";
  EXPECT_EQ(HeapAllocate(MiB), nullptr);
  int on_stack = 0;
  EXPECT_FALSE(HeapFree(&on_stack));
  EXPECT_EQ(ReleaseHeapBlocks(), 0u);
  EXPECT_EQ(ReadBlockHeapStats().top_bytes, 0u);
  ASSERT_TRUE(EnableBlockHeap()) << "no address space for the block heap";
  EXPECT_TRUE(BlockHeapEnabled());
  EXPECT_TRUE(EnableBlockHeap());  // once on, it stays on
}

TEST(BlockHeap, ServesOnlyBigBlocksAtPageAlignment) {
  ASSERT_TRUE(EnableBlockHeap());
  EXPECT_EQ(HeapAllocate(kMinHeapBlockBytes - 1), nullptr);
  EXPECT_EQ(HeapAllocate(MiB, 8192), nullptr);
  void* p = HeapAllocate(kMinHeapBlockBytes + 1, 4096);
  ASSERT_NE(p, nullptr);
  EXPECT_EQ(At(p) % 4096, 0u);
  EXPECT_EQ(ReadBlockHeapStats().in_use_bytes, kMinHeapBlockBytes + 4 * KiB);  // to pages
  std::memset(p, 1, kMinHeapBlockBytes + 1);
  std::vector<char> elsewhere(MiB);
  EXPECT_FALSE(HeapFree(elsewhere.data()));  // malloc's, not the heap's
  EXPECT_TRUE(HeapFree(p));
  EXPECT_EQ(ReadBlockHeapStats().in_use_bytes, 0u);
}

TEST(BlockHeap, PlacesBestFitAndCoalescesFreedNeighbours) {
  ASSERT_TRUE(EnableBlockHeap());
  // Fresh (or all freed: one extent), the blocks follow one another from the bottom.
  void* a = HeapAllocate(256 * KiB);
  void* b = HeapAllocate(64 * KiB);
  void* c = HeapAllocate(512 * KiB);
  void* d = HeapAllocate(64 * KiB);
  for (void* p : {a, b, c, d}) ASSERT_NE(p, nullptr);
  EXPECT_EQ(At(b), At(a) + 256 * KiB);
  EXPECT_EQ(At(c), At(b) + 64 * KiB);
  EXPECT_EQ(At(d), At(c) + 512 * KiB);
  ASSERT_TRUE(HeapFree(a));
  ASSERT_TRUE(HeapFree(c));
  // Best fit: 200 KiB goes in a's 256 KiB, not c's 512 KiB.
  void* f = HeapAllocate(200 * KiB);
  EXPECT_EQ(f, a);
  // Equal fits: the lowest address, though the higher one was freed last. From c's extent:
  void* x1 = HeapAllocate(128 * KiB);
  void* sep = HeapAllocate(64 * KiB);
  void* x2 = HeapAllocate(128 * KiB);
  void* keep = HeapAllocate(64 * KiB);  // c's last 128 KiB stay free after it
  ASSERT_EQ(x1, c);
  ASSERT_EQ(At(sep), At(c) + 128 * KiB);
  ASSERT_EQ(At(x2), At(c) + 192 * KiB);
  ASSERT_EQ(At(keep), At(c) + 320 * KiB);
  ASSERT_TRUE(HeapFree(x1));
  ASSERT_TRUE(HeapFree(x2));
  // Free: f's remaining 56 KiB, x1, x2 and c's last 128 KiB: three fit 128 KiB exactly.
  EXPECT_EQ(ReadBlockHeapStats().free_extents, 4u);
  void* y = HeapAllocate(128 * KiB);
  EXPECT_EQ(y, c) << "the lowest of three equal fits";
  // Freed neighbours coalesce: sep joins x2's extent, y joins that, b joins f's remainder and it.
  ASSERT_TRUE(HeapFree(sep));
  ASSERT_TRUE(HeapFree(y));
  EXPECT_EQ(ReadBlockHeapStats().free_extents, 3u);
  ASSERT_TRUE(HeapFree(b));
  BlockHeapStats s = ReadBlockHeapStats();
  EXPECT_EQ(s.free_extents, 2u);  // from f's end to keep; c's last 128 KiB
  EXPECT_EQ(s.free_bytes, (56 + 64 + 320 + 128) * KiB);
  for (void* p : {f, keep, d}) ASSERT_TRUE(HeapFree(p));
  s = ReadBlockHeapStats();
  EXPECT_EQ(s.in_use_bytes, 0u);
  EXPECT_EQ(s.free_extents, 1u) << "everything below the top is one extent again";
  EXPECT_EQ(s.free_bytes, s.top_bytes);
  // A block larger than any extent starts at the last one, which reaches the top: the top rises
  // only by what it lacks.
  const uint64_t top = s.top_bytes;
  void* h = HeapAllocate(top + MiB);
  EXPECT_EQ(h, a);
  EXPECT_EQ(ReadBlockHeapStats().top_bytes, top + MiB);
  ASSERT_TRUE(HeapFree(h));
}

TEST(BlockHeap, ReleaseGivesFreePagesBackAndTheyServeAgain) {
  ASSERT_TRUE(EnableBlockHeap());
  constexpr int kBlocks = 64;
  std::vector<void*> blocks;
  for (int i = 0; i < kBlocks; ++i) {
    blocks.push_back(HeapAllocate(4 * MiB));
    ASSERT_NE(blocks.back(), nullptr);
    std::memset(blocks.back(), i + 1, 4 * MiB);
  }
  for (void* p : blocks) ASSERT_TRUE(HeapFree(p));
  EXPECT_EQ(ReadBlockHeapStats().dirty_free_bytes, uint64_t{kBlocks} * 4 * MiB);
  const uint64_t resident = CurrentRssBytes();
  ASSERT_GT(resident, 0u);
  EXPECT_EQ(ReleaseHeapBlocks(), uint64_t{kBlocks} * 4 * MiB);
  EXPECT_LE(CurrentRssBytes() + uint64_t{kBlocks} * 3 * MiB, resident)
      << "the free extents' pages should have gone back";
  EXPECT_EQ(ReadBlockHeapStats().dirty_free_bytes, 0u);
  EXPECT_EQ(ReleaseHeapBlocks(), 0u) << "nothing freed since";
  // Given back, the memory serves again: fresh pages, writable.
  auto* again = static_cast<unsigned char*>(HeapAllocate(8 * MiB));
  ASSERT_NE(again, nullptr);
  EXPECT_EQ(again, blocks.front());
  EXPECT_EQ(again[5 * MiB], 0);
  std::memset(again, 0x5a, 8 * MiB);
  EXPECT_TRUE(HeapFree(again));
}

TEST(BlockHeap, ThreadsNeverShareABlock) {
  ASSERT_TRUE(EnableBlockHeap());
  constexpr int kThreads = 8, kRounds = 3000;
  std::vector<std::thread> threads;
  std::vector<int> failures(kThreads, 0);
  for (int t = 0; t < kThreads; ++t) {
    threads.emplace_back([t, &failures] {
      std::mt19937_64 rng(t);
      struct Held {
        unsigned char* p;
        size_t bytes;
        unsigned char tag;
      };
      std::vector<Held> held;
      for (int r = 0; r < kRounds; ++r) {
        if (held.size() < 16 && (held.empty() || rng() % 2 == 0)) {
          const size_t bytes = kMinHeapBlockBytes + rng() % (2 * MiB);
          auto* p = static_cast<unsigned char*>(HeapAllocate(bytes));
          if (p == nullptr) {
            ++failures[t];
            continue;
          }
          const auto tag = static_cast<unsigned char>(rng());
          p[0] = p[bytes / 2] = p[bytes - 1] = tag;
          held.push_back({p, bytes, tag});
        } else {
          const size_t i = rng() % held.size();
          const Held h = held[i];
          if (h.p[0] != h.tag || h.p[h.bytes / 2] != h.tag || h.p[h.bytes - 1] != h.tag) {
            ++failures[t];
          }
          if (!HeapFree(h.p)) ++failures[t];
          held[i] = held.back();
          held.pop_back();
        }
      }
      for (const Held& h : held) HeapFree(h.p);
    });
  }
  for (std::thread& t : threads) t.join();
  for (int t = 0; t < kThreads; ++t) EXPECT_EQ(failures[t], 0) << "thread " << t;
  const BlockHeapStats s = ReadBlockHeapStats();
  EXPECT_EQ(s.in_use_bytes, 0u);
  EXPECT_EQ(s.free_extents, 1u) << "all freed: one extent";
  EXPECT_LE(s.top_bytes, uint64_t{kThreads} * 16 * (2 * MiB + kMinHeapBlockBytes))
      << "at most what the threads held at once, if nothing were reused";
}

}  // namespace
}  // namespace mortar
