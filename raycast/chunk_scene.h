// One Scene Chunk as an Embree scene: f32 vertices rebased to the chunk's own origin, one
// triangle geometry, and trace entry points that take and return f64 origins and t.
#pragma once

#include <embree3/rtcore.h>

#include <array>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/ray.h"
#include "partition/scene_chunk.h"
#include "raycast/chunk_halo.h"
#include "raycast/embree_device.h"
#include "raycast/ray_box.h"
#include "raycast/reference_tracer.h"

namespace mortar::raycast {

enum class BuildQuality { kLow, kMedium, kHigh };

RTCBuildQuality ToRtc(BuildQuality quality);

// The frame origin of a scene over `box`: its centre rounded to a multiple of a power of two
// about 1/256 of its largest extent, so that the origin has few significant bits (and frame
// origins of nested boxes differ by values that f32 often holds exactly).
std::array<double, 3> FrameOrigin(const Box& box);

// Where the f32 vertices are measured from. kWorld exists only so that tests and benchmarks can
// show what rebasing buys: at UTM coordinates f32 world positions are off by a quarter metre.
enum class SceneFrame { kChunk, kWorld };

// The origin of the f32 frame of a scene over `box` (FrameOrigin, or the world origin), and the
// largest |coordinate| that frame holds inside the box: f32 rounding errors of the scene's
// vertices and of the rays it is given are half an ulp of it.
std::array<double, 3> SceneFrameOrigin(const Box& box, SceneFrame frame);
double FrameReach(const Box& box, SceneFrame frame);

// How rays reach Embree: one at a time (rtcIntersect1) or in packets of 16 (rtcIntersect16).
enum class TraceMode { kSingle, kPacket16 };

struct ChunkSceneOptions {
  BuildQuality quality = BuildQuality::kMedium;
  bool robust = false;   // RTC_SCENE_FLAG_ROBUST: no cracks on shared edges, a little slower
  bool compact = false;  // RTC_SCENE_FLAG_COMPACT: about half the BVH memory, a little slower
  // Recomputes t, u, v of each Embree hit in f64 against the hit facet's f64 vertices, so that t
  // carries f64 accuracy; Embree's f32 values are kept where the refinement is ill-conditioned.
  bool refine_hits = true;
  SceneFrame frame = SceneFrame::kChunk;
  TraceMode mode = TraceMode::kSingle;
  // Closes the cracks at chunk seams (chunk_halo.h): the halo facets given to Create, the
  // neighbours' facets around this chunk's seams, join the chunk's own in its Embree scene, so a
  // seam edge is an interior edge of one robust f32 scene. Slivers too thin for f32 are also
  // tested in f64 (chunk_slivers.cc). Pair it with `robust`, which closes the edges inside a scene.
  bool seam_test = false;
};

// Memory a scene keeps resident, by owner.
struct ResidentBytes {
  uint64_t embree = 0;        // BVH and Embree's own allocations, from the device's monitor
  uint64_t vertices_f32 = 0;  // the rebased f32 vertex buffer (with its 16-byte load padding)
  uint64_t indices = 0;       // an index buffer copy; 0 when the chunk's facets are shared
  uint64_t facet_map = 0;  // Embree primitive → local facet, only when degenerates were skipped
  uint64_t chunk = 0;      // the SceneChunk itself: f64 vertices, facets, global ids
  uint64_t seams = 0;      // the halo's f64 and f32 facets and the f64 slivers (seam_test)
  uint64_t total() const { return embree + vertices_f32 + indices + facet_map + chunk + seams; }
};

// Each ray is clipped in f64 to the chunk's box (grown by a margin of a few hundred f32 ulps),
// its origin moved to the clipped entry and rebased to the chunk origin before the single rounding
// to f32, and its direction scaled by a power of two; hits come back as f64 world t, global facet
// ids and f64 normals, so neither the distance a ray travelled nor the UTM offset costs accuracy.
class ChunkScene {
 public:
  // Builds and commits the scene. `chunk` must outlive the scene: its local facets are shared
  // with Embree as the index buffer (unless degenerate facets had to be skipped) and its f64
  // vertices give the normals and refined hits. Degenerate facets (zero f64 cross product) are
  // left out, so they are never reported. Errors name the chunk header and the bad facet.
  // `halo` (SelectHalo / BuildHalos) joins the scene with options.seam_test, and is dropped
  // otherwise; its hits report the halo facet's global id, as its own chunk would.
  static absl::StatusOr<std::unique_ptr<ChunkScene>> Create(std::shared_ptr<EmbreeDevice> device,
                                                            const partition::SceneChunk& chunk,
                                                            const ChunkSceneOptions& options = {},
                                                            std::vector<HaloFacet> halo = {});

