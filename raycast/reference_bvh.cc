// Building the reference tracer: input checks, the degenerate-facet filter, and a binned-SAH
// BVH over f64 triangle boxes with the triangles copied into leaf order.
#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <numeric>

#include "absl/strings/str_cat.h"
#include "common/status_macros.h"
#include "raycast/reference_tracer.h"
#include "raycast/triangle.h"

namespace mortar::raycast {
namespace {

constexpr uint32_t kLeafMax = 4;
constexpr int kBins = 16;
// Past this depth nodes split at the median, which bounds the depth at about 40 + log2(N).
constexpr int kSahDepth = 40;

struct Bounds {
  double lo[3] = {kInfinity, kInfinity, kInfinity};
  double hi[3] = {-kInfinity, -kInfinity, -kInfinity};
  void Grow(const double* p) {
    for (int a = 0; a < 3; ++a) {
      lo[a] = std::min(lo[a], p[a]);
      hi[a] = std::max(hi[a], p[a]);
    }
  }
  void Grow(const Bounds& b) {
    Grow(b.lo);
    Grow(b.hi);
  }
  double HalfArea() const {
    if (lo[0] > hi[0]) return 0;
    const double x = hi[0] - lo[0], y = hi[1] - lo[1], z = hi[2] - lo[2];
    return x * y + y * z + z * x;
  }
};

}  // namespace

struct ReferenceTracer::Builder {
  const std::vector<double>& tris;  // 9 per triangle, input order
  std::vector<Bounds> boxes;
  std::vector<double> centroids;  // 3 per triangle
  std::vector<uint32_t> prims;
  std::vector<Node>& nodes;

  Builder(const std::vector<double>& t, std::vector<Node>& n) : tris(t), nodes(n) {
    const size_t count = tris.size() / 9;
    boxes.resize(count);
    centroids.resize(3 * count);
    prims.resize(count);
    std::iota(prims.begin(), prims.end(), 0u);
    for (size_t i = 0; i < count; ++i) {
      for (int k = 0; k < 3; ++k) boxes[i].Grow(&tris[9 * i + 3 * k]);
      for (int a = 0; a < 3; ++a) centroids[3 * i + a] = 0.5 * (boxes[i].lo[a] + boxes[i].hi[a]);
    }
  }

  void Leaf(uint32_t node, uint32_t begin, uint32_t end) {
    nodes[node].offset = begin;
    nodes[node].count = end - begin;
  }

  void Split(uint32_t node, uint32_t begin, uint32_t end, int depth) {
    Bounds box, cbox;
    for (uint32_t i = begin; i < end; ++i) {
      box.Grow(boxes[prims[i]]);
      cbox.Grow(&centroids[3 * prims[i]]);
    }
    for (int a = 0; a < 3; ++a) {
      nodes[node].box[a] = box.lo[a];
      nodes[node].box[a + 3] = box.hi[a];
    }
    const uint32_t n = end - begin;
    if (n <= kLeafMax) return Leaf(node, begin, end);
    int axis = -1, split = 0;
    double best = kInfinity;
    if (depth < kSahDepth) FindSahSplit(begin, end, cbox, &axis, &split, &best);
    uint32_t mid;
    if (axis >= 0 && best < static_cast<double>(n) * box.HalfArea()) {
      const double lo = cbox.lo[axis], scale = kBins / (cbox.hi[axis] - cbox.lo[axis]);
      mid = static_cast<uint32_t>(std::partition(prims.begin() + begin, prims.begin() + end,
                                                 [&](uint32_t p) {
                                                   return Bin(centroids[3 * p + axis], lo, scale) <
                                                          split;
                                                 }) -
                                  prims.begin());
    } else if (n <= 4 * kLeafMax && depth < kSahDepth) {
      return Leaf(node, begin, end);  // splitting would not pay
    } else {
      // Median split along the widest centroid axis (or by position when all coincide).
      axis = 0;
      for (int a = 1; a < 3; ++a) {
        if (cbox.hi[a] - cbox.lo[a] > cbox.hi[axis] - cbox.lo[axis]) axis = a;
      }
      mid = begin + n / 2;
      std::nth_element(prims.begin() + begin, prims.begin() + mid, prims.begin() + end,
                       [&](uint32_t p, uint32_t q) {
                         return centroids[3 * p + axis] < centroids[3 * q + axis];
                       });
    }
    if (mid == begin || mid == end) mid = begin + n / 2;
    const uint32_t left = static_cast<uint32_t>(nodes.size());
    nodes.emplace_back();
    Split(left, begin, mid, depth + 1);
    const uint32_t right = static_cast<uint32_t>(nodes.size());
    nodes.emplace_back();
    Split(right, mid, end, depth + 1);
    nodes[node].offset = right;
    nodes[node].count = 0;
  }

  static int Bin(double c, double lo, double scale) {
    return std::clamp(static_cast<int>((c - lo) * scale), 0, kBins - 1);
  }

