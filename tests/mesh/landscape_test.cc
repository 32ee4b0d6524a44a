#include "mesh/landscape.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <filesystem>
#include <map>
#include <set>
#include <vector>

#include "mesh/mesh_reader.h"
#include "mesh/permutation.h"
#include "mesh/terrain.h"
#include "mesh/vegetation.h"
#include "tests/common/test_support.h"

namespace mortar::mesh {
namespace {

using Triple = std::array<uint64_t, 3>;

// A whole (small) generated mesh read back.
struct Mesh {
  MeshHeader header;
  std::vector<double> xyz;
  std::vector<uint64_t> ids;
  const double* Vertex(uint64_t v) const { return &xyz[3 * v]; }
};

Mesh Generate(const LandscapeOptions& o, const std::string& path) {
  absl::Status st = GenerateLandscape(o, path, true);
  EXPECT_TRUE(st.ok()) << st;
  auto file = MeshFile::Open(path);
  EXPECT_TRUE(file.ok()) << file.status();
  Mesh m;
  m.header = file->header();
  m.xyz.resize(3 * m.header.vertex_count);
  m.ids.resize(3 * m.header.facet_count);
  EXPECT_TRUE(file->ReadVertices(0, m.header.vertex_count, m.xyz.data()).ok());
  EXPECT_TRUE(file->ReadFacets(0, m.header.facet_count, m.ids.data()).ok());
  return m;
}

LandscapeOptions Small(uint64_t grid, uint64_t ax, uint64_t by, double vegetation) {
  LandscapeOptions o;
  o.grid = grid;
  o.tiles_x = ax;
  o.tiles_y = by;
  o.vegetation = vegetation;
  o.seed = 7;
  return o;
}

double NormalZ(const double* a, const double* b, const double* c) {
  return (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]);
}

TEST(FeistelPermutation, IsABijectionForAwkwardSizes) {
  for (uint64_t n : {0ull, 1ull, 2ull, 3ull, 5ull, 64ull, 65ull, 1000ull, 4097ull, 100003ull}) {
    FeistelPermutation perm(n, 42);
    std::vector<bool> seen(n, false);
    for (uint64_t i = 0; i < n; ++i) {
      const uint64_t p = perm(i);
      ASSERT_LT(p, n);
      ASSERT_FALSE(seen[p]) << "n=" << n << " value " << p << " twice";
      seen[p] = true;
    }
  }
}

TEST(FeistelPermutation, ShufflesFarFromIdentityAndDependsOnKey) {
  const uint64_t n = 100003;
  FeistelPermutation a(n, 1), b(n, 2);
  uint64_t fixed = 0, near = 0, same = 0;
  double displacement = 0;
  for (uint64_t i = 0; i < n; ++i) {
    const uint64_t p = a(i);
    fixed += p == i;
    near += (p > i ? p - i : i - p) < n / 100;
    same += p == b(i);
    displacement += std::abs(static_cast<double>(p) - static_cast<double>(i));
  }
  EXPECT_LT(fixed, 20u);
  EXPECT_LT(near, n / 20);  // a random permutation puts ~2% within n/100
  EXPECT_LT(same, 20u);
  EXPECT_NEAR(displacement / n, n / 3.0, n / 30.0);  // mean |p(i) - i| of a random permutation
}

TEST(Terrain, MirroredIndexFoldsOddTiles) {
  EXPECT_EQ(MirroredIndex(0, 4), 0u);
  EXPECT_EQ(MirroredIndex(4, 4), 4u);
  EXPECT_EQ(MirroredIndex(5, 4), 3u);
  EXPECT_EQ(MirroredIndex(8, 4), 0u);
  EXPECT_EQ(MirroredIndex(9, 4), 1u);
  EXPECT_EQ(MirroredIndex(13, 4), 3u);
}

TEST(Landscape, CountsMatchCountLandscapeAndTheFile) {
  testing::TempDir dir;
  LandscapeOptions o = Small(32, 3, 2, 0.5);
  const LandscapeCounts c = CountLandscape(o);
  EXPECT_EQ(c.terrain_vertices, 97u * 65u);
  EXPECT_EQ(c.terrain_facets, 2u * 96u * 64u);
  EXPECT_EQ(c.plants_per_tile, 16u);  // round(0.5 · 2048 / 64)
  EXPECT_EQ(c.vegetation_facets, 6u * 16u * kFacetsPerPlant);
  EXPECT_EQ(c.vertices, c.terrain_vertices + 3 * c.vegetation_facets);
  EXPECT_EQ(c.facets, c.terrain_facets + c.vegetation_facets);
  EXPECT_EQ(c.index_bytes, 4u);
  Mesh m = Generate(o, dir.File("m.mesh"));
  EXPECT_EQ(m.header.vertex_count, c.vertices);
  EXPECT_EQ(m.header.facet_count, c.facets);
  EXPECT_EQ(std::filesystem::file_size(dir.File("m.mesh")), c.file_bytes);
  EXPECT_NEAR(static_cast<double>(c.vegetation_facets) / c.terrain_facets, 0.5, 0.01);
}

// Soil and rock by the written terrain facet's own slope, bark and leaf by the plant facet's
// place in its plant; --no-materials writes the same vertices and facets as version 1.
TEST(Landscape, MaterialsFollowSlopeAndPlantPartsAndCanBeLeftOut) {
  testing::TempDir dir;
  LandscapeOptions o = Small(24, 2, 1, 1.0);
  o.relief = 40;  // steep enough for rock on a 24 m tile
  Mesh m = Generate(o, dir.File("m.mesh"));
  ASSERT_EQ(m.header.version(), 2u);
  auto file = MeshFile::Open(dir.File("m.mesh"));
  ASSERT_TRUE(file.ok()) << file.status();
  ASSERT_TRUE(file->has_materials());
  EXPECT_EQ(file->material_names(), (std::vector<std::string>{"soil", "rock", "bark", "leaf"}));
  const uint64_t n = m.header.facet_count;
  std::vector<uint16_t> materials(n);
  ASSERT_TRUE(file->ReadMaterials(0, n, materials.data()).ok());
  const LandscapeLayout layout(o);
  const LandscapeCounts& c = layout.counts();
  std::array<uint64_t, 4> count{};
  for (uint64_t f = 0; f < n; ++f) {
    ASSERT_LT(materials[f], 4u) << "facet " << f;
    count[materials[f]]++;
    const uint64_t logical = layout.LogicalOfOutput(f);
    if (logical >= c.terrain_facets) {
      const bool trunk = (logical - c.terrain_facets) % kFacetsPerPlant < kTrunkFacets;
      ASSERT_EQ(materials[f], trunk ? kBark : kLeaf) << "facet " << f;
      continue;
    }
    const double* a = m.Vertex(m.ids[3 * f]);
    const double* b = m.Vertex(m.ids[3 * f + 1]);
    const double* d = m.Vertex(m.ids[3 * f + 2]);
    const double e1[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]};
    const double e2[3] = {d[0] - a[0], d[1] - a[1], d[2] - a[2]};
    const double nx = e1[1] * e2[2] - e1[2] * e2[1], ny = e1[2] * e2[0] - e1[0] * e2[2];
    const double slope = std::atan2(std::hypot(nx, ny), NormalZ(a, b, d)) * 180 / M_PI;
    if (std::abs(slope - kRockSlopeDegrees) > 1e-6) {
      ASSERT_EQ(materials[f], slope > kRockSlopeDegrees ? kRock : kSoil)
          << "facet " << f << " slope " << slope;
    }
  }
  EXPECT_EQ(count[kBark] + count[kLeaf], c.vegetation_facets);
  EXPECT_EQ(count[kBark], c.plants * kTrunkFacets);
  EXPECT_GT(count[kRock], 0u);  // both kinds of ground occur
  EXPECT_GT(count[kSoil], 0u);

