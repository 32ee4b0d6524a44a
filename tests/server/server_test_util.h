// Rays, reference answers and the in-process twin of a server (its own chunk files traced by one
// LocalTracer) for the mortard end-to-end tests.
#pragma once

#include <array>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "common/ray.h"
#include "partition/scene_chunk.h"
#include "raycast/chunk_router.h"
#include "raycast/chunk_scene.h"
#include "raycast/local_tracer.h"
#include "raycast/reference_tracer.h"
#include "tests/server/server_process.h"

namespace mortar::testing {

// The whole mesh file's reference tracer and its bounds.
struct MeshReference {
  std::unique_ptr<raycast::ReferenceTracer> tracer;
  std::array<double, 6> bounds{};
  uint64_t facet_count = 0;
};
absl::StatusOr<MeshReference> LoadReference(const std::string& mesh_path);
// A generated landscape written to `path` (WriteLandscape), and its reference.
absl::StatusOr<MeshReference> WriteLandscapeAndReference(const LandscapeSpec& spec,
                                                         const std::string& path);

// A mix of the rays a user sends: camera rays from a sensor above one side, random rays from
// above, rays leaving the surface upwards, rays pointing away from everything, rays with a finite
// tfar (half short of the surface), and raycast_test_util's LandscapeRays.
std::vector<Ray> MixedRays(const MeshReference& ref, size_t per_kind, uint64_t seed);

// Rays from above the scene straight down onto it, on a jittered grid.
std::vector<Ray> DownRays(const std::array<double, 6>& bounds, size_t count,
                                   uint64_t seed);

// The server's scene rebuilt in this process from its chunk directory, as
// server/startup/resident_scene.cc builds it (mortard's default watertight mode with BuildHalos'
// halos, router over the manifest's chunks in header order).
class CacheTwin {
 public:
  static absl::StatusOr<std::unique_ptr<CacheTwin>> Load(const std::string& cache_dir);
  absl::Status Intersect(const std::vector<Ray>& rays, std::vector<Hit>& hits);
  absl::Status Occluded(const std::vector<Ray>& rays, std::vector<uint8_t>& occluded);
  size_t chunk_count() const { return scenes_.size(); }

 private:
  std::shared_ptr<raycast::EmbreeDevice> device_;
  std::vector<std::unique_ptr<raycast::ChunkScene>> scenes_;
  std::unique_ptr<raycast::ChunkRouter> router_;
  std::unique_ptr<raycast::LocalTracer> tracer_;
};

// Index of the first hit that differs bit for bit (t, facet, u, v, normal, hit), or -1.
int64_t FirstDifference(const std::vector<Hit>& a, const std::vector<Hit>& b);

std::string DescribeHit(const Hit& h);

}  // namespace mortar::testing
