// Where a secondary ray (shadow, sky view, a bounce) starts so that it cannot find again the
// facet it leaves.
//
// A returned hit point p = origin + t·dir is f64-accurate (ChunkScene refines t in f64), but the
// tracer holds each facet in f32 relative to its chunk's frame origin and rounds every ray origin
// to f32 in that frame: both are off by up to half an f32 ulp of the frame's reach, so a ray that
// starts exactly on its facet finds that facet again about as often as not (the self-hit rate
// the accuracy benchmark shows). After Wächter and Binder (Ray Tracing Gems, ch. 6) the origin is
// pushed off the surface along the geometric normal, towards the side the new ray leaves by, by a
// distance scaled to the representation error: a number of f32 ulps of the largest frame reach
// plus a few f64 ulps of the point itself (their "float scale" and "int scale" terms, for frames
// whose coordinates are f32 and a world whose coordinates are f64).
#pragma once

#include <algorithm>
#include <cmath>

namespace mortar {

// f32 ulps of the frame reach an origin steps off its facet: the self-hit tests pass with a
// quarter of it in every tracing mode.
inline constexpr int kSelfHitF32Ulps = 64;
inline constexpr int kSelfHitF64Ulps = 64;

// The unit in the last place of an f32 (kind 24) or f64 (kind 53) of magnitude |x|.
inline double UlpOf(double x, int mantissa_bits) {
  const double a = std::abs(x);
  if (!(a > 0) || !std::isfinite(a)) return 0;
  return std::ldexp(1.0, std::ilogb(a) - (mantissa_bits - 1));
}

// The offset distance for a scene whose largest f32 frame reach is `frame_reach` world units
// (ChunkScene::frame_reach, the maximum over chunks; SceneInfo reports it as self_hit_offset).
inline double SelfHitOffset(double frame_reach) {
  return kSelfHitF32Ulps * UlpOf(frame_reach, 24);
}

// The origin of a ray in direction `dir` leaving hit point `p` (f64 world) of a facet with unit
// geometric normal `normal`: p moved by `offset` plus kSelfHitF64Ulps f64 ulps of its largest
// coordinate along ±normal, on the side `dir` points to (either side: backfaces count).
inline void OffsetRayOrigin(const double* p, const float* normal, const double* dir, double offset,
                            double* out) {
  const double dn = static_cast<double>(normal[0]) * dir[0] +
                    static_cast<double>(normal[1]) * dir[1] + static_cast<double>(normal[2]) * dir[2];
  const double big = std::max({std::abs(p[0]), std::abs(p[1]), std::abs(p[2])});
  const double step = offset + kSelfHitF64Ulps * UlpOf(big, 53);
  const double s = dn >= 0 ? step : -step;
  for (int a = 0; a < 3; ++a) out[a] = p[a] + s * normal[a];
}

}  // namespace mortar
