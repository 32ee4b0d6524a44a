#include "client/camera.h"

#include <cmath>
#include <numbers>

#include "absl/strings/str_cat.h"

namespace mortar::client {
namespace {

using Vec = std::array<double, 3>;

Vec Sub(const Vec& a, const Vec& b) { return {a[0] - b[0], a[1] - b[1], a[2] - b[2]}; }
Vec Cross(const Vec& a, const Vec& b) {
  return {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
}
double Length(const Vec& a) { return std::sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]); }
Vec Scale(const Vec& a, double s) { return {a[0] * s, a[1] * s, a[2] * s}; }

}  // namespace

absl::StatusOr<PinholeCamera> PinholeCamera::Make(const Vec& eye, const Vec& look_at,
                                                  const Vec& up, double fov_degrees,
                                                  uint32_t width, uint32_t height) {
  for (double c : {eye[0], eye[1], eye[2], look_at[0], look_at[1], look_at[2], up[0], up[1], up[2]}) {
    if (!std::isfinite(c)) return absl::InvalidArgumentError("camera: a coordinate is not finite");
  }
  if (width == 0 || height == 0) {
    return absl::InvalidArgumentError(absl::StrCat("camera: image size ", width, "x", height,
                                                   " has no pixels"));
  }
  if (!(fov_degrees > 0 && fov_degrees < 180)) {
    return absl::InvalidArgumentError(
        absl::StrCat("camera: field of view ", fov_degrees, " degrees is not in (0, 180)"));
  }
  const Vec view = Sub(look_at, eye);
  const double view_len = Length(view);
  if (!(view_len > 0)) return absl::InvalidArgumentError("camera: --look-at equals --eye");
  PinholeCamera c;
  c.eye_ = eye;
  c.forward_ = Scale(view, 1 / view_len);
  const Vec right = Cross(c.forward_, up);
  const double right_len = Length(right);
  if (!(right_len > 1e-9 * Length(up))) {
    return absl::InvalidArgumentError("camera: --up is parallel to the view direction");
  }
  c.right_ = Scale(right, 1 / right_len);
  c.down_ = Cross(c.forward_, c.right_);  // right-handed: forward × right points down the image
  c.half_w_ = std::tan(0.5 * fov_degrees * std::numbers::pi / 180);
  c.half_h_ = c.half_w_ * height / width;
  c.width_ = width;
  c.height_ = height;
  return c;
}

Ray PinholeCamera::PixelRay(uint32_t x, uint32_t y) const {
  const double sx = ((x + 0.5) / width_ * 2 - 1) * half_w_;
  const double sy = ((y + 0.5) / height_ * 2 - 1) * half_h_;
  Vec d;
  for (int a = 0; a < 3; ++a) d[a] = forward_[a] + sx * right_[a] + sy * down_[a];
  const double len = Length(d);
  Ray r;
  for (int a = 0; a < 3; ++a) {
    r.origin[a] = eye_[a];
    r.dir[a] = d[a] / len;
  }
  return r;
}

}  // namespace mortar::client
