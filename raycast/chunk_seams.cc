// Watertight chunk seams (ChunkSceneOptions::seam_test).
//
// Embree's robust mode is watertight within one scene, but two chunks hold the two facets of a
// seam edge in different f32 frames and each traces its own f32 copy of the ray, started at its
// own clipped entry: a ray aimed at the edge can miss both (measured: about 0.7 % of rays aimed
// exactly at shared edges and vertices of a gridded terrain). The f64 watertight test of Woop,
// Benthin and Wald on the unmoved f64 world ray computes each edge function from the edge's two
// f64 vertices alone, so the two facets of an edge get exactly opposite values wherever they
// are resident: at least one of them is hit. Only the facets next to a seam need it: those
// with a vertex on it.
#include <algorithm>
#include <cmath>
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
  // meets the whole fan of facets around it in f64, however the fan is split between chunks.
  // Slivers too: a facet thinner than 4 f32 ulps of the frame reach may fold over or
  // vanish when its vertices are rounded, and Embree then misses rays that cross it (measured on
  // the slivers scene, even in robust mode).
  const double thin = kSliverUlps * std::ldexp(reach_, -23);
  std::vector<uint64_t> facets, ids;
  for (uint64_t i = 0; i < nf; ++i) {
    const uint32_t* v = f + 3 * i;
    if (degenerate[i]) continue;
    if (!seam_vertex[v[0]] && !seam_vertex[v[1]] && !seam_vertex[v[2]] &&
        !IsThin(xyz + 3 * v[0], xyz + 3 * v[1], xyz + 3 * v[2], thin)) {
      continue;
    }
    facets.insert(facets.end(), {v[0], v[1], v[2]});
    ids.push_back(i);
  }
  if (ids.empty()) return absl::OkStatus();
  auto built = ReferenceTracer::Build(chunk_.xyz, facets, ids);
  if (!built.ok()) {
    return absl::Status(built.status().code(),
                        absl::StrCat("chunk ", chunk_.header, " seams: ", built.status().message()));
  }
  seams_ = std::make_unique<ReferenceTracer>(std::move(*built));
  resident_.seams = seams_->bytes();
  return absl::OkStatus();
}

uint64_t ChunkScene::seam_facet_count() const { return seams_ ? seams_->facet_count() : 0; }

void ChunkScene::SeamPass(const Ray* rays, const TWindow* windows, size_t n, Hit* hits,
                          uint8_t* occluded) const {
  for (size_t i = 0; i < n; ++i) {
    if (occluded != nullptr && occluded[i]) continue;
    FrameRay p;
    if (!Prepare(rays[i], windows ? windows + i : nullptr, p)) continue;
    // The world window Embree was given: from the clipped entry to its tfar.
    const double lo = p.shift;
    double hi = std::isinf(p.tfar) ? kInfinity : p.shift + static_cast<double>(p.tfar) * p.t_scale;
    if (occluded != nullptr) {
      occluded[i] = seams_->Occluded(rays[i], lo, hi) ? 1 : 0;
      continue;
    }
    if (hits[i].hit) hi = std::min(hi, hits[i].t);
    const Hit seam = seams_->Intersect(rays[i], lo, hi);
    if (!seam.hit) continue;
    const auto local = static_cast<uint32_t>(seam.facet);
    // Nearer, or as near on a lower global id (the tracers' tie rule).
    if (hits[i].hit && !(seam.t < hits[i].t ||
                         (seam.t == hits[i].t && chunk_.global_ids[local] < hits[i].facet))) {
      continue;
    }
    FinishHit(rays[i], seam.t, local, seam.u, seam.v, hits[i]);
  }
}

}  // namespace mortar::raycast
