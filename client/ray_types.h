// Rays and hits as the client sees them (FORMATS.md §4): the same fields and meaning as
// raycast/ray.h, redeclared so that client/ depends on neither raycast/ nor MPI.
#pragma once

#include <cstdint>
#include <limits>

namespace mortar::client {

inline constexpr double kInfinity = std::numeric_limits<double>::infinity();
inline constexpr float kInfinityF = std::numeric_limits<float>::infinity();
inline constexpr uint64_t kNoFacet = std::numeric_limits<uint64_t>::max();

struct Ray {
  double origin[3] = {0, 0, 0};
  float dir[3] = {0, 0, 0};  // need not be normalised; t is in units of dir
  float tnear = 0;
  float tfar = kInfinityF;
};

struct Hit {
  double t = kInfinity;         // +inf on a miss
  uint64_t facet = kNoFacet;    // global facet id; UINT64_MAX on a miss
  float u = 0;                  // barycentric weight of the facet's vertex 1
  float v = 0;                  // barycentric weight of the facet's vertex 2
  float normal[3] = {0, 0, 0};  // (v1-v0)x(v2-v0), normalised
  bool hit = false;
};

}  // namespace mortar::client
