// A Scene Chunk (report §3.2) and its file, chunk-<header>.mchunk (FORMATS.md §3).
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/big_vector.h"

namespace mortar::partition {

inline constexpr uint64_t kChunkHeaderBytes = 128;
inline constexpr uint32_t kChunkVersion = 1;

struct SceneChunk {
  int header_bits = 0;
  uint64_t header = 0;                   // the chunk's n-bit Morton prefix
  std::array<double, 6> aabb{};          // min x, y, z, max x, y, z of its vertices (world)
  BigVector<double> xyz;                 // 3 per local vertex, f64 world, sorted by mesh vertex id
  BigVector<uint32_t> facets;            // 3 local indices per facet, mesh vertex order
  BigVector<uint64_t> global_ids;        // mesh facet id of each local facet, ascending

  uint64_t vertex_count() const { return xyz.size() / 3; }
  uint64_t facet_count() const { return global_ids.size(); }
  uint64_t FileBytes() const;
};

// chunk-<header in lowercase hex, ceil(n/4) digits (at least 1)>.mchunk
std::string ChunkFileName(uint64_t header, int header_bits);

// Recomputes `aabb` from the vertices.
void ComputeAabb(SceneChunk& chunk);

// Writes a new chunk file at `path` (which must not exist).
absl::Status WriteChunkFile(const std::string& path, const SceneChunk& chunk);

// Reads and checks a chunk file: magic, version, sizes, local indices in range, global ids
// ascending. Errors name the path and offset.
absl::StatusOr<SceneChunk> ReadChunkFile(const std::string& path);

}  // namespace mortar::partition
