// The soil surface of a synthetic landscape: one fractal base tile, mirrored across an A x B
// tiling (as the ERDC report built its 1.1 TB mesh), on one global grid of shared vertices.
#pragma once

#include <cstdint>

#include "mesh/noise.h"

namespace mortar::mesh {

// Maps a global grid index to the base tile's index along one axis: tile k covers global indices
// [k·grid, (k+1)·grid] and is mirrored when k is odd, so seam vertices get one height from both
// sides.
inline uint64_t MirroredIndex(uint64_t global, uint64_t grid) {
  const uint64_t m = global % (2 * grid);
  return m <= grid ? m : 2 * grid - m;
}

// The base tile: a (grid+1) x (grid+1) heightfield whose heights are a pure function of the seed
// and the tile-local index. Cell (cx, cy) is split along its (cx, cy)-(cx+1, cy+1) diagonal.
class TerrainTile {
 public:
  // `relief` is the rough peak-to-trough height range in metres.
  TerrainTile(uint64_t seed, uint64_t grid, double cell_size, double relief);

  uint64_t grid() const { return grid_; }
  double cell_size() const { return cell_size_; }
  double width() const { return static_cast<double>(grid_) * cell_size_; }

  // Height (above the landscape origin) of base-tile vertex (lx, ly), 0 <= lx, ly <= grid.
  double Height(uint64_t lx, uint64_t ly) const {
    return relief_scale_ * fbm_(static_cast<double>(lx) * lattice_per_index_,
                                static_cast<double>(ly) * lattice_per_index_);
  }
  // out[0 .. grid] = Height(0 .. grid, ly).
  void HeightRow(uint64_t ly, double* out) const;
  // Height of the triangulated surface at (u, v) metres from the base tile's corner, interpolated
  // in the triangle that contains the point (clamped into the tile).
  double SurfaceHeight(double u, double v) const;

 private:
  Fbm fbm_;
  uint64_t grid_;
  double cell_size_;
  double relief_scale_;
  double lattice_per_index_;
};

// The global vertex grid of an A x B tiling and its terrain facets. Vertex (gx, gy) has id
// gy·(A·grid+1) + gx; logical terrain facet 2·c + t is triangle t of cell c (row-major).
class TerrainGrid {
 public:
  TerrainGrid(uint64_t grid, uint64_t tiles_x, uint64_t tiles_y)
      : grid_(grid), cells_x_(grid * tiles_x), cells_y_(grid * tiles_y) {}

  uint64_t vertices_x() const { return cells_x_ + 1; }
  uint64_t vertices_y() const { return cells_y_ + 1; }
  uint64_t vertex_count() const { return vertices_x() * vertices_y(); }
  uint64_t facet_count() const { return 2 * cells_x_ * cells_y_; }

  // The vertex ids of logical terrain facet f, counter-clockwise seen from above (+z normal).
  // A tile mirrored in exactly one axis has its diagonals mirrored too, so each tile is an exact
  // mirror image of the base tile's triangulation.
  void Facet(uint64_t f, uint64_t* ids) const {
    const uint64_t cell = f >> 1;
    uint64_t cx, cy;
    bool anti;
    if (cell <= UINT32_MAX && cells_x_ <= UINT32_MAX) {
      // 32-bit division is several times faster, and this is the generator's inner loop.
      const auto c32 = static_cast<uint32_t>(cell), w32 = static_cast<uint32_t>(cells_x_);
      const auto g32 = static_cast<uint32_t>(grid_);
      const uint32_t y32 = c32 / w32, x32 = c32 - y32 * w32;
      cx = x32;
      cy = y32;
      anti = (((x32 / g32) ^ (y32 / g32)) & 1) != 0;
    } else {
      cy = cell / cells_x_;
      cx = cell - cy * cells_x_;
      anti = (((cx / grid_) ^ (cy / grid_)) & 1) != 0;
    }
    const uint64_t v00 = cy * vertices_x() + cx;
    const uint64_t v10 = v00 + 1;
    const uint64_t v01 = v00 + vertices_x();
    const uint64_t v11 = v01 + 1;
    const bool second = (f & 1) != 0;
    if (!anti) {
      ids[0] = v00;
      ids[1] = second ? v11 : v10;
      ids[2] = second ? v01 : v11;
    } else {
      ids[0] = second ? v10 : v00;
      ids[1] = second ? v11 : v10;
      ids[2] = v01;
    }
  }

 private:
  uint64_t grid_;
  uint64_t cells_x_;
  uint64_t cells_y_;
};

}  // namespace mortar::mesh
