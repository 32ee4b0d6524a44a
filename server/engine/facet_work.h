// FacetQuery at np > 1, evaluated where the facets live: the gateway finds the rank that owns each
// facet (the chunk its centroid's Morton code falls in, FORMATS.md §2), sends each rank its
// facets (kTagFacetWork), and that rank makes their rays (common/facet_rays.h, as the gateway
// would) and traces them through its own chunks. It answers only the rays that are occluded or that
// go on into chunks it does not hold; the gateway makes, routes and forwards those alone, as any
// Occluded ray, and every other ray is free.
#pragma once

#include <array>
#include <cstdint>
#include <memory>
#include <span>
#include <vector>

#include "absl/status/status.h"
#include "raycast/trace_item.h"
#include "server/engine/facet_block.h"

namespace mortar::server {

// One facet as its owner receives it: its id, its first ray's index in the job, its vertices.
struct FacetWorkItem {
  uint64_t id = 0;
  uint64_t first_ray = 0;
  double xyz[9] = {};
};
static_assert(sizeof(FacetWorkItem) == 88);

// A job's facets and who evaluates each (Job::owner_work).
struct FacetWork {
  std::shared_ptr<const FacetQuerySpec> spec;
  double offset = 0;
  std::vector<FacetWorkItem> facets;
  std::vector<int> owner;  // per facet
};

// Where a chunk lies on the Morton curve, and its rank (SceneInfo's ChunkSummary).
struct ChunkPlace {
  uint64_t header = 0;
  int header_bits = 0;
  int rank = 0;
};

// The owners of chunks in curve order, by where each chunk starts on the 64-bit Morton curve.
class FacetOwners {
 public:
  // `box`: the scene's bounding box (min x, y, z, max x, y, z), the Morton frame's; `chunks` in
  // curve order.
  FacetOwners(const std::array<double, 6>& box, std::span<const ChunkPlace> chunks);
  // The rank owning the chunk of the facet with these vertices.
  int Owner(const double* xyz) const;

 private:
  double box_[6];
  std::vector<uint64_t> starts_;  // each chunk's CellStart, ascending
  std::vector<int> ranks_;
};

// The work of a block (FacetBlock's facets with their vertices `xyz`), each facet's owner found.
std::shared_ptr<const FacetWork> MakeFacetWork(std::shared_ptr<const FacetQuerySpec> spec,
                                               double offset, const FacetBlock& block,
                                               const std::vector<double>& xyz,
                                               const FacetOwners& owners);

// The kTagFacetWork message of one rank's facets, and its parts back.
std::vector<char> PackFacetWork(uint64_t job, uint32_t round, const FacetWork& work,
                                std::span<const FacetWorkItem> facets);
struct UnpackedFacetWork {
  uint64_t job = 0;
  uint32_t round = 0;
  std::shared_ptr<FacetQuerySpec> spec;
  double offset = 0;
  std::vector<FacetWorkItem> facets;
};
bool UnpackFacetWork(const std::vector<char>& buffer, UnpackedFacetWork& out);

// On the owner: makes the facets' rays and traces them with `tracer` (Occluded, routed there).
// `results` gets the rays that are occluded or must go on (ray_index: the ray's index in the job;
// cursor: where its route goes on), `unreported_visits` the chunks traced for the others,
// `rays_made` the rays made and traced.
absl::Status EvaluateFacetWork(const raycast::ItemTracer& tracer, const FacetQuerySpec& spec,
                               double offset, std::span<const FacetWorkItem> facets,
                               std::vector<raycast::TraceResult>& results,
                               uint64_t& unreported_visits, uint64_t& rays_made);

}  // namespace mortar::server
