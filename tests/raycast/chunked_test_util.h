// A mesh cut into many Scene Chunks, the router and scenes over them, and a driver that plays
// rank 0 over several in-process LocalTracers: shared by the local tracer tests and benchmark.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "common/ray.h"
#include "mesh/mesh_writer.h"
#include "partition/scene_chunk.h"
#include "raycast/chunk_router.h"
#include "raycast/chunk_scene.h"
#include "raycast/local_tracer.h"

namespace mortar::raycast::testing {

// The facets of `mesh` in Morton order of their centroids (2D, as the partitioner orders them),
// cut into `count` runs of equal size (the last ones may be empty when count > facets).
std::vector<std::vector<uint64_t>> MortonRuns(const mesh::MeshData& mesh, size_t count);

// One chunk per cell of an nx × ny grid over the mesh's x-y bounds, by facet centroid.
std::vector<std::vector<uint64_t>> GridRuns(const mesh::MeshData& mesh, int nx, int ny);

// Chunks, their scenes and the router over their boxes. Scenes of empty chunks are null.
struct ChunkedScene {
  std::vector<partition::SceneChunk> chunks;
  std::vector<std::unique_ptr<ChunkScene>> scenes;
  std::unique_ptr<ChunkRouter> router;

  // Every scene (all resident), or those with owner[c] == rank.
  std::vector<const ChunkScene*> Resident() const;
  std::vector<const ChunkScene*> Resident(const std::vector<int>& owner, int rank) const;
};

// Builds a chunk (MakeChunk) from each run, in order, and its scene.
std::unique_ptr<ChunkedScene> BuildChunked(const mesh::MeshData& mesh,
                                           const std::vector<std::vector<uint64_t>>& runs,
                                           const ChunkSceneOptions& options = {});

// How a landscape case (raycast_test_util's Landscape) is cut into chunks.
struct Cut {
  bool utm;
  int chunks;  // Morton runs; 0: an 8 x 8 grid
};

// A test-name suffix for a cut: "UtmMorton37", "OriginGrid8x8".
std::string CutName(const Cut& cut);

// The chunked scene of Landscape(cut.utm) cut as `cut` says, built once per binary.
const ChunkedScene& ChunkedLandscape(const Cut& cut);

// Rank 0's loop over `ranks` in-process LocalTracers: route each ray, send it to the tracer that
// owns its cursor chunk (owner[c]), merge with IsNearer, repeat until every ray is kRouteDone.
// Fills hits (Intersect) or occluded (when non-null); `visits` summed.
struct RankSimulation {
  const ChunkRouter* router = nullptr;
  std::vector<std::unique_ptr<LocalTracer>> tracers;  // one per rank
  std::vector<int> owner;                             // chunk → rank

  absl::Status Run(const std::vector<Ray>& rays, std::vector<Hit>* hits,
                   std::vector<uint8_t>* occluded, uint64_t* visits) const;
  // IntersectAll the same way: each ray's crossings (at most `capacity`) merged from the ranks'
  // answers with AddCrossing, each item sent on with the list's limit as its t_best.
  absl::Status RunCrossings(const std::vector<Ray>& rays, uint32_t capacity,
                            std::vector<std::vector<Crossing>>& crossings, uint64_t* visits) const;
};

RankSimulation SimulateRanks(const ChunkedScene& scene, std::vector<int> owner, int ranks,
                             const LocalTracerOptions& options = {});

// True when two hits are the same bits in every field.
bool SameBits(const Hit& a, const Hit& b);

}  // namespace mortar::raycast::testing
