// Step one of serving: every rank ends up holding its own Scene Chunks, either partitioned in
// memory from the mesh or read back from a chunk directory (--cache) made from the same mesh.
#pragma once

#include <mpi.h>

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "partition/manifest.h"
#include "partition/partitioner.h"
#include "partition/scene_chunk.h"
#include "server/server_options.h"

namespace mortar::server {

struct LoadedScene {
  uint64_t facet_count = 0, vertex_count = 0;
  int header_bits = 0;
  std::array<double, 6> bbox{};
  std::vector<partition::ChunkInfo> all_chunks;  // every chunk, header order; rank = owner now
  std::vector<partition::SceneChunk> chunks;     // this rank's, header order (empty once served)
  partition::MeshIdentity mesh;                  // rank 0 only
  std::string source;                            // how the chunks were obtained, for the log
  bool cached = false;  // the chunks are the --cache directory's: read from it, or written now
  double seconds = 0;
};

// Collective. With a cache directory: reuses it when its manifest matches the mesh (size, counts,
// SHA-256 of the first MiB, min facets per chunk), each rank reading only the chunks the
// equal-weight cut gives it at this rank count; otherwise partitions and writes the cache,
// logging why an existing one was not reused. Every rank returns the same status.
absl::StatusOr<LoadedScene> LoadScene(MPI_Comm comm, const ServerOptions& options);

// Why `manifest` can't serve `mesh` with this min facets per chunk, or "" when it can.
std::string CacheMismatch(const partition::Manifest& manifest, const partition::MeshIdentity& mesh,
                          uint64_t min_facets_per_chunk);

// Owner of each chunk (header order) when `ranks` ranks share them by the partitioner's
// equal-weight cut of the Morton curve.
std::vector<int> AssignChunks(const std::vector<partition::ChunkInfo>& chunks, int header_bits,
                              int ranks);

}  // namespace mortar::server
