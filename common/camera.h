// The cameras of the Sensor Engine (FORMATS.md §5, TraceCamera): pinhole, equidistant fisheye and
// orthographic, at world (UTM-sized) coordinates, in f64. One ray a pixel, row by row from the
// top-left, through the pixel's centre or, with jitter, a seeded point of it. The server generates
// a TraceCamera frame with this code and a client sending the same frame as rays uses it too, so
// the two are the same rays, bit for bit.
#pragma once

#include <array>
#include <cmath>
#include <cstdint>

#include "absl/status/statusor.h"
#include "common/ray.h"

namespace mortar {

enum class Projection { kPinhole, kFisheye, kOrthographic };

struct CameraSpec {
  Projection projection = Projection::kPinhole;
  std::array<double, 3> eye{}, look_at{}, up{0, 0, 1};
  // Pinhole: the horizontal field of view, in (0, 180). Fisheye (equidistant: the angle from the
  // view direction grows linearly with the distance from the image centre): the field of view
  // across the image's width, in (0, 360]; pixels outside the image circle have no ray.
  double fov_degrees = 60;
  double ortho_width = 0;  // orthographic: the image's width in world units (height by aspect)
  uint32_t width = 0, height = 0;
  bool jitter = false;  // a seeded point of each pixel instead of its centre
  uint64_t jitter_seed = 0;
};

class Camera {
 public:
  // INVALID_ARGUMENT naming the field (as CameraRequest names it): a non-finite coordinate, no
  // pixels, a field of view outside the projection's range, look_at equal to eye, a zero up or
  // one parallel to the view direction, a non-positive ortho_width.
  static absl::StatusOr<Camera> Make(const CameraSpec& spec);

  // The ray of pixel (x, y), y = 0 the top row: unit direction (t is a distance), tnear 0, tfar
  // +inf. False for a fisheye pixel outside the image circle (no ray: it reads as a miss).
  bool PixelRay(uint32_t x, uint32_t y, Ray& out) const;
  bool PixelRay(uint64_t index, Ray& out) const {
    return PixelRay(static_cast<uint32_t>(index % spec_.width),
                    static_cast<uint32_t>(index / spec_.width), out);
  }
  // Whether pixel (x, y) has a ray (PixelRay's answer, without making the ray): false only for a
  // fisheye pixel outside the image circle.
  bool HasRay(uint32_t x, uint32_t y) const;

  const CameraSpec& spec() const { return spec_; }
  uint32_t width() const { return spec_.width; }
  uint32_t height() const { return spec_.height; }
  uint64_t pixels() const { return uint64_t{spec_.width} * spec_.height; }

 private:
  Camera() = default;
  // The point of pixel (x, y) the ray goes through, in [-1, 1] across the width (sx) and
  // [-h/w, h/w] down the height (sy): square pixels.
  void ImagePoint(uint32_t x, uint32_t y, double& sx, double& sy) const;
  // A fisheye image point's distance from the centre, in image-circle radii (> 1: no ray).
  static double FisheyeRadius(double sx, double sy) { return std::sqrt(sx * sx + sy * sy); }

  CameraSpec spec_;
  std::array<double, 3> forward_{}, right_{}, down_{};
  double half_w_ = 0;  // pinhole: image half width at unit distance; ortho: half the width
};

// The names of the projections as the CLI and the API spell them: pinhole, fisheye, ortho.
const char* ProjectionName(Projection p);

}  // namespace mortar