  ~ChunkScene();
  ChunkScene(const ChunkScene&) = delete;
  ChunkScene& operator=(const ChunkScene&) = delete;

  // Closest hit of each ray within its [tnear, tfar]. The rays must be valid (IsValidRay): the
  // server checks them where they enter, and debug builds check them here again. Thread-safe;
  // single-threaded per call.
  void Intersect(const Ray* rays, size_t n, Hit* hits) const;
  // Any hit within [tnear, tfar]: occluded[i] = 1 or 0.
  void Occluded(const Ray* rays, size_t n, uint8_t* occluded) const;

  // As above within windows[i] as well, e.g. the router's clip of each ray to this chunk's AABB
  // (no NaN bound). The window is widened by this scene's margin (since hits exactly at a clipped
  // bound are not guaranteed in f32) but never past the ray's own [tnear, tfar].
  void IntersectWindows(const Ray* rays, const TWindow* windows, size_t n, Hit* hits) const;
  void OccludedWindows(const Ray* rays, const TWindow* windows, size_t n,
                       uint8_t* occluded) const;

  const Box& bounds() const { return bounds_; }  // of the chunk's vertices (world, f64)
  const std::array<double, 3>& frame_origin() const { return origin_; }
  double margin() const { return margin_; }  // world units each box side grew
  double frame_reach() const { return reach_; }  // FrameReach(bounds(), options().frame)
  uint64_t facet_count() const { return chunk_.facet_count(); }
  uint64_t degenerate_count() const { return degenerate_count_; }  // facets left out
  const ChunkSceneOptions& options() const { return options_; }
  ResidentBytes resident_bytes() const { return resident_; }
  double BytesPerFacet() const;
  RTCScene rtc_scene() const { return scene_; }
  const std::shared_ptr<EmbreeDevice>& device() const { return device_; }
  const Box& widened_bounds() const { return widened_; }  // bounds() grown by margin()
  uint64_t prim_count() const { return prim_count_; }      // facets Embree holds
  uint64_t seam_facet_count() const;                       // halo facets and slivers
  uint64_t halo_count() const { return halo_.size(); }     // 0 without seam_test

  // The facet slot of an Embree hit (a local facet, or facet_count() + its halo index), two cache
  // prefetches (the facet's indices and global id, then its f64 vertices) to issue over a block
  // of hits before finishing them, and the f64 refinement and normal of one hit. `t_embree` is
  // Embree's t mapped to world t, kept where the refinement is ill-conditioned; `ray` is the
  // caller's world ray.
  uint32_t LocalFacet(unsigned geom, unsigned prim) const {
    if (geom == kHaloGeometry) return static_cast<uint32_t>(chunk_.facet_count()) + prim;
    return prim_to_local_.empty() ? prim : prim_to_local_[prim];
  }
  // Inline on purpose: out of line, GCC judges a function of prefetches alone pure and deletes
  // the calls (measured: FinishHit then stalled on every facet, 15 % of a camera run).
  [[gnu::always_inline]] void PrefetchFacet(uint32_t slot) const {
    const uint64_t nf = chunk_.facet_count();
    if (slot < nf) {
      __builtin_prefetch(chunk_.facets.data() + 3 * static_cast<uint64_t>(slot));
      __builtin_prefetch(chunk_.global_ids.data() + slot);
    } else {
      __builtin_prefetch(halo_.data() + (slot - nf));
    }
  }
  [[gnu::always_inline]] void PrefetchVertices(uint32_t slot) const {
    if (slot >= chunk_.facet_count()) return;  // the halo facet's own lines hold them
    const uint32_t* f = chunk_.facets.data() + 3 * static_cast<uint64_t>(slot);
    for (int k = 0; k < 3; ++k) {
      __builtin_prefetch(chunk_.xyz.data() + 3 * static_cast<uint64_t>(f[k]));
    }
  }
  void FinishHit(const Ray& ray, double t_embree, uint32_t slot, float u, float v,
                 Hit& hit) const;

