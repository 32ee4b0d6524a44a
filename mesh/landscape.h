// The synthetic landscape generator: a mirrored-tile fractal terrain with patchy vegetation,
// streamed to a .mesh file in bounded memory with its facets in a shuffled order, as real
// landscape files are not spatially sorted.
#pragma once

#include <array>
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "mesh/mesh_format.h"

namespace mortar::mesh {

struct LandscapeOptions {
  uint64_t grid = 256;    // cells per tile side: a tile is a (grid+1)² vertex heightfield
  uint64_t tiles_x = 1;   // A: tiles along x; odd columns are the base tile mirrored in x
  uint64_t tiles_y = 1;   // B: tiles along y; odd rows are mirrored in y
  double vegetation = 0;  // mean vegetation facets per terrain facet; 0 = bare soil
  double forest_cover = 0.35;  // fraction of the area in forest (VegetationTile), in (0, 1]
  std::array<double, 3> origin = {0, 0, 0};  // world position of grid vertex (0, 0) at height 0
  uint64_t seed = 1;
  double cell_size = 1.0;        // metres between grid vertices
  std::optional<double> relief;  // metres of peak-to-trough relief; default 0.15 × tile width
  std::optional<uint32_t> index_bytes;  // 4 or 8; default MinimalIndexBytes(vertex count)
  // Per-facet materials (mesh version 2, LandscapeMaterial); false writes version 1.
  bool materials = true;
};

// The generator's materials, in id order: terrain facets steeper than kRockSlopeDegrees are rock,
// the rest soil; a plant's trunk facets are bark, its leaves leaf.
enum LandscapeMaterial : uint16_t { kSoil = 0, kRock = 1, kBark = 2, kLeaf = 3 };
inline constexpr const char* kLandscapeMaterialNames[] = {"soil", "rock", "bark", "leaf"};
inline constexpr double kRockSlopeDegrees = 35;

struct LandscapeCounts {
  uint64_t vertices = 0;
  uint64_t facets = 0;
  uint64_t terrain_vertices = 0;
  uint64_t terrain_facets = 0;
  uint64_t vegetation_facets = 0;
  uint64_t plants_per_tile = 0;
  uint64_t plants = 0;
  uint32_t index_bytes = 4;
  uint64_t file_bytes = 0;
};

// Checks that the options describe a landscape that can be written: positive sizes, finite
// values, counts that fit the format, and an index width that holds every vertex id.
absl::Status CheckLandscapeOptions(const LandscapeOptions& options);

// The counts and file size GenerateLandscape will produce, computed without generating anything.
// Only meaningful for options CheckLandscapeOptions accepts.
LandscapeCounts CountLandscape(const LandscapeOptions& options);

// The generator's material names (kLandscapeMaterialNames), and the header of the file
// GenerateLandscape writes (version 2 with options.materials).
std::vector<std::string> LandscapeMaterialNames();
MeshHeader LandscapeHeader(const LandscapeOptions& options, const LandscapeCounts& counts);

// The relief the options imply (their own, or the default).
double LandscapeRelief(const LandscapeOptions& options);

// Writes the landscape to `out_path` (atomically; nothing appears on failure). Vertices are the
// terrain grid (row-major) then each plant's triangles' own vertices; output facet i is logical
// facet perm(i) for a keyed bijection perm, logical facets being the terrain cells' triangles
// (row-major) then the plants'. Same options, same bytes. `progress`, if set, is called with the
// fraction done after every block.
absl::Status GenerateLandscape(const LandscapeOptions& options, const std::string& out_path,
                               bool overwrite,
                               std::function<void(double fraction)> progress = nullptr);

// The generator's layout, for tests and tools that need to know which output facet is which
// without reading the file back: logical facet `logical`'s vertex ids, and the output position's
// logical facet.
class LandscapeLayout {
 public:
  explicit LandscapeLayout(const LandscapeOptions& options);
  ~LandscapeLayout();

  const LandscapeCounts& counts() const { return counts_; }
  void LogicalFacet(uint64_t logical, uint64_t* ids) const;
  // The material (LandscapeMaterial) of logical facet `logical`.
  uint16_t LogicalMaterial(uint64_t logical) const;
  uint64_t LogicalOfOutput(uint64_t output) const;
  // ids[0 .. 3·count) = the vertex ids of output facets [first, first + count), as written.
  void OutputFacets(uint64_t first, uint64_t count, uint64_t* ids) const;
  // out[0 .. count) = the materials of output facets [first, first + count), as written.
  void OutputMaterials(uint64_t first, uint64_t count, uint16_t* out) const;

 private:
  struct Impl;
  LandscapeCounts counts_;
  std::unique_ptr<Impl> impl_;
};

}  // namespace mortar::mesh
