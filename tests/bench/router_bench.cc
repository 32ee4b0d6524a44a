// Benchmark, not a test: ChunkRouter::Route and RouteAll (grouped) against its linear scan, in ns
// per ray on one core, over a terrain-like grid of chunk boxes (nx × ny, overlapping a little, with
// relief), for camera rays from 2 km out (random pixels, and a frame's pixels in raster order) and
// for random rays from the surface. Median of 5 passes.
//
//   router_bench [nx=8] [ny=4] [rays=1000000]
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <random>
#include <vector>

#include "raycast/chunk_router.h"

namespace mortar::raycast {
namespace {

template <class F>
double MedianNs(size_t rays, const F& pass) {
  std::vector<double> ns;
  for (int rep = 0; rep < 5; ++rep) {
    const auto t0 = std::chrono::steady_clock::now();
    pass();
    ns.push_back(std::chrono::duration<double, std::nano>(std::chrono::steady_clock::now() - t0)
                     .count() / double(rays));
  }
  std::sort(ns.begin(), ns.end());
  return ns[2];
}

int Main(int argc, char** argv) {
  const int nx = argc > 1 ? std::atoi(argv[1]) : 8, ny = argc > 2 ? std::atoi(argv[2]) : 4;
  const size_t count = argc > 3 ? std::strtoull(argv[3], nullptr, 10) : 1000000;
  const double side = 1000.0, x0 = 512000, y0 = 4501000;
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> unit(0, 1);
  std::vector<Box> boxes;
  for (int j = 0; j < ny; ++j) {
    for (int i = 0; i < nx; ++i) {
      const double w = side / nx, h = side / ny, z = 120 + 40 * unit(rng);
      boxes.push_back({x0 + i * w - 2, y0 + j * h - 2, z - 30, x0 + (i + 1) * w + 2,
                       y0 + (j + 1) * h + 2, z + 30 + 20 * unit(rng)});
    }
  }
  const ChunkRouter router(boxes);
  std::vector<Ray> camera, frame, surface;
  // A frame: the camera's rays in pixel order (neighbours take neighbouring paths).
  const auto side_px = static_cast<size_t>(std::sqrt(static_cast<double>(count)));
  for (size_t k = 0; k < side_px * side_px; ++k) {
    Ray r;
    r.origin[0] = x0 + 1800;
    r.origin[1] = y0 + 1300;
    r.origin[2] = 1400;
    const double tx = x0 + side * ((k % side_px) + 0.5) / side_px;
    const double ty = y0 + side * ((k / side_px) + 0.5) / side_px;
    r.dir[0] = tx - r.origin[0];
    r.dir[1] = ty - r.origin[1];
    r.dir[2] = 150 - r.origin[2];
    frame.push_back(r);
  }
  for (size_t k = 0; k < count; ++k) {
    Ray r;
    r.origin[0] = x0 + 1800;
    r.origin[1] = y0 + 1300;
    r.origin[2] = 1400;
    const double tx = x0 + side * unit(rng), ty = y0 + side * unit(rng);
    r.dir[0] = static_cast<float>(tx - r.origin[0]);
    r.dir[1] = static_cast<float>(ty - r.origin[1]);
    r.dir[2] = static_cast<float>(150 - r.origin[2]);
    camera.push_back(r);
    Ray s;
    s.origin[0] = x0 + side * unit(rng);
    s.origin[1] = y0 + side * unit(rng);
    s.origin[2] = 150;
    const double phi = 2 * M_PI * unit(rng), c = std::sqrt(unit(rng));
    s.dir[0] = static_cast<float>(std::sqrt(1 - c * c) * std::cos(phi));
    s.dir[1] = static_cast<float>(std::sqrt(1 - c * c) * std::sin(phi));
    s.dir[2] = static_cast<float>(c);
    surface.push_back(s);
  }
  std::printf("%d x %d chunks (%zu BVH nodes), %zu rays a set, ns per ray (median of 5)\n", nx,
              ny, router.node_count(), count);
  std::printf("%-10s %10s %10s %10s %8s %12s\n", "rays", "Route", "RouteAll", "linear", "grouped",
              "entries/ray");
  for (const auto* set : {&camera, &frame, &surface}) {
    std::vector<RouteEntry> route;
    size_t entries = 0;
    const size_t n = set->size();
    const double bvh = MedianNs(n, [&] {
      entries = 0;
      for (const Ray& r : *set) {
        router.Route(r, route);
        entries += route.size();
      }
    });
    // RouteAll in blocks of 1024 rays, as the tracer and the engine call it.
    std::vector<RouteEntry> all;
    std::vector<uint32_t> ends(1024);
    size_t grouped = 0;
    const double block = MedianNs(n, [&] {
      grouped = 0;
      for (size_t first = 0; first < n; first += 1024) {
        all.clear();
        const size_t m = std::min<size_t>(1024, n - first);
        grouped += router.RouteAll({set->data() + first, m}, all, ends.data());
      }
    });
    const double linear = MedianNs(n, [&] {
      for (const Ray& r : *set) router.RouteLinear(r, route);
    });
    const char* name = set == &camera ? "camera" : set == &frame ? "frame" : "surface";
    std::printf("%-10s %10.1f %10.1f %10.1f %7.0f%% %12.2f\n", name, bvh, block, linear,
                100.0 * double(grouped) / double(n), double(entries) / double(n));
  }
  return 0;
}

}  // namespace
}  // namespace mortar::raycast

int main(int argc, char** argv) { return mortar::raycast::Main(argc, argv); }
