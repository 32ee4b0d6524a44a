// ReadPly: all three formats, every scalar type, skipped properties and elements, errors.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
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

constexpr const char* kScalarTypes[] = {"char",  "uchar",  "short",   "ushort", "int",   "uint",
                                        "float", "double", "int8",    "uint8",  "int16", "uint16",
                                        "int32", "uint32", "float32", "float64"};
constexpr const char* kIntegerTypes[] = {"char", "uchar", "short", "ushort", "int",   "uint",
                                         "int8", "uint8", "int16", "uint16", "int32", "uint32"};

// A property; a non-empty count_type makes it a list of `type`.
struct Prop {
  std::string type;
  std::string name;
  std::string count_type;
};
// Each row holds an instance's values in property order; a list contributes its count, then
// its items.
struct Elem {
  std::string name;
  std::vector<Prop> props;
  std::vector<std::vector<double>> rows;
};

void Encode(const std::string& type, double v, const std::string& format, std::string* out) {
  if (format == "ascii") {
    char text[64];
    std::snprintf(text, sizeof(text), "%.17g ", v);
    *out += text;
    return;
  }
  const bool big = format == "binary_big_endian";
  const std::string t = type;
  if (t == "char" || t == "int8") return Put(out, static_cast<int8_t>(v), big);
  if (t == "uchar" || t == "uint8") return Put(out, static_cast<uint8_t>(v), big);
  if (t == "short" || t == "int16") return Put(out, static_cast<int16_t>(v), big);
  if (t == "ushort" || t == "uint16") return Put(out, static_cast<uint16_t>(v), big);
  if (t == "int" || t == "int32") return Put(out, static_cast<int32_t>(v), big);
  if (t == "uint" || t == "uint32") return Put(out, static_cast<uint32_t>(v), big);
  if (t == "float" || t == "float32") return Put(out, static_cast<float>(v), big);
  ASSERT_TRUE(t == "double" || t == "float64") << t;
  Put(out, v, big);
}

// The header text for `elems` with the counts given (or the row counts).
std::string MakeHeader(const std::string& format, const std::vector<Elem>& elems,
                       const std::string& eol = "\n") {
  std::string h = "ply" + eol + "format " + format + " 1.0" + eol + "comment made by a test" + eol +
                  "obj_info anything at all" + eol;
  for (const Elem& e : elems) {
    h += absl::StrCat("element ", e.name, " ", e.rows.size(), eol);
    for (const Prop& p : e.props) {
      h += p.count_type.empty()
               ? absl::StrCat("property ", p.type, " ", p.name, eol)
               : absl::StrCat("property list ", p.count_type, " ", p.type, " ", p.name, eol);
    }
  }
  return h + "end_header" + eol;
}

std::string MakeBody(const std::string& format, const std::vector<Elem>& elems) {
  std::string body;
  for (const Elem& e : elems) {
    for (const std::vector<double>& row : e.rows) {
      size_t k = 0;
      for (const Prop& p : e.props) {
        if (p.count_type.empty()) {
          Encode(p.type, row.at(k++), format, &body);
          continue;
        }
        const double n = row.at(k++);
        Encode(p.count_type, n, format, &body);
        for (int i = 0; i < static_cast<int>(n); ++i) Encode(p.type, row.at(k++), format, &body);
      }
      if (format == "ascii") body += "\n";
    }
  }
  return body;
}

std::string MakePly(const std::string& format, const std::vector<Elem>& elems) {
  return MakeHeader(format, elems) + MakeBody(format, elems);
}

absl::StatusOr<MeshData> Ply(const std::string& bytes) {
  testing::TempDir dir;
  return ReadPly(WriteTemp(dir, "mesh.ply", bytes));
}

Elem Vertices(const std::string& type, std::vector<std::vector<double>> rows) {
  return {"vertex", {{type, "x", ""}, {type, "y", ""}, {type, "z", ""}}, std::move(rows)};
}
Elem Faces(std::vector<std::vector<double>> rows, const std::string& count_type = "uchar",
           const std::string& item_type = "int") {
  return {"face", {{item_type, "vertex_indices", count_type}}, std::move(rows)};
}

const std::vector<std::vector<double>> kSquare = {{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0}};

