#include "mesh/noise.h"

#include <algorithm>
#include <cmath>

namespace mortar::mesh {
namespace {

// 16 unit gradients, offset half a step from the axes so no direction dominates a lattice row.
constexpr std::array<std::array<double, 2>, 16> kGradients = {{
    {0.98078528040323043, 0.19509032201612825},
    {0.83146961230254524, 0.55557023301960218},
    {0.55557023301960218, 0.83146961230254524},
    {0.19509032201612825, 0.98078528040323043},
    {-0.19509032201612825, 0.98078528040323043},
    {-0.55557023301960218, 0.83146961230254524},
    {-0.83146961230254524, 0.55557023301960218},
    {-0.98078528040323043, 0.19509032201612825},
    {-0.98078528040323043, -0.19509032201612825},
    {-0.83146961230254524, -0.55557023301960218},
    {-0.55557023301960218, -0.83146961230254524},
    {-0.19509032201612825, -0.98078528040323043},
    {0.19509032201612825, -0.98078528040323043},
    {0.55557023301960218, -0.83146961230254524},
    {0.83146961230254524, -0.55557023301960218},
    {0.98078528040323043, -0.19509032201612825},
}};

inline double Fade(double t) { return t * t * t * (t * (t * 6 - 15) + 10); }

// Only 4 bits of gradient index are needed, so one multiply-xorshift round is enough mixing.
inline double Corner(uint64_t seed, int64_t ix, int64_t iy, double dx, double dy) {
  uint64_t h = seed ^ (static_cast<uint64_t>(ix) * 0x9e3779b97f4a7c15ull) ^
               (static_cast<uint64_t>(iy) * 0xc2b2ae3d27d4eb4full);
  h ^= h >> 32;
  h *= 0xd6e8feb86659fd93ull;
  h ^= h >> 32;
  h *= 0xd6e8feb86659fd93ull;
  const auto& g = kGradients[h >> 60];
  return g[0] * dx + g[1] * dy;
}

}  // namespace

double GradientNoise(uint64_t seed, double x, double y) {
  const double fx = std::floor(x);
  const double fy = std::floor(y);
  const auto ix = static_cast<int64_t>(fx);
  const auto iy = static_cast<int64_t>(fy);
  const double tx = x - fx;
  const double ty = y - fy;
  const double n00 = Corner(seed, ix, iy, tx, ty);
  const double n10 = Corner(seed, ix + 1, iy, tx - 1, ty);
  const double n01 = Corner(seed, ix, iy + 1, tx, ty - 1);
  const double n11 = Corner(seed, ix + 1, iy + 1, tx - 1, ty - 1);
  const double u = Fade(tx);
  const double v = Fade(ty);
  const double a = n00 + u * (n10 - n00);
  const double b = n01 + u * (n11 - n01);
  return a + v * (b - a);
}

Fbm::Fbm(uint64_t seed, int octaves) : octaves_(std::clamp(octaves, 1, kMaxOctaves)) {
  double total = 0;
  double amplitude = 1;
  for (int o = 0; o < octaves_; ++o) {
    seeds_[o] = Hash3(seed, 0x6f63746176ull, static_cast<uint64_t>(o));
    // Offsets of up to 4096 lattice units move every octave's zero lattice point off the origin.
    offset_x_[o] = 4096.0 * UnitDouble(Hash3(seeds_[o], 1, 0));
    offset_y_[o] = 4096.0 * UnitDouble(Hash3(seeds_[o], 2, 0));
    total += amplitude;
    amplitude *= 0.5;
  }
  norm_ = 1.0 / total;
}

double Fbm::operator()(double x, double y) const {
  double sum = 0;
  double amplitude = 1;
  double frequency = 1;
  for (int o = 0; o < octaves_; ++o) {
    sum += amplitude *
           GradientNoise(seeds_[o], x * frequency + offset_x_[o], y * frequency + offset_y_[o]);
    amplitude *= 0.5;
    frequency *= 2;
  }
  return sum * norm_;
}

}  // namespace mortar::mesh
