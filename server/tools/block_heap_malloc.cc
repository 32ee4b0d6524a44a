// mortard's malloc family: once mortard serves, blocks of kMinHeapBlockBytes and more come from
// the block heap (common/block_heap.h: why), everything else from glibc's own malloc
// (__libc_malloc and its kin). Replacing malloc itself, which glibc supports ("Replacing malloc"
// in its manual: malloc, free, calloc and realloc, and the aligned forms and malloc_usable_size
// with them), routes every allocation of the process: libstdc++'s operator new, so protobuf's
// and the engine's arrays, and as well gRPC's slices and buffers (gpr_malloc calls malloc), which
// an operator new of our own never saw. Linked into mortard alone (and its test). Not under
// AddressSanitizer, which replaces malloc itself.
#include <dlfcn.h>
#include <malloc.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <cstdlib>
#include <cstring>

#include "common/block_heap.h"

#if defined(__SANITIZE_ADDRESS__)
#define MORTAR_BLOCK_HEAP_MALLOC 0
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
#define MORTAR_BLOCK_HEAP_MALLOC 0
#endif
#endif
#ifndef MORTAR_BLOCK_HEAP_MALLOC
#define MORTAR_BLOCK_HEAP_MALLOC 1
#endif

#if MORTAR_BLOCK_HEAP_MALLOC

// glibc's own allocator, exported under these names for the allocators that wrap it.
extern "C" {
void* __libc_malloc(size_t n) noexcept;
void __libc_free(void* p) noexcept;
void* __libc_calloc(size_t count, size_t size) noexcept;
void* __libc_realloc(void* p, size_t n) noexcept;
void* __libc_memalign(size_t align, size_t n) noexcept;
}

namespace {

constexpr size_t kPage = 4096;

bool PowerOfTwo(size_t a) { return a != 0 && (a & (a - 1)) == 0; }

void* Aligned(size_t align, size_t n) noexcept {
  if (PowerOfTwo(align)) {
    if (void* p = mortar::HeapAllocate(n, align)) return p;
  }
  return __libc_memalign(align, n);
}

// glibc's malloc_usable_size, which it does not export under another name: found once, when
// first asked for a block of glibc's.
size_t LibcUsableSize(void* p) noexcept {
  using UsableSize = size_t (*)(void*);
  static std::atomic<UsableSize> libc{nullptr};
  UsableSize f = libc.load(std::memory_order_acquire);
  if (f == nullptr) {
    f = reinterpret_cast<UsableSize>(dlsym(RTLD_NEXT, "malloc_usable_size"));
    if (f == nullptr) std::abort();  // glibc without it: nothing can answer
    libc.store(f, std::memory_order_release);
  }
  return f(p);
}

}  // namespace

extern "C" {

void* malloc(size_t n) noexcept {
  if (void* p = mortar::HeapAllocate(n)) return p;
  return __libc_malloc(n);
}

void free(void* p) noexcept {
  if (p != nullptr && !mortar::HeapFree(p)) __libc_free(p);
}

void* calloc(size_t count, size_t size) noexcept {
  size_t n = 0;
  if (__builtin_mul_overflow(count, size, &n)) {
    errno = ENOMEM;
    return nullptr;
  }
  // A free extent keeps the bytes of the block freed there: zeroed here, as calloc promises.
  if (void* p = mortar::HeapAllocate(n)) return std::memset(p, 0, n);
  return __libc_calloc(count, size);
}

void* realloc(void* p, size_t n) noexcept {
  if (p == nullptr) return malloc(n);
  size_t have = mortar::HeapBlockBytes(p);
  const bool ours = have != 0;
  if (!ours) {
    // glibc's block stays glibc's unless it grows into the block heap's sizes.
    if (n < mortar::kMinHeapBlockBytes || !mortar::BlockHeapEnabled()) return __libc_realloc(p, n);
    have = LibcUsableSize(p);
  } else if (n == 0) {
    free(p);  // as glibc: realloc(p, 0) frees p
    return nullptr;
  }
  // A block that still holds `n` and would not waste half of itself stays where it is.
  if (ours && n <= have && n >= have / 2) return p;
  void* q = malloc(n);
  if (q == nullptr) return nullptr;  // p is left as it was
  std::memcpy(q, p, std::min(have, n));
  free(p);
  return q;
}

void* reallocarray(void* p, size_t count, size_t size) noexcept {
  size_t n = 0;
  if (__builtin_mul_overflow(count, size, &n)) {
    errno = ENOMEM;
    return nullptr;
  }
  return realloc(p, n);
}

int posix_memalign(void** out, size_t align, size_t n) noexcept {
  if (!PowerOfTwo(align) || align % sizeof(void*) != 0) return EINVAL;
  void* p = Aligned(align, n);
  if (p == nullptr) return ENOMEM;
  *out = p;
  return 0;
}

void* aligned_alloc(size_t align, size_t n) noexcept {
  if (!PowerOfTwo(align)) {
    errno = EINVAL;
    return nullptr;
  }
  return Aligned(align, n);
}

void* memalign(size_t align, size_t n) noexcept { return Aligned(align, n); }

void* valloc(size_t n) noexcept { return Aligned(kPage, n); }

void* pvalloc(size_t n) noexcept {
  return Aligned(kPage, n == 0 ? kPage : (n + kPage - 1) / kPage * kPage);
}

size_t malloc_usable_size(void* p) noexcept {
  if (p == nullptr) return 0;
  if (const size_t bytes = mortar::HeapBlockBytes(p)) return bytes;
  return LibcUsableSize(p);
}

}  // extern "C"

#endif  // MORTAR_BLOCK_HEAP_MALLOC
