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
  MeshFile mesh(std::move(file), header);
  if (header.names_bytes > 0) {
    MORTAR_ASSIGN_OR_RETURN(mesh.names_, ReadMaterialNames(mesh.file_, header));
  }
  return mesh;
}

absl::StatusOr<std::vector<std::string>> ReadMaterialNames(const ReadOnlyFile& file,
                                                           const MeshHeader& header) {
  // 2^16 names of up to 1 KiB each is more than any scene needs and bounds the allocation.
  constexpr uint64_t kMaxNamesBytes = kMaxMaterials << 10;
  const std::string& path = file.path();
  const uint64_t at = header.NamesOffset();
  if (header.names_bytes > kMaxNamesBytes) {
    return absl::InvalidArgumentError(absl::StrCat(path, ": offset 40: names_bytes ",
                                                   header.names_bytes, " exceeds ",
                                                   kMaxNamesBytes));
  }
  std::string text(header.names_bytes, '\0');
  MORTAR_RETURN_IF_ERROR(file.ReadAt(at, text.data(), text.size()));
  if (text.back() != '\n') {
    return absl::InvalidArgumentError(absl::StrCat(
        path, ": offset ", at + text.size() - 1, ": the material names do not end with a newline"));
  }
  if (const std::optional<uint64_t> bad = FirstInvalidUtf8(text)) {
    return absl::InvalidArgumentError(absl::StrCat(
        path, ": offset ", at + *bad, ": the material names are not UTF-8"));
  }
  std::vector<std::string> names;
  for (size_t begin = 0; begin < text.size();) {
    const size_t end = text.find('\n', begin);
    names.push_back(text.substr(begin, end - begin));
    begin = end + 1;
  }
  if (names.size() > kMaxMaterials) {
    return absl::InvalidArgumentError(absl::StrCat(path, ": offset ", at, ": ", names.size(),
                                                   " material names, at most ", kMaxMaterials));
  }
  return names;
}

std::optional<uint64_t> FirstInvalidUtf8(std::string_view s) {
  const auto* p = reinterpret_cast<const unsigned char*>(s.data());
  for (uint64_t i = 0; i < s.size();) {
    const unsigned char c = p[i];
    int more = 0;
    uint32_t cp = 0, min = 0;
    if (c < 0x80) {
      ++i;
      continue;
    } else if ((c & 0xe0) == 0xc0) {
      more = 1, cp = c & 0x1f, min = 0x80;
    } else if ((c & 0xf0) == 0xe0) {
      more = 2, cp = c & 0x0f, min = 0x800;
    } else if ((c & 0xf8) == 0xf0) {
      more = 3, cp = c & 0x07, min = 0x10000;
    } else {
      return i;
    }
    if (i + more >= s.size()) return i;  // cut short
    for (int k = 1; k <= more; ++k) {
      if ((p[i + k] & 0xc0) != 0x80) return i;
      cp = (cp << 6) | (p[i + k] & 0x3f);
    }
    if (cp < min || cp > 0x10ffff || (cp >= 0xd800 && cp <= 0xdfff)) return i;
    i += more + 1;
  }
  return std::nullopt;
}

absl::Status MeshFile::ReadMaterials(uint64_t first, uint64_t count, uint16_t* out) const {
  if (!has_materials()) {
    return absl::FailedPreconditionError(absl::StrCat(path(), ": the facets have no materials"));
  }
  if (first > header_.facet_count || count > header_.facet_count - first) {
    return absl::OutOfRangeError(absl::StrCat(path(), ": materials [", first, ", ", first + count,
                                              ") outside 0..", header_.facet_count));
  }
  MORTAR_RETURN_IF_ERROR(file_.ReadAt(header_.MaterialOffset(first), out, 2 * count));
  for (uint64_t i = 0; i < count; ++i) {
    if (out[i] >= names_.size()) {
      return absl::InvalidArgumentError(absl::StrCat(
          path(), ": offset ", header_.MaterialOffset(first + i), ": facet ", first + i,
          " has material id ", out[i], " but there are ", names_.size(), " material names"));
    }
  }
  return absl::OkStatus();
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
