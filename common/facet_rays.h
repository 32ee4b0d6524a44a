// The rays facet-based radiative-transfer queries start from a facet: its centroid and unit
// normal in f64, cosine-weighted directions about the normal (sky view), and origins stepped off
// the facet against self-intersection (common/ray_offset.h). Shared by mortar-query's client-side
// skyview and sun (--via-rays) and the server's FacetQuery, so that both make the same rays.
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
inline FacetFrame MakeFacetFrame(const double* v) {
  FacetFrame f{};
  double e1[3], e2[3];
  for (int a = 0; a < 3; ++a) {
    f.centroid[a] = (v[a] + v[3 + a] + v[6 + a]) / 3;
    e1[a] = v[3 + a] - v[a];
    e2[a] = v[6 + a] - v[a];
  }
  const double n[3] = {e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2],
                       e1[0] * e2[1] - e1[1] * e2[0]};
  const double len = std::sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
  f.degenerate = !(len > 0) || !std::isfinite(len);
  for (int a = 0; a < 3; ++a) f.normal[a] = f.degenerate ? 0 : n[a] / len;
  return f;
}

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

  explicit CosineBasis(const double* normal) {
    const double* v = normal;
    const double helper[3] = {std::abs(v[0]) < 0.9 ? 1.0 : 0.0, std::abs(v[0]) < 0.9 ? 0.0 : 1.0,
                              0};
    t1[0] = v[1] * helper[2] - v[2] * helper[1];
    t1[1] = v[2] * helper[0] - v[0] * helper[2];
    t1[2] = v[0] * helper[1] - v[1] * helper[0];
    const double l1 = std::sqrt(t1[0] * t1[0] + t1[1] * t1[1] + t1[2] * t1[2]);
    for (double& c : t1) c /= l1;
    t2[0] = v[1] * t1[2] - v[2] * t1[1];
    t2[1] = v[2] * t1[0] - v[0] * t1[2];
    t2[2] = v[0] * t1[1] - v[1] * t1[0];
    for (int a = 0; a < 3; ++a) n[a] = v[a];
  }
};

// A cosine-weighted direction in `basis` (Malley's method): two draws of `rnd`.
inline void CosineDirection(const CosineBasis& b, FacetRandom& rnd, float* out) {
  const double r2 = rnd.Unit(), phi = 2 * std::numbers::pi * rnd.Unit();
  const double r = std::sqrt(r2), z = std::sqrt(1 - r2);
  const double c = std::cos(phi), s = std::sin(phi);
  for (int a = 0; a < 3; ++a) {
    out[a] = static_cast<float>(r * c * b.t1[a] + r * s * b.t2[a] + z * b.n[a]);
  }
}

// The same about unit normal n, its basis made for this one direction.
inline void CosineDirection(const double* n, FacetRandom& rnd, float* out) {
  CosineDirection(CosineBasis(n), rnd, out);
}

// A ray from the facet's centroid in direction `dir`, its origin stepped off the facet by
// `offset` (SceneInfo.mode.self_hit_offset) towards the side `dir` leaves by.
inline Ray FacetRay(const FacetFrame& f, const float* dir, double offset) {
  Ray r;
  const float n[3] = {static_cast<float>(f.normal[0]), static_cast<float>(f.normal[1]),
                      static_cast<float>(f.normal[2])};
  for (int a = 0; a < 3; ++a) r.dir[a] = dir[a];
  OffsetRayOrigin(f.centroid, n, r.dir, offset, r.origin);
  return r;
}

}  // namespace mortar
