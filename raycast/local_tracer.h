// One rank's share of DESIGN.md §6 Serve: trace the rays sent here through the consecutive run of
// resident chunks along each ray's route, and say where each one stopped. Rank 0 merges the
// answers with IsNearer and forwards a ray to the owner of its next chunk until kRouteDone.
//
// Results do not depend on how chunks are spread over ranks: every rank routes with the same
// ChunkRouter, traces a chunk with the same window, and stops by the same rule (MayHoldNearer),
// so a ray visits the same chunks in the same order with the same best hit so far.
#pragma once

#include <cstddef>
#include <cstdint>
#include <limits>
#include <memory>
#include <span>
#include <type_traits>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/ray.h"
#include "raycast/chunk_router.h"
#include "raycast/chunk_scene.h"
#include "raycast/embree_device.h"
#include "raycast/rank_scene.h"

namespace mortar::raycast {

inline constexpr uint32_t kRouteDone = std::numeric_limits<uint32_t>::max();

// One ray's state as it travels between ranks (sent over MPI as bytes).
struct TraceItem {
  Ray ray;
  uint32_t ray_index = 0;     // caller's tag, carried through unchanged
  uint32_t cursor = 0;        // index into Route(ray) of the next chunk to trace
  double t_best = kInfinity;  // nearest hit so far (+inf or ray.tfar when none); Intersect only
  uint64_t facet_best = kNoFacet;  // its facet id (kNoFacet when none): the tie rule needs it
};

struct TraceResult {
  uint32_t ray_index = 0;
  // Index of the next route entry still to trace (owned by a chunk not resident here), or
  // kRouteDone when no chunk left on the route may hold a nearer hit (or, Occluded, when occluded).
  uint32_t cursor = kRouteDone;
  uint32_t visits = 0;    // chunks traced here for this ray (rank scene mode: 1 per rank visit)
  uint32_t improved = 0;  // 1 when `hit` is nearer than the item's best [Intersect] / occluded
  Hit hit;                // Intersect: the best hit found here when improved, else a miss.
                          // Occluded: hit.hit = occluded; t and facet keep the miss values.
};

// What a caller that already routed an item tells the tracer instead of routing it again:
// entries[first, first + count) of a flat array are the item's route from its cursor on, up to
// and including the first entry not resident here (or to the route's end).
struct RouteHint {
  uint32_t first = 0;
  uint32_t count = 0;
};

static_assert(std::is_trivially_copyable_v<TraceItem>);
static_assert(std::is_trivially_copyable_v<RouteHint>);
static_assert(std::is_trivially_copyable_v<TraceResult>);

// A route entry may still hold a nearer hit (or one that wins the tie): entry.t_enter <= t_best.
inline bool MayHoldNearer(const RouteEntry& entry, double t_best) {
  return entry.t_enter <= t_best;
}

struct LocalTracerOptions {
  size_t block_rays = 256;  // rays per parallel task (one ChunkScene call)
  // Items routed and traced together in one wave loop; bounds the memory of stored routes.
  size_t batch_items = size_t{1} << 16;
  // Group each wave's rays by chunk (true), or walk each ray's route alone (false: the
  // benchmark's baseline). Both give the same results.
  bool waves = true;
  // Trace each item once through one RankScene over every resident chunk (LocalTracer::Create
  // builds it) instead of chunk by chunk. Agrees with the per-chunk trace on hit/miss and facet
  // except exact ties, which the one traversal breaks by Embree's order rather than IsNearer.
  bool rank_scene = false;
  RankSceneOptions rank_scene_options;
};

class LocalTracer {
 public:
  // scenes[c]: chunk c's scene when resident on this rank, else null; scenes.size() must equal
  // router.chunk_count() (checked by each trace call). Router and scenes must outlive the tracer.
  // Bit-for-bit independence from the chunk distribution needs scenes whose per-ray result does
  // not depend on the other rays of a call: TraceMode::kSingle (packets may break ties otherwise).
  LocalTracer(const ChunkRouter& router, std::vector<const ChunkScene*> scenes,
              LocalTracerOptions options = {});
  ~LocalTracer();
  LocalTracer(const LocalTracer&) = delete;
  LocalTracer& operator=(const LocalTracer&) = delete;

  // As the constructor, and with options.rank_scene builds the RankScene over the resident
  // scenes on `device` (null: the first resident scene's device), framed by the union of every
  // routed chunk's box unless rank_scene_options.frame_box is set. The constructor alone cannot
  // build it, so its trace calls fail with FailedPrecondition in that mode unless no chunk is
  // resident. Errors: scenes.size() != router.chunk_count(), or the Embree build's.
  static absl::StatusOr<std::unique_ptr<LocalTracer>> Create(
      const ChunkRouter& router, std::vector<const ChunkScene*> scenes,
      LocalTracerOptions options = {}, std::shared_ptr<EmbreeDevice> device = nullptr);

