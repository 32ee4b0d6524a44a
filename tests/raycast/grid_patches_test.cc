// Quads gathered into grid patches (raycast/grid_patches.h), and the hits a scene reports on
// them: every cell is its quad (or the quad turned), patches are consistent blocks of corners,
// and Embree's grid barycentrics map back to the hit facet and its own (u, v).
#include "raycast/grid_patches.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <numeric>
#include <random>
#include <vector>

#include "raycast/chunk_scene.h"
#include "raycast/quad_pairs.h"
#include "tests/raycast/raycast_test_util.h"

namespace mortar::raycast {
namespace {

// The quads of an n x n vertex-id grid, cell (i, j) = (a, a+1, a+n+2, a+n+1), a = j(n+1) + i.
std::vector<uint32_t> GridQuads(uint32_t n) {
  std::vector<uint32_t> quads;
  for (uint32_t j = 0; j < n; ++j) {
    for (uint32_t i = 0; i < n; ++i) {
      const uint32_t a = j * (n + 1) + i;
      quads.insert(quads.end(), {a, a + 1, a + n + 2, a + n + 1});
    }
  }
  return quads;
}

// Each cell of each patch is its quad (turned or not) at its place in the patch's corners.
void ExpectConsistent(const GridPatches& g, const std::vector<uint32_t>& quads) {
  uint64_t corner = 0;
  for (const GridPatch& p : g.patches) {
    const uint32_t stride = p.width + 1u;
    for (uint32_t j = 0; j < p.height; ++j) {
      for (uint32_t i = 0; i < p.width; ++i) {
        const uint64_t cell = p.first_cell + uint64_t{j} * p.width + i;
        const uint32_t q = g.quad_of_cell[cell];
        const uint64_t base = corner + uint64_t{j} * stride + i;
        const uint32_t c[4] = {g.corners[base], g.corners[base + 1], g.corners[base + stride + 1],
                               g.corners[base + stride]};
        for (int k = 0; k < 4; ++k) {
          const int from = g.turned[cell] ? (k + 2) % 4 : k;
          ASSERT_EQ(c[k], quads[4 * q + from]) << "cell " << cell << " corner " << k;
        }
        EXPECT_TRUE(g.in_patch[q]);
      }
    }
    corner += uint64_t{stride} * (p.height + 1u);
  }
  EXPECT_EQ(corner, g.corners.size());
}

TEST(GridPatches, ARegularGridIsTiledByPatchesOfAtMostTheLargestSide) {
  const uint32_t n = 40;
  const std::vector<uint32_t> quads = GridQuads(n);
  const GridPatches g = FindGridPatches(quads, 32, 4);
  EXPECT_EQ(g.cell_count(), uint64_t{n} * n) << "every cell in a patch";
  for (const GridPatch& p : g.patches) {
    EXPECT_LE(p.width, 32);
    EXPECT_LE(p.height, 32);
    EXPECT_GE(p.width * p.height, 4);
  }
  EXPECT_EQ(g.patches.size(), 4u) << "32 + 8 cells each way";
  ExpectConsistent(g, quads);
  std::vector<uint32_t> cells = g.quad_of_cell;
  std::sort(cells.begin(), cells.end());
  std::vector<uint32_t> all(uint64_t{n} * n);
  std::iota(all.begin(), all.end(), 0u);
  EXPECT_EQ(cells, all) << "each quad is one cell";
}

TEST(GridPatches, TurnedQuadsJoinAndQuadsTurnedAQuarterStayOut) {
  const uint32_t n = 6;
  std::vector<uint32_t> quads = GridQuads(n);
  auto rotate = [&](uint32_t q, int by) {
    std::rotate(quads.begin() + 4 * q, quads.begin() + 4 * q + by, quads.begin() + 4 * q + 4);
  };
  rotate(7, 2);   // its diagonal is the cell's own: it joins, turned
  rotate(14, 1);  // the other diagonal: a cell of no grid its neighbours make
  const GridPatches g = FindGridPatches(quads, 32, 4);
  ExpectConsistent(g, quads);
  EXPECT_TRUE(g.in_patch[7]);
  EXPECT_FALSE(g.in_patch[14]);
  uint64_t turned = 0;
  for (uint64_t c = 0; c < g.cell_count(); ++c) {
    turned += g.turned[c];
    if (g.quad_of_cell[c] == 7) {
      EXPECT_TRUE(g.turned[c]);
    }
  }
  EXPECT_GE(turned, 1u);
  EXPECT_GE(g.cell_count(), uint64_t{n} * n - 6) << "the cells around it still form patches";
}

TEST(GridPatches, PatchesSmallerThanTheMinimumStayQuads) {
  const std::vector<uint32_t> quads = GridQuads(1);  // one cell
  const GridPatches g = FindGridPatches(quads, 32, 4);
  EXPECT_TRUE(g.patches.empty());
  EXPECT_FALSE(g.in_patch[0]);
  EXPECT_TRUE(FindGridPatches({}, 32, 4).patches.empty());
}

// A gentle UTM heightfield (its cell diagonals are the triangles' longest edges) whose facets are stored shuffled, each with its vertices rotated at random:
// grid cells come turned and in any order. A ray at a random point of every facet reports that
// facet and the point's own barycentrics (a heightfield: a vertical ray meets one facet), as grids, as quads and as triangles, refined or not.
TEST(GridPatches, SceneHitsReportTheFacetAndItsBarycentricsInEveryLayout) {
  const int n = 36;
  mesh::MeshData mesh = testing::GridMesh(
      n, n, 0.5, testing::kUtm, [](int i, int j) { return 0.05 * ((i * 5 + j * 3) % 7); });
  std::mt19937_64 rng(7);
  const uint64_t nf = mesh.facets.size() / 3;
  std::vector<uint64_t> order(nf);
  std::iota(order.begin(), order.end(), uint64_t{0});
  std::shuffle(order.begin(), order.end(), rng);
  std::vector<uint64_t> facets;
  for (uint64_t f : order) {
    const int r = static_cast<int>(rng() % 3);
    for (int k = 0; k < 3; ++k) facets.push_back(mesh.facets[3 * f + (k + r) % 3]);
  }
  mesh.facets = facets;
  const partition::SceneChunk chunk = testing::WholeChunk(mesh);
  std::uniform_real_distribution<double> unit(0.03, 0.94);
  std::vector<Ray> rays;
  std::vector<std::array<double, 2>> weights;
  for (uint64_t f = 0; f < nf; ++f) {
    double a = 0, b = 1;
    while (a + b > 0.97) a = unit(rng), b = unit(rng);
    double p[3] = {0, 0, 0};
    const double w[3] = {1 - a - b, a, b};
    for (int k = 0; k < 3; ++k) {
      for (int c = 0; c < 3; ++c) p[c] += w[k] * chunk.xyz[3 * chunk.facets[3 * f + k] + c];
    }
    rays.push_back(testing::MakeRay(p[0], p[1], p[2] + 5, 0, 0, -1));
    weights.push_back({a, b});
  }
  for (int layout = 0; layout < 3; ++layout) {
    for (bool refine : {true, false}) {
      ChunkSceneOptions options;
      options.robust = true;
      options.quads = layout < 2;
      options.grids = layout == 0;
      options.refine_hits = refine;
      const auto scene = testing::Scene(chunk, options);
      ASSERT_NE(scene, nullptr);
      if (layout == 0) {
        EXPECT_GE(2 * scene->grid_cell_count(), nf * 95 / 100) << "most cells in patches";
        EXPECT_GE(scene->grid_patch_count(), 2u);
      } else {
        EXPECT_EQ(scene->grid_cell_count(), 0u);
      }
      const std::vector<Hit> hits = testing::Trace(*scene, rays);
      for (uint64_t f = 0; f < nf; ++f) {
        ASSERT_TRUE(hits[f].hit) << "layout " << layout << " facet " << f;
        ASSERT_EQ(hits[f].facet, f) << "layout " << layout << " refine " << refine;
        const double tol = refine ? 1e-6 : 2e-4;
        EXPECT_NEAR(hits[f].u, weights[f][0], tol) << "layout " << layout << " facet " << f;
        EXPECT_NEAR(hits[f].v, weights[f][1], tol) << "layout " << layout << " facet " << f;
      }
    }
  }
}

}  // namespace
}  // namespace mortar::raycast
