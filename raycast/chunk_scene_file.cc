// A prepared ChunkScene as a file (ChunkScene::Save / Load): what a restart from the chunk cache
// would otherwise compute again from the chunk and its halo (the f32 vertices, the quad pairing,
// grid patches, slot ids and slivers), so that only Embree's commit is left to do.
//
// Mortar's own file, not part of the chunk directory format. Little-endian: "MRTSCEN2", u64 key,
// u64 chunk header, u32 header bits, u32 zero; u64 facet, degenerate, halo and sliver counts;
// f64 bounds (6), origin (3), reach, margin; u32 quad_begin, triangle_begin; u64 resident bytes
// of vertices, indices, ids and halo; then 12 arrays, each a u64 count and its elements, padded
// to 8 bytes: f32 vertices (3 a vertex and one pad), RTCGrid patches (12 bytes), u32 first cell
// of each patch, u8 cell rotations, u32 quad indices, u8 quad rotations, u32 triangle indices,
// u64 slot ids, u16 slot materials (none, or one a slot), f64 sliver vertices (9 a sliver), u64
// sliver slots, sliver normals (u32 slot, 3 f32). Nothing follows the last array. A file of an
// older version ("MRTSCEN1": no materials) is stale, as one of another key is.
#include <cmath>
#include <cstring>
#include <filesystem>
#include <limits>
#include <type_traits>

#include "absl/strings/str_cat.h"
#include "common/file_io.h"
#include "common/status_macros.h"
#include "raycast/chunk_scene.h"

namespace mortar::raycast {
namespace {

constexpr char kMagic[8] = {'M', 'R', 'T', 'S', 'C', 'E', 'N', '2'};

struct FixedPart {
  char magic[8];
  uint64_t key;
  uint64_t header;
  uint32_t header_bits;
  uint32_t zero;
  uint64_t facet_count, degenerate_count, halo_count, sliver_count;
  double bounds[6];
  double origin[3];
  double reach, margin;
  uint32_t quad_begin, triangle_begin;
  uint64_t vertices_bytes, indices_bytes, ids_bytes, halo_bytes;
};
static_assert(sizeof(FixedPart) == 192 && std::is_trivially_copyable_v<FixedPart>);
static_assert(sizeof(RTCGrid) == 12);

uint64_t Padded(uint64_t bytes) { return (bytes + 7) & ~uint64_t{7}; }

template <typename T>
absl::Status WriteArray(AtomicFileWriter& out, const std::vector<T>& v) {
  const uint64_t count = v.size();
  MORTAR_RETURN_IF_ERROR(out.Write(&count, sizeof(count)));
  MORTAR_RETURN_IF_ERROR(out.Write(v.data(), v.size() * sizeof(T)));
  static constexpr char kZeros[8] = {};
  const uint64_t bytes = v.size() * sizeof(T);
  return out.Write(kZeros, Padded(bytes) - bytes);
}

// Reads the file's arrays in order, each error naming the path and the offset.
class Reader {
 public:
  Reader(const std::string& path, std::string bytes) : path_(path), bytes_(std::move(bytes)) {}

  absl::Status Error(uint64_t offset, const std::string& what) const {
    return absl::DataLossError(absl::StrCat(path_, ": offset ", offset, ": ", what));
  }
  template <typename T>
  absl::Status Array(const char* name, std::vector<T>& v) {
    uint64_t count = 0;
    if (bytes_.size() - at_ < sizeof(count)) return Error(at_, absl::StrCat("no ", name, " count"));
    std::memcpy(&count, bytes_.data() + at_, sizeof(count));
    const uint64_t left = bytes_.size() - at_ - sizeof(count);
    if (count > left / sizeof(T) || Padded(count * sizeof(T)) > left) {
      return Error(at_, absl::StrCat(count, " ", name, " in the ", left, " bytes left"));
    }
    start_ = at_ + sizeof(count);
    v.resize(count);
    // An empty vector's data() may be null, and memcpy(nullptr, ..., 0) is undefined (UBSan).
    if (count > 0) std::memcpy(v.data(), bytes_.data() + start_, count * sizeof(T));
    at_ = start_ + Padded(count * sizeof(T));
    return absl::OkStatus();
  }
  // The offset of element i of the array read last, of `size` bytes each.
  uint64_t Offset(uint64_t i, uint64_t size) const { return start_ + i * size; }
  uint64_t at() const { return at_; }
  void Skip(uint64_t bytes) { at_ += bytes; }
  uint64_t size() const { return bytes_.size(); }
  const char* data() const { return bytes_.data(); }