class ConvertPlyFormatTest : public ::testing::TestWithParam<std::string> {};
INSTANTIATE_TEST_SUITE_P(AllFormats, ConvertPlyFormatTest,
                         ::testing::Values("ascii", "binary_little_endian", "binary_big_endian"));

TEST_P(ConvertPlyFormatTest, SkipsOtherPropertiesAndElementsAndFanTriangulates) {
  const std::string format = GetParam();
  Elem material{"material", {{"float", "shine", ""}, {"int", "ids", "uchar"}}, {{0.5, 2, 7, 8}}};
  Elem vertex{"vertex",
              {{"float", "nx", ""},
               {"float", "x", ""},
               {"double", "y", ""},
               {"int", "names", "ushort"},
               {"short", "z", ""},
               {"uchar", "red", ""},
               {"float32", "confidence", ""}},
              {{0, 0.5, 1e-3, 2, 4, 5, -7, 255, 1},
               {0, 1, 2.25, 0, 8, 9, 0.5},
               {1, 2, 3, 1, 6, 4, 1, 0.25},
               {0, 0, 1, 0, 0, 2, 0.75},
               {0, -1, -2, 3, 1, 2, 3, -3, 3, 1}}};
  Elem face{
      "face",
      {{"int", "flags", ""}, {"uint", "vertex_indices", "uchar"}, {"uchar", "texnumber", "ushort"}},
      {{1, 4, 0, 1, 2, 3, 2, 9, 9}, {2, 3, 4, 3, 1, 0}, {3, 5, 0, 1, 2, 3, 4, 1, 200}}};
  Elem edge{"edge",
            {{"int", "vertex1", ""}, {"int", "vertex2", ""}, {"int8", "junk", "uint"}},
            {{0, 1, 3, 1, 2, 3}, {1, 2, 0}}};
  auto mesh = Ply(MakePly(format, {material, vertex, face, edge}));
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  EXPECT_EQ(mesh->xyz, Coords({0.5, 1e-3, -7, 1, 2.25, 8, 2, 3, 4, 0, 1, 0, -1, -2, -3}));
  EXPECT_EQ(mesh->facets, Ids({0, 1, 2, 0, 2, 3,              // quad
                               4, 3, 1,                       // triangle
                               0, 1, 2, 0, 2, 3, 0, 3, 4}));  // pentagon
}

TEST_P(ConvertPlyFormatTest, ReadsCoordinatesOfEveryScalarType) {
  for (const char* type : kScalarTypes) {
    SCOPED_TRACE(type);
    auto mesh = Ply(MakePly(
        GetParam(), {Vertices(type, {{1, 2, 3}, {4, 5, 6}, {7, 8, 100}}), Faces({{3, 0, 1, 2}})}));
    ASSERT_TRUE(mesh.ok()) << mesh.status();
    EXPECT_EQ(mesh->xyz, Coords({1, 2, 3, 4, 5, 6, 7, 8, 100}));
    EXPECT_EQ(mesh->facets, Ids({0, 1, 2}));
  }
}

TEST_P(ConvertPlyFormatTest, ReadsFaceListsOfEveryIntegerCountAndItemType) {
  for (const char* count_type : kIntegerTypes) {
    for (const char* item_type : kIntegerTypes) {
      SCOPED_TRACE(absl::StrCat(count_type, " ", item_type));
      auto mesh = Ply(MakePly(GetParam(), {Vertices("float", kSquare),
                                           Faces({{4, 3, 2, 1, 0}}, count_type, item_type)}));
      ASSERT_TRUE(mesh.ok()) << mesh.status();
      EXPECT_EQ(mesh->facets, Ids({3, 2, 1, 3, 1, 0}));
    }
  }
}

TEST_P(ConvertPlyFormatTest, AcceptsVertexIndexAliasAndFacesBeforeVertices) {
  Elem face{"face", {{"int", "vertex_index", "uchar"}}, {{3, 0, 1, 2}, {3, 2, 3, 0}}};
  auto mesh = Ply(MakePly(GetParam(), {face, Vertices("double", kSquare)}));
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  EXPECT_EQ(mesh->vertex_count(), 4u);
  EXPECT_EQ(mesh->facets, Ids({0, 1, 2, 2, 3, 0}));
}

TEST_P(ConvertPlyFormatTest, ZeroFacesIsAValidEmptyMesh) {
  auto mesh = Ply(MakePly(GetParam(), {Vertices("float", kSquare), Faces({})}));
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  EXPECT_EQ(mesh->vertex_count(), 4u);
  EXPECT_EQ(mesh->facet_count(), 0u);
}

