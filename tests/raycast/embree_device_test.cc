#include "raycast/embree_device.h"

#include <gtest/gtest.h>

#include <vector>

namespace mortar::raycast {
namespace {

std::shared_ptr<EmbreeDevice> NewDevice(const DeviceOptions& options = {}) {
  auto device = EmbreeDevice::Create(options);
  EXPECT_TRUE(device.ok()) << device.status();
  return device.ok() ? *device : nullptr;
}

// A committed scene of `n` triangles in a strip, built through the raw Embree API.
RTCScene StripScene(RTCDevice device, unsigned n) {
  RTCScene scene = rtcNewScene(device);
  RTCGeometry geom = rtcNewGeometry(device, RTC_GEOMETRY_TYPE_TRIANGLE);
  auto* v = static_cast<float*>(
      rtcSetNewGeometryBuffer(geom, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3, 12, 2 * (n + 1)));
  auto* idx = static_cast<unsigned*>(
      rtcSetNewGeometryBuffer(geom, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3, 12, n));
  if (v != nullptr && idx != nullptr) {
    for (unsigned i = 0; i <= n; ++i) {
      for (unsigned k = 0; k < 2; ++k) {
        v[3 * (2 * i + k)] = static_cast<float>(i);
        v[3 * (2 * i + k) + 1] = static_cast<float>(k);
        v[3 * (2 * i + k) + 2] = 0;
      }
    }
    for (unsigned t = 0; t < n; ++t) {
      const unsigned base = 2 * (t / 2);
      idx[3 * t] = base + (t % 2);
      idx[3 * t + 1] = base + 2;
      idx[3 * t + 2] = base + 1 + (t % 2) * 2;
    }
  }
  rtcCommitGeometry(geom);
  rtcAttachGeometry(scene, geom);
  rtcReleaseGeometry(geom);
  rtcCommitScene(scene);
  return scene;
}

TEST(EmbreeDevice, CreatesWithConfigAndRejectsABadOne) {
  DeviceOptions one_thread;
  one_thread.config = "threads=1";
  EXPECT_NE(NewDevice(one_thread), nullptr);
  DeviceOptions odd;
  odd.config = "frobnicate=3";
  auto bad = EmbreeDevice::Create(odd);
  // Embree ignores unknown keys in some versions; when it refuses, the status says so.
  if (!bad.ok()) {
    EXPECT_NE(bad.status().message().find("rtcNewDevice"), absl::string_view::npos);
  }
}

TEST(EmbreeDevice, ErrorCallbackRecordsAndCheckErrorReportsIt) {
  auto device = NewDevice();
  ASSERT_NE(device, nullptr);
  EXPECT_TRUE(device->CheckError("nothing yet").ok());
  EXPECT_EQ(device->last_error_code(), RTC_ERROR_NONE);
  // An invalid geometry type is an error on this device (Embree 3.13.5 calls it UNKNOWN).
  RTCGeometry geom = rtcNewGeometry(device->get(), static_cast<RTCGeometryType>(777));
  EXPECT_EQ(geom, nullptr);
  EXPECT_NE(device->last_error_code(), RTC_ERROR_NONE);
  EXPECT_EQ(device->last_error_message(), "invalid geometry type");
  const absl::Status st = device->CheckError("rtcNewGeometry(777)");
  EXPECT_FALSE(st.ok());
  EXPECT_NE(st.message().find(RtcErrorName(device->last_error_code())), absl::string_view::npos)
      << st;
  EXPECT_NE(st.message().find("rtcNewGeometry(777): invalid geometry type"),
            absl::string_view::npos)
      << st;
  // A misaligned shared buffer is an invalid operation.
  RTCGeometry tri = rtcNewGeometry(device->get(), RTC_GEOMETRY_TYPE_TRIANGLE);
  alignas(16) float verts[16] = {};
  rtcSetSharedGeometryBuffer(tri, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3,
                             reinterpret_cast<char*>(verts) + 1, 0, 12, 3);
  EXPECT_EQ(device->CheckError("misaligned").code(), absl::StatusCode::kFailedPrecondition);
  rtcReleaseGeometry(tri);
  // rtcGetDeviceError clears the code, so the next check passes.
  EXPECT_TRUE(device->CheckError("after").ok());
}

TEST(EmbreeDevice, MemoryMonitorCountsABuildAndItsRelease) {
  auto device = NewDevice();
  ASSERT_NE(device, nullptr);
  const int64_t before = device->bytes_in_use();
  RTCScene scene = StripScene(device->get(), 20000);
  ASSERT_TRUE(device->CheckError("strip").ok());
  const int64_t built = device->bytes_in_use() - before;
  // At least the vertex and index buffers Embree allocated, plus a BVH.
  EXPECT_GT(built, int64_t{20000} * 12 + 20002 * 12);
  EXPECT_GE(device->peak_bytes(), device->bytes_in_use());
  rtcReleaseScene(scene);
  EXPECT_EQ(device->bytes_in_use(), before);
}

TEST(EmbreeDevice, MemoryLimitFailsTheBuildWithResourceExhausted) {
  DeviceOptions options;
  options.memory_limit_bytes = 64 << 10;
  auto device = NewDevice(options);
  ASSERT_NE(device, nullptr);
  RTCScene scene = StripScene(device->get(), 200000);
  const absl::Status st = device->CheckError("strip over the limit");
  EXPECT_EQ(st.code(), absl::StatusCode::kResourceExhausted) << st;
  EXPECT_LE(device->bytes_in_use(), 64 << 10);
  if (scene != nullptr) rtcReleaseScene(scene);
}

// Embree never reports an exactly degenerate f32 triangle: a repeated vertex or three collinear
// vertices. (ChunkScene leaves f64-degenerate facets out as well, since rounding to f32 can
// undo a degeneracy.)
TEST(EmbreeDevice, EmbreeIgnoresDegenerateTriangles) {
  auto device = NewDevice();
  ASSERT_NE(device, nullptr);
  RTCScene scene = rtcNewScene(device->get());
  RTCGeometry geom = rtcNewGeometry(device->get(), RTC_GEOMETRY_TYPE_TRIANGLE);
  const float verts[] = {0, 0, 0, 1, 1, 0, 2, 2, 0, 0, 2, 0, 0};  // last float: load padding
  const unsigned idx[] = {0, 1, 2, 3, 3, 0, 1, 1, 1};
  rtcSetSharedGeometryBuffer(geom, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3, verts, 0, 12, 4);
  rtcSetSharedGeometryBuffer(geom, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3, idx, 0, 12, 3);
  rtcCommitGeometry(geom);
  rtcAttachGeometry(scene, geom);
  rtcReleaseGeometry(geom);
  rtcCommitScene(scene);
  ASSERT_TRUE(device->CheckError("degenerate scene").ok());
  RTCIntersectContext context;
  rtcInitIntersectContext(&context);
  const float targets[][3] = {{1, 1, 0}, {0.5f, 0.5f, 0}, {0, 1, 0}, {1, 1, 0}};
  for (const auto& p : targets) {
    for (float slant : {0.0f, 0.3f}) {
      RTCRayHit rh{};
      rh.ray.org_x = p[0] - slant;
      rh.ray.org_y = p[1];
      rh.ray.org_z = 1;
      rh.ray.dir_x = slant;
      rh.ray.dir_z = -1;
      rh.ray.tfar = 10;
      rh.ray.mask = ~0u;
      rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
      rtcIntersect1(scene, &context, &rh);
      EXPECT_EQ(rh.hit.geomID, RTC_INVALID_GEOMETRY_ID) << p[0] << "," << p[1];
    }
  }
  rtcReleaseScene(scene);
}

}  // namespace
}  // namespace mortar::raycast
