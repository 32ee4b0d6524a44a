#include "raycast/crossings.h"

#include <algorithm>
#include <cmath>

namespace mortar::raycast {
namespace {

// Two facets at a shared edge, rounded to one f32 frame, meet the f32 ray within a few ulps of
// the frame's reach; a seam facet and its halo copy in another frame, within a few more.
constexpr int kCrossingUlpsLog2 = 7;

}  // namespace

float CrossingTolerance(double reach, const double dir[3]) {
  const double len = std::sqrt(dir[0] * dir[0] + dir[1] * dir[1] + dir[2] * dir[2]);
  return static_cast<float>(std::ldexp(reach, kCrossingUlpsLog2 - 23) / len);
}

bool SameCrossing(const Crossing& a, const Crossing& b) {
  if (a.hit.facet == b.hit.facet) return true;
  return a.edge && b.edge && std::abs(a.hit.t - b.hit.t) <= std::max(a.tol, b.tol);
}

}  // namespace mortar::raycast
