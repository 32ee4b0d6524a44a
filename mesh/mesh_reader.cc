#include "mesh/mesh_reader.h"

#include <cstring>

#include "absl/strings/str_cat.h"
#include "common/status_macros.h"

namespace mortar::mesh {

absl::StatusOr<MeshFile> MeshFile::Open(const std::string& path) {
  MORTAR_ASSIGN_OR_RETURN(ReadOnlyFile file, ReadOnlyFile::Open(path));
  std::array<uint8_t, kMeshHeaderBytes> bytes{};
  uint64_t available = std::min<uint64_t>(file.size(), kMeshHeaderBytes);
  MORTAR_RETURN_IF_ERROR(file.ReadAt(0, bytes.data(), available));
  MORTAR_ASSIGN_OR_RETURN(MeshHeader header,
                          DecodeMeshHeader(bytes.data(), available, file.size(), path));
  return MeshFile(std::move(file), header);
}

absl::Status MeshFile::ReadFacets(uint64_t first, uint64_t count, uint64_t* out) const {
  if (first > header_.facet_count || count > header_.facet_count - first) {
    return absl::OutOfRangeError(absl::StrCat(path(), ": facets [", first, ", ", first + count,
                                              ") outside 0..", header_.facet_count));
  }
  const uint64_t offset = header_.FacetOffset(first);
  if (header_.index_bytes == 8) return file_.ReadAt(offset, out, count * 24);
  // Widen in place from the back: read the u32 ids into the tail of `out`'s storage.
  // Each u64 store ends at or before the u32 it would clobber is read; memcpy keeps the
  // compiler from assuming the two views don't alias.
  auto* narrow = reinterpret_cast<unsigned char*>(out) + 12 * count;
  MORTAR_RETURN_IF_ERROR(file_.ReadAt(offset, narrow, count * 12));
  for (uint64_t i = 0; i < 3 * count; ++i) {
    uint32_t id;
    std::memcpy(&id, narrow + 4 * i, 4);
    out[i] = id;
  }
  return absl::OkStatus();
}

absl::Status MeshFile::ReadVertices(uint64_t first, uint64_t count, double* out) const {
  if (first > header_.vertex_count || count > header_.vertex_count - first) {
    return absl::OutOfRangeError(absl::StrCat(path(), ": vertices [", first, ", ", first + count,
                                              ") outside 0..", header_.vertex_count));
  }
  return file_.ReadAt(header_.VertexOffset(first), out, count * kVertexBytes);
}

}  // namespace mortar::mesh
