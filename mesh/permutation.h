// A keyed pseudo-random bijection on [0, n) evaluated pointwise, so a generator can shuffle
// billions of facets without holding a permutation table.
#pragma once

#include <array>
#include <cstdint>

#include "mesh/noise.h"

namespace mortar::mesh {

// A 4-round Feistel network on the smallest power of two >= n, split into a high and a low part
// of (nearly) equal width; values >= n are cycle-walked (fed back in until they land inside), which
// keeps the map a bijection of [0, n). The domain is at most 2n, so a lookup walks < 2 times on
// average.
class FeistelPermutation {
 public:
  FeistelPermutation(uint64_t n, uint64_t key) : n_(n) {
    // At least 2 bits, so both halves are at least 1 bit wide.
    int bits = 2;
    while (bits < 64 && (uint64_t{1} << bits) < n) ++bits;
    low_bits_ = bits / 2;
    high_bits_ = bits - low_bits_;
    low_mask_ = (uint64_t{1} << low_bits_) - 1;
    for (int r = 0; r < kRounds; ++r) keys_[r] = Mix64(key + 0x9e3779b97f4a7c15ull * (r + 1));
  }

  uint64_t size() const { return n_; }
  // The image of i, for 0 <= i < size().
  uint64_t operator()(uint64_t i) const {
    if (n_ <= 1) return i;
    uint64_t x = Encrypt(i);
    while (x >= n_) x = Encrypt(x);
    return x;
  }

 private:
  static constexpr int kRounds = 4;

  uint64_t Round(int r, uint64_t half, int out_bits) const {
    // Multiply-xorshift; the high bits of the product are the well-mixed ones.
    uint64_t h = (half ^ keys_[r]) * 0x9e3779b97f4a7c15ull;
    h ^= h >> 29;
    h *= 0xbf58476d1ce4e5b9ull;
    return h >> (64 - out_bits);
  }

  uint64_t Encrypt(uint64_t x) const {
    uint64_t hi = x >> low_bits_;
    uint64_t lo = x & low_mask_;
    for (int r = 0; r < kRounds; r += 2) {
      hi ^= Round(r, lo, high_bits_);
      lo ^= Round(r + 1, hi, low_bits_);
    }
    return (hi << low_bits_) | lo;
  }

  uint64_t n_;
  int high_bits_ = 0;
  int low_bits_ = 0;
  uint64_t low_mask_ = 0;
  std::array<uint64_t, kRounds> keys_{};
};

}  // namespace mortar::mesh