  o.materials = false;
  Mesh bare = Generate(o, dir.File("bare.mesh"));
  EXPECT_EQ(bare.header.version(), 1u);
  EXPECT_EQ(std::filesystem::file_size(dir.File("bare.mesh")), CountLandscape(o).file_bytes);
  EXPECT_EQ(bare.xyz, m.xyz);
  EXPECT_EQ(bare.ids, m.ids);
}

TEST(Landscape, SameOptionsGiveIdenticalBytesAndAnotherSeedDoesNot) {
  testing::TempDir dir;
  LandscapeOptions o = Small(24, 2, 2, 1.0);
  ASSERT_TRUE(GenerateLandscape(o, dir.File("a.mesh"), false).ok());
  ASSERT_TRUE(GenerateLandscape(o, dir.File("b.mesh"), false).ok());
  o.seed = 8;
  ASSERT_TRUE(GenerateLandscape(o, dir.File("c.mesh"), false).ok());
  const std::string a = testing::ReadFileBytes(dir.File("a.mesh"));
  EXPECT_EQ(a, testing::ReadFileBytes(dir.File("b.mesh")));
  const std::string c = testing::ReadFileBytes(dir.File("c.mesh"));
  EXPECT_EQ(a.size(), c.size());
  EXPECT_NE(a, c);
}

