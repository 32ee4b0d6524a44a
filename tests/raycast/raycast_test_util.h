// Meshes, chunks, rays and agreement statistics shared by the raycast tests and benchmark.
#pragma once

#include <array>
#include <cstdint>
#include <functional>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "common/ray.h"
#include "common/ray_offset.h"
#include "mesh/landscape.h"
#include "mesh/mesh_writer.h"
#include "partition/scene_chunk.h"
#include "raycast/chunk_scene.h"
#include "raycast/reference_tracer.h"

namespace mortar::raycast::testing {

// A UTM-like world position (easting, northing, height in metres).
inline constexpr std::array<double, 3> kUtm = {512345.0, 4501234.0, 180.0};

Ray MakeRay(double ox, double oy, double oz, float dx, float dy, float dz);

// An nx × ny cell heightfield, two triangles per cell, vertex (i, j) at
// origin + (i·cell, j·cell, height(i, j)).
mesh::MeshData GridMesh(int nx, int ny, double cell, const std::array<double, 3>& origin,
                             const std::function<double(int, int)>& height);

// A landscape from mesh::GenerateLandscape, written under `dir` and read back whole.
mesh::MeshData LandscapeMesh(const mesh::LandscapeOptions& options,
                                  const std::string& dir);

// A Scene Chunk holding `facets` (mesh facet ids) of `mesh` with the FORMATS.md §3 invariants:
// vertices sorted by mesh id without duplicates, local facets in mesh vertex order, global ids
// ascending, AABB of its vertices.
partition::SceneChunk MakeChunk(const mesh::MeshData& mesh, std::vector<uint64_t> facets,
                                uint64_t header = 0, int header_bits = 0);
// The whole mesh as one chunk.
partition::SceneChunk WholeChunk(const mesh::MeshData& mesh);

// Axis-aligned bounds of the mesh's vertices: min xyz, max xyz.
std::array<double, 6> MeshBounds(const mesh::MeshData& mesh);

// A mix of rays at a mesh: steep and slanted from above, grazing from the sides, upwards from
// below, from a far camera, each with an unnormalised direction of random length.
std::vector<Ray> LandscapeRays(const std::array<double, 6>& bounds, size_t count, uint64_t seed);

// How well another tracer's hits agree with the reference's on the same rays.
struct Agreement {
  size_t rays = 0;
  size_t both_hit = 0;
  size_t hit_mismatch = 0;           // one hit, the other missed
  size_t facet_mismatch = 0;         // both hit, different facets
  size_t facet_mismatch_far = 0;     // ... with hit points further apart than the tie tolerance
  double p50 = 0, p99 = 0, max = 0;  // |hit point difference| in world units over both_hit
};

// Compares hits[i] with reference[i]; a facet mismatch is a tie when the hit points are within
// `tie_tolerance` world units.
Agreement Compare(const std::vector<Ray>& rays, const std::vector<Hit>& hits,
                  const std::vector<Hit>& reference, double tie_tolerance);

std::string Describe(const Agreement& a);

// The hit-point error that a scene's f32 vertices allow: one f32 ulp of its frame reach (each
// vertex is rounded to within half of one; the hit is refined exactly in f64 on those vertices).
inline double F32VertexBound(double frame_reach) { return UlpOf(frame_reach, 24); }
// Without the refinement (Embree's f32 t within the clipped window, whose length is at most the
// chunk's diagonal), the bound is a few such ulps: F32VertexBound times this.
constexpr double kUnrefinedUlps = 4;
// `options` with the f64 refinement on.
inline ChunkSceneOptions Refined(ChunkSceneOptions options = {}) {
  options.refine_hits = true;
  return options;
}

// Reference hits of every ray.
std::vector<Hit> ReferenceHits(const ReferenceTracer& tracer, const std::vector<Ray>& rays);

// One Embree device for the whole test binary.
std::shared_ptr<EmbreeDevice> SharedDevice();
// A scene on the shared device, or null after a failed expectation.
std::unique_ptr<ChunkScene> Scene(const partition::SceneChunk& chunk,
                                  const ChunkSceneOptions& options = {},
                                  std::vector<HaloFacet> halo = {});
// Intersect over every ray, expecting success.
std::vector<Hit> Trace(const ChunkScene& scene, const std::vector<Ray>& rays);

// The two triangles of a unit square at `at`, kept as facets 5 (lower right, vertices
// (0,0) (1,0) (1,1)) and 17 (upper left) of a larger mesh: the chunk reports those ids.
partition::SceneChunk Square(const std::array<double, 3>& at);

struct LandscapeCase {
  mesh::MeshData mesh;
  partition::SceneChunk chunk;  // the whole mesh
  std::vector<Ray> rays;        // 20k LandscapeRays
  std::vector<Hit> reference;   // their reference hits
};

// A generated 96 × 96 landscape with vegetation at the origin or at kUtm, made once per binary.
const LandscapeCase& Landscape(bool utm);

}  // namespace mortar::raycast::testing
