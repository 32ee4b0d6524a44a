// A conservative f64 ray/AABB slab test: the parametric interval a ray spends inside a box,
// widened by the rounding bound of Ize 2013 ("Robust BVH Ray Traversal", 1 + 2γ3) so that a
// ray grazing a face, running along one or starting on one always counts as inside.
#pragma once

#include <array>
#include <cmath>
#include <limits>
#include <optional>
#include <utility>

#include "raycast/ray.h"

namespace mortar::raycast {

// γ(n) = n·u / (1 - n·u) for the f64 unit roundoff u = 2^-53 (pbrt-v4's gamma()).
inline constexpr double Gamma(int n) {
  constexpr double u = std::numeric_limits<double>::epsilon() * 0.5;
  return (n * u) / (1 - n * u);
}

// Axis-aligned box as SceneChunk stores it: min x, y, z, max x, y, z.
using Box = std::array<double, 6>;

// A ray prepared for many box tests: origin and reciprocal direction in f64.
class SlabRay {
 public:
  SlabRay(const double origin[3], const double dir[3]);
  explicit SlabRay(const Ray& ray);

  // The part of [tnear, tfar] inside `box` (min xyz then max xyz), conservatively widened; empty
  // (nullopt) only when the exact ray provably misses the clipped box.
  std::optional<TWindow> Clip(const double* box, double tnear, double tfar) const {
    double entry = -std::numeric_limits<double>::infinity();
    double exit = std::numeric_limits<double>::infinity();
    for (int a = 0; a < 3; ++a) {
      if (zero_[a]) {
        // Parallel to the slab: inside for every t when the origin lies in it (faces included).
        if (origin_[a] < box[a] || origin_[a] > box[a + 3]) return std::nullopt;
        continue;
      }
      double t_lo = (box[a] - origin_[a]) * inv_[a];
      double t_hi = (box[a + 3] - origin_[a]) * inv_[a];
      if (t_lo > t_hi) std::swap(t_lo, t_hi);
      entry = t_lo > entry ? t_lo : entry;
      exit = t_hi < exit ? t_hi : exit;
    }
    // Each slab distance carries three roundings (subtract, reciprocal, multiply), so the true
    // value lies within γ3·|t|; widening by twice that is monotone, so it can be applied once.
    constexpr double kWiden = 2 * Gamma(3);
    entry -= kWiden * std::abs(entry);
    exit += kWiden * std::abs(exit);
    const double t0 = entry > tnear ? entry : tnear;
    const double t1 = exit < tfar ? exit : tfar;
    if (!(t0 <= t1)) return std::nullopt;
    return TWindow{t0, t1};
  }

  const double* origin() const { return origin_; }
  const double* inv_dir() const { return inv_; }

 private:
  double origin_[3];
  double inv_[3];
  bool zero_[3];
};

// One-off form of SlabRay::Clip.
std::optional<TWindow> ClipRayToBox(const double origin[3], const double dir[3], const Box& box,
                                    double tnear, double tfar);

// The ray's own [tnear, tfar] clipped to `box`.
std::optional<TWindow> ClipRayToBox(const Ray& ray, const Box& box);

}  // namespace mortar::raycast