 private:
  std::string path_;
  std::string bytes_;
  uint64_t at_ = 0;
  uint64_t start_ = 0;
};

bool ValidRotations(uint8_t r) { return (r & 3) <= 2 && ((r >> 2) & 3) <= 2 && (r >> 4) == 0; }

}  // namespace

std::string ChunkScene::LayoutKey(const ChunkSceneOptions& o) {
  return absl::StrCat("frame=", o.frame == SceneFrame::kChunk ? "chunk" : "world",
                      " quads=", o.quads ? 1 : 0, " grids=", o.quads && o.grids ? 1 : 0,
                      " seam_test=", o.seam_test ? 1 : 0);
}

absl::Status ChunkScene::Save(const std::string& path, uint64_t key) const {
  if (!geometry_resident_) {
    return absl::FailedPreconditionError(absl::StrCat(
        name_, ": committed without its own geometry (Embree's leaves hold it); save before Commit"));
  }
  MORTAR_ASSIGN_OR_RETURN(AtomicFileWriter out, AtomicFileWriter::Create(path, /*overwrite=*/true));
  FixedPart h{};
  std::memcpy(h.magic, kMagic, sizeof(kMagic));
  h.key = key;
  h.header = header_;
  h.header_bits = static_cast<uint32_t>(header_bits_);
  h.facet_count = facet_count_;
  h.degenerate_count = degenerate_count_;
  h.halo_count = halo_count_;
  h.sliver_count = sliver_count_;
  std::memcpy(h.bounds, bounds_.data(), sizeof(h.bounds));
  std::memcpy(h.origin, origin_.data(), sizeof(h.origin));
  h.reach = reach_;
  h.margin = margin_;
  h.quad_begin = quad_begin_;
  h.triangle_begin = triangle_begin_;
  h.vertices_bytes = resident_.vertices;
  h.indices_bytes = resident_.indices;
  h.ids_bytes = resident_.ids;
  h.halo_bytes = resident_.halo;
  MORTAR_RETURN_IF_ERROR(out.Write(&h, sizeof(h)));
  std::vector<uint64_t> slot_ids(ids_.size());
  for (size_t i = 0; i < slot_ids.size(); ++i) slot_ids[i] = ids_[i];
  MORTAR_RETURN_IF_ERROR(WriteArray(out, vertices_));
  MORTAR_RETURN_IF_ERROR(WriteArray(out, grids_));
  MORTAR_RETURN_IF_ERROR(WriteArray(out, grid_first_cell_));
  MORTAR_RETURN_IF_ERROR(WriteArray(out, cell_rotations_));
  MORTAR_RETURN_IF_ERROR(WriteArray(out, quads_));
  MORTAR_RETURN_IF_ERROR(WriteArray(out, quad_rotations_));
  MORTAR_RETURN_IF_ERROR(WriteArray(out, triangles_));
  MORTAR_RETURN_IF_ERROR(WriteArray(out, slot_ids));
  MORTAR_RETURN_IF_ERROR(WriteArray(out, materials_));
  MORTAR_RETURN_IF_ERROR(WriteArray(out, sliver_xyz_));
  MORTAR_RETURN_IF_ERROR(WriteArray(out, sliver_prims_));
  MORTAR_RETURN_IF_ERROR(WriteArray(out, sliver_normals_));
  return out.Commit();
}

absl::StatusOr<std::unique_ptr<ChunkScene>> ChunkScene::Load(std::shared_ptr<EmbreeDevice> device,
                                                             const std::string& path, uint64_t key,
                                                             uint64_t header, int header_bits,
                                                             const ChunkSceneOptions& options,
                                                             uint64_t mesh_facets,
                                                             uint32_t material_count) {
  if (device == nullptr) return absl::InvalidArgumentError("ChunkScene::Load: no device");
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) {
    return absl::NotFoundError(absl::StrCat(path, ": no scene file"));
  }
  MORTAR_ASSIGN_OR_RETURN(std::string bytes, ReadWholeFile(path));
  Reader in(path, std::move(bytes));
  FixedPart h{};
  if (in.size() < sizeof(h)) {
    return in.Error(0, absl::StrCat(in.size(), " bytes, shorter than the ", sizeof(h),
                                    "-byte header"));
  }
  std::memcpy(&h, in.data(), sizeof(h));
  in.Skip(sizeof(h));
  if (std::memcmp(h.magic, kMagic, sizeof(kMagic) - 1) != 0) {
    return in.Error(0, "not a Mortar scene file");
  }
  if (h.magic[7] != kMagic[7]) {
    return absl::FailedPreconditionError(absl::StrCat(path, ": offset 7: scene file version ",
                                                      std::string(1, h.magic[7]), ", not ",
                                                      std::string(1, kMagic[7]), " (stale)"));
  }
  if (h.key != key) {
    return absl::FailedPreconditionError(
        absl::StrCat(path, ": offset 8: made from other chunks or another layout (stale)"));
  }
  if (h.header != header || h.header_bits != static_cast<uint32_t>(header_bits) || h.zero != 0) {
    return in.Error(16, absl::StrCat("chunk ", h.header, " (", h.header_bits, " bits), expected ",
                                     header, " (", header_bits, " bits)"));
  }
  std::unique_ptr<ChunkScene> s(new ChunkScene(std::move(device), options));
  s->name_ = absl::StrCat("chunk ", header, " (", header_bits, " bits)");
  s->header_ = header;
  s->header_bits_ = header_bits;
  std::vector<uint64_t> slot_ids;
  MORTAR_RETURN_IF_ERROR(in.Array("vertex coordinates", s->vertices_));
  const uint64_t vertices_at = in.Offset(0, 4);
  if (s->vertices_.size() % 3 != 1) {
    return in.Error(vertices_at - 8, absl::StrCat(s->vertices_.size(),
                                                  " vertex floats: not 3 a vertex and a pad"));
  }
  for (size_t i = 0; i < s->vertices_.size(); ++i) {
    if (!std::isfinite(s->vertices_[i])) {
      return in.Error(in.Offset(i, 4), absl::StrCat("vertex ", i / 3, " is not finite"));
    }
  }
  const uint64_t nv = s->vertices_.size() / 3;
  auto check_indices = [&](const std::vector<uint32_t>& v, const char* what) -> absl::Status {
    for (size_t i = 0; i < v.size(); ++i) {
      if (v[i] >= nv) {
        return in.Error(in.Offset(i, 4), absl::StrCat(what, " index ", v[i],
                                                      " is not below the vertex count ", nv));
      }
    }
    return absl::OkStatus();
  };
  MORTAR_RETURN_IF_ERROR(in.Array("grid patches", s->grids_));
  for (size_t p = 0; p < s->grids_.size(); ++p) {
    const RTCGrid& g = s->grids_[p];
    const uint64_t last = uint64_t{g.startVertexID} + uint64_t{g.stride} * (g.height - 1u) +
                          g.width - 1u;
    if (g.width < 2 || g.height < 2 || g.stride < g.width || last >= nv) {
      return in.Error(in.Offset(p, 12), absl::StrCat("grid patch ", p, " (", g.width, " x ",
                                                     g.height, ") is outside the vertices"));
    }
  }
  MORTAR_RETURN_IF_ERROR(in.Array("patch first cells", s->grid_first_cell_));
  uint64_t cells = 0;
  if (s->grid_first_cell_.size() != s->grids_.size()) {
    return in.Error(in.Offset(0, 4) - 8, "not one first cell a grid patch");
  }
  for (size_t p = 0; p < s->grids_.size(); ++p) {
    if (s->grid_first_cell_[p] != cells) {
      return in.Error(in.Offset(p, 4), absl::StrCat("patch ", p, " starts at cell ",
                                                    s->grid_first_cell_[p], ", not ", cells));
    }
    cells += uint64_t{s->grids_[p].width - 1u} * (s->grids_[p].height - 1u);
  }
  MORTAR_RETURN_IF_ERROR(in.Array("cell rotations", s->cell_rotations_));
  if (s->cell_rotations_.size() != cells) {
    return in.Error(in.Offset(0, 1) - 8, absl::StrCat(s->cell_rotations_.size(),
                                                      " cell rotations for ", cells, " cells"));
  }
  for (size_t i = 0; i < cells; ++i) {
    if (!ValidRotations(s->cell_rotations_[i])) {
      return in.Error(in.Offset(i, 1), absl::StrCat("cell ", i, ": bad rotations"));
    }
  }
  MORTAR_RETURN_IF_ERROR(in.Array("quad indices", s->quads_));
  MORTAR_RETURN_IF_ERROR(check_indices(s->quads_, "quad"));
  MORTAR_RETURN_IF_ERROR(in.Array("quad rotations", s->quad_rotations_));
  if (s->quads_.size() != 4 * s->quad_rotations_.size()) {
    return in.Error(in.Offset(0, 1) - 8, absl::StrCat(s->quad_rotations_.size(),
                                                      " quad rotations for ", s->quads_.size(),
                                                      " quad indices"));
  }
  for (size_t i = 0; i < s->quad_rotations_.size(); ++i) {
    if (!ValidRotations(s->quad_rotations_[i])) {
      return in.Error(in.Offset(i, 1), absl::StrCat("quad ", i, ": bad rotations"));
    }
  }
  MORTAR_RETURN_IF_ERROR(in.Array("triangle indices", s->triangles_));
  if (s->triangles_.size() % 3 != 0) {
    return in.Error(in.Offset(0, 4) - 8, "triangle indices not 3 a triangle");
  }
  MORTAR_RETURN_IF_ERROR(check_indices(s->triangles_, "triangle"));
  const uint64_t slots = 2 * cells + 2 * s->quad_rotations_.size() + s->triangles_.size() / 3;
  if (h.quad_begin != 2 * cells || h.triangle_begin != 2 * cells + 2 * s->quad_rotations_.size() ||
      slots >= std::numeric_limits<uint32_t>::max()) {
    return in.Error(152, absl::StrCat("slots begin at ", h.quad_begin, " and ", h.triangle_begin,
                                      " for ", cells, " cells and ", s->quad_rotations_.size(),
                                      " quads"));
  }
  MORTAR_RETURN_IF_ERROR(in.Array("slot ids", slot_ids));
  if (slot_ids.size() != slots) {
    return in.Error(in.Offset(0, 8) - 8, absl::StrCat(slot_ids.size(), " ids for ", slots,
                                                      " slots"));
  }
  for (size_t i = 0; i < slots; ++i) {
    if (slot_ids[i] >= mesh_facets) {
      return in.Error(in.Offset(i, 8), absl::StrCat("slot ", i, ": id ", slot_ids[i],
                                                    " is not a facet of the mesh"));
    }
  }
  MORTAR_RETURN_IF_ERROR(in.Array("slot materials", s->materials_));
  if (s->materials_.size() != (material_count > 0 ? slots : 0)) {
    return in.Error(
        in.Offset(0, 2) - 8,
        absl::StrCat(s->materials_.size(), " materials for ", slots, " slots of a mesh ",
                     material_count > 0 ? "with" : "without", " materials"));
  }
  for (size_t i = 0; i < s->materials_.size(); ++i) {
    if (s->materials_[i] >= material_count) {
      return in.Error(in.Offset(i, 2),
                      absl::StrCat("slot ", i, ": material ", s->materials_[i],
                                   " is not below the ", material_count, " names"));
    }
  }
  MORTAR_RETURN_IF_ERROR(in.Array("sliver coordinates", s->sliver_xyz_));
  for (size_t i = 0; i < s->sliver_xyz_.size(); ++i) {
    if (!std::isfinite(s->sliver_xyz_[i])) {
      return in.Error(in.Offset(i, 8), absl::StrCat("sliver ", i / 9, " is not finite"));
    }
  }
  MORTAR_RETURN_IF_ERROR(in.Array("sliver slots", s->sliver_prims_));
  MORTAR_RETURN_IF_ERROR(in.Array("sliver normals", s->sliver_normals_));
  const uint64_t n = s->sliver_prims_.size();
  if (s->sliver_xyz_.size() != 9 * n || s->sliver_normals_.size() != n || h.sliver_count != n) {
    return in.Error(in.Offset(0, 16) - 8, absl::StrCat(n, " slivers with ", s->sliver_xyz_.size(),
                                                       " coordinates and ",
                                                       s->sliver_normals_.size(), " normals"));
  }
  for (size_t i = 0; i < n; ++i) {
    if (s->sliver_prims_[i] >= slots || s->sliver_normals_[i].prim >= slots) {
      return in.Error(in.Offset(i, 16), absl::StrCat("sliver ", i, " is not a slot"));
    }
  }
  if (in.at() != in.size()) {
    return in.Error(in.at(), absl::StrCat(in.size() - in.at(), " bytes after the last array"));
  }
  bool finite = std::isfinite(h.reach) && std::isfinite(h.margin);
  for (double c : h.bounds) finite = finite && std::isfinite(c);
  for (double c : h.origin) finite = finite && std::isfinite(c);
  if (!finite || h.degenerate_count > h.facet_count || h.halo_count > slots) {
    return in.Error(32, "the counts or the frame are not a chunk's");
  }
  s->facet_count_ = h.facet_count;
  s->degenerate_count_ = h.degenerate_count;
  s->halo_count_ = h.halo_count;
  std::memcpy(s->bounds_.data(), h.bounds, sizeof(h.bounds));
  std::memcpy(s->origin_.data(), h.origin, sizeof(h.origin));
  s->reach_ = h.reach;
  s->margin_ = h.margin;
  for (int a = 0; a < 3; ++a) {
    s->widened_[a] = s->bounds_[a] - s->margin_;
    s->widened_[a + 3] = s->bounds_[a + 3] + s->margin_;
  }
  s->quad_begin_ = h.quad_begin;
  s->triangle_begin_ = h.triangle_begin;
  s->ids_ = FacetIds(slot_ids);
  s->resident_.vertices = h.vertices_bytes;
  s->resident_.indices = h.indices_bytes;
  s->resident_.ids = h.ids_bytes;
  s->resident_.halo = h.halo_bytes;
  s->resident_.materials = s->materials_.size() * sizeof(uint16_t) - s->HaloMaterialBytes();
  MORTAR_RETURN_IF_ERROR(s->BuildSliverTracer());
  return s;
}

}  // namespace mortar::raycast
