// IntersectAll: the crossing rule (crossings.h), each surface once on rays through shared edges,
// vertices and chunk seams, against the f64 reference's own crossings, at simulated rank counts.
#include "raycast/crossings.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <iostream>
#include <map>
#include <random>
#include <utility>
#include <vector>

#include "raycast/local_tracer.h"
#include "tests/raycast/chunked_test_util.h"
#include "tests/raycast/raycast_test_util.h"

namespace mortar::raycast {
namespace {

Crossing At(double t, uint64_t facet, bool edge, float tol = 1e-6f) {
  Crossing c;
  c.hit.t = t;
  c.hit.facet = facet;
  c.hit.hit = true;
  c.edge = edge ? 1 : 0;
  c.tol = tol;
  return c;
}

std::vector<uint64_t> Facets(const std::vector<Crossing>& list, uint32_t count) {
  std::vector<uint64_t> out;
  for (uint32_t k = 0; k < count; ++k) out.push_back(list[k].hit.facet);
  return out;
}

TEST(Crossings, KeepTheNearestDistinctCrossingsInOrder) {
  std::vector<Crossing> list(3);
  uint32_t n = 0;
  EXPECT_TRUE(AddCrossing(list.data(), n, 3, At(5, 50, false)));
  EXPECT_TRUE(AddCrossing(list.data(), n, 3, At(2, 20, false)));
  EXPECT_TRUE(AddCrossing(list.data(), n, 3, At(9, 90, false)));
  EXPECT_EQ(Facets(list, n), (std::vector<uint64_t>{20, 50, 90}));
  EXPECT_EQ(CrossingLimit(list.data(), n, 3, kInfinity), 9);
  // Full: a farther one falls off itself, a nearer one pushes the last off.
  EXPECT_FALSE(AddCrossing(list.data(), n, 3, At(10, 100, false)));
  EXPECT_TRUE(AddCrossing(list.data(), n, 3, At(1, 10, false)));
  EXPECT_EQ(Facets(list, n), (std::vector<uint64_t>{10, 20, 50}));
  // Equal t: the tie rule's smaller facet first.
  EXPECT_TRUE(AddCrossing(list.data(), n, 3, At(2, 15, false)));
  EXPECT_EQ(Facets(list, n), (std::vector<uint64_t>{10, 15, 20}));
}

TEST(Crossings, OneFacetAndOneEdgeCrossingAreReportedOnce) {
  std::vector<Crossing> list(4);
  uint32_t n = 0;
  AddCrossing(list.data(), n, 4, At(3, 30, false));
  // The same facet again (its halo copy in another chunk, a hair farther): kept once.
  AddCrossing(list.data(), n, 4, At(3 + 1e-7, 30, false));
  EXPECT_EQ(n, 1u);
  // Two facets at a shared edge within the tolerance: one crossing, the tie rule's pick.
  AddCrossing(list.data(), n, 4, At(5 + 1e-7, 51, true));
  AddCrossing(list.data(), n, 4, At(5, 52, true));
  EXPECT_EQ(Facets(list, n), (std::vector<uint64_t>{30, 52}));
  // Equal t on the edge: the smaller facet id.
  AddCrossing(list.data(), n, 4, At(5, 49, true));
  EXPECT_EQ(Facets(list, n), (std::vector<uint64_t>{30, 49}));
  // Within the tolerance but inside its facet: another surface, kept.
  AddCrossing(list.data(), n, 4, At(5, 70, false));
  EXPECT_EQ(Facets(list, n), (std::vector<uint64_t>{30, 49, 70}));
  // On an edge but beyond the tolerance: another crossing.
  AddCrossing(list.data(), n, 4, At(5.001, 80, true));
  EXPECT_EQ(Facets(list, n), (std::vector<uint64_t>{30, 49, 70, 80}));
}

TEST(Crossings, AHitBetweenTwoEntriesJoinsThemIntoOne) {
  std::vector<Crossing> list(4);
  uint32_t n = 0;
  AddCrossing(list.data(), n, 4, At(1.0, 10, true, 0.6f));
  AddCrossing(list.data(), n, 4, At(2.0, 20, true, 0.6f));
  EXPECT_EQ(n, 2u);
  AddCrossing(list.data(), n, 4, At(1.5, 15, true, 0.6f));
  EXPECT_EQ(Facets(list, n), (std::vector<uint64_t>{10}));
}

// Three stacked horizontal grids (z = 0, 1, 2) of 1 m cells at UTM, as one mesh.
mesh::MeshData Stack(int layers) {
  mesh::MeshData all;
  for (int l = 0; l < layers; ++l) {
    const mesh::MeshData g =
        testing::GridMesh(8, 8, 1.0, {testing::kUtm[0], testing::kUtm[1], testing::kUtm[2] + l},
                          [](int, int) { return 0.0; });
    const uint64_t base = all.xyz.size() / 3;
    all.xyz.insert(all.xyz.end(), g.xyz.begin(), g.xyz.end());
    for (uint64_t v : g.facets) all.facets.push_back(v + base);
  }
  return all;
}

// Every crossing of one ray through a scene, as IntersectCrossings gives it.
std::vector<Crossing> SceneCrossings(const ChunkScene& scene, const Ray& ray, uint32_t capacity) {
  std::vector<Crossing> list(capacity);
  uint32_t n = 0;
  scene.IntersectCrossings(ray, nullptr, capacity, list.data(), n);
  list.resize(n);
  return list;
}

std::vector<Crossing> ReferenceCrossings(const ReferenceTracer& ref, const Ray& ray,
                                         uint32_t capacity, float tol = 0) {
  std::vector<Crossing> list(capacity);
  list.resize(ref.IntersectAll(ray, ray.tnear, ray.tfar, capacity, list.data(), tol));
  return list;
}

// Vertical rays down through the stack at cell centres, cell edges (axis and diagonal) and
// vertices: every layer is crossed exactly once, nearest first.
TEST(Crossings, RaysThroughSharedEdgesAndVerticesCrossEachLayerOnce) {
  const mesh::MeshData stack = Stack(3);
  const auto reference = ReferenceTracer::Build(stack);
  ASSERT_TRUE(reference.ok());
  ChunkSceneOptions robust;
  robust.robust = true;
  for (const ChunkSceneOptions& options : {ChunkSceneOptions{}, robust}) {
    const auto scene = testing::Scene(testing::WholeChunk(stack), options);
    ASSERT_NE(scene, nullptr);
    size_t rays = 0, exact = 0;
    for (int i = 1; i < 8; ++i) {
      for (int j = 1; j < 8; ++j) {
        // Vertex, edge along x, edge along y, a cell's diagonal, a cell's inside.
        const double offsets[5][2] = {{0, 0}, {0.5, 0}, {0, 0.5}, {0.5, 0.5}, {0.3, 0.6}};
        for (const auto& o : offsets) {
          Ray ray;
          ray.origin[0] = testing::kUtm[0] + i + o[0];
          ray.origin[1] = testing::kUtm[1] + j + o[1];
          ray.origin[2] = testing::kUtm[2] + 10;
          ray.dir[2] = -1;
          const std::vector<Crossing> got = SceneCrossings(*scene, ray, 8);
          const std::vector<Crossing> want = ReferenceCrossings(*reference, ray, 8);
          ++rays;
          ASSERT_EQ(want.size(), 3u) << "reference at " << i << "," << j;
          ASSERT_EQ(got.size(), 3u) << "ray at cell " << i << "," << j << " + (" << o[0] << ", "
                                    << o[1] << "), robust " << options.robust;
          for (int k = 0; k < 3; ++k) {
            EXPECT_NEAR(got[k].hit.t, 10.0 - (2 - k), 1e-5);
            EXPECT_NEAR(want[k].hit.t, 10.0 - (2 - k), 1e-9);
          }
          exact += got[0].hit.facet == want[0].hit.facet;
        }
      }
    }
    std::cout << "robust " << options.robust << ": " << rays << " rays, first facet as the "
              << "reference's " << exact << "\n";
  }
}

TEST(Crossings, CapacityWindowAndTheMoreFlag) {
  const mesh::MeshData stack = Stack(3);
  const auto scene = testing::Scene(testing::WholeChunk(stack));
  ASSERT_NE(scene, nullptr);
  Ray ray;
  ray.origin[0] = testing::kUtm[0] + 3.3;
  ray.origin[1] = testing::kUtm[1] + 4.6;
  ray.origin[2] = testing::kUtm[2] + 10;
  ray.dir[2] = -2;  // t in units of the direction: layers at t = 4, 4.5, 5
  std::vector<Crossing> got = SceneCrossings(*scene, ray, 2);
  ASSERT_EQ(got.size(), 2u);
  EXPECT_NEAR(got[0].hit.t, 4.0, 1e-6);
  EXPECT_NEAR(got[1].hit.t, 4.5, 1e-6);
  ray.tnear = 4.2;
  ray.tfar = 4.9;
  got = SceneCrossings(*scene, ray, 4);
  ASSERT_EQ(got.size(), 1u);
  EXPECT_NEAR(got[0].hit.t, 4.5, 1e-6);
}

// The chunked landscape at several cuts, traced as 1–3 simulated ranks with the seam test:
// the crossings of each ray agree with the reference's and do not depend on the rank count.
class CrossingsLandscape : public ::testing::TestWithParam<testing::Cut> {};

TEST_P(CrossingsLandscape, AgreeWithTheReferenceAtEveryRankCount) {
  const testing::LandscapeCase& c = testing::Landscape(GetParam().utm);
  ChunkSceneOptions options;
  options.robust = true;
  options.seam_test = true;
  const auto runs = GetParam().chunks > 0 ? testing::MortonRuns(c.mesh, GetParam().chunks)
                                          : testing::GridRuns(c.mesh, 8, 8);
  const auto chunked = testing::BuildChunked(c.mesh, runs, options);
  const auto reference = ReferenceTracer::Build(c.mesh);
  ASSERT_TRUE(reference.ok());
  constexpr uint32_t kCapacity = 9;  // 8 hits and the flag
  // Half the landscape's mixed rays, half aimed exactly at interior edges' midpoints and at
  // interior vertices (through the canopy from a point above, so that many cross several
  // surfaces). On an open rim (a leaf's outline) hit or miss is a convention of each tracer's
  // arithmetic, so rim edges and rim vertices are not aimed at.
  std::vector<Ray> rays(c.rays.begin(), c.rays.begin() + 2000);
  std::map<std::pair<uint64_t, uint64_t>, int> edge_facets;
  const uint64_t facets = c.mesh.facets.size() / 3;
  auto edge = [&](uint64_t f, int k) {
    const uint64_t a = c.mesh.facets[3 * f + k], b = c.mesh.facets[3 * f + (k + 1) % 3];
    return std::make_pair(std::min(a, b), std::max(a, b));
  };
  for (uint64_t f = 0; f < facets; ++f) {
    for (int k = 0; k < 3; ++k) ++edge_facets[edge(f, k)];
  }
  std::vector<uint8_t> rim_vertex(c.mesh.xyz.size() / 3, 0);
  for (const auto& [e, n] : edge_facets) {
    if (n != 2) rim_vertex[e.first] = rim_vertex[e.second] = 1;
  }
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> slant(-0.5, 0.5);
  while (rays.size() < 4000) {
    const uint64_t f = rng() % facets;
    const int k = static_cast<int>(rng() % 3);
    const uint64_t a = c.mesh.facets[3 * f + k], b = c.mesh.facets[3 * f + (k + 1) % 3];
    const bool at_vertex = rays.size() % 2;
    if (at_vertex ? rim_vertex[a] != 0 : edge_facets[edge(f, k)] != 2) continue;
    double at[3];
    for (int x = 0; x < 3; ++x) {
      const double p = c.mesh.xyz[3 * a + x], q = c.mesh.xyz[3 * b + x];
      at[x] = at_vertex ? p : 0.5 * (p + q);
    }
    Ray r;
    r.dir[0] = slant(rng);
    r.dir[1] = slant(rng);
    r.dir[2] = -1;
    for (int x = 0; x < 3; ++x) r.origin[x] = at[x] - 30 * r.dir[x];
    rays.push_back(r);
  }
  const size_t nrays = rays.size();
  std::vector<std::vector<Crossing>> first;
  for (int ranks = 1; ranks <= 3; ++ranks) {
    std::vector<int> owner(chunked->chunks.size());
    for (size_t k = 0; k < owner.size(); ++k) owner[k] = static_cast<int>(k * ranks / owner.size());
    const testing::RankSimulation sim = testing::SimulateRanks(*chunked, owner, ranks);
    std::vector<std::vector<Crossing>> got;
    uint64_t visits = 0;
    const absl::Status run = sim.RunCrossings(rays, kCapacity, got, &visits);
    ASSERT_TRUE(run.ok()) << run;
    if (ranks == 1) {
      first = got;
      double reach = 0;
      for (const auto& scene : chunked->scenes) {
        if (scene != nullptr) reach = std::max(reach, scene->frame_reach());
      }
      size_t count_mismatch = 0, far = 0, total = 0, multi = 0;
      for (size_t i = 0; i < nrays; ++i) {
        // The reference with the f32 scenes' tolerance, so that it merges what they cannot
        // tell apart (leaves whose edges meet within a few µm) as they do.
        const std::vector<Crossing> want = ReferenceCrossings(
            *reference, rays[i], kCapacity, CrossingTolerance(reach, rays[i].dir));
        total += want.size();
        multi += want.size() > 1;
        if (want.size() != got[i].size()) {
          if (count_mismatch++ < 6) {
            std::cout.precision(17);
            std::cout << "ray " << i << ":\n";
            for (const Crossing& w : want)
              std::cout << "  ref t " << w.hit.t << " f " << w.hit.facet << " edge " << w.edge
                        << " u " << w.hit.u << " v " << w.hit.v << "\n";
            for (const Crossing& w : got[i])
              std::cout << "  got t " << w.hit.t << " f " << w.hit.facet << " edge " << w.edge
                        << " u " << w.hit.u << " v " << w.hit.v << " tol " << w.tol << "\n";
          }
          continue;
        }
        for (size_t k = 0; k < want.size(); ++k) {
          const double d =
              std::abs(want[k].hit.t - got[i][k].hit.t) *
              std::sqrt(rays[i].dir[0] * rays[i].dir[0] + rays[i].dir[1] * rays[i].dir[1] +
                        rays[i].dir[2] * rays[i].dir[2]);
          far += d > 1e-3;
        }
      }
      std::cout << chunked->chunks.size() << " chunks: " << total << " reference crossings over "
                << nrays << " rays (" << multi << " with more than one), " << count_mismatch
                << " rays with another count, " << far << " crossings more than 1 mm off; "
                << static_cast<double>(visits) / nrays << " chunk visits per ray\n";
      EXPECT_GT(multi, nrays / 20);
      EXPECT_LE(count_mismatch, nrays / 1000);
      EXPECT_LE(far, total / 1000);
      continue;
    }
    for (size_t i = 0; i < nrays; ++i) {
      ASSERT_EQ(got[i].size(), first[i].size()) << "ray " << i << " at " << ranks << " ranks";
      for (size_t k = 0; k < got[i].size(); ++k) {
        EXPECT_TRUE(testing::SameBits(got[i][k].hit, first[i][k].hit))
            << "ray " << i << " crossing " << k << " at " << ranks << " ranks";
      }
    }
  }
}

INSTANTIATE_TEST_SUITE_P(Cuts, CrossingsLandscape,
                         ::testing::Values(testing::Cut{true, 37}, testing::Cut{false, 0},
                                           testing::Cut{true, 1}),
                         [](const ::testing::TestParamInfo<testing::Cut>& param_info) {
                           return testing::CutName(param_info.param);
                         });

}  // namespace
}  // namespace mortar::raycast
