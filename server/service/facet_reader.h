// The geometry of facets by global id, read by the gateway from the mesh file for GetFacets: facets
// in blocks, their vertices by sorted unique id with neighbouring ids coalesced into one read.
#pragma once

#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "mesh/mesh_reader.h"

namespace mortar::server {

class FacetReader {
 public:
  static absl::StatusOr<FacetReader> Open(const std::string& mesh_path);

  uint64_t facet_count() const { return mesh_.header().facet_count; }

  // Writes 9 doubles per facet (v0, v1, v2) of facets `ids` into `xyz`. An id past the facet
  // count is INVALID_ARGUMENT naming its position in the request: `first_position` + its index.
  absl::Status Read(std::span<const uint64_t> ids, uint64_t first_position,
                    std::vector<double>& xyz) const;
  // The same for facets [first, first + count).
  absl::Status ReadRange(uint64_t first, uint64_t count, std::vector<double>& xyz) const;

 private:
  explicit FacetReader(mesh::MeshFile mesh) : mesh_(std::move(mesh)) {}
  absl::Status Gather(std::span<const uint64_t> corners, std::vector<double>& xyz) const;

  mesh::MeshFile mesh_;
};

}  // namespace mortar::server
