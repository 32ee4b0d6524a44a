// The rays facet-based radiative-transfer queries start from a facet: its centroid and unit
// normal in f64, cosine-weighted directions about the normal (sky view), and origins stepped off
// the facet against self-intersection (common/ray_offset.h). Shared by mortar-query's client-side
// skyview and sun (--via-rays) and the server's FacetQuery, so that both make the same rays: the
// arithmetic is compiled once (facet_rays.cc), since inlined into different callers GCC 12 was
// measured to round a direction to f32 in one and not in the other.
#pragma once

#include <cmath>
#include <cstdint>
#include <numbers>

#include "common/ray.h"
#include "common/ray_offset.h"

namespace mortar {

struct FacetFrame {
  double centroid[3];
  double normal[3];  // (v1-v0)x(v2-v0) normalised; zero for a degenerate facet
  bool degenerate;
};

// From 9 doubles: v0, v1, v2.
FacetFrame MakeFacetFrame(const double* v);

// SplitMix64: a per-facet random stream that does not depend on how facets are blocked.
class FacetRandom {
 public:
  FacetRandom(uint64_t seed, uint64_t facet) : state_(seed ^ (facet * 0x9E3779B97F4A7C15ull)) {}
  // Moves the stream on by `n` draws, as n calls of Unit() would (SplitMix64 steps by a constant).
  void Skip(uint64_t n) { state_ += n * 0x9E3779B97F4A7C15ull; }
  double Unit() {
    uint64_t z = (state_ += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return static_cast<double>((z ^ (z >> 31)) >> 11) * 0x1p-53;
  }

 private:
  uint64_t state_;
};

// The tangent frame (t1, t2, n) of unit normal n that cosine-weighted directions are drawn in.
struct CosineBasis {
  double t1[3], t2[3], n[3];
  explicit CosineBasis(const double* normal);
};

// A cosine-weighted direction in `basis` (Malley's method): two draws of `rnd`.
void CosineDirection(const CosineBasis& basis, FacetRandom& rnd, float* out);
// The same about unit normal n, its basis made for this one direction.
void CosineDirection(const double* n, FacetRandom& rnd, float* out);

// A ray from the facet's centroid in direction `dir`, its origin stepped off the facet by
// `offset` (SceneInfo.mode.self_hit_offset) towards the side `dir` leaves by.
Ray FacetRay(const FacetFrame& f, const float* dir, double offset);

}  // namespace mortar
