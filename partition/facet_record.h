// The unit of the facet exchange: one facet with everything its new owner needs, so no rank has
// to fetch vertices a second time after the redistribution.
#pragma once

#include <cstdint>
#include <type_traits>

namespace mortar::partition {

struct FacetRecord {
  uint64_t header;     // Morton header = the facet's chunk
  uint64_t global_id;  // position in the mesh file
  uint64_t vertex[3];  // mesh vertex ids
  double xyz[9];       // the three vertices, f64 exactly as in the file
};
static_assert(sizeof(FacetRecord) == 112 && std::is_trivially_copyable_v<FacetRecord>);

}  // namespace mortar::partition