  // For each item: recompute its route, then from item.cursor trace resident chunks in entry
  // order, each within [entry.t_enter, min(entry.t_exit, t_best)] (ChunkScene::IntersectWindows),
  // keeping the best hit by IsNearer, and go on to the next entry only while it MayHoldNearer and
  // is resident. result.cursor is then the first non-resident entry that MayHoldNearer, or
  // kRouteDone. An item whose cursor entry is not resident comes back with that cursor and visits
  // 0 (kRouteDone instead when the entry cannot hold a nearer hit or the cursor is past the
  // route). Rays are validated first; results.size() must equal items.size(). Work runs in waves:
  // the active rays grouped by their current chunk, each chunk's rays traced in blocks of
  // block_rays in parallel (tbb::parallel_for, in the caller's task arena).
  absl::Status Intersect(std::span<const TraceItem> items, std::span<TraceResult> results) const;
  // Rank scene mode: an item whose cursor entry is resident and MayHoldNearer is traced once
  // through the RankScene within [entry.t_enter, min(t_best, the largest t_exit of the resident
  // entries from the cursor on)]; result.cursor is then the first non-resident entry after the
  // cursor when it MayHoldNearer the new best, else kRouteDone, and visits is 1. With every
  // non-empty chunk resident an item at cursor 0 is not routed at all: it is traced over its
  // own [tnear, min(tfar, t_best)] and comes back kRouteDone with visits 1.
  //
  // Any hit: as Intersect over each entry's whole window, stopping at the first occluding chunk
  // (cursor kRouteDone, improved 1). item.t_best is ignored.
  absl::Status Occluded(std::span<const TraceItem> items, std::span<TraceResult> results) const;

  // As above, with each item's route given (hints[i] into `entries`) rather than recomputed: the
  // same results, when the hints are what Route gives from each item's cursor on. Ignored in
  // rank scene mode. InvalidArgument when hints.size() != items.size() or a hint leaves `entries`.
  absl::Status Intersect(std::span<const TraceItem> items, std::span<const RouteHint> hints,
                         std::span<const RouteEntry> entries, std::span<TraceResult> results) const;
  absl::Status Occluded(std::span<const TraceItem> items, std::span<const RouteHint> hints,
                        std::span<const RouteEntry> entries, std::span<TraceResult> results) const;

  // One process holding every chunk a ray reaches (tests, the single-process baseline): traces
  // from cursor 0 and returns hits in ray order, `visits` summed. FailedPrecondition when a ray
  // needs a chunk that is not resident.
  absl::Status IntersectAll(std::span<const Ray> rays, std::span<Hit> hits,
                            uint64_t* visits = nullptr) const;
  absl::Status OccludedAll(std::span<const Ray> rays, std::span<uint8_t> occluded,
                           uint64_t* visits = nullptr) const;

  const ChunkRouter& router() const { return router_; }
  bool resident(uint32_t chunk) const { return scenes_[chunk] != nullptr; }
  const LocalTracerOptions& options() const { return options_; }
  const RankScene* rank_scene() const { return rank_scene_.get(); }  // null unless built

 private:
  struct State;  // one item's progress through a call (local_tracer.cc)
  struct Batch;  // the items of one wave loop with their stored routes

  // Items with their route hints (both empty spans: route each item here).
  struct Routed {
    std::span<const RouteHint> hints;
    std::span<const RouteEntry> entries;
  };

  absl::Status Check(std::span<const TraceItem> items, std::span<TraceResult> results,
                     const Routed& routed) const;
  absl::Status Trace(std::span<const TraceItem> items, std::span<TraceResult> results,
                     bool any_hit, const Routed& routed = {}) const;
  // The items, checked already, in one wave loop (or walk): nothing here can fail.
  void TraceBatch(std::span<const TraceItem> items, std::span<TraceResult> results, bool any_hit,
                  const Routed& routed) const;
  void StartBatch(std::span<const TraceItem> items, bool any_hit, const Routed& routed,
                  Batch& batch) const;
  void RunWaves(Batch& batch, bool any_hit) const;
  void RunWalks(Batch& batch, bool any_hit) const;
  void TraceBlock(Batch& batch, const uint32_t* states, size_t n, uint32_t chunk,
                  bool any_hit) const;
  absl::Status TraceAll(std::span<const Ray> rays, Hit* hits, uint8_t* occluded,
                        uint64_t* visits) const;
  // Rank scene mode (local_tracer_rank.cc): items in blocks of block_rays, routed and traced
  // per block in parallel.
  absl::Status TraceRank(std::span<const TraceItem> items, std::span<TraceResult> results,
                         bool any_hit) const;
  void TraceRankBlock(std::span<const TraceItem> items, std::span<TraceResult> results,
                      bool any_hit, absl::Status& status) const;

  const ChunkRouter& router_;
  std::vector<const ChunkScene*> scenes_;
  std::vector<uint32_t> slot_;  // chunk → index among the resident chunks, or kRouteDone
  uint32_t resident_count_ = 0;
  bool all_resident_ = false;  // every non-empty routed chunk is resident
  LocalTracerOptions options_;
  std::unique_ptr<RankScene> rank_scene_;  // rank scene mode only
};

}  // namespace mortar::raycast
