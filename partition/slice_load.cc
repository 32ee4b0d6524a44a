#include "partition/slice_load.h"

#include <cmath>
#include <cstring>

#include "absl/strings/str_cat.h"
#include "partition/status_macros.h"

namespace mortar::partition {
namespace {

// Two wanted vertices this close are read together: reading 6 KiB extra costs less than a seek.
constexpr uint64_t kMaxGapVertices = 256;
// One read never spans more than this many vertices (24 MiB), bounding the staging buffer.
constexpr uint64_t kMaxSpanVertices = uint64_t{1} << 20;

absl::Status NonFiniteError(const MeshFile& mesh, uint64_t vertex, int axis, double value) {
  return absl::InvalidArgumentError(absl::StrCat(
      mesh.path(), ": offset ", mesh.header().VertexOffset(vertex) + 8 * axis, ": vertex ",
      vertex, " coordinate ", std::string(1, "xyz"[axis]), " is ", value,
      " (coordinates must be finite)"));
}

}  // namespace

FacetSlice SliceForRank(uint64_t facet_count, int rank, int ranks) {
  const uint64_t per_rank = facet_count / static_cast<uint64_t>(ranks);
  FacetSlice s;
  s.begin = per_rank * static_cast<uint64_t>(rank);
  s.end = rank == ranks - 1 ? facet_count : s.begin + per_rank;
  return s;
}

FacetSlice VertexSliceForRank(uint64_t vertex_count, int rank, int ranks) {
  return SliceForRank(vertex_count, rank, ranks);
}

absl::Status CheckVerticesFinite(const MeshFile& mesh, FacetSlice vertices, uint64_t* bytes_read) {
  constexpr uint64_t kBlock = 1 << 18;
  std::vector<double> xyz(3 * std::min(kBlock, vertices.size()));
  for (uint64_t v = vertices.begin; v < vertices.end; v += kBlock) {
    const uint64_t n = std::min(kBlock, vertices.end - v);
    MORTAR_RETURN_IF_ERROR(mesh.ReadVertices(v, n, xyz.data()));
    *bytes_read += n * kVertexBytes;
    bool finite = true;
    for (uint64_t i = 0; i < 3 * n; ++i) finite &= std::isfinite(xyz[i]);
    if (finite) continue;
    for (uint64_t i = 0; i < 3 * n; ++i) {
      if (!std::isfinite(xyz[i])) return NonFiniteError(mesh, v + i / 3, int(i % 3), xyz[i]);
    }
  }
  return absl::OkStatus();
}

absl::Status FetchVertices(const MeshFile& mesh, const uint64_t* ids, uint64_t count, double* out,
                           uint64_t* bytes_read) {
  std::vector<double> staging;
  size_t i = 0;
  while (i < count) {
    size_t j = i + 1;
    while (j < count && ids[j] - ids[j - 1] <= kMaxGapVertices &&
           ids[j] - ids[i] < kMaxSpanVertices) {
      ++j;
    }
    const uint64_t first = ids[i], span = ids[j - 1] - first + 1;
    if (span == j - i) {  // dense run: read straight into place
      MORTAR_RETURN_IF_ERROR(mesh.ReadVertices(first, span, out + 3 * i));
    } else {
      staging.resize(3 * span);
      MORTAR_RETURN_IF_ERROR(mesh.ReadVertices(first, span, staging.data()));
      for (size_t k = i; k < j; ++k) {
        std::memcpy(out + 3 * k, staging.data() + 3 * (ids[k] - first), kVertexBytes);
      }
    }
    *bytes_read += span * kVertexBytes;
    i = j;
  }
  return absl::OkStatus();
}

absl::StatusOr<LoadedSlice> LoadSlice(const MeshFile& mesh, FacetSlice slice) {
  const MeshHeader& h = mesh.header();
  LoadedSlice out;
  out.facets = slice;
  const uint64_t count = 3 * slice.size();
  const bool packed_fits = PackedRefsFit(count, h.vertex_count);
  const int slot_bits = BitWidth(count == 0 ? 0 : count - 1);
  // Facets are read in blocks straight into the packed sort keys, never held widened.
  BigVector<uint64_t> keys(count);
  constexpr uint64_t kBlock = 1 << 16;
  std::vector<uint64_t> ids(3 * std::min(kBlock, slice.size()));
  for (uint64_t b = 0; b < slice.size(); b += kBlock) {
    const uint64_t m = std::min(kBlock, slice.size() - b);
    MORTAR_RETURN_IF_ERROR(mesh.ReadFacets(slice.begin + b, m, ids.data()));
    for (uint64_t i = 0; i < 3 * m; ++i) {
      if (ids[i] < h.vertex_count) continue;
      const uint64_t facet = slice.begin + b + i / 3;
      return absl::InvalidArgumentError(absl::StrCat(
          mesh.path(), ": offset ", h.FacetOffset(facet) + (i % 3) * h.index_bytes, ": facet ",
          facet, " vertex ", i % 3, " is ", ids[i], ", but the mesh has ", h.vertex_count,
          " vertices"));
    }
    uint64_t* dst = keys.data() + 3 * b;
    if (packed_fits) {
      for (uint64_t i = 0; i < 3 * m; ++i) dst[i] = (ids[i] << slot_bits) | (3 * b + i);
    } else {
      std::memcpy(dst, ids.data(), 3 * m * sizeof(uint64_t));
    }
  }
  out.bytes_read += slice.size() * h.FacetBytes();
  if (packed_fits) {
    MORTAR_ASSIGN_OR_RETURN(out.remap, RemapPackedRefs(keys, h.vertex_count));
  } else {
    MORTAR_ASSIGN_OR_RETURN(out.remap, DedupAndRemap(keys.data(), count, h.vertex_count));
  }
  keys = {};
  out.xyz.resize(3 * out.remap.unique_ids.size());
  MORTAR_RETURN_IF_ERROR(FetchVertices(mesh, out.remap.unique_ids.data(),
                                       out.remap.unique_ids.size(), out.xyz.data(),
                                       &out.bytes_read));
  return out;
}

}  // namespace mortar::partition
