// Building a ChunkScene: the chunk frame, the rebased f32 vertices, the degenerate-facet filter,
// the Embree geometry and scene, and the resident-bytes account.
#include "raycast/chunk_scene.h"

#include <cmath>
#include <limits>
#include <mutex>
#include <utility>

#include "absl/strings/str_cat.h"
#include "common/ray.h"
#include "common/status_macros.h"
#include "raycast/triangle.h"

namespace mortar::raycast {
namespace {

// Box sides grow by this many parts of the largest local coordinate: hundreds of f32 ulps
// (2^-23 each), far more than the f32 rounding of the vertices and of the rebased origin.
constexpr double kMarginPerLocalExtent = 0x1p-16;

// One triangle geometry over shared f32 vertices (3 floats each, one more readable after the
// last) and u32 index triples, committed and attached to `scene` as geometry `id`.
absl::Status AttachTriangles(const EmbreeDevice& device, RTCScene scene, unsigned id,
                             const float* vertices, size_t vertex_count, const uint32_t* indices,
                             size_t triangles, RTCBuildQuality quality, const std::string& what) {
  RTCGeometry geom = rtcNewGeometry(device.get(), RTC_GEOMETRY_TYPE_TRIANGLE);
  MORTAR_RETURN_IF_ERROR(device.CheckError(absl::StrCat(what, ": rtcNewGeometry")));
  rtcSetSharedGeometryBuffer(geom, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3, vertices, 0,
                             3 * sizeof(float), vertex_count);
  rtcSetSharedGeometryBuffer(geom, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3, indices, 0,
                             3 * sizeof(uint32_t), triangles);
  rtcSetGeometryBuildQuality(geom, quality);
  rtcCommitGeometry(geom);
  rtcAttachGeometryByID(scene, geom, id);
  rtcReleaseGeometry(geom);
  return device.CheckError(what);
}

}  // namespace

std::array<double, 3> FrameOrigin(const Box& b) {
  std::array<double, 3> origin{};
  double extent = 0;
  for (int a = 0; a < 3; ++a) extent = std::max(extent, b[a + 3] - b[a]);
  for (int a = 0; a < 3; ++a) {
    const double centre = 0.5 * (b[a] + b[a + 3]);
    if (extent > 0 && std::isfinite(extent)) {
      const int e = std::ilogb(extent) - 8;
      origin[a] = std::ldexp(std::round(std::ldexp(centre, -e)), e);
    } else {
      origin[a] = centre;
    }
  }
  return origin;
}

std::array<double, 3> SceneFrameOrigin(const Box& box, SceneFrame frame) {
  return frame == SceneFrame::kChunk ? FrameOrigin(box) : std::array<double, 3>{0, 0, 0};
}

double FrameReach(const Box& box, SceneFrame frame) {
  const std::array<double, 3> origin = SceneFrameOrigin(box, frame);
  double reach = 0;
  for (int a = 0; a < 3; ++a) {
    reach = std::max({reach, std::abs(box[a] - origin[a]), std::abs(box[a + 3] - origin[a])});
  }
  return reach;
}

RTCBuildQuality ToRtc(BuildQuality q) {
  switch (q) {
    case BuildQuality::kLow:
      return RTC_BUILD_QUALITY_LOW;
    case BuildQuality::kHigh:
      return RTC_BUILD_QUALITY_HIGH;
    case BuildQuality::kMedium:
      break;
  }
  return RTC_BUILD_QUALITY_MEDIUM;
}

ChunkScene::ChunkScene(std::shared_ptr<EmbreeDevice> device, const partition::SceneChunk& chunk,
                       const ChunkSceneOptions& options, std::vector<HaloFacet> halo)
    : device_(std::move(device)), chunk_(chunk), options_(options) {
  if (options_.seam_test) halo_ = std::move(halo);
}

ChunkScene::~ChunkScene() {
  if (scene_ != nullptr) rtcReleaseScene(scene_);
}

absl::StatusOr<std::unique_ptr<ChunkScene>> ChunkScene::Create(std::shared_ptr<EmbreeDevice> device,
                                                               const partition::SceneChunk& chunk,
                                                               const ChunkSceneOptions& options,
                                                               std::vector<HaloFacet> halo) {
  if (device == nullptr) return absl::InvalidArgumentError("ChunkScene::Create: no device");
  std::unique_ptr<ChunkScene> scene(
      new ChunkScene(std::move(device), chunk, options, std::move(halo)));
  MORTAR_RETURN_IF_ERROR(scene->Build());
  return scene;
}

absl::Status ChunkScene::Build() {
  const std::string where =
      absl::StrCat("chunk ", chunk_.header, " (", chunk_.header_bits, " bits)");
  const uint64_t nv = chunk_.vertex_count(), nf = chunk_.facet_count();
  if (chunk_.xyz.size() != 3 * nv || chunk_.facets.size() != 3 * nf) {
    return absl::InvalidArgumentError(absl::StrCat(where, ": ", chunk_.xyz.size(),
                                                   " coordinates and ", chunk_.facets.size(),
                                                   " indices for ", nf, " facets"));
  }
  if (nv >= std::numeric_limits<uint32_t>::max() ||
      nf + halo_.size() >= std::numeric_limits<uint32_t>::max()) {
    return absl::InvalidArgumentError(absl::StrCat(where, ": too large for one Embree geometry"));
  }
  for (size_t h = 0; h < halo_.size(); ++h) {
    for (double c : halo_[h].xyz) {
      if (!std::isfinite(c)) {
        return absl::InvalidArgumentError(absl::StrCat(where, ": halo facet ", halo_[h].id,
                                                       " has a vertex that is not finite"));
      }
    }
  }
  // The box is recomputed from the vertices rather than trusted: rays are clipped to it, and a
  // box smaller than the geometry would lose hits silently.
  const double* xyz = chunk_.xyz.data();
  bounds_ = {kInfinity, kInfinity, kInfinity, -kInfinity, -kInfinity, -kInfinity};
  for (uint64_t i = 0; i < 3 * nv; ++i) {
    if (!std::isfinite(xyz[i])) {
      return absl::InvalidArgumentError(
          absl::StrCat(where, ": local vertex ", i / 3, " is not finite"));
    }
    bounds_[i % 3] = std::min(bounds_[i % 3], xyz[i]);
    bounds_[3 + i % 3] = std::max(bounds_[3 + i % 3], xyz[i]);
  }
  if (nv == 0) bounds_ = {0, 0, 0, 0, 0, 0};
  origin_ = SceneFrameOrigin(bounds_, options_.frame);
  reach_ = FrameReach(bounds_, options_.frame);
  margin_ = reach_ * kMarginPerLocalExtent + std::numeric_limits<double>::min();
  for (int a = 0; a < 3; ++a) {
    widened_[a] = bounds_[a] - margin_;
    widened_[a + 3] = bounds_[a + 3] + margin_;
  }

  // Rebase in f64, then round once to f32; the extra float lets Embree load the last vertex
  // with one 16-byte SSE load.
  vertices_.assign(3 * nv + 1, 0.0f);
  for (uint64_t i = 0; i < 3 * nv; ++i) {
    vertices_[i] = static_cast<float>(xyz[i] - origin_[i % 3]);
  }

  const uint32_t* f = chunk_.facets.data();
  for (uint64_t i = 0; i < nf; ++i) {
    for (int k = 0; k < 3; ++k) {
      if (f[3 * i + k] >= nv) {
        return absl::InvalidArgumentError(absl::StrCat(
            where, ": local facet ", i, " (global id ", chunk_.global_ids[i], ") index ", k, " = ",
            f[3 * i + k], " is not below the vertex count ", nv));
      }
    }
    if (IsDegenerateFacet(xyz + 3 * f[3 * i], xyz + 3 * f[3 * i + 1], xyz + 3 * f[3 * i + 2])) {
      ++degenerate_count_;
    }
  }
  // Embree skips exactly degenerate f32 triangles, but f64-degenerate facets need not stay
  // degenerate once rounded to f32, so they are left out of the index buffer altogether.
  const uint32_t* index_data = f;
  uint64_t prims = nf;
  if (degenerate_count_ > 0) {
    prims = nf - degenerate_count_;
    indices_.reserve(3 * prims);
    prim_to_local_.reserve(prims);
    for (uint64_t i = 0; i < nf; ++i) {
      if (IsDegenerateFacet(xyz + 3 * f[3 * i], xyz + 3 * f[3 * i + 1], xyz + 3 * f[3 * i + 2])) {
        continue;
      }
      indices_.insert(indices_.end(), f + 3 * i, f + 3 * i + 3);
      prim_to_local_.push_back(static_cast<uint32_t>(i));
    }
    index_data = indices_.data();
  }
  prim_count_ = prims;

  // The device's monitor delta is this scene's only while no other build runs on the device.
  std::lock_guard<std::mutex> lock(device_->build_mutex());
  const int64_t before = device_->bytes_in_use();
  RTCDevice dev = device_->get();
  // A code left pending by an earlier, unchecked call on this thread is not this build's error.
  (void)rtcGetDeviceError(dev);
  scene_ = rtcNewScene(dev);
  MORTAR_RETURN_IF_ERROR(device_->CheckError(absl::StrCat(where, ": rtcNewScene")));
  if (prims > 0) {
    MORTAR_RETURN_IF_ERROR(AttachTriangles(*device_, scene_, 0, vertices_.data(), nv, index_data,
                                           prims, ToRtc(options_.quality),
                                           absl::StrCat(where, ": geometry")));
    if (!halo_.empty()) MORTAR_RETURN_IF_ERROR(AttachHalo(where));
  }
  int flags = RTC_SCENE_FLAG_NONE;
  if (options_.robust) flags |= RTC_SCENE_FLAG_ROBUST;
  if (options_.compact) flags |= RTC_SCENE_FLAG_COMPACT;
  rtcSetSceneFlags(scene_, static_cast<RTCSceneFlags>(flags));
  rtcSetSceneBuildQuality(scene_, ToRtc(options_.quality));
  rtcCommitScene(scene_);
  MORTAR_RETURN_IF_ERROR(device_->CheckError(absl::StrCat(where, ": rtcCommitScene")));

  resident_.embree = static_cast<uint64_t>(std::max<int64_t>(0, device_->bytes_in_use() - before));
  resident_.vertices_f32 = vertices_.capacity() * sizeof(float);
  resident_.indices = indices_.capacity() * sizeof(uint32_t);
  resident_.facet_map = prim_to_local_.capacity() * sizeof(uint32_t);
  resident_.chunk = chunk_.xyz.size() * sizeof(double) + chunk_.facets.size() * sizeof(uint32_t) +
                    chunk_.global_ids.size() * sizeof(uint64_t);
  resident_.seams = halo_.capacity() * sizeof(HaloFacet) +
                    halo_vertices_.capacity() * sizeof(float) +
                    halo_indices_.capacity() * sizeof(uint32_t);
  if (options_.seam_test) MORTAR_RETURN_IF_ERROR(BuildSlivers());
  return absl::OkStatus();
}

absl::Status ChunkScene::AttachHalo(const std::string& where) {
  // The halo's vertices rounded in this chunk's frame, like its own: a seam vertex comes out as
  // the same f32 point in both of the facets that share it.
  halo_vertices_.assign(9 * halo_.size() + 1, 0.0f);
  halo_indices_.resize(3 * halo_.size());
  for (size_t i = 0; i < 9 * halo_.size(); ++i) {
    halo_vertices_[i] = static_cast<float>(halo_[i / 9].xyz[i % 9] - origin_[i % 3]);
  }
  for (size_t i = 0; i < halo_indices_.size(); ++i) halo_indices_[i] = static_cast<uint32_t>(i);
  return AttachTriangles(*device_, scene_, kHaloGeometry, halo_vertices_.data(), 3 * halo_.size(),
                         halo_indices_.data(), halo_.size(), ToRtc(options_.quality),
                         absl::StrCat(where, ": halo geometry"));
}

double ChunkScene::BytesPerFacet() const {
  const uint64_t nf = facet_count();
  return nf == 0 ? 0.0 : static_cast<double>(resident_.total()) / static_cast<double>(nf);
}

}  // namespace mortar::raycast
