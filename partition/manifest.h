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

inline constexpr int kManifestVersion = 2;  // written; version 1 manifests are read too

struct Manifest {
  int version = kManifestVersion;
  MeshIdentity mesh;
  std::array<double, 6> bbox{};
  uint64_t min_facets_per_chunk = 0;
  uint64_t max_facets_per_chunk = 0;  // M (version 2; 0: no splitting, as version 1)
  int header_bits = 0;                // the base n; each chunk has its own bits
  int ranks = 0;
  uint32_t material_bytes = 0;         // version 2: 0 or 2
  std::vector<std::string> materials;  // version 2: the names, empty without materials
  std::vector<ChunkInfo> chunks;       // in curve order
  std::vector<std::string> chunk_sha256;  // version 2: per chunk, the SHA-256 of its file
  // The file of chunks[i] in the directory, by this manifest's version.
  std::string ChunkFile(size_t i) const;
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
