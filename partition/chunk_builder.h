// Step 5 (report §3.1): the facets a rank received become self-contained Scene Chunks.
#pragma once

#include <cstdint>
#include <cstdio>
#include <vector>

#include "absl/status/statusor.h"
#include "mesh/mesh_reader.h"
#include "partition/adaptive_cells.h"
#include "partition/facet_record.h"
#include "partition/scene_chunk.h"

namespace mortar::partition {

// Groups the records (from[r] holds counts[r] records of source rank r; together ascending in
// global id) by their `header` field, the index of their cell in `cells`, and remaps each group
// into a chunk: vertices sorted by mesh id without duplicates and read from `mesh`, local facets
// in mesh vertex order, global ids ascending, header and header bits the cell's. The cells'
// global counts over [first_cell, end_cell) make the grouping one stable counting pass. Chunks
// come back in curve order. `bytes_read` accumulates the vertex bytes read.
// Record is FacetRecord or CompactFacetRecord.
template <class Record>
absl::StatusOr<std::vector<SceneChunk>> BuildChunks(const mesh::MeshFile& mesh,
                                                    const std::vector<const Record*>& from,
                                                    const std::vector<uint64_t>& counts,
                                                    const std::vector<Cell>& cells,
                                                    uint64_t first_cell, uint64_t end_cell,
                                                    uint64_t* bytes_read,
                                                    FILE* progress = nullptr);

}  // namespace mortar::partition
