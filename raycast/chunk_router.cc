#include "raycast/chunk_router.h"

#include <algorithm>
#include <limits>
#include <utility>

namespace mortar::raycast {
namespace {

// Grows `into` to hold `box`: exact in f64, so a node box contains its children's exactly and the
// (monotone) conservative clip never culls a node whose chunk the linear scan would report.
void Grow(double* into, const double* box) {
  for (int a = 0; a < 3; ++a) {
    into[a] = std::min(into[a], box[a]);
    into[a + 3] = std::max(into[a + 3], box[a + 3]);
  }
}

// Depth bound of the traversal stack: a median split halves the chunks at every level, so 2^32
// chunks need 32 levels and at most one pending sibling each.
constexpr int kStackDepth = 64;

}  // namespace

ChunkRouter::ChunkRouter(std::vector<Box> boxes) : boxes_(std::move(boxes)) {
  for (uint32_t c = 0; c < boxes_.size(); ++c) {
    Box& b = boxes_[c];
    if (!IsNonEmpty(b)) continue;
    non_empty_.push_back(c);
    const double extent = std::max({b[3] - b[0], b[4] - b[1], b[5] - b[2]});
    const double margin = extent * kMarginPerExtent + std::numeric_limits<double>::min();
    for (int a = 0; a < 3; ++a) {
      b[a] -= margin;
      b[a + 3] += margin;
    }
  }
  if (non_empty_.size() <= kLinearScanChunks) return;
  std::vector<double> centres(3 * boxes_.size());
  for (uint32_t c : non_empty_) {
    for (int a = 0; a < 3; ++a) centres[3 * c + a] = 0.5 * (boxes_[c][a] + boxes_[c][a + 3]);
  }
  leaf_chunks_ = non_empty_;
  nodes_.reserve(2 * (non_empty_.size() / kLeafChunks + 1));
  Build(0, static_cast<uint32_t>(leaf_chunks_.size()), centres);
}

uint32_t ChunkRouter::Build(uint32_t begin, uint32_t end, std::vector<double>& centres) {
  const uint32_t index = static_cast<uint32_t>(nodes_.size());
  nodes_.push_back({});
  Node node{};
  for (int a = 0; a < 3; ++a) {
    node.box[a] = kInfinity;
    node.box[a + 3] = -kInfinity;
  }
  double lo[3] = {kInfinity, kInfinity, kInfinity}, hi[3] = {-kInfinity, -kInfinity, -kInfinity};
  for (uint32_t i = begin; i < end; ++i) {
    const uint32_t c = leaf_chunks_[i];
    Grow(node.box, boxes_[c].data());
    for (int a = 0; a < 3; ++a) {
      lo[a] = std::min(lo[a], centres[3 * c + a]);
      hi[a] = std::max(hi[a], centres[3 * c + a]);
    }
  }
  if (end - begin <= kLeafChunks) {
    node.offset = begin;
    node.count = end - begin;
    nodes_[index] = node;
    return index;
  }
  // Median split on the longest axis of the centres; ties by chunk id keep the build
  // deterministic (it does not change the routes, only the tree).
  int axis = 0;
  for (int a = 1; a < 3; ++a) {
    if (hi[a] - lo[a] > hi[axis] - lo[axis]) axis = a;
  }
  const uint32_t mid = begin + (end - begin) / 2;
  std::nth_element(leaf_chunks_.begin() + begin, leaf_chunks_.begin() + mid,
                   leaf_chunks_.begin() + end, [&](uint32_t x, uint32_t y) {
                     const double cx = centres[3 * x + axis], cy = centres[3 * y + axis];
                     return cx < cy || (cx == cy && x < y);
                   });
  Build(begin, mid, centres);
  node.offset = Build(mid, end, centres);
  node.count = 0;
  nodes_[index] = node;
  return index;
}

void ChunkRouter::Finish(std::vector<RouteEntry>& out) const {
  std::sort(out.begin(), out.end(), RouteBefore);
}

void ChunkRouter::RouteLinear(const Ray& ray, std::vector<RouteEntry>& out) const {
  out.clear();
  const SlabRay slab(ray);
  for (uint32_t c : non_empty_) {
    if (const auto w = slab.Clip(boxes_[c].data(), ray.tnear, ray.tfar)) {
      out.push_back({c, w->tnear, w->tfar});
    }
  }
  Finish(out);
}

void ChunkRouter::Route(const Ray& ray, std::vector<RouteEntry>& out) const {
  if (nodes_.empty()) return RouteLinear(ray, out);
  out.clear();
  const SlabRay slab(ray);
  const double tnear = ray.tnear, tfar = ray.tfar;
  uint32_t stack[kStackDepth];
  int top = 0;
  uint32_t at = 0;
  while (true) {
    const Node& node = nodes_[at];
    if (slab.Clip(node.box, tnear, tfar)) {
      if (node.count == 0) {
        stack[top++] = node.offset;
        ++at;
        continue;
      }
      for (uint32_t i = node.offset; i < node.offset + node.count; ++i) {
        const uint32_t c = leaf_chunks_[i];
        if (const auto w = slab.Clip(boxes_[c].data(), tnear, tfar)) {
          out.push_back({c, w->tnear, w->tfar});
        }
      }
    }
    if (top == 0) break;
    at = stack[--top];
  }
  Finish(out);
}

}  // namespace mortar::raycast
