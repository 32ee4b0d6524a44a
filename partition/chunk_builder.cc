#include "partition/chunk_builder.h"

#include <cstring>

#include "absl/strings/str_cat.h"
#include "common/status_macros.h"
#include "partition/remap.h"
#include "partition/slice_load.h"

namespace mortar::partition {

template <class Record>
absl::StatusOr<std::vector<SceneChunk>> BuildChunks(const mesh::MeshFile& mesh,
                                                    const std::vector<const Record*>& from,
                                                    const std::vector<uint64_t>& counts,
                                                    const std::vector<Cell>& cells,
                                                    uint64_t first_header, uint64_t end_header,
                                                    uint64_t* bytes_read, FILE* progress) {
  // Start of each cell's group in `order`, from the cells' global counts.
  std::vector<uint64_t> cursor(end_header - first_header + 1, 0);
  for (uint64_t h = first_header; h < end_header; ++h) {
    cursor[h - first_header + 1] = cursor[h - first_header] + cells[h].count;
  }
  uint64_t count = 0;
  for (uint64_t c : counts) count += c;
  if (cursor.back() != count) {
    return absl::InternalError(absl::StrCat("received ", count, " facets but the cells say ",
                                            cursor.back(), " for this rank's"));
  }
  BigVector<const Record*> order(count);
  std::vector<uint64_t> fill(cursor.begin(), cursor.end() - 1);
  for (size_t src = 0; src < from.size(); ++src) {
    for (const Record* r = from[src]; r != from[src] + counts[src]; ++r) {
      const uint64_t h = r->header;
      if (h < first_header || h >= end_header) {
        return absl::InternalError(absl::StrCat("facet ", r->global_id, " of cell ", h,
                                                " arrived at the wrong rank"));
      }
      order[fill[h - first_header]++] = r;
    }
  }
  fill = {};

  // Buffers reused by every chunk, so that only the chunks' own arrays take fresh memory.
  const uint64_t id_limit = mesh.header().vertex_count;
  BigVector<uint64_t> packed, scratch, unique_ids;
  BigVector<double> staging;
  std::vector<SceneChunk> chunks;
  for (uint64_t h = first_header; h < end_header; ++h) {
    const uint64_t begin = cursor[h - first_header], end = cursor[h - first_header + 1];
    if (begin == end) continue;
    SceneChunk& chunk = chunks.emplace_back();
    chunk.header_bits = cells[h].bits;
    chunk.header = cells[h].prefix;
    const uint64_t n = end - begin;
    chunk.global_ids.resize(n);
    if constexpr (kRecordHasMaterial<Record>) chunk.materials.resize(n);
    // References packed with their slot (RemapPackedRefs) as they are gathered; the plain ids
    // when id and slot do not fit in 64 bits together.
    const bool fit = PackedRefsFit(3 * n, id_limit);
    const int slot_bits = fit ? BitWidth(3 * n - 1) : 0;
    packed.resize(3 * n);
    // The chunk's records are scattered over the receive buffer; prefetching keeps several
    // misses in flight.
    constexpr uint64_t kAhead = 16;
    for (uint64_t k = 0; k < n; ++k) {
      if (k + kAhead < n) __builtin_prefetch(order[begin + k + kAhead]);
      const Record& r = *order[begin + k];
      chunk.global_ids[k] = r.global_id;
      if constexpr (kRecordHasMaterial<Record>) chunk.materials[k] = r.material;
      for (uint64_t j = 0; j < 3; ++j) {
        const uint64_t id = r.vertex[j];
        packed[3 * k + j] = fit ? (id << slot_bits) | (3 * k + j) : id;
      }
    }
    if (fit) {
      MORTAR_RETURN_IF_ERROR(
          RemapPackedRefsInto(packed, id_limit, scratch, unique_ids, chunk.facets));
    } else {
      MORTAR_ASSIGN_OR_RETURN(Remap remap, DedupAndRemap(packed.data(), packed.size(), id_limit));
      chunk.facets = std::move(remap.local);
      unique_ids = std::move(remap.unique_ids);
    }
    chunk.xyz.resize(3 * unique_ids.size());
    MORTAR_RETURN_IF_ERROR(FetchVertices(mesh, unique_ids.data(), unique_ids.size(),
                                         chunk.xyz.data(), bytes_read, &staging));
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

template absl::StatusOr<std::vector<SceneChunk>> BuildChunks<FacetRecord>(
    const mesh::MeshFile&, const std::vector<const FacetRecord*>&, const std::vector<uint64_t>&,
    const std::vector<Cell>&, uint64_t, uint64_t, uint64_t*, FILE*);
template absl::StatusOr<std::vector<SceneChunk>> BuildChunks<MaterialFacetRecord>(
    const mesh::MeshFile&, const std::vector<const MaterialFacetRecord*>&,
    const std::vector<uint64_t>&, const std::vector<Cell>&, uint64_t, uint64_t, uint64_t*, FILE*);
template absl::StatusOr<std::vector<SceneChunk>> BuildChunks<CompactMaterialFacetRecord>(
    const mesh::MeshFile&, const std::vector<const CompactMaterialFacetRecord*>&,
    const std::vector<uint64_t>&, const std::vector<Cell>&, uint64_t, uint64_t, uint64_t*, FILE*);
template absl::StatusOr<std::vector<SceneChunk>> BuildChunks<CompactFacetRecord>(
    const mesh::MeshFile&, const std::vector<const CompactFacetRecord*>&, const std::vector<uint64_t>&,
    const std::vector<Cell>&, uint64_t, uint64_t, uint64_t*, FILE*);

}  // namespace mortar::partition
