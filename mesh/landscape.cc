#include "mesh/landscape.h"

#include <cmath>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "common/status_macros.h"
#include "mesh/mesh_format.h"
#include "mesh/mesh_writer.h"
#include "mesh/noise.h"
#include "mesh/permutation.h"
#include "mesh/terrain.h"
#include "mesh/vegetation.h"

namespace mortar::mesh {
namespace {

// Vertices or facets per MeshWriter call: 6 MiB of vertices or u64 ids, so memory stays flat.
constexpr uint64_t kBlock = uint64_t{1} << 18;
// The base row of heights (8 bytes per cell) is the one buffer that grows with the grid.
constexpr uint64_t kMaxGrid = uint64_t{1} << 20;
constexpr uint64_t kMaxTiles = uint64_t{1} << 20;
constexpr double kMaxVegetation = 1e4;
constexpr double kDefaultReliefPerTileWidth = 0.15;
// Counts above this are refused: no file system holds them, and products of them stay in 64 bits.
constexpr unsigned __int128 kMaxCount = static_cast<unsigned __int128>(1) << 60;

uint64_t PlantsPerTile(const LandscapeOptions& o) {
  const double terrain_facets_per_tile =
      2.0 * static_cast<double>(o.grid) * static_cast<double>(o.grid);
  return static_cast<uint64_t>(
      std::llround(o.vegetation * terrain_facets_per_tile / static_cast<double>(kFacetsPerPlant)));
}

// Reports progress about once per block, as a fraction of all vertices and facets.
class ProgressTracker {
 public:
  ProgressTracker(std::function<void(double)> callback, uint64_t total)
      : callback_(std::move(callback)), total_(total) {}
  void Advance(uint64_t items) {
    done_ += items;
    if (callback_ && total_ > 0)
      callback_(static_cast<double>(done_) / static_cast<double>(total_));
  }

 private:
  std::function<void(double)> callback_;
  uint64_t total_;
  uint64_t done_ = 0;
};

}  // namespace

struct LandscapeLayout::Impl {
  Impl(const LandscapeOptions& o, const LandscapeCounts& c)
      : grid(o.grid, o.tiles_x, o.tiles_y),
        terrain(o.seed, o.grid, o.cell_size, LandscapeRelief(o)),
        tile_grid(o.grid),
        cell_size(o.cell_size),
        perm(c.facets, Hash3(o.seed, 0x73687566666c65ull, 0)),
        terrain_facets(c.terrain_facets),
        terrain_vertices(c.terrain_vertices) {}

  void LogicalFacet(uint64_t logical, uint64_t* ids) const {
    if (logical < terrain_facets) {
      grid.Facet(logical, ids);
      return;
    }
    // Plant triangles own their vertices, in the order the vegetation vertices were written.
    const uint64_t first = terrain_vertices + 3 * (logical - terrain_facets);
    ids[0] = first;
    ids[1] = first + 1;
    ids[2] = first + 2;
  }

  uint16_t LogicalMaterial(uint64_t logical) const {
    if (logical >= terrain_facets) {
      return (logical - terrain_facets) % kFacetsPerPlant < kTrunkFacets ? kBark : kLeaf;
    }
    // The facet's slope from its three vertices' heights (mirroring keeps it).
    uint64_t ids[3];
    grid.Facet(logical, ids);
    double p[3][3];
    for (int k = 0; k < 3; ++k) {
      const uint64_t gy = ids[k] / grid.vertices_x(), gx = ids[k] - gy * grid.vertices_x();
      p[k][0] = static_cast<double>(gx) * cell_size;
      p[k][1] = static_cast<double>(gy) * cell_size;
      p[k][2] = terrain.Height(MirroredIndex(gx, tile_grid), MirroredIndex(gy, tile_grid));
    }
    const double a[3] = {p[1][0] - p[0][0], p[1][1] - p[0][1], p[1][2] - p[0][2]};
    const double b[3] = {p[2][0] - p[0][0], p[2][1] - p[0][1], p[2][2] - p[0][2]};
    const double n[3] = {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                         a[0] * b[1] - a[1] * b[0]};
    const double horizontal = std::sqrt(n[0] * n[0] + n[1] * n[1]);
    return horizontal > kRockSlopeTan * std::abs(n[2]) ? kRock : kSoil;
  }

