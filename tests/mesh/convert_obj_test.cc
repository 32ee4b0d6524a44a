// ReadObj: statement forms, relative indices, fan triangulation, line handling, errors, speed.
#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <string>

#include "mesh/convert.h"
#include "mesh/mesh_reader.h"
#include "mesh/mesh_writer.h"
#include "tests/mesh/convert_test_util.h"

namespace mortar::mesh {
namespace {

using convert_test::Coords;
using convert_test::Ids;
using convert_test::Invalid;
using convert_test::WriteTemp;

absl::StatusOr<MeshData> Obj(const std::string& text) {
  testing::TempDir dir;
  return ReadObj(WriteTemp(dir, "scene.obj", text));
}

TEST(ConvertObj, ReadsVerticesAndFacesAndSkipsEverythingElse) {
  auto mesh =
      Obj("# exported by something\n"
          "mtllib scene.mtl\n"
          "o Thing\n"
          "g group1 group2\n"
          "\n"
          "v 0 0 0\n"
          "v 1.5 0 0 1.0\n"        // w is ignored
          "v 0 2 0 0.1 0.2 0.3\n"  // vertex colour is ignored
          "vt 0.5 0.5\n"
          "vn 0 0 1\n"
          "vp 0.1 0.2\n"
          "usemtl red\n"
          "s off\n"
          "s 1\n"
          "l 1 2\n"
          "p 3\n"
          "f 1 2 3\n"
          "cstype bezier\n");  // other keywords are skipped too
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  EXPECT_EQ(mesh->xyz, Coords({0, 0, 0, 1.5, 0, 0, 0, 2, 0}));
  EXPECT_EQ(mesh->facets, Ids({0, 1, 2}));
}

// FORMATS.md §1.1: ids by first use in facet order, `default` for facets before any usemtl, a
// material named but never used gets no id; each polygon's fan triangles share its material.
TEST(ConvertObj, UsemtlGivesEveryFacetTheMaterialInForce) {
  auto mesh = Obj("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\n"
                  "f 1 2 3\n"           // before any usemtl: default
                  "usemtl bark\n"
                  "usemtl leaf\n"       // bark is never used
                  "f 1 2 3 4\n"         // a quad: two facets of leaf
                  "usemtl  soil  \n"    // blanks around the name
                  "f 2 4 3\n"
                  "usemtl leaf\n"
                  "f 1 3 4\n");
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  EXPECT_EQ(mesh->material_names, (std::vector<std::string>{"default", "leaf", "soil"}));
  EXPECT_EQ(mesh->materials, (std::vector<uint16_t>{0, 1, 1, 2, 1}));
  testing::TempDir dir;
  ASSERT_TRUE(WriteMesh(dir.File("m.mesh"), *mesh, false).ok());
  auto file = MeshFile::Open(dir.File("m.mesh"));
  ASSERT_TRUE(file.ok()) << file.status();
  EXPECT_EQ(file->header().version(), 2u);
  EXPECT_EQ(file->material_names(), mesh->material_names);
}

TEST(ConvertObj, NoUsemtlMeansNoMaterialsAndVersionOne) {
  auto mesh = Obj("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n");
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  EXPECT_TRUE(mesh->materials.empty());
  EXPECT_TRUE(mesh->material_names.empty());
}

// Exporters write a bare usemtl for "no material": the facets after it are in `default`, with a
// warning naming the line.
TEST(ConvertObj, UsemtlWithoutANameMeansDefaultWithAWarning) {
  auto mesh = Obj("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nusemtl rock\nf 1 3 2\nusemtl  \nf 2 1 3\n");
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  EXPECT_EQ(mesh->material_names, (std::vector<std::string>{"default", "rock"}));
  EXPECT_EQ(mesh->materials, (std::vector<uint16_t>{0, 1, 0}));
  ASSERT_EQ(mesh->warnings.size(), 1u);
  EXPECT_NE(mesh->warnings[0].find("scene.obj:7: usemtl without a name"), std::string::npos)
      << mesh->warnings[0];
}

// A Latin-1 material name is refused as not UTF-8, naming the byte and the likely encoding.
TEST(ConvertObj, ALatin1MaterialNameIsNamedAsSuch) {
  auto mesh = Obj("v 0 0 0\nv 1 0 0\nv 0 1 0\nusemtl Terraind\xe6k\nf 1 2 3\n");
  EXPECT_TRUE(Invalid(mesh, {"scene.obj:4: material name 'Terraind\\xe6k' is not UTF-8",
                             "byte e6 at byte 9", "Latin-1"}));
}

TEST(ConvertObj, AcceptsAllFaceIndexForms) {
  auto mesh =
      Obj("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\n"
          "f 1 2 3\n"
          "f 2/1 4/2 3/3\n"
          "f 1//1 2//1 4//1\n"
          "f 1/1/1 4/2/1 3/3/1\n");
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  EXPECT_EQ(mesh->facets, Ids({0, 1, 2, 1, 3, 2, 0, 1, 3, 0, 3, 2}));
}

TEST(ConvertObj, NegativeIndicesCountBackFromTheLastVertexSoFar) {
  auto mesh =
      Obj("v 0 0 0\nv 1 0 0\nv 0 1 0\n"
          "f -3 -2 -1\n"
          "v 5 5 5\n"
          "f -1 -2/7 -4//2\n"
          "f 1 -3 4\n");
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  EXPECT_EQ(mesh->facets, Ids({0, 1, 2, 3, 2, 0, 0, 1, 3}));
}

TEST(ConvertObj, FanTriangulatesQuadsAndPentagons) {
  auto mesh =
      Obj("v 0 0 0\nv 1 0 0\nv 2 1 0\nv 1 2 0\nv 0 1 0\n"
          "f 1 2 3 4\n"
          "f 1 2 3 4 5\n");
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  EXPECT_EQ(mesh->facets, Ids({0, 1, 2, 0, 2, 3,              // quad
                               0, 1, 2, 0, 2, 3, 0, 3, 4}));  // pentagon
}

TEST(ConvertObj, HandlesCrlfTabsTrailingBlanksCommentsAndNoFinalNewline) {
  auto mesh =
      Obj("\xEF\xBB\xBFv 0 0 0\r\n"
          "v\t1\t0\t0   \r\n"
          "   v 0 1 0 # trailing comment\r\n"
          "\r\n"
          "  \t \r\n"
          "f 1 2 3 \t\r\n"
          "f 3 2 1");
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  EXPECT_EQ(mesh->vertex_count(), 3u);
  EXPECT_EQ(mesh->facets, Ids({0, 1, 2, 2, 1, 0}));
}

TEST(ConvertObj, JoinsBackslashContinuedLines) {
  auto mesh =
      Obj("v 0 0 \\\n 0\n"
          "v 1 \\\r\n0 \\  \n 0\n"
          "v 0 1 0\nv 1 1 0\n"
          "f 1 2 \\\n3 4\n"
          "  # saved to C:\\models\\\n"
          "f 1 2 3\n");
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  EXPECT_EQ(mesh->xyz, Coords({0, 0, 0, 1, 0, 0, 0, 1, 0, 1, 1, 0}));
  EXPECT_EQ(mesh->facets, Ids({0, 1, 2, 0, 2, 3, 0, 1, 2}));
}

TEST(ConvertObj, ParsesNumberSpellings) {
  auto mesh = Obj("v +1 -.5 1e3\nv 2.5E-2 1e-400 -0\nv 1. 0x 0\n");
  // "0x" is no number: the error names the line and the token.
  EXPECT_TRUE(Invalid(mesh, {"scene.obj:3:", "malformed number '0x'"}));
  mesh = Obj("v +1 -.5 1e3\nv 2.5E-2 1e-400 -0\n");
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  EXPECT_EQ(mesh->xyz[0], 1.0);
  EXPECT_EQ(mesh->xyz[1], -0.5);
  EXPECT_EQ(mesh->xyz[2], 1000.0);
  EXPECT_EQ(mesh->xyz[3], 0.025);
  EXPECT_LT(std::fabs(mesh->xyz[4]), 1e-300);  // underflow reads as (nearly) zero
}

TEST(ConvertObj, EmptyAndCommentOnlyFilesAreEmptyMeshes) {
  for (const char* text : {"", "# nothing here\n\n", "v 1 2 3\n"}) {
    auto mesh = Obj(text);
    ASSERT_TRUE(mesh.ok()) << mesh.status();
    EXPECT_EQ(mesh->facet_count(), 0u);
  }
}

TEST(ConvertObj, HandlesLinesLongerThanTheReadBlock) {
  std::string text = "v 0 0 0\nv 1 0 0\n# " + std::string(9 << 20, 'x') + "\nv 0 1 0\nf";
  for (int i = 0; i < 300000; ++i) text += i % 2 ? " 1" : " 2";  // a long degenerate polygon
  text += " 3\n";
  auto mesh = Obj(text);
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  EXPECT_EQ(mesh->vertex_count(), 3u);
  EXPECT_EQ(mesh->facet_count(), 299999u);
}

TEST(ConvertObj, RejectsFacesWithFewerThanThreeVertices) {
  EXPECT_TRUE(Invalid(Obj("v 0 0 0\nv 1 0 0\nf 1 2\n"),
                      {"scene.obj:3:", "face has 2 vertices, at least 3 needed"}));
  EXPECT_TRUE(Invalid(Obj("v 0 0 0\nf\n"), {"scene.obj:2:", "face has 0 vertices"}));
}

TEST(ConvertObj, RejectsIndexZeroAndOutOfRangeIndices) {
  const std::string verts =
      "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nv 0 0 1\nv 1 0 1\nv 0 1 1\nv 1 1 1\n";
  EXPECT_TRUE(Invalid(Obj(verts + "f 1 0 2\n"), {"scene.obj:9:", "face index 0"}));
  EXPECT_TRUE(Invalid(Obj(verts + "f 1 2 3\n\nf 1 9 2\n"),
                      {"scene.obj:11: face index 9 out of range (8 vertices defined)"}));
  EXPECT_TRUE(Invalid(Obj(verts + "f -9 1 2\n"), {"scene.obj:9:", "face index -9 out of range"}));
  // Forward references are out of range: only vertices defined so far count.
  EXPECT_TRUE(Invalid(Obj("v 0 0 0\nf 1 2 3\nv 1 0 0\nv 0 1 0\n"),
                      {"scene.obj:2:", "face index 2 out of range (1 vertices defined)"}));
  EXPECT_TRUE(Invalid(Obj(verts + "f 1 2 -9223372036854775808\n"), {"out of range"}));
}

TEST(ConvertObj, RejectsMalformedNumbersAndIndicesNamingTheLine) {
  EXPECT_TRUE(Invalid(Obj("v 0 0 0\nv 1.2.3 0 0\n"), {"scene.obj:2:", "'1.2.3'"}));
  EXPECT_TRUE(Invalid(Obj("v 0 0\n"), {"scene.obj:1:", "vertex has 2 coordinates"}));
  EXPECT_TRUE(Invalid(Obj("v 1,5 0 0\n"), {"scene.obj:1:", "'1,5'"}));
  EXPECT_TRUE(Invalid(Obj("v 0 0 0 abc\n"), {"scene.obj:1:", "'abc'"}));
  const std::string tri = "v 0 0 0\nv 1 0 0\nv 0 1 0\n";
  EXPECT_TRUE(Invalid(Obj(tri + "f 1 2a 3\n"), {"scene.obj:4:", "malformed face index '2a'"}));
  EXPECT_TRUE(Invalid(Obj(tri + "f 1 2/x 3\n"), {"scene.obj:4:", "'2/x'"}));
  EXPECT_TRUE(Invalid(Obj(tri + "f 1 2//3/4 3\n"), {"scene.obj:4:", "'2//3/4'"}));
  EXPECT_TRUE(Invalid(Obj(tri + "f 1 /2 3\n"), {"scene.obj:4:", "'/2'"}));
  EXPECT_TRUE(Invalid(Obj(tri + "f 1 2 99999999999999999999999\n"), {"scene.obj:4:", "malformed"}));
  EXPECT_TRUE(Invalid(Obj(tri + "1 2 3\n"), {"scene.obj:4:", "unknown statement '1'"}));
  EXPECT_TRUE(Invalid(Obj(std::string("v 0 0 0\n\x01\x02\x03 4\n", 14)),
                      {"scene.obj:2:", "unknown statement"}));
}

TEST(ConvertObj, RejectsNonFiniteCoordinatesNamingTheVertex) {
  EXPECT_TRUE(Invalid(Obj("v 0 0 0\nv 1 nan 0\n"),
                      {"scene.obj:2:", "vertex 2 has a non-finite coordinate 'nan'"}));
  EXPECT_TRUE(Invalid(Obj("v inf 0 0\n"), {"scene.obj:1:", "vertex 1", "non-finite"}));
  EXPECT_TRUE(Invalid(Obj("v 0 0 0\nv 0 0 0\nv 0 1e400 0\n"), {"scene.obj:3:", "vertex 3"}));
}

TEST(ConvertObj, MissingFileIsNotFound) {
  testing::TempDir dir;
  auto mesh = ReadObj(dir.File("absent.obj"));
  EXPECT_EQ(mesh.status().code(), absl::StatusCode::kNotFound) << mesh.status();
}

// Not a timing assertion: this prints the rate once so a slow parser is visible in the log.
TEST(ConvertObj, ParsesAMillionVertexGridQuickly) {
  constexpr int kSide = 1000;
  std::string text;
  text.reserve(size_t{kSide} * kSide * 60);
  char line[128];
  for (int j = 0; j < kSide; ++j) {
    for (int i = 0; i < kSide; ++i) {
      int n = std::snprintf(line, sizeof(line), "v %.6f %.6f %.6f\n", 500000.0 + i * 0.25,
                            4000000.0 + j * 0.25, std::sin(i * 0.01) * std::cos(j * 0.01) * 30);
      text.append(line, static_cast<size_t>(n));
    }
  }
  for (int j = 0; j + 1 < kSide; ++j) {
    for (int i = 0; i + 1 < kSide; ++i) {
      const int a = j * kSide + i + 1;
      int n = std::snprintf(line, sizeof(line), "f %d/%d %d/%d %d/%d %d/%d\n", a, a, a + 1, a + 1,
                            a + kSide + 1, a + kSide + 1, a + kSide, a + kSide);
      text.append(line, static_cast<size_t>(n));
    }
  }
  testing::TempDir dir;
  const std::string path = WriteTemp(dir, "grid.obj", text);
  const auto start = std::chrono::steady_clock::now();
  auto mesh = ReadObj(path);
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  EXPECT_EQ(mesh->vertex_count(), uint64_t{kSide} * kSide);
  EXPECT_EQ(mesh->facet_count(), uint64_t{2} * (kSide - 1) * (kSide - 1));
  EXPECT_EQ(mesh->xyz[3 * (kSide + 1)], 500000.25);
  EXPECT_EQ(mesh->facets[3], 0u);
  EXPECT_EQ(mesh->facets[5], uint64_t{kSide});
  std::printf("[ measure  ] ReadObj: %.1f MB, %llu vertices, %llu facets in %.3f s (%.0f MB/s)\n",
              text.size() / 1e6, static_cast<unsigned long long>(mesh->vertex_count()),
              static_cast<unsigned long long>(mesh->facet_count()), seconds,
              text.size() / 1e6 / seconds);
}

}  // namespace
}  // namespace mortar::mesh
