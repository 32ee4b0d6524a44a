// The repository's own conformance check of a chunk directory against its mesh (FORMATS.md §1-3),
// written from the format alone: it reads the mesh, the manifest and every chunk file as bytes and
// shares no code with partition/ or mesh/, so a bug in the partitioner's reader cannot hide the
// same bug in its writer. It checks what shared/tools/check_chunks.py checks for version 1
// directories; tests run that script as well when ../shared is beside the checkout.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "tests/common/test_support.h"

namespace mortar::testing {

struct ChunkConformance {
  uint64_t facets = 0;
  uint64_t chunks = 0;
  int header_bits = 0;
  std::vector<uint64_t> facets_per_rank;
  // Facets whose centroid lies within 1e-12 (normalised) of a cell edge and whose chunk is the
  // neighbouring cell's: the rounding of the centroid may go either way there.
  uint64_t boundary_tolerated = 0;
};

// OK with the directory's figures, or FailedPrecondition naming the first rule broken (the file,
// the facet, the field). `min_facets_per_chunk` overrides the manifest's m for the header_bits
// check.
absl::StatusOr<ChunkConformance> CheckChunkDirectory(
    const std::string& mesh_path, const std::string& dir,
    std::optional<uint64_t> min_facets_per_chunk = std::nullopt);

// shared/tools/check_chunks.py and Debian's python3, or why they can't run here (a user's clone
// has no ../shared beside it): the reason a test that needs them gives for skipping.
std::optional<std::string> IndependentCheckerMissing();
// Runs check_chunks.py MESH DIR (only when IndependentCheckerMissing() is empty).
CommandResult RunIndependentChecker(const std::string& mesh_path, const std::string& dir);

// For a test whose subject is not the format (the server's cache): EXPECTs CheckChunkDirectory to
// accept the directory, and check_chunks.py too when it is here (a note on stderr when not).
void ExpectChunksConform(const std::string& mesh_path, const std::string& dir);

}  // namespace mortar::testing
