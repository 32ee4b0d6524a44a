// The .mesh binary layout of FORMATS.md §1: header encoding, offsets and size checks.
#pragma once

#include <array>
#include <bit>
#include <cstdint>
#include <string>
#include <string_view>

#include "absl/status/statusor.h"

namespace mortar::mesh {

static_assert(std::endian::native == std::endian::little,
              "Mortar's file formats are little-endian and read by memcpy");

inline constexpr std::string_view kMeshMagic = "MORTMESH";
inline constexpr uint32_t kMeshVersion = 1;   // a mesh without materials
inline constexpr uint32_t kMeshVersion2 = 2;  // with per-facet materials (FORMATS.md §1.1)
inline constexpr uint64_t kMaxMaterials = uint64_t{1} << 16;  // u16 ids
inline constexpr uint64_t kMeshHeaderBytes = 64;
inline constexpr uint64_t kVertexBytes = 24;

struct MeshHeader {
  uint32_t index_bytes = 4;  // 4 (u32 ids) or 8 (u64 ids)
  uint64_t vertex_count = 0;
  uint64_t facet_count = 0;
  // Version 2 (FORMATS.md §1.1): 2 when every facet has a u16 material id, else 0; the bytes of
  // the material names (UTF-8, one per line, each ended by '\n'). A header with both 0 is
  // written as version 1.
  uint32_t material_bytes = 0;
  uint64_t names_bytes = 0;

  uint32_t version() const { return material_bytes == 0 && names_bytes == 0 ? 1 : 2; }
  uint64_t FacetBytes() const { return 3ull * index_bytes; }
  uint64_t VertexOffset(uint64_t vertex) const { return kMeshHeaderBytes + kVertexBytes * vertex; }
  uint64_t FacetsOffset() const { return VertexOffset(vertex_count); }
  uint64_t FacetOffset(uint64_t facet) const { return FacetsOffset() + FacetBytes() * facet; }
  uint64_t MaterialOffset(uint64_t facet) const {
    return FacetOffset(facet_count) + uint64_t{material_bytes} * facet;
  }
  uint64_t NamesOffset() const { return MaterialOffset(facet_count); }
  // Total file size the header implies; only meaningful once DecodeMeshHeader accepted it.
  uint64_t FileBytes() const { return NamesOffset() + names_bytes; }
};

// The narrowest index width FORMATS.md allows for a mesh of `vertex_count` vertices.
uint32_t MinimalIndexBytes(uint64_t vertex_count);

std::array<uint8_t, kMeshHeaderBytes> EncodeMeshHeader(const MeshHeader& header);

// Decodes and checks a 64-byte header against the actual file size: magic, version (1 or 2),
// index width, material_bytes (0 or 2, with names when 2), reserved bytes zero, counts whose byte
// size overflows 64 bits, and a file that is truncated or padded. Errors name `path` and the
// offending field or offset.
absl::StatusOr<MeshHeader> DecodeMeshHeader(const uint8_t* bytes, uint64_t available,
                                            uint64_t file_size, const std::string& path);

}  // namespace mortar::mesh