  static inline const double kRockSlopeTan = std::tan(kRockSlopeDegrees * M_PI / 180);
  TerrainGrid grid;
  TerrainTile terrain;
  uint64_t tile_grid;
  double cell_size;
  FeistelPermutation perm;
  uint64_t terrain_facets;
  uint64_t terrain_vertices;
};

LandscapeLayout::LandscapeLayout(const LandscapeOptions& options)
    : counts_(CountLandscape(options)), impl_(std::make_unique<Impl>(options, counts_)) {}
LandscapeLayout::~LandscapeLayout() = default;

void LandscapeLayout::LogicalFacet(uint64_t logical, uint64_t* ids) const {
  impl_->LogicalFacet(logical, ids);
}

uint16_t LandscapeLayout::LogicalMaterial(uint64_t logical) const {
  return impl_->LogicalMaterial(logical);
}

void LandscapeLayout::OutputMaterials(uint64_t first, uint64_t count, uint16_t* out) const {
  const Impl& impl = *impl_;
  for (uint64_t i = 0; i < count; ++i) out[i] = impl.LogicalMaterial(impl.perm(first + i));
}

uint64_t LandscapeLayout::LogicalOfOutput(uint64_t output) const { return impl_->perm(output); }

void LandscapeLayout::OutputFacets(uint64_t first, uint64_t count, uint64_t* ids) const {
  const Impl& impl = *impl_;
  for (uint64_t i = 0; i < count; ++i) impl.LogicalFacet(impl.perm(first + i), ids + 3 * i);
}

absl::Status CheckLandscapeOptions(const LandscapeOptions& o) {
  if (o.grid < 1 || o.grid > kMaxGrid) {
    return absl::InvalidArgumentError(
        absl::StrCat("grid must be 1 to ", kMaxGrid, " cells per tile side, not ", o.grid));
  }
  if (o.tiles_x < 1 || o.tiles_y < 1 || o.tiles_x > kMaxTiles || o.tiles_y > kMaxTiles) {
    return absl::InvalidArgumentError(absl::StrCat("tiles must be 1 to ", kMaxTiles,
                                                   " per side, not ", o.tiles_x, "x", o.tiles_y));
  }
  if (!std::isfinite(o.vegetation) || o.vegetation < 0 || o.vegetation > kMaxVegetation) {
    return absl::InvalidArgumentError(absl::StrCat("vegetation density must be between 0 and ",
                                                   kMaxVegetation, ", not ", o.vegetation));
  }
  if (!(o.forest_cover > 0 && o.forest_cover <= 1)) {
    return absl::InvalidArgumentError(
        absl::StrCat("forest cover must be a fraction in (0, 1], not ", o.forest_cover));
  }
  if (!std::isfinite(o.cell_size) || o.cell_size <= 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("cell size must be a positive number of metres, not ", o.cell_size));
  }
  if (o.relief && (!std::isfinite(*o.relief) || *o.relief < 0)) {
    return absl::InvalidArgumentError(
        absl::StrCat("relief must be a non-negative number of metres, not ", *o.relief));
  }
  for (int axis = 0; axis < 3; ++axis) {
    if (!std::isfinite(o.origin[axis])) {
      return absl::InvalidArgumentError(
          absl::StrCat("origin ", std::string(1, "xyz"[axis]), " is not finite"));
    }
  }
  if (o.index_bytes && *o.index_bytes != 4 && *o.index_bytes != 8) {
    return absl::InvalidArgumentError(
        absl::StrCat("index bytes must be 4 or 8, not ", *o.index_bytes));
  }
  using U128 = unsigned __int128;
  const U128 cells_x = U128{o.grid} * o.tiles_x;
  const U128 cells_y = U128{o.grid} * o.tiles_y;
  const U128 terrain_vertices = (cells_x + 1) * (cells_y + 1);
  const U128 vegetation_facets =
      U128{PlantsPerTile(o)} * kFacetsPerPlant * (U128{o.tiles_x} * o.tiles_y);
  const U128 vertices = terrain_vertices + 3 * vegetation_facets;
  const U128 facets = 2 * cells_x * cells_y + vegetation_facets;
  if (vertices > kMaxCount || facets > kMaxCount) {
    return absl::InvalidArgumentError(
        absl::StrCat("landscape too large: more than 2^60 vertices or facets"));
  }
  const double extent_x = static_cast<double>(cells_x) * o.cell_size;
  const double extent_y = static_cast<double>(cells_y) * o.cell_size;
  if (!std::isfinite(o.origin[0] + extent_x) || !std::isfinite(o.origin[1] + extent_y) ||
      !std::isfinite(o.origin[2] + 2 * LandscapeRelief(o))) {
    return absl::InvalidArgumentError("landscape coordinates would not be finite");
  }
  if (o.index_bytes == 4u && vertices > (U128{1} << 32)) {
    return absl::InvalidArgumentError(absl::StrCat("4-byte indices cannot address ",
                                                   static_cast<uint64_t>(vertices), " vertices"));
  }
  return absl::OkStatus();
}

