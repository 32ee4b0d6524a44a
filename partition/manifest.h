// manifest.json of a chunk directory (FORMATS.md §3).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "partition/partitioner.h"

namespace mortar::partition {

struct MeshIdentity {
  std::string path;
  uint64_t bytes = 0;
  uint64_t facet_count = 0, vertex_count = 0;
  std::string sha256_first_mib;  // lowercase hex of the SHA-256 of the file's first MiB
};

struct Manifest {
  MeshIdentity mesh;
  std::array<double, 6> bbox{};
  uint64_t min_facets_per_chunk = 0;
  int header_bits = 0;
  int ranks = 0;
  std::vector<ChunkInfo> chunks;
  PhaseTimes times;
  std::vector<uint64_t> peak_rss_bytes_per_rank;
  uint64_t max_exchange_bytes = 0;
  uint64_t exchange_rounds = 0;
};

// Reads the identity of a mesh file: size, counts from its header, SHA-256 of the first MiB.
absl::StatusOr<MeshIdentity> IdentifyMesh(const std::string& path);

std::string ManifestJson(const Manifest& manifest);
absl::StatusOr<Manifest> ParseManifest(const std::string& json, const std::string& source);

}  // namespace mortar::partition
