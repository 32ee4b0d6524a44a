#include "partition/slice_load.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <utility>
#include <cstring>

#include "absl/strings/str_cat.h"
#include "common/status_macros.h"

namespace mortar::partition {
namespace {

// Two wanted vertices this close are read together: reading 6 KiB extra costs less than a seek.
constexpr uint64_t kMaxGapVertices = 256;
// One read never spans more than this many vertices (24 MiB), bounding the staging buffer.
constexpr uint64_t kMaxSpanVertices = uint64_t{1} << 20;

absl::Status NonFiniteError(const mesh::MeshFile& mesh, uint64_t vertex, int axis, double value) {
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

absl::Status CheckVerticesFinite(const mesh::MeshFile& mesh, FacetSlice vertices, uint64_t* bytes_read) {
  constexpr uint64_t kBlock = 1 << 18;
  std::vector<double> xyz(3 * std::min(kBlock, vertices.size()));
  for (uint64_t v = vertices.begin; v < vertices.end; v += kBlock) {
    const uint64_t n = std::min(kBlock, vertices.end - v);
    MORTAR_RETURN_IF_ERROR(mesh.ReadVertices(v, n, xyz.data()));
    *bytes_read += n * mesh::kVertexBytes;
    bool finite = true;
    for (uint64_t i = 0; i < 3 * n; ++i) finite &= std::isfinite(xyz[i]);
    if (finite) continue;
    for (uint64_t i = 0; i < 3 * n; ++i) {
      if (!std::isfinite(xyz[i])) return NonFiniteError(mesh, v + i / 3, int(i % 3), xyz[i]);
    }
  }
  return absl::OkStatus();
}

absl::Status FetchVertices(const mesh::MeshFile& mesh, const uint64_t* ids, uint64_t count, double* out,
                           uint64_t* bytes_read, BigVector<double>* staging_buffer) {
  BigVector<double> own;
  BigVector<double>& staging = staging_buffer != nullptr ? *staging_buffer : own;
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
        std::memcpy(out + 3 * k, staging.data() + 3 * (ids[k] - first), mesh::kVertexBytes);
      }
    }
    *bytes_read += span * mesh::kVertexBytes;
    i = j;
  }
  return absl::OkStatus();
}

namespace {

// Walks references sorted by vertex id, id_of(k) and slot_of(k) giving the k-th one, fetching the
// vertices in batches of unique ids and scattering x, y to corner_xy[2 * slot].
template <class IdOf, class SlotOf>
absl::Status ScatterCorners(const mesh::MeshFile& mesh, uint64_t count, IdOf id_of, SlotOf slot_of,
                            LoadedSlice& out) {
  constexpr size_t kBatch = 1 << 16;
  constexpr double kInf = std::numeric_limits<double>::infinity();
  double lo[3] = {kInf, kInf, kInf}, hi[3] = {-kInf, -kInf, -kInf};
  std::vector<uint64_t> ids;
  std::vector<double> xyz(3 * kBatch);
  BigVector<double> staging;
  ids.reserve(kBatch);
  uint64_t i = 0;
  while (i < count) {
    ids.clear();
    uint64_t j = i;
    for (; j < count; ++j) {
      const uint64_t id = id_of(j);
      if (ids.empty() || id != ids.back()) {
        if (ids.size() == kBatch) break;
        ids.push_back(id);
      }
    }
    MORTAR_RETURN_IF_ERROR(FetchVertices(mesh, ids.data(), ids.size(), xyz.data(),
                                         &out.bytes_read, &staging));
    for (size_t u = 0; u < ids.size(); ++u) {
      for (int a = 0; a < 3; ++a) {
        lo[a] = std::min(lo[a], xyz[3 * u + a]);
        hi[a] = std::max(hi[a], xyz[3 * u + a]);
      }
    }
    size_t u = 0;
    for (uint64_t k = i; k < j; ++k) {
      if (id_of(k) != ids[u]) ++u;
      const uint64_t slot = slot_of(k);
      out.corner_xy[2 * slot] = xyz[3 * u];
      out.corner_xy[2 * slot + 1] = xyz[3 * u + 1];
    }
    i = j;
  }
  out.box = {lo[0], lo[1], lo[2], hi[0], hi[1], hi[2]};
  return absl::OkStatus();
}

}  // namespace

absl::StatusOr<LoadedSlice> LoadSlice(const mesh::MeshFile& mesh, FacetSlice slice) {
  const mesh::MeshHeader& h = mesh.header();
  LoadedSlice out;
  out.facets = slice;
  const uint64_t count = 3 * slice.size();
  const bool packed = PackedRefsFit(count, h.vertex_count);
  const int slot_bits = BitWidth(count == 0 ? 0 : count - 1);
  const int id_bits = BitWidth(h.vertex_count == 0 ? 0 : h.vertex_count - 1);
  // Facets are read in blocks straight into the sort keys (id << slot_bits | slot).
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
    if (packed) {
      for (uint64_t i = 0; i < 3 * m; ++i) dst[i] = (ids[i] << slot_bits) | (3 * b + i);
    } else {
      std::memcpy(dst, ids.data(), 3 * m * sizeof(uint64_t));
    }
  }
  out.bytes_read += slice.size() * h.FacetBytes();
  out.corner_xy.resize(2 * count);
  if (packed) {
    {
      BigVector<uint64_t> scratch;
      RadixSortBits(keys, slot_bits, slot_bits + id_bits, scratch);
    }
    const uint64_t mask = (uint64_t{1} << slot_bits) - 1;
    MORTAR_RETURN_IF_ERROR(ScatterCorners(
        mesh, count, [&](uint64_t k) { return keys[k] >> slot_bits; },
        [&](uint64_t k) { return keys[k] & mask; }, out));
  } else {
    // Ids and slots too wide to pack into 64 bits: a comparison sort of pairs.
    std::vector<std::pair<uint64_t, uint64_t>> pairs(count);
    for (uint64_t i = 0; i < count; ++i) pairs[i] = {keys[i], i};
    keys = {};
    std::sort(pairs.begin(), pairs.end());
    MORTAR_RETURN_IF_ERROR(ScatterCorners(
        mesh, count, [&](uint64_t k) { return pairs[k].first; },
        [&](uint64_t k) { return pairs[k].second; }, out));
  }
  return out;
}

}  // namespace mortar::partition
