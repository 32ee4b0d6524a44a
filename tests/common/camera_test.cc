// common/camera.h: the geometry of each projection (centre ray, edges, image circle, parallel
// rays), the seeded jitter, and the refusals that name the field.
#include "common/camera.h"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <string>

namespace mortar {
namespace {

CameraSpec Looking(Projection p) {
  CameraSpec c;
  c.projection = p;
  c.eye = {500000, 4500000, 300};
  c.look_at = {500000, 4500100, 300};  // north
  c.up = {0, 0, 1};
  c.width = 101;  // odd: pixel 50 is the centre column
  c.height = 51;
  c.fov_degrees = 90;
  c.ortho_width = 200;
  return c;
}

double AngleDegrees(const Ray& r, const std::array<double, 3>& d) {
  const double dot = r.dir[0] * d[0] + r.dir[1] * d[1] + r.dir[2] * d[2];
  return std::acos(std::clamp(dot, -1.0, 1.0)) * 180 / std::numbers::pi;
}

TEST(Camera, PinholeCentreLooksAtTheTargetAndTheEdgesSpanTheFieldOfView) {
  const Camera cam = Camera::Make(Looking(Projection::kPinhole)).value();
  Ray centre, left, right, top;
  ASSERT_TRUE(cam.PixelRay(50, 25, centre));
  EXPECT_NEAR(AngleDegrees(centre, {0, 1, 0}), 0, 1e-12);
  EXPECT_EQ(centre.origin[0], 500000);
  EXPECT_DOUBLE_EQ(std::hypot(centre.dir[0], centre.dir[1], centre.dir[2]), 1);
  ASSERT_TRUE(cam.PixelRay(0, 25, left));
  ASSERT_TRUE(cam.PixelRay(100, 25, right));
  ASSERT_TRUE(cam.PixelRay(50, 0, top));
  EXPECT_LT(left.dir[0], 0);  // west on the left, looking north with +z up
  EXPECT_GT(right.dir[0], 0);
  EXPECT_GT(top.dir[2], 0);  // row 0 is the top
  // Pixel centres: the outermost columns are half a pixel inside the 90° field of view.
  const double half =
      std::atan(std::tan(45 * std::numbers::pi / 180) * 100.0 / 101) * 180 / std::numbers::pi;
  EXPECT_NEAR(AngleDegrees(right, {0, 1, 0}), half, 1e-9);
}

TEST(Camera, FisheyeIsEquidistantAndMissesOutsideItsCircle) {
  CameraSpec spec = Looking(Projection::kFisheye);
  spec.fov_degrees = 180;
  spec.height = 101;
  const Camera cam = Camera::Make(spec).value();
  Ray r;
  ASSERT_TRUE(cam.PixelRay(50, 50, r));
  EXPECT_NEAR(AngleDegrees(r, {0, 1, 0}), 0, 1e-12);
  // Angle from the view grows linearly with the distance from the centre: 90° at the rim.
  ASSERT_TRUE(cam.PixelRay(100, 50, r));
  EXPECT_NEAR(AngleDegrees(r, {0, 1, 0}), 90.0 * (100.5 / 101 * 2 - 1), 1e-9);
  ASSERT_TRUE(cam.PixelRay(75, 50, r));
  EXPECT_NEAR(AngleDegrees(r, {0, 1, 0}), 90.0 * (75.5 / 101 * 2 - 1), 1e-9);
  EXPECT_FALSE(cam.PixelRay(0, 0, r));  // a corner is outside the image circle
  spec.fov_degrees = 360;               // the rim looks straight back
  ASSERT_TRUE(Camera::Make(spec).value().PixelRay(100, 50, r));
  EXPECT_GT(AngleDegrees(r, {0, 1, 0}), 178);
}

// HasRay is PixelRay's answer for every pixel, with and without jitter, for each projection.
TEST(Camera, HasRayIsPixelRaysAnswer) {
  for (const Projection p :
       {Projection::kPinhole, Projection::kFisheye, Projection::kOrthographic}) {
    for (const bool jitter : {false, true}) {
      CameraSpec spec = Looking(p);
      spec.jitter = jitter;
      spec.jitter_seed = 77;
      const Camera cam = Camera::Make(spec).value();
      size_t with_ray = 0;
      for (uint32_t y = 0; y < cam.height(); ++y) {
        for (uint32_t x = 0; x < cam.width(); ++x) {
          Ray r;
          const bool made = cam.PixelRay(x, y, r);
          ASSERT_EQ(cam.HasRay(x, y), made) << x << ", " << y;
          with_ray += made;
        }
      }
      if (p == Projection::kFisheye) {
        EXPECT_LT(with_ray, cam.pixels());  // the corners are outside the image circle
        EXPECT_GT(with_ray, cam.pixels() / 4);
      } else {
        EXPECT_EQ(with_ray, cam.pixels());
      }
    }
  }
}

TEST(Camera, OrthographicRaysAreParallelFromARectangleAroundTheEye) {
  const Camera cam = Camera::Make(Looking(Projection::kOrthographic)).value();
  Ray a, b;
  ASSERT_TRUE(cam.PixelRay(0, 25, a));
  ASSERT_TRUE(cam.PixelRay(100, 25, b));
  for (int k = 0; k < 3; ++k) EXPECT_EQ(a.dir[k], b.dir[k]);
  EXPECT_NEAR(b.origin[0] - a.origin[0], 200.0 * 100 / 101, 1e-9);  // ortho_width across
  EXPECT_NEAR(a.origin[1], 4500000, 1e-9);                          // in the plane of the eye
}

TEST(Camera, JitterIsSeededAndStaysInsideItsPixel) {
  CameraSpec spec = Looking(Projection::kOrthographic);
  spec.jitter = true;
  spec.jitter_seed = 42;
  const Camera cam = Camera::Make(spec).value();
  const Camera again = Camera::Make(spec).value();
  spec.jitter_seed = 43;
  const Camera other = Camera::Make(spec).value();
  const double pixel = 200.0 / 101;
  int differ = 0;
  for (uint32_t x = 0; x < 101; x += 10) {
    Ray r, s, t;
    ASSERT_TRUE(cam.PixelRay(x, 7, r));
    ASSERT_TRUE(again.PixelRay(x, 7, s));
    ASSERT_TRUE(other.PixelRay(x, 7, t));
    EXPECT_EQ(r.origin[0], s.origin[0]);  // the same seed, the same point
    differ += r.origin[0] != t.origin[0];
    const double left = 500000 - 100 + x * pixel;
    EXPECT_GE(r.origin[0], left);
    EXPECT_LT(r.origin[0], left + pixel);
  }
  EXPECT_GT(differ, 5);
}

TEST(Camera, BadCamerasNameTheField) {
  auto why = [](void (*spoil)(CameraSpec&), Projection p = Projection::kPinhole) {
    CameraSpec c = Looking(p);
    spoil(c);
    absl::StatusOr<Camera> made = Camera::Make(c);
    EXPECT_EQ(made.status().code(), absl::StatusCode::kInvalidArgument);
    return std::string(made.status().message());
  };
  EXPECT_EQ(why([](CameraSpec& c) { c.height = 0; }),
            "camera: width x height = 101x0 has no pixels");
  EXPECT_EQ(why([](CameraSpec& c) { c.fov_degrees = 180; }),
            "camera: fov_degrees = 180 is not in (0, 180) for a pinhole camera");
  EXPECT_EQ(why([](CameraSpec& c) { c.fov_degrees = 360.5; }, Projection::kFisheye),
            "camera: fov_degrees = 360.5 is not in (0, 360] for a fisheye camera");
  EXPECT_TRUE(Camera::Make([] {
                CameraSpec c = Looking(Projection::kFisheye);
                c.fov_degrees = 360;
                return c;
              }())
                  .ok());
  EXPECT_EQ(why([](CameraSpec& c) { c.up = {0, 0, 0}; }), "camera: up is zero");
  EXPECT_EQ(why([](CameraSpec& c) {
              c.up = {0, -3, 0};
            }),
            "camera: up is parallel to the view direction (look_at - eye)");
  EXPECT_EQ(why([](CameraSpec& c) { c.look_at = c.eye; }),
            "camera: look_at equals eye: no view direction");
  EXPECT_EQ(why([](CameraSpec& c) { c.eye[2] = std::nan(""); }),
            "camera: eye has a coordinate that is not finite");
  EXPECT_EQ(why([](CameraSpec& c) { c.ortho_width = -1; }, Projection::kOrthographic),
            "camera: ortho_width = -1 is not a positive width for an orthographic camera");
}

}  // namespace
}  // namespace mortar
