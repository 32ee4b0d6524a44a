// A Scene Chunk (report §3.2) and its file, chunk-<header>.mchunk (FORMATS.md §3).
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/big_vector.h"

namespace mortar::partition {

inline constexpr uint64_t kChunkHeaderBytes = 128;
inline constexpr uint32_t kChunkVersion = 2;  // written; version 1 files are read too

struct SceneChunk {
  int header_bits = 0;                   // the chunk's cell bits b (FORMATS.md §2.1)
  uint64_t header = 0;                   // the chunk's b-bit Morton prefix h
  std::array<double, 6> aabb{};          // min x, y, z, max x, y, z of its vertices (world)
  BigVector<double> xyz;                 // 3 per local vertex, f64 world, sorted by mesh vertex id
  BigVector<uint32_t> facets;            // 3 local indices per facet, mesh vertex order
  BigVector<uint64_t> global_ids;        // mesh facet id of each local facet, ascending
  BigVector<uint16_t> materials;         // material id of each local facet, or empty: none

  uint64_t vertex_count() const { return xyz.size() / 3; }
  uint64_t facet_count() const { return global_ids.size(); }
  uint64_t FileBytes() const;
};

// chunk-<b in decimal>-<h in lowercase hex, max(1, ceil(b/4)) digits>.mchunk (version 2).
std::string ChunkFileName(uint64_t header, int header_bits);
// chunk-<h in lowercase hex, max(1, ceil(n/4)) digits>.mchunk: a version 1 directory's name.
std::string ChunkFileNameV1(uint64_t header, int header_bits);

// Recomputes `aabb` from the vertices.
void ComputeAabb(SceneChunk& chunk);

// Writes a new version 2 chunk file at `path` (which must not exist); `sha256`, when given,
// receives the SHA-256 of the bytes written (lowercase hex).
absl::Status WriteChunkFile(const std::string& path, const SceneChunk& chunk,
                            std::string* sha256 = nullptr);

// Reads and checks a chunk file of version 1 or 2: magic, version, header bits, reserved bytes,
// material_bytes (0 or 2), sizes, local indices in range, global ids ascending. Errors name the
// path and offset. With `sha256` (a version 2 manifest's, lowercase hex), the file's SHA-256 must
// be it: DataLoss naming the path and both digests otherwise, before anything else is checked.
absl::StatusOr<SceneChunk> ReadChunkFile(const std::string& path, std::string_view sha256 = {});

// Only the SHA-256 check of ReadChunkFile, reading the file in blocks: for a cache whose chunks
// are not read (their prepared scenes are), so that damage is seen all the same.
absl::Status CheckChunkFileSha256(const std::string& path, std::string_view sha256);

}  // namespace mortar::partition
