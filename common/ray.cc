#include "common/ray.h"

#include <cmath>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"

namespace mortar {
namespace {

absl::Status Bad(uint64_t index, absl::string_view why) {
  return absl::InvalidArgumentError(absl::StrCat("ray ", index, ": ", why));
}

}  // namespace

absl::Status ValidateRay(const Ray& ray, uint64_t index) {
  for (int a = 0; a < 3; ++a) {
    if (!std::isfinite(ray.origin[a])) {
      return Bad(index, absl::StrFormat("origin[%d] = %g is not finite", a, ray.origin[a]));
    }
  }
  for (int a = 0; a < 3; ++a) {
    if (!std::isfinite(ray.dir[a])) {
      return Bad(index, absl::StrFormat("dir[%d] = %g is not finite", a, ray.dir[a]));
    }
  }
  if (ray.dir[0] == 0 && ray.dir[1] == 0 && ray.dir[2] == 0) {
    return Bad(index, "direction is zero");
  }
  // Written so that NaN fails each test.
  if (!(ray.tnear >= 0)) return Bad(index, absl::StrFormat("tnear = %g is not >= 0", ray.tnear));
  if (!std::isfinite(ray.tnear)) return Bad(index, "tnear is not finite");
  if (std::isnan(ray.tfar)) return Bad(index, "tfar is NaN");
  if (!(ray.tnear <= ray.tfar)) {
    return Bad(index, absl::StrFormat("tnear = %g > tfar = %g", ray.tnear, ray.tfar));
  }
  return absl::OkStatus();
}

bool IsValidRay(const Ray& r) {
  const bool finite = std::isfinite(r.origin[0]) && std::isfinite(r.origin[1]) &&
                      std::isfinite(r.origin[2]) && std::isfinite(r.dir[0]) &&
                      std::isfinite(r.dir[1]) && std::isfinite(r.dir[2]);
  const bool nonzero = r.dir[0] != 0 || r.dir[1] != 0 || r.dir[2] != 0;
  return finite && nonzero && r.tnear >= 0 && std::isfinite(r.tnear) && r.tnear <= r.tfar;
}

Ray RoundedToF32(const Ray& ray) {
  Ray r = ray;
  for (double& c : r.dir) c = static_cast<float>(c);
  r.tnear = static_cast<float>(r.tnear);
  r.tfar = static_cast<float>(r.tfar);
  return r;
}

absl::Status ValidateRays(std::span<const Ray> rays) {
  // The cheap predicate runs on every ray; the message is built only for the first failure.
  for (size_t i = 0; i < rays.size(); ++i) {
    if (!IsValidRay(rays[i])) return ValidateRay(rays[i], i);
  }
  return absl::OkStatus();
}

}  // namespace mortar
