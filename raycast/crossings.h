// Every hit along a ray (IntersectAll), each surface crossing once. A ray through an edge or a
// vertex that facets share meets all of them at one point, and a facet held by two chunk scenes
// (the halo) is met in both; all of these are one crossing, reported once, by the facet the tie
// rule (IsNearer: smaller t, then smaller facet id) picks among them. The rule, exactly:
//
//   two hits are one crossing when they are on the same facet, or when both lie within
//   kEdgeBand (in barycentric weight) of their facets' boundaries and their t differ by no more
//   than the larger of their tolerances.
//
// A hit's tolerance is what its tracer's arithmetic can tell apart: a few hundred f32 ulps of its
// chunk frame's reach along the ray (CrossingTolerance), or about 2^-36 of t for the f64
// reference. Two surfaces that really cross at one point away from their edges (two leaves
// through each other) stay two crossings.
#pragma once

#include <algorithm>
#include <cstdint>
#include <span>

#include "common/ray.h"

namespace mortar::raycast {

// Barycentric distance from a facet's boundary within which a hit counts as on its edge.
inline constexpr double kEdgeBand = 1.0 / 1024;

struct Crossing {
  Hit hit;
  float tol = 0;      // in units of t: hits within it (both on edges) are this crossing
  uint32_t edge = 0;  // 1: the hit lies within kEdgeBand of its facet's boundary
};
static_assert(sizeof(Crossing) == 48);

// True when barycentrics (u, v) (and 1 - u - v) put the hit within kEdgeBand of the boundary.
inline bool OnFacetEdge(double u, double v) {
  return u <= kEdgeBand || v <= kEdgeBand || 1 - u - v <= kEdgeBand;
}

// The t tolerance of a hit traced in an f32 frame of reach `reach` (world units) by a ray of
// direction `dir`.
float CrossingTolerance(double reach, const double dir[3]);

// The tie rule's order: a before b.
inline bool CrossingBefore(const Crossing& a, const Crossing& b) {
  return IsNearer(a.hit.t, a.hit.facet, b.hit.t, b.hit.facet);
}

bool SameCrossing(const Crossing& a, const Crossing& b);

// A ray's crossings so far: list[0, count) in the tie rule's order, at most `capacity`, no two
// of them one crossing. AddCrossing merges `c` into the list: a crossing it is part of keeps the
// nearer of the two hits (and `c` may join two entries into one); otherwise it is inserted in
// order, and the last entry falls off when the list was full. Returns false when `c` fell off.
// T is Crossing, or an entry that carries one (CrossingOf finds it).
inline const Crossing& CrossingOf(const Crossing& c) { return c; }
inline Crossing& CrossingOf(Crossing& c) { return c; }

template <typename T>
bool AddCrossing(T* list, uint32_t& count, uint32_t capacity, const T& c) {
  if (capacity == 0) return false;
  // Entries that are one crossing with c (usually none; two only when c joins them) merge into
  // the nearest of them and c.
  T merged = c;
  bool joined = false;
  uint32_t kept = 0;
  for (uint32_t k = 0; k < count; ++k) {
    if (SameCrossing(CrossingOf(list[k]), CrossingOf(c))) {
      joined = true;
      const float tol = std::max(CrossingOf(merged).tol, CrossingOf(list[k]).tol);
      if (CrossingBefore(CrossingOf(list[k]), CrossingOf(merged))) merged = list[k];
      CrossingOf(merged).tol = tol;
      continue;
    }
    list[kept++] = list[k];
  }
  count = kept;
  if (!joined && count == capacity &&
      !CrossingBefore(CrossingOf(merged), CrossingOf(list[count - 1]))) {
    return false;
  }
  if (count == capacity) --count;  // the last entry falls off
  uint32_t at = count;
  while (at > 0 && CrossingBefore(CrossingOf(merged), CrossingOf(list[at - 1]))) {
    list[at] = list[at - 1];
    --at;
  }
  list[at] = merged;
  ++count;
  return true;
}

// The t up to which a crossing may still enter the list: its last entry's once full, else `tfar`.
inline double CrossingLimit(const Crossing* list, uint32_t count, uint32_t capacity, double tfar) {
  return count == capacity && capacity > 0 ? list[count - 1].hit.t : tfar;
}

}  // namespace mortar::raycast