TEST(Landscape, FacetsAreAShuffleOfEveryLogicalFacetExactlyOnce) {
  testing::TempDir dir;
  LandscapeOptions o = Small(20, 2, 3, 0.8);
  Mesh m = Generate(o, dir.File("m.mesh"));
  LandscapeLayout layout(o);
  const uint64_t n = m.header.facet_count;
  std::vector<Triple> written(n), logical(n);
  uint64_t in_place = 0, adjacent = 0;
  for (uint64_t f = 0; f < n; ++f) {
    written[f] = {m.ids[3 * f], m.ids[3 * f + 1], m.ids[3 * f + 2]};
    layout.LogicalFacet(f, logical[f].data());
    in_place += written[f] == logical[f];
    if (f > 0) {
      const uint64_t a = layout.LogicalOfOutput(f - 1), b = layout.LogicalOfOutput(f);
      adjacent += (a > b ? a - b : b - a) == 1;
    }
  }
  EXPECT_LT(in_place, n / 100);
  EXPECT_LT(adjacent, n / 100);
  std::vector<Triple> unshuffled = logical;
  std::sort(written.begin(), written.end());
  std::sort(logical.begin(), logical.end());
  EXPECT_EQ(written, logical);
  EXPECT_EQ(std::adjacent_find(logical.begin(), logical.end()), logical.end());
  // Every terrain cell's two triangles, and nothing else, cover the cell's four corners.
  const uint64_t nx = o.grid * o.tiles_x + 1;
  std::map<uint64_t, int> per_cell;
  for (uint64_t f = 0; f < CountLandscape(o).terrain_facets; ++f) {
    uint64_t gx = UINT64_MAX, gy = UINT64_MAX;
    for (uint64_t v : unshuffled[f]) {
      gx = std::min(gx, v % nx);
      gy = std::min(gy, v / nx);
    }
    per_cell[gy * (nx - 1) + gx]++;
  }
  EXPECT_EQ(per_cell.size(), o.grid * o.grid * o.tiles_x * o.tiles_y);
  for (const auto& [cell, count] : per_cell) ASSERT_EQ(count, 2) << "cell " << cell;
}

TEST(Landscape, TerrainFacesUpEverywhereIncludingMirroredTiles) {
  testing::TempDir dir;
  LandscapeOptions o = Small(16, 3, 3, 0);
  Mesh m = Generate(o, dir.File("m.mesh"));
  for (uint64_t f = 0; f < m.header.facet_count; ++f) {
    const uint64_t* t = &m.ids[3 * f];
    ASSERT_GT(NormalZ(m.Vertex(t[0]), m.Vertex(t[1]), m.Vertex(t[2])), 0) << "facet " << f;
  }
}

