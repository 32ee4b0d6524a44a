// The yardstick for every accuracy figure: an independent f64 watertight ray/triangle test
// (Woop, Benthin, Wald 2013) under a binned-SAH BVH of f64 boxes traversed conservatively
// (ray_box.h), so that no ray leaks between facets that share an edge or a vertex.
#pragma once

#include <cstdint>
#include <span>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/ray.h"
#include "mesh/mesh_reader.h"
#include "mesh/mesh_writer.h"
#include "partition/scene_chunk.h"
#include "raycast/crossings.h"

namespace mortar::raycast {

class ReferenceTracer {
 public:
  // Builds over facets (3 vertex ids each) of vertices (xyz f64 each); facet i reports ids[i],
  // or i when `ids` is empty. Degenerate facets (zero f64 normal) are left out, as ChunkScene
  // leaves them out. The tracer copies what it needs; the inputs may go after the call.
  static absl::StatusOr<ReferenceTracer> Build(std::span<const double> xyz,
                                               std::span<const uint64_t> facets,
                                               std::span<const uint64_t> ids = {});
  static absl::StatusOr<ReferenceTracer> Build(const mesh::MeshData& mesh);
  // A chunk's facets, reporting its global ids.
  static absl::StatusOr<ReferenceTracer> Build(const partition::SceneChunk& chunk);
  // A whole .mesh file, read in blocks.
  static absl::StatusOr<ReferenceTracer> Build(const mesh::MeshFile& mesh);

  // Closest hit within [tnear, tfar] (f64 bounds, in units of the ray's direction). Backfaces
  // count; on a tie (a shared edge or vertex) either facet may be reported. The ray must be valid.
  Hit Intersect(const Ray& ray, double tnear, double tfar) const;
  Hit Intersect(const Ray& ray) const { return Intersect(ray, ray.tnear, ray.tfar); }
  // Every crossing within [tnear, tfar], the nearest `capacity` of them (crossings.h) in
  // out[0, count): returns count. Each hit's tolerance is `tol` (in units of t), or, when 0,
  // 2^-36 of max(|t|, 1): what f64 tells apart.
  uint32_t IntersectAll(const Ray& ray, double tnear, double tfar, uint32_t capacity, Crossing* out,
                        float tol = 0) const;
  // Any hit within [tnear, tfar].
  bool Occluded(const Ray& ray, double tnear, double tfar) const;
  bool Occluded(const Ray& ray) const { return Occluded(ray, ray.tnear, ray.tfar); }

  // The same watertight test against one triangle v[0..9) (xyz of its three vertices), for
  // accuracy figures that must tell a tie on a shared edge from a wrong facet: true and t when
  // the ray crosses it (edges and vertices included) within [tnear, tfar].
  static bool IntersectTriangle(const Ray& ray, const double* v, double tnear, double tfar,
                                double* t);

  // Batch forms that validate the rays first (the error names the first bad ray).
  absl::Status Intersect(std::span<const Ray> rays, std::span<Hit> hits) const;
  absl::Status Occluded(std::span<const Ray> rays, std::span<uint8_t> occluded) const;

  uint64_t facet_count() const { return ids_.size(); }  // facets in the BVH
  uint64_t degenerate_count() const { return degenerate_count_; }
  uint64_t node_count() const { return nodes_.size(); }
  uint64_t bytes() const;

 private:
  struct Node {
    double box[6];
    uint32_t offset;  // interior: index of the second child (the first follows the node);
                      // leaf: first triangle
    uint32_t count;   // triangles in a leaf; 0 for an interior node
  };
  struct Builder;
  template <bool kAnyHit>
  bool Traverse(const Ray& ray, double tnear, double tfar, Hit* hit) const;
  // The hit of ray on triangle i at t with barycentrics (u, v).
  void StoreTriangleHit(uint32_t i, double t, double u, double v, Hit& hit) const;

  std::vector<Node> nodes_;
  std::vector<double> tris_;   // 9 per triangle in leaf order: v0, v1, v2
  std::vector<uint64_t> ids_;  // reported facet id of each triangle, leaf order
  uint64_t degenerate_count_ = 0;
};

}  // namespace mortar::raycast
