// Writing .mesh files: a streaming writer for generators and a one-call writer for converters.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/file_io.h"
#include "mesh/mesh_format.h"

namespace mortar::mesh {

// A whole mesh in memory: what converters produce. xyz holds 3 doubles per vertex, facets 3
// vertex ids per facet.
struct MeshData {
  std::vector<double> xyz;
  std::vector<uint64_t> facets;
  // Per facet, a material id < material_names.size(); both empty for a mesh without materials
  // (written as version 1).
  std::vector<uint16_t> materials = {};  // (initialised, so that {xyz, facets} stays enough)
  std::vector<std::string> material_names = {};
  // What a reader of another tool's file skipped or assumed, one line each, for the log.
  std::vector<std::string> warnings = {};
  uint64_t vertex_count() const { return xyz.size() / 3; }
  uint64_t facet_count() const { return facets.size() / 3; }
};

// Streams a mesh whose counts are known up front: all vertices first, then all facets, in blocks
// of any size. Every coordinate must be finite and every id < vertex_count; the file appears at
// `path` only when Commit() succeeds.
class MeshWriter {
 public:
  static absl::StatusOr<MeshWriter> Create(const std::string& path, const MeshHeader& header,
                                           bool overwrite);

  absl::Status AppendVertices(const double* xyz, uint64_t count);
  absl::Status AppendFacets(const uint64_t* ids, uint64_t count);
  // Version 2 only, after every facet: the material ids (each < the names' count), then the
  // names, each of them UTF-8 without '\n' (their bytes are header.names_bytes, MaterialNamesBytes).
  absl::Status AppendMaterials(const uint16_t* ids, uint64_t count);
  absl::Status AppendMaterialNames(const std::vector<std::string>& names);
  absl::Status Commit();

  uint64_t vertices_written() const { return vertices_written_; }
  uint64_t facets_written() const { return facets_written_; }

 private:
  MeshWriter(AtomicFileWriter file, const MeshHeader& header)
      : file_(std::move(file)), header_(header) {}
  AtomicFileWriter file_;
  MeshHeader header_;
  uint64_t vertices_written_ = 0;
  uint64_t facets_written_ = 0;
  uint64_t materials_written_ = 0;
  bool names_written_ = false;
  std::vector<uint32_t> narrow_;
};

// The names section's bytes for `names` (each name and its '\n').
uint64_t MaterialNamesBytes(const std::vector<std::string>& names);

// Writes `mesh` to `path` with the narrowest index width (or `index_bytes` when given).
absl::Status WriteMesh(const std::string& path, const MeshData& mesh, bool overwrite,
                       std::optional<uint32_t> index_bytes = std::nullopt);

}  // namespace mortar::mesh
