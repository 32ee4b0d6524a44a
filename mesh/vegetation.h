// Vegetation of a synthetic landscape's base tile: trees and shrubs in forest patches picked by a
// low-frequency noise mask, each plant a pure function of (seed, plant index).
#pragma once

#include <cstdint>

#include "mesh/noise.h"
#include "mesh/terrain.h"

namespace mortar::mesh {

// Every plant has the same triangle count, so plant p's facets and vertices sit at fixed
// positions: nothing per plant is stored.
inline constexpr uint64_t kTrunkFacets = 4;
inline constexpr uint64_t kLeafFacets = 60;
inline constexpr uint64_t kFacetsPerPlant = kTrunkFacets + kLeafFacets;
// Each plant triangle has its own three vertices.
inline constexpr uint64_t kVerticesPerPlant = 3 * kFacetsPerPlant;

class VegetationTile {
 public:
  // Fraction of the tile's area the forest mask covers by default.
  static constexpr double kForestFraction = 0.35;

  // `forest_cover` in (0, 1]: the fraction of the tile the forest covers; small values pack the
  // same plants into a few dense stands (the clustered scenes of adaptive headers).
  VegetationTile(const TerrainTile& terrain, uint64_t seed, double forest_cover = kForestFraction);

  // The forest mask at (u, v) metres from the base tile's corner; forest where it exceeds
  // threshold().
  double Mask(double u, double v) const;
  double threshold() const { return threshold_; }
  bool InForest(double u, double v) const { return Mask(u, v) > threshold_; }

  // Writes the kVerticesPerPlant vertices (x, y, z) of base-tile plant p into xyz: x, y in metres
  // from the base tile's corner, z above the landscape origin, standing on the terrain surface.
  // Triangle k is vertices 3k, 3k+1, 3k+2.
  void Plant(uint64_t p, double* xyz) const;

 private:
  // Rejection-samples plant p's position against the mask with a bounded number of attempts.
  void PlantPosition(uint64_t p, double* u, double* v) const;

  TerrainTile terrain_;
  uint64_t seed_;
  Fbm mask_;
  double mask_scale_;  // lattice units per metre
  double threshold_ = 0;
  int attempts_ = 32;  // position candidates per plant: a miss has probability about 1e-6
};

}  // namespace mortar::mesh
