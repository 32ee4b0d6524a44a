#include "mesh/mesh_format.h"

#include <cstring>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"

namespace mortar::mesh {
namespace {

// a*b+c in 64 bits, or false if it overflows.
bool MulAdd(uint64_t a, uint64_t b, uint64_t c, uint64_t* out) {
  unsigned __int128 r = static_cast<unsigned __int128>(a) * b + c;
  if (r >> 64) return false;
  *out = static_cast<uint64_t>(r);
  return true;
}

}  // namespace

uint32_t MinimalIndexBytes(uint64_t vertex_count) {
  return vertex_count < (uint64_t{1} << 32) ? 4 : 8;
}

std::array<uint8_t, kMeshHeaderBytes> EncodeMeshHeader(const MeshHeader& header) {
  std::array<uint8_t, kMeshHeaderBytes> out{};
  std::memcpy(out.data(), kMeshMagic.data(), 8);
  const uint32_t version = header.version();
  std::memcpy(out.data() + 8, &version, 4);
  std::memcpy(out.data() + 12, &header.index_bytes, 4);
  std::memcpy(out.data() + 16, &header.vertex_count, 8);
  std::memcpy(out.data() + 24, &header.facet_count, 8);
  if (version == kMeshVersion2) {
    std::memcpy(out.data() + 32, &header.material_bytes, 4);
    std::memcpy(out.data() + 40, &header.names_bytes, 8);
  }
  return out;
}

absl::StatusOr<MeshHeader> DecodeMeshHeader(const uint8_t* bytes, uint64_t available,
                                            uint64_t file_size, const std::string& path) {
  if (available < kMeshHeaderBytes) {
    return absl::InvalidArgumentError(absl::StrCat(
        path, ": file is ", file_size, " bytes, shorter than the 64-byte MORTMESH header"));
  }
  if (std::memcmp(bytes, kMeshMagic.data(), 8) != 0) {
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": offset 0: wrong magic, expected ASCII \"MORTMESH\""));
  }
  uint32_t version, index_bytes;
  MeshHeader h;
  std::memcpy(&version, bytes + 8, 4);
  std::memcpy(&index_bytes, bytes + 12, 4);
  std::memcpy(&h.vertex_count, bytes + 16, 8);
  std::memcpy(&h.facet_count, bytes + 24, 8);
  if (version != kMeshVersion && version != kMeshVersion2) {
    return absl::InvalidArgumentError(absl::StrCat(path, ": offset 8: unsupported version ",
                                                   version, " (this build reads versions 1 and 2)"));
  }
  if (version == kMeshVersion2) {
    std::memcpy(&h.material_bytes, bytes + 32, 4);
    std::memcpy(&h.names_bytes, bytes + 40, 8);
    if (h.material_bytes != 0 && h.material_bytes != 2) {
      return absl::InvalidArgumentError(absl::StrCat(path, ": offset 32: material_bytes is ",
                                                     h.material_bytes, ", must be 0 or 2"));
    }
    if (h.material_bytes == 2 && h.names_bytes == 0) {
      return absl::InvalidArgumentError(absl::StrCat(
          path, ": offset 40: names_bytes is 0 but the facets have material ids (material_bytes "
                "2): every id needs a name"));
    }
  }
  for (uint64_t at = version == kMeshVersion2 ? 36 : 32; at < kMeshHeaderBytes; ++at) {
    if (version == kMeshVersion2 && at >= 40 && at < 48) continue;  // names_bytes
    if (bytes[at] != 0) {
      return absl::InvalidArgumentError(
          absl::StrCat(path, ": offset ", at, ": reserved header byte is not zero"));
    }
  }
  if (index_bytes != 4 && index_bytes != 8) {
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": offset 12: index_bytes is ", index_bytes, ", must be 4 or 8"));
  }
  h.index_bytes = index_bytes;
  uint64_t facets_offset, expected;
  uint64_t materials_offset, names_offset;
  if (!MulAdd(kVertexBytes, h.vertex_count, kMeshHeaderBytes, &facets_offset) ||
      !MulAdd(h.FacetBytes(), h.facet_count, facets_offset, &materials_offset) ||
      !MulAdd(h.material_bytes, h.facet_count, materials_offset, &names_offset) ||
      !MulAdd(1, h.names_bytes, names_offset, &expected)) {
    return absl::InvalidArgumentError(absl::StrCat(
        path, ": header counts overflow: vertex_count ", h.vertex_count, " and facet_count ",
        h.facet_count, " with ", index_bytes, "-byte indices do not fit a 64-bit file size"));
  }
  if (file_size != expected) {
    return absl::InvalidArgumentError(absl::StrCat(
        path, ": file is ", file_size, " bytes but its header (", h.vertex_count, " vertices, ",
        h.facet_count, " facets, ", index_bytes, "-byte indices",
        h.version() == 2 ? absl::StrCat(", ", h.material_bytes, "-byte materials, ", h.names_bytes,
                                        " bytes of names")
                         : std::string(),
        ") implies ", expected, " bytes (",
        file_size < expected ? "truncated" : "padded", " by ",
        file_size < expected ? expected - file_size : file_size - expected, " bytes)"));
  }
  return h;
}

}  // namespace mortar::mesh
