// Watertight chunk seams (ChunkSceneOptions::seam_test).
//
// Embree's robust mode is watertight within one scene for one f32 ray (measured: no leak of
// 50 000 rays aimed exactly at shared edges and vertices of a whole 1M-facet terrain), but two
// chunks hold the two facets of a seam edge in different f32 frames and each traces its own f32
// copy of the ray, started at its own clipped entry: rays aimed at seam edges miss both (measured:
// 0.8 % of them on a gridded terrain). So the facets around the seams of every chunk are also kept
// in a second robust scene whose frame (seam_frame) all chunks share, and every ray is traced
// through it from its own unmoved origin: the same f32 ray meets the same f32 edge in both chunks,
// as in one scene. Slivers thinner than a few f32 ulps of the chunk's frame may fold over when
// rounded and are tested in f64 instead (the reference's watertight test on the f64 ray).
#include <algorithm>
#include <cmath>
#include <limits>
#include <string>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "partition/status_macros.h"
#include "raycast/chunk_scene.h"
#include "raycast/triangle.h"

namespace mortar::raycast {
namespace {

constexpr double kSliverUlps = 4;

// True when the facet's smallest altitude (twice its area over its longest edge) is below `h`.
bool IsThin(const double* a, const double* b, const double* c, double h) {
  double n[3], e[3];
  FacetNormal(a, b, c, n);
  double longest = 0;
  const double* v[3] = {a, b, c};
  for (int k = 0; k < 3; ++k) {
    Sub3(v[(k + 1) % 3], v[k], e);
    longest = std::max(longest, Dot3(e, e));
  }
  return std::sqrt(Dot3(n, n)) < h * std::sqrt(longest);
}

}  // namespace

absl::Status ChunkScene::BuildSeams() {
  const uint64_t nf = chunk_.facet_count();
  const uint32_t* f = chunk_.facets.data();
  const double* xyz = chunk_.xyz.data();
  // Each undirected edge as (low << 32 | high), sorted, so that runs give its use count.
  std::vector<uint64_t> edges;
  edges.reserve(3 * nf);
  std::vector<uint32_t> uses(chunk_.xyz.size() / 3, 0);
  auto key = [](uint32_t a, uint32_t b) {
    return (static_cast<uint64_t>(std::min(a, b)) << 32) | std::max(a, b);
  };
  // Degenerate facets are never traced, so they neither share nor end an edge.
  std::vector<uint8_t> degenerate(nf, 0);
  for (uint64_t i = 0; i < nf; ++i) {
    const uint32_t* v = f + 3 * i;
    degenerate[i] = IsDegenerateFacet(xyz + 3 * v[0], xyz + 3 * v[1], xyz + 3 * v[2]) ? 1 : 0;
    if (degenerate[i]) continue;
    for (int k = 0; k < 3; ++k) {
      edges.push_back(key(v[k], v[(k + 1) % 3]));
      ++uses[v[k]];
    }
  }
  std::sort(edges.begin(), edges.end());
  auto once = [&](uint64_t e) {
    const auto [lo, hi] = std::equal_range(edges.begin(), edges.end(), e);
    return hi - lo == 1;
  };
  // Seam vertices: the ends of the unshared edges of facets that share a vertex with another
  // facet of the chunk. The chunk's surface ends there and a facet of another chunk (or nothing,
  // at the mesh's own rim) goes on; a lone leaf triangle, whose vertices are its own, is not a
  // seam (nor, undetectably, a lone terrain facet whose every neighbour is in other chunks).
  std::vector<uint8_t> seam_vertex(uses.size(), 0);
  for (uint64_t i = 0; i < nf; ++i) {
    const uint32_t* v = f + 3 * i;
    if (degenerate[i] || (uses[v[0]] == 1 && uses[v[1]] == 1 && uses[v[2]] == 1)) continue;
    for (int k = 0; k < 3; ++k) {
      const uint32_t a = v[k], b = v[(k + 1) % 3];
      if (once(key(a, b))) seam_vertex[a] = seam_vertex[b] = 1;
    }
  }
  // Seam facets: every facet touching a seam vertex, so that a ray through a vertex on the seam
  // meets the whole fan of facets around it, however the fan is split between chunks.
  const double thin = kSliverUlps * std::ldexp(reach_, -23);
  std::vector<uint64_t> slivers, sliver_ids;
  std::vector<uint32_t> seam;
  for (uint64_t i = 0; i < nf; ++i) {
    const uint32_t* v = f + 3 * i;
    if (degenerate[i]) continue;
    if (IsThin(xyz + 3 * v[0], xyz + 3 * v[1], xyz + 3 * v[2], thin)) {
      slivers.insert(slivers.end(), {v[0], v[1], v[2]});
      sliver_ids.push_back(i);
    } else if (seam_vertex[v[0]] || seam_vertex[v[1]] || seam_vertex[v[2]]) {
      seam.push_back(static_cast<uint32_t>(i));
    }
  }
  seam_facets_ = seam.size() + sliver_ids.size();
  if (!sliver_ids.empty()) {
    auto built = ReferenceTracer::Build(chunk_.xyz, slivers, sliver_ids);
    if (!built.ok()) {
      return absl::Status(built.status().code(), absl::StrCat("chunk ", chunk_.header,
                                                              " slivers: ", built.status().message()));
    }
    slivers_ = std::make_unique<ReferenceTracer>(std::move(*built));
    resident_.seams += slivers_->bytes();
  }
  if (seam.empty()) return absl::OkStatus();

  // The seam scene: its facets' vertices once each, rounded to f32 in the shared frame.
  seam_origin_ = options_.seam_frame.value_or(origin_);
  std::vector<uint32_t> remap(uses.size(), UINT32_MAX);
  for (uint32_t i : seam) {
    for (int k = 0; k < 3; ++k) {
      const uint32_t v = f[3 * i + k];
      if (remap[v] == UINT32_MAX) {
        remap[v] = static_cast<uint32_t>(seam_vertices_.size() / 3);
        for (int a = 0; a < 3; ++a) {
          seam_vertices_.push_back(static_cast<float>(xyz[3 * v + a] - seam_origin_[a]));
        }
      }
      seam_indices_.push_back(remap[v]);
    }
  }
  seam_vertices_.push_back(0.0f);  // Embree's 16-byte loads of the last vertex
  seam_to_local_ = std::move(seam);
  const std::string where = absl::StrCat("chunk ", chunk_.header, " seams");
  const int64_t before = device_->bytes_in_use();
  RTCDevice dev = device_->get();
  seam_scene_ = rtcNewScene(dev);
  RTCGeometry geom = rtcNewGeometry(dev, RTC_GEOMETRY_TYPE_TRIANGLE);
  rtcSetSharedGeometryBuffer(geom, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3,
                             seam_vertices_.data(), 0, 3 * sizeof(float),
                             seam_vertices_.size() / 3);
  rtcSetSharedGeometryBuffer(geom, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3,
                             seam_indices_.data(), 0, 3 * sizeof(uint32_t),
                             seam_to_local_.size());
  rtcCommitGeometry(geom);
  rtcAttachGeometryByID(seam_scene_, geom, 0);
  rtcReleaseGeometry(geom);
  rtcSetSceneFlags(seam_scene_, RTC_SCENE_FLAG_ROBUST);
  rtcCommitScene(seam_scene_);
  MORTAR_RETURN_IF_ERROR(device_->CheckError(where));
  resident_.seams += static_cast<uint64_t>(std::max<int64_t>(0, device_->bytes_in_use() - before)) +
                     seam_vertices_.capacity() * sizeof(float) +
                     (seam_indices_.capacity() + seam_to_local_.capacity()) * sizeof(uint32_t);
  return absl::OkStatus();
}

uint64_t ChunkScene::seam_facet_count() const { return seam_facets_; }

void ChunkScene::SeamPass(const Ray* rays, const TWindow* windows, size_t n, Hit* hits,
                          uint8_t* occluded) const {
  RTCIntersectContext context;
  rtcInitIntersectContext(&context);
  for (size_t i = 0; i < n; ++i) {
    if (occluded != nullptr && occluded[i]) continue;
    FrameRay p;
    if (!Prepare(rays[i], windows ? windows + i : nullptr, p)) continue;
    // The world window Embree was given: from the clipped entry to its tfar.
    const double lo = p.shift;
    double hi = std::isinf(p.tfar) ? kInfinity : p.shift + static_cast<double>(p.tfar) * p.t_scale;
    if (hits != nullptr && hits[i].hit) hi = std::min(hi, hits[i].t);
    const Ray& ray = rays[i];
    if (seam_scene_ != nullptr) {
      // The ray from its own origin in the shared frame: the same f32 ray in every chunk.
      RTCRayHit rh;
      RTCRay& r = rh.ray;
      r.org_x = static_cast<float>(ray.origin[0] - seam_origin_[0]);
      r.org_y = static_cast<float>(ray.origin[1] - seam_origin_[1]);
      r.org_z = static_cast<float>(ray.origin[2] - seam_origin_[2]);
      r.dir_x = NonZeroDirection(static_cast<float>(ray.dir[0] * p.t_scale));
      r.dir_y = NonZeroDirection(static_cast<float>(ray.dir[1] * p.t_scale));
      r.dir_z = NonZeroDirection(static_cast<float>(ray.dir[2] * p.t_scale));
      const double inv = 1 / p.t_scale;
      // A little wider than the window: the seam hit of a neighbour's facet lies on its box.
      const double slack = margin_ / std::sqrt(double{ray.dir[0]} * ray.dir[0] +
                                               double{ray.dir[1]} * ray.dir[1] +
                                               double{ray.dir[2]} * ray.dir[2]);
      r.tnear = static_cast<float>(std::max(0.0, (lo - slack) * inv));
      r.tfar = std::isinf(hi) ? std::numeric_limits<float>::infinity()
                              : static_cast<float>((hi + slack) * inv);
      r.time = 0;
      r.mask = 0xFFFFFFFFu;
      r.id = 0;
      r.flags = 0;
      if (occluded != nullptr) {
        rtcOccluded1(seam_scene_, &context, &r);
        if (r.tfar == -std::numeric_limits<float>::infinity()) {
          occluded[i] = 1;
          continue;
        }
      } else {
        rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
        rh.hit.instID[0] = RTC_INVALID_GEOMETRY_ID;
        rtcIntersect1(seam_scene_, &context, &rh);
        if (rh.hit.geomID != RTC_INVALID_GEOMETRY_ID) {
          const uint32_t local = seam_to_local_[rh.hit.primID];
          Hit h;
          FinishHit(ray, static_cast<double>(r.tfar) * p.t_scale, local, rh.hit.u, rh.hit.v, h);
          if (h.t >= lo - slack && h.t <= hi + slack &&
              IsNearer(h.t, h.facet, hits[i].t, hits[i].facet)) {
            hits[i] = h;
            hi = std::min(hi, h.t);
          }
        }
      }
    }
    if (slivers_ == nullptr) continue;
    if (occluded != nullptr) {
      occluded[i] = slivers_->Occluded(ray, lo, hi) ? 1 : 0;
      continue;
    }
    const Hit sliver = slivers_->Intersect(ray, lo, hi);
    if (!sliver.hit) continue;
    const auto local = static_cast<uint32_t>(sliver.facet);
    if (!IsNearer(sliver.t, chunk_.global_ids[local], hits[i].t, hits[i].facet)) continue;
    FinishHit(ray, sliver.t, local, sliver.u, sliver.v, hits[i]);
  }
}

}  // namespace mortar::raycast
