#include "mesh/vegetation.h"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <vector>

namespace mortar::mesh {
namespace {

constexpr int kMaskOctaves = 4;
// Forest patches are a few hundred metres across on big tiles, and at least two per tile side on
// small ones so every tile shows both forest and clearing.
constexpr double kMaxMaskWavelength = 256.0;
constexpr int kThresholdSamples = 64;  // per side of the tile
constexpr double kTrunkSink = 0.1;     // trunks start below ground so no gap shows on slopes

struct PlantShape {
  double crown_base;  // height of the crown's bottom above the ground
  double radius_h;    // crown semi-axes
  double radius_v;
  double trunk_half_width;
};

PlantShape RandomShape(SplitMix64& rng) {
  if (UnitDouble(rng.Next()) < 0.3) {  // a shrub: low, small crown, stubby stem
    return {rng.Uniform(0.05, 0.3), rng.Uniform(0.4, 1.2), rng.Uniform(0.3, 0.8),
            rng.Uniform(0.02, 0.05)};
  }
  return {rng.Uniform(1.5, 4.0), rng.Uniform(1.0, 2.5), rng.Uniform(1.2, 3.0),
          rng.Uniform(0.08, 0.2)};
}

inline double* Put(double* out, double x, double y, double z) {
  out[0] = x;
  out[1] = y;
  out[2] = z;
  return out + 3;
}

// Two crossed vertical quads (four triangles) from below the ground up to the crown's centre.
double* Trunk(double* out, double u, double v, double z0, double z1, double w) {
  out = Put(out, u - w, v, z0);
  out = Put(out, u + w, v, z0);
  out = Put(out, u + w, v, z1);
  out = Put(out, u - w, v, z0);
  out = Put(out, u + w, v, z1);
  out = Put(out, u - w, v, z1);
  out = Put(out, u, v - w, z0);
  out = Put(out, u, v + w, z0);
  out = Put(out, u, v + w, z1);
  out = Put(out, u, v - w, z0);
  out = Put(out, u, v + w, z1);
  out = Put(out, u, v - w, z1);
  return out;
}

// A point uniform in the unit disk by bounded rejection (a miss, p < 1e-5, falls back to the
// centre); cheaper than trigonometry for random directions.
void InDisk(SplitMix64& rng, double* a, double* b) {
  for (int attempt = 0; attempt < 8; ++attempt) {
    *a = rng.Uniform(-1.0, 1.0);
    *b = rng.Uniform(-1.0, 1.0);
    if (*a * *a + *b * *b <= 1) return;
  }
  *a = 0;
  *b = 0;
}

// A leaf: a near-equilateral triangle of edge 5–30 cm in a random plane at `c`.
double* Leaf(double* out, SplitMix64& rng, const double* c) {
  const double edge = rng.Uniform(0.05, 0.30);
  // Random unit normal (Marsaglia 1972) from a point in the unit disk.
  double a, b;
  InDisk(rng, &a, &b);
  const double s2 = a * a + b * b;
  const double root = 2 * std::sqrt(1 - s2);
  const double nx = a * root;
  const double ny = b * root;
  const double nz = 1 - 2 * s2;
  // Orthonormal basis (t, u) of the leaf's plane (Duff et al. 2017).
  const double sign = std::copysign(1.0, nz);
  const double k = -1.0 / (sign + nz);
  const double bxy = nx * ny * k;
  const double t[3] = {1 + sign * nx * nx * k, sign * bxy, -sign * nx};
  const double u[3] = {bxy, sign + ny * ny * k, -ny};
  // A random in-plane rotation: the direction of another point in the disk.
  InDisk(rng, &a, &b);
  const double len = std::sqrt(a * a + b * b);
  const double c0 = len > 1e-9 ? a / len : 1.0;
  const double s0 = len > 1e-9 ? b / len : 0.0;
  constexpr double kC = -0.5;                    // cos 120°
  constexpr double kS = 0.86602540378443864676;  // sin 120°
  const double cs[3][2] = {
      {c0, s0}, {c0 * kC - s0 * kS, s0 * kC + c0 * kS}, {c0 * kC + s0 * kS, s0 * kC - c0 * kS}};
  for (const auto& [ck, sk] : cs) {
    const double r = edge / std::numbers::sqrt3 * rng.Uniform(0.7, 1.0);
    out = Put(out, c[0] + r * (ck * t[0] + sk * u[0]), c[1] + r * (ck * t[1] + sk * u[1]),
              c[2] + r * (ck * t[2] + sk * u[2]));
  }
  return out;
}

}  // namespace

VegetationTile::VegetationTile(const TerrainTile& terrain, uint64_t seed, double forest_cover)
    : terrain_(terrain),
      seed_(Hash3(seed, 0x706c616e74ull, 0)),
      mask_(Hash3(seed, 0x666f72657374ull, 0), kMaskOctaves),
      mask_scale_(1.0 / std::min(terrain.width() / 2, kMaxMaskWavelength)) {
  // The threshold is the mask's (1 - forest_cover) quantile over a fixed sample grid, so the
  // forest covers about that fraction of every tile whatever the seed. 32 candidates miss with
  // probability 0.65^32 ≈ 1e-6 at the default cover; a smaller cover takes more.
  if (forest_cover < kForestFraction) {
    attempts_ = static_cast<int>(std::min(
        4096.0, std::ceil(std::log(1e-6) / std::log1p(-std::max(forest_cover, 1e-6)))));
  }
  std::vector<double> samples;
  samples.reserve(kThresholdSamples * kThresholdSamples);
  const double step = terrain.width() / kThresholdSamples;
  for (int j = 0; j < kThresholdSamples; ++j) {
    for (int i = 0; i < kThresholdSamples; ++i) {
      samples.push_back(Mask((i + 0.5) * step, (j + 0.5) * step));
    }
  }
  auto nth = samples.begin() + static_cast<std::ptrdiff_t>(
                                  std::min(1 - forest_cover, 1.0 - 1e-9) *
                                  static_cast<double>(samples.size()));
  std::nth_element(samples.begin(), nth, samples.end());
  threshold_ = *nth;
}

double VegetationTile::Mask(double u, double v) const {
  return mask_(u * mask_scale_, v * mask_scale_);
}

void VegetationTile::PlantPosition(uint64_t p, double* u, double* v) const {
  const double width = terrain_.width();
  double best = -1e300;
  for (int a = 0; a < attempts_; ++a) {
    const uint64_t h = Hash3(seed_, p, static_cast<uint64_t>(a));
    const double cu = width * UnitDouble(h);
    const double cv = width * UnitDouble(Mix64(h ^ 0x5bd1e995ull));
    const double m = Mask(cu, cv);
    // Keeps the most forested candidate, so even the rare miss lands in the densest spot seen.
    if (m > best) {
      best = m;
      *u = cu;
      *v = cv;
    }
    if (m > threshold_) return;
  }
}

void VegetationTile::Plant(uint64_t p, double* xyz) const {
  double u = 0, v = 0;
  PlantPosition(p, &u, &v);
  SplitMix64 rng(Hash3(seed_, p, 0x73686170ull));
  const PlantShape shape = RandomShape(rng);
  const double ground = terrain_.SurfaceHeight(u, v);
  const double crown_z = ground + shape.crown_base + shape.radius_v;
  double* out = Trunk(xyz, u, v, ground - kTrunkSink, crown_z, shape.trunk_half_width);
  for (uint64_t k = 0; k < kLeafFacets; ++k) {
    // A point in the unit ball by bounded rejection; the rare miss is pushed onto the surface.
    double q[3] = {0, 0, 0};
    for (int attempt = 0; attempt < 4; ++attempt) {
      for (double& c : q) c = rng.Uniform(-1.0, 1.0);
      if (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] <= 1) break;
      if (attempt == 3) {
        const double len = std::sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2]);
        for (double& c : q) c /= len;
      }
    }
    const double centre[3] = {u + shape.radius_h * q[0], v + shape.radius_h * q[1],
                              crown_z + shape.radius_v * q[2]};
    out = Leaf(out, rng, centre);
  }
}

}  // namespace mortar::mesh
