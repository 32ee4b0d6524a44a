// Checking a chunk directory before trusting it: every chunk file against its manifest entry
// (SHA-256, header, counts, material ids) and, when given, the manifest against its mesh.
#pragma once

#include <mpi.h>

#include <cstdint>
#include <string>

#include "absl/status/statusor.h"

namespace mortar::partition {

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
