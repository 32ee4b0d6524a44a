// The unit of the facet exchange. Coordinates do not travel: the new owner reads its chunks'
// vertices from the mesh file, by sorted unique id, which for spatially compact chunks coalesces
// into few reads and costs far less than shipping 72 bytes of f64 per facet.
//
// Two widths, chosen per mesh: 24 bytes a facet when every facet and vertex id fits in 32 bits
// (any mesh under 4 G facets and 4 G vertices), 40 bytes otherwise. Records are the largest array
// alive while chunks are built, so their width sets the partitioner's peak memory.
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

struct CompactFacetRecord {
  uint64_t header;
  uint32_t global_id;
  uint32_t vertex[3];
};
static_assert(sizeof(CompactFacetRecord) == 24 &&
              std::is_trivially_copyable_v<CompactFacetRecord>);

// The same with the facet's u16 material id (FORMATS.md §1.1), for meshes that have materials:
// a mesh without them pays nothing.
struct MaterialFacetRecord {
  uint64_t header;
  uint64_t global_id;
  uint64_t vertex[3];
  uint16_t material;
  uint16_t pad[3];
};
static_assert(sizeof(MaterialFacetRecord) == 48 &&
              std::is_trivially_copyable_v<MaterialFacetRecord>);

struct CompactMaterialFacetRecord {
  uint64_t header;
  uint32_t global_id;
  uint32_t vertex[3];
  uint16_t material;
  uint16_t pad[3];
};
static_assert(sizeof(CompactMaterialFacetRecord) == 32 &&
              std::is_trivially_copyable_v<CompactMaterialFacetRecord>);

template <class Record>
inline constexpr bool kRecordHasMaterial = requires(Record r) { r.material; };

// Whether a mesh of these counts may use CompactFacetRecord.
inline bool CompactRecordsFit(uint64_t facet_count, uint64_t vertex_count) {
  return facet_count <= (uint64_t{1} << 32) && vertex_count <= (uint64_t{1} << 32);
}

}  // namespace mortar::partition
