// Random-access reads of a .mesh file: the header checked once, then facet and vertex ranges.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/file_io.h"
#include "mesh/mesh_format.h"

namespace mortar::mesh {

class MeshFile {
 public:
  // Opens `path` and checks its header against the file size (FORMATS.md §1); a version 2 file's
  // material names are read and checked here (UTF-8, every line ended by '\n', at most 2^16).
  static absl::StatusOr<MeshFile> Open(const std::string& path);

  const MeshHeader& header() const { return header_; }
  const ReadOnlyFile& file() const { return file_; }
  const std::string& path() const { return file_.path(); }

  // Reads facets [first, first + count) widened to u64 ids into out[0 .. 3*count). Does not check
  // the ids against vertex_count: the caller reports those with the facet id.
  absl::Status ReadFacets(uint64_t first, uint64_t count, uint64_t* out) const;
  // Reads vertices [first, first + count) into out[0 .. 3*count).
  absl::Status ReadVertices(uint64_t first, uint64_t count, double* out) const;
  // Whether the facets have material ids (version 2, material_bytes 2), and their names.
  bool has_materials() const { return header_.material_bytes == 2; }
  const std::vector<std::string>& material_names() const { return names_; }
  // Reads the material ids of facets [first, first + count) into out[0 .. count), checking each
  // against the names: an id without a name is refused naming the facet and its offset.
  absl::Status ReadMaterials(uint64_t first, uint64_t count, uint16_t* out) const;

 private:
  MeshFile(ReadOnlyFile file, const MeshHeader& header)
      : file_(std::move(file)), header_(header) {}
  ReadOnlyFile file_;
  MeshHeader header_;
  std::vector<std::string> names_;
};

// The material names of a version 2 mesh (header.names_bytes at header.NamesOffset()), checked.
absl::StatusOr<std::vector<std::string>> ReadMaterialNames(const ReadOnlyFile& file,
                                                           const MeshHeader& header);
// The offset of the first byte of `s` that is not valid UTF-8, if any.
std::optional<uint64_t> FirstInvalidUtf8(std::string_view s);

}  // namespace mortar::mesh
