// Random-access reads of a .mesh file: the header checked once, then facet and vertex ranges.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/file_io.h"
#include "mesh/mesh_format.h"

namespace mortar::mesh {

class MeshFile {
 public:
  // Opens `path` and checks its header against the file size (FORMATS.md §1).
  static absl::StatusOr<MeshFile> Open(const std::string& path);

  const MeshHeader& header() const { return header_; }
  const ReadOnlyFile& file() const { return file_; }
  const std::string& path() const { return file_.path(); }

  // Reads facets [first, first + count) widened to u64 ids into out[0 .. 3*count). Does not check
  // the ids against vertex_count: the caller reports those with the facet id.
  absl::Status ReadFacets(uint64_t first, uint64_t count, uint64_t* out) const;
  // Reads vertices [first, first + count) into out[0 .. 3*count).
  absl::Status ReadVertices(uint64_t first, uint64_t count, double* out) const;

 private:
  MeshFile(ReadOnlyFile file, const MeshHeader& header)
      : file_(std::move(file)), header_(header) {}
  ReadOnlyFile file_;
  MeshHeader header_;
};

}  // namespace mortar::mesh
