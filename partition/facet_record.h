// The unit of the facet exchange: 40 bytes a facet. Coordinates do not travel: the new owner
// reads its chunks' vertices from the mesh file, by sorted unique id, which for spatially compact
// chunks coalesces into few reads and costs far less than shipping 72 bytes of f64 per facet.
#pragma once

#include <cstdint>
#include <type_traits>

namespace mortar::partition {

struct FacetRecord {
  uint64_t header;     // Morton header = the facet's chunk
  uint64_t global_id;  // position in the mesh file
  uint64_t vertex[3];  // mesh vertex ids
};
static_assert(sizeof(FacetRecord) == 40 && std::is_trivially_copyable_v<FacetRecord>);

}  // namespace mortar::partition
