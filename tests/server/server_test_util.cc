#include "tests/server/server_test_util.h"

#include <cmath>
#include <cstring>
#include <filesystem>
#include <random>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "common/file_io.h"
#include "common/status_macros.h"
#include "mesh/mesh_reader.h"
#include "partition/manifest.h"
#include "tests/raycast/raycast_test_util.h"

namespace mortar::testing {

absl::StatusOr<MeshReference> WriteLandscapeAndReference(const LandscapeSpec& spec,
                                                         const std::string& path) {
  std::string error;
  if (!WriteLandscape(spec, path, error)) return absl::InternalError(error);
  return LoadReference(path);
}

absl::StatusOr<MeshReference> LoadReference(const std::string& mesh_path) {
  MORTAR_ASSIGN_OR_RETURN(mesh::MeshFile file, mesh::MeshFile::Open(mesh_path));
  MeshReference ref;
  MORTAR_ASSIGN_OR_RETURN(raycast::ReferenceTracer tracer, raycast::ReferenceTracer::Build(file));
  ref.tracer = std::make_unique<raycast::ReferenceTracer>(std::move(tracer));
  ref.facet_count = file.header().facet_count;
  const uint64_t nv = file.header().vertex_count;
  std::vector<double> xyz(3 * nv);
  MORTAR_RETURN_IF_ERROR(file.ReadVertices(0, nv, xyz.data()));
  ref.bounds = {kInfinity, kInfinity, kInfinity,
                -kInfinity, -kInfinity, -kInfinity};
  for (size_t i = 0; i < xyz.size(); ++i) {
    ref.bounds[i % 3] = std::min(ref.bounds[i % 3], xyz[i]);
    ref.bounds[3 + i % 3] = std::max(ref.bounds[3 + i % 3], xyz[i]);
  }
  return ref;
}

namespace {

Ray RayTo(const double o[3], const double to[3], double length) {
  Ray r;
  double d[3] = {to[0] - o[0], to[1] - o[1], to[2] - o[2]};
  const double n = std::sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
  for (int a = 0; a < 3; ++a) {
    r.origin[a] = o[a];
    r.dir[a] = static_cast<float>(d[a] / n * length);
  }
  return r;
}

}  // namespace

std::vector<Ray> DownRays(const std::array<double, 6>& b, size_t count, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  std::vector<Ray> rays(count);
  for (Ray& r : rays) {
    r.origin[0] = b[0] + (b[3] - b[0]) * unit(rng);
    r.origin[1] = b[1] + (b[4] - b[1]) * unit(rng);
    r.origin[2] = b[5] + 10;
    r.dir[2] = -1;
  }
  return rays;
}

std::vector<Ray> MixedRays(const MeshReference& ref, size_t per_kind, uint64_t seed) {
  const std::array<double, 6>& b = ref.bounds;
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  const double sx = b[3] - b[0], sy = b[4] - b[1], sz = std::max(b[5] - b[2], 1.0);
  const double cy = 0.5 * (b[1] + b[4]);
  std::vector<Ray> rays;

  // Camera rays: a pinhole sensor above and aside the scene, looking at its centre.
  const double eye[3] = {b[0] - 0.3 * sx, b[1] - 0.2 * sy, b[5] + 0.8 * sz};
  const size_t side = static_cast<size_t>(std::sqrt(static_cast<double>(per_kind))) + 1;
  for (size_t j = 0; j < side; ++j) {
    for (size_t i = 0; i < side; ++i) {
      const double to[3] = {b[0] + sx * (i + 0.5) / side, b[1] + sy * (j + 0.5) / side, b[2]};
      rays.push_back(RayTo(eye, to, 1.0));
    }
  }
  // Random rays from above, slanted, with unnormalised directions.
  for (size_t i = 0; i < per_kind; ++i) {
    const double o[3] = {b[0] + sx * unit(rng), b[1] + sy * unit(rng), b[5] + sz * (0.1 + unit(rng))};
    const double to[3] = {b[0] + sx * unit(rng), b[1] + sy * unit(rng), b[2]};
    rays.push_back(RayTo(o, to, std::pow(10.0, 2 * unit(rng) - 1)));
  }
  // From the surface upwards over the hemisphere: start just above a downward ray's hit.
  const std::vector<Ray> down = DownRays(b, per_kind, seed + 1);
  for (const Ray& d : down) {
    const Hit h = ref.tracer->Intersect(d);
    if (!h.hit) continue;
    const double o[3] = {d.origin[0], d.origin[1], d.origin[2] - h.t + 1e-3 * sz};
    const double z = unit(rng), phi = 2 * M_PI * unit(rng), s = std::sqrt(1 - z * z);
    const double to[3] = {o[0] + s * std::cos(phi), o[1] + s * std::sin(phi), o[2] + z};
    rays.push_back(RayTo(o, to, 1.0));
  }
  // Misses: from above pointing up, and from outside a side pointing away.
  for (size_t i = 0; i < per_kind; ++i) {
    Ray r;
    if (i % 2 == 0) {
      r.origin[0] = b[0] + sx * unit(rng);
      r.origin[1] = b[1] + sy * unit(rng);
      r.origin[2] = b[5] + 1;
      r.dir[0] = static_cast<float>(unit(rng) - 0.5);
      r.dir[1] = static_cast<float>(unit(rng) - 0.5);
      r.dir[2] = 1;
    } else {
      r.origin[0] = b[3] + 0.1 * sx;
      r.origin[1] = cy;
      r.origin[2] = b[2];
      r.dir[0] = 1;
      r.dir[1] = static_cast<float>(unit(rng) - 0.5);
      r.dir[2] = static_cast<float>(unit(rng) - 0.5);
    }
    rays.push_back(r);
  }
  // Finite tfar: straight down, stopping short of or past the surface.
  const std::vector<Ray> finite = DownRays(b, per_kind, seed + 2);
  for (size_t i = 0; i < finite.size(); ++i) {
    Ray r = finite[i];
    const Hit h = ref.tracer->Intersect(r);
    if (!h.hit) continue;
    r.tfar = static_cast<float>(i % 2 == 0 ? 0.9 * h.t : 1.1 * h.t);
    r.tnear = static_cast<float>(i % 4 == 1 ? 0.5 * h.t : 0.0);
    rays.push_back(r);
  }
  const std::vector<Ray> mix = raycast::testing::LandscapeRays(b, per_kind, seed + 3);
  rays.insert(rays.end(), mix.begin(), mix.end());
  return rays;
}

absl::StatusOr<std::unique_ptr<CacheTwin>> CacheTwin::Load(const std::string& cache_dir) {
  const std::string manifest_path = cache_dir + "/manifest.json";
  MORTAR_ASSIGN_OR_RETURN(std::string text, ReadWholeFile(manifest_path));
  MORTAR_ASSIGN_OR_RETURN(partition::Manifest manifest,
                          partition::ParseManifest(text, manifest_path));
  std::unique_ptr<CacheTwin> twin(new CacheTwin());
  MORTAR_ASSIGN_OR_RETURN(twin->device_, raycast::EmbreeDevice::Create());
  std::vector<raycast::Box> boxes;
  std::vector<partition::SceneChunk> chunks;
  for (const partition::ChunkInfo& info : manifest.chunks) {
    const std::string path =
        cache_dir + "/" + partition::ChunkFileName(info.header, manifest.header_bits);
    MORTAR_ASSIGN_OR_RETURN(partition::SceneChunk chunk, partition::ReadChunkFile(path));
    chunks.push_back(std::move(chunk));
    boxes.push_back(info.aabb);
  }
  // mortard's default mode, with the halos one process computes for every chunk (the server
  // exchanges the same ones between its ranks).
  raycast::ChunkSceneOptions options;
  options.robust = true;
  options.seam_test = true;
  const std::vector<std::vector<raycast::HaloFacet>> halos = raycast::BuildHalos(chunks);
  std::vector<const raycast::ChunkScene*> scenes;
  for (size_t c = 0; c < chunks.size(); ++c) {
    MORTAR_ASSIGN_OR_RETURN(std::unique_ptr<raycast::ChunkScene> scene,
                            raycast::ChunkScene::Create(twin->device_, chunks[c], options,
                                                        halos[c]));
    scenes.push_back(scene.get());
    twin->scenes_.push_back(std::move(scene));
  }
  twin->router_ = std::make_unique<raycast::ChunkRouter>(std::move(boxes));
  twin->tracer_ = std::make_unique<raycast::LocalTracer>(*twin->router_, std::move(scenes));
  return twin;
}

absl::Status CacheTwin::Intersect(const std::vector<Ray>& rays,
                                  std::vector<Hit>& hits) {
  hits.assign(rays.size(), Hit{});
  return tracer_->IntersectWholeRays(rays, hits);
}

absl::Status CacheTwin::Occluded(const std::vector<Ray>& rays,
                                 std::vector<uint8_t>& occluded) {
  occluded.assign(rays.size(), 0);
  return tracer_->OccludedWholeRays(rays, occluded);
}

int64_t FirstDifference(const std::vector<Hit>& a, const std::vector<Hit>& b) {
  if (a.size() != b.size()) return 0;
  for (size_t i = 0; i < a.size(); ++i) {
    const Hit& x = a[i];
    const Hit& y = b[i];
    if (x.hit != y.hit) return static_cast<int64_t>(i);
    if (!x.hit) {
      if (x.facet != kNoFacet || !std::isinf(x.t)) return static_cast<int64_t>(i);
      continue;
    }
    if (std::memcmp(&x.t, &y.t, sizeof(double)) != 0 || x.facet != y.facet ||
        std::memcmp(&x.u, &y.u, sizeof(float)) != 0 ||
        std::memcmp(&x.v, &y.v, sizeof(float)) != 0 ||
        std::memcmp(x.normal, y.normal, sizeof(x.normal)) != 0) {
      return static_cast<int64_t>(i);
    }
  }
  return -1;
}

std::string DescribeHit(const Hit& h) {
  if (!h.hit) return "miss";
  return absl::StrCat("hit t=", absl::StrFormat("%.17g", h.t), " facet=", h.facet,
                      " u=", h.u, " v=", h.v, " n=(", h.normal[0], ",", h.normal[1], ",",
                      h.normal[2], ")");
}

}  // namespace mortar::testing