 private:
  static constexpr unsigned kHaloGeometry = 1;  // the own facets are geometry 0
  struct PendingHit;  // an Embree hit waiting for its f64 facet data (chunk_trace.cc)

  ChunkScene(std::shared_ptr<EmbreeDevice> device, const partition::SceneChunk& chunk,
             const ChunkSceneOptions& options, std::vector<HaloFacet> halo);
  absl::Status Build();
  absl::Status AttachHalo(const std::string& where);
  // The facet's three f64 vertices, for a local facet or a halo slot.
  void FacetVertices(uint32_t slot, const double* v[3]) const;
  // Debug builds: the rays are valid and no window bound is NaN.
  void DebugCheck(const Ray* rays, const TWindow* windows, size_t n) const;
  bool Prepare(const Ray& ray, const TWindow* window, FrameRay& p) const;
  PendingHit MakePending(size_t ray, const FrameRay& p, float t_local, unsigned geom,
                         unsigned prim, float u, float v) const;
  void FinishHits(const Ray* rays, const PendingHit* pending, size_t count, Hit* hits) const;
  // Up to 16 rays from rays[next] on that reach the box, as a packet (inactive lanes benign);
  // `reset(i)` marks ray i a miss first. Returns the active lanes; index[l] is lane l's ray.
  template <typename Reset>
  int FillPacket16(const Ray* rays, const TWindow* windows, size_t n, size_t& next, Reset reset,
                   FrameRay* prepared, size_t* index, int* valid, RTCRay16& packet) const;
  void IntersectSingle(const Ray* rays, const TWindow* windows, size_t n, Hit* hits) const;
  void OccludedSingle(const Ray* rays, const TWindow* windows, size_t n, uint8_t* occluded) const;
  void IntersectPacket16(const Ray* rays, const TWindow* windows, size_t n, Hit* hits) const;
  void OccludedPacket16(const Ray* rays, const TWindow* windows, size_t n,
                        uint8_t* occluded) const;
  // seam_test (chunk_slivers.cc): finds the slivers and builds their f64 BVH; after Embree,
  // replaces a hit (or a miss) by a nearer sliver hit within the same clipped window, or marks
  // a ray occluded by a sliver.
  absl::Status BuildSlivers();
  void IntersectSlivers(const Ray* rays, const TWindow* windows, size_t n, Hit* hits) const;
  void OccludedSlivers(const Ray* rays, const TWindow* windows, size_t n, uint8_t* occluded) const;

  std::shared_ptr<EmbreeDevice> device_;
  const partition::SceneChunk& chunk_;
  const ChunkSceneOptions options_;
  Box bounds_{};
  Box widened_{};  // bounds_ grown by margin_: rays are clipped to it before tracing
  std::array<double, 3> origin_{};
  double reach_ = 0;
  double margin_ = 0;
  std::vector<float> vertices_;          // 3 per vertex relative to origin_, plus one pad float
  std::vector<uint32_t> indices_;        // only when degenerate facets were skipped
  std::vector<uint32_t> prim_to_local_;  // likewise; empty means primID == local facet
  uint64_t degenerate_count_ = 0;
  uint64_t prim_count_ = 0;  // facets Embree holds; none means every ray misses
  RTCScene scene_ = nullptr;
  // seam_test only.
  std::vector<HaloFacet> halo_;            // neighbours' facets around the seams, by id
  std::vector<float> halo_vertices_;       // their f32 vertices relative to origin_, 9 per facet
  std::vector<uint32_t> halo_indices_;     // 0, 1, 2, ...: Embree needs an index buffer
  std::unique_ptr<ReferenceTracer> slivers_;  // f64 slivers; reports local facet indices
  uint64_t sliver_count_ = 0;
  ResidentBytes resident_;
};

}  // namespace mortar::raycast
