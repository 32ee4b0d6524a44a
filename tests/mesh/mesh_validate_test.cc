#include "mesh/mesh_validate.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <limits>

#include "absl/strings/str_cat.h"
#include "mesh/landscape.h"
#include "mesh/mesh_writer.h"
#include "tests/common/test_support.h"

namespace mortar::mesh {
namespace {

// Four vertices (one unused), three facets (one degenerate: a repeated vertex).
MeshData SmallMesh() {
  return MeshData{{0, 0, 0, 2, 0, 1, 0, 3, 0, -5, 7, 9}, {0, 1, 2, 2, 1, 0, 0, 1, 1}};
}

std::string WriteSmall(const testing::TempDir& dir, uint32_t width = 4) {
  const std::string path = dir.File("m.mesh");
  absl::Status st = WriteMesh(path, SmallMesh(), true, width);
  EXPECT_TRUE(st.ok()) << st;
  return path;
}

// Overwrites `size` bytes at `offset` of the file.
void Patch(const std::string& path, uint64_t offset, const void* data, size_t size) {
  std::string bytes = testing::ReadFileBytes(path);
  ASSERT_LE(offset + size, bytes.size());
  std::memcpy(bytes.data() + offset, data, size);
  testing::WriteFileBytes(path, bytes);
}

std::string Message(const std::string& path) {
  auto stats = CheckMesh(path);
  EXPECT_FALSE(stats.ok());
  EXPECT_EQ(stats.status().code(), absl::StatusCode::kInvalidArgument) << stats.status();
  return std::string(stats.status().message());
}

TEST(MeshValidate, AcceptsAGoodMeshAndGathersStatistics) {
  testing::TempDir dir;
  const std::string path = WriteSmall(dir);
  MeshCheckOptions options;
  options.statistics = true;
  auto stats = CheckMesh(path, options);
  ASSERT_TRUE(stats.ok()) << stats.status();
  EXPECT_EQ(stats->vertex_count, 4u);
  EXPECT_EQ(stats->facet_count, 3u);
  EXPECT_EQ(stats->index_bytes, 4u);
  EXPECT_EQ(stats->file_bytes, 64u + 96u + 36u);
  EXPECT_DOUBLE_EQ(stats->bytes_per_facet(), 196.0 / 3);
  EXPECT_EQ(stats->bbox.min, (std::array<double, 3>{-5, 0, 0}));
  EXPECT_EQ(stats->bbox.max, (std::array<double, 3>{2, 7, 9}));
  ASSERT_TRUE(stats->referenced_bbox.has_value());
  EXPECT_EQ(stats->referenced_bbox->min, (std::array<double, 3>{0, 0, 0}));
  EXPECT_EQ(stats->referenced_bbox->max, (std::array<double, 3>{2, 3, 1}));
  EXPECT_EQ(stats->unreferenced_vertices, 1u);
  EXPECT_EQ(stats->degenerate_facets, 1u);
}

TEST(MeshValidate, PlainCheckSkipsTheExpensiveStatistics) {
  testing::TempDir dir;
  auto stats = CheckMesh(WriteSmall(dir));
  ASSERT_TRUE(stats.ok()) << stats.status();
  EXPECT_FALSE(stats->degenerate_facets.has_value());
  EXPECT_FALSE(stats->unreferenced_vertices.has_value());
  EXPECT_EQ(stats->bbox.max[2], 9);
}

TEST(MeshValidate, CountsCollinearFacetsAsDegenerateInDoublePrecision) {
  testing::TempDir dir;
  const std::string path = dir.File("c.mesh");
  // Collinear at UTM scale, and a sliver 1e-6 m wide that is not degenerate.
  MeshData mesh{
      {500000, 4500000, 0, 500001, 4500001, 0, 500002, 4500002, 0, 500002, 4500002.000001, 0},
      {0, 1, 2, 0, 1, 3}};
  ASSERT_TRUE(WriteMesh(path, mesh, false).ok());
  MeshCheckOptions options;
  options.statistics = true;
  options.max_bitmap_bytes = 0;  // too small for the referenced-vertex bitmap
  auto stats = CheckMesh(path, options);
  ASSERT_TRUE(stats.ok()) << stats.status();
  EXPECT_EQ(stats->degenerate_facets, 1u);
  EXPECT_FALSE(stats->unreferenced_vertices.has_value());
}

TEST(MeshValidate, NamesTheOffsetFacetAndCornerOfAnIndexOutOfRange) {
  for (uint32_t width : {4u, 8u}) {
    testing::TempDir dir;
    const std::string path = WriteSmall(dir, width);
    // Facet 1 corner 2 starts at 64 + 4·24 + 3·width + 2·width.
    const uint64_t offset = 64 + 96 + 5 * width;
    const uint64_t bad = 99;
    Patch(path, offset, &bad, width);
    EXPECT_EQ(Message(path), absl::StrCat(path, ": offset ", offset,
                                          ": facet 1 vertex 2 is 99, but the mesh has 4 vertices"));
  }
}

TEST(MeshValidate, AnIndexEqualToTheVertexCountIsOutOfRange) {
  testing::TempDir dir;
  const std::string path = WriteSmall(dir);
  const uint32_t bad = 4;
  Patch(path, 64 + 96 + 8 * 4, &bad, 4);
  EXPECT_NE(Message(path).find("offset 192: facet 2 vertex 2 is 4"), std::string::npos);
}

TEST(MeshValidate, NamesTheOffsetVertexAndAxisOfANonFiniteCoordinate) {
  struct Case {
    uint64_t vertex;
    int axis;
    double value;
    const char* text;
  };
  for (const Case& c :
       {Case{2, 1, std::nan(""), "nan"}, Case{0, 0, std::numeric_limits<double>::infinity(), "inf"},
        Case{3, 2, -std::numeric_limits<double>::infinity(), "-inf"}}) {
    testing::TempDir dir;
    const std::string path = WriteSmall(dir);
    const uint64_t offset = 64 + 24 * c.vertex + 8 * c.axis;
    Patch(path, offset, &c.value, 8);
    EXPECT_EQ(Message(path),
              absl::StrCat(path, ": offset ", offset, ": vertex ", c.vertex, " coordinate ",
                           std::string(1, "xyz"[c.axis]), " is ", c.text));
  }
}

TEST(MeshValidate, ReportsTheFirstDefectInFileOrder) {
  testing::TempDir dir;
  const std::string path = WriteSmall(dir);
  const uint32_t bad_index = 1000;
  Patch(path, 64 + 96, &bad_index, 4);
  const double nan = std::nan("");
  Patch(path, 64 + 24 * 3 + 16, &nan, 8);
  EXPECT_NE(Message(path).find("vertex 3 coordinate z is nan"), std::string::npos);
}

TEST(MeshValidate, RejectsTruncatedPaddedAndForeignFiles) {
  testing::TempDir dir;
  const std::string path = WriteSmall(dir);
  const std::string good = testing::ReadFileBytes(path);

  testing::WriteFileBytes(path, good.substr(0, good.size() - 1));
  std::string m = Message(path);
  EXPECT_NE(m.find("truncated by 1 bytes"), std::string::npos) << m;

  testing::WriteFileBytes(path, good + std::string(5, '\0'));
  m = Message(path);
  EXPECT_NE(m.find("padded by 5 bytes"), std::string::npos) << m;

  std::string magic = good;
  magic[3] = 'X';
  testing::WriteFileBytes(path, magic);
  m = Message(path);
  EXPECT_NE(m.find("offset 0: wrong magic"), std::string::npos) << m;

  testing::WriteFileBytes(path, good.substr(0, 10));
  m = Message(path);
  EXPECT_NE(m.find("shorter than the 64-byte"), std::string::npos) << m;

  EXPECT_FALSE(CheckMesh(dir.File("missing.mesh")).ok());
}

TEST(MeshValidate, AcceptsAnEmptyMesh) {
  testing::TempDir dir;
  const std::string path = dir.File("e.mesh");
  ASSERT_TRUE(WriteMesh(path, MeshData{}, false).ok());
  MeshCheckOptions options;
  options.statistics = true;
  auto stats = CheckMesh(path, options);
  ASSERT_TRUE(stats.ok()) << stats.status();
  EXPECT_TRUE(stats->bbox.empty());
  EXPECT_EQ(stats->bytes_per_facet(), 0);
  EXPECT_EQ(stats->unreferenced_vertices, 0u);
}

TEST(MeshValidate, GeneratedLandscapeIsValidWithEveryVertexUsedAndNoDegenerateFacets) {
  testing::TempDir dir;
  LandscapeOptions o;
  o.grid = 48;
  o.tiles_x = 2;
  o.tiles_y = 3;
  o.vegetation = 1.5;
  o.origin = {500000, 4500000, 0};
  const std::string path = dir.File("l.mesh");
  ASSERT_TRUE(GenerateLandscape(o, path, false).ok());
  MeshCheckOptions options;
  options.statistics = true;
  std::vector<double> fractions;
  options.progress = [&](double f) { fractions.push_back(f); };
  auto stats = CheckMesh(path, options);
  ASSERT_TRUE(stats.ok()) << stats.status();
  const LandscapeCounts c = CountLandscape(o);
  EXPECT_EQ(stats->facet_count, c.facets);
  EXPECT_EQ(stats->file_bytes, c.file_bytes);
  EXPECT_EQ(stats->degenerate_facets, 0u);
  EXPECT_EQ(stats->unreferenced_vertices, 0u);
  EXPECT_EQ(stats->referenced_bbox->min, stats->bbox.min);
  EXPECT_EQ(stats->referenced_bbox->max, stats->bbox.max);
  EXPECT_LE(stats->bbox.min[0], 500000);  // plants at the edge may lean past the terrain
  EXPECT_GT(stats->bbox.min[0], 500000 - 10);
  EXPECT_GE(stats->bbox.max[0], 500000 + 96);
  ASSERT_FALSE(fractions.empty());
  EXPECT_DOUBLE_EQ(fractions.back(), 1.0);
}

}  // namespace
}  // namespace mortar::mesh
