// Small f64 vector helpers and the facet predicates that ChunkScene and the reference tracer
// must agree on.
#pragma once

#include <algorithm>
#include <cmath>

namespace mortar::raycast {

inline void Sub3(const double* a, const double* b, double* out) {
  out[0] = a[0] - b[0];
  out[1] = a[1] - b[1];
  out[2] = a[2] - b[2];
}

inline void Cross3(const double* a, const double* b, double* out) {
  out[0] = a[1] * b[2] - a[2] * b[1];
  out[1] = a[2] * b[0] - a[0] * b[2];
  out[2] = a[0] * b[1] - a[1] * b[0];
}

inline double Dot3(const double* a, const double* b) {
  return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}

// The facet's geometric normal (v1-v0)x(v2-v0), unnormalised, in f64.
inline void FacetNormal(const double* v0, const double* v1, const double* v2, double* n) {
  double e1[3], e2[3];
  Sub3(v1, v0, e1);
  Sub3(v2, v0, e2);
  Cross3(e1, e2, n);
}

// A facet is degenerate when its f64 normal is zero or not finite: it has no normal to report,
// so neither tracer ever hits it.
inline bool IsDegenerateNormal(const double* n) {
  const bool finite = std::isfinite(n[0]) && std::isfinite(n[1]) && std::isfinite(n[2]);
  return !finite || (n[0] == 0 && n[1] == 0 && n[2] == 0);
}
inline bool IsDegenerateFacet(const double* v0, const double* v1, const double* v2) {
  double n[3];
  FacetNormal(v0, v1, v2, n);
  return IsDegenerateNormal(n);
}

// True when the facet (a, b, c) with normal n = FacetNormal(a, b, c) has a smallest altitude
// (twice its area over its longest edge) below `h`.
inline bool IsThinFacet(const double* a, const double* b, const double* c, const double* n,
                        double h) {
  double e[3], longest = 0;
  const double* v[3] = {a, b, c};
  for (int k = 0; k < 3; ++k) {
    Sub3(v[(k + 1) % 3], v[k], e);
    longest = std::max(longest, Dot3(e, e));
  }
  return std::sqrt(Dot3(n, n)) < h * std::sqrt(longest);
}

// Writes n / |n| as f32 (n must not be zero).
inline void StoreUnitNormal(const double* n, float* out) {
  const double len = std::sqrt(Dot3(n, n));
  for (int i = 0; i < 3; ++i) out[i] = static_cast<float>(n[i] / len);
}

}  // namespace mortar::raycast