TEST(Landscape, MirroredTilesShareSeamVerticesAndAreWatertight) {
  testing::TempDir dir;
  LandscapeOptions o = Small(16, 3, 2, 0);
  Mesh m = Generate(o, dir.File("m.mesh"));
  const uint64_t g = o.grid, nx = g * o.tiles_x + 1, ny = g * o.tiles_y + 1;
  auto z = [&](uint64_t gx, uint64_t gy) { return m.Vertex(gy * nx + gx)[2]; };
  for (uint64_t gy = 0; gy < ny; ++gy) {
    for (uint64_t d = 0; d <= g; ++d) {
      ASSERT_EQ(z(g - d, gy), z(g + d, gy));          // the x = G seam is a mirror plane
      ASSERT_EQ(z(2 * g - d, gy), z(2 * g + d, gy));  // and so is x = 2G
    }
  }
  for (uint64_t gx = 0; gx < nx; ++gx) {
    for (uint64_t d = 0; d <= g; ++d) ASSERT_EQ(z(gx, g - d), z(gx, g + d));
  }
  // Consistently wound and watertight: every directed edge once; interior edges also reversed.
  std::set<std::pair<uint64_t, uint64_t>> edges;
  for (uint64_t f = 0; f < m.header.facet_count; ++f) {
    for (int k = 0; k < 3; ++k) {
      ASSERT_TRUE(edges.insert({m.ids[3 * f + k], m.ids[3 * f + (k + 1) % 3]}).second);
    }
  }
  uint64_t boundary = 0;
  for (const auto& [a, b] : edges) boundary += edges.count({b, a}) == 0;
  EXPECT_EQ(boundary, 2 * (nx - 1) + 2 * (ny - 1));
}

TEST(Landscape, TerrainVerticesAreTheMirroredBaseTileAcrossWriteBlocks) {
  testing::TempDir dir;
  // 521² vertices: more than one 2^18-vertex write block, with a block ending mid-row.
  LandscapeOptions o = Small(260, 2, 2, 0);
  Mesh m = Generate(o, dir.File("m.mesh"));
  ASSERT_GT(m.header.vertex_count, uint64_t{1} << 18);
  TerrainTile tile(o.seed, o.grid, o.cell_size, LandscapeRelief(o));
  const uint64_t nx = 2 * o.grid + 1;
  for (uint64_t v = 0; v < m.header.vertex_count; ++v) {
    const uint64_t gx = v % nx, gy = v / nx;
    ASSERT_EQ(m.Vertex(v)[0], static_cast<double>(gx));
    ASSERT_EQ(m.Vertex(v)[1], static_cast<double>(gy));
    ASSERT_EQ(m.Vertex(v)[2], tile.Height(MirroredIndex(gx, o.grid), MirroredIndex(gy, o.grid)));
  }
}

TEST(Landscape, UtmOriginOffsetsEveryCoordinateExactly) {
  testing::TempDir dir;
  LandscapeOptions o = Small(16, 2, 1, 0.5);
  o.cell_size = 0.5;
  Mesh local = Generate(o, dir.File("local.mesh"));
  o.origin = {500000, 4500000, 100};
  Mesh utm = Generate(o, dir.File("utm.mesh"));
  ASSERT_EQ(local.xyz.size(), utm.xyz.size());
  const uint64_t nx = o.grid * o.tiles_x + 1;
  for (uint64_t v = 0; v < CountLandscape(o).terrain_vertices; ++v) {
    ASSERT_EQ(utm.Vertex(v)[0], 500000 + static_cast<double>(v % nx) * 0.5);
    ASSERT_EQ(utm.Vertex(v)[1], 4500000 + static_cast<double>(v / nx) * 0.5);
    ASSERT_EQ(utm.Vertex(v)[2], 100 + local.Vertex(v)[2]);
  }
  for (uint64_t v = 0; v < utm.header.vertex_count; ++v) {
    for (int a = 0; a < 3; ++a) {
      ASSERT_NEAR(utm.Vertex(v)[a] - o.origin[a], local.Vertex(v)[a], 1e-8);
    }
  }
  EXPECT_EQ(utm.ids, local.ids);
}

