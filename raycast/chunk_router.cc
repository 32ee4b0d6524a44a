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

// Sorts a route's entries by RouteBefore: insertion sort for the few entries of most rays (the
// order is total, chunks being unique on a route, so any sort gives the same entries).
void SortRoute(RouteEntry* e, size_t n) {
  if (n > 16) {
    std::sort(e, e + n, RouteBefore);
    return;
  }
  for (size_t i = 1; i < n; ++i) {
    const RouteEntry x = e[i];
    size_t j = i;
    for (; j > 0 && RouteBefore(x, e[j - 1]); --j) e[j] = e[j - 1];
    e[j] = x;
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

void ChunkRouter::Finish(std::vector<RouteEntry>& out) const { SortRoute(out.data(), out.size()); }

bool ChunkRouter::GroupMayCross(const GroupRay& g, const double* box) {
  // Rounding is monotone, so the f64 corner products bound every ray's own f64 slab distances
  // ((box - o) * inv, as SlabRay::Clip computes them) exactly: no ray's entry is below `entry`,
  // none's exit above `exit`. Clip's widening is then applied twice over, which also covers the
  // rounding of the widening itself.
  double entry = -std::numeric_limits<double>::infinity();
  double exit = std::numeric_limits<double>::infinity();
  for (int a = 0; a < 3; ++a) {
    if (!g.cull[a]) continue;
    double lo = std::numeric_limits<double>::infinity(), hi = -lo;
    for (const double face : {box[a], box[a + 3]}) {
      for (const double d : {face - g.origin_hi[a], face - g.origin_lo[a]}) {
        for (const double inv : {g.inv_lo[a], g.inv_hi[a]}) {
          const double t = d * inv;
          lo = std::min(lo, t);
          hi = std::max(hi, t);
        }
      }
    }
    entry = std::max(entry, lo);
    exit = std::min(exit, hi);
  }
  constexpr double kWiden = 4 * Gamma(3);
  entry -= kWiden * std::abs(entry) + std::numeric_limits<double>::denorm_min();
  exit += kWiden * std::abs(exit) + std::numeric_limits<double>::denorm_min();
  const double t0 = std::max(entry, g.tnear), t1 = std::min(exit, g.tfar);
  return !(t0 > t1);  // NaN (an infinite reciprocal against a face at 0) keeps the box
}

bool ChunkRouter::RouteGroup(const GroupRay& g, std::vector<uint32_t>& candidates) const {
  candidates.clear();
  auto leaf = [&](uint32_t c) {
    if (!GroupMayCross(g, boxes_[c].data())) return true;
    candidates.push_back(c);
    return candidates.size() <= kGroupCandidates;
  };
  if (nodes_.empty()) {
    for (uint32_t c : non_empty_) {
      if (!leaf(c)) return false;
    }
    return true;
  }
  uint32_t stack[kStackDepth];
  int top = 0;
  uint32_t at = 0;
  while (true) {
    const Node& node = nodes_[at];
    if (GroupMayCross(g, node.box)) {
      if (node.count == 0) {
        stack[top++] = node.offset;
        ++at;
        continue;
      }
      for (uint32_t i = node.offset; i < node.offset + node.count; ++i) {
        if (!leaf(leaf_chunks_[i])) return false;
      }
    }
    if (top == 0) return true;
    at = stack[--top];
  }
}

ChunkRouter::GroupRay ChunkRouter::MakeGroupRay(std::span<const Ray> rays, const SlabRay* slabs) {
  GroupRay g;
  g.tnear = std::numeric_limits<double>::infinity();
  g.tfar = -g.tnear;
  for (int a = 0; a < 3; ++a) {
    g.origin_lo[a] = g.inv_lo[a] = std::numeric_limits<double>::infinity();
    g.origin_hi[a] = g.inv_hi[a] = -g.origin_lo[a];
    g.cull[a] = true;
  }
  for (size_t k = 0; k < rays.size(); ++k) {
    const Ray& r = rays[k];
    g.tnear = std::min(g.tnear, r.tnear);
    g.tfar = std::max(g.tfar, r.tfar);
    for (int a = 0; a < 3; ++a) {
      const double inv = slabs[k].inv_dir()[a];
      if (r.dir[a] == 0 || !std::isfinite(inv)) g.cull[a] = false;
      g.origin_lo[a] = std::min(g.origin_lo[a], r.origin[a]);
      g.origin_hi[a] = std::max(g.origin_hi[a], r.origin[a]);
      g.inv_lo[a] = std::min(g.inv_lo[a], inv);
      g.inv_hi[a] = std::max(g.inv_hi[a], inv);
    }
  }
  return g;
}

size_t ChunkRouter::RouteAll(std::span<const Ray> rays, std::vector<RouteEntry>& out,
                             uint32_t* ends) const {
  // Rays that go their own ways stay so: after a failed try, the next `backoff` groups go ray by
  // ray (doubling up to kMaxBackoff while tries fail), so incoherent rays lose little.
  constexpr size_t kMaxBackoff = 256;
  size_t grouped_rays = 0, skip = 0, backoff = 1;
  std::vector<uint32_t> candidates;
  SlabRay slabs[kGroupRays];
  for (size_t first = 0; first < rays.size(); first += kGroupRays) {
    const size_t m = std::min(kGroupRays, rays.size() - first);
    for (size_t k = 0; k < m; ++k) slabs[k] = SlabRay(rays[first + k]);
    bool grouped = false;
    if (skip > 0) {
      --skip;
    } else if (m > 1) {
      grouped = RouteGroup(MakeGroupRay(rays.subspan(first, m), slabs), candidates);
      skip = grouped ? 0 : backoff;
      backoff = grouped ? 1 : std::min(2 * backoff, kMaxBackoff);
    }
    if (grouped) grouped_rays += m;
    for (size_t k = 0; k < m; ++k) {
      const Ray& r = rays[first + k];
      const size_t start = out.size();
      if (grouped) {
        ClipTo(slabs[k], r.tnear, r.tfar, candidates, out);
      } else {
        RouteSlab(slabs[k], r.tnear, r.tfar, out);
      }
      SortRoute(out.data() + start, out.size() - start);
      ends[first + k] = static_cast<uint32_t>(out.size());
    }
  }
  return grouped_rays;
}

void ChunkRouter::ClipTo(const SlabRay& slab, double tnear, double tfar,
                         std::span<const uint32_t> chunks, std::vector<RouteEntry>& out) const {
  for (uint32_t c : chunks) {
    if (const auto w = slab.Clip(boxes_[c].data(), tnear, tfar)) {
      out.push_back({c, w->tnear, w->tfar});
    }
  }
}

void ChunkRouter::RouteLinear(const Ray& ray, std::vector<RouteEntry>& out) const {
  out.clear();
  ClipTo(SlabRay(ray), ray.tnear, ray.tfar, non_empty_, out);
  Finish(out);
}

void ChunkRouter::Route(const Ray& ray, std::vector<RouteEntry>& out) const {
  out.clear();
  RouteSlab(SlabRay(ray), ray.tnear, ray.tfar, out);
  Finish(out);
}

void ChunkRouter::RouteSlab(const SlabRay& slab, double tnear, double tfar,
                            std::vector<RouteEntry>& out) const {
  if (nodes_.empty()) return ClipTo(slab, tnear, tfar, non_empty_, out);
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
      ClipTo(slab, tnear, tfar, {leaf_chunks_.data() + node.offset, node.count}, out);
    }
    if (top == 0) return;
    at = stack[--top];
  }
}

}  // namespace mortar::raycast
