// Building and tracing a RankScene: the union box and rank frame, one translated instance per
// chunk scene, and a single-ray trace whose hits each chunk scene finishes in f64.
#include "raycast/rank_scene.h"

#include <algorithm>
#include <cfloat>
#include <cmath>
#include <limits>
#include <mutex>
#include <utility>

#include "absl/strings/str_cat.h"
#include "common/status_macros.h"

namespace mortar::raycast {
namespace {

constexpr float kFloatInf = std::numeric_limits<float>::infinity();
// As ChunkScene's margin, but of the rank frame: hundreds of f32 ulps of its largest coordinate.
constexpr double kMarginPerRankExtent = 0x1p-16;
// Hits are finished in blocks so that the f64 facet data of a block is prefetched at once.
constexpr size_t kFinishBlock = 64;

}  // namespace

struct RankScene::PendingHit {
  size_t ray;
  double t;  // world t from Embree's f32 t
  uint32_t instance;
  uint32_t local;
  float u, v;
};

RankScene::RankScene(std::shared_ptr<EmbreeDevice> device, std::vector<const ChunkScene*> chunks,
                     const RankSceneOptions& options)
    : device_(std::move(device)), chunks_(std::move(chunks)), options_(options) {}

RankScene::~RankScene() {
  if (scene_ != nullptr) rtcReleaseScene(scene_);
}

absl::StatusOr<std::unique_ptr<RankScene>> RankScene::Create(
    std::shared_ptr<EmbreeDevice> device, std::vector<const ChunkScene*> resident,
    const RankSceneOptions& options) {
  if (device == nullptr) return absl::InvalidArgumentError("RankScene::Create: no device");
  std::vector<const ChunkScene*> chunks;
  for (size_t i = 0; i < resident.size(); ++i) {
    const ChunkScene* scene = resident[i];
    if (scene == nullptr || scene->prim_count() == 0) continue;
    if (scene->device().get() != device.get()) {
      return absl::InvalidArgumentError(
          absl::StrCat("RankScene::Create: chunk scene ", i, " is on another Embree device"));
    }
    if (chunks.size() >= RTC_INVALID_GEOMETRY_ID) {
      return absl::InvalidArgumentError("RankScene::Create: too many chunk scenes");
    }
    chunks.push_back(scene);
  }
  std::unique_ptr<RankScene> scene(new RankScene(std::move(device), std::move(chunks), options));
  MORTAR_RETURN_IF_ERROR(scene->Build());
  return scene;
}

absl::Status RankScene::Build() {
  bounds_ = {kInfinity, kInfinity, kInfinity, -kInfinity, -kInfinity, -kInfinity};
  double chunk_margin = 0;
  for (const ChunkScene* chunk : chunks_) {
    for (int a = 0; a < 3; ++a) {
      bounds_[a] = std::min(bounds_[a], chunk->bounds()[a]);
      bounds_[a + 3] = std::max(bounds_[a + 3], chunk->bounds()[a + 3]);
    }
    chunk_margin = std::max(chunk_margin, chunk->margin());
  }
  if (chunks_.empty()) bounds_ = {0, 0, 0, 0, 0, 0};
  const Box frame = options_.frame_box.value_or(bounds_);
  origin_ = FrameOrigin(frame);
  double reach = 0;
  for (int a = 0; a < 3; ++a) {
    reach = std::max({reach, std::abs(frame[a] - origin_[a]), std::abs(frame[a + 3] - origin_[a])});
  }
  const double frame_margin = reach * kMarginPerRankExtent + std::numeric_limits<double>::min();
  margin_ = std::max(chunk_margin, frame_margin);
  for (int a = 0; a < 3; ++a) {
    widened_[a] = bounds_[a] - margin_;
    widened_[a + 3] = bounds_[a + 3] + margin_;
    frame_widened_[a] = frame[a] - frame_margin;
    frame_widened_[a + 3] = frame[a + 3] + frame_margin;
  }
  // A traced origin lies in the widened frame box, below R = reach + frame_margin from the rank
  // origin, and each instance-frame origin derived from it below 2R when the chunk lies in the
  // frame; on the grid g = 2^(ilogb(2R) - 23) f32 holds all of them exactly, so Embree's
  // org - translation is exact and every chunk sees the ray from the same world point.
  grid_ = std::ldexp(1.0, std::ilogb(2 * (reach + frame_margin)) - 23);
  snap_ = 0x1.8p52 * grid_;

  // The device's monitor delta is the top level's only while no other build runs on the device.
  std::lock_guard<std::mutex> lock(device_->build_mutex());
  const int64_t before = device_->bytes_in_use();
  RTCDevice dev = device_->get();
  (void)rtcGetDeviceError(dev);  // a code left by an earlier unchecked call is not ours
  scene_ = rtcNewScene(dev);
  MORTAR_RETURN_IF_ERROR(device_->CheckError("RankScene: rtcNewScene"));
  for (size_t i = 0; i < chunks_.size(); ++i) {
    const ChunkScene& chunk = *chunks_[i];
    RTCGeometry geom = rtcNewGeometry(dev, RTC_GEOMETRY_TYPE_INSTANCE);
    MORTAR_RETURN_IF_ERROR(device_->CheckError(absl::StrCat("RankScene: instance ", i)));
    rtcSetGeometryInstancedScene(geom, chunk.rtc_scene());
    // Column-major 3x4: identity, then the translation from the chunk frame to the rank frame.
    float xfm[12] = {1, 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0};
    for (int a = 0; a < 3; ++a) {
      const double shift = chunk.frame_origin()[a] - origin_[a];
      xfm[9 + a] = static_cast<float>(shift);
      if (static_cast<double>(xfm[9 + a]) != shift || std::fmod(shift, grid_) != 0) ++inexact_;
    }
    rtcSetGeometryTransform(geom, 0, RTC_FORMAT_FLOAT3X4_COLUMN_MAJOR, xfm);
    rtcCommitGeometry(geom);
    rtcAttachGeometryByID(scene_, geom, static_cast<unsigned>(i));
    rtcReleaseGeometry(geom);
    MORTAR_RETURN_IF_ERROR(device_->CheckError(absl::StrCat("RankScene: instance ", i, " commit")));
  }
  int flags = RTC_SCENE_FLAG_NONE;
  if (options_.robust) flags |= RTC_SCENE_FLAG_ROBUST;
  if (options_.compact) flags |= RTC_SCENE_FLAG_COMPACT;
  rtcSetSceneFlags(scene_, static_cast<RTCSceneFlags>(flags));
  rtcSetSceneBuildQuality(scene_, ToRtc(options_.quality));
  rtcCommitScene(scene_);
  MORTAR_RETURN_IF_ERROR(device_->CheckError("RankScene: rtcCommitScene"));
  embree_bytes_ = static_cast<uint64_t>(std::max<int64_t>(0, device_->bytes_in_use() - before));
  return absl::OkStatus();
}

bool RankScene::Prepare(const Ray& ray, const TWindow* window, FrameRay& p) const {
  const double d[3] = {ray.dir[0], ray.dir[1], ray.dir[2]};
  double lo = ray.tnear, hi = ray.tfar;
  if (window != nullptr) {
    const double margin_t = margin_ / std::sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
    lo = std::max(lo, window->tnear - margin_t);
    hi = std::min(hi, window->tfar + margin_t);
  }
  const SlabRay slab(ray.origin, d);
  const std::optional<TWindow> clip = slab.Clip(widened_.data(), lo, hi);
  if (!clip) return false;
  // Where the ray starts depends on the ray and the frame alone, never on the window.
  const std::optional<TWindow> frame = slab.Clip(frame_widened_.data(), ray.tnear, ray.tfar);
  const double s = frame ? frame->tnear : clip->tnear;
  const float big = std::max({std::abs(ray.dir[0]), std::abs(ray.dir[1]), std::abs(ray.dir[2])});
  const int k = FloatExponent(big);
  const double down = Pow2(-k), up = Pow2(k);
  for (int a = 0; a < 3; ++a) {
    const double o = (ray.origin[a] - origin_[a]) + s * d[a];
    p.org[a] = static_cast<float>((o + snap_) - snap_);
    p.dir[a] = static_cast<float>(d[a] * down);
  }
  // Rounded down, so that the soft lower bound only ever grows the window.
  const double near = std::max(0.0, (clip->tnear - s) * up);
  p.tnear = static_cast<float>(near);
  if (static_cast<double>(p.tnear) > near) p.tnear = std::nextafter(p.tnear, 0.0f);
  const double span = (clip->tfar - s) * up;
  p.tfar = span > FLT_MAX ? kFloatInf : static_cast<float>(span);
  p.shift = s;
  p.t_scale = down;
  return p.tnear <= p.tfar;
}

void RankScene::FinishHits(const Ray* rays, const PendingHit* pending, size_t count,
                           Hit* hits) const {
  for (size_t i = 0; i < count; ++i) chunks_[pending[i].instance]->PrefetchFacet(pending[i].local);
  for (size_t i = 0; i < count; ++i) {
    chunks_[pending[i].instance]->PrefetchVertices(pending[i].local);
  }
  for (size_t i = 0; i < count; ++i) {
    const PendingHit& h = pending[i];
    chunks_[h.instance]->FinishHit(rays[h.ray], h.t, h.local, h.u, h.v, hits[h.ray]);
  }
}

absl::Status RankScene::Trace(const Ray* rays, const TWindow* windows, size_t n, Hit* hits,
                              uint8_t* occluded) const {
  if (n == 0) return absl::OkStatus();
  if (rays == nullptr || (hits == nullptr && occluded == nullptr)) {
    return absl::InvalidArgumentError("RankScene: null ray or result array");
  }
  MORTAR_RETURN_IF_ERROR(ValidateRays({rays, n}));
  if (windows != nullptr) {
    for (size_t i = 0; i < n; ++i) {
      if (std::isnan(windows[i].tnear) || std::isnan(windows[i].tfar)) {
        return absl::InvalidArgumentError(absl::StrCat("ray ", i, ": window bound is NaN"));
      }
    }
  }
  RTCIntersectContext context;
  rtcInitIntersectContext(&context);
  PendingHit pending[kFinishBlock];
  size_t count = 0;
  for (size_t i = 0; i < n; ++i) {
    if (hits) SetMiss(hits[i]);
    if (occluded) occluded[i] = 0;
    FrameRay p;
    if (chunks_.empty() || !Prepare(rays[i], windows ? windows + i : nullptr, p)) continue;
    RTCRayHit rh;
    RTCRay& r = rh.ray;
    r.org_x = p.org[0];
    r.org_y = p.org[1];
    r.org_z = p.org[2];
    r.dir_x = p.dir[0];
    r.dir_y = p.dir[1];
    r.dir_z = p.dir[2];
    r.tnear = p.tnear;
    r.tfar = p.tfar;
    r.time = 0;
    r.mask = 0xFFFFFFFFu;
    r.id = 0;
    r.flags = 0;
    if (occluded) {
      rtcOccluded1(scene_, &context, &r);
      occluded[i] = r.tfar == -kFloatInf ? 1 : 0;
      continue;
    }
    rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
    rh.hit.instID[0] = RTC_INVALID_GEOMETRY_ID;
    rtcIntersect1(scene_, &context, &rh);
    if (rh.hit.geomID == RTC_INVALID_GEOMETRY_ID) continue;
    const unsigned instance = rh.hit.instID[0];
    pending[count++] = {i, p.shift + static_cast<double>(r.tfar) * p.t_scale, instance,
                        chunks_[instance]->LocalFacet(rh.hit.geomID, rh.hit.primID), rh.hit.u,
                        rh.hit.v};
    if (count == kFinishBlock) {
      FinishHits(rays, pending, count, hits);
      count = 0;
    }
  }
  if (hits) FinishHits(rays, pending, count, hits);
  return absl::OkStatus();
}

absl::Status RankScene::Intersect(const Ray* rays, size_t n, Hit* hits) const {
  return Trace(rays, nullptr, n, hits, nullptr);
}

absl::Status RankScene::Occluded(const Ray* rays, size_t n, uint8_t* occluded) const {
  return Trace(rays, nullptr, n, nullptr, occluded);
}

absl::Status RankScene::IntersectWindows(const Ray* rays, const TWindow* windows, size_t n,
                                         Hit* hits) const {
  if (n > 0 && windows == nullptr) return absl::InvalidArgumentError("RankScene: null windows");
  return Trace(rays, windows, n, hits, nullptr);
}

absl::Status RankScene::OccludedWindows(const Ray* rays, const TWindow* windows, size_t n,
                                        uint8_t* occluded) const {
  if (n > 0 && windows == nullptr) return absl::InvalidArgumentError("RankScene: null windows");
  return Trace(rays, windows, n, nullptr, occluded);
}

}  // namespace mortar::raycast
