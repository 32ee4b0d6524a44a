// ReadStl: ascii and binary detection, welding, multiple solids, size checks and errors.
#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <limits>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "mesh/convert.h"
#include "tests/mesh/convert_test_util.h"

namespace mortar::mesh {
namespace {

using convert_test::Coords;
using convert_test::Ids;
using convert_test::Invalid;
using convert_test::Put;
using convert_test::WriteTemp;

using Triangle = std::array<float, 9>;

const std::vector<Triangle> kTwoTriangles = {{0, 0, 0, 1, 0, 0, 0, 1, 0},
                                             {1, 0, 0, 1, 1, 0, 0, 1, 0}};

// A binary STL; the header is padded (or cut) to 80 bytes, normals are deliberately wrong.
std::string BinaryStl(const std::vector<Triangle>& triangles, std::string header = "binary") {
  header.resize(80, ' ');
  std::string out = header;
  Put(&out, static_cast<uint32_t>(triangles.size()));
  for (const Triangle& t : triangles) {
    for (float n : {0.3f, -7.0f, std::numeric_limits<float>::quiet_NaN()}) Put(&out, n);
    for (float c : t) Put(&out, c);
    Put(&out, static_cast<uint16_t>(0xBEEF));
  }
  return out;
}

std::string AsciiFacet(const Triangle& t, const std::string& eol = "\n") {
  std::string s = "  facet normal 0 0 1" + eol + "    outer loop" + eol;
  for (int v = 0; v < 3; ++v) {
    s += absl::StrCat("      vertex ", t[3 * v], " ", t[3 * v + 1], " ", t[3 * v + 2], eol);
  }
  return s + "    endloop" + eol + "  endfacet" + eol;
}

std::string AsciiStl(const std::vector<Triangle>& triangles, const std::string& name = "part") {
  std::string s = "solid " + name + "\n";
  for (const Triangle& t : triangles) s += AsciiFacet(t);
  return s + "endsolid " + name + "\n";
}

absl::StatusOr<MeshData> Stl(const std::string& bytes) {
  testing::TempDir dir;
  return ReadStl(WriteTemp(dir, "part.stl", bytes));
}

TEST(ConvertStl, AsciiWeldsSharedCornersInFirstAppearanceOrder) {
  auto mesh = Stl(AsciiStl(kTwoTriangles));
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  EXPECT_EQ(mesh->xyz, Coords({0, 0, 0, 1, 0, 0, 0, 1, 0, 1, 1, 0}));
  EXPECT_EQ(mesh->facets, Ids({0, 1, 2, 1, 3, 2}));
}

TEST(ConvertStl, BinaryWeldsAndIgnoresNormalsAndAttributes) {
  auto mesh = Stl(BinaryStl(kTwoTriangles));
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  EXPECT_EQ(mesh->xyz, Coords({0, 0, 0, 1, 0, 0, 0, 1, 0, 1, 1, 0}));
  EXPECT_EQ(mesh->facets, Ids({0, 1, 2, 1, 3, 2}));
}

TEST(ConvertStl, BinaryWhoseHeaderStartsWithSolidIsReadAsBinary) {
  for (const std::string& header : {std::string("solid exported by CAD"), std::string("solid"),
                                    std::string("  SOLID x\nfacet normal 0 0 0\n")}) {
    auto mesh = Stl(BinaryStl(kTwoTriangles, header));
    ASSERT_TRUE(mesh.ok()) << mesh.status();
    EXPECT_EQ(mesh->facets, Ids({0, 1, 2, 1, 3, 2}));
  }
}

TEST(ConvertStl, WeldingIsBitExact) {
  const float next = std::nextafter(1.0f, 2.0f);
  const std::vector<Triangle> tris = {
      {0, 0, 0, 1, 0, 0, 0, 1, 0}, {-0.0f, 0, 0, next, 0, 0, 0, 1, 0}, {0, 0, 0, 1, 0, 0, 0, 1, 0}};
  for (const std::string& bytes : {BinaryStl(tris), AsciiStl({tris[0], tris[2]})}) {
    auto mesh = Stl(bytes);
    ASSERT_TRUE(mesh.ok()) << mesh.status();
    if (mesh->facet_count() == 3) {
      EXPECT_EQ(mesh->vertex_count(), 5u);  // -0.0 and nextafter(1) are vertices of their own
      EXPECT_EQ(mesh->facets, Ids({0, 1, 2, 3, 4, 2, 0, 1, 2}));
    } else {
      EXPECT_EQ(mesh->facets, Ids({0, 1, 2, 0, 1, 2}));
    }
  }
}

TEST(ConvertStl, WeldsLargeGridsWithSharedCorners) {
  constexpr int kSide = 300;
  std::vector<Triangle> tris;
  for (int j = 0; j < kSide; ++j) {
    for (int i = 0; i < kSide; ++i) {
      const float x = static_cast<float>(i), y = static_cast<float>(j);
      tris.push_back({x, y, 0, x + 1, y, 0, x + 1, y + 1, 0});
      tris.push_back({x, y, 0, x + 1, y + 1, 0, x, y + 1, 0});
    }
  }
  for (int k = 0; k < 2; ++k) {
    auto mesh = Stl(k == 0 ? BinaryStl(tris) : AsciiStl(tris));
    ASSERT_TRUE(mesh.ok()) << mesh.status();
    EXPECT_EQ(mesh->vertex_count(), uint64_t{kSide + 1} * (kSide + 1));
    EXPECT_EQ(mesh->facet_count(), tris.size());
    EXPECT_EQ(mesh->facets[3], 0u);  // the second triangle reuses the first corner
  }
}

TEST(ConvertStl, AsciiAcceptsSeveralSolidsUppercaseCrlfAndLongLoops) {
  std::string text = "\xEF\xBB\xBFsolid first one\r\n" + AsciiFacet(kTwoTriangles[0], "\r\n") +
                     "endsolid first one\r\n\r\n"
                     "SOLID\n FACET NORMAL nan nan nan\n OUTER LOOP\n VERTEX 1 0 0\n"
                     " vertex 1e0 1.0 +0\n vertex 0 1 0\n vertex 0 2 0\n ENDLOOP\n ENDFACET\n"
                     "ENDSOLID\n";
  auto mesh = Stl(text);
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  EXPECT_EQ(mesh->vertex_count(), 5u);
  EXPECT_EQ(mesh->facets, Ids({0, 1, 2, 1, 3, 2, 1, 2, 4}));
}

TEST(ConvertStl, EmptySolidsAreValidEmptyMeshes) {
  for (const std::string& bytes : {std::string("solid empty\nendsolid empty\n"), BinaryStl({})}) {
    auto mesh = Stl(bytes);
    ASSERT_TRUE(mesh.ok()) << mesh.status();
    EXPECT_EQ(mesh->facet_count(), 0u);
    EXPECT_EQ(mesh->vertex_count(), 0u);
  }
}

TEST(ConvertStl, BinaryOfTheWrongSizeNamesExpectedAndActualSizes) {
  std::string bytes = BinaryStl(kTwoTriangles);
  bytes.resize(bytes.size() - 50);
  EXPECT_TRUE(Invalid(Stl(bytes), {"part.stl", "2 triangles", "184 bytes", "it is 134 bytes"}));
  bytes = BinaryStl(kTwoTriangles, "solid but really binary");
  bytes += "xx";
  EXPECT_TRUE(Invalid(Stl(bytes), {"size mismatch", "184 bytes", "it is 186 bytes"}));
  bytes = BinaryStl(kTwoTriangles);
  bytes[80] = bytes[81] = bytes[82] = bytes[83] = '\xff';
  EXPECT_TRUE(Invalid(Stl(bytes), {"4294967295 triangles", "214748364834 bytes"}));
}

TEST(ConvertStl, BinaryNonFiniteVertexNamesTriangleAndOffset) {
  std::vector<Triangle> tris = kTwoTriangles;
  tris[1][4] = std::numeric_limits<float>::infinity();
  EXPECT_TRUE(Invalid(Stl(BinaryStl(tris)),
                      {"offset 158", "vertex 1 of triangle 1 has a non-finite coordinate"}));
}

TEST(ConvertStl, AsciiErrorsNameTheLine) {
  const std::string facet = AsciiFacet(kTwoTriangles[0]);
  struct Case {
    std::string text;
    std::vector<std::string> fragments;
  };
  const std::vector<Case> cases = {
      {"solid a\n" + facet, {"part.stl:8:", "file ends inside a solid (no 'endsolid')"}},
      {"solid a\n" + facet + facet.substr(0, 40), {"file ends inside facet 1"}},
      {"solid a\n  facet normal 0 0 1\n outer loop\n vertex 0 0 0\n vertex 1 0 0\n vertex 0 1 0\n"
       " endfacet\n",
       {"part.stl:7:", "expected 'vertex' or 'endloop', found 'endfacet'"}},
      {"solid a\n facet normal 0 0 1\n vertex 0 0 0\n", {"part.stl:3:", "expected 'outer loop'"}},
      {"solid a\n facet normal 0 0 1\n outer loop\n vertex 0 0 0\n vertex 1 0 0\n endloop\n",
       {"part.stl:6:", "facet 0 has 2 vertices, at least 3 needed"}},
      {"solid a\n facet normal 0 0 1\n outer loop\n vertex 0 0 0\n vertex 1 0,5 0\n",
       {"part.stl:5:", "malformed number '0,5'"}},
      {"solid a\n facet normal 0 0 1\n outer loop\n vertex 0 0 0\n vertex 1 nan 0\n",
       {"part.stl:5:", "vertex 1 of facet 0 has a non-finite coordinate 'nan'"}},
      {"solid a\n facet normal 0 0 1\n outer loop\n vertex 0 0\n",
       {"part.stl:4:", "vertex has 2 coordinates"}},
      {"solid a\n" + facet + "facet\nendsolid\n", {"part.stl:10:", "expected 'outer loop'"}},
      {"solid a\nendsolid a\nfacet normal 1 0 0\n", {"part.stl:3:", "expected 'solid'"}},
      {"solid a\n vertex 0 0 0\n", {"part.stl:2:", "expected 'facet' or 'endsolid'"}},
      {"solid a\n facet normal 0 0 1\n outer loop\n vertex 0 0 0\n vertex 1 0 0\n vertex 0 1 0\n"
       " endloop\n endloop\n",
       {"part.stl:8:", "expected 'endfacet'"}},
      {"\n\nsolid\n", {"part.stl:3:", "file ends inside a solid"}},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.text);
    auto mesh = Stl(c.text);
    ASSERT_FALSE(mesh.ok());
    for (const std::string& fragment : c.fragments) {
      EXPECT_TRUE(Invalid(mesh, {fragment}));
    }
  }
}

TEST(ConvertStl, RejectsFilesThatAreNeitherAsciiNorBinary) {
  EXPECT_TRUE(Invalid(Stl(""), {"part.stl: empty file"}));
  EXPECT_TRUE(Invalid(Stl("hello"), {"not an STL file", "5 bytes"}));
  EXPECT_TRUE(Invalid(Stl(std::string("solid\0\0\0", 8)), {"not an STL file"}));
  testing::TempDir dir;
  EXPECT_EQ(ReadStl(dir.File("gone.stl")).status().code(), absl::StatusCode::kNotFound);
}

}  // namespace
}  // namespace mortar::mesh
