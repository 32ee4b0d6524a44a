// A conservative f64 ray/AABB slab test: the parametric interval a ray spends inside a box,
// widened by the rounding bound of Ize 2013 ("Robust BVH Ray Traversal", 1 + 2γ3) so that a
// ray grazing a face, running along one or starting on one always counts as inside.
#pragma once

#include <algorithm>
#include <array>
#include <bit>
#include <cfloat>
#include <cmath>
#include <cstdint>
#include <limits>
#include <optional>
#include <utility>

#include "common/ray.h"

namespace mortar::raycast {

// γ(n) = n·u / (1 - n·u) for the f64 unit roundoff u = 2^-53 (pbrt-v4's gamma()).
inline constexpr double Gamma(int n) {
  constexpr double u = std::numeric_limits<double>::epsilon() * 0.5;
  return (n * u) / (1 - n * u);
}

// A per-ray parametric window in units of the ray's direction, e.g. the part of the ray inside
// one chunk's AABB as the router computed it.
struct TWindow {
  double tnear = 0;
  double tfar = kInfinity;
};

// Axis-aligned box as SceneChunk stores it: min x, y, z, max x, y, z.
using Box = std::array<double, 6>;

// A ray prepared for many box tests: origin and reciprocal direction in f64.
class SlabRay {
 public:
  SlabRay() = default;
  SlabRay(const double origin[3], const double dir[3]) {
    for (int a = 0; a < 3; ++a) {
      origin_[a] = origin[a];
      zero_[a] = dir[a] == 0;
      // A zero component never reaches the division; 0 keeps the unused lane finite.
      inv_[a] = zero_[a] ? 0.0 : 1.0 / dir[a];
    }
  }
  explicit SlabRay(const Ray& ray) : SlabRay(ray.origin, ray.dir) {}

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

// 2^e as a double, for |e| < 1000 (exact, and cheaper than std::ldexp).
inline double Pow2(int e) { return std::bit_cast<double>(static_cast<uint64_t>(1023 + e) << 52); }

// floor(log2 |x|) of a non-zero finite double.
inline int Exponent(double x) {
  const int biased = static_cast<int>((std::bit_cast<uint64_t>(x) >> 52) & 0x7ff);
  return biased != 0 ? biased - 1023 : std::ilogb(x);  // subnormals take the slow path
}

// A ray as an f32 scene sees it: origin in the scene's frame, direction scaled by a power of two
// (exact) so its largest component is in [1, 2) and then rounded once to f32, and the f64 terms
// that map t back. The origin is the ray's entry into the scene, so the direction's rounding acts
// over the ray's length within the scene only, not over its whole flight from a distant sensor.
// A zero direction component as the smallest normal f32 instead: a ray lying exactly in the
// plane of a BVH node's face (a chunk seam, a grid line) makes Embree's slab test compute
// 0 · inf = NaN there and cull the node, so rays along faces missed facets on them (measured on
// the chunk-faces scene, even in robust mode). The ray moves by 1e-38 of its length.
inline float NonZeroDirection(float c) { return c == 0 ? FLT_MIN : c; }

struct FrameRay {
  float org[3];
  float dir[3];
  float tfar;  // the traced tnear is 0: the origin is the clipped entry
  double shift;    // world t of the traced origin
  double t_scale;  // world t per traced t
};

// Clips the ray to `widened` (a scene's box grown by `margin` world units) within its own
// [tnear, tfar] and, when given, `window` widened by the margin; moves the origin to the clipped
// entry and rebases it to `frame` in f64 before the single rounding to f32. False when the ray
// provably misses.
inline bool PrepareFrameRay(const Ray& ray, const TWindow* window, const Box& widened,
                            const std::array<double, 3>& frame, double margin, FrameRay& p) {
  const double* d = ray.dir;
  double lo = ray.tnear, hi = ray.tfar;
  if (window != nullptr) {
    // The window is soft: widen it by the margin, but the ray's own limits are hard.
    const double margin_t = margin / std::sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
    lo = std::max(lo, window->tnear - margin_t);
    hi = std::min(hi, window->tfar + margin_t);
  }
  const std::optional<TWindow> clip = SlabRay(ray.origin, d).Clip(widened.data(), lo, hi);
  if (!clip) return false;
  const double s = clip->tnear;
  const double big = std::max({std::abs(d[0]), std::abs(d[1]), std::abs(d[2])});
  const int k = Exponent(big);
  const double down = Pow2(-k);
  for (int a = 0; a < 3; ++a) {
    p.org[a] = static_cast<float>((ray.origin[a] - frame[a]) + s * d[a]);
    p.dir[a] = NonZeroDirection(static_cast<float>(d[a] * down));
  }
  const double span = (clip->tfar - s) * Pow2(k);
  p.tfar = span > FLT_MAX ? std::numeric_limits<float>::infinity() : static_cast<float>(span);
  p.shift = s;
  p.t_scale = down;
  return true;
}

}  // namespace mortar::raycast
