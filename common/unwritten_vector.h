// UnwrittenVector<T>: std::vector for arrays of plain records that are written in full right
// after they are sized (the rays a batch decodes to or a job makes, the hits a tracer writes).
// resize(n) leaves the new elements unwritten, where std::vector would first write each one's
// default members: for a camera band that was a pass over 64 bytes a ray and 40 a hit, on the
// thread that submits it, before the tracing threads wrote them all again.
//
// Only for trivially copyable, trivially destructible aggregates (implicit-lifetime types: the
// allocation creates them), and only where every element is written before it is read.
// Everything else (copy, assign(n, value), push_back, initializer lists) writes as usual.
#pragma once

#include <memory>
#include <new>
#include <type_traits>
#include <utility>
#include <vector>

namespace mortar {

template <class T>
class UnwrittenAllocator : public std::allocator<T> {
  static_assert(std::is_trivially_copyable_v<T> && std::is_trivially_destructible_v<T>);

 public:
  using value_type = T;
  UnwrittenAllocator() noexcept = default;
  template <class U>
  UnwrittenAllocator(const UnwrittenAllocator<U>&) noexcept {}

  // resize(n) and vector(n): the element stays as the allocation left it.
  template <class U>
  void construct(U*) noexcept {}
  template <class U, class... Args>
  void construct(U* p, Args&&... args) {
    ::new (static_cast<void*>(p)) U(std::forward<Args>(args)...);
  }
};

template <class T>
using UnwrittenVector = std::vector<T, UnwrittenAllocator<T>>;

}  // namespace mortar
