// mortard's malloc family (server/tools/block_heap_malloc.cc, linked into this binary too): big
// blocks from the block heap once it is on, small ones and everything before from glibc; calloc
// zeroes a reused extent; realloc keeps the bytes across the two heaps, in place when the block
// still fits; the aligned forms keep their alignment and refuse bad ones; malloc_usable_size
// answers for both heaps; operator new goes the same way. CTest runs each case in a process of
// its own.
#include <gtest/gtest.h>
#include <malloc.h>

#include <cerrno>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <vector>

#include "common/block_heap.h"
#include "tests/common/test_support.h"

namespace mortar {
namespace {

constexpr size_t KiB = 1024, MiB = 1024 * 1024;

uintptr_t At(const void* p) { return reinterpret_cast<uintptr_t>(p); }

// Called through these, the compiler refuses neither the overflowing sizes nor the bad alignment
// the tests pass, and does not take a block whose realloc failed for freed.
void* (*volatile opaque_calloc)(size_t, size_t) = std::calloc;
void* (*volatile opaque_reallocarray)(void*, size_t, size_t) = reallocarray;
void* (*volatile opaque_aligned_alloc)(size_t, size_t) = aligned_alloc;

class BlockHeapMallocTest : public ::testing::Test {
 protected:
  void SetUp() override {
    if (mortar::testing::kAddressSanitizer) {
      GTEST_SKIP() << "AddressSanitizer replaces malloc: block_heap_malloc.cc is compiled out";
    }
  }
};

TEST_F(BlockHeapMallocTest, BigBlocksComeFromTheBlockHeapOnceItIsOn) {
  ASSERT_FALSE(BlockHeapEnabled()) << "another test in this process enabled the heap first";
  void* before = std::malloc(MiB);
  ASSERT_NE(before, nullptr);
  EXPECT_EQ(HeapBlockBytes(before), 0u) << "nothing comes from the block heap before it is on";
  ASSERT_TRUE(EnableBlockHeap());
  const uint64_t in_use = ReadBlockHeapStats().in_use_bytes;
  void* big = std::malloc(MiB + 1);
  void* small = std::malloc(kMinHeapBlockBytes - 1);
  ASSERT_NE(big, nullptr);
  ASSERT_NE(small, nullptr);
  EXPECT_EQ(HeapBlockBytes(big), MiB + 4 * KiB);
  EXPECT_EQ(At(big) % 4096, 0u);
  EXPECT_EQ(HeapBlockBytes(small), 0u);
  EXPECT_EQ(malloc_usable_size(big), MiB + 4 * KiB);
  EXPECT_GE(malloc_usable_size(small), kMinHeapBlockBytes - 1);
  EXPECT_GE(malloc_usable_size(before), MiB);
  EXPECT_EQ(ReadBlockHeapStats().in_use_bytes, in_use + MiB + 4 * KiB);
  std::memset(big, 1, MiB + 1);
  std::free(big);
  std::free(small);
  std::free(before);  // glibc's, freed once the block heap is on
  EXPECT_EQ(ReadBlockHeapStats().in_use_bytes, in_use);
  std::free(nullptr);
}

TEST_F(BlockHeapMallocTest, OperatorNewGoesTheSameWay) {
  ASSERT_TRUE(EnableBlockHeap());
  std::vector<char> big(MiB), small(100);
  EXPECT_EQ(HeapBlockBytes(big.data()), MiB);
  EXPECT_EQ(HeapBlockBytes(small.data()), 0u);
}

TEST_F(BlockHeapMallocTest, CallocZeroesAReusedExtent) {
  ASSERT_TRUE(EnableBlockHeap());
  constexpr size_t n = 256 * KiB;
  auto* dirty = static_cast<unsigned char*>(std::malloc(n));
  ASSERT_NE(dirty, nullptr);
  std::memset(dirty, 0xab, n);
  const uintptr_t dirty_at = At(dirty);
  std::free(dirty);
  auto* zeroed = static_cast<unsigned char*>(std::calloc(n / 8, 8));
  ASSERT_NE(zeroed, nullptr);
  EXPECT_EQ(At(zeroed), dirty_at) << "best fit, lowest address: the extent just freed";
  EXPECT_NE(HeapBlockBytes(zeroed), 0u);
  size_t nonzero = 0;
  for (size_t i = 0; i < n; ++i) nonzero += zeroed[i] != 0;
  EXPECT_EQ(nonzero, 0u);
  std::free(zeroed);
  errno = 0;
  EXPECT_EQ(opaque_calloc(SIZE_MAX / 2, 4), nullptr) << "count * size overflows";
  EXPECT_EQ(errno, ENOMEM);
}

// Fills `n` bytes with a pattern that depends on the offset; Holds: the first `n` still do.
void Fill(void* p, size_t n) {
  auto* b = static_cast<unsigned char*>(p);
  for (size_t i = 0; i < n; ++i) b[i] = static_cast<unsigned char>(i * 7 + 3);
}
bool Holds(const void* p, size_t n) {
  const auto* b = static_cast<const unsigned char*>(p);
  for (size_t i = 0; i < n; ++i) {
    if (b[i] != static_cast<unsigned char>(i * 7 + 3)) return false;
  }
  return true;
}

TEST_F(BlockHeapMallocTest, ReallocKeepsTheBytesAcrossBothHeaps) {
  ASSERT_TRUE(EnableBlockHeap());
  const uint64_t in_use = ReadBlockHeapStats().in_use_bytes;
  // glibc's small block grows into the block heap.
  void* p = std::malloc(1000);
  Fill(p, 1000);
  void* q = std::realloc(p, MiB);
  ASSERT_NE(q, nullptr);
  EXPECT_EQ(HeapBlockBytes(q), MiB);
  EXPECT_TRUE(Holds(q, 1000));
  Fill(q, MiB);
  const uintptr_t q_at = At(q);
  // Shrunk by less than half: it stays where it is.
  void* r = std::realloc(q, 600 * KiB);
  EXPECT_EQ(At(r), q_at);
  EXPECT_EQ(HeapBlockBytes(r), MiB);
  // Shrunk to a tenth: moved, so as not to hold ten times what it needs.
  void* s = std::realloc(r, 100 * KiB);
  ASSERT_NE(s, nullptr);
  EXPECT_EQ(HeapBlockBytes(s), 100 * KiB);
  EXPECT_TRUE(Holds(s, 100 * KiB));
  // Grown: moved, the bytes kept.
  void* t = std::realloc(s, 2 * MiB);
  ASSERT_NE(t, nullptr);
  EXPECT_EQ(HeapBlockBytes(t), 2 * MiB);
  EXPECT_TRUE(Holds(t, 100 * KiB));
  // Shrunk to a small size: back to glibc.
  void* u = std::realloc(t, 500);
  ASSERT_NE(u, nullptr);
  EXPECT_EQ(HeapBlockBytes(u), 0u);
  EXPECT_TRUE(Holds(u, 500));
  EXPECT_EQ(ReadBlockHeapStats().in_use_bytes, in_use);
  // A small block that stays small stays glibc's.
  void* v = std::realloc(u, 2000);
  ASSERT_NE(v, nullptr);
  EXPECT_EQ(HeapBlockBytes(v), 0u);
  EXPECT_TRUE(Holds(v, 500));
  std::free(v);
  // realloc(p, 0) of a block heap block frees it; reallocarray refuses an overflow, p intact.
  void* w = std::realloc(nullptr, MiB);
  ASSERT_NE(HeapBlockBytes(w), 0u);
  EXPECT_EQ(std::realloc(w, 0), nullptr);
  EXPECT_EQ(ReadBlockHeapStats().in_use_bytes, in_use);
  void* x = std::malloc(MiB);
  Fill(x, MiB);
  errno = 0;
  EXPECT_EQ(opaque_reallocarray(x, SIZE_MAX / 2, 4), nullptr);
  EXPECT_EQ(errno, ENOMEM);
  EXPECT_TRUE(Holds(x, MiB));
  void* y = reallocarray(x, MiB / 4, 8);
  ASSERT_NE(y, nullptr);
  EXPECT_EQ(HeapBlockBytes(y), 2 * MiB);
  EXPECT_TRUE(Holds(y, MiB));
  std::free(y);
  EXPECT_EQ(ReadBlockHeapStats().in_use_bytes, in_use);
}

TEST_F(BlockHeapMallocTest, AlignedFormsKeepTheirAlignmentAndRefuseBadOnes) {
  ASSERT_TRUE(EnableBlockHeap());
  void* p = nullptr;
  ASSERT_EQ(posix_memalign(&p, 64, MiB), 0);
  EXPECT_NE(HeapBlockBytes(p), 0u);
  EXPECT_EQ(At(p) % 64, 0u);
  std::free(p);
  // Past a page the block heap does not align: glibc's, aligned all the same.
  ASSERT_EQ(posix_memalign(&p, 8192, MiB), 0);
  EXPECT_EQ(HeapBlockBytes(p), 0u);
  EXPECT_EQ(At(p) % 8192, 0u);
  std::free(p);
  EXPECT_EQ(posix_memalign(&p, 24, MiB), EINVAL);
  EXPECT_EQ(posix_memalign(&p, 2, MiB), EINVAL) << "not a multiple of sizeof(void*)";
  errno = 0;
  EXPECT_EQ(opaque_aligned_alloc(3, MiB), nullptr);
  EXPECT_EQ(errno, EINVAL);
  for (void* q : {aligned_alloc(4096, MiB), memalign(256, MiB), valloc(MiB), pvalloc(MiB - 1)}) {
    ASSERT_NE(q, nullptr);
    EXPECT_NE(HeapBlockBytes(q), 0u);
    EXPECT_EQ(At(q) % 256, 0u);
    std::free(q);
  }
  for (void* q : {memalign(64, 100), valloc(100), pvalloc(0)}) {
    ASSERT_NE(q, nullptr);
    EXPECT_EQ(HeapBlockBytes(q), 0u);
    EXPECT_EQ(At(q) % 64, 0u);
    std::free(q);
  }
}

}  // namespace
}  // namespace mortar
