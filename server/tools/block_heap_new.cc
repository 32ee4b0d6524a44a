// mortard's operator new and delete: once mortard serves, blocks of kMinHeapBlockBytes and more
// come from the block heap (common/block_heap.h: why), everything else from malloc. Linked into
// mortard alone. Not under AddressSanitizer, whose own operator new is what checks the heap.
#include <cstdlib>
#include <new>

#include "common/block_heap.h"

#if defined(__SANITIZE_ADDRESS__)
#define MORTAR_BLOCK_HEAP_NEW 0
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
#define MORTAR_BLOCK_HEAP_NEW 0
#endif
#endif
#ifndef MORTAR_BLOCK_HEAP_NEW
#define MORTAR_BLOCK_HEAP_NEW 1
#endif

#if MORTAR_BLOCK_HEAP_NEW

namespace {

constexpr size_t kDefaultAlign = __STDCPP_DEFAULT_NEW_ALIGNMENT__;

void* TryAllocate(size_t n, size_t align) noexcept {
  if (void* p = mortar::HeapAllocate(n, align)) return p;
  if (n == 0) n = 1;
  if (align <= kDefaultAlign) return std::malloc(n);
  return std::aligned_alloc(align, (n + align - 1) / align * align);
}

// As the standard's operator new: the new-handler until it gives up, then std::bad_alloc.
void* Allocate(size_t n, size_t align) {
  for (;;) {
    if (void* p = TryAllocate(n, align)) return p;
    std::new_handler handler = std::get_new_handler();
    if (handler == nullptr) throw std::bad_alloc();
    handler();
  }
}

void* AllocateNoThrow(size_t n, size_t align) noexcept {
  try {
    return Allocate(n, align);
  } catch (...) {
    return nullptr;
  }
}

void Free(void* p) noexcept {
  if (p != nullptr && !mortar::HeapFree(p)) std::free(p);
}

}  // namespace

void* operator new(size_t n) { return Allocate(n, kDefaultAlign); }
void* operator new[](size_t n) { return Allocate(n, kDefaultAlign); }
void* operator new(size_t n, const std::nothrow_t&) noexcept {
  return AllocateNoThrow(n, kDefaultAlign);
}
void* operator new[](size_t n, const std::nothrow_t&) noexcept {
  return AllocateNoThrow(n, kDefaultAlign);
}
void* operator new(size_t n, std::align_val_t a) { return Allocate(n, static_cast<size_t>(a)); }
void* operator new[](size_t n, std::align_val_t a) { return Allocate(n, static_cast<size_t>(a)); }
void* operator new(size_t n, std::align_val_t a, const std::nothrow_t&) noexcept {
  return AllocateNoThrow(n, static_cast<size_t>(a));
}
void* operator new[](size_t n, std::align_val_t a, const std::nothrow_t&) noexcept {
  return AllocateNoThrow(n, static_cast<size_t>(a));
}

void operator delete(void* p) noexcept { Free(p); }
void operator delete[](void* p) noexcept { Free(p); }
void operator delete(void* p, size_t) noexcept { Free(p); }
void operator delete[](void* p, size_t) noexcept { Free(p); }
void operator delete(void* p, const std::nothrow_t&) noexcept { Free(p); }
void operator delete[](void* p, const std::nothrow_t&) noexcept { Free(p); }
void operator delete(void* p, std::align_val_t) noexcept { Free(p); }
void operator delete[](void* p, std::align_val_t) noexcept { Free(p); }
void operator delete(void* p, size_t, std::align_val_t) noexcept { Free(p); }
void operator delete[](void* p, size_t, std::align_val_t) noexcept { Free(p); }
void operator delete(void* p, std::align_val_t, const std::nothrow_t&) noexcept { Free(p); }
void operator delete[](void* p, std::align_val_t, const std::nothrow_t&) noexcept { Free(p); }

#endif  // MORTAR_BLOCK_HEAP_NEW