TEST_P(ConvertPlyFormatTest, RejectsFaceIndexOutOfRangeNamingTheFace) {
  const std::string format = GetParam();
  auto mesh =
      Ply(MakePly(format, {Vertices("float", kSquare), Faces({{3, 0, 1, 2}, {3, 0, 7, 1}})}));
  EXPECT_TRUE(Invalid(mesh, {"mesh.ply", "face 1: vertex index 7 out of range (4 vertices)"}));
  mesh = Ply(MakePly(format, {Vertices("float", kSquare), Faces({{3, 0, -1, 1}})}));
  EXPECT_TRUE(Invalid(mesh, {"face 0: vertex index -1 out of range"}));
  if (format == "ascii") {
    EXPECT_TRUE(Invalid(mesh, {"mesh.ply:16:"}));  // the line holding the face
  } else {
    EXPECT_TRUE(Invalid(mesh, {"offset"}));
  }
}

TEST_P(ConvertPlyFormatTest, RejectsNegativeListCounts) {
  Elem face{"face", {{"int", "vertex_indices", "char"}}, {{3, 0, 1, 2}, {-1}}};
  EXPECT_TRUE(Invalid(Ply(MakePly(GetParam(), {Vertices("float", kSquare), face})),
                      {"negative list count -1 in face 1, property vertex_indices"}));
  Elem other{"other", {{"int", "stuff", "short"}}, {{-3}}};
  EXPECT_TRUE(Invalid(Ply(MakePly(GetParam(), {Vertices("float", kSquare), other, Faces({})})),
                      {"negative list count -3 in other 0"}));
}

TEST_P(ConvertPlyFormatTest, RejectsFacesWithFewerThanThreeVertices) {
  EXPECT_TRUE(Invalid(Ply(MakePly(GetParam(), {Vertices("float", kSquare), Faces({{2, 0, 1}})})),
                      {"face 0 has 2 vertices, at least 3 needed"}));
}

TEST_P(ConvertPlyFormatTest, RejectsNonFiniteCoordinatesNamingTheVertex) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  for (double bad : {nan, inf, -inf}) {
    auto mesh = Ply(MakePly(GetParam(), {Vertices("float", {{0, 0, 0}, {1, bad, 0}, {0, 1, 0}}),
                                         Faces({{3, 0, 1, 2}})}));
    EXPECT_TRUE(Invalid(mesh, {"vertex 1 has a non-finite coordinate"}));
    EXPECT_TRUE(Invalid(mesh, {GetParam() == "ascii" ? "mesh.ply:13:" : "offset"}));
  }
}

TEST_P(ConvertPlyFormatTest, RejectsHugeCountsWithoutAllocating) {
  // Counts far beyond what the file holds must fail on the data, not on an allocation.
  const std::vector<Elem> mesh = {Vertices("float", kSquare), Faces({{3, 0, 1, 2}})};
  std::string header = MakeHeader(GetParam(), mesh);
  const std::string body = MakeBody(GetParam(), mesh);
  std::string huge = header;
  huge.replace(huge.find("element vertex 4"), 16, "element vertex 1152921504606846976");
  const std::string early = GetParam() == "ascii" ? "file ends early" : "truncated binary data";
  auto result = Ply(huge + body);
  EXPECT_TRUE(Invalid(result, {early, "vertex 5 of 1152921504606846976"}));
  huge = header;
  huge.replace(huge.find("element face 1"), 14, "element face 18446744073709551615");
  result = Ply(huge + body);
  EXPECT_TRUE(Invalid(result, {early, "face 1 of 18446744073709551615"}));
  // An element with no properties takes no bytes at all, whatever its count.
  huge = header;
  huge.replace(huge.find("end_header"), 0, "element nothing 1152921504606846976\n");
  result = Ply(huge + body);
  ASSERT_TRUE(result.ok()) << result.status();
  EXPECT_EQ(result->facet_count(), 1u);
}

