#include "raycast/edge_index.h"

namespace mortar::raycast {

EdgeIndex::EdgeIndex(std::span<const uint32_t> triangles, uint64_t vertex_count,
                     std::span<const uint8_t> skip)
    : start_(vertex_count + 1, 0) {
  const size_t n = triangles.size() / 3;
  auto kept = [&](size_t t) { return skip.empty() || skip[t] == 0; };
  for (size_t t = 0; t < n; ++t) {
    if (!kept(t)) continue;
    for (int k = 0; k < 3; ++k) ++start_[triangles[3 * t + k] + 1];
  }
  for (uint64_t v = 0; v < vertex_count; ++v) start_[v + 1] += start_[v];
  to_.resize(start_[vertex_count]);
  where_.resize(start_[vertex_count]);
  std::vector<uint32_t> fill(start_.begin(), start_.end() - 1);
  for (size_t t = 0; t < n; ++t) {
    if (!kept(t)) continue;
    for (int k = 0; k < 3; ++k) {
      const uint32_t e = fill[triangles[3 * t + k]]++;
      to_[e] = triangles[3 * t + (k + 1) % 3];
      where_[e] = static_cast<uint32_t>(3 * t + k);
    }
  }
}

}  // namespace mortar::raycast
