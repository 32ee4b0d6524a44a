// Watertight chunk seams (ChunkSceneOptions::seam_test), the f64 part.
//
// Embree's robust mode is watertight within one scene for one f32 ray (measured: no leak of
// 50 000 rays aimed exactly at shared edges and vertices of a whole 1M-facet terrain), but two
// chunks hold the two facets of a seam edge in different f32 frames and each traces its own f32
// copy of the ray, started at its own clipped entry: rays aimed at seam edges missed both
// (measured: 0.8 % of them on a gridded terrain). The halo (chunk_halo.h) closes that: each
// chunk's scene holds its neighbours' facets around its seams, so no seam edge is open in any
// scene. Slivers thinner than a few f32 ulps of the chunk's frame may fold over when rounded, in
// any scene, and are tested here in f64 as well (the reference's watertight test on the f64 ray).
#include <algorithm>
#include <cmath>
#include <limits>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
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

absl::Status ChunkScene::BuildSlivers() {
  const uint64_t nf = chunk_.facet_count();
  const uint32_t* f = chunk_.facets.data();
  const double* xyz = chunk_.xyz.data();
  const double thin = kSliverUlps * std::ldexp(reach_, -23);
  std::vector<uint64_t> slivers, sliver_ids;
  for (uint64_t i = 0; i < nf; ++i) {
    const double *a = xyz + 3 * f[3 * i], *b = xyz + 3 * f[3 * i + 1], *c = xyz + 3 * f[3 * i + 2];
    if (!IsDegenerateFacet(a, b, c) && IsThin(a, b, c, thin)) {
      slivers.insert(slivers.end(), {f[3 * i], f[3 * i + 1], f[3 * i + 2]});
      sliver_ids.push_back(i);
    }
  }
  sliver_count_ = sliver_ids.size();
  if (sliver_ids.empty()) return absl::OkStatus();
  auto built = ReferenceTracer::Build(chunk_.xyz, slivers, sliver_ids);
  if (!built.ok()) {
    return absl::Status(built.status().code(), absl::StrCat("chunk ", chunk_.header,
                                                            " slivers: ", built.status().message()));
  }
  slivers_ = std::make_unique<ReferenceTracer>(std::move(*built));
  resident_.seams += slivers_->bytes();
  return absl::OkStatus();
}

uint64_t ChunkScene::seam_facet_count() const { return halo_.size() + sliver_count_; }

// Each ray meets the slivers within the world window Embree was given (from its clipped entry
// to its tfar), and for a closest hit no farther than the hit Embree found.
void ChunkScene::IntersectSlivers(const Ray* rays, const TWindow* windows, size_t n,
                                  Hit* hits) const {
  for (size_t i = 0; i < n; ++i) {
    FrameRay p;
    if (!Prepare(rays[i], windows ? windows + i : nullptr, p)) continue;
    double hi = std::isinf(p.tfar) ? kInfinity : p.shift + static_cast<double>(p.tfar) * p.t_scale;
    if (hits[i].hit) hi = std::min(hi, hits[i].t);
    const Hit sliver = slivers_->Intersect(rays[i], p.shift, hi);
    if (!sliver.hit) continue;
    const auto local = static_cast<uint32_t>(sliver.facet);
    if (!IsNearer(sliver.t, chunk_.global_ids[local], hits[i].t, hits[i].facet)) continue;
    FinishHit(rays[i], sliver.t, local, sliver.u, sliver.v, hits[i]);
  }
}

void ChunkScene::OccludedSlivers(const Ray* rays, const TWindow* windows, size_t n,
                                 uint8_t* occluded) const {
  for (size_t i = 0; i < n; ++i) {
    if (occluded[i]) continue;
    FrameRay p;
    if (!Prepare(rays[i], windows ? windows + i : nullptr, p)) continue;
    const double hi =
        std::isinf(p.tfar) ? kInfinity : p.shift + static_cast<double>(p.tfar) * p.t_scale;
    occluded[i] = slivers_->Occluded(rays[i], p.shift, hi) ? 1 : 0;
  }
}

}  // namespace mortar::raycast