TEST(Landscape, VegetationGrowsInPatches) {
  testing::TempDir dir;
  LandscapeOptions o = Small(128, 1, 1, 1.0);
  Mesh m = Generate(o, dir.File("m.mesh"));
  const LandscapeCounts c = CountLandscape(o);
  constexpr int kCells = 8;  // 16 m squares
  std::vector<uint64_t> per_cell(kCells * kCells, 0);
  for (uint64_t f = 0; f < m.header.facet_count; ++f) {
    if (m.ids[3 * f] < c.terrain_vertices) continue;
    double cx = 0, cy = 0;
    for (int k = 0; k < 3; ++k) {
      cx += m.Vertex(m.ids[3 * f + k])[0] / 3;
      cy += m.Vertex(m.ids[3 * f + k])[1] / 3;
    }
    const int i = std::clamp(static_cast<int>(cx / 16), 0, kCells - 1);
    const int j = std::clamp(static_cast<int>(cy / 16), 0, kCells - 1);
    per_cell[j * kCells + i]++;
  }
  const double mean = static_cast<double>(c.vegetation_facets) / per_cell.size();
  const auto empty = std::count(per_cell.begin(), per_cell.end(), 0u);
  const auto dense =
      std::count_if(per_cell.begin(), per_cell.end(), [&](uint64_t n) { return n > 2 * mean; });
  EXPECT_GE(empty, kCells * kCells / 5) << "vegetation everywhere";
  EXPECT_GE(dense, kCells * kCells / 10) << "no dense patches";
}

TEST(Landscape, PlantsStandOnTheTerrainSurface) {
  testing::TempDir dir;
  LandscapeOptions o = Small(32, 1, 1, 2.0);
  Mesh m = Generate(o, dir.File("m.mesh"));
  const LandscapeCounts c = CountLandscape(o);
  const uint64_t nx = o.grid + 1;
  auto h = [&](uint64_t x, uint64_t y) { return m.Vertex(y * nx + x)[2]; };
  ASSERT_GT(c.plants, 10u);
  for (uint64_t p = 0; p < c.plants; ++p) {
    // The trunk's first triangle starts with its two ground corners at (u ± w, v).
    const double* a = m.Vertex(c.terrain_vertices + p * kVerticesPerPlant);
    const double* b = m.Vertex(c.terrain_vertices + p * kVerticesPerPlant + 1);
    const double u = (a[0] + b[0]) / 2, v = a[1];
    const uint64_t cx = std::min<uint64_t>(static_cast<uint64_t>(u), o.grid - 1);
    const uint64_t cy = std::min<uint64_t>(static_cast<uint64_t>(v), o.grid - 1);
    const double fx = u - cx, fy = v - cy;
    const double ground = fx >= fy ? h(cx, cy) + fx * (h(cx + 1, cy) - h(cx, cy)) +
                                         fy * (h(cx + 1, cy + 1) - h(cx + 1, cy))
                                   : h(cx, cy) + fx * (h(cx + 1, cy + 1) - h(cx, cy + 1)) +
                                         fy * (h(cx, cy + 1) - h(cx, cy));
    ASSERT_NEAR(a[2] + 0.1, ground, 1e-9) << "plant " << p;
  }
}

TEST(Landscape, VegetationIsMirroredWithItsTileAndKeepsItsWinding) {
  testing::TempDir dir;
  LandscapeOptions o = Small(16, 2, 1, 1.0);
  Mesh m = Generate(o, dir.File("m.mesh"));
  const LandscapeCounts c = CountLandscape(o);
  const double width = 16;
  const uint64_t per_tile = c.plants_per_tile * kVerticesPerPlant;
  ASSERT_GT(per_tile, 0u);
  for (uint64_t t = 0; t < per_tile / 3; ++t) {
    const uint64_t base = c.terrain_vertices + 3 * t;
    for (int k = 0; k < 3; ++k) {
      const double* a = m.Vertex(base + k);
      // A single mirror swaps a triangle's last two vertices to keep its orientation.
      const double* b = m.Vertex(base + per_tile + (k == 0 ? 0 : 3 - k));
      ASSERT_NEAR(b[0], 2 * width - a[0], 1e-9);
      ASSERT_EQ(b[1], a[1]);
      ASSERT_EQ(b[2], a[2]);
    }
  }
}

