#include "tests/raycast/chunked_test_util.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cstring>
#include <map>
#include <memory>
#include <numeric>

#include "absl/strings/str_cat.h"
#include "common/status_macros.h"
#include "tests/raycast/raycast_test_util.h"

namespace mortar::raycast::testing {
namespace {

// Facet centroids, 2 per facet (x, y), summed in vertex order.
std::vector<double> Centroids(const mesh::MeshData& mesh) {
  std::vector<double> c(2 * mesh.facet_count());
  for (uint64_t f = 0; f < mesh.facet_count(); ++f) {
    for (int a = 0; a < 2; ++a) {
      double s = 0;
      for (int k = 0; k < 3; ++k) s += mesh.xyz[3 * mesh.facets[3 * f + k] + a];
      c[2 * f + a] = s / 3;
    }
  }
  return c;
}

uint64_t Spread(uint64_t v) {  // 21 low bits to the even bits of 42
  uint64_t out = 0;
  for (int b = 0; b < 21; ++b) out |= ((v >> b) & 1) << (2 * b);
  return out;
}

}  // namespace

std::vector<std::vector<uint64_t>> MortonRuns(const mesh::MeshData& mesh, size_t count) {
  const std::vector<double> c = Centroids(mesh);
  const std::array<double, 6> b = MeshBounds(mesh);
  const double scale = (1u << 21) - 1;
  std::vector<std::pair<uint64_t, uint64_t>> keyed(mesh.facet_count());
  for (uint64_t f = 0; f < keyed.size(); ++f) {
    auto q = [&](int a) {
      const double extent = b[a + 3] - b[a];
      return static_cast<uint64_t>(extent > 0 ? (c[2 * f + a] - b[a]) / extent * scale : 0);
    };
    keyed[f] = {(Spread(q(0)) << 1) | Spread(q(1)), f};
  }
  std::sort(keyed.begin(), keyed.end());
  std::vector<std::vector<uint64_t>> runs(count);
  for (size_t k = 0; k < keyed.size(); ++k) {
    runs[k * count / keyed.size()].push_back(keyed[k].second);
  }
  return runs;
}

std::vector<std::vector<uint64_t>> GridRuns(const mesh::MeshData& mesh, int nx, int ny) {
  const std::vector<double> c = Centroids(mesh);
  const std::array<double, 6> b = MeshBounds(mesh);
  std::vector<std::vector<uint64_t>> runs(static_cast<size_t>(nx) * ny);
  for (uint64_t f = 0; f < mesh.facet_count(); ++f) {
    auto cell = [&](int a, int n) {
      const double x = (c[2 * f + a] - b[a]) / (b[a + 3] - b[a]) * n;
      return std::clamp(static_cast<int>(x), 0, n - 1);
    };
    runs[static_cast<size_t>(cell(1, ny)) * nx + cell(0, nx)].push_back(f);
  }
  return runs;
}

std::vector<const ChunkScene*> ChunkedScene::Resident() const {
  std::vector<const ChunkScene*> out;
  for (const auto& s : scenes) out.push_back(s.get());
  return out;
}

std::vector<const ChunkScene*> ChunkedScene::Resident(const std::vector<int>& owner,
                                                      int rank) const {
  std::vector<const ChunkScene*> out = Resident();
  for (size_t c = 0; c < out.size(); ++c) {
    if (owner[c] != rank) out[c] = nullptr;
  }
  return out;
}

std::unique_ptr<ChunkedScene> BuildChunked(const mesh::MeshData& mesh,
                                           const std::vector<std::vector<uint64_t>>& runs,
                                           const ChunkSceneOptions& options) {
  auto out = std::make_unique<ChunkedScene>();
  out->chunks.reserve(runs.size());
  std::vector<Box> boxes;
  for (size_t c = 0; c < runs.size(); ++c) {
    out->chunks.push_back(MakeChunk(mesh, runs[c], c, 0));
    boxes.push_back(out->chunks.back().aabb);
  }
  std::vector<std::vector<HaloFacet>> halos(out->chunks.size());
  if (options.seam_test) halos = BuildHalos(out->chunks);
  for (size_t c = 0; c < out->chunks.size(); ++c) {
    const partition::SceneChunk& chunk = out->chunks[c];
    out->scenes.push_back(chunk.facet_count() == 0 ? nullptr
                                                   : Scene(chunk, options, std::move(halos[c])));
  }
  out->router = std::make_unique<ChunkRouter>(std::move(boxes));
  return out;
}

namespace {

// Puts each ray not done into the outbox of the owner of its cursor's chunk (a ray that crosses
// no chunk at all is done); returns how many went.
size_t FillOutboxes(const ChunkRouter& router, const std::vector<int>& owner,
                    const std::vector<TraceItem>& items, std::vector<uint8_t>& done,
                    std::vector<std::vector<TraceItem>>& outbox) {
  std::vector<RouteEntry> route;
  for (auto& box : outbox) box.clear();
  size_t sent = 0;
  for (size_t i = 0; i < items.size(); ++i) {
    if (done[i]) continue;
    router.Route(items[i].ray, route);
    if (items[i].cursor >= route.size()) {
      done[i] = 1;
      continue;
    }
    outbox[owner[route[items[i].cursor].chunk]].push_back(items[i]);
    ++sent;
  }
  return sent;
}

// A rank's answer must trace something and move the ray's cursor on.
absl::Status CheckProgress(size_t rank, const TraceResult& res, const TraceItem& item) {
  if (res.visits == 0 || (res.cursor != kRouteDone && res.cursor <= item.cursor)) {
    return absl::InternalError(absl::StrCat("rank ", rank, " made no progress on ray ",
                                            res.ray_index, " at cursor ", item.cursor));
  }
  return absl::OkStatus();
}

}  // namespace

absl::Status RankSimulation::Run(const std::vector<Ray>& rays, std::vector<Hit>* hits,
                                 std::vector<uint8_t>* occluded, uint64_t* visits) const {
  const size_t n = rays.size();
  std::vector<TraceItem> items(n);
  std::vector<uint8_t> done(n, 0);
  if (hits) hits->assign(n, Hit{});
  if (occluded) occluded->assign(n, 0);
  if (visits) *visits = 0;
  for (size_t i = 0; i < n; ++i) {
    items[i].ray = rays[i];
    items[i].ray_index = static_cast<uint32_t>(i);
  }
  std::vector<std::vector<TraceItem>> outbox(tracers.size());
  std::vector<TraceResult> results;
  while (true) {
    if (FillOutboxes(*router, owner, items, done, outbox) == 0) return absl::OkStatus();
    for (size_t r = 0; r < tracers.size(); ++r) {
      if (outbox[r].empty()) continue;
      results.assign(outbox[r].size(), TraceResult{});
      const absl::Status st = occluded ? tracers[r]->Occluded(outbox[r], {}, {}, results)
                                       : tracers[r]->Intersect(outbox[r], {}, {}, results);
      if (!st.ok()) return st;
      for (const TraceResult& res : results) {
        TraceItem& item = items[res.ray_index];
        MORTAR_RETURN_IF_ERROR(CheckProgress(r, res, item));
        if (visits) *visits += res.visits;
        if (res.found && occluded) (*occluded)[res.ray_index] = 1;
        if (res.found && hits) {
          (*hits)[res.ray_index] = res.hit;
          item.t_best = res.hit.t;
          item.facet_best = res.hit.facet;
        }
        item.cursor = res.cursor;
        if (res.cursor == kRouteDone) done[res.ray_index] = 1;
      }
    }
  }
}

absl::Status RankSimulation::RunCrossings(const std::vector<Ray>& rays, uint32_t capacity,
                                          std::vector<std::vector<Crossing>>& crossings,
                                          uint64_t* visits) const {
  const size_t n = rays.size();
  std::vector<TraceItem> items(n);
  std::vector<uint8_t> done(n, 0);
  std::vector<std::vector<Crossing>> lists(n, std::vector<Crossing>(capacity));
  std::vector<uint32_t> counts(n, 0);
  if (visits) *visits = 0;
  for (size_t i = 0; i < n; ++i) {
    items[i].ray = rays[i];
    items[i].ray_index = static_cast<uint32_t>(i);
    items[i].t_best = rays[i].tfar;
  }
  std::vector<RouteEntry> route;
  std::vector<std::vector<TraceItem>> outbox(tracers.size());
  std::vector<TraceResult> results;
  std::vector<Crossing> found;
  while (true) {
    if (FillOutboxes(*router, owner, items, done, outbox) == 0) break;
    for (size_t r = 0; r < tracers.size(); ++r) {
      if (outbox[r].empty()) continue;
      results.assign(outbox[r].size(), TraceResult{});
      found.clear();
      const absl::Status st =
          tracers[r]->IntersectCrossings(outbox[r], {}, {}, capacity, results, found);
      if (!st.ok()) return st;
      size_t next = 0;
      for (const TraceResult& res : results) {
        TraceItem& item = items[res.ray_index];
        MORTAR_RETURN_IF_ERROR(CheckProgress(r, res, item));
        if (visits) *visits += res.visits;
        Crossing* list = lists[res.ray_index].data();
        for (uint32_t k = 0; k < res.found; ++k) {
          AddCrossing(list, counts[res.ray_index], capacity, found[next++]);
        }
        item.t_best =
            CrossingLimit(list, counts[res.ray_index], capacity, rays[res.ray_index].tfar);
        item.cursor = res.cursor;
        if (res.cursor == kRouteDone) {
          done[res.ray_index] = 1;
          continue;
        }
        // The merged list may be full where the rank's own was not: the next chunk then may no
        // longer hold one of the nearest.
        router->Route(item.ray, route);
        if (!MayHoldNearer(route[res.cursor], item.t_best)) done[res.ray_index] = 1;
      }
      if (next != found.size()) return absl::InternalError("crossings left over");
    }
  }
  crossings.resize(n);
  for (size_t i = 0; i < n; ++i)
    crossings[i].assign(lists[i].begin(), lists[i].begin() + counts[i]);
  return absl::OkStatus();
}

std::string CutName(const Cut& cut) {
  return std::string(cut.utm ? "Utm" : "Origin") +
         (cut.chunks > 0 ? "Morton" + std::to_string(cut.chunks) : std::string("Grid8x8"));
}

RankSimulation SimulateRanks(const ChunkedScene& scene, std::vector<int> owner, int ranks,
                             const LocalTracerOptions& options) {
  RankSimulation sim;
  sim.router = scene.router.get();
  for (int r = 0; r < ranks; ++r) {
    sim.tracers.push_back(
        std::make_unique<LocalTracer>(*scene.router, scene.Resident(owner, r), options));
  }
  sim.owner = std::move(owner);
  return sim;
}

bool SameBits(const Hit& a, const Hit& b) {
  return std::memcmp(&a.t, &b.t, sizeof a.t) == 0 && a.facet == b.facet &&
         std::memcmp(&a.u, &b.u, sizeof a.u) == 0 && std::memcmp(&a.v, &b.v, sizeof a.v) == 0 &&
         std::memcmp(a.normal, b.normal, sizeof a.normal) == 0 && a.hit == b.hit;
}

const ChunkedScene& ChunkedLandscape(const Cut& cut) {
  static auto* cache = new std::map<std::pair<bool, int>, std::unique_ptr<ChunkedScene>>;
  auto& slot = (*cache)[{cut.utm, cut.chunks}];
  if (!slot) {
    const LandscapeCase& c = Landscape(cut.utm);
    slot = BuildChunked(c.mesh,
                        cut.chunks > 0 ? MortonRuns(c.mesh, cut.chunks) : GridRuns(c.mesh, 8, 8));
  }
  return *slot;
}

}  // namespace mortar::raycast::testing
