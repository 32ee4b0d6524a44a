// Invariant checks, as pbrt's CHECK/DCHECK and Embree's debug asserts: outside input is validated
// once where it enters (with an absl::Status naming the file offset, facet or ray), and the layers
// below only assert what their callers guarantee.
//
// MORTAR_CHECK(cond) is always on, for invariants cheap enough to keep in Release builds;
// MORTAR_DCHECK(cond) compiles away in Release (NDEBUG) unless MORTAR_DCHECK_ALWAYS_ON is defined
// (the test that shows the debug checks fire). A failure prints the condition and where it is,
// then aborts: under mpirun the job then ends with every rank, never with one rank hanging.
#pragma once

#include <cstdio>
#include <cstdlib>

namespace mortar::internal {

[[noreturn]] inline void CheckFailed(const char* condition, const char* file, int line) {
  std::fprintf(stderr, "%s:%d: check failed: %s\n", file, line, condition);
  std::fflush(stderr);
  std::abort();
}

}  // namespace mortar::internal

#define MORTAR_CHECK(condition)                                               \
  do {                                                                        \
    if (!(condition)) [[unlikely]] {                                          \
      ::mortar::internal::CheckFailed(#condition, __FILE__, __LINE__);        \
    }                                                                         \
  } while (0)

#if !defined(NDEBUG) || defined(MORTAR_DCHECK_ALWAYS_ON)
#define MORTAR_DCHECK_IS_ON 1
#define MORTAR_DCHECK(condition) MORTAR_CHECK(condition)
#else
#define MORTAR_DCHECK_IS_ON 0
// The condition is not evaluated, but stays compiled, so that it cannot rot.
#define MORTAR_DCHECK(condition) \
  do {                           \
    if (false) {                 \
      (void)(condition);         \
    }                            \
  } while (0)
#endif
