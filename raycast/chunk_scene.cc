// Building a ChunkScene: the chunk frame, the rebased f32 vertices, the degenerate-facet filter,
// the Embree geometry and scene, and the resident-bytes account.
#include "raycast/chunk_scene.h"

#include <bit>
#include <chrono>
#include <cmath>
#include <functional>
#include <limits>
#include <mutex>
#include <unordered_map>
#include <utility>

#include "absl/strings/str_cat.h"
#include "common/ray.h"
#include "common/status_macros.h"
#include "raycast/grid_patches.h"
#include "raycast/quad_pairs.h"
#include "raycast/triangle.h"

namespace mortar::raycast {
namespace {

// Box sides grow by this many parts of the largest local coordinate: hundreds of f32 ulps
// (2^-23 each), far more than the f32 rounding of the vertices and of the rebased origin.
constexpr double kMarginPerLocalExtent = 0x1p-16;

// One geometry of `type` (triangles, quads or grids) over shared f32 vertices (3 floats each,
// one more readable after the last) and its u32 index tuples or RTCGrid records, committed and
// attached to `scene` as `id`.
absl::Status AttachGeometry(const EmbreeDevice& device, RTCScene scene, unsigned id,
                            RTCGeometryType type, const float* vertices, size_t vertex_count,
                            const void* prims, size_t prim_count, RTCBuildQuality quality,
                            const std::string& what) {
  RTCGeometry geom = rtcNewGeometry(device.get(), type);
  MORTAR_RETURN_IF_ERROR(device.CheckError(absl::StrCat(what, ": rtcNewGeometry")));
  rtcSetSharedGeometryBuffer(geom, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3, vertices, 0,
                             3 * sizeof(float), vertex_count);
  switch (type) {
    case RTC_GEOMETRY_TYPE_GRID:
      rtcSetSharedGeometryBuffer(geom, RTC_BUFFER_TYPE_GRID, 0, RTC_FORMAT_GRID, prims, 0,
                                 sizeof(RTCGrid), prim_count);
      break;
    case RTC_GEOMETRY_TYPE_QUAD:
      rtcSetSharedGeometryBuffer(geom, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT4, prims, 0,
                                 4 * sizeof(uint32_t), prim_count);
      break;
    default:
      rtcSetSharedGeometryBuffer(geom, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3, prims, 0,
                                 3 * sizeof(uint32_t), prim_count);
      break;
  }
  rtcSetGeometryBuildQuality(geom, quality);
  rtcCommitGeometry(geom);
  rtcAttachGeometryByID(scene, geom, id);
  rtcReleaseGeometry(geom);
  return device.CheckError(what);
}

// A quad's rotations (QuadPairing::rotations) with its halves swapped: the cell of a quad taken
// turned by 180 degrees has the quad's second triangle as its first half.
uint8_t SwapHalves(uint8_t rotations) {
  return static_cast<uint8_t>(((rotations & 3) << 2) | ((rotations >> 2) & 3));
}

}  // namespace

std::array<double, 3> FrameOrigin(const Box& b) {
  std::array<double, 3> origin{};
  double extent = 0;
  for (int a = 0; a < 3; ++a) extent = std::max(extent, b[a + 3] - b[a]);
  for (int a = 0; a < 3; ++a) {
    const double centre = 0.5 * (b[a] + b[a + 3]);
    if (extent > 0 && std::isfinite(extent)) {
      const int e = std::ilogb(extent) - 8;
      origin[a] = std::ldexp(std::round(std::ldexp(centre, -e)), e);
    } else {
      origin[a] = centre;
    }
  }
  return origin;
}

std::array<double, 3> SceneFrameOrigin(const Box& box, SceneFrame frame) {
  return frame == SceneFrame::kChunk ? FrameOrigin(box) : std::array<double, 3>{0, 0, 0};
}

double FrameReach(const Box& box, SceneFrame frame) {
  const std::array<double, 3> origin = SceneFrameOrigin(box, frame);
  double reach = 0;
  for (int a = 0; a < 3; ++a) {
    reach = std::max({reach, std::abs(box[a] - origin[a]), std::abs(box[a + 3] - origin[a])});
  }
  return reach;
}

RTCBuildQuality ToRtc(BuildQuality q) {
  switch (q) {
    case BuildQuality::kLow:
      return RTC_BUILD_QUALITY_LOW;
    case BuildQuality::kHigh:
      return RTC_BUILD_QUALITY_HIGH;
    case BuildQuality::kMedium:
      break;
  }
  return RTC_BUILD_QUALITY_MEDIUM;
}

bool KeepsGeometry(const ChunkSceneOptions& options) {
  return options.refine_hits || options.compact || options.grids;
}

ChunkScene::ChunkScene(std::shared_ptr<EmbreeDevice> device, const ChunkSceneOptions& options)
    : device_(std::move(device)), options_(options) {}

ChunkScene::~ChunkScene() {
  if (scene_ != nullptr) rtcReleaseScene(scene_);
}

absl::StatusOr<std::unique_ptr<ChunkScene>> ChunkScene::Create(std::shared_ptr<EmbreeDevice> device,
                                                               const partition::SceneChunk& chunk,
                                                               const ChunkSceneOptions& options,
                                                               std::span<const HaloFacet> halo) {
  MORTAR_ASSIGN_OR_RETURN(std::unique_ptr<ChunkScene> scene,
                          Prepare(std::move(device), chunk, options, halo));
  MORTAR_RETURN_IF_ERROR(scene->Commit());
  return scene;
}

absl::StatusOr<std::unique_ptr<ChunkScene>> ChunkScene::Prepare(
    std::shared_ptr<EmbreeDevice> device, const partition::SceneChunk& chunk,
    const ChunkSceneOptions& options, std::span<const HaloFacet> halo) {
  if (device == nullptr) return absl::InvalidArgumentError("ChunkScene::Create: no device");
  std::unique_ptr<ChunkScene> scene(new ChunkScene(std::move(device), options));
  MORTAR_RETURN_IF_ERROR(scene->Build(chunk, options.seam_test ? halo : std::span<const HaloFacet>()));
  return scene;
}

absl::Status ChunkScene::Build(const partition::SceneChunk& chunk,
                               std::span<const HaloFacet> halo) {
  name_ = absl::StrCat("chunk ", chunk.header, " (", chunk.header_bits, " bits)");
  header_ = chunk.header;
  header_bits_ = chunk.header_bits;
  const uint64_t nv = chunk.vertex_count(), nf = chunk.facet_count();
  facet_count_ = nf;
  if (chunk.xyz.size() != 3 * nv || chunk.facets.size() != 3 * nf) {
    return absl::InvalidArgumentError(absl::StrCat(name_, ": ", chunk.xyz.size(),
                                                   " coordinates and ", chunk.facets.size(),
                                                   " indices for ", nf, " facets"));
  }
  if (nv + 3 * halo.size() >= std::numeric_limits<uint32_t>::max() ||
      nf + halo.size() >= std::numeric_limits<uint32_t>::max()) {
    return absl::InvalidArgumentError(absl::StrCat(name_, ": too large for one Embree geometry"));
  }
  for (const HaloFacet& h : halo) {
    for (double c : h.xyz) {
      if (!std::isfinite(c)) {
        return absl::InvalidArgumentError(
            absl::StrCat(name_, ": halo facet ", h.id, " has a vertex that is not finite"));
      }
    }
  }
  // The box is recomputed from the vertices rather than trusted: rays are clipped to it, and a
  // box smaller than the geometry would lose hits silently.
  const double* xyz = chunk.xyz.data();
  bounds_ = {kInfinity, kInfinity, kInfinity, -kInfinity, -kInfinity, -kInfinity};
  for (uint64_t i = 0; i < 3 * nv; ++i) {
    if (!std::isfinite(xyz[i])) {
      return absl::InvalidArgumentError(
          absl::StrCat(name_, ": local vertex ", i / 3, " is not finite"));
    }
    bounds_[i % 3] = std::min(bounds_[i % 3], xyz[i]);
    bounds_[3 + i % 3] = std::max(bounds_[3 + i % 3], xyz[i]);
  }
  if (nv == 0) bounds_ = {0, 0, 0, 0, 0, 0};
  origin_ = SceneFrameOrigin(bounds_, options_.frame);
  reach_ = FrameReach(bounds_, options_.frame);
  margin_ = reach_ * kMarginPerLocalExtent + std::numeric_limits<double>::min();
  for (int a = 0; a < 3; ++a) {
    widened_[a] = bounds_[a] - margin_;
    widened_[a + 3] = bounds_[a + 3] + margin_;
  }

  // Rebase in f64, then round once to f32; the extra float lets Embree load the last vertex
  // with one 16-byte SSE load.
  // Room for the halo's new vertices (at most three a facet) and the pad; trimmed once known.
  vertices_.reserve(3 * (nv + 3 * halo.size()) + 1);
  vertices_.resize(3 * nv);
  for (uint64_t i = 0; i < 3 * nv; ++i) {
    vertices_[i] = static_cast<float>(xyz[i] - origin_[i % 3]);
  }

  // Embree skips exactly degenerate f32 triangles, but f64-degenerate facets need not stay
  // degenerate once rounded to f32, so they are left out of the primitives altogether.
  const uint32_t* f = chunk.facets.data();
  std::vector<uint32_t> triangles;          // own facets, then the halo's, 3 indices each
  std::vector<uint64_t> triangle_ids;       // their global ids
  std::vector<uint16_t> triangle_materials;  // and materials, when the chunk has them
  const bool materials = !chunk.materials.empty();
  std::vector<uint64_t> triangle_of_facet(nf, kNoFacet);
  std::vector<uint64_t> thin_facets;        // own facets that are slivers (seam_test)
  const double sliver_height = SliverHeight();
  triangle_ids.reserve(nf + halo.size());
  triangles.reserve(3 * (nf + halo.size()));
  for (uint64_t i = 0; i < nf; ++i) {
    for (int k = 0; k < 3; ++k) {
      if (f[3 * i + k] >= nv) {
        return absl::InvalidArgumentError(absl::StrCat(
            name_, ": local facet ", i, " (global id ", chunk.global_ids[i], ") index ", k, " = ",
            f[3 * i + k], " is not below the vertex count ", nv));
      }
    }
    const double *a = xyz + 3 * f[3 * i], *b = xyz + 3 * f[3 * i + 1], *c = xyz + 3 * f[3 * i + 2];
    double n[3];
    FacetNormal(a, b, c, n);
    if (IsDegenerateNormal(n)) {
      ++degenerate_count_;
      continue;
    }
    if (options_.seam_test && IsThinFacet(a, b, c, n, sliver_height)) thin_facets.push_back(i);
    triangle_of_facet[i] = triangle_ids.size();
    triangle_ids.push_back(chunk.global_ids[i]);
    if (materials) triangle_materials.push_back(chunk.materials[i]);
    triangles.insert(triangles.end(), f + 3 * i, f + 3 * i + 3);
  }
  const uint64_t own_triangles = triangle_ids.size();
  if (!halo.empty()) {
    const std::vector<uint64_t> halo_ids = AddHalo(chunk, halo, triangles);
    triangle_ids.insert(triangle_ids.end(), halo_ids.begin(), halo_ids.end());
    if (materials) {
      for (const HaloFacet& h : halo) {
        triangle_materials.push_back(static_cast<uint16_t>(h.material));
      }
    }
  }
  halo_count_ = triangle_ids.size() - own_triangles;
  vertices_.push_back(0.0f);
  vertices_.shrink_to_fit();

  // Slots: the halves of the quads, then the triangles left single.
  std::vector<uint32_t> triangle_of_slot;
  if (options_.quads) {
    QuadPairing pairing = PairTriangles(triangles, vertices_);
    quads_ = std::move(pairing.quads);
    quad_rotations_ = std::move(pairing.rotations);
    triangle_of_slot = std::move(pairing.triangle_of_slot);
    triangles_.reserve(3 * pairing.singles.size());
    for (uint32_t t : pairing.singles) {
      triangles_.insert(triangles_.end(), triangles.begin() + 3 * t, triangles.begin() + 3 * t + 3);
    }
  } else {
    triangles_ = std::move(triangles);
    triangle_of_slot.resize(triangle_ids.size());
    for (uint32_t t = 0; t < triangle_of_slot.size(); ++t) triangle_of_slot[t] = t;
  }
  triangles = {};
  if (options_.quads && options_.grids && !quad_rotations_.empty()) LayOutGrids(triangle_of_slot);
  quads_.shrink_to_fit();
  quad_rotations_.shrink_to_fit();
  triangles_.shrink_to_fit();
  quad_begin_ = static_cast<uint32_t>(2 * cell_rotations_.size());
  triangle_begin_ = quad_begin_ + static_cast<uint32_t>(2 * quad_rotations_.size());
  const uint64_t slots = triangle_of_slot.size();
  std::vector<uint64_t> slot_ids(slots);
  std::vector<uint64_t> slot_of_facet(nf, kNoFacet);
  std::vector<uint64_t> slot_of_triangle(slots);
  if (materials) materials_.resize(slots);
  for (uint64_t s = 0; s < slots; ++s) {
    slot_ids[s] = triangle_ids[triangle_of_slot[s]];
    if (materials) materials_[s] = triangle_materials[triangle_of_slot[s]];
    slot_of_triangle[triangle_of_slot[s]] = s;
  }
  for (uint64_t i = 0; i < nf; ++i) {
    if (triangle_of_facet[i] != kNoFacet) slot_of_facet[i] = slot_of_triangle[triangle_of_facet[i]];
  }
  ids_ = FacetIds(slot_ids);

  // Buffers by owner: the halo's share is the vertices only halo facets use and, per halo facet,
  // its slot's index bytes (half a quad's, or a triangle's; a grid cell has none) and id.
  const uint64_t vertex_count = vertices_.size() / 3;
  std::vector<uint8_t> use(vertex_count, 0);  // bit 0: an own facet's, bit 1: a halo facet's
  uint64_t halo_index_bytes = 0;
  for (uint32_t s = 0; s < slots; ++s) {
    const bool own = triangle_of_slot[s] < own_triangles;
    uint32_t v[3];
    SlotVertices(s, v);
    for (uint32_t k : v) use[k] |= own ? 1 : 2;
    if (!own) halo_index_bytes += s < quad_begin_ ? 0 : s < triangle_begin_ ? 8 : 12;
  }
  const uint64_t halo_vertices = static_cast<uint64_t>(std::count(use.begin(), use.end(), 2));
  const double id_bytes = slots ? double(ids_.bytes()) / double(slots) : 0.0;
  resident_.halo = halo_vertices * 3 * sizeof(float) + halo_index_bytes +
                   static_cast<uint64_t>(double(halo_count_) * id_bytes) + HaloMaterialBytes();
  resident_.materials = materials_.capacity() * sizeof(uint16_t) - HaloMaterialBytes();
  resident_.vertices = vertices_.capacity() * sizeof(float) - halo_vertices * 3 * sizeof(float);
  resident_.indices = quads_.capacity() * sizeof(uint32_t) + quad_rotations_.capacity() +
                      triangles_.capacity() * sizeof(uint32_t) + cell_rotations_.capacity() +
                      grids_.capacity() * sizeof(RTCGrid) +
                      grid_first_cell_.capacity() * sizeof(uint32_t) - halo_index_bytes;
  resident_.ids = ids_.bytes() - static_cast<uint64_t>(double(halo_count_) * id_bytes);
  if (options_.seam_test) {
    MORTAR_RETURN_IF_ERROR(BuildSlivers(chunk, thin_facets, slot_of_facet));
  }
  return absl::OkStatus();
}

absl::Status ChunkScene::Commit() {
  MORTAR_DCHECK(scene_ == nullptr);
  // The device's monitor delta is this scene's only while no other build runs on the device.
  std::lock_guard<std::mutex> lock(device_->build_mutex());
  const int64_t before = device_->bytes_in_use();
  RTCDevice dev = device_->get();
  // A code left pending by an earlier, unchecked call on this thread is not this build's error.
  (void)rtcGetDeviceError(dev);
  scene_ = rtcNewScene(dev);
  MORTAR_RETURN_IF_ERROR(device_->CheckError(absl::StrCat(name_, ": rtcNewScene")));
  if (!grids_.empty()) {
    MORTAR_RETURN_IF_ERROR(AttachGeometry(*device_, scene_, kGridGeometry, RTC_GEOMETRY_TYPE_GRID,
                                          vertices_.data(), vertices_.size() / 3, grids_.data(),
                                          grids_.size(), ToRtc(options_.quality),
                                          absl::StrCat(name_, ": grids")));
  }
  if (!quad_rotations_.empty()) {
    MORTAR_RETURN_IF_ERROR(AttachGeometry(*device_, scene_, kQuadGeometry, RTC_GEOMETRY_TYPE_QUAD,
                                          vertices_.data(), vertices_.size() / 3, quads_.data(),
                                          quad_rotations_.size(), ToRtc(options_.quality),
                                          absl::StrCat(name_, ": quads")));
  }
  if (!triangles_.empty()) {
    MORTAR_RETURN_IF_ERROR(AttachGeometry(
        *device_, scene_, kTriangleGeometry, RTC_GEOMETRY_TYPE_TRIANGLE, vertices_.data(),
        vertices_.size() / 3, triangles_.data(), triangles_.size() / 3, ToRtc(options_.quality),
        absl::StrCat(name_, ": triangles")));
  }
  // IntersectAll gathers hits through a context filter (chunk_crossings.cc).
  int flags = RTC_SCENE_FLAG_CONTEXT_FILTER_FUNCTION;
  if (options_.robust) flags |= RTC_SCENE_FLAG_ROBUST;
  if (options_.compact) flags |= RTC_SCENE_FLAG_COMPACT;
  rtcSetSceneFlags(scene_, static_cast<RTCSceneFlags>(flags));
  rtcSetSceneBuildQuality(scene_, ToRtc(options_.quality));
  const auto commit_start = std::chrono::steady_clock::now();
  rtcCommitScene(scene_);
  commit_seconds_ =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - commit_start).count();
  MORTAR_RETURN_IF_ERROR(device_->CheckError(absl::StrCat(name_, ": rtcCommitScene")));