  // Best SAH cost (half areas × counts) over the bin boundaries of every axis with extent.
  void FindSahSplit(uint32_t begin, uint32_t end, const Bounds& cbox, int* axis, int* split,
                    double* best) const {
    for (int a = 0; a < 3; ++a) {
      const double extent = cbox.hi[a] - cbox.lo[a];
      if (!(extent > 0)) continue;
      const double scale = kBins / extent;
      std::array<Bounds, kBins> bin_box;
      std::array<uint32_t, kBins> bin_count{};
      for (uint32_t i = begin; i < end; ++i) {
        const int b = Bin(centroids[3 * prims[i] + a], cbox.lo[a], scale);
        bin_box[b].Grow(boxes[prims[i]]);
        ++bin_count[b];
      }
      std::array<double, kBins> right_cost{};
      Bounds acc;
      uint32_t count = 0;
      for (int b = kBins - 1; b > 0; --b) {
        acc.Grow(bin_box[b]);
        count += bin_count[b];
        right_cost[b] = acc.HalfArea() * count;
      }
      acc = Bounds();
      count = 0;
      for (int b = 1; b < kBins; ++b) {
        acc.Grow(bin_box[b - 1]);
        count += bin_count[b - 1];
        const double cost = acc.HalfArea() * count + right_cost[b];
        if (count > 0 && count < end - begin && cost < *best) {
          *best = cost;
          *axis = a;
          *split = b;
        }
      }
    }
  }
};

absl::StatusOr<ReferenceTracer> ReferenceTracer::Build(std::span<const double> xyz,
                                                       std::span<const uint64_t> facets,
                                                       std::span<const uint64_t> ids) {
  if (xyz.size() % 3 != 0 || facets.size() % 3 != 0) {
    return absl::InvalidArgumentError("ReferenceTracer: coordinates or ids not in threes");
  }
  const uint64_t nv = xyz.size() / 3, nf = facets.size() / 3;
  if (!ids.empty() && ids.size() != nf) {
    return absl::InvalidArgumentError(
        absl::StrCat("ReferenceTracer: ", ids.size(), " facet ids for ", nf, " facets"));
  }
  if (nf >= std::numeric_limits<uint32_t>::max()) {
    return absl::InvalidArgumentError("ReferenceTracer: more than 2^32-1 facets");
  }
  ReferenceTracer tracer;
  std::vector<double> tris;
  std::vector<uint64_t> input_ids;
  tris.reserve(9 * nf);
  input_ids.reserve(nf);
  for (uint64_t i = 0; i < nf; ++i) {
    const double* v[3];
    for (int k = 0; k < 3; ++k) {
      const uint64_t id = facets[3 * i + k];
      if (id >= nv) {
        return absl::InvalidArgumentError(absl::StrCat("ReferenceTracer: facet ", i, " vertex ", k,
                                                       " = ", id, " >= vertex count ", nv));
      }
      v[k] = &xyz[3 * id];
      for (int a = 0; a < 3; ++a) {
        if (!std::isfinite(v[k][a])) {
          return absl::InvalidArgumentError(
              absl::StrCat("ReferenceTracer: vertex ", id, " is not finite"));
        }
      }
    }
    if (IsDegenerateFacet(v[0], v[1], v[2])) {
      ++tracer.degenerate_count_;
      continue;
    }
    for (int k = 0; k < 3; ++k) tris.insert(tris.end(), v[k], v[k] + 3);
    input_ids.push_back(ids.empty() ? i : ids[i]);
  }
  const size_t count = input_ids.size();
  tracer.nodes_.reserve(count > 0 ? 2 * (count / 2 + 1) : 1);
  tracer.nodes_.emplace_back();
  if (count == 0) {
    // An empty root box (lo > hi) that every ray misses.
    for (int a = 0; a < 3; ++a) {
      tracer.nodes_[0].box[a] = kInfinity;
      tracer.nodes_[0].box[a + 3] = -kInfinity;
    }
    tracer.nodes_[0].offset = 0;
    tracer.nodes_[0].count = 0;
    return tracer;
  }
  Builder builder(tris, tracer.nodes_);
  builder.Split(0, 0, static_cast<uint32_t>(count), 0);
  tracer.nodes_.shrink_to_fit();
  tracer.tris_.resize(9 * count);
  tracer.ids_.resize(count);
  for (size_t i = 0; i < count; ++i) {
    const uint32_t p = builder.prims[i];
    std::copy(&tris[9 * p], &tris[9 * p] + 9, &tracer.tris_[9 * i]);
    tracer.ids_[i] = input_ids[p];
  }
  return tracer;
}

absl::StatusOr<ReferenceTracer> ReferenceTracer::Build(const mesh::MeshData& mesh) {
  return Build(mesh.xyz, mesh.facets);
}

absl::StatusOr<ReferenceTracer> ReferenceTracer::Build(const partition::SceneChunk& chunk) {
  std::vector<uint64_t> facets(chunk.facets.begin(), chunk.facets.end());
  return Build({chunk.xyz.data(), chunk.xyz.size()}, facets,
               {chunk.global_ids.data(), chunk.global_ids.size()});
}

absl::StatusOr<ReferenceTracer> ReferenceTracer::Build(const mesh::MeshFile& mesh) {
  const uint64_t nv = mesh.header().vertex_count, nf = mesh.header().facet_count;
  std::vector<double> xyz(3 * nv);
  std::vector<uint64_t> facets(3 * nf);
  MORTAR_RETURN_IF_ERROR(mesh.ReadVertices(0, nv, xyz.data()));
  MORTAR_RETURN_IF_ERROR(mesh.ReadFacets(0, nf, facets.data()));
  return Build(xyz, facets);
}

uint64_t ReferenceTracer::bytes() const {
  return nodes_.capacity() * sizeof(Node) + tris_.capacity() * sizeof(double) +
         ids_.capacity() * sizeof(uint64_t);
}

}  // namespace mortar::raycast
