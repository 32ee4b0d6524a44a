// The partition pipeline of DESIGN.md steps 1–5, collective over an MPI communicator. It leaves
// each rank with its Scene Chunks in memory; chunk_directory.h writes them out.
#pragma once

#include <mpi.h>

#include <array>
#include <cstdint>
#include <cstdio>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "partition/assign.h"
#include "partition/scene_chunk.h"

namespace mortar::partition {

struct PartitionOptions {
  std::string mesh_path;
  uint64_t min_facets_per_chunk = 100000;
  // M of FORMATS.md §2.1: cells above it split into their four children, recursively; 0 keeps
  // the version 1 chunks (no splitting). Unset: 4 × min_facets_per_chunk.
  std::optional<uint64_t> max_facets_per_chunk;
  uint64_t max_exchange_bytes = uint64_t{512} << 20;
  // Where rank 0 redraws a progress line during the exchange and chunk phases, or null for none.
  FILE* progress = nullptr;
  // Exchange 40-byte records even when 24-byte ones fit (tests: both widths give the same chunks).
  bool wide_records = false;
};

// Everything every rank knows about a chunk, its own or not (what the router will need).
struct ChunkInfo {
  uint64_t header = 0;     // the cell's prefix h
  int32_t rank = 0;
  int32_t header_bits = 0;  // the cell's bits b
  uint64_t facet_count = 0;
  uint64_t vertex_count = 0;
  std::array<double, 6> aabb{};
};

struct PhaseTimes {  // seconds, the slowest rank's
  double load = 0, morton = 0, assign = 0, exchange = 0, remap = 0, write = 0, total = 0;
};

// M as the options ask for it: 4 × m when unset.
uint64_t MaxFacetsPerChunk(const PartitionOptions& options);

struct PartitionResult {
  uint64_t facet_count = 0, vertex_count = 0;
  int header_bits = 0;              // the base n
  uint64_t max_facets_per_chunk = 0;  // M
  uint64_t split_cells = 0, split_rounds = 0;  // MakeAdaptiveCells
  std::vector<std::string> material_names;  // the mesh's (FORMATS.md §1.1); empty: none
  std::array<double, 6> bbox{};     // of all referenced vertices; zeros for an empty mesh
  HeaderRanges ranges;              // indices in all_chunks owned by each rank
  std::vector<SceneChunk> chunks;   // this rank's, in curve order
  std::vector<ChunkInfo> all_chunks;  // every rank's, in curve order (same on all ranks)
  PhaseTimes times;
  uint64_t exchange_rounds = 0;
  uint64_t bytes_read = 0;          // by this rank
};

// Collective. Every rank returns the same status; on failure the message names the rank that
// failed and the cause (file offset, facet, vertex).
absl::StatusOr<PartitionResult> PartitionMesh(MPI_Comm comm, const PartitionOptions& options);

}  // namespace mortar::partition
