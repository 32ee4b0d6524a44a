// One rank's resident Scene Chunks as one two-level Embree scene: a top-level BVH over one
// instance per chunk, each instancing the chunk's own committed ChunkScene, so that a ray crosses
// every resident chunk in one traversal instead of one Embree call per chunk.
//
// Frames: the top level is measured from a rank origin (FrameOrigin of the union of the chunk
// boxes, f64, or of a given frame box); each instance is the translation (chunk frame origin -
// rank origin) in f32, exact whenever the chunk is no smaller than about 2^-16 of the frame's
// extent. A ray is prepared in f64 as ChunkScene prepares it: its origin moved to where it enters
// the (widened) frame box and rebased to the rank origin before one rounding to f32, direction
// scaled by a power of two; the window and the union of the resident boxes only set Embree's
// tnear and tfar. The origin is snapped to a grid on which every instance's org - translation is
// exact: all chunks see the ray from the same world point, so seams between chunks are as tight
// as inside one scene.
// Every hit is finished by the hit chunk's own ChunkScene::FinishHit, so t, u, v and the normal
// carry the same f64 refinement as a per-chunk trace.
#pragma once

#include <embree3/rtcore.h>

#include <array>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <optional>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/ray.h"
#include "raycast/chunk_scene.h"
#include "raycast/embree_device.h"
#include "raycast/ray_box.h"

namespace mortar::raycast {

// Flags of the top-level scene (the chunk scenes keep their own).
struct RankSceneOptions {
  BuildQuality quality = BuildQuality::kMedium;
  bool robust = false;   // RTC_SCENE_FLAG_ROBUST on the top-level traversal
  bool compact = false;  // RTC_SCENE_FLAG_COMPACT on the top-level BVH
  // The box the rank frame (origin, origin grid, where a traced ray starts) is taken from; by
  // default the union of the resident chunks. LocalTracer passes the union of every routed
  // chunk, the same on every rank, so that each ray reaches Embree as the same f32 ray whatever
  // the chunk distribution, and each facet's hit test comes out the same everywhere.
  std::optional<Box> frame_box;
};

class RankScene {
 public:
  // Builds and commits the top-level scene over `resident` (null entries and chunk scenes with
  // no Embree primitives are skipped; an empty set gives a scene every ray misses). Each chunk
  // scene must be on `device` and outlive this scene. Nothing is registered on the device; its
  // error is checked after every commit.
  static absl::StatusOr<std::unique_ptr<RankScene>> Create(
      std::shared_ptr<EmbreeDevice> device, std::vector<const ChunkScene*> resident,
      const RankSceneOptions& options = {});

  ~RankScene();
  RankScene(const RankScene&) = delete;
  RankScene& operator=(const RankScene&) = delete;

  // As the ChunkScene entry points of the same names, over every instanced chunk at once: rays
  // validated first, windows soft (widened by margin()), the ray's [tnear, tfar] hard.
  // Thread-safe; single-threaded per call; one rtcIntersect1 / rtcOccluded1 per ray.
  absl::Status Intersect(const Ray* rays, size_t n, Hit* hits) const;
  absl::Status Occluded(const Ray* rays, size_t n, uint8_t* occluded) const;
  absl::Status IntersectWindows(const Ray* rays, const TWindow* windows, size_t n, Hit* hits) const;
  absl::Status OccludedWindows(const Ray* rays, const TWindow* windows, size_t n,
                               uint8_t* occluded) const;

  const Box& bounds() const { return bounds_; }  // union of the instanced chunks' bounds
  const Box& frame_box() const { return frame_widened_; }  // the frame box as widened
  const std::array<double, 3>& origin() const { return origin_; }
  // World units the union box grows by: the largest chunk margin, or 2^-16 of the rank frame's
  // reach when that is larger, so that every chunk's own widened box lies inside it.
  double margin() const { return margin_; }
  size_t instance_count() const { return chunks_.size(); }
  // Instances whose translation is not a multiple of the origin grid (a chunk smaller than about
  // 2^-16 of the rank's extent): their f32 origins round once more, so seams may crack there.
  size_t inexact_translations() const { return inexact_; }
  uint64_t embree_bytes() const { return embree_bytes_; }  // the top level's own BVH
  RTCScene rtc_scene() const { return scene_; }

 private:
  struct PendingHit;  // an Embree hit waiting for its chunk's f64 facet data (rank_scene.cc)

  RankScene(std::shared_ptr<EmbreeDevice> device, std::vector<const ChunkScene*> chunks,
            const RankSceneOptions& options);
  absl::Status Build();
  absl::Status Trace(const Ray* rays, const TWindow* windows, size_t n, Hit* hits,
                     uint8_t* occluded) const;
  bool Prepare(const Ray& ray, const TWindow* window, FrameRay& p) const;
  void FinishHits(const Ray* rays, const PendingHit* pending, size_t count, Hit* hits) const;

  std::shared_ptr<EmbreeDevice> device_;
  std::vector<const ChunkScene*> chunks_;  // instance geomID → chunk scene (not owned)
  const RankSceneOptions options_;
  Box bounds_{};
  Box widened_{};        // bounds_ grown by margin_: rays that miss it are not traced
  Box frame_widened_{};  // the frame box grown by 2^-16 of its reach: traced rays start on it
  std::array<double, 3> origin_{};
  double margin_ = 0;
  double grid_ = 0;  // traced origins are multiples of this (see Build)
  double snap_ = 0;  // PrepareFrameRay's snap for grid_
  size_t inexact_ = 0;
  uint64_t embree_bytes_ = 0;
  RTCScene scene_ = nullptr;
};

}  // namespace mortar::raycast
