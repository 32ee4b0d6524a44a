#include "raycast/ray_box.h"

#include <cmath>

namespace mortar::raycast {

SlabRay::SlabRay(const double origin[3], const double dir[3]) {
  for (int a = 0; a < 3; ++a) {
    origin_[a] = origin[a];
    zero_[a] = dir[a] == 0;
    // A zero component never reaches the division; 0 keeps the unused lane finite.
    inv_[a] = zero_[a] ? 0.0 : 1.0 / dir[a];
  }
}

SlabRay::SlabRay(const Ray& ray) {
  const double dir[3] = {ray.dir[0], ray.dir[1], ray.dir[2]};
  *this = SlabRay(ray.origin, dir);
}

std::optional<TWindow> ClipRayToBox(const double origin[3], const double dir[3], const Box& box,
                                    double tnear, double tfar) {
  return SlabRay(origin, dir).Clip(box.data(), tnear, tfar);
}

std::optional<TWindow> ClipRayToBox(const Ray& ray, const Box& box) {
  return SlabRay(ray).Clip(box.data(), ray.tnear, ray.tfar);
}

}  // namespace mortar::raycast
