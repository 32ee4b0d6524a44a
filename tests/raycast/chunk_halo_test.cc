// The halo of watertight seams: which vertices are a chunk's seam, which facets of the others
// join its scene, and what a chunk scene reports when a ray hits one of them.
#include "raycast/chunk_halo.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <set>
#include <vector>

#include "tests/raycast/chunked_test_util.h"
#include "tests/raycast/raycast_test_util.h"

namespace mortar::raycast {
namespace {

using testing::MakeChunk;

// A grid of n × n unit squares, two triangles each, as a mesh; facet 2 (j n + i) and 2 (j n + i)
// + 1 are square (i, j)'s.
mesh::MeshData Grid(int n, double z = 0) {
  mesh::MeshData mesh;
  for (int j = 0; j <= n; ++j) {
    for (int i = 0; i <= n; ++i) mesh.xyz.insert(mesh.xyz.end(), {double(i), double(j), z});
  }
  auto v = [n](int i, int j) { return uint64_t(j * (n + 1) + i); };
  for (int j = 0; j < n; ++j) {
    for (int i = 0; i < n; ++i) {
      mesh.facets.insert(mesh.facets.end(), {v(i, j), v(i + 1, j), v(i + 1, j + 1)});
      mesh.facets.insert(mesh.facets.end(), {v(i, j), v(i + 1, j + 1), v(i, j + 1)});
    }
  }
  return mesh;
}

std::set<uint64_t> Ids(const std::vector<HaloFacet>& halo) {
  std::set<uint64_t> ids;
  for (const HaloFacet& h : halo) ids.insert(h.id);
  return ids;
}

// The brute-force halo: facets of other chunks sharing a mesh vertex with this chunk.
std::set<uint64_t> SharingAVertex(const mesh::MeshData& mesh,
                                  const std::vector<std::vector<uint64_t>>& runs, size_t chunk) {
  std::set<uint64_t> mine_v;
  for (uint64_t f : runs[chunk]) {
    for (int k = 0; k < 3; ++k) mine_v.insert(mesh.facets[3 * f + k]);
  }
  std::set<uint64_t> out;
  for (size_t c = 0; c < runs.size(); ++c) {
    if (c == chunk) continue;
    for (uint64_t f : runs[c]) {
      for (int k = 0; k < 3; ++k) {
        if (mine_v.count(mesh.facets[3 * f + k])) out.insert(f);
      }
    }
  }
  return out;
}

TEST(ChunkHalo, IsEveryFacetOfTheOthersThatSharesAVertex) {
  const mesh::MeshData mesh = Grid(12);
  const std::vector<std::vector<uint64_t>> runs = testing::GridRuns(mesh, 3, 2);
  std::vector<partition::SceneChunk> chunks;
  for (size_t c = 0; c < runs.size(); ++c) chunks.push_back(MakeChunk(mesh, runs[c], c, 3));
  const std::vector<std::vector<HaloFacet>> halos = BuildHalos(chunks);
  ASSERT_EQ(halos.size(), chunks.size());
  for (size_t c = 0; c < chunks.size(); ++c) {
    SCOPED_TRACE(c);
    const std::set<uint64_t> want = SharingAVertex(mesh, runs, c);
    EXPECT_FALSE(want.empty());
    EXPECT_EQ(Ids(halos[c]), want);
    // Sorted, once each, with the mesh's own f64 vertices.
    for (size_t i = 0; i < halos[c].size(); ++i) {
      const HaloFacet& h = halos[c][i];
      if (i > 0) {
        EXPECT_LT(halos[c][i - 1].id, h.id);
      }
      for (int k = 0; k < 3; ++k) {
        for (int a = 0; a < 3; ++a) {
          EXPECT_EQ(h.xyz[3 * k + a], mesh.xyz[3 * mesh.facets[3 * h.id + k] + a]);
        }
      }
    }
  }
}

TEST(ChunkHalo, DoesNotDependOnTheCandidatesOrderOrRepeats) {
  const mesh::MeshData mesh = Grid(10);
  const std::vector<std::vector<uint64_t>> runs = testing::GridRuns(mesh, 2, 2);
  std::vector<partition::SceneChunk> chunks;
  std::vector<ChunkSeam> seams;
  std::vector<HaloFacet> all;
  for (size_t c = 0; c < runs.size(); ++c) {
    chunks.push_back(MakeChunk(mesh, runs[c], c, 2));
    seams.push_back(FindSeam(chunks.back()));
    const std::vector<HaloFacet> offered = SeamFacets(chunks.back(), seams.back());
    all.insert(all.end(), offered.begin(), offered.end());
  }
  const std::vector<HaloFacet> once = SelectHalo(chunks[0], seams[0], all);
  std::vector<HaloFacet> shuffled = all;
  shuffled.insert(shuffled.end(), all.begin(), all.end());
  std::shuffle(shuffled.begin(), shuffled.end(), std::mt19937(5));
  const std::vector<HaloFacet> again = SelectHalo(chunks[0], seams[0], shuffled);
  EXPECT_EQ(Ids(once), Ids(again));
  EXPECT_EQ(once.size(), again.size());
  // The chunk's own seam facets were among the candidates and are not its halo.
  for (const HaloFacet& h : once) {
    EXPECT_FALSE(std::binary_search(chunks[0].global_ids.begin(), chunks[0].global_ids.end(), h.id));
  }
}

TEST(ChunkHalo, LoneFacetsAndTheRimAloneAreNoSeamForOthers) {
  // A leaf triangle of its own vertices is no seam; the rim of a square is a seam, but no other
  // chunk shares its vertices, so it brings no halo.
  mesh::MeshData mesh = Grid(2);
  const uint64_t base = mesh.xyz.size() / 3;
  mesh.xyz.insert(mesh.xyz.end(), {5, 5, 1, 6, 5, 1, 5, 6, 1});
  mesh.facets.insert(mesh.facets.end(), {base, base + 1, base + 2});
  const partition::SceneChunk leaf = MakeChunk(mesh, {8}, 0, 1);
  EXPECT_TRUE(FindSeam(leaf).vertices.empty());
  EXPECT_TRUE(FindSeam(leaf).facets.empty());
  const partition::SceneChunk ground = MakeChunk(mesh, {0, 1, 2, 3, 4, 5, 6, 7}, 1, 1);
  EXPECT_EQ(FindSeam(ground).vertices.size(), 8u);  // the rim; the centre vertex is inside
  const std::vector<partition::SceneChunk> chunks = {leaf, ground};
  for (const std::vector<HaloFacet>& h : BuildHalos(chunks)) EXPECT_TRUE(h.empty());
}

TEST(ChunkHalo, ASceneReportsAHitOnAHaloFacetAsThatFacet) {
  // Chunk A: the left square of a 2 × 1 strip, and a far facet that stretches its box over the
  // right square. Chunk B: the right square. A ray down onto the right square meets B's facets in
  // A's scene through the halo, and A reports B's facet with its f64 t and normal.
  mesh::MeshData mesh;
  mesh.xyz = {0, 0, 0, 1, 0, 0, 2, 0, 0, 0, 1, 0, 1, 1, 0, 2, 1, 0,
              3, 3, 5, 4, 3, 5, 3, 4, 5};
  mesh.facets = {0, 1, 4, 0, 4, 3, 1, 2, 5, 1, 5, 4, 6, 7, 8};
  mesh.materials = {0, 0, 7, 3, 1};  // the halo's facets carry their own materials along
  const std::vector<std::vector<uint64_t>> runs = {{0, 1, 4}, {2, 3}};
  std::vector<partition::SceneChunk> chunks = {MakeChunk(mesh, runs[0], 0, 1),
                                               MakeChunk(mesh, runs[1], 1, 1)};
  std::vector<std::vector<HaloFacet>> halos = BuildHalos(chunks);
  EXPECT_EQ(Ids(halos[0]), (std::set<uint64_t>{2, 3}));
  EXPECT_EQ(Ids(halos[1]), (std::set<uint64_t>{0, 1}));
  for (const HaloFacet& h : halos[0]) EXPECT_EQ(h.material, mesh.materials[h.id]) << h.id;
  ChunkSceneOptions options;
  options.robust = true;
  options.seam_test = true;
  const std::unique_ptr<ChunkScene> a = testing::Scene(chunks[0], options, halos[0]);
  ASSERT_NE(a, nullptr);
  EXPECT_EQ(a->halo_count(), 2u);
  EXPECT_EQ(a->seam_facet_count(), 2u);
  Ray down = testing::MakeRay(1.75, 0.25, 2, 0, 0, -1);
  std::vector<Hit> hits = testing::Trace(*a, {down});
  ASSERT_TRUE(hits[0].hit);
  EXPECT_EQ(hits[0].facet, 2u);
  EXPECT_EQ(hits[0].material, 7u);
  EXPECT_EQ(testing::Trace(*a, {testing::MakeRay(1.25, 0.75, 2, 0, 0, -1)})[0].material, 3u);
  EXPECT_EQ(testing::Trace(*a, {testing::MakeRay(0.25, 0.75, 2, 0, 0, -1)})[0].material, 0u);
  EXPECT_DOUBLE_EQ(hits[0].t, 2.0);
  EXPECT_FLOAT_EQ(hits[0].normal[2], 1.0f);
  EXPECT_NEAR(hits[0].u, 0.5, 1e-6);  // (1.75, 0.25) = 0.25 v0 + 0.5 v1 + 0.25 v2 of facet 2
  EXPECT_NEAR(hits[0].v, 0.25, 1e-6);
  // Without seam_test the halo is dropped, and the same ray misses A.
  const std::unique_ptr<ChunkScene> plain = testing::Scene(chunks[0], {}, halos[0]);
  ASSERT_NE(plain, nullptr);
  EXPECT_EQ(plain->halo_count(), 0u);
  EXPECT_FALSE(testing::Trace(*plain, {down})[0].hit);
}

TEST(ChunkHalo, ANonFiniteHaloVertexIsRefusedByFacet) {
  const mesh::MeshData mesh = Grid(2);
  const partition::SceneChunk chunk = MakeChunk(mesh, {0, 1}, 0, 1);
  HaloFacet bad{42, {0, 0, 0, 1, 0, 0, 1, NAN, 0}};
  ChunkSceneOptions options;
  options.seam_test = true;
  const std::vector<HaloFacet> halo = {bad};
  auto scene = ChunkScene::Create(testing::SharedDevice(), chunk, options, halo);
  ASSERT_FALSE(scene.ok());
  EXPECT_NE(scene.status().message().find("halo facet 42"), std::string::npos)
      << scene.status();
}

}  // namespace
}  // namespace mortar::raycast