TEST_P(ConvertPlyFormatTest, RejectsMissingCoordinatesAndFaceLists) {
  Elem no_z{"vertex", {{"float", "x", ""}, {"float", "y", ""}}, {{0, 0}}};
  EXPECT_TRUE(Invalid(Ply(MakePly(GetParam(), {no_z, Faces({})})),
                      {"mesh.ply:5:", "vertex element has no 'z' property"}));
  EXPECT_TRUE(Invalid(Ply(MakePly(GetParam(), {Vertices("float", kSquare)})),
                      {"no face element with a vertex_indices list"}));
  Elem wrong{"face", {{"int", "indices", "uchar"}}, {}};
  EXPECT_TRUE(Invalid(Ply(MakePly(GetParam(), {Vertices("float", kSquare), wrong})),
                      {"no face element with a vertex_indices list"}));
  Elem scalar{"face", {{"int", "vertex_indices", ""}}, {}};
  EXPECT_TRUE(Invalid(Ply(MakePly(GetParam(), {Vertices("float", kSquare), scalar})),
                      {"must be a list of an integer type"}));
  Elem floats{"face", {{"float", "vertex_indices", "uchar"}}, {}};
  EXPECT_TRUE(Invalid(Ply(MakePly(GetParam(), {Vertices("float", kSquare), floats})),
                      {"must be a list of an integer type"}));
  EXPECT_TRUE(Invalid(Ply(MakePly(GetParam(), {Faces({})})), {"no vertex element"}));
}

TEST(ConvertPly, AcceptsCrlfHeaderBeforeBinaryData) {
  const std::vector<Elem> elems = {Vertices("float", kSquare), Faces({{4, 0, 1, 2, 3}})};
  auto mesh = Ply(MakeHeader("binary_little_endian", elems, "\r\n") +
                  MakeBody("binary_little_endian", elems));
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  EXPECT_EQ(mesh->facets, Ids({0, 1, 2, 0, 2, 3}));
}

TEST(ConvertPly, AsciiIgnoresLineStructureWithinTheBody) {
  auto mesh =
      Ply("ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
          "property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n"
          "0 0 0 1 0\n0\n  0 1 0\r\n3 0 1 2\n\n");
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  EXPECT_EQ(mesh->xyz, Coords({0, 0, 0, 1, 0, 0, 0, 1, 0}));
}

TEST(ConvertPly, AsciiFileEndingEarlyNamesElementAndLine) {
  std::string text =
      MakePly("ascii", {Vertices("float", kSquare), Faces({{3, 0, 1, 2}, {3, 2, 3, 0}})});
  text.resize(text.size() - 5);  // cuts "3 0\n" off the last face
  EXPECT_TRUE(Invalid(Ply(text), {"mesh.ply:17:", "file ends early in face 1 of 2"}));
  text = MakeHeader("ascii", {Vertices("float", kSquare), Faces({})});
  EXPECT_TRUE(Invalid(Ply(text), {"file ends early in vertex 0 of 4"}));
  EXPECT_TRUE(Invalid(Ply(text + "1 2 3\n4 5"), {"mesh.ply:13:", "file ends early in vertex 1"}));
}

TEST(ConvertPly, AsciiRejectsMalformedNumbers) {
  std::string text = MakeHeader("ascii", {Vertices("float", {{0, 0, 0}}), Faces({})});
  EXPECT_TRUE(Invalid(Ply(text + "0 1.x 0\n"),
                      {"mesh.ply:12:", "malformed number '1.x' in vertex 0, property y"}));
  text = MakeHeader("ascii", {Vertices("float", kSquare), Faces({{3, 0, 1, 2}})});
  EXPECT_TRUE(Invalid(Ply(text + "0 0 0\n1 0 0\n1 1 0\n0 1 0\nthree 0 1 2\n"),
                      {"mesh.ply:16:", "malformed list count 'three'"}));
  EXPECT_TRUE(Invalid(Ply(text + "0 0 0\n1 0 0\n1 1 0\n0 1 0\n3 0 1.5 2\n"),
                      {"mesh.ply:16:", "malformed vertex index '1.5' in face 0"}));
}

