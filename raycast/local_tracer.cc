// The wave loop: route every item once, keep the run of resident chunks each one may still
// visit, then repeatedly group the active rays by their current chunk and trace every group in
// parallel blocks, so that each chunk's BVH is walked by many rays at once.
#include "raycast/local_tracer.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <utility>

#include "absl/strings/str_cat.h"
#include "common/check.h"
#include "common/status_macros.h"

namespace mortar::raycast {
namespace {

// Items routed by one task; each such block keeps its routes in its own arena.
constexpr size_t kRouteBlock = 1024;

}  // namespace

struct LocalTracer::State {
  const RouteEntry* run = nullptr;  // the resident entries from the item's cursor on
  uint32_t run_len = 0;
  uint32_t pos = 0;             // next entry of `run` to trace
  uint32_t after = kRouteDone;  // route index of the non-resident entry that ends the run
  double after_t_enter = 0;
  double t_best = kInfinity;
  uint64_t facet_best = kNoFacet;
  uint32_t visits = 0;
  bool found = false;
  bool done = false;
  uint32_t cursor = kRouteDone;  // the result's cursor, once done
  Hit best;
};

struct LocalTracer::Batch {
  std::span<const TraceItem> items;
  std::vector<State> states;
  std::vector<std::vector<RouteEntry>> arenas;  // one per route block; owns every State::run
};

LocalTracer::LocalTracer(const ChunkRouter& router, std::vector<const ChunkScene*> scenes,
                         LocalTracerOptions options)
    : router_(router), scenes_(std::move(scenes)), options_(options) {
  MORTAR_CHECK(scenes_.size() == router_.chunk_count());
  options_.block_rays = std::max<size_t>(options_.block_rays, 1);
  options_.batch_items = std::clamp<size_t>(options_.batch_items, 1, size_t{1} << 30);
  resident_index_.assign(scenes_.size(), kNotResident);
  for (uint32_t c = 0; c < scenes_.size(); ++c) {
    if (scenes_[c] != nullptr) resident_index_[c] = resident_count_++;
  }
}

void LocalTracer::DebugCheck(std::span<const TraceItem> items, const Routed& routed) const {
  if (!MORTAR_DCHECK_IS_ON) return;
  for (const RouteHint& h : routed.hints) {
    MORTAR_DCHECK(uint64_t{h.first} + h.count <= routed.entries.size());
  }
  // The windows given to the chunk scenes come from these (or from Route, never NaN).
  for (const RouteEntry& e : routed.entries) {
    MORTAR_DCHECK(!std::isnan(e.t_enter) && !std::isnan(e.t_exit));
    MORTAR_DCHECK(e.chunk < scenes_.size());
  }
  for (const TraceItem& item : items) {
    MORTAR_DCHECK(IsValidRay(item.ray));
    MORTAR_DCHECK(!std::isnan(item.t_best));
  }
}

absl::Status LocalTracer::Intersect(std::span<const TraceItem> items,
                                    std::span<const RouteHint> hints,
                                    std::span<const RouteEntry> entries,
                                    std::span<TraceResult> results) const {
  Trace(items, results, Query::kIntersect, Routed{hints, entries});
  return absl::OkStatus();
}

absl::Status LocalTracer::Occluded(std::span<const TraceItem> items,
                                   std::span<const RouteHint> hints,
                                   std::span<const RouteEntry> entries,
                                   std::span<TraceResult> results) const {
  Trace(items, results, Query::kOccluded, Routed{hints, entries});
  return absl::OkStatus();
}

void LocalTracer::Trace(std::span<const TraceItem> items, std::span<TraceResult> results,
                        Query query, const Routed& routed) const {
  MORTAR_CHECK(items.size() == results.size());
  MORTAR_CHECK(routed.hints.empty() || routed.hints.size() == items.size());
  DebugCheck(items, routed);
  for (size_t first = 0; first < items.size(); first += options_.batch_items) {
    const size_t n = std::min(options_.batch_items, items.size() - first);
    const Routed part{routed.hints.empty() ? routed.hints : routed.hints.subspan(first, n),
                      routed.entries};
    TraceBatch(items.subspan(first, n), results.subspan(first, n), query, part);
  }
}

void LocalTracer::TraceBatch(std::span<const TraceItem> items, std::span<TraceResult> results,
                             Query query, const Routed& routed) const {
  Batch batch;
  StartBatch(items, query, routed, batch);
  if (options_.waves) {
    RunWaves(batch, query);
  } else {
    RunWalks(batch, query);
  }
  for (size_t i = 0; i < items.size(); ++i) {
    const State& s = batch.states[i];
    TraceResult& r = results[i];
    r.ray_index = items[i].ray_index;
    r.cursor = s.cursor;
    r.visits = s.visits;
    r.found = s.found ? 1 : 0;
    r.hit = query == Query::kIntersect && s.found ? s.best : Hit{};
  }
}

void LocalTracer::StartBatch(std::span<const TraceItem> items, Query query, const Routed& routed,
                             Batch& batch) const {
  batch.items = items;
  batch.states.assign(items.size(), State{});
  batch.arenas.resize((items.size() + kRouteBlock - 1) / kRouteBlock);
  tbb::parallel_for(size_t{0}, batch.arenas.size(), [&](size_t b) {
    std::vector<RouteEntry> route;
    std::vector<RouteEntry>& arena = batch.arenas[b];
    std::vector<uint32_t> offsets;
    const size_t first = b * kRouteBlock, last = std::min(items.size(), first + kRouteBlock);
    for (size_t i = first; i < last; ++i) {
      const TraceItem& item = items[i];
      State& s = batch.states[i];
      if (query == Query::kIntersect) {
        s.t_best = item.t_best;
        s.facet_best = item.facet_best;
      }
      offsets.push_back(static_cast<uint32_t>(arena.size()));
      // The route from the item's cursor on: given, or computed here; `base` is the route index
      // of its entry 0.
      std::span<const RouteEntry> path;
      size_t k = 0, base = 0;
      if (routed.hints.empty()) {
        router_.Route(item.ray, route);
        path = route;
        k = item.cursor;
      } else {
        const RouteHint& h = routed.hints[i];
        path = routed.entries.subspan(h.first, h.count);
        base = item.cursor;
      }
      // The run ends at the first entry that is not resident or cannot hold a nearer hit even
      // now; entries past one that cannot hold one cannot either (the route is sorted).
      const size_t start = k;
      while (k < path.size() && resident_index_[path[k].chunk] != kNotResident &&
             MayHoldNearer(path[k], s.t_best)) {
        arena.push_back(path[k++]);
      }
      s.run_len = static_cast<uint32_t>(k - std::min(start, k));
      if (k < path.size() && resident_index_[path[k].chunk] == kNotResident &&
          MayHoldNearer(path[k], s.t_best)) {
        s.after = static_cast<uint32_t>(base + k);
        s.after_t_enter = path[k].t_enter;
      }
      if (s.run_len == 0) {
        s.done = true;
        s.cursor = s.after;
      }
    }
    for (size_t i = first; i < last; ++i) batch.states[i].run = arena.data() + offsets[i - first];
  });
}

void LocalTracer::TraceBlock(Batch& batch, const uint32_t* states, size_t n, uint32_t chunk,
                             Query query) const {
  // Per-thread buffers, grown to the largest block and reused: a block costs no allocation.
  struct Scratch {
    std::vector<Ray> rays;
    std::vector<TWindow> windows;
    std::vector<Hit> hits;
    std::vector<uint8_t> occluded;
  };
  thread_local Scratch scratch;
  if (scratch.rays.size() < n) {
    scratch.rays.resize(n);
    scratch.windows.resize(n);
    scratch.hits.resize(n);
    scratch.occluded.resize(n);
  }
  Ray* rays = scratch.rays.data();
  TWindow* windows = scratch.windows.data();
  Hit* hits = scratch.hits.data();
  uint8_t* occluded = scratch.occluded.data();
  for (size_t j = 0; j < n; ++j) {
    const State& s = batch.states[states[j]];
    const RouteEntry& e = s.run[s.pos];
    rays[j] = batch.items[states[j]].ray;
    windows[j] = {e.t_enter, query == Query::kOccluded ? e.t_exit : std::min(e.t_exit, s.t_best)};
  }
  if (query == Query::kOccluded) {
    scenes_[chunk]->OccludedWindows(rays, windows, n, occluded);
  } else {
    scenes_[chunk]->IntersectWindows(rays, windows, n, hits);
  }
  for (size_t j = 0; j < n; ++j) {
    State& s = batch.states[states[j]];
    ++s.visits;
    ++s.pos;
    if (query == Query::kOccluded) {
      if (occluded[j]) {
        s.found = true;
        s.done = true;
        s.cursor = kRouteDone;
        continue;
      }
    } else if (hits[j].hit && IsNearer(hits[j].t, hits[j].facet, s.t_best, s.facet_best)) {
      s.best = hits[j];
      s.t_best = hits[j].t;
      s.facet_best = hits[j].facet;
      s.found = true;
    }
    if (s.pos < s.run_len && MayHoldNearer(s.run[s.pos], s.t_best)) continue;
    s.done = true;
    s.cursor = s.after != kRouteDone && s.after_t_enter <= s.t_best ? s.after : kRouteDone;
  }
}

void LocalTracer::RunWaves(Batch& batch, Query query) const {
  std::vector<uint32_t> active, order, counts(resident_count_ + 1);
  for (uint32_t i = 0; i < batch.states.size(); ++i) {
    if (!batch.states[i].done) active.push_back(i);
  }
  struct Task {
    size_t begin, n;
    uint32_t chunk;
  };
  std::vector<Task> tasks;
  while (!active.empty()) {
    // Counting sort of the active rays by the resident slot of their current chunk.
    std::fill(counts.begin(), counts.end(), 0);
    for (uint32_t i : active) {
      const State& s = batch.states[i];
      ++counts[resident_index_[s.run[s.pos].chunk] + 1];
    }
    for (size_t k = 1; k < counts.size(); ++k) counts[k] += counts[k - 1];
    order.resize(active.size());
    std::vector<uint32_t> fill(counts.begin(), counts.end() - 1);
    for (uint32_t i : active) {
      const State& s = batch.states[i];
      order[fill[resident_index_[s.run[s.pos].chunk]]++] = i;
    }
    tasks.clear();
    for (size_t g = 0; g + 1 < counts.size(); ++g) {
      for (size_t b = counts[g]; b < counts[g + 1]; b += options_.block_rays) {
        const State& s = batch.states[order[b]];
        tasks.push_back(
            {b, std::min<size_t>(options_.block_rays, counts[g + 1] - b), s.run[s.pos].chunk});
      }
    }
    tbb::parallel_for(
        tbb::blocked_range<size_t>(0, tasks.size(), 1),
        [&](const tbb::blocked_range<size_t>& range) {
          for (size_t t = range.begin(); t != range.end(); ++t) {
            const Task& task = tasks[t];
            TraceBlock(batch, order.data() + task.begin, task.n, task.chunk, query);
          }
        });
    active.erase(std::remove_if(active.begin(), active.end(),
                                [&](uint32_t i) { return batch.states[i].done; }),
                 active.end());
  }
}

void LocalTracer::RunWalks(Batch& batch, Query query) const {
  const size_t n = batch.states.size(), block = options_.block_rays;
  tbb::parallel_for(
      tbb::blocked_range<size_t>(0, (n + block - 1) / block, 1),
      [&](const tbb::blocked_range<size_t>& range) {
        for (size_t b = range.begin(); b != range.end(); ++b) {
          for (auto i = static_cast<uint32_t>(b * block); i < std::min(n, (b + 1) * block); ++i) {
            State& s = batch.states[i];
            while (!s.done) TraceBlock(batch, &i, 1, s.run[s.pos].chunk, query);
          }
        }
      });
}

// A block's rays on their way through their routes: each one's resident run and progress, the
// gather buffers of one chunk call, and the wave's grouping. Per thread, reused across blocks.
struct LocalTracer::WholeBlock {
  struct Lane {
    uint32_t run_begin = 0;       // into `entries`
    uint32_t run_len = 0;         // the route's entries up to the first non-resident one
    uint32_t pos = 0;             // next entry of the run to trace
    uint32_t after = kRouteDone;  // route index of the non-resident entry that ends the run
    double t_best = kInfinity;
    uint64_t facet_best = kNoFacet;
  };
  std::vector<RouteEntry> route, entries;
  std::vector<Lane> lanes;
  std::vector<uint32_t> active, order, next;
  std::vector<uint32_t> chunks, counts;  // a wave's distinct chunks and their ray counts
  std::vector<Ray> rays;
  std::vector<TWindow> windows;
  std::vector<Hit> hits;
  std::vector<uint8_t> occluded;
};

absl::Status LocalTracer::TraceWholeBlock(std::span<const Ray> rays, size_t first, size_t n,
                                          Query query, Hit* hits, uint8_t* occluded,
                                          uint64_t& visits) const {
  thread_local WholeBlock b;
  b.entries.clear();
  b.lanes.assign(n, WholeBlock::Lane{});
  b.active.clear();
  for (size_t j = 0; j < n; ++j) {
    const Ray& ray = rays[first + j];
    WholeBlock::Lane& lane = b.lanes[j];
    lane.t_best = ray.tfar;
    if (query == Query::kIntersect) {
      SetMiss(hits[first + j]);
    } else {
      occluded[first + j] = 0;
    }
    router_.Route(ray, b.route);
    lane.run_begin = static_cast<uint32_t>(b.entries.size());
    size_t k = 0;
    while (k < b.route.size() && resident_index_[b.route[k].chunk] != kNotResident) {
      b.entries.push_back(b.route[k++]);
    }
    lane.run_len = static_cast<uint32_t>(k);
    if (k < b.route.size()) lane.after = static_cast<uint32_t>(k);
    if (lane.run_len > 0 && MayHoldNearer(b.entries[lane.run_begin], lane.t_best)) {
      b.active.push_back(static_cast<uint32_t>(j));
    }
  }
  // Waves: the active rays grouped by the chunk of their current entry (ascending lane order
  // within a group), each group traced in one chunk call.
  while (!b.active.empty()) {
    b.chunks.clear();
    b.counts.clear();
    auto chunk_of = [&](uint32_t j) {
      const WholeBlock::Lane& lane = b.lanes[j];
      return b.entries[lane.run_begin + lane.pos].chunk;
    };
    size_t last = 0;  // index in `chunks` of the previous ray's chunk: neighbours mostly share it
    for (uint32_t j : b.active) {
      const uint32_t c = chunk_of(j);
      if (b.chunks.empty() || b.chunks[last] != c) {
        last = std::find(b.chunks.begin(), b.chunks.end(), c) - b.chunks.begin();
        if (last == b.chunks.size()) {
          b.chunks.push_back(c);
          b.counts.push_back(0);
        }
      }
      ++b.counts[last];
    }
    // Without waves each ray walks alone: one group a ray.
    const bool walk = !options_.waves;
    b.order.resize(b.active.size());
    if (b.chunks.size() == 1 || walk) {
      std::copy(b.active.begin(), b.active.end(), b.order.begin());
    } else {
      // Counting sort by the group's index, groups in order of first appearance.
      std::vector<uint32_t>& start = b.next;
      start.assign(b.chunks.size(), 0);
      for (size_t g = 1; g < b.chunks.size(); ++g) start[g] = start[g - 1] + b.counts[g - 1];
      last = 0;
      for (uint32_t j : b.active) {
        const uint32_t c = chunk_of(j);
        if (b.chunks[last] != c)
          last = std::find(b.chunks.begin(), b.chunks.end(), c) - b.chunks.begin();
        b.order[start[last]++] = j;
      }
    }
    b.active.clear();
    for (size_t g0 = 0; g0 < b.order.size();) {
      const uint32_t chunk = chunk_of(b.order[g0]);
      size_t g1 = g0 + 1;
      if (!walk) {
        while (g1 < b.order.size() && chunk_of(b.order[g1]) == chunk) ++g1;
      }
      const size_t m = g1 - g0;
      if (b.rays.size() < m) {
        b.rays.resize(m);
        b.windows.resize(m);
        b.hits.resize(m);
        b.occluded.resize(m);
      }
      for (size_t k = 0; k < m; ++k) {
        const WholeBlock::Lane& lane = b.lanes[b.order[g0 + k]];
        const RouteEntry& e = b.entries[lane.run_begin + lane.pos];
        b.rays[k] = rays[first + b.order[g0 + k]];
        b.windows[k] = {e.t_enter,
                        query == Query::kOccluded ? e.t_exit : std::min(e.t_exit, lane.t_best)};
      }
      if (query == Query::kOccluded) {
        scenes_[chunk]->OccludedWindows(b.rays.data(), b.windows.data(), m, b.occluded.data());
      } else {
        scenes_[chunk]->IntersectWindows(b.rays.data(), b.windows.data(), m, b.hits.data());
      }
      visits += m;
      for (size_t k = 0; k < m; ++k) {
        const uint32_t j = b.order[g0 + k];
        WholeBlock::Lane& lane = b.lanes[j];
        ++lane.pos;
        if (query == Query::kOccluded) {
          if (b.occluded[k]) {
            occluded[first + j] = 1;
            continue;  // done: no cursor left to check
          }
        } else if (b.hits[k].hit &&
                   IsNearer(b.hits[k].t, b.hits[k].facet, lane.t_best, lane.facet_best)) {
          hits[first + j] = b.hits[k];
          lane.t_best = b.hits[k].t;
          lane.facet_best = b.hits[k].facet;
        }
        if (lane.pos < lane.run_len &&
            MayHoldNearer(b.entries[lane.run_begin + lane.pos], lane.t_best)) {
          b.active.push_back(j);
        }
      }
      g0 = g1;
    }
    // Rays keep their lane order from wave to wave (the groups' order aside).
    std::sort(b.active.begin(), b.active.end());
  }
  // A ray whose run ended at a non-resident chunk that may still hold a nearer hit needs it.
  for (size_t j = 0; j < n; ++j) {
    const WholeBlock::Lane& lane = b.lanes[j];
    if (lane.after == kRouteDone) continue;
    if (query == Query::kOccluded && occluded[first + j]) continue;
    router_.Route(rays[first + j], b.route);
    if (!MayHoldNearer(b.route[lane.after], lane.t_best)) continue;
    return absl::FailedPreconditionError(absl::StrCat(
        "ray ", first + j, " needs chunk ", b.route[lane.after].chunk, ", not resident here"));
  }
  return absl::OkStatus();
}

absl::Status LocalTracer::TraceAll(std::span<const Ray> rays, Query query, Hit* hits,
                                   uint8_t* occluded, uint64_t* visits) const {
  size_t block = options_.whole_block_rays;
  if (block == 0) {
    const auto threads = static_cast<size_t>(tbb::this_task_arena::max_concurrency());
    block = std::clamp((rays.size() + 4 * threads - 1) / (4 * threads), options_.block_rays,
                       std::max(options_.block_rays, LocalTracerOptions::kMaxWholeBlock));
  }
  const size_t blocks = (rays.size() + block - 1) / block;
  std::atomic<uint64_t> total{0};
  std::vector<absl::Status> errors(blocks);
  tbb::parallel_for(tbb::blocked_range<size_t>(0, blocks, 1),
                    [&](const tbb::blocked_range<size_t>& range) {
                      uint64_t mine = 0;
                      for (size_t k = range.begin(); k != range.end(); ++k) {
                        const size_t first = k * block, n = std::min(block, rays.size() - first);
                        errors[k] = TraceWholeBlock(rays, first, n, query, hits, occluded, mine);
                      }
                      total.fetch_add(mine, std::memory_order_relaxed);
                    });
  for (const absl::Status& e : errors) MORTAR_RETURN_IF_ERROR(e);
  if (visits != nullptr) *visits = total.load();
  return absl::OkStatus();
}

absl::Status LocalTracer::IntersectAll(std::span<const Ray> rays, std::span<Hit> hits,
                                       uint64_t* visits) const {
  if (hits.size() != rays.size()) {
    return absl::InvalidArgumentError(absl::StrCat("LocalTracer::IntersectAll: ", rays.size(),
                                                   " rays but ", hits.size(), " hits"));
  }
  return TraceAll(rays, Query::kIntersect, hits.data(), nullptr, visits);
}

absl::Status LocalTracer::OccludedAll(std::span<const Ray> rays, std::span<uint8_t> occluded,
                                      uint64_t* visits) const {
  if (occluded.size() != rays.size()) {
    return absl::InvalidArgumentError(absl::StrCat("LocalTracer::OccludedAll: ", rays.size(),
                                                   " rays but ", occluded.size(), " flags"));
  }
  return TraceAll(rays, Query::kOccluded, nullptr, occluded.data(), visits);
}

}  // namespace mortar::raycast