  resident_.embree = static_cast<uint64_t>(std::max<int64_t>(0, device_->bytes_in_use() - before));
  if (!KeepsGeometry(options_)) ReleaseGeometry();
  return absl::OkStatus();
}

void ChunkScene::ReleaseGeometry() {
  // Embree's shared buffers still point here, and its Triangle4v and Quad4v leaves never read
  // them after the build; debug builds overwrite them first, so that a read would show as NaN
  // hits or far indices in the tests rather than as stale, plausible geometry.
  if (MORTAR_DCHECK_IS_ON) {
    std::fill(vertices_.begin(), vertices_.end(), std::numeric_limits<float>::quiet_NaN());
    std::fill(quads_.begin(), quads_.end(), std::numeric_limits<uint32_t>::max());
    std::fill(triangles_.begin(), triangles_.end(), std::numeric_limits<uint32_t>::max());
  }
  std::vector<float>().swap(vertices_);
  std::vector<uint32_t>().swap(quads_);
  std::vector<uint32_t>().swap(triangles_);
  // What stays: the quad rotations (under indices) and the ids, of which the halo's share.
  resident_.vertices = 0;
  resident_.indices = quad_rotations_.capacity() + cell_rotations_.capacity();
  resident_.halo = ids_.bytes() - resident_.ids + HaloMaterialBytes();
  geometry_resident_ = false;
}

