#include "raycast/ray_box.h"

#include <cmath>

namespace mortar::raycast {

std::optional<TWindow> ClipRayToBox(const double origin[3], const double dir[3], const Box& box,
                                    double tnear, double tfar) {
  return SlabRay(origin, dir).Clip(box.data(), tnear, tfar);
}

std::optional<TWindow> ClipRayToBox(const Ray& ray, const Box& box) {
  return SlabRay(ray).Clip(box.data(), ray.tnear, ray.tfar);
}

}  // namespace mortar::raycast
