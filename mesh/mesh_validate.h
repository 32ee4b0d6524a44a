// Whole-file checks and statistics of a .mesh file (FORMATS.md §1), streamed in bounded memory.
#pragma once

#include <array>
#include <cstdint>
#include <functional>
#include <limits>
#include <optional>
#include <string>

#include "absl/status/statusor.h"

namespace mortar::mesh {

struct BoundingBox {
  std::array<double, 3> min = {std::numeric_limits<double>::infinity(),
                               std::numeric_limits<double>::infinity(),
                               std::numeric_limits<double>::infinity()};
  std::array<double, 3> max = {-std::numeric_limits<double>::infinity(),
                               -std::numeric_limits<double>::infinity(),
                               -std::numeric_limits<double>::infinity()};

  bool empty() const { return min[0] > max[0]; }
  void Add(const double* p) {
    for (int a = 0; a < 3; ++a) {
      min[a] = p[a] < min[a] ? p[a] : min[a];
      max[a] = p[a] > max[a] ? p[a] : max[a];
    }
  }
};

struct MeshStats {
  std::string path;
  uint64_t file_bytes = 0;
  uint32_t index_bytes = 0;
  uint64_t vertex_count = 0;
  uint64_t facet_count = 0;
  BoundingBox bbox;  // of every vertex
  // Present only when statistics were asked for (and, for the referenced-vertex figures, when the
  // one-bit-per-vertex map fits the memory limit).
  std::optional<BoundingBox> referenced_bbox;
  std::optional<uint64_t> unreferenced_vertices;
  std::optional<uint64_t> degenerate_facets;  // zero area, computed in f64
  uint32_t version = 1;
  // Version 2 with materials: the names, and how many facets use each.
  std::vector<std::string> material_names;
  std::vector<uint64_t> facets_per_material;

  // File bytes per facet, the figure that says what a landscape costs on disk; 0 with no facets.
  double bytes_per_facet() const {
    return facet_count == 0 ? 0.0
                            : static_cast<double>(file_bytes) / static_cast<double>(facet_count);
  }
};

struct MeshCheckOptions {
  // Also count degenerate facets and find the referenced vertices' bbox (random reads of the
  // vertex array through a read-only mapping of the file), and count unreferenced vertices.
  bool statistics = false;
  // Largest referenced-vertex bitmap (one bit per vertex) the statistics may allocate.
  uint64_t max_bitmap_bytes = uint64_t{128} << 20;
  std::function<void(double fraction)> progress;
};

// Reads the whole file and checks everything FORMATS.md §1 requires: the header and file size,
// every coordinate finite, every index < vertex_count, and for version 2 (§1.1) the material
// names (UTF-8, newline-terminated) and every material id below their count. The first failure in file order is an
// InvalidArgumentError naming the path, byte offset and the vertex or facet, e.g.
// "m.mesh: offset 1444: facet 41 vertex 2 is 99, but the mesh has 37 vertices".
absl::StatusOr<MeshStats> CheckMesh(const std::string& path, const MeshCheckOptions& options = {});

}  // namespace mortar::mesh