void ChunkScene::LayOutGrids(std::vector<uint32_t>& triangle_of_slot) {
  const GridPatches g = FindGridPatches(quads_);
  if (g.patches.empty()) return;
  constexpr uint32_t kUnset = std::numeric_limits<uint32_t>::max();
  const std::vector<float> old = std::move(vertices_);  // with its pad float
  vertices_.clear();
  vertices_.reserve(3 * g.corners.size() + old.size());
  for (uint32_t v : g.corners) {
    vertices_.insert(vertices_.end(), &old[3 * uint64_t{v}], &old[3 * uint64_t{v} + 3]);
  }
  grids_.reserve(g.patches.size());
  grid_first_cell_.reserve(g.patches.size());
  uint32_t start = 0;
  for (const GridPatch& p : g.patches) {
    RTCGrid grid;
    grid.startVertexID = start;
    grid.stride = p.width + 1u;
    grid.width = static_cast<unsigned short>(p.width + 1);
    grid.height = static_cast<unsigned short>(p.height + 1);
    grids_.push_back(grid);
    grid_first_cell_.push_back(p.first_cell);
    start += (p.width + 1u) * (p.height + 1u);
  }
  // Slots: the cells' halves (a turned cell's first half is its quad's second triangle), then
  // the remaining quads' and the triangles', their vertices renumbered in first-use order.
  std::vector<uint32_t> slots;
  slots.reserve(triangle_of_slot.size());
  cell_rotations_.resize(g.cell_count());
  for (uint64_t c = 0; c < g.cell_count(); ++c) {
    const uint32_t q = g.quad_of_cell[c];
    const bool turned = g.turned[c] != 0;
    cell_rotations_[c] = turned ? SwapHalves(quad_rotations_[q]) : quad_rotations_[q];
    slots.push_back(triangle_of_slot[2 * q + (turned ? 1 : 0)]);
    slots.push_back(triangle_of_slot[2 * q + (turned ? 0 : 1)]);
  }
  std::vector<uint32_t> renumbered(old.size() / 3, kUnset);
  auto vertex = [&](uint32_t v) {
    if (renumbered[v] == kUnset) {
      renumbered[v] = static_cast<uint32_t>(vertices_.size() / 3);
      vertices_.insert(vertices_.end(), &old[3 * uint64_t{v}], &old[3 * uint64_t{v} + 3]);
    }
    return renumbered[v];
  };
  std::vector<uint32_t> quads;
  std::vector<uint8_t> rotations;
  const uint64_t quad_count = quad_rotations_.size();
  for (uint64_t q = 0; q < quad_count; ++q) {
    if (g.in_patch[q]) continue;
    for (int k = 0; k < 4; ++k) quads.push_back(vertex(quads_[4 * q + k]));
    rotations.push_back(quad_rotations_[q]);
    slots.push_back(triangle_of_slot[2 * q]);
    slots.push_back(triangle_of_slot[2 * q + 1]);
  }
  for (uint32_t& v : triangles_) v = vertex(v);
  slots.insert(slots.end(), triangle_of_slot.begin() + 2 * static_cast<int64_t>(quad_count),
               triangle_of_slot.end());
  vertices_.push_back(0.0f);
  vertices_.shrink_to_fit();
  quads_ = std::move(quads);
  quad_rotations_ = std::move(rotations);
  triangle_of_slot = std::move(slots);
}