TEST(ConvertPly, TruncatedBinaryNamesOffsetElementAndIndex) {
  for (const char* format : {"binary_little_endian", "binary_big_endian"}) {
    SCOPED_TRACE(format);
    const std::vector<Elem> elems = {Vertices("float", kSquare), Faces({{4, 0, 1, 2, 3}})};
    const std::string header = MakeHeader(format, elems);
    const std::string body = MakeBody(format, elems);
    // Cut inside vertex 2's z: 2 whole vertices (24 bytes) plus x and y.
    std::string cut = header + body.substr(0, 24 + 8 + 2);
    EXPECT_TRUE(Invalid(
        Ply(cut), {absl::StrCat("offset ", header.size() + 32), "vertex 2 of 4", "property z"}));
    // Cut inside the face's index list.
    cut = header + body.substr(0, body.size() - 3);
    EXPECT_TRUE(Invalid(Ply(cut), {absl::StrCat("offset ", header.size() + 48 + 1), "face 0 of 1",
                                   "property vertex_indices"}));
    // A list count far larger than the rest of the file.
    std::string huge = body;
    huge[48] = static_cast<char>(250);
    EXPECT_TRUE(Invalid(Ply(header + huge), {"truncated binary data", "face 0 of 1"}));
  }
}

TEST(ConvertPly, TruncatedSkippedBinaryElementsAreErrors) {
  Elem fixed{"edge", {{"int", "vertex1", ""}, {"int", "vertex2", ""}}, {{0, 1}, {1, 2}, {2, 3}}};
  const std::vector<Elem> elems = {Vertices("float", kSquare), Faces({}), fixed};
  std::string bytes = MakePly("binary_little_endian", elems);
  bytes.resize(bytes.size() - 2);
  EXPECT_TRUE(Invalid(Ply(bytes), {"edge 2 of 3", "property vertex2"}));
  Elem listed{"material", {{"uint8", "ids", "uint32"}}, {{2, 1, 2}}};
  bytes = MakePly("binary_little_endian", {Vertices("float", kSquare), Faces({}), listed});
  bytes.replace(bytes.size() - 6, 4, std::string("\xff\xff\xff\xff", 4));
  EXPECT_TRUE(Invalid(Ply(bytes), {"material 0 of 1", "property ids needs 4294967295 bytes"}));
}

TEST(ConvertPly, RejectsBadHeaderLinesNamingTheLine) {
  const std::string tail =
      "element vertex 0\nproperty float x\nproperty float y\nproperty float z\n"
      "element face 0\nproperty list uchar int vertex_indices\nend_header\n";
  struct Case {
    std::string text;
    std::string fragment;
  };
  const std::vector<Case> cases = {
      {"plyx\nformat ascii 1.0\n" + tail, "not a PLY file"},
      {"", "not a PLY file"},
      {"ply\nformat ascii 2.0\n" + tail, "mesh.ply:2: bad format line"},
      {"ply\nformat binary_middle_endian 1.0\n" + tail, "mesh.ply:2: unknown PLY format"},
      {"ply\nformat ascii 1.0\nformat ascii 1.0\n" + tail, "mesh.ply:3: bad format line"},
      {"ply\n" + tail, "no format line"},
      {"ply\nformat ascii 1.0\nelement vertex -4\n", "mesh.ply:3: bad element line"},
      {"ply\nformat ascii 1.0\nelement vertex\n", "mesh.ply:3: bad element line"},
      {"ply\nformat ascii 1.0\nelement vertex 12x\n", "mesh.ply:3: bad element line"},
      {"ply\nformat ascii 1.0\nproperty float x\n", "mesh.ply:3: property before any element"},
      {"ply\nformat ascii 1.0\nelement vertex 1\nproperty real x\n",
       "mesh.ply:4: unknown property type 'real'"},
      {"ply\nformat ascii 1.0\nelement vertex 1\nproperty list float int x\n",
       "mesh.ply:4: list count type 'float' is not an integer"},
      {"ply\nformat ascii 1.0\nelement vertex 1\nproperty float\n",
       "mesh.ply:4: property line must end with exactly one name"},
      {"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x y\n",
       "mesh.ply:4: property line must end"},
      {"ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\n", "without 'end_header'"},
      {"ply\nformat ascii 1.0\n" + tail + "", ""},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.text);
    auto mesh = Ply(c.text);
    if (c.fragment.empty()) {
      EXPECT_TRUE(mesh.ok()) << mesh.status();
    } else {
      EXPECT_TRUE(Invalid(mesh, {c.fragment}));
    }
  }
  std::string twice = tail;
  twice.replace(twice.find("end_header"), 0, "element vertex 0\n");
  EXPECT_TRUE(Invalid(Ply("ply\nformat ascii 1.0\n" + twice), {"mesh.ply:9: second 'vertex'"}));
  std::string dup = "ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\nproperty float x\n";
  EXPECT_TRUE(Invalid(Ply(dup + tail.substr(tail.find("property float y"))),
                      {"mesh.ply:5: duplicate property x"}));
}

