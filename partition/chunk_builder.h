// Step 5 (report §3.1): the facets a rank received become self-contained Scene Chunks.
#pragma once

#include <cstdint>
#include <vector>

#include "absl/status/statusor.h"
#include "partition/facet_record.h"
#include "partition/scene_chunk.h"

namespace mortar::partition {

// Groups `records` (ascending global id) by header and remaps each group into a chunk: vertices
// sorted by mesh id without duplicates, local facets in mesh vertex order, global ids ascending.
// `histogram` gives the global count of every header in [first_header, end_header), so the
// grouping is one stable counting pass. Chunks come back in header order.
absl::StatusOr<std::vector<SceneChunk>> BuildChunks(const FacetRecord* records, uint64_t count,
                                                    const std::vector<uint64_t>& histogram,
                                                    uint64_t first_header, uint64_t end_header,
                                                    int header_bits, uint64_t vertex_limit);

}  // namespace mortar::partition
