// A pinhole camera at world (UTM-sized) coordinates: one f64-origin ray through the centre of
// each pixel, row by row from the top-left, as the Sensor Engine's camera model asks.
#pragma once

#include <array>
#include <cstdint>

#include "absl/status/statusor.h"
#include "common/ray.h"

namespace mortar::client {

class PinholeCamera {
 public:
  // `fov_degrees` is the horizontal field of view, in (0, 180); `up` need not be orthogonal to
  // the view direction but must not be parallel to it.
  static absl::StatusOr<PinholeCamera> Make(const std::array<double, 3>& eye,
                                            const std::array<double, 3>& look_at,
                                            const std::array<double, 3>& up, double fov_degrees,
                                            uint32_t width, uint32_t height);

  // The ray through the centre of pixel (x, y), y = 0 the top row: origin the eye, unit
  // direction (so t is a distance in metres).
  Ray PixelRay(uint32_t x, uint32_t y) const;
  Ray PixelRay(uint64_t index) const { return PixelRay(index % width_, index / width_); }

  uint32_t width() const { return width_; }
  uint32_t height() const { return height_; }
  uint64_t pixels() const { return uint64_t{width_} * height_; }

 private:
  PinholeCamera() = default;
  std::array<double, 3> eye_{}, forward_{}, right_{}, down_{};
  double half_w_ = 0, half_h_ = 0;  // image half extents at unit distance
  uint32_t width_ = 0, height_ = 0;
};

}  // namespace mortar::client