TEST(ConvertPly, MissingFileIsNotFound) {
  testing::TempDir dir;
  EXPECT_EQ(ReadPly(dir.File("nope.ply")).status().code(), absl::StatusCode::kNotFound);
}

}  // namespace
}  // namespace mortar::mesh

// FORMATS.md §1.1: a face material_index (or material) of any integer type, in every format,
// gives each facet of the face the id of material_<k>, ids by first use in facet order.
namespace mortar::mesh {
namespace {

TEST_P(ConvertPlyFormatTest, FaceMaterialIndexGivesEveryFacetItsMaterial) {
  const std::string format = GetParam();
  for (const char* name : {"material_index", "material"}) {
    for (const char* type : {"uchar", "int", "ushort"}) {
      SCOPED_TRACE(std::string(name) + " " + type);
      Elem faces = {"face",
                    {{"int", "vertex_indices", "uchar"}, {type, name, ""}},
                    {{4, 0, 1, 2, 3, 7}, {3, 0, 2, 3, 2}, {3, 1, 2, 3, 7}}};
      const std::vector<Elem> elems = {Vertices("float", kSquare), faces};
      auto mesh = Ply(MakeHeader(format, elems) + MakeBody(format, elems));
      ASSERT_TRUE(mesh.ok()) << mesh.status();
      EXPECT_EQ(mesh->material_names, (std::vector<std::string>{"material_7", "material_2"}));
      EXPECT_EQ(mesh->materials, (std::vector<uint16_t>{0, 0, 1, 0}));
    }
  }
}

TEST(ConvertPly, AFloatMaterialIsRefusedNamingTheLine) {
  Elem faces = {"face", {{"int", "vertex_indices", "uchar"}, {"float", "material_index", ""}},
                {{3, 0, 1, 2, 1}}};
  const std::vector<Elem> elems = {Vertices("float", kSquare), faces};
  auto mesh = Ply(MakeHeader("ascii", elems) + MakeBody("ascii", elems));
  ASSERT_FALSE(mesh.ok());
  EXPECT_NE(mesh.status().message().find("material_index must be a single integer"),
            std::string::npos)
      << mesh.status();
}

TEST(ConvertPly, NoMaterialPropertyMeansNoMaterials) {
  const std::vector<Elem> elems = {Vertices("float", kSquare), Faces({{3, 0, 1, 2}})};
  auto mesh = Ply(MakeHeader("ascii", elems) + MakeBody("ascii", elems));
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  EXPECT_TRUE(mesh->materials.empty());
}

// Old exporters (Blender 2.4x) write "Created by ..." without `comment`: such lines are skipped,
// each with a warning naming it.
TEST(ConvertPly, UnknownHeaderLinesAreSkippedWithAWarning) {
  const std::string text =
      "ply\nformat ascii 1.0\nCreated by Blender3D 247 - www.blender.org, source file: \n"
      "element vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
      "vertices 3\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n"
      "0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n";
  auto mesh = Ply(text);
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  EXPECT_EQ(mesh->facet_count(), 1u);
  ASSERT_EQ(mesh->warnings.size(), 2u);
  EXPECT_NE(mesh->warnings[0].find("mesh.ply:3: skipped unknown PLY header line 'Created by"),
            std::string::npos)
      << mesh->warnings[0];
  EXPECT_NE(mesh->warnings[1].find("mesh.ply:8: skipped unknown PLY header line 'vertices 3'"),
            std::string::npos)
      << mesh->warnings[1];
}

// A point cloud is refused saying so, and a face list put in another element says where it is.
TEST(ConvertPly, NoFaceElementSaysWhatThereIs) {
  const std::string head =
      "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\n"
      "property float y\nproperty float z\n";
  EXPECT_TRUE(Invalid(Ply(head + "end_header\n0 0 0\n"),
                      {"no face element", "(elements: vertex 1): points without facets"}));
  EXPECT_TRUE(Invalid(Ply(head + "property list uchar int vertex_indices\nend_header\n0 0 0 0\n"),
                      {"its vertex_indices list is in element 'vertex', line 7"}));
}

}  // namespace
}  // namespace mortar::mesh
