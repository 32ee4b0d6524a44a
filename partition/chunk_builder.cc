#include "partition/chunk_builder.h"

#include <cstring>

#include "absl/strings/str_cat.h"
#include "partition/remap.h"
#include "partition/slice_load.h"
#include "partition/status_macros.h"

namespace mortar::partition {

absl::StatusOr<std::vector<SceneChunk>> BuildChunks(const MeshFile& mesh,
                                                    const std::vector<const FacetRecord*>& from,
                                                    const std::vector<uint64_t>& counts,
                                                    const std::vector<uint64_t>& histogram,
                                                    uint64_t first_header, uint64_t end_header,
                                                    int header_bits, uint64_t* bytes_read,
                                                    FILE* progress) {
  // Start of each header's group in `order`, from the global histogram.
  std::vector<uint64_t> cursor(end_header - first_header + 1, 0);
  for (uint64_t h = first_header; h < end_header; ++h) {
    cursor[h - first_header + 1] = cursor[h - first_header] + histogram[h];
  }
  uint64_t count = 0;
  for (uint64_t c : counts) count += c;
  if (cursor.back() != count) {
    return absl::InternalError(absl::StrCat("received ", count, " facets but the histogram says ",
                                            cursor.back(), " for this rank's headers"));
  }
  BigVector<const FacetRecord*> order(count);
  std::vector<uint64_t> fill(cursor.begin(), cursor.end() - 1);
  for (size_t src = 0; src < from.size(); ++src) {
    for (const FacetRecord* r = from[src]; r != from[src] + counts[src]; ++r) {
      const uint64_t h = r->header;
      if (h < first_header || h >= end_header) {
        return absl::InternalError(absl::StrCat("facet ", r->global_id, " with header ", h,
                                                " arrived at the wrong rank"));
      }
      order[fill[h - first_header]++] = r;
    }
  }
  fill = {};

  std::vector<SceneChunk> chunks;
  BigVector<uint64_t> refs;
  for (uint64_t h = first_header; h < end_header; ++h) {
    const uint64_t begin = cursor[h - first_header], end = cursor[h - first_header + 1];
    if (begin == end) continue;
    SceneChunk& chunk = chunks.emplace_back();
    chunk.header_bits = header_bits;
    chunk.header = h;
    const uint64_t n = end - begin;
    chunk.global_ids.resize(n);
    refs.resize(3 * n);
    // The chunk's records are scattered over the receive buffer; prefetching keeps several
    // misses in flight.
    constexpr uint64_t kAhead = 16;
    for (uint64_t k = 0; k < n; ++k) {
      if (k + kAhead < n) __builtin_prefetch(order[begin + k + kAhead]);
      const FacetRecord& r = *order[begin + k];
      chunk.global_ids[k] = r.global_id;
      std::memcpy(&refs[3 * k], r.vertex, sizeof r.vertex);
    }
    MORTAR_ASSIGN_OR_RETURN(
        Remap remap, DedupAndRemap(refs.data(), refs.size(), mesh.header().vertex_count));
    chunk.facets = std::move(remap.local);
    chunk.xyz.resize(3 * remap.unique_ids.size());
    MORTAR_RETURN_IF_ERROR(FetchVertices(mesh, remap.unique_ids.data(), remap.unique_ids.size(),
                                         chunk.xyz.data(), bytes_read));
    ComputeAabb(chunk);
    if (progress && (chunks.size() % 16 == 0)) {
      std::fprintf(progress, "\rchunks: %zu built, %.0f%% of this rank's facets", chunks.size(),
                   100.0 * double(end) / double(count));
      std::fflush(progress);
    }
  }
  if (progress) std::fprintf(progress, "\r%60s\r", "");
  return chunks;
}

}  // namespace mortar::partition
