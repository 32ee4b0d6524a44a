#include "tests/raycast/raycast_test_util.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>

#include "absl/strings/str_format.h"
#include "mesh/mesh_reader.h"
#include "tests/common/test_support.h"

namespace mortar::raycast::testing {

mesh::MeshData GridMesh(int nx, int ny, double cell, const std::array<double, 3>& origin,
                             const std::function<double(int, int)>& height) {
  mesh::MeshData mesh;
  for (int j = 0; j <= ny; ++j) {
    for (int i = 0; i <= nx; ++i) {
      mesh.xyz.push_back(origin[0] + i * cell);
      mesh.xyz.push_back(origin[1] + j * cell);
      mesh.xyz.push_back(origin[2] + height(i, j));
    }
  }
  auto id = [nx](int i, int j) { return static_cast<uint64_t>(j) * (nx + 1) + i; };
  for (int j = 0; j < ny; ++j) {
    for (int i = 0; i < nx; ++i) {
      mesh.facets.insert(mesh.facets.end(), {id(i, j), id(i + 1, j), id(i + 1, j + 1)});
      mesh.facets.insert(mesh.facets.end(), {id(i, j), id(i + 1, j + 1), id(i, j + 1)});
    }
  }
  return mesh;
}

mesh::MeshData LandscapeMesh(const mesh::LandscapeOptions& options,
                                  const std::string& dir) {
  const std::string path = dir + "/landscape.mesh";
  const absl::Status st = mesh::GenerateLandscape(options, path, true);
  EXPECT_TRUE(st.ok()) << st;
  auto file = mesh::MeshFile::Open(path);
  EXPECT_TRUE(file.ok()) << file.status();
  mesh::MeshData mesh;
  if (!file.ok()) return mesh;
  mesh.xyz.resize(3 * file->header().vertex_count);
  mesh.facets.resize(3 * file->header().facet_count);
  EXPECT_TRUE(file->ReadVertices(0, file->header().vertex_count, mesh.xyz.data()).ok());
  EXPECT_TRUE(file->ReadFacets(0, file->header().facet_count, mesh.facets.data()).ok());
  if (file->has_materials()) {
    mesh.materials.resize(file->header().facet_count);
    EXPECT_TRUE(file->ReadMaterials(0, mesh.materials.size(), mesh.materials.data()).ok());
    mesh.material_names = file->material_names();
  }
  return mesh;
}

partition::SceneChunk MakeChunk(const mesh::MeshData& mesh, std::vector<uint64_t> facets,
                                uint64_t header, int header_bits) {
  std::sort(facets.begin(), facets.end());
  std::vector<uint64_t> used;
  for (uint64_t f : facets) used.insert(used.end(), &mesh.facets[3 * f], &mesh.facets[3 * f + 3]);
  std::sort(used.begin(), used.end());
  used.erase(std::unique(used.begin(), used.end()), used.end());
  partition::SceneChunk chunk;
  chunk.header = header;
  chunk.header_bits = header_bits;
  for (uint64_t v : used) chunk.xyz.insert(chunk.xyz.end(), &mesh.xyz[3 * v], &mesh.xyz[3 * v + 3]);
  for (uint64_t f : facets) {
    for (int k = 0; k < 3; ++k) {
      const auto it = std::lower_bound(used.begin(), used.end(), mesh.facets[3 * f + k]);
      chunk.facets.push_back(static_cast<uint32_t>(it - used.begin()));
    }
    chunk.global_ids.push_back(f);
    if (!mesh.materials.empty()) chunk.materials.push_back(mesh.materials[f]);
  }
  partition::ComputeAabb(chunk);
  return chunk;
}

partition::SceneChunk WholeChunk(const mesh::MeshData& mesh) {
  std::vector<uint64_t> all(mesh.facet_count());
  for (uint64_t i = 0; i < all.size(); ++i) all[i] = i;
  return MakeChunk(mesh, std::move(all));
}

std::array<double, 6> MeshBounds(const mesh::MeshData& mesh) {
  std::array<double, 6> b = {kInfinity, kInfinity, kInfinity, -kInfinity, -kInfinity, -kInfinity};
  for (size_t i = 0; i < mesh.xyz.size(); ++i) {
    b[i % 3] = std::min(b[i % 3], mesh.xyz[i]);
    b[3 + i % 3] = std::max(b[3 + i % 3], mesh.xyz[i]);
  }
  return b;
}

std::vector<Ray> LandscapeRays(const std::array<double, 6>& b, size_t count, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  const double sx = b[3] - b[0], sy = b[4] - b[1], sz = std::max(b[5] - b[2], 1.0);
  auto target = [&](double* p) {
    p[0] = b[0] + sx * unit(rng);
    p[1] = b[1] + sy * unit(rng);
    p[2] = b[2] + sz * unit(rng);
  };
  std::vector<Ray> rays(count);
  for (size_t i = 0; i < count; ++i) {
    Ray& r = rays[i];
    double to[3];
    target(to);
    switch (i % 5) {
      case 0:  // steep, from just above the top
      case 1:  // slanted, from above
        r.origin[0] = to[0] + (i % 5 == 0 ? 0.05 : 0.7) * sx * (unit(rng) - 0.5);
        r.origin[1] = to[1] + (i % 5 == 0 ? 0.05 : 0.7) * sy * (unit(rng) - 0.5);
        r.origin[2] = b[5] + sz * (0.1 + unit(rng));
        break;
      case 2:  // grazing, from outside a side
        r.origin[0] = b[0] - 0.2 * sx;
        r.origin[1] = b[1] + sy * unit(rng);
        r.origin[2] = b[2] + sz * (0.3 + 0.7 * unit(rng));
        break;
      case 3:  // upwards from below (backfaces)
        r.origin[0] = to[0] + 0.2 * sx * (unit(rng) - 0.5);
        r.origin[1] = to[1] + 0.2 * sy * (unit(rng) - 0.5);
        r.origin[2] = b[2] - sz * (0.1 + unit(rng));
        break;
      default:  // a far camera, 20 extents away
        r.origin[0] = b[0] - 20 * sx;
        r.origin[1] = b[1] - 20 * sy;
        r.origin[2] = b[5] + 10 * sz;
        break;
    }
    // Unnormalised: t is in units of this vector, whose length varies over 1e-2 .. 1e2.
    const double len = std::pow(10.0, 4 * unit(rng) - 2);
    double d[3] = {to[0] - r.origin[0], to[1] - r.origin[1], to[2] - r.origin[2]};
    const double norm = std::sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
    for (int a = 0; a < 3; ++a) r.dir[a] = static_cast<float>(d[a] / norm * len);
  }
  return rays;
}

Agreement Compare(const std::vector<Ray>& rays, const std::vector<Hit>& hits,
                  const std::vector<Hit>& reference, double tie_tolerance) {
  Agreement a;
  a.rays = rays.size();
  std::vector<double> errors;
  for (size_t i = 0; i < rays.size(); ++i) {
    if (hits[i].hit != reference[i].hit) {
      ++a.hit_mismatch;
      continue;
    }
    if (!hits[i].hit) continue;
    ++a.both_hit;
    const double d[3] = {rays[i].dir[0], rays[i].dir[1], rays[i].dir[2]};
    const double len = std::sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
    const double err = std::abs(hits[i].t - reference[i].t) * len;
    errors.push_back(err);
    if (hits[i].facet != reference[i].facet) {
      ++a.facet_mismatch;
      if (err > tie_tolerance) ++a.facet_mismatch_far;
    }
  }
  if (!errors.empty()) {
    std::sort(errors.begin(), errors.end());
    auto at = [&](double q) {
      return errors[std::min(errors.size() - 1, static_cast<size_t>(q * errors.size()))];
    };
    a.p50 = at(0.5);
    a.p99 = at(0.99);
    a.max = errors.back();
  }
  return a;
}

std::string Describe(const Agreement& a) {
  return absl::StrFormat(
      "%d rays, %d both hit, %d hit/miss mismatches, %d facet mismatches (%d beyond the tie "
      "tolerance), hit-point error p50 %.3g p99 %.3g max %.3g",
      a.rays, a.both_hit, a.hit_mismatch, a.facet_mismatch, a.facet_mismatch_far, a.p50, a.p99,
      a.max);
}

std::vector<Hit> ReferenceHits(const ReferenceTracer& tracer, const std::vector<Ray>& rays) {
  std::vector<Hit> hits(rays.size());
  const absl::Status st = tracer.Intersect(rays, hits);
  EXPECT_TRUE(st.ok()) << st;
  return hits;
}

Ray MakeRay(double ox, double oy, double oz, float dx, float dy, float dz) {
  Ray r;
  r.origin[0] = ox;
  r.origin[1] = oy;
  r.origin[2] = oz;
  r.dir[0] = dx;
  r.dir[1] = dy;
  r.dir[2] = dz;
  return r;
}

std::shared_ptr<EmbreeDevice> SharedDevice() {
  static std::shared_ptr<EmbreeDevice> device = [] {
    auto d = EmbreeDevice::Create();
    EXPECT_TRUE(d.ok()) << d.status();
    return *d;
  }();
  return device;
}

std::unique_ptr<ChunkScene> Scene(const partition::SceneChunk& chunk,
                                  const ChunkSceneOptions& options, std::vector<HaloFacet> halo) {
  auto scene = ChunkScene::Create(SharedDevice(), chunk, options, std::move(halo));
  EXPECT_TRUE(scene.ok()) << scene.status();
  return scene.ok() ? *std::move(scene) : nullptr;
}

std::vector<Hit> Trace(const ChunkScene& scene, const std::vector<Ray>& rays) {
  std::vector<Hit> hits(rays.size());
  scene.Intersect(rays.data(), rays.size(), hits.data());
  return hits;
}

partition::SceneChunk Square(const std::array<double, 3>& at) {
  mesh::MeshData mesh;
  for (int j = 0; j < 2; ++j) {
    for (int i = 0; i < 2; ++i) mesh.xyz.insert(mesh.xyz.end(), {at[0] + i, at[1] + j, at[2]});
  }
  mesh.facets.assign(3 * 20, 0);
  const uint64_t lower[3] = {0, 1, 3}, upper[3] = {0, 3, 2};
  std::copy(lower, lower + 3, &mesh.facets[3 * 5]);
  std::copy(upper, upper + 3, &mesh.facets[3 * 17]);
  return MakeChunk(mesh, {5, 17}, 0x2a, 8);
}

const LandscapeCase& Landscape(bool utm) {
  // Never destroyed: SceneChunk's BigVectors return their blocks to partition's process-wide
  // pool, itself a function-local static that may already be gone at exit.
  static LandscapeCase* cases = new LandscapeCase[2];
  static bool made[2] = {false, false};
  LandscapeCase& c = cases[utm];
  if (!made[utm]) {
    mortar::testing::TempDir dir;
    mesh::LandscapeOptions o;
    o.grid = 96;
    o.vegetation = 0.6;
    o.seed = 3;
    if (utm) o.origin = kUtm;
    c.mesh = LandscapeMesh(o, dir.path());
    c.chunk = WholeChunk(c.mesh);
    c.rays = LandscapeRays(c.chunk.aabb, 20000, utm ? 77 : 78);
    auto ref = ReferenceTracer::Build(c.chunk);
    EXPECT_TRUE(ref.ok()) << ref.status();
    c.reference = ReferenceHits(*ref, c.rays);
    made[utm] = true;
  }
  return c;
}

}  // namespace mortar::raycast::testing