double LandscapeRelief(const LandscapeOptions& o) {
  return o.relief.value_or(kDefaultReliefPerTileWidth * static_cast<double>(o.grid) * o.cell_size);
}

MeshHeader LandscapeHeader(const LandscapeOptions& o, const LandscapeCounts& c) {
  MeshHeader header{c.index_bytes, c.vertices, c.facets};
  if (o.materials) {
    header.material_bytes = 2;
    header.names_bytes = MaterialNamesBytes(LandscapeMaterialNames());
  }
  return header;
}

std::vector<std::string> LandscapeMaterialNames() {
  return {std::begin(kLandscapeMaterialNames), std::end(kLandscapeMaterialNames)};
}

LandscapeCounts CountLandscape(const LandscapeOptions& o) {
  LandscapeCounts c;
  const TerrainGrid grid(o.grid, o.tiles_x, o.tiles_y);
  c.terrain_vertices = grid.vertex_count();
  c.terrain_facets = grid.facet_count();
  c.plants_per_tile = PlantsPerTile(o);
  c.plants = c.plants_per_tile * o.tiles_x * o.tiles_y;
  c.vegetation_facets = c.plants * kFacetsPerPlant;
  c.vertices = c.terrain_vertices + 3 * c.vegetation_facets;
  c.facets = c.terrain_facets + c.vegetation_facets;
  c.index_bytes = o.index_bytes.value_or(MinimalIndexBytes(c.vertices));
  c.file_bytes = LandscapeHeader(o, c).FileBytes();
  return c;
}

