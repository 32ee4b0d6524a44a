// One tracing mode on one failure scene, measured against the f64 reference on the same rays:
// speed, hit/miss disagreement, wrong facets, t and hit-position errors, leaks of aimed rays,
// self-hits of secondary rays with and without the origin offset, degenerate facets hit, and
// resident bytes per facet. The code path is the server's: Scene Chunks, ChunkScene, the chunk
// router and LocalTracer (as mortard at np 1).
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "partition/scene_chunk.h"
#include "raycast/chunk_scene.h"
#include "raycast/embree_device.h"
#include "raycast/reference_tracer.h"
#include "tests/accuracy/accuracy_scenes.h"

namespace mortar::raycast::accuracy {

// A tracing mode as mortard selects it at start-up.
struct TracingMode {
  std::string name;   // a CSV key
  std::string flags;  // the mortard flags that select it
  ChunkSceneOptions scene;
};

// The default (chunk-f32, medium BVH, f64-refined hits, a scene per chunk) first, then one
// change at a time, then the naive pairing of world-f32 with Embree's own hits.
std::vector<TracingMode> AllModes();
TracingMode DefaultMode();
TracingMode ModeNamed(const std::string& name);  // a mode of AllModes(); aborts on a typo

// A scene's chunks and its reference hits, made once and shared by every mode.
struct PreparedScene {
  const AccuracyScene* scene = nullptr;
  std::vector<partition::SceneChunk> chunks;
  std::unique_ptr<ReferenceTracer> reference;
  std::vector<Hit> random_reference;
  std::vector<Hit> aimed_reference;
};
absl::StatusOr<std::unique_ptr<PreparedScene>> Prepare(const AccuracyScene& scene);

struct ErrorStats {
  size_t count = 0;
  double p50 = 0, p99 = 0, max = 0;
};

struct Figures {
  std::string scene, mode;
  std::string flags;  // the mode's mortard flags
  uint64_t facets = 0, chunks = 0;
  size_t rays = 0;
  double mrays_per_s = 0;  // random rays, median over the repeats
  double visits_per_ray = 0;
  size_t disagreements = 0;  // hit where the reference misses, or the other way round
  size_t both_hit = 0;
  size_t wrong_facets = 0;  // of both_hit: another facet, not a tie
  size_t ties = 0;          // of both_hit: another facet that the ray crosses at the same t
  ErrorStats t_error;         // |Δt|·|dir| in metres, over both_hit
  ErrorStats position_error;  // |reported facet at (u, v) − reference hit point|, metres
  // The same over the hits on the reference's facet or a tie (not the wrong facets): the error of
  // the hit point itself, not of which facet a ray grazing a silhouette within an f32 ulp finds.
  ErrorStats position_error_found;
  size_t aimed = 0, leaks = 0;
  size_t secondary = 0;         // secondary rays, one from each hit of a random ray
  size_t self_hits_offset = 0;  // ... that hit their own facet, origin offset (ray_offset.h)
  size_t self_hits_raw = 0;     // ... origin exactly at the hit point
  double self_hit_offset_m = 0;
  size_t degenerate_hits = 0;  // any ray of any kind reporting a zero-area facet
  double bytes_per_facet = 0;

  double disagreement_rate() const { return rays ? double(disagreements) / rays : 0; }
  double wrong_facet_rate() const { return both_hit ? double(wrong_facets) / both_hit : 0; }
  double leak_rate() const { return aimed ? double(leaks) / aimed : 0; }
  double self_hit_offset_rate() const { return secondary ? double(self_hits_offset) / secondary : 0; }
  double self_hit_raw_rate() const { return secondary ? double(self_hits_raw) / secondary : 0; }
};

struct MeasureOptions {
  int repeats = 1;  // timed passes over the random rays; the median is kept
  std::shared_ptr<EmbreeDevice> device;  // null: one made for the call
  // Trace the random rays rounded to f32 (RoundedToF32: what a client sending f32 puts on the
  // wire) while the reference keeps them as given: the f32 path's error on f64 rays.
  bool f32_rays = false;
};

absl::StatusOr<Figures> Measure(const PreparedScene& scene, const TracingMode& mode,
                                const MeasureOptions& options = {});

std::string CsvHeader();
std::string CsvRow(const Figures& f);
std::string Describe(const Figures& f);  // one line for logs and test failures

}  // namespace mortar::raycast::accuracy
