#include "raycast/quad_pairs.h"

#include <algorithm>
#include <array>

#include "raycast/edge_index.h"

namespace mortar::raycast {
namespace {

double Length2(std::span<const float> vertices, uint32_t a, uint32_t b) {
  double s = 0;
  for (int k = 0; k < 3; ++k) {
    const double d = double(vertices[3 * uint64_t{a} + k]) - vertices[3 * uint64_t{b} + k];
    s += d * d;
  }
  return s;
}

}  // namespace

QuadPairing PairTriangles(std::span<const uint32_t> triangles, std::span<const float> vertices) {
  const size_t n = triangles.size() / 3;
  const EdgeIndex edges(triangles, vertices.size() / 3);
  QuadPairing out;
  std::vector<uint8_t> paired(n, 0);
  std::vector<uint32_t> second;  // per quad, its second triangle
  for (uint32_t t = 0; t < n; ++t) {
    if (paired[t]) continue;
    const uint32_t* a = triangles.data() + 3 * uint64_t{t};
    std::array<uint8_t, 3> order = {0, 1, 2};
    std::array<double, 3> len;
    for (int k = 0; k < 3; ++k) len[k] = Length2(vertices, a[k], a[(k + 1) % 3]);
    std::sort(order.begin(), order.end(), [&](uint8_t x, uint8_t y) { return len[x] > len[y]; });
    for (uint8_t k : order) {
      const uint32_t x = a[k], y = a[(k + 1) % 3];
      uint32_t other = 0;
      if (edges.Count(x, y) != 1 || edges.Count(y, x, &other) != 1) continue;
      const uint32_t u = other / 3;
      if (u == t || paired[u]) continue;
      const uint32_t* b = triangles.data() + 3 * uint64_t{u};
      const int r = (k + 2) % 3, s = (other % 3 + 2) % 3;
      out.quads.insert(out.quads.end(), {a[r], x, b[s], y});
      out.rotations.push_back(static_cast<uint8_t>(r | (s << 2)));
      out.triangle_of_slot.push_back(t);
      second.push_back(u);
      paired[t] = paired[u] = 1;
      break;
    }
  }
  // Slots: the two halves of every quad, then the singles.
  std::vector<uint32_t> slots;
  slots.reserve(n);
  for (size_t q = 0; q < second.size(); ++q) {
    slots.push_back(out.triangle_of_slot[q]);
    slots.push_back(second[q]);
  }
  for (uint32_t t = 0; t < n; ++t) {
    if (!paired[t]) {
      out.singles.push_back(t);
      slots.push_back(t);
    }
  }
  out.triangle_of_slot = std::move(slots);
  return out;
}

}  // namespace mortar::raycast