namespace {

absl::Status WriteTerrainVertices(const LandscapeOptions& o, const TerrainTile& tile,
                                  MeshWriter& writer, ProgressTracker& progress) {
  const TerrainGrid grid(o.grid, o.tiles_x, o.tiles_y);
  std::vector<double> row(o.grid + 1);
  std::vector<double> block;
  block.reserve(3 * kBlock);
  auto flush = [&]() -> absl::Status {
    MORTAR_RETURN_IF_ERROR(writer.AppendVertices(block.data(), block.size() / 3));
    progress.Advance(block.size() / 3);
    block.clear();
    return absl::OkStatus();
  };
  for (uint64_t gy = 0; gy < grid.vertices_y(); ++gy) {
    // One base-tile row serves every tile along x: mirrored tiles reuse it reversed.
    tile.HeightRow(MirroredIndex(gy, o.grid), row.data());
    const double y = o.origin[1] + static_cast<double>(gy) * o.cell_size;
    for (uint64_t gx = 0; gx < grid.vertices_x(); ++gx) {
      block.push_back(o.origin[0] + static_cast<double>(gx) * o.cell_size);
      block.push_back(y);
      block.push_back(o.origin[2] + row[MirroredIndex(gx, o.grid)]);
      if (block.size() == 3 * kBlock) MORTAR_RETURN_IF_ERROR(flush());
    }
  }
  if (!block.empty()) MORTAR_RETURN_IF_ERROR(flush());
  return absl::OkStatus();
}

absl::Status WriteVegetationVertices(const LandscapeOptions& o, const LandscapeCounts& counts,
                                     const VegetationTile& vegetation, MeshWriter& writer,
                                     ProgressTracker& progress) {
  std::vector<double> plant(3 * kVerticesPerPlant);
  std::vector<double> block;
  block.reserve(3 * (kBlock + kVerticesPerPlant));
  for (uint64_t tj = 0; tj < o.tiles_y; ++tj) {
    for (uint64_t ti = 0; ti < o.tiles_x; ++ti) {
      const bool mirror_x = (ti & 1) != 0;
      const bool mirror_y = (tj & 1) != 0;
      // A mirror image in one axis reverses every triangle's winding; undo that.
      const bool swap = mirror_x != mirror_y;
      const double x0 = static_cast<double>(ti * o.grid) * o.cell_size;
      const double x1 = static_cast<double>((ti + 1) * o.grid) * o.cell_size;
      const double y0 = static_cast<double>(tj * o.grid) * o.cell_size;
      const double y1 = static_cast<double>((tj + 1) * o.grid) * o.cell_size;
      for (uint64_t p = 0; p < counts.plants_per_tile; ++p) {
        vegetation.Plant(p, plant.data());
        for (uint64_t t = 0; t < kFacetsPerPlant; ++t) {
          for (int k = 0; k < 3; ++k) {
            const int src = swap && k > 0 ? 3 - k : k;
            const double* v = &plant[3 * (3 * t + static_cast<uint64_t>(src))];
            block.push_back(o.origin[0] + (mirror_x ? x1 - v[0] : x0 + v[0]));
            block.push_back(o.origin[1] + (mirror_y ? y1 - v[1] : y0 + v[1]));
            block.push_back(o.origin[2] + v[2]);
          }
        }
        if (block.size() >= 3 * kBlock) {
          MORTAR_RETURN_IF_ERROR(writer.AppendVertices(block.data(), block.size() / 3));
          progress.Advance(block.size() / 3);
          block.clear();
        }
      }
    }
  }
  if (!block.empty()) {
    MORTAR_RETURN_IF_ERROR(writer.AppendVertices(block.data(), block.size() / 3));
    progress.Advance(block.size() / 3);
  }
  return absl::OkStatus();
}

}  // namespace

absl::Status GenerateLandscape(const LandscapeOptions& options, const std::string& out_path,
                               bool overwrite, std::function<void(double fraction)> progress) {
  MORTAR_RETURN_IF_ERROR(CheckLandscapeOptions(options));
  const LandscapeLayout layout(options);
  const LandscapeCounts& counts = layout.counts();
  MORTAR_ASSIGN_OR_RETURN(
      MeshWriter writer, MeshWriter::Create(out_path, LandscapeHeader(options, counts), overwrite));
  ProgressTracker tracker(std::move(progress), counts.vertices + counts.facets);

  const TerrainTile terrain(options.seed, options.grid, options.cell_size,
                            LandscapeRelief(options));
  MORTAR_RETURN_IF_ERROR(WriteTerrainVertices(options, terrain, writer, tracker));
  if (counts.plants > 0) {
    const VegetationTile vegetation(terrain, options.seed, options.forest_cover);
    MORTAR_RETURN_IF_ERROR(WriteVegetationVertices(options, counts, vegetation, writer, tracker));
  }

  std::vector<uint64_t> ids(3 * std::min(kBlock, std::max<uint64_t>(counts.facets, 1)));
  for (uint64_t first = 0; first < counts.facets; first += kBlock) {
    const uint64_t n = std::min(kBlock, counts.facets - first);
    layout.OutputFacets(first, n, ids.data());
    MORTAR_RETURN_IF_ERROR(writer.AppendFacets(ids.data(), n));
    tracker.Advance(n);
  }
  if (options.materials) {
    std::vector<uint16_t> materials(ids.size() / 3);
    for (uint64_t first = 0; first < counts.facets; first += kBlock) {
      const uint64_t n = std::min(kBlock, counts.facets - first);
      layout.OutputMaterials(first, n, materials.data());
      MORTAR_RETURN_IF_ERROR(writer.AppendMaterials(materials.data(), n));
    }
    MORTAR_RETURN_IF_ERROR(writer.AppendMaterialNames(LandscapeMaterialNames()));
  }
  return writer.Commit();
}

}  // namespace mortar::mesh
