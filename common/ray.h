// Rays and hits as the ray service, its clients and its tracers all see them (FORMATS.md §4): f64
// throughout, t in units of the given (not normalised) direction. A ray given in f32 (RayBatch's
// float fields, .rays version 1) widens exactly; inside a chunk the ray is rebased in f64 and
// rounded once to the chunk's f32 frame (raycast/ray_box.h), so an f64 ray is traced as given.
#pragma once

#include <cstdint>
#include <limits>
#include <span>

#include "absl/status/status.h"

namespace mortar {

inline constexpr double kInfinity = std::numeric_limits<double>::infinity();
inline constexpr float kInfinityF = std::numeric_limits<float>::infinity();
inline constexpr uint64_t kNoFacet = std::numeric_limits<uint64_t>::max();

struct Ray {
  double origin[3] = {0, 0, 0};
  double dir[3] = {0, 0, 0};
  double tnear = 0;
  double tfar = kInfinity;
};
static_assert(sizeof(Ray) == 64);

// True when the ray's direction, tnear and tfar are each exactly an f32 (tfar may be +inf), so
// sending them in RayBatch's float fields loses nothing.
inline bool IsExactF32(const Ray& r) {
  auto exact = [](double x) { return static_cast<double>(static_cast<float>(x)) == x; };
  return exact(r.dir[0]) && exact(r.dir[1]) && exact(r.dir[2]) && exact(r.tnear) && exact(r.tfar);
}

// The ray with its direction, tnear and tfar rounded to the nearest f32: what a client that sends
// f32 puts on the wire.
Ray RoundedToF32(const Ray& ray);

// HitBatch.material of a miss (FORMATS.md §5.1).
inline constexpr uint32_t kNoMaterial = std::numeric_limits<uint32_t>::max();

struct Hit {
  double t = kInfinity;         // +inf on a miss
  uint64_t facet = kNoFacet;    // global facet id; UINT64_MAX on a miss
  float u = 0;                  // barycentric weight of the facet's vertex 1
  float v = 0;                  // barycentric weight of the facet's vertex 2
  float normal[3] = {0, 0, 0};  // (v1-v0)x(v2-v0) of the facet as stored, normalised
  // The facet's material id (FORMATS.md §1.1) when the scene has materials, else 0; only
  // meaningful on a hit (the wire's miss encoding is 2^32-1). Fits the padding: still 40 bytes.
  uint16_t material = 0;
  bool hit = false;
};
static_assert(sizeof(Hit) == 40);

// Checks every ray: finite origin and direction, non-zero direction, 0 <= tnear <= tfar, tnear
// finite, tfar not NaN (+inf is valid). The error names the first bad ray's index. Debian's
// Embree aborts the process on an invalid ray, so rays are checked once, where they enter (the
// server's DecodeRays, the client's readers); the tracers only assert it in debug builds.
absl::Status ValidateRays(std::span<const Ray> rays);

// True when ValidateRay would accept the ray (the hot-loop form of it).
bool IsValidRay(const Ray& ray);

// Checks one ray; `index` only names it in the message.
absl::Status ValidateRay(const Ray& ray, uint64_t index);

// The tie rule used everywhere: (t, facet) is nearer than (t_best, facet_best) when t < t_best,
// or t == t_best and facet < facet_best. A miss (t = +inf) is never nearer than a hit.
inline bool IsNearer(double t, uint64_t facet, double t_best, uint64_t facet_best) {
  return t < t_best || (t == t_best && facet < facet_best);
}

// Resets `hit` to the miss encoding.
inline void SetMiss(Hit& hit) { hit = Hit{}; }

}  // namespace mortar
