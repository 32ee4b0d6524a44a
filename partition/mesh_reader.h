// Random-access reads of a .mesh file: the header checked once, then facet and vertex ranges.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "partition/file_io.h"
#include "partition/mesh_format.h"

namespace mortar::partition {

class MeshFile {
 public:
  // Opens `path` and checks its header against the file size (FORMATS.md §1).
  static absl::StatusOr<MeshFile> Open(const std::string& path);

  const MeshHeader& header() const { return header_; }
  const ReadOnlyFile& file() const { return file_; }
  const std::string& path() const { return file_.path(); }

  // Reads go through a read-only mapping of the file when one could be made (many small reads
  // cost a system call each otherwise: measured 8 us a read on this project's VMs) and fall back
  // to pread. The mapping is shared by moved-to objects and unmapped with the last of them.
  bool mapped() const { return map_ != nullptr; }

  // Reads facets [first, first + count) widened to u64 ids into out[0 .. 3*count). Does not check
  // the ids against vertex_count: the caller reports those with the facet id.
  absl::Status ReadFacets(uint64_t first, uint64_t count, uint64_t* out) const;
  // Reads vertices [first, first + count) into out[0 .. 3*count).
  absl::Status ReadVertices(uint64_t first, uint64_t count, double* out) const;

 private:
  MeshFile(ReadOnlyFile file, const MeshHeader& header, std::shared_ptr<const uint8_t> map)
      : file_(std::move(file)), header_(header), map_(std::move(map)) {}
  // Copies [offset, offset + bytes) out of the file; the range was checked by the caller.
  absl::Status Copy(uint64_t offset, void* dst, uint64_t bytes) const;
  ReadOnlyFile file_;
  MeshHeader header_;
  std::shared_ptr<const uint8_t> map_;
};

}  // namespace mortar::partition
