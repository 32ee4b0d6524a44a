// Benchmark, not a test: Embree chunk-scene throughput and memory per build option, the
// reference tracer's speed on a 1M-facet mesh, and hit accuracy at UTM coordinates for the chunk
// frame against a world f32 frame, all on the same rays.
//
//   raycast_bench [grid=708] [rays=100000] [threads=2] [MESH: a .mesh file instead of the grid]
// MORTAR_EMBREE_CONFIG, if set, is the Embree device configuration (e.g. "quad_accel=bvh8.quad4i");
// beware: a named accel structure gets Embree's fast intersectors even in a robust scene.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <thread>
#include <vector>

#include "mesh/mesh_reader.h"
#include "raycast/chunk_scene.h"
#include "raycast/reference_tracer.h"
#include "tests/common/test_support.h"
#include "tests/raycast/raycast_test_util.h"

namespace mortar::raycast {
namespace {

double Seconds(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

// A pinhole camera 60 m above the landscape looking down at 45°: coherent primary rays.
std::vector<Ray> CameraRays(const std::array<double, 6>& b, size_t count) {
  const size_t side = static_cast<size_t>(std::sqrt(static_cast<double>(count)));
  std::vector<Ray> rays;
  rays.reserve(side * side);
  for (size_t j = 0; j < side; ++j) {
    for (size_t i = 0; i < side; ++i) {
      Ray r;
      r.origin[0] = b[0] - 10;
      r.origin[1] = 0.5 * (b[1] + b[4]);
      r.origin[2] = b[5] + 60;
      const double sx = (i + 0.5) / side - 0.5, sy = (j + 0.5) / side - 0.5;
      r.dir[0] = 1;
      r.dir[1] = static_cast<float>(sx);
      r.dir[2] = static_cast<float>(-1 + 0.8 * sy);
      rays.push_back(r);
    }
  }
  return rays;
}

// Mrays/s of `threads` threads each tracing a share of the rays.
double Throughput(const ChunkScene& scene, const std::vector<Ray>& rays, int threads,
                  bool occluded) {
  std::vector<Hit> hits(rays.size());
  std::vector<uint8_t> occ(rays.size());
  const size_t block = 4096;
  auto run = [&](int t) {
    for (size_t first = t * block; first < rays.size(); first += threads * block) {
      const size_t n = std::min(block, rays.size() - first);
      if (occluded) {
        scene.Occluded(&rays[first], n, &occ[first]);
      } else {
        scene.Intersect(&rays[first], n, &hits[first]);
      }
    }
  };
  run(0);  // warm
  // Best of three: the benchmark machine is shared, and interference only ever slows a run.
  double best = 0;
  for (int rep = 0; rep < 3; ++rep) {
    const auto start = std::chrono::steady_clock::now();
    std::vector<std::thread> pool;
    for (int t = 0; t < threads; ++t) pool.emplace_back(run, t);
    for (auto& th : pool) th.join();
    best = std::max(best, rays.size() / Seconds(start) / 1e6);
  }
  return best;
}

// Mrays/s of bare rtcIntersect1 on rays already in the scene frame: the floor under the wrapper's
// clipping, rebasing and hit finishing.
double RawThroughput(const ChunkScene& scene, const std::vector<Ray>& rays) {
  std::vector<RTCRayHit> prepared(rays.size());
  for (size_t i = 0; i < rays.size(); ++i) {
    RTCRayHit& rh = prepared[i];
    rh = RTCRayHit{};
    rh.ray.org_x = static_cast<float>(rays[i].origin[0] - scene.frame_origin()[0]);
    rh.ray.org_y = static_cast<float>(rays[i].origin[1] - scene.frame_origin()[1]);
    rh.ray.org_z = static_cast<float>(rays[i].origin[2] - scene.frame_origin()[2]);
    rh.ray.dir_x = static_cast<float>(rays[i].dir[0]);
    rh.ray.dir_y = static_cast<float>(rays[i].dir[1]);
    rh.ray.dir_z = static_cast<float>(rays[i].dir[2]);
    rh.ray.tfar = static_cast<float>(rays[i].tfar);
    rh.ray.mask = ~0u;
    rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
  }
  RTCIntersectContext context;
  rtcInitIntersectContext(&context);
  double best = 0;
  for (int rep = 0; rep < 3; ++rep) {
    std::vector<RTCRayHit> work = prepared;
    const auto start = std::chrono::steady_clock::now();
    for (RTCRayHit& rh : work) rtcIntersect1(scene.rtc_scene(), &context, &rh);
    best = std::max(best, rays.size() / Seconds(start) / 1e6);
  }
  return best;
}

int Main(int argc, char** argv) {
  const int grid = argc > 1 ? std::atoi(argv[1]) : 708;
  const size_t nrays = argc > 2 ? std::strtoul(argv[2], nullptr, 10) : 100000;
  const int threads = argc > 3 ? std::atoi(argv[3]) : 2;
  const std::array<double, 3> utm = {512345.0, 4501234.0, 180.0};

  // --- Reference tracer on a grid of 2·grid² facets ---
  auto start = std::chrono::steady_clock::now();
  mesh::MeshData terrain;
  if (argc > 4) {  // a .mesh file instead of the grid
    auto file = mesh::MeshFile::Open(argv[4]);
    if (!file.ok()) return std::printf("%s\n", file.status().ToString().c_str()), 1;
    terrain.xyz.resize(3 * file->header().vertex_count);
    terrain.facets.resize(3 * file->header().facet_count);
    if (!file->ReadVertices(0, file->header().vertex_count, terrain.xyz.data()).ok() ||
        !file->ReadFacets(0, file->header().facet_count, terrain.facets.data()).ok()) {
      return std::printf("cannot read %s\n", argv[4]), 1;
    }
  } else {
    terrain = testing::GridMesh(grid, grid, 1.0, utm, [](int i, int j) {
      return 8 * std::sin(0.03 * i) * std::cos(0.041 * j) + 0.3 * std::sin(0.7 * i + 0.3 * j);
    });
  }
  std::printf("grid mesh: %llu facets (%.2f s to make)\n",
              static_cast<unsigned long long>(terrain.facet_count()), Seconds(start));
  start = std::chrono::steady_clock::now();
  auto reference = ReferenceTracer::Build(terrain);
  if (!reference.ok()) return std::printf("%s\n", reference.status().ToString().c_str()), 1;
  std::printf("reference build: %.2f s, %.1f bytes/facet\n", Seconds(start),
              static_cast<double>(reference->bytes()) / terrain.facet_count());
  const std::vector<Ray> rays = testing::LandscapeRays(testing::MeshBounds(terrain), nrays, 9);
  start = std::chrono::steady_clock::now();
  const std::vector<Hit> ref_hits = testing::ReferenceHits(*reference, rays);
  const double ref_s = Seconds(start);
  std::printf("reference: %zu rays in %.2f s single-threaded = %.0f rays/s\n", rays.size(), ref_s,
              rays.size() / ref_s);

  // --- Embree chunk scenes of the same mesh, per option ---
  const partition::SceneChunk chunk = testing::WholeChunk(terrain);
  DeviceOptions device_options;
  if (const char* config = std::getenv("MORTAR_EMBREE_CONFIG")) device_options.config = config;
  auto device = EmbreeDevice::Create(device_options);
  if (!device.ok()) return 1;
  const std::vector<Ray> camera = CameraRays(chunk.aabb, nrays);
  struct Variant {
    const char* name;
    ChunkSceneOptions options;
  };
  std::vector<Variant> variants(12);
  variants[0].name = "default (quads)";
  variants[1].name = "packet16";
  variants[1].options.mode = TraceMode::kPacket16;
  variants[2].name = "robust";
  variants[2].options.robust = true;
  variants[3].name = "compact";
  variants[3].options.compact = true;
  variants[4].name = "low quality";
  variants[4].options.quality = BuildQuality::kLow;
  variants[5].name = "high quality";
  variants[5].options.quality = BuildQuality::kHigh;
  variants[6].name = "no f64 refine";
  variants[6].options.refine_hits = false;
  variants[7].name = "grids";
  variants[7].options.grids = true;
  variants[8].name = "triangles";
  variants[8].options.quads = false;
  variants[9].name = "robust grids";
  variants[9].options.robust = true;
  variants[9].options.grids = true;
  variants[10].name = "robust triangles";
  variants[10].options.robust = true;
  variants[10].options.quads = false;
  variants[11].name = "robust compact";
  variants[11].options.robust = true;
  variants[11].options.compact = true;
  std::printf("\n%-18s %8s %9s %9s %9s %9s %9s %9s\n", "option", "build s", "B/facet", "Embree B",
              "mixed 1T", "mixed NT", "camera1T", "occl 1T");
  for (const Variant& v : variants) {
    start = std::chrono::steady_clock::now();
    auto scene = ChunkScene::Create(*device, chunk, v.options);
    if (!scene.ok()) return std::printf("%s\n", scene.status().ToString().c_str()), 1;
    const double build_s = Seconds(start);
    std::printf("%-18s %8.2f %9.1f %9.1f %9.2f %9.2f %9.2f %9.2f\n", v.name, build_s,
                (*scene)->BytesPerFacet(),
                static_cast<double>((*scene)->resident_bytes().embree) / chunk.facet_count(),
                Throughput(**scene, rays, 1, false), Throughput(**scene, rays, threads, false),
                Throughput(**scene, camera, 1, false), Throughput(**scene, rays, 1, true));
  }
  std::printf("(Mrays/s; NT = %d threads; mixed = steep, slanted, grazing, upward, far rays)\n",
              threads);
  {
    auto scene = ChunkScene::Create(*device, chunk);
    if (!scene.ok()) return 1;
    std::printf("bare rtcIntersect1 on pre-rebased rays, 1 thread: mixed %.2f, camera %.2f\n",
                RawThroughput(**scene, rays), RawThroughput(**scene, camera));
  }

  // --- Accuracy at UTM on the same rays: chunk frame vs world frame ---
  std::printf("\naccuracy against the f64 reference, %zu rays at UTM:\n", rays.size());
  for (SceneFrame frame : {SceneFrame::kChunk, SceneFrame::kWorld}) {
    for (bool refine : {false, true}) {
      ChunkSceneOptions o;
      o.frame = frame;
      o.refine_hits = refine;
      auto scene = ChunkScene::Create(*device, chunk, o);
      if (!scene.ok()) return 1;
      std::vector<Hit> hits(rays.size());
      (*scene)->Intersect(rays.data(), rays.size(), hits.data());
      const testing::Agreement a = testing::Compare(rays, hits, ref_hits, 1e-3);
      std::printf("  %s frame, %s: %s\n", frame == SceneFrame::kChunk ? "chunk" : "world",
                  refine ? "t refined in f64" : "Embree f32 t", testing::Describe(a).c_str());
    }
  }
  return 0;
}

}  // namespace
}  // namespace mortar::raycast

int main(int argc, char** argv) { return mortar::raycast::Main(argc, argv); }
