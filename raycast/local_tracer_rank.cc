// LocalTracer's rank scene mode: every resident chunk in one RankScene, so that a ray sent here
// costs one two-level Embree traversal instead of one per chunk. Items are routed and traced
// block by block; no waves, since each ray needs one call whatever its route.
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <utility>

#include "absl/strings/str_cat.h"
#include "common/status_macros.h"
#include "raycast/local_tracer.h"

namespace mortar::raycast {

absl::StatusOr<std::unique_ptr<LocalTracer>> LocalTracer::Create(
    const ChunkRouter& router, std::vector<const ChunkScene*> scenes, LocalTracerOptions options,
    std::shared_ptr<EmbreeDevice> device) {
  if (scenes.size() != router.chunk_count()) {
    return absl::InvalidArgumentError(absl::StrCat(
        "LocalTracer::Create: ", scenes.size(), " scenes for ", router.chunk_count(), " chunks"));
  }
  auto tracer = std::make_unique<LocalTracer>(router, std::move(scenes), options);
  if (!options.rank_scene) return tracer;
  if (device == nullptr) {
    for (const ChunkScene* scene : tracer->scenes_) {
      if (scene != nullptr) {
        device = scene->device();
        break;
      }
    }
  }
  // With nothing resident every item goes back untraced, and no Embree device is needed.
  if (device == nullptr) return tracer;
  RankSceneOptions rank_options = options.rank_scene_options;
  if (!rank_options.frame_box) {
    // Every rank routes with the same boxes, so this frame is the same on every rank.
    Box frame = {kInfinity, kInfinity, kInfinity, -kInfinity, -kInfinity, -kInfinity};
    for (uint32_t c = 0; c < router.chunk_count(); ++c) {
      if (router.empty(c)) continue;
      for (int a = 0; a < 3; ++a) {
        frame[a] = std::min(frame[a], router.box(c)[a]);
        frame[a + 3] = std::max(frame[a + 3], router.box(c)[a + 3]);
      }
    }
    rank_options.frame_box = frame;
  }
  MORTAR_ASSIGN_OR_RETURN(tracer->rank_scene_,
                          RankScene::Create(std::move(device), tracer->scenes_, rank_options));
  return tracer;
}

absl::Status LocalTracer::TraceRank(std::span<const TraceItem> items,
                                    std::span<TraceResult> results, bool any_hit) const {
  const size_t block = options_.block_rays;
  const size_t blocks = (items.size() + block - 1) / block;
  // One status per block: errors are rare, and the first by block order is reported.
  std::vector<absl::Status> status(blocks);
  tbb::parallel_for(tbb::blocked_range<size_t>(0, blocks, 1),
                    [&](const tbb::blocked_range<size_t>& range) {
                      for (size_t b = range.begin(); b != range.end(); ++b) {
                        const size_t first = b * block;
                        const size_t n = std::min(block, items.size() - first);
                        TraceRankBlock(items.subspan(first, n), results.subspan(first, n),
                                       any_hit, status[b]);
                      }
                    });
  for (absl::Status& st : status) MORTAR_RETURN_IF_ERROR(std::move(st));
  return absl::OkStatus();
}

void LocalTracer::TraceRankBlock(std::span<const TraceItem> items, std::span<TraceResult> results,
                                 bool any_hit, absl::Status& status) const {
  const size_t n = items.size();
  std::vector<Ray> rays;
  std::vector<TWindow> windows;
  std::vector<uint32_t> traced;  // item index of each traced ray
  std::vector<uint32_t> after;   // route index of the first non-resident entry after the cursor
  std::vector<double> after_t_enter;
  std::vector<RouteEntry> route;
  rays.reserve(n);
  windows.reserve(n);
  traced.reserve(n);
  after.reserve(n);
  after_t_enter.reserve(n);
  for (size_t i = 0; i < n; ++i) {
    const TraceItem& item = items[i];
    TraceResult& r = results[i];
    r = TraceResult{};
    r.ray_index = item.ray_index;
    const double t_best = any_hit ? kInfinity : item.t_best;
    const Ray& ray = item.ray;
    if (all_resident_ && item.cursor == 0) {
      // Nothing here to hand on: no route is needed, since no geometry lies outside the boxes.
      rays.push_back(ray);
      windows.push_back({ray.tnear, std::min<double>(ray.tfar, t_best)});
      traced.push_back(static_cast<uint32_t>(i));
      after.push_back(kRouteDone);
      after_t_enter.push_back(0);
      continue;
    }
    router_.Route(ray, route);
    if (item.cursor >= route.size()) continue;  // done
    const RouteEntry& entry = route[item.cursor];
    if (!MayHoldNearer(entry, t_best)) continue;  // done
    if (slot_[entry.chunk] == kRouteDone) {
      r.cursor = item.cursor;  // not ours: back untouched
      continue;
    }
    double t_exit = entry.t_exit;
    uint32_t next = kRouteDone;
    for (size_t k = item.cursor + 1; k < route.size(); ++k) {
      if (slot_[route[k].chunk] != kRouteDone) {
        t_exit = std::max(t_exit, route[k].t_exit);
      } else if (next == kRouteDone) {
        next = static_cast<uint32_t>(k);
      }
    }
    rays.push_back(ray);
    windows.push_back({entry.t_enter, std::min(t_exit, t_best)});
    traced.push_back(static_cast<uint32_t>(i));
    after.push_back(next);
    after_t_enter.push_back(next == kRouteDone ? 0 : route[next].t_enter);
  }
  if (rays.empty()) return;
  if (rank_scene_ == nullptr) {
    status = absl::InternalError("LocalTracer: a resident chunk but no rank scene");
    return;
  }
  std::vector<Hit> hits(any_hit ? 0 : rays.size());
  std::vector<uint8_t> occluded(any_hit ? rays.size() : 0);
  status = any_hit ? rank_scene_->OccludedWindows(rays.data(), windows.data(), rays.size(),
                                                  occluded.data())
                   : rank_scene_->IntersectWindows(rays.data(), windows.data(), rays.size(),
                                                   hits.data());
  if (!status.ok()) return;
  for (size_t j = 0; j < rays.size(); ++j) {
    const TraceItem& item = items[traced[j]];
    TraceResult& r = results[traced[j]];
    r.visits = 1;
    double t_best = kInfinity;
    if (any_hit) {
      if (occluded[j]) {
        r.improved = 1;
        r.hit.hit = true;
        continue;  // cursor kRouteDone
      }
    } else {
      t_best = item.t_best;
      if (hits[j].hit && IsNearer(hits[j].t, hits[j].facet, item.t_best, item.facet_best)) {
        r.hit = hits[j];
        r.improved = 1;
        t_best = hits[j].t;
      }
    }
    r.cursor = after[j] != kRouteDone && after_t_enter[j] <= t_best ? after[j] : kRouteDone;
  }
}

}  // namespace mortar::raycast
