#include "server/resident_scene.h"

#include <chrono>

#include "absl/strings/str_cat.h"
#include "common/mpi_util.h"
#include "common/process_memory.h"
#include "common/status_macros.h"

namespace mortar::server {

absl::StatusOr<std::unique_ptr<ResidentScene>> ResidentScene::Build(
    LoadedScene scene, std::vector<std::vector<raycast::HaloFacet>> halos,
    const ServerOptions& options, tbb::task_arena& arena, int threads) {
  const auto t0 = std::chrono::steady_clock::now();
  std::unique_ptr<ResidentScene> rs(new ResidentScene());
  rs->scene_ = std::move(scene);
  // No "threads=" for Embree: with TBB it becomes one more global_control, and TBB obeys the
  // smallest, which left the arena one worker short. The daemon's own limit covers Embree too.
  MORTAR_ASSIGN_OR_RETURN(rs->device_, raycast::EmbreeDevice::Create());

  const std::vector<partition::ChunkInfo>& all = rs->scene_.all_chunks;
  std::vector<raycast::Box> boxes;
  boxes.reserve(all.size());
  for (const partition::ChunkInfo& c : all) {
    boxes.push_back(c.aabb);
    rs->owners_.push_back(c.rank);
  }
  const raycast::ChunkSceneOptions scene_options = options.SceneOptions();
  if (!halos.empty() && halos.size() != rs->scene_.chunks.size()) {
    return absl::InternalError(absl::StrCat(halos.size(), " halos for ",
                                            rs->scene_.chunks.size(), " chunks"));
  }
  rs->router_ = std::make_unique<raycast::ChunkRouter>(std::move(boxes));

  // Chunks are in header order on every rank, so this rank's follow each other in `all`.
  std::vector<const raycast::ChunkScene*> by_chunk(all.size(), nullptr);
  size_t next = 0;
  absl::Status status;
  arena.execute([&] {
    for (size_t i = 0; i < rs->scene_.chunks.size(); ++i) {
      partition::SceneChunk& chunk = rs->scene_.chunks[i];
      while (next < all.size() && all[next].header != chunk.header) ++next;
      if (next == all.size()) {
        status = absl::InternalError(absl::StrCat("chunk ", chunk.header, " is not in the list"));
        return;
      }
      absl::StatusOr<std::unique_ptr<raycast::ChunkScene>> built = raycast::ChunkScene::Create(
          rs->device_, chunk, scene_options,
          halos.empty() ? std::span<const raycast::HaloFacet>() : halos[i]);
      if (!built.ok()) {
        status = built.status();
        return;
      }
      // The scene holds its own copies: the f64 chunk and its halo can go.
      chunk = partition::SceneChunk{};
      if (!halos.empty()) std::vector<raycast::HaloFacet>().swap(halos[i]);
      by_chunk[next] = built->get();
      rs->figures_.facets += (*built)->facet_count();
      rs->figures_.degenerate += (*built)->degenerate_count();
      rs->figures_.seam_facets += (*built)->seam_facet_count();
      rs->figures_.resident += (*built)->resident_bytes();
      rs->scenes_.push_back(std::move(*built));
    }
  });
  MORTAR_RETURN_IF_ERROR(status);
  raycast::LocalTracerOptions tracer_options;
  tracer_options.block_rays = options.block_rays;
  rs->tracer_ =
      std::make_unique<raycast::LocalTracer>(*rs->router_, std::move(by_chunk), tracer_options);
  // What loading freed goes back to the kernel before the rank's RSS is taken.
  rs->scene_.chunks = {};
  ReleaseFreedMemory();
  rs->figures_.rss_bytes = CurrentRssBytes();
  rs->figures_.chunks = static_cast<uint32_t>(rs->scenes_.size());
  rs->figures_.threads = static_cast<uint32_t>(threads);
  rs->figures_.build_seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return rs;
}

absl::StatusOr<std::vector<RankFigures>> GatherFigures(MPI_Comm comm, const RankFigures& mine) {
  const int rank = CommRank(comm), ranks = CommSize(comm);
  std::vector<RankFigures> all(rank == 0 ? ranks : 0);
  MORTAR_RETURN_IF_ERROR(
      MpiStatus(MPI_Gather(&mine, sizeof(RankFigures), MPI_BYTE, all.data(),
                                      sizeof(RankFigures), MPI_BYTE, 0, comm),
                           "MPI_Gather (rank figures)"));
  return all;
}

}  // namespace mortar::server
