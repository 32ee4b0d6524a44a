// FacetQuery's rays (mortar.v1, server/service/facet_query.h): a block of facets laid out as rays
// (the sky rays, then one per sun direction the facet faces), made block by block on the tracing
// threads exactly as mortar-query's client-side skyview and sun make them (common/facet_rays.h).
// The engine's part: the gateway makes the rays of a block (or, at np > 1, each facet's owner makes
// its facets' rays, server/engine/facet_work.h).
#pragma once

#include <array>
#include <cstdint>
#include <memory>
#include <vector>

#include "common/facet_rays.h"
#include "server/engine/job.h"

namespace mortar::server {

struct FacetQuerySpec {
  bool by_id = false;
  std::vector<uint64_t> ids;      // by_id: the facets, in the request's order
  uint64_t first = 0, count = 0;  // else: the range, resolved against the facet count
  uint32_t rays_per_facet = 0;    // this job's sky rays a facet
  uint32_t sky_first = 0;  // the sampler's index of its first (an adaptive round's rays go on)
  uint64_t seed = 0;
  double tolerance = 0;                   // > 0: adaptive rounds (server/service/facet_answer.h)
  uint32_t most_rays = 0;                 // the most sky rays a facet takes over its rounds
  std::vector<std::array<float, 3>> sun;  // unit directions rounded to f32, as the client's
  bool two_sided = false;
  uint64_t facets_per_message = 0;  // resolved: at most max_batch_rays rays a block

  uint64_t facets() const { return by_id ? ids.size() : count; }
};

// One block of facets and the layout of their rays: facet p's are [ray_begin[p],
// ray_begin[p + 1]), its sky rays first (rays_per_facet of them unless it is degenerate), then
// one for each sun direction it faces (faces[p * directions + j]).
struct FacetBlock {
  std::vector<uint64_t> ids;
  std::vector<FacetFrame> frames;
  std::vector<uint64_t> ray_begin;
  std::vector<uint8_t> faces;
  uint64_t rays() const { return ray_begin.empty() ? 0 : ray_begin.back(); }
};

// `xyz`: 9 doubles per facet of `ids`.
std::shared_ptr<FacetBlock> MakeFacetBlock(const FacetQuerySpec& spec, std::vector<uint64_t> ids,
                                           const std::vector<double>& xyz);

// Writes the block's rays [first, first + n) (Job::RayMaker), each as the client makes it alone;
// `offset`: SceneInfo.mode.self_hit_offset.
Job::RayMaker FacetRayMaker(std::shared_ptr<const FacetBlock> block,
                            std::shared_ptr<const FacetQuerySpec> spec, double offset);

}  // namespace mortar::server
