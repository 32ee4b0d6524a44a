// Checking a chunk directory before trusting it: every chunk file against its manifest entry
// (SHA-256, header, counts, material ids) and, when given, the manifest against its mesh.
#pragma once

#include <mpi.h>

#include <cstddef>
#include <cstdint>
#include <string>

#include "absl/status/statusor.h"

namespace mortar::partition {

struct ChunkInfo;
struct SceneChunk;

// A chunk read from a directory against its manifest entry: header, bits and counts, one
// material id a facet when the manifest lists `material_count` > 0 names (none otherwise), every
// id below that count. DataLoss naming `path` and what differs.
absl::Status CheckChunkAgainstEntry(const SceneChunk& chunk, const ChunkInfo& info,
                                    size_t material_count, const std::string& path);

struct VerifiedDirectory {
  int version = 0;
  uint64_t chunks = 0, facets = 0, bytes = 0;  // over every chunk file
  bool digests = false;                        // version 2: every file's SHA-256 was checked
};

// Collective: rank r reads chunk files r, r + P, ... of `dir` and checks each with ReadChunkFile
// (its SHA-256 too, for a version 2 directory) and against its manifest entry; rank 0 checks that
// the chunks' facets add up to the mesh's and, with `mesh_path`, that the manifest describes that
// mesh (size, counts, SHA-256 of its first MiB). Every rank gets the same answer; an error names
// the file and what is wrong with it.
absl::StatusOr<VerifiedDirectory> VerifyChunkDirectory(MPI_Comm comm, const std::string& dir,
                                                       const std::string& mesh_path = "");

}  // namespace mortar::partition
