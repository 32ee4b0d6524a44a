#include "mesh/terrain.h"

#include <algorithm>
#include <cmath>

namespace mortar::mesh {
namespace {

constexpr int kTerrainOctaves = 8;
// The base tile spans this many lattice units of the coarsest octave: two broad hills or valleys.
constexpr double kTileLattice = 2.0;
// Normalised 8-octave fBm mostly stays within about ±0.3; this maps that spread onto `relief`.
constexpr double kReliefPerNoise = 1.6;

}  // namespace

TerrainTile::TerrainTile(uint64_t seed, uint64_t grid, double cell_size, double relief)
    : fbm_(Hash3(seed, 0x7465727261696eull, 0), kTerrainOctaves),
      grid_(grid),
      cell_size_(cell_size),
      relief_scale_(relief * kReliefPerNoise),
      lattice_per_index_(kTileLattice / static_cast<double>(grid)) {}

void TerrainTile::HeightRow(uint64_t ly, double* out) const {
  for (uint64_t lx = 0; lx <= grid_; ++lx) out[lx] = Height(lx, ly);
}

double TerrainTile::SurfaceHeight(double u, double v) const {
  const double s = std::clamp(u / cell_size_, 0.0, static_cast<double>(grid_));
  const double t = std::clamp(v / cell_size_, 0.0, static_cast<double>(grid_));
  const uint64_t cx = std::min(static_cast<uint64_t>(s), grid_ - 1);
  const uint64_t cy = std::min(static_cast<uint64_t>(t), grid_ - 1);
  const double fx = s - static_cast<double>(cx);
  const double fy = t - static_cast<double>(cy);
  const double h00 = Height(cx, cy);
  const double h11 = Height(cx + 1, cy + 1);
  // The (0,0)-(1,1) diagonal splits the cell; fx >= fy is the triangle below it.
  if (fx >= fy) {
    const double h10 = Height(cx + 1, cy);
    return h00 + fx * (h10 - h00) + fy * (h11 - h10);
  }
  const double h01 = Height(cx, cy + 1);
  return h00 + fx * (h11 - h01) + fy * (h01 - h00);
}

}  // namespace mortar::mesh
