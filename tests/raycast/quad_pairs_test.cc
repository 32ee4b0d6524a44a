// Quads from triangles that share an edge (raycast/quad_pairs.h), and the hits a scene reports on
// them: each half recovers its facet's stored vertex order, and Embree's quad barycentrics map
// back to the facet's own (u, v) as the f64 refinement computes them.
#include "raycast/quad_pairs.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <set>
#include <vector>

#include "raycast/chunk_scene.h"
#include "tests/raycast/raycast_test_util.h"

namespace mortar::raycast {
namespace {

// The unit square's two triangles (0, 1, 3) and (0, 3, 2), each listed from every rotation.
const std::vector<float> kSquare = {0, 0, 0, 1, 0, 0, 0, 1, 0, 1, 1, 0};

std::vector<uint32_t> Rotated(std::vector<uint32_t> t, int r) {
  std::rotate(t.begin(), t.begin() + r, t.end());
  return t;
}

TEST(QuadPairs, TwoTrianglesOnAnEdgeMakeOneQuadWhoseHalvesAreTheirStoredVertices) {
  for (int ra = 0; ra < 3; ++ra) {
    for (int rb = 0; rb < 3; ++rb) {
      std::vector<uint32_t> tris = Rotated({0, 1, 3}, ra);
      const std::vector<uint32_t> b = Rotated({0, 3, 2}, rb);
      tris.insert(tris.end(), b.begin(), b.end());
      const QuadPairing p = PairTriangles(tris, kSquare);
      ASSERT_EQ(p.quad_count(), 1u) << ra << rb;
      EXPECT_TRUE(p.singles.empty());
      ASSERT_EQ(p.triangle_of_slot, (std::vector<uint32_t>{0, 1}));
      for (int half = 0; half < 2; ++half) {
        uint32_t v[3];
        HalfVertices(p.quads.data(), p.rotations[0], half, v);
        EXPECT_EQ(std::vector<uint32_t>(v, v + 3),
                  std::vector<uint32_t>(tris.begin() + 3 * half, tris.begin() + 3 * half + 3))
            << "rotations " << ra << rb << " half " << half;
      }
      // The shared edge is the quad's diagonal v1-v3.
      EXPECT_EQ(std::set<uint32_t>({p.quads[1], p.quads[3]}), std::set<uint32_t>({0, 3}));
    }
  }
}

TEST(QuadPairs, OppositeWindingsAndEdgesOfThreeTrianglesStaySingle) {
  // Both triangles wound the same way along their shared edge: not a consistent pair.
  const std::vector<uint32_t> same = {0, 1, 3, 0, 1, 2};
  EXPECT_EQ(PairTriangles(same, kSquare).quad_count(), 0u);
  // A fin: three triangles on the edge 0-3 (two of them use it 3 -> 0).
  const std::vector<float> fin = {0, 0, 0, 1, 0, 0, 0, 1, 0, 1, 1, 0, 0.5f, 0.5f, 1};
  const std::vector<uint32_t> three = {0, 1, 3, 0, 3, 2, 0, 3, 4};
  const QuadPairing p = PairTriangles(three, fin);
  EXPECT_EQ(p.quad_count(), 0u);
  EXPECT_EQ(p.singles, (std::vector<uint32_t>{0, 1, 2}));
}

TEST(QuadPairs, AGridPairsAlongItsCellDiagonals) {
  const int n = 30;
  std::vector<float> v;
  std::vector<uint32_t> tris;
  for (int j = 0; j <= n; ++j) {
    for (int i = 0; i <= n; ++i) v.insert(v.end(), {float(i), float(j), 0.1f * ((i * j) % 3)});
  }
  for (int j = 0; j < n; ++j) {
    for (int i = 0; i < n; ++i) {
      const uint32_t a = j * (n + 1) + i, b = a + 1, c = a + n + 1, d = c + 1;
      tris.insert(tris.end(), {a, b, d, a, d, c});
    }
  }
  const QuadPairing p = PairTriangles(tris, v);
  EXPECT_EQ(p.quad_count(), uint64_t{n} * n);
  for (uint64_t q = 0; q < p.quad_count(); ++q) {
    // Each quad is one cell: the two triangles the grid made together.
    EXPECT_EQ(p.triangle_of_slot[2 * q] / 2, p.triangle_of_slot[2 * q + 1] / 2) << q;
  }
}

// A scene's hits on both halves of quads, at every rotation, with and without the f64
// refinement: the same facet, the same (u, v) in the facet's stored vertex order.
TEST(QuadPairs, SceneHitsReportTheFacetsOwnBarycentricsWithOrWithoutRefinement) {
  mesh::MeshData mesh;
  mesh.xyz = {0, 0, 0, 1, 0, 0, 0, 1, 0, 1, 1, 0};
  for (int ra = 0; ra < 3; ++ra) {
    for (int rb = 0; rb < 3; ++rb) {
      const std::vector<uint32_t> a = Rotated({0, 1, 3}, ra), b = Rotated({0, 3, 2}, rb);
      mesh.facets.assign(a.begin(), a.end());
      mesh.facets.insert(mesh.facets.end(), b.begin(), b.end());
      const partition::SceneChunk chunk = testing::WholeChunk(mesh);
      ChunkSceneOptions raw;
      raw.refine_hits = false;
      const auto refined = testing::Scene(chunk);
      const auto unrefined = testing::Scene(chunk, raw);
      ASSERT_NE(refined, nullptr);
      ASSERT_EQ(refined->quad_count(), 1u);
      for (const auto& [x, y] : {std::pair{0.7, 0.2}, std::pair{0.2, 0.7}, std::pair{0.9, 0.05}}) {
        const Ray r = testing::MakeRay(x, y, 1, 0, 0, -1);
        const Hit h = testing::Trace(*refined, {r})[0];
        const Hit g = testing::Trace(*unrefined, {r})[0];
        ASSERT_TRUE(h.hit && g.hit);
        const uint64_t facet = x > y ? 0 : 1;  // below the diagonal: facet 0 (0, 1, 3)
        EXPECT_EQ(h.facet, facet);
        EXPECT_EQ(g.facet, facet);
        // The point from the facet's stored vertices and the reported weights.
        const uint32_t* f = chunk.facets.data() + 3 * facet;
        double px = 0, py = 0;
        const double w[3] = {1.0 - h.u - h.v, h.u, h.v};
        for (int k = 0; k < 3; ++k) {
          px += w[k] * chunk.xyz[3 * f[k]];
          py += w[k] * chunk.xyz[3 * f[k] + 1];
        }
        EXPECT_NEAR(px, x, 1e-6) << ra << rb;
        EXPECT_NEAR(py, y, 1e-6) << ra << rb;
        EXPECT_NEAR(g.u, h.u, 1e-5) << "rotations " << ra << rb << " at " << x << "," << y;
        EXPECT_NEAR(g.v, h.v, 1e-5) << "rotations " << ra << rb << " at " << x << "," << y;
        EXPECT_FLOAT_EQ(h.normal[2], 1.0f);
      }
    }
  }
}

}  // namespace
}  // namespace mortar::raycast
