// Benchmark, not a test: LocalTracer::IntersectAll over a landscape cut into Morton chunks
// against one ChunkScene holding the whole mesh, for coherent camera rays and incoherent
// hemisphere rays from the surface, per block size, with waves and with per-ray route walks.
// Mrays/s, median of 3, in a task arena of `threads` threads.
//
//   local_tracer_bench [grid=600] [vegetation=0.4] [rays=262144] [threads=2] [chunks=1,16,64]
//       [sets=camera,hemisphere]
#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <functional>
#include <random>
#include <string>
#include <vector>

#include "raycast/local_tracer.h"
#include "tests/common/test_support.h"
#include "tests/raycast/chunked_test_util.h"
#include "tests/raycast/raycast_test_util.h"

namespace mortar::raycast {
namespace {

// Median of three timed runs (after one warm-up), in Mrays/s.
double MedianMrays(size_t rays, const std::function<void()>& run) {
  run();
  std::vector<double> rates;
  for (int rep = 0; rep < 3; ++rep) {
    const auto start = std::chrono::steady_clock::now();
    run();
    const double s =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    rates.push_back(rays / s / 1e6);
  }
  std::sort(rates.begin(), rates.end());
  return rates[1];
}

// A pinhole camera above one edge looking across the landscape at about 45 degrees.
std::vector<Ray> CameraRays(const std::array<double, 6>& b, size_t count) {
  const size_t side = static_cast<size_t>(std::sqrt(static_cast<double>(count)));
  std::vector<Ray> rays;
  for (size_t j = 0; j < side; ++j) {
    for (size_t i = 0; i < side; ++i) {
      Ray r;
      r.origin[0] = b[0] - 10;
      r.origin[1] = 0.5 * (b[1] + b[4]);
      r.origin[2] = b[5] + 0.3 * (b[3] - b[0]);
      const double sx = (i + 0.5) / side - 0.5, sy = (j + 0.5) / side - 0.5;
      r.dir[0] = 1;
      r.dir[1] = static_cast<float>(sx);
      r.dir[2] = static_cast<float>(-0.2 - 0.6 * (sy + 0.5));
      rays.push_back(r);
    }
  }
  return rays;
}

// Cosine-weighted directions about +z from random facet centroids (lifted 1 mm): the rays a
// radiative-transfer solver sends, each one going its own way.
std::vector<Ray> HemisphereRays(const mesh::MeshData& mesh, size_t count, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> unit(0, 1);
  std::vector<Ray> rays(count);
  for (Ray& r : rays) {
    const uint64_t f = rng() % mesh.facet_count();
    for (int a = 0; a < 3; ++a) {
      double s = 0;
      for (int k = 0; k < 3; ++k) s += mesh.xyz[3 * mesh.facets[3 * f + k] + a];
      r.origin[a] = s / 3 + (a == 2 ? 1e-3 : 0);
    }
    const double u1 = unit(rng), phi = 2 * M_PI * unit(rng), sr = std::sqrt(u1);
    r.dir[0] = static_cast<float>(sr * std::cos(phi));
    r.dir[1] = static_cast<float>(sr * std::sin(phi));
    r.dir[2] = static_cast<float>(std::sqrt(std::max(0.0, 1 - u1)) + 1e-4);
  }
  return rays;
}

// "1,16,64" → {1, 16, 64}.
std::vector<int> ParseInts(const char* text) {
  std::vector<int> out;
  for (char* end = nullptr;; text = end + 1) {
    out.push_back(static_cast<int>(std::strtol(text, &end, 10)));
    if (*end != ',') return out;
  }
}

int Main(int argc, char** argv) {
  mesh::LandscapeOptions lo;
  lo.grid = argc > 1 ? std::strtoul(argv[1], nullptr, 10) : 600;
  lo.vegetation = argc > 2 ? std::atof(argv[2]) : 0.4;
  const size_t nrays = argc > 3 ? std::strtoul(argv[3], nullptr, 10) : 262144;
  const int threads = argc > 4 ? std::atoi(argv[4]) : 2;
  const std::vector<int> chunk_counts = argc > 5 ? ParseInts(argv[5]) : std::vector<int>{1, 16, 64};
  const std::string set_names = argc > 6 ? argv[6] : "camera,hemisphere";
  lo.origin = testing::kUtm;
  lo.seed = 5;
  mortar::testing::TempDir dir;
  const mesh::MeshData mesh = testing::LandscapeMesh(lo, dir.path());
  const std::array<double, 6> bounds = testing::MeshBounds(mesh);
  std::printf("landscape: %llu facets, %zu rays per set, %d threads\n",
              static_cast<unsigned long long>(mesh.facet_count()), nrays, threads);
  struct RaySet {
    const char* name;
    std::vector<Ray> rays;
  };
  std::vector<RaySet> sets;
  if (set_names.find("camera") != std::string::npos) {
    sets.push_back({"camera", CameraRays(bounds, nrays)});
  }
  if (set_names.find("hemisphere") != std::string::npos) {
    sets.push_back({"hemisphere", HemisphereRays(mesh, nrays, 11)});
  }
  tbb::task_arena arena(threads);

  // Baseline: one scene of the whole mesh, blocks of 256 rays over the arena.
  const partition::SceneChunk whole = testing::WholeChunk(mesh);
  const auto whole_scene = testing::Scene(whole);
  if (whole_scene == nullptr) return 1;
  auto whole_mrays = [&](const RaySet& set) {
    std::vector<Hit> hits(set.rays.size());
    return MedianMrays(set.rays.size(), [&] {
      arena.execute([&] {
        tbb::parallel_for(size_t{0}, (set.rays.size() + 255) / 256, [&](size_t b) {
          const size_t first = 256 * b, n = std::min<size_t>(256, set.rays.size() - first);
          (void)whole_scene->Intersect(&set.rays[first], n, &hits[first]);
        });
      });
    });
  };
  for (const RaySet& set : sets) {
    std::printf("%-10s whole-mesh ChunkScene (1 chunk, no router): %6.2f Mrays/s\n", set.name,
                whole_mrays(set));
  }

  std::printf("\n%-10s %6s %7s %7s %12s %12s %12s\n", "rays", "chunks", "visits", "block",
              "waves", "route walks", "waves/whole");
  for (int chunks : chunk_counts) {
    const auto chunked = testing::BuildChunked(mesh, testing::MortonRuns(mesh, chunks));
    for (size_t s = 0; s < sets.size(); ++s) {
      const RaySet& set = sets[s];
      // The machine may be shared: the baseline is measured again beside each group of rows.
      const double whole_rate = whole_mrays(set);
      for (size_t block : {64, 256, 1024}) {
        double rate[2];
        uint64_t visits = 0;
        for (int mode = 0; mode < 2; ++mode) {  // waves, route walks
          LocalTracerOptions o;
          o.block_rays = block;
          o.waves = mode == 0;
          const LocalTracer tracer(*chunked->router, chunked->Resident(), o);
          std::vector<Hit> hits(set.rays.size());
          uint64_t mode_visits = 0;
          absl::Status status;
          rate[mode] = MedianMrays(set.rays.size(), [&] {
            arena.execute([&] { status = tracer.IntersectAll(set.rays, hits, &mode_visits); });
          });
          if (!status.ok()) {
            std::fprintf(stderr, "%s\n", status.ToString().c_str());
            return 1;
          }
          if (mode == 0) visits = mode_visits;
        }
        std::printf("%-10s %6d %7.2f %7zu %12.2f %12.2f %12.2f\n", set.name, chunks,
                    static_cast<double>(visits) / set.rays.size(), block, rate[0], rate[1],
                    rate[0] / whole_rate);
      }
    }
  }
  std::printf("(Mrays/s, median of 3; visits = chunks traced per ray; waves/whole = waves over "
              "the whole-mesh ChunkScene, measured beside each group)\n");
  return 0;
}

}  // namespace
}  // namespace mortar::raycast

int main(int argc, char** argv) { return mortar::raycast::Main(argc, argv); }
