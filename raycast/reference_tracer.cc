// Tracing with the reference: conservative f64 traversal and the watertight test of Woop,
// Benthin and Wald (JCGT 2013) evaluated in f64, falling back to long double for edge functions
// that come out exactly zero, as the paper falls back from f32 to f64.
#include "raycast/reference_tracer.h"

#include <cmath>
#include <utility>
#include <vector>

#include "raycast/ray_box.h"
#include "raycast/triangle.h"

namespace mortar::raycast {
namespace {

constexpr int kStackSize = 128;  // the builder bounds the depth at about 40 + log2(N)

// Per-ray constants of the watertight test: the dominant axis kz and the shear that maps the
// ray onto +z.
struct ShearedRay {
  int kx, ky, kz;
  double sx, sy, sz;
  const double* org;

  ShearedRay(const double* o, const double* d) : org(o) {
    kz = 0;
    for (int a = 1; a < 3; ++a) {
      if (std::abs(d[a]) > std::abs(d[kz])) kz = a;
    }
    kx = (kz + 1) % 3;
    ky = (kx + 1) % 3;
    if (d[kz] < 0) std::swap(kx, ky);  // keeps the winding, though no face is culled here
    sx = d[kx] / d[kz];
    sy = d[ky] / d[kz];
    sz = 1.0 / d[kz];
  }
};

// Tests triangle v[0..9) against the ray within [tnear, tfar]; backfaces count.
bool IntersectWatertight(const ShearedRay& r, const double* v, double tnear, double tfar, double* t,
                         double* b1, double* b2) {
  double a[3], b[3], c[3];
  Sub3(v, r.org, a);
  Sub3(v + 3, r.org, b);
  Sub3(v + 6, r.org, c);
  const double ax = a[r.kx] - r.sx * a[r.kz], ay = a[r.ky] - r.sy * a[r.kz];
  const double bx = b[r.kx] - r.sx * b[r.kz], by = b[r.ky] - r.sy * b[r.kz];
  const double cx = c[r.kx] - r.sx * c[r.kz], cy = c[r.ky] - r.sy * c[r.kz];
  // Each edge function is computed from its two vertices alone, so a shared edge gives exactly
  // opposite values in its two triangles: no ray passes between them.
  double u = cx * by - cy * bx;
  double w_v = ax * cy - ay * cx;
  double w = bx * ay - by * ax;
  if (u == 0 || w_v == 0 || w == 0) {
    const long double lu = static_cast<long double>(cx) * by - static_cast<long double>(cy) * bx;
    const long double lv = static_cast<long double>(ax) * cy - static_cast<long double>(ay) * cx;
    const long double lw = static_cast<long double>(bx) * ay - static_cast<long double>(by) * ax;
    u = static_cast<double>(lu);
    w_v = static_cast<double>(lv);
    w = static_cast<double>(lw);
  }
  if ((u < 0 || w_v < 0 || w < 0) && (u > 0 || w_v > 0 || w > 0)) return false;
  const double det = u + w_v + w;
  if (det == 0) return false;
  const double az = r.sz * a[r.kz], bz = r.sz * b[r.kz], cz = r.sz * c[r.kz];
  const double tt = (u * az + w_v * bz + w * cz) / det;
  if (!(tt >= tnear && tt <= tfar)) return false;
  *t = tt;
  *b1 = w_v / det;
  *b2 = w / det;
  return true;
}

}  // namespace

bool ReferenceTracer::IntersectTriangle(const Ray& ray, const double* v, double tnear,
                                        double tfar, double* t) {
  const double d[3] = {ray.dir[0], ray.dir[1], ray.dir[2]};
  const ShearedRay r(ray.origin, d);
  double b1 = 0, b2 = 0;
  return IntersectWatertight(r, v, tnear, tfar, t, &b1, &b2);
}

template <bool kAnyHit>
bool ReferenceTracer::Traverse(const Ray& ray, double tnear, double tfar, Hit* hit) const {
  if (ids_.empty()) return false;
  const double d[3] = {ray.dir[0], ray.dir[1], ray.dir[2]};
  const SlabRay slab(ray.origin, d);
  const ShearedRay sheared(ray.origin, d);
  double best = tfar, best_u = 0, best_v = 0;
  int64_t best_tri = -1;
  struct Entry {
    uint32_t node;
    double t;
  };
  Entry stack[kStackSize];
  int sp = 0;
  if (!slab.Clip(nodes_[0].box, tnear, best)) return false;
  stack[sp++] = {0, tnear};
  while (sp > 0) {
    const Entry e = stack[--sp];
    if (e.t > best) continue;  // the box starts beyond the closest hit so far
    const Node& node = nodes_[e.node];
    if (node.count > 0) {
      for (uint32_t i = node.offset; i < node.offset + node.count; ++i) {
        double t, u, v;
        if (!IntersectWatertight(sheared, &tris_[9 * i], tnear, best, &t, &u, &v)) continue;
        best = t;
        best_u = u;
        best_v = v;
        best_tri = i;
        if constexpr (kAnyHit) return true;
      }
      continue;
    }
    const uint32_t first = e.node + 1, second = node.offset;
    const std::optional<TWindow> c1 = slab.Clip(nodes_[first].box, tnear, best);
    const std::optional<TWindow> c2 = slab.Clip(nodes_[second].box, tnear, best);
    // Push the farther child first so the nearer is visited first.
    if (c1 && c2) {
      const bool first_nearer = c1->tnear <= c2->tnear;
      stack[sp++] = first_nearer ? Entry{second, c2->tnear} : Entry{first, c1->tnear};
      stack[sp++] = first_nearer ? Entry{first, c1->tnear} : Entry{second, c2->tnear};
    } else if (c1) {
      stack[sp++] = {first, c1->tnear};
    } else if (c2) {
      stack[sp++] = {second, c2->tnear};
    }
  }
  if (best_tri < 0) return false;
  if (hit != nullptr) StoreTriangleHit(static_cast<uint32_t>(best_tri), best, best_u, best_v, *hit);
  return true;
}

void ReferenceTracer::StoreTriangleHit(uint32_t i, double t, double u, double v, Hit& hit) const {
  const double* p = &tris_[9 * static_cast<uint64_t>(i)];
  double n[3];
  FacetNormal(p, p + 3, p + 6, n);
  hit.t = t;
  hit.facet = ids_[i];
  hit.u = static_cast<float>(u);
  hit.v = static_cast<float>(v);
  StoreUnitNormal(n, hit.normal);
  hit.hit = true;
}

uint32_t ReferenceTracer::IntersectAll(const Ray& ray, double tnear, double tfar, uint32_t capacity,
                                       Crossing* out, float tol) const {
  uint32_t count = 0;
  if (ids_.empty() || capacity == 0) return 0;
  const double d[3] = {ray.dir[0], ray.dir[1], ray.dir[2]};
  const SlabRay slab(ray.origin, d);
  const ShearedRay sheared(ray.origin, d);
  std::vector<uint32_t> stack{0};
  if (!slab.Clip(nodes_[0].box, tnear, tfar)) return 0;
  while (!stack.empty()) {
    const Node& node = nodes_[stack.back()];
    const uint32_t at = stack.back();
    stack.pop_back();
    const double limit = CrossingLimit(out, count, capacity, tfar);
    if (!slab.Clip(node.box, tnear, limit)) continue;
    if (node.count > 0) {
      for (uint32_t i = node.offset; i < node.offset + node.count; ++i) {
        double t, u, v;
        if (!IntersectWatertight(sheared, &tris_[9 * i], tnear,
                                 CrossingLimit(out, count, capacity, tfar), &t, &u, &v)) {
          continue;
        }
        Crossing c;
        StoreTriangleHit(i, t, u, v, c.hit);
        c.edge = OnFacetEdge(u, v) ? 1 : 0;
        c.tol = tol > 0 ? tol : static_cast<float>(std::ldexp(std::max(std::abs(t), 1.0), -36));
        AddCrossing(out, count, capacity, c);
      }
      continue;
    }
    stack.push_back(node.offset);
    stack.push_back(at + 1);
  }
  return count;
}

Hit ReferenceTracer::Intersect(const Ray& ray, double tnear, double tfar) const {
  Hit hit;
  Traverse<false>(ray, tnear, tfar, &hit);
  return hit;
}

bool ReferenceTracer::Occluded(const Ray& ray, double tnear, double tfar) const {
  return Traverse<true>(ray, tnear, tfar, nullptr);
}

absl::Status ReferenceTracer::Intersect(std::span<const Ray> rays, std::span<Hit> hits) const {
  if (hits.size() < rays.size()) return absl::InvalidArgumentError("fewer hits than rays");
  if (absl::Status st = ValidateRays(rays); !st.ok()) return st;
  for (size_t i = 0; i < rays.size(); ++i) hits[i] = Intersect(rays[i]);
  return absl::OkStatus();
}

absl::Status ReferenceTracer::Occluded(std::span<const Ray> rays,
                                       std::span<uint8_t> occluded) const {
  if (occluded.size() < rays.size()) return absl::InvalidArgumentError("fewer results than rays");
  if (absl::Status st = ValidateRays(rays); !st.ok()) return st;
  for (size_t i = 0; i < rays.size(); ++i) occluded[i] = Occluded(rays[i]) ? 1 : 0;
  return absl::OkStatus();
}

}  // namespace mortar::raycast
