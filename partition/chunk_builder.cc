#include "partition/chunk_builder.h"

#include <cstring>

#include "absl/strings/str_cat.h"
#include "partition/remap.h"
#include "partition/status_macros.h"

namespace mortar::partition {

absl::StatusOr<std::vector<SceneChunk>> BuildChunks(const FacetRecord* records, uint64_t count,
                                                    const std::vector<uint64_t>& histogram,
                                                    uint64_t first_header, uint64_t end_header,
                                                    int header_bits, uint64_t vertex_limit) {
  // Start of each header's group in `order`, from the global histogram.
  std::vector<uint64_t> cursor(end_header - first_header + 1, 0);
  for (uint64_t h = first_header; h < end_header; ++h) {
    cursor[h - first_header + 1] = cursor[h - first_header] + histogram[h];
  }
  if (cursor.back() != count) {
    return absl::InternalError(absl::StrCat("received ", count, " facets but the histogram says ",
                                            cursor.back(), " for this rank's headers"));
  }
  std::vector<uint64_t> order(count);
  std::vector<uint64_t> fill(cursor.begin(), cursor.end() - 1);
  for (uint64_t i = 0; i < count; ++i) {
    const uint64_t h = records[i].header;
    if (h < first_header || h >= end_header) {
      return absl::InternalError(absl::StrCat("facet ", records[i].global_id, " with header ", h,
                                              " arrived at the wrong rank"));
    }
    order[fill[h - first_header]++] = i;
  }
  fill = {};

  std::vector<SceneChunk> chunks;
  std::vector<uint64_t> refs;
  for (uint64_t h = first_header; h < end_header; ++h) {
    const uint64_t begin = cursor[h - first_header], end = cursor[h - first_header + 1];
    if (begin == end) continue;
    SceneChunk& chunk = chunks.emplace_back();
    chunk.header_bits = header_bits;
    chunk.header = h;
    const uint64_t n = end - begin;
    chunk.global_ids.resize(n);
    refs.resize(3 * n);
    for (uint64_t k = 0; k < n; ++k) {
      const FacetRecord& r = records[order[begin + k]];
      chunk.global_ids[k] = r.global_id;
      std::memcpy(&refs[3 * k], r.vertex, sizeof r.vertex);
    }
    MORTAR_ASSIGN_OR_RETURN(Remap remap, DedupAndRemap(refs.data(), refs.size(), vertex_limit));
    chunk.facets = std::move(remap.local);
    chunk.xyz.resize(3 * remap.unique_ids.size());
    // Every reference of a vertex carries the same coordinates; the last write wins harmlessly.
    for (uint64_t s = 0; s < 3 * n; ++s) {
      const FacetRecord& r = records[order[begin + s / 3]];
      std::memcpy(&chunk.xyz[3 * uint64_t{chunk.facets[s]}], &r.xyz[3 * (s % 3)],
                  3 * sizeof(double));
    }
    ComputeAabb(chunk);
  }
  return chunks;
}

}  // namespace mortar::partition
