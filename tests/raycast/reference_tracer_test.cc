#include "raycast/reference_tracer.h"

#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <random>

#include "mesh/mesh_reader.h"
#include "mesh/mesh_writer.h"
#include "tests/common/test_support.h"
#include "tests/raycast/raycast_test_util.h"

namespace mortar::raycast {
namespace {

using testing::GridMesh;
using testing::MakeRay;

ReferenceTracer Build(const mesh::MeshData& mesh) {
  auto tracer = ReferenceTracer::Build(mesh);
  EXPECT_TRUE(tracer.ok()) << tracer.status();
  return *std::move(tracer);
}

// One triangle (0,0,0) (2,0,0) (0,2,0): normal +z.
mesh::MeshData OneTriangle(double z = 0) { return {{0, 0, z, 2, 0, z, 0, 2, z}, {0, 1, 2}}; }

TEST(ReferenceTracer, HitGivesTBarycentricsAndNormal) {
  const ReferenceTracer tracer = Build(OneTriangle(1));
  const Hit h = tracer.Intersect(MakeRay(0.5, 0.25, 5, 0, 0, -2));
  ASSERT_TRUE(h.hit);
  EXPECT_DOUBLE_EQ(h.t, 2);  // in units of the length-2 direction
  EXPECT_EQ(h.facet, 0u);
  EXPECT_FLOAT_EQ(h.u, 0.25f);   // weight of vertex 1 = x / 2
  EXPECT_FLOAT_EQ(h.v, 0.125f);  // weight of vertex 2 = y / 2
  EXPECT_FLOAT_EQ(h.normal[2], 1);
  EXPECT_EQ(h.normal[0], 0);
}

TEST(ReferenceTracer, MissBesideAndBeyondTfar) {
  const ReferenceTracer tracer = Build(OneTriangle());
  EXPECT_FALSE(tracer.Intersect(MakeRay(1.5, 1.5, 1, 0, 0, -1)).hit);  // beyond the hypotenuse
  Ray short_ray = MakeRay(0.5, 0.5, 1, 0, 0, -1);
  short_ray.tfar = 0.999f;
  EXPECT_FALSE(tracer.Intersect(short_ray).hit);
  short_ray.tfar = 1;  // inclusive
  EXPECT_TRUE(tracer.Intersect(short_ray).hit);
  Ray late = MakeRay(0.5, 0.5, 1, 0, 0, -1);
  late.tnear = 1.001f;
  EXPECT_FALSE(tracer.Intersect(late).hit);
  const Hit miss = tracer.Intersect(MakeRay(0.5, 0.5, 1, 0, 0, 1));  // pointing away
  EXPECT_FALSE(miss.hit);
  EXPECT_EQ(miss.facet, kNoFacet);
  EXPECT_EQ(miss.t, kInfinity);
}

TEST(ReferenceTracer, BackfacesAreHit) {
  const ReferenceTracer tracer = Build(OneTriangle());
  const Hit h = tracer.Intersect(MakeRay(0.5, 0.5, -3, 0, 0, 1));
  ASSERT_TRUE(h.hit);
  EXPECT_DOUBLE_EQ(h.t, 3);
  EXPECT_FLOAT_EQ(h.normal[2], 1);  // the facet's normal as stored, not flipped to the ray
}

TEST(ReferenceTracer, ClosestOfStackedFacetsAndAnyHit) {
  mesh::MeshData mesh;
  for (int k = 0; k < 5; ++k) {
    const double z = 10 - 2 * k;  // facet k at z = 10 - 2k: facet 0 is the top
    mesh.xyz.insert(mesh.xyz.end(), {0, 0, z, 2, 0, z, 0, 2, z});
    mesh.facets.insert(mesh.facets.end(),
                       {uint64_t(3 * k), uint64_t(3 * k + 1), uint64_t(3 * k + 2)});
  }
  const ReferenceTracer tracer = Build(mesh);
  EXPECT_EQ(tracer.Intersect(MakeRay(0.5, 0.5, 20, 0, 0, -1)).facet, 0u);
  EXPECT_EQ(tracer.Intersect(MakeRay(0.5, 0.5, -20, 0, 0, 1)).facet, 4u);
  EXPECT_EQ(tracer.Intersect(MakeRay(0.5, 0.5, 5, 0, 0, -1)).facet, 3u);  // z = 4
  Ray window = MakeRay(0.5, 0.5, 20, 0, 0, -1);
  EXPECT_EQ(tracer.Intersect(window, 11.5, 13).facet, 1u);  // z = 8 at t = 12
  EXPECT_TRUE(tracer.Occluded(MakeRay(0.5, 0.5, 20, 0, 0, -1)));
  EXPECT_FALSE(tracer.Occluded(MakeRay(0.5, 0.5, 20, 0, 0, 1)));
  EXPECT_FALSE(tracer.Occluded(window, 0, 9.5));
}

TEST(ReferenceTracer, DegenerateFacetsAreNeverHit) {
  // A collinear facet and a facet with a repeated vertex, both lying where the rays go.
  const mesh::MeshData mesh = {{0, 0, 0, 1, 1, 0, 2, 2, 0, 0, 2, 0}, {0, 1, 2, 0, 3, 3}};
  const ReferenceTracer tracer = Build(mesh);
  EXPECT_EQ(tracer.degenerate_count(), 2u);
  EXPECT_EQ(tracer.facet_count(), 0u);
  EXPECT_FALSE(tracer.Intersect(MakeRay(1, 1, 1, 0, 0, -1)).hit);
  EXPECT_FALSE(tracer.Intersect(MakeRay(0, 1, 1, 0, 0, -1)).hit);
  EXPECT_FALSE(tracer.Intersect(MakeRay(-1, -1, 0, 1, 1, 0)).hit);  // along the line itself
}

// Rays aimed exactly at every shared edge midpoint and every vertex of a grid must hit: the
// watertight test leaves no crack between neighbours. Checked at the origin and at UTM.
void ExpectNoLeaks(const std::array<double, 3>& origin, float slant) {
  const int n = 24;
  const double cell = 0.75;  // exactly representable, so midpoints are exact
  const mesh::MeshData mesh =
      GridMesh(n, n, cell, origin, [](int i, int j) { return 0.25 * ((i * 7 + j * 3) % 5); });
  const ReferenceTracer tracer = Build(mesh);
  int rays = 0, misses = 0;
  auto aim = [&](double x, double y, double z) {
    // From 10 m above along a slanted direction, so the ray crosses edges of many kinds.
    const float d[3] = {slant, 0.5f * slant, -1};
    const double back = 10;
    Ray r = MakeRay(x - back * d[0], y - back * d[1], z - back * d[2], d[0], d[1], d[2]);
    ++rays;
    if (!tracer.Intersect(r).hit) ++misses;
  };
  auto height = [&](int i, int j) { return mesh.xyz[3 * (j * (n + 1) + i) + 2]; };
  for (int j = 1; j < n; ++j) {
    for (int i = 1; i < n; ++i) {
      const double x = origin[0] + i * cell, y = origin[1] + j * cell;
      aim(x, y, height(i, j));  // a vertex shared by six facets
      // Midpoints of the horizontal, vertical and diagonal edges.
      aim(x + 0.5 * cell, y, 0.5 * (height(i, j) + height(i + 1, j)));
      aim(x, y + 0.5 * cell, 0.5 * (height(i, j) + height(i, j + 1)));
      aim(x + 0.5 * cell, y + 0.5 * cell, 0.5 * (height(i, j) + height(i + 1, j + 1)));
    }
  }
  EXPECT_EQ(misses, 0) << "of " << rays << " rays at edges and vertices";
}

TEST(ReferenceTracer, NoLeaksAtSharedEdgesAndVerticesAtTheOrigin) {
  ExpectNoLeaks({0, 0, 0}, 0.0f);
  ExpectNoLeaks({0, 0, 0}, 0.3f);
}

TEST(ReferenceTracer, NoLeaksAtSharedEdgesAndVerticesAtUtm) {
  ExpectNoLeaks({512000.25, 4501000.5, 120.0}, 0.0f);
  ExpectNoLeaks({512000.25, 4501000.5, 120.0}, -0.45f);
}

// Against a brute-force loop over every facet: the BVH may not lose or misorder hits.
TEST(ReferenceTracer, BvhAgreesWithBruteForce) {
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> unit(0, 1);
  mesh::MeshData soup;
  for (int k = 0; k < 3000; ++k) {
    const double c[3] = {100 * unit(rng), 100 * unit(rng), 20 * unit(rng)};
    for (int v = 0; v < 3; ++v) {
      for (int a = 0; a < 3; ++a) soup.xyz.push_back(c[a] + 4 * (unit(rng) - 0.5));
      soup.facets.push_back(3 * k + v);
    }
  }
  const ReferenceTracer tracer = Build(soup);
  std::vector<ReferenceTracer> singles;
  for (int k = 0; k < 3000; ++k) {
    mesh::MeshData one;
    one.xyz.assign(&soup.xyz[9 * k], &soup.xyz[9 * k] + 9);
    one.facets = {0, 1, 2};
    auto t = ReferenceTracer::Build(one.xyz, one.facets, std::vector<uint64_t>{uint64_t(k)});
    ASSERT_TRUE(t.ok());
    singles.push_back(*std::move(t));
  }
  const std::vector<Ray> rays = testing::LandscapeRays({0, 0, 0, 100, 100, 20}, 500, 11);
  for (size_t i = 0; i < rays.size(); ++i) {
    Hit best;
    for (const ReferenceTracer& s : singles) {
      const Hit h = s.Intersect(rays[i]);
      if (h.hit && h.t < best.t) best = h;
    }
    const Hit h = tracer.Intersect(rays[i]);
    ASSERT_EQ(h.hit, best.hit) << i;
    if (h.hit) {
      EXPECT_EQ(h.t, best.t) << i;
      EXPECT_EQ(h.facet, best.facet) << i;
    }
  }
}

TEST(ReferenceTracer, BuildsFromAMeshFileAndRejectsBadInput) {
  mortar::testing::TempDir dir;
  const mesh::MeshData mesh = GridMesh(8, 8, 1, {0, 0, 0}, [](int, int) { return 0.0; });
  ASSERT_TRUE(mesh::WriteMesh(dir.File("g.mesh"), mesh, false).ok());
  auto file = mesh::MeshFile::Open(dir.File("g.mesh"));
  ASSERT_TRUE(file.ok());
  auto tracer = ReferenceTracer::Build(*file);
  ASSERT_TRUE(tracer.ok()) << tracer.status();
  EXPECT_EQ(tracer->facet_count(), 128u);
  const Hit h = tracer->Intersect(MakeRay(3.25, 5.75, 1, 0, 0, -1));
  ASSERT_TRUE(h.hit);
  EXPECT_EQ(h.facet, 2u * (5 * 8 + 3) + 1);  // cell (3, 5), upper-left triangle

  const std::vector<double> xyz = {0, 0, 0, 1, 0, 0, 0, 1, 0};
  const std::vector<uint64_t> bad = {0, 1, 3};
  const auto st = ReferenceTracer::Build(xyz, bad);
  EXPECT_EQ(st.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(st.status().message().find("facet 0 vertex 2 = 3"), absl::string_view::npos)
      << st.status();
  std::vector<Ray> rays(2, MakeRay(0, 0, 1, 0, 0, -1));
  rays[1].tnear = -1;
  std::vector<Hit> hits(2);
  EXPECT_NE(tracer->Intersect(rays, hits).message().find("ray 1"), absl::string_view::npos);
}

// The yardstick must be quick enough to run on every test ray: a scaled-down copy of the
// 100k rays × 1M facets budget (see raycast_bench for the full figure).
TEST(ReferenceTracer, IsFastEnoughForTests) {
  const int n = 200;  // 80k facets
  const mesh::MeshData mesh = GridMesh(
      n, n, 1, {0, 0, 0}, [](int i, int j) { return 3 * std::sin(0.1 * i) * std::cos(0.13 * j); });
  const ReferenceTracer tracer = Build(mesh);
  const std::vector<Ray> rays = testing::LandscapeRays(testing::MeshBounds(mesh), 20000, 5);
  const auto start = std::chrono::steady_clock::now();
  size_t hits = 0;
  for (const Ray& r : rays) hits += tracer.Intersect(r).hit;
  const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  EXPECT_GT(hits, rays.size() / 2);
  EXPECT_LT(s, 5.0) << rays.size() / s << " rays/s";
}

}  // namespace
}  // namespace mortar::raycast
