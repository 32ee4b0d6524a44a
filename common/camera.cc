#include "common/camera.h"

#include <cmath>
#include <numbers>

#include "absl/strings/str_cat.h"

namespace mortar {
namespace {

using Vec = std::array<double, 3>;

Vec Sub(const Vec& a, const Vec& b) { return {a[0] - b[0], a[1] - b[1], a[2] - b[2]}; }
Vec Cross(const Vec& a, const Vec& b) {
  return {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
}
double Length(const Vec& a) { return std::sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]); }
Vec Scale(const Vec& a, double s) { return {a[0] * s, a[1] * s, a[2] * s}; }

absl::Status Bad(absl::string_view why) {
  return absl::InvalidArgumentError(absl::StrCat("camera: ", why));
}

// SplitMix64: the jitter of pixel `index` depends on the seed and the index only, so any process
// generating any band of the frame draws the same points.
uint64_t Mix(uint64_t z) {
  z += 0x9E3779B97F4A7C15ull;
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}

}  // namespace

const char* ProjectionName(Projection p) {
  switch (p) {
    case Projection::kPinhole:
      return "pinhole";
    case Projection::kFisheye:
      return "fisheye";
    case Projection::kOrthographic:
      return "ortho";
  }
  return "?";
}

absl::StatusOr<Camera> Camera::Make(const CameraSpec& spec) {
  const struct {
    const char* name;
    const Vec& v;
  } points[] = {{"eye", spec.eye}, {"look_at", spec.look_at}, {"up", spec.up}};
  for (const auto& p : points) {
    for (double c : p.v) {
      if (!std::isfinite(c))
        return Bad(absl::StrCat(p.name, " has a coordinate that is not finite"));
    }
  }
  if (spec.width == 0 || spec.height == 0) {
    return Bad(absl::StrCat("width x height = ", spec.width, "x", spec.height, " has no pixels"));
  }
  const double fov = spec.fov_degrees;
  switch (spec.projection) {
    case Projection::kPinhole:
      if (!(fov > 0 && fov < 180)) {
        return Bad(absl::StrCat("fov_degrees = ", fov, " is not in (0, 180) for a pinhole camera"));
      }
      break;
    case Projection::kFisheye:
      if (!(fov > 0 && fov <= 360)) {
        return Bad(absl::StrCat("fov_degrees = ", fov, " is not in (0, 360] for a fisheye camera"));
      }
      break;
    case Projection::kOrthographic:
      if (!(spec.ortho_width > 0) || !std::isfinite(spec.ortho_width)) {
        return Bad(absl::StrCat("ortho_width = ", spec.ortho_width,
                                " is not a positive width for an orthographic camera"));
      }
      break;
  }
  const Vec view = Sub(spec.look_at, spec.eye);
  const double view_len = Length(view);
  if (!(view_len > 0)) return Bad("look_at equals eye: no view direction");
  const double up_len = Length(spec.up);
  if (!(up_len > 0)) return Bad("up is zero");
  Camera c;
  c.spec_ = spec;
  c.forward_ = Scale(view, 1 / view_len);
  const Vec right = Cross(c.forward_, spec.up);
  const double right_len = Length(right);
  if (!(right_len > 1e-9 * up_len))
    return Bad("up is parallel to the view direction (look_at - eye)");
  c.right_ = Scale(right, 1 / right_len);
  c.down_ = Cross(c.forward_, c.right_);  // right-handed: forward x right points down the image
  c.half_w_ = spec.projection == Projection::kPinhole ? std::tan(0.5 * fov * std::numbers::pi / 180)
              : spec.projection == Projection::kOrthographic ? 0.5 * spec.ortho_width
                                                             : 0;
  return c;
}

void Camera::ImagePoint(uint32_t x, uint32_t y, double& sx, double& sy) const {
  double jx = 0.5, jy = 0.5;
  if (spec_.jitter) {
    const uint64_t h = Mix(spec_.jitter_seed ^ Mix(uint64_t{y} * spec_.width + x));
    jx = static_cast<double>(h >> 40) * 0x1p-24;  // two independent 24-bit fractions in [0, 1)
    jy = static_cast<double>((h >> 16) & 0xFFFFFF) * 0x1p-24;
  }
  const double w = spec_.width, h = spec_.height;
  sx = (x + jx) / w * 2 - 1;
  sy = ((y + jy) / h * 2 - 1) * (h / w);
}

bool Camera::HasRay(uint32_t x, uint32_t y) const {
  if (spec_.projection != Projection::kFisheye) return true;
  double sx, sy;
  ImagePoint(x, y, sx, sy);
  return FisheyeRadius(sx, sy) <= 1;
}

bool Camera::PixelRay(uint32_t x, uint32_t y, Ray& r) const {
  double sx, sy;
  ImagePoint(x, y, sx, sy);
  r = Ray{};
  Vec d;
  switch (spec_.projection) {
    case Projection::kPinhole:
      for (int a = 0; a < 3; ++a) d[a] = forward_[a] + half_w_ * (sx * right_[a] + sy * down_[a]);
      break;
    case Projection::kFisheye: {
      const double rho = FisheyeRadius(sx, sy);
      if (rho > 1) return false;  // outside the image circle
      const double theta = rho * (0.5 * spec_.fov_degrees * std::numbers::pi / 180);
      const double s = rho > 0 ? std::sin(theta) / rho : 0;
      const double c = std::cos(theta);
      for (int a = 0; a < 3; ++a) d[a] = c * forward_[a] + s * (sx * right_[a] + sy * down_[a]);
      break;
    }
    case Projection::kOrthographic:
      for (int a = 0; a < 3; ++a) {
        r.origin[a] = spec_.eye[a] + half_w_ * (sx * right_[a] + sy * down_[a]);
        r.dir[a] = forward_[a];
      }
      return true;
  }
  const double len = Length(d);
  for (int a = 0; a < 3; ++a) {
    r.origin[a] = spec_.eye[a];
    r.dir[a] = d[a] / len;
  }
  return true;
}

}  // namespace mortar
