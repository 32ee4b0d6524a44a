// Counter-based hashing and 2D fractal noise for the landscape generator: every value is a pure
// function of (seed, position), so huge landscapes are generated without holding a grid.
#pragma once

#include <array>
#include <cstdint>

namespace mortar::mesh {

// MurmurHash3's 64-bit finaliser: every input bit affects every output bit.
inline constexpr uint64_t Mix64(uint64_t x) {
  x ^= x >> 33;
  x *= 0xff51afd7ed558ccdull;
  x ^= x >> 33;
  x *= 0xc4ceb9fe1a85ec53ull;
  x ^= x >> 33;
  return x;
}

// Hash of a key and two values; the golden-ratio offsets keep (a, b) and (b, a) apart.
inline constexpr uint64_t Hash3(uint64_t key, uint64_t a, uint64_t b) {
  return Mix64(Mix64(key ^ (a * 0x9e3779b97f4a7c15ull)) + b * 0xc2b2ae3d27d4eb4full);
}

// A double uniform in [0, 1) from the top 53 bits of a hash.
inline constexpr double UnitDouble(uint64_t h) { return static_cast<double>(h >> 11) * 0x1.0p-53; }

// SplitMix64: a tiny deterministic stream, seeded per plant so plants are random-access.
class SplitMix64 {
 public:
  explicit constexpr SplitMix64(uint64_t seed) : state_(seed) {}
  constexpr uint64_t Next() {
    state_ += 0x9e3779b97f4a7c15ull;
    uint64_t z = state_;
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
    return z ^ (z >> 31);
  }
  // Uniform in [lo, hi).
  double Uniform(double lo, double hi) { return lo + (hi - lo) * UnitDouble(Next()); }

 private:
  uint64_t state_;
};

// 2D gradient (Perlin) noise with hashed lattice gradients; roughly in [-0.7, 0.7], zero at
// lattice points, smooth (C2) everywhere.
double GradientNoise(uint64_t seed, double x, double y);

// Fractional Brownian motion: `octaves` layers of gradient noise, each twice the frequency and
// half the amplitude of the last, each with its own seed and offset so lattices never align.
// Normalised by the total amplitude, so values stay roughly within [-0.7, 0.7].
class Fbm {
 public:
  static constexpr int kMaxOctaves = 12;
  Fbm(uint64_t seed, int octaves);
  double operator()(double x, double y) const;

 private:
  int octaves_;
  std::array<uint64_t, kMaxOctaves> seeds_{};
  std::array<double, kMaxOctaves> offset_x_{};
  std::array<double, kMaxOctaves> offset_y_{};
  double norm_ = 1.0;
};

}  // namespace mortar::mesh