TEST(Landscape, ForcedEightByteIndicesWriteTheSameFacets) {
  testing::TempDir dir;
  LandscapeOptions o = Small(12, 2, 2, 0.5);
  Mesh narrow = Generate(o, dir.File("4.mesh"));
  o.index_bytes = 8;
  EXPECT_EQ(CountLandscape(o).index_bytes, 8u);
  Mesh wide = Generate(o, dir.File("8.mesh"));
  EXPECT_EQ(wide.header.index_bytes, 8u);
  EXPECT_EQ(wide.ids, narrow.ids);
  EXPECT_EQ(wide.xyz, narrow.xyz);
  EXPECT_EQ(std::filesystem::file_size(dir.File("8.mesh")), CountLandscape(o).file_bytes);
}

TEST(Landscape, RejectsBadOptions) {
  auto bad = [](auto edit) {
    LandscapeOptions o;
    edit(o);
    return CheckLandscapeOptions(o);
  };
  EXPECT_TRUE(bad([](LandscapeOptions&) {}).ok());
  EXPECT_FALSE(bad([](LandscapeOptions& o) { o.grid = 0; }).ok());
  EXPECT_FALSE(bad([](LandscapeOptions& o) { o.tiles_y = 0; }).ok());
  EXPECT_FALSE(bad([](LandscapeOptions& o) { o.vegetation = -1; }).ok());
  EXPECT_FALSE(bad([](LandscapeOptions& o) { o.vegetation = std::nan(""); }).ok());
  EXPECT_FALSE(bad([](LandscapeOptions& o) { o.cell_size = 0; }).ok());
  EXPECT_FALSE(bad([](LandscapeOptions& o) { o.relief = -2; }).ok());
  EXPECT_FALSE(bad([](LandscapeOptions& o) { o.origin[1] = INFINITY; }).ok());
  EXPECT_FALSE(bad([](LandscapeOptions& o) { o.index_bytes = 5; }).ok());
  absl::Status wide = bad([](LandscapeOptions& o) {
    o.grid = 1 << 16;
    o.tiles_x = 2;
    o.index_bytes = 4;
  });
  EXPECT_NE(wide.message().find("4-byte"), std::string::npos) << wide;
  testing::TempDir dir;
  LandscapeOptions o;
  o.grid = 0;
  EXPECT_FALSE(GenerateLandscape(o, dir.File("x.mesh"), false).ok());
  EXPECT_TRUE(testing::ListDir(dir.path()).empty());
}

TEST(Landscape, RefusesToOverwriteAndReportsProgress) {
  testing::TempDir dir;
  const std::string path = dir.File("m.mesh");
  testing::WriteFileBytes(path, "keep");
  LandscapeOptions o = Small(64, 2, 1, 1.0);
  EXPECT_EQ(GenerateLandscape(o, path, false).code(), absl::StatusCode::kAlreadyExists);
  EXPECT_EQ(testing::ReadFileBytes(path), "keep");
  std::vector<double> fractions;
  ASSERT_TRUE(GenerateLandscape(o, path, true, [&](double f) { fractions.push_back(f); }).ok());
  ASSERT_FALSE(fractions.empty());
  EXPECT_TRUE(std::is_sorted(fractions.begin(), fractions.end()));
  EXPECT_DOUBLE_EQ(fractions.back(), 1.0);
  EXPECT_EQ(testing::ListDir(dir.path()), std::vector<std::string>{"m.mesh"});
}

TEST(Landscape, DefaultReliefIsAFractionOfTheTileWidth) {
  LandscapeOptions o = Small(200, 1, 1, 0);
  o.cell_size = 2;
  EXPECT_DOUBLE_EQ(LandscapeRelief(o), 0.15 * 400);
  TerrainTile tile(o.seed, o.grid, o.cell_size, LandscapeRelief(o));
  double lo = 1e300, hi = -1e300;
  for (uint64_t y = 0; y <= o.grid; y += 4) {
    for (uint64_t x = 0; x <= o.grid; x += 4) {
      lo = std::min(lo, tile.Height(x, y));
      hi = std::max(hi, tile.Height(x, y));
    }
  }
  EXPECT_GT(hi - lo, 0.3 * LandscapeRelief(o));
  EXPECT_LT(hi - lo, 3.0 * LandscapeRelief(o));
}

}  // namespace
}  // namespace mortar::mesh
