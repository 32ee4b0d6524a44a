// Writing a chunk directory all-or-nothing: every rank writes its chunk files into a temporary
// directory beside the target, and rank 0 renames it into place only when all ranks succeeded.
#pragma once

#include <mpi.h>

#include <chrono>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "partition/manifest.h"
#include "partition/partitioner.h"
#include "partition/scene_chunk.h"

namespace mortar::partition {

class ChunkDirectoryWriter {
 public:
  // Collective. Fails on every rank if `out_dir` exists (and !force) or its parent can't be
  // written; on success all ranks write into one new temporary directory path. Rank 0 makes it;
  // on a host that does not see it (`out_dir` is on each host's own disk, not shared), the
  // host's lowest rank makes the same path there, and that host commits a copy of its own, so
  // that each host's directory holds its ranks' chunks and the manifest.
  static absl::StatusOr<ChunkDirectoryWriter> Begin(MPI_Comm comm, const std::string& out_dir,
                                                    bool force);
  ChunkDirectoryWriter(ChunkDirectoryWriter&& other) noexcept;
  ChunkDirectoryWriter(const ChunkDirectoryWriter&) = delete;
  ChunkDirectoryWriter& operator=(const ChunkDirectoryWriter&) = delete;
  // The ranks that made the temporary directory (rank 0, and each host's lowest rank where it
  // made its own) remove it unless Commit() succeeded. Not collective: callers reach it after a
  // failure every rank agreed on, so no rank is still writing.
  ~ChunkDirectoryWriter();

  // Collective: each rank writes its own chunks; returns the agreed status, and the SHA-256 of
  // every chunk file (all ranks', in rank order, so in curve order) on rank 0.
  absl::StatusOr<std::vector<std::string>> WriteChunks(const std::vector<SceneChunk>& chunks);
  // Collective: rank 0 writes manifest.json and renames the directory into place (replacing the
  // old one when forced), and so does each host with a directory of its own.
  absl::Status Commit(const Manifest& manifest);

  struct Written {
    Manifest manifest;
    uint64_t bytes = 0;   // chunk file bytes, all ranks
    double seconds = 0;   // the write, slowest rank
  };
  // Collective: WriteChunks(result.chunks), then the manifest of `result` (phase times, total
  // measured from `start`, every rank's peak RSS), then Commit.
  absl::StatusOr<Written> WriteResult(const PartitionResult& result,
                                      const PartitionOptions& options,
                                      std::chrono::steady_clock::time_point start);

  const std::string& temp_dir() const { return temp_dir_; }

 private:
  ChunkDirectoryWriter(MPI_Comm comm, std::string out, std::string temp, bool force, bool maker)
      : comm_(comm),
        out_dir_(std::move(out)),
        temp_dir_(std::move(temp)),
        force_(force),
        maker_(maker) {}
  MPI_Comm comm_;
  std::string out_dir_, temp_dir_;
  bool force_ = false;
  bool maker_ = false;  // this rank made temp_dir_ on its host: it commits it or removes it
  bool committed_ = false;
};

}  // namespace mortar::partition