std::vector<uint64_t> ChunkScene::AddHalo(const partition::SceneChunk& chunk,
                                          std::span<const HaloFacet> halo,
                                          std::vector<uint32_t>& triangles) {
  // A halo vertex is the chunk's own where their f64 coordinates coincide (a seam vertex), else a
  // new vertex, shared by the halo facets that share it; either way one f32 point per position.
  using Key = std::array<uint64_t, 3>;
  struct KeyHash {
    size_t operator()(const Key& k) const {
      return std::hash<uint64_t>()(k[0] * 0x9E3779B97F4A7C15ull ^ k[1] * 0xC2B2AE3D27D4EB4Full ^
                                   k[2]);
    }
  };
  auto key_of = [](const double* p) {
    return Key{std::bit_cast<uint64_t>(p[0]), std::bit_cast<uint64_t>(p[1]),
               std::bit_cast<uint64_t>(p[2])};
  };
  std::unordered_map<Key, uint32_t, KeyHash> index;  // halo position -> vertex, or kUnset
  constexpr uint32_t kUnset = std::numeric_limits<uint32_t>::max();
  index.reserve(3 * halo.size());
  for (const HaloFacet& h : halo) {
    for (int k = 0; k < 3; ++k) index.emplace(key_of(h.xyz + 3 * k), kUnset);
  }
  const double* xyz = chunk.xyz.data();
  for (uint64_t v = 0; v < chunk.vertex_count(); ++v) {
    auto it = index.find(key_of(xyz + 3 * v));
    if (it != index.end() && it->second == kUnset) it->second = static_cast<uint32_t>(v);
  }
  std::vector<uint64_t> ids;
  ids.reserve(halo.size());
  for (const HaloFacet& h : halo) {
    for (int k = 0; k < 3; ++k) {
      uint32_t& vertex = index[key_of(h.xyz + 3 * k)];
      if (vertex == kUnset) {
        vertex = static_cast<uint32_t>(vertices_.size() / 3);
        for (int a = 0; a < 3; ++a) {
          vertices_.push_back(static_cast<float>(h.xyz[3 * k + a] - origin_[a]));
        }
      }
      triangles.push_back(vertex);
    }
    ids.push_back(h.id);
  }
  return ids;
}

double ChunkScene::BytesPerFacet() const {
  const uint64_t nf = facet_count();
  return nf == 0 ? 0.0 : static_cast<double>(resident_.total()) / static_cast<double>(nf);
}

}  // namespace mortar::raycast
