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
  BigVector<uint64_t> refs(3 * slice.size());
  MORTAR_RETURN_IF_ERROR(mesh.ReadFacets(slice.begin, slice.size(), refs.data()));
  out.bytes_read += slice.size() * h.FacetBytes();
  uint64_t worst = 0;
  for (uint64_t id : refs) worst = std::max(worst, id);
  if (!refs.empty() && worst >= h.vertex_count) {
    for (uint64_t i = 0; i < refs.size(); ++i) {
      if (refs[i] < h.vertex_count) continue;
      const uint64_t facet = slice.begin + i / 3;
      return absl::InvalidArgumentError(absl::StrCat(
          mesh.path(), ": offset ", h.FacetOffset(facet) + (i % 3) * h.index_bytes, ": facet ",
          facet, " vertex ", i % 3, " is ", refs[i], ", but the mesh has ", h.vertex_count,
          " vertices"));
    }
  }
  MORTAR_ASSIGN_OR_RETURN(out.remap, DedupAndRemap(refs.data(), refs.size(), h.vertex_count));
  refs = {};
  out.xyz.resize(3 * out.remap.unique_ids.size());
  MORTAR_RETURN_IF_ERROR(FetchVertices(mesh, out.remap.unique_ids.data(),
                                       out.remap.unique_ids.size(), out.xyz.data(),
                                       &out.bytes_read));
  return out;
}

}  // namespace mortar::partition
