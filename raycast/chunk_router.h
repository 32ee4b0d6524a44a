// Rank 0's routing step (DESIGN.md §6 Serve): which Scene Chunks a ray's segment crosses, in the
// order it enters them. Every rank routes with the same boxes and the same code, so a route, and
// an index into it, means the same thing everywhere.
#pragma once

#include <cstddef>
#include <cstdint>
#include <span>
#include <vector>

#include "common/ray.h"
#include "raycast/ray_box.h"

namespace mortar::raycast {

// One chunk on a ray's route: the conservative clip window (SlabRay::Clip) of the ray's
// [tnear, tfar] to the chunk's routing box (ChunkRouter::box).
struct RouteEntry {
  uint32_t chunk;
  double t_enter;
  double t_exit;
};

// Route order: by entry distance, ties by chunk id.
inline bool RouteBefore(const RouteEntry& a, const RouteEntry& b) {
  return a.t_enter < b.t_enter || (a.t_enter == b.t_enter && a.chunk < b.chunk);
}

// An f64 BVH over chunk AABBs, collecting every box a ray crosses. Up to kLinearScanChunks
// non-empty chunks are scanned linearly instead. Immutable after construction; thread-safe.
class ChunkRouter {
 public:
  static constexpr size_t kLinearScanChunks = 16;
  // Each AABB is grown on every side by this part of its largest extent before routing: at least
  // the margin a ChunkScene (chunk frame) grows its own box by, since its f32 trace may report a
  // hit that far outside the AABB. Without it a ray that hits a chunk seam in f64 but lands on
  // the far side of it after the f32 rounding of one chunk would never meet the other chunk.
  static constexpr double kMarginPerExtent = 0x1p-16;

  // boxes[i]: chunk i's AABB (world f64, min xyz then max xyz). A box with min > max on some
  // axis (the AABB of an empty chunk) is empty and never routed.
  explicit ChunkRouter(std::vector<Box> boxes);

  // Clears `out`, then fills it with every chunk whose routing box the ray's segment [ray.tnear,
  // ray.tfar] crosses (conservatively: SlabRay::Clip), sorted by RouteBefore. Deterministic: the
  // entries are exactly those of a brute-force scan. The ray must be valid (IsValidRay).
  void Route(const Ray& ray, std::vector<RouteEntry>& out) const;

  // Routes every ray of `rays` as Route does, appending ray i's entries to `out` after ray i-1's
  // and setting ends[i] to out.size() after them: the same entries, bit for bit, as Route one
  // ray at a time. Neighbouring rays (a camera frame's pixels in raster order) are routed in
  // groups of kGroupRays: one walk of the BVH with the group's interval ray (RouteGroup) finds
  // every box that any of them can cross, and each ray is then clipped to those boxes only. A
  // group whose rays go their own ways (more than kGroupCandidates boxes) is routed ray by ray.
  // Returns how many rays were routed in groups.
  size_t RouteAll(std::span<const Ray> rays, std::vector<RouteEntry>& out, uint32_t* ends) const;

  // As Route, by a linear scan over every box whatever the chunk count (the test yardstick).
  void RouteLinear(const Ray& ray, std::vector<RouteEntry>& out) const;

  size_t chunk_count() const { return boxes_.size(); }
  // The box chunk `chunk` is routed by: its AABB grown by kMarginPerExtent (empty stays empty).
  const Box& box(uint32_t chunk) const { return boxes_[chunk]; }
  bool empty(uint32_t chunk) const { return !IsNonEmpty(boxes_[chunk]); }
  size_t node_count() const { return nodes_.size(); }  // 0 when the linear scan is used

  static bool IsNonEmpty(const Box& box) {
    return box[0] <= box[3] && box[1] <= box[4] && box[2] <= box[5];
  }

 private:
  struct Node {
    double box[6];
    uint32_t offset;  // interior: index of the second child (the first follows the node);
                      // leaf: first entry of leaf_chunks_
    uint32_t count;   // chunks in a leaf; 0 for an interior node
  };
  static constexpr uint32_t kLeafChunks = 4;
  static constexpr size_t kGroupRays = 32;
  static constexpr size_t kGroupCandidates = 8;

  // The interval ray of a group of rays: per axis, the range of their origins and of their
  // reciprocal directions, and whether the axis can cull (no ray parallel to it).
  struct GroupRay {
    double origin_lo[3], origin_hi[3], inv_lo[3], inv_hi[3];
    bool cull[3];
    double tnear, tfar;  // the smallest tnear and the largest tfar of the group
  };
  static GroupRay MakeGroupRay(std::span<const Ray> rays, const SlabRay* slabs);
  // False only when no ray of the group can cross `box` by SlabRay::Clip.
  static bool GroupMayCross(const GroupRay& g, const double* box);
  // Every box that a ray of the group may cross (a superset of their routes' chunks), in no set
  // order; false, with `candidates` unspecified, once there are more than kGroupCandidates.
  bool RouteGroup(const GroupRay& g, std::vector<uint32_t>& candidates) const;

  uint32_t Build(uint32_t begin, uint32_t end, std::vector<double>& centres);
  // Appends the entry of each of `chunks` whose routing box the ray `slab` crosses in
  // [tnear, tfar], in the order given.
  void ClipTo(const SlabRay& slab, double tnear, double tfar, std::span<const uint32_t> chunks,
              std::vector<RouteEntry>& out) const;
  // Appends the entries of the ray `slab` over [tnear, tfar], unsorted, in traversal order (the
  // linear scan up to kLinearScanChunks chunks, else the BVH).
  void RouteSlab(const SlabRay& slab, double tnear, double tfar,
                 std::vector<RouteEntry>& out) const;
  void Finish(std::vector<RouteEntry>& out) const;

  std::vector<Box> boxes_;             // routing boxes
  std::vector<uint32_t> non_empty_;    // ids of the non-empty chunks, ascending
  std::vector<Node> nodes_;            // depth-first; empty when the linear scan is used
  std::vector<uint32_t> leaf_chunks_;  // chunk ids in leaf order
};

}  // namespace mortar::raycast
