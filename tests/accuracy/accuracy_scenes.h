// The scenes where ray tracing methods fail (issue 4): each a mesh at world coordinates, the
// chunks it is cut into, random rays for agreement figures and, where the scene has them, aimed
// rays that must hit. Shared by the accuracy tests (small sizes) and tests/bench/speed_accuracy
// (large sizes).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "common/ray.h"
#include "mesh/mesh_writer.h"

namespace mortar::raycast::accuracy {

enum class SceneSize {
  kTest,   // tens of thousands of facets and rays: seconds per scene in CTest
  kBench,  // about a million facets, a hundred thousand rays
};

struct AccuracyScene {
  std::string name;   // a CSV key: utm_camera, shared_edges, ...
  std::string title;  // what the chart legend says
  mesh::MeshData mesh;
  bool utm = false;  // at UTM-sized coordinates
  std::vector<std::vector<uint64_t>> runs;  // the chunks: mesh facet ids of each
  std::vector<Ray> random;  // hit/miss agreement, facet and position errors, speed
  std::vector<Ray> aimed;   // each aimed at a point of the surface: a miss is a leak
  std::vector<uint64_t> degenerate;  // zero-area facets of the mesh: never to be reported
};

// 1. Terrain with vegetation at UTM coordinates, camera rays from sensors 1–5 km away.
AccuracyScene UtmCamera(SceneSize size, const std::string& dir);
// 2. A heightfield at UTM cut on a grid of chunks; rays aimed exactly at vertices and at points of
//    shared edges (seams included), from above and at slants.
AccuracyScene SharedEdges(SceneSize size);
// 3. Flat and gently sloped terrain; rays within a few degrees of parallel to it.
AccuracyScene Grazing(SceneSize size);
// 4. A landscape cut into many chunks; rays that start exactly on a chunk AABB face, run along a
//    face, or cross many chunks low over the ground.
AccuracyScene ChunkFaces(SceneSize size, const std::string& dir);
// 5. Terrain with vegetation at UTM, rays from above: the hits are the origins of secondary rays
//    (the self-hit figures are taken on every scene; this one is the radiative-transfer case).
AccuracyScene Secondary(SceneSize size, const std::string& dir);
// 6. Slivers (cells split by a point 10^-6 of a cell off the diagonal) and zero-area facets;
//    rays aimed at sliver edges and at the degenerate facets' points.
AccuracyScene Slivers(SceneSize size);
// 7. Centimetre leaves in shrubs scattered over a 10 km landscape at UTM, seen from 1–5 km.
AccuracyScene DenseVegetation(SceneSize size);
// 8. Dense stands of leaves on a UTM heightfield, cut by adaptive headers (AdaptiveRuns): the
//    stands' cells split, so seams run between cells of different sizes; rays aimed at vertices
//    and edges of the ground, a third of them around the stands, and camera rays at the stands.
AccuracyScene ClusteredVegetation(SceneSize size);
// 9. Terrain with vegetation at UTM seen by a flyover sensor 8.5–11.7 km away, with f64 rays
//    (FORMATS.md §4 version 2): an f32 direction alone moves the hit point by a millimetre there.
AccuracyScene Flyover(SceneSize size, const std::string& dir);

// Every scene above, in that order. `dir` holds generated mesh files while they are read.
std::vector<AccuracyScene> AllScenes(SceneSize size, const std::string& dir);

// The chunks of the partitioner's adaptive headers (FORMATS.md §2.1) for m = `min_facets` and
// M = `max_facets`, written here afresh from the rule (not with the partitioner's code): the
// facets of each cell, in curve order.
std::vector<std::vector<uint64_t>> AdaptiveRuns(const mesh::MeshData& mesh, uint64_t min_facets,
                                                uint64_t max_facets);

// The chunk cut of the partitioner for `min_facets` per chunk: 2^ceil(log2(N / min_facets))
// runs of facets in 2D Morton order of their centroids.
std::vector<std::vector<uint64_t>> PartitionerRuns(const mesh::MeshData& mesh,
                                                   uint64_t min_facets);

}  // namespace mortar::raycast::accuracy
