// ReadForeignMesh: dispatch by extension, the round trip into a .mesh file, and robustness of all
// readers against truncated and corrupted input.
#include "mesh/convert.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <string>
#include <vector>

#include "mesh/mesh_reader.h"
#include "mesh/mesh_writer.h"
#include "tests/mesh/convert_test_util.h"

namespace mortar::mesh {
namespace {

using convert_test::Invalid;
using convert_test::Put;
using convert_test::WriteTemp;

const char kObj[] =
    "# square and a triangle\nv 0 0 0\nv 1 0 0.5\nv 1 1 0\nv 0 1 0\nv 2 2 2\n"
    "f 1 2 3 4\nf -1 -2 -3\n";

const char kAsciiPly[] =
    "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\n"
    "property float z\nproperty uchar red\nelement face 1\n"
    "property list uchar int vertex_indices\nend_header\n"
    "0 0 0 1\n1 0 0.5 2\n1 1 0 3\n0 1 0 4\n4 0 1 2 3\n";

const char kAsciiStl[] =
    "solid s\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0.5\nvertex 1 1 0\n"
    "endloop\nendfacet\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 1 0\n"
    "vertex 0 1 0\nendloop\nendfacet\nendsolid s\n";

// A binary PLY with an extra vertex property and a skipped element holding a list.
std::string BinaryPly(bool big) {
  std::string out = std::string("ply\nformat ") +
                    (big ? "binary_big_endian" : "binary_little_endian") +
                    " 1.0\nelement vertex 4\nproperty double x\nproperty float y\n"
                    "property float z\nproperty short s\nelement face 2\n"
                    "property list uchar uint vertex_indices\nelement edge 1\n"
                    "property list ushort int ids\nend_header\n";
  const double xyz[4][3] = {{0, 0, 0}, {1, 0, 0.5}, {1, 1, 0}, {0, 1, 0}};
  for (const auto& v : xyz) {
    Put(&out, v[0], big);
    Put(&out, static_cast<float>(v[1]), big);
    Put(&out, static_cast<float>(v[2]), big);
    Put(&out, int16_t{-5}, big);
  }
  const uint32_t faces[2][3] = {{0, 1, 2}, {0, 2, 3}};
  for (const auto& f : faces) {
    Put(&out, uint8_t{3}, big);
    for (uint32_t id : f) Put(&out, id, big);
  }
  Put(&out, uint16_t{2}, big);
  Put(&out, int32_t{0}, big);
  Put(&out, int32_t{1}, big);
  return out;
}

std::string BinaryStl() {
  std::string out(80, ' ');
  Put(&out, uint32_t{2});
  const float tris[2][9] = {{0, 0, 0, 1, 0, 0.5f, 1, 1, 0}, {0, 0, 0, 1, 1, 0, 0, 1, 0}};
  for (const auto& t : tris) {
    for (int i = 0; i < 3; ++i) Put(&out, 0.0f);
    for (float c : t) Put(&out, c);
    Put(&out, uint16_t{0});
  }
  return out;
}

struct Sample {
  std::string name;
  std::string bytes;
};

std::vector<Sample> Samples() {
  return {{"square.obj", kObj},        {"square.ply", kAsciiPly}, {"le.ply", BinaryPly(false)},
          {"be.ply", BinaryPly(true)}, {"square.stl", kAsciiStl}, {"binary.stl", BinaryStl()}};
}

TEST(ConvertDispatch, PicksTheReaderByExtensionInAnyCase) {
  testing::TempDir dir;
  for (const char* name : {"a.obj", "b.OBJ", "c.Obj"}) {
    auto mesh = ReadForeignMesh(WriteTemp(dir, name, kObj));
    ASSERT_TRUE(mesh.ok()) << name << ": " << mesh.status();
    EXPECT_EQ(mesh->facet_count(), 3u);
  }
  for (const char* name : {"a.ply", "b.PLY", "c.pLy"}) {
    auto mesh = ReadForeignMesh(WriteTemp(dir, name, kAsciiPly));
    ASSERT_TRUE(mesh.ok()) << name << ": " << mesh.status();
    EXPECT_EQ(mesh->facet_count(), 2u);
  }
  for (const char* name : {"a.stl", "b.STL", "c.sTl"}) {
    auto mesh = ReadForeignMesh(WriteTemp(dir, name, kAsciiStl));
    ASSERT_TRUE(mesh.ok()) << name << ": " << mesh.status();
    EXPECT_EQ(mesh->facet_count(), 2u);
  }
}

TEST(ConvertDispatch, RejectsUnknownOrMissingExtensions) {
  testing::TempDir dir;
  EXPECT_TRUE(Invalid(ReadForeignMesh(WriteTemp(dir, "scene.off", kObj)),
                      {"scene.off", "unknown mesh format '.off'", ".obj, .ply or .stl"}));
  EXPECT_TRUE(Invalid(ReadForeignMesh(WriteTemp(dir, "scene", kObj)), {"no file extension"}));
  EXPECT_TRUE(Invalid(ReadForeignMesh(dir.File("dir.obj.d/scene")), {"no file extension"}));
  EXPECT_TRUE(Invalid(ReadForeignMesh(WriteTemp(dir, "scene.obj.gz", kObj)), {"'.gz'"}));
  EXPECT_EQ(ReadForeignMesh(dir.File("missing.stl")).status().code(), absl::StatusCode::kNotFound);
  EXPECT_TRUE(Invalid(ReadForeignMesh(dir.path() + "/."), {}));  // a directory, no extension
}

TEST(ConvertDispatch, EveryFormatGivesTheSameSquare) {
  testing::TempDir dir;
  const std::vector<double> square = {0, 0, 0, 1, 0, 0.5, 1, 1, 0, 0, 1, 0};
  for (const Sample& s : Samples()) {
    SCOPED_TRACE(s.name);
    auto mesh = ReadForeignMesh(WriteTemp(dir, s.name, s.bytes));
    ASSERT_TRUE(mesh.ok()) << mesh.status();
    EXPECT_EQ(std::vector<double>(mesh->xyz.begin(), mesh->xyz.begin() + 12), square);
    EXPECT_EQ(std::vector<uint64_t>(mesh->facets.begin(), mesh->facets.begin() + 6),
              (std::vector<uint64_t>{0, 1, 2, 0, 2, 3}));
  }
}

TEST(ConvertRoundTrip, ConvertedMeshReadsBackFromTheMeshFile) {
  testing::TempDir dir;
  for (const Sample& s : Samples()) {
    SCOPED_TRACE(s.name);
    auto mesh = ReadForeignMesh(WriteTemp(dir, s.name, s.bytes));
    ASSERT_TRUE(mesh.ok()) << mesh.status();
    const std::string out = dir.File(s.name + ".mesh");
    ASSERT_TRUE(WriteMesh(out, *mesh, /*overwrite=*/false).ok());
    auto file = MeshFile::Open(out);
    ASSERT_TRUE(file.ok()) << file.status();
    ASSERT_EQ(file->header().vertex_count, mesh->vertex_count());
    ASSERT_EQ(file->header().facet_count, mesh->facet_count());
    EXPECT_EQ(file->header().index_bytes, 4u);
    std::vector<double> xyz(mesh->xyz.size());
    std::vector<uint64_t> facets(mesh->facets.size());
    ASSERT_TRUE(file->ReadVertices(0, mesh->vertex_count(), xyz.data()).ok());
    ASSERT_TRUE(file->ReadFacets(0, mesh->facet_count(), facets.data()).ok());
    EXPECT_EQ(xyz, mesh->xyz);
    EXPECT_EQ(facets, mesh->facets);
  }
}

TEST(ConvertRoundTrip, EmptyMeshWritesAndReadsBack) {
  testing::TempDir dir;
  auto mesh = ReadForeignMesh(WriteTemp(dir, "empty.stl", "solid e\nendsolid e\n"));
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  ASSERT_TRUE(WriteMesh(dir.File("empty.mesh"), *mesh, false).ok());
  auto file = MeshFile::Open(dir.File("empty.mesh"));
  ASSERT_TRUE(file.ok()) << file.status();
  EXPECT_EQ(file->header().facet_count, 0u);
}

// Whatever a reader accepts must be a valid mesh: finite coordinates and ids in range.
void ExpectValidOrError(const std::string& path) {
  auto mesh = ReadForeignMesh(path);
  if (!mesh.ok()) {
    EXPECT_FALSE(mesh.status().message().empty());
    EXPECT_NE(mesh.status().code(), absl::StatusCode::kResourceExhausted) << mesh.status();
    return;
  }
  for (double c : mesh->xyz) ASSERT_TRUE(std::isfinite(c)) << path;
  for (uint64_t id : mesh->facets) ASSERT_LT(id, mesh->vertex_count()) << path;
}

TEST(ConvertRobustness, EveryTruncationIsAnErrorOrAValidMesh) {
  testing::TempDir dir;
  for (const Sample& s : Samples()) {
    for (size_t n = 0; n < s.bytes.size(); ++n) {
      SCOPED_TRACE(s.name + " cut at " + std::to_string(n));
      ExpectValidOrError(WriteTemp(dir, "cut_" + s.name, s.bytes.substr(0, n)));
    }
  }
}

TEST(ConvertRobustness, CorruptedBytesNeverCrash) {
  testing::TempDir dir;
  std::mt19937 rng(12345);
  for (const Sample& s : Samples()) {
    for (int trial = 0; trial < 400; ++trial) {
      std::string bytes = s.bytes;
      const int flips = 1 + static_cast<int>(rng() % 4);
      for (int f = 0; f < flips; ++f) {
        const char pick[] = {'\0', '\xff', '\n', ' ', '-', '9', '/', '\x80', 'e', '\\'};
        bytes[rng() % bytes.size()] =
            rng() % 2 ? pick[rng() % sizeof(pick)] : static_cast<char>(rng() & 0xff);
      }
      SCOPED_TRACE(s.name + " trial " + std::to_string(trial));
      ExpectValidOrError(WriteTemp(dir, "bad_" + s.name, bytes));
    }
  }
}

// Text in UTF-16 or UTF-32 (with or without a byte-order mark) is named as such, whatever the
// format, with the way to convert it; a UTF-8 byte-order mark is read through.
std::string Utf16(const std::string& ascii, bool big_endian, bool bom) {
  std::string out;
  if (bom) out = big_endian ? "\xFE\xFF" : "\xFF\xFE";
  for (char c : ascii) {
    if (big_endian) out.push_back('\0');
    out.push_back(c);
    if (!big_endian) out.push_back('\0');
  }
  return out;
}

TEST(ConvertDispatch, NamesUtf16AndUtf32Text) {
  testing::TempDir dir;
  for (const Sample& s : {Sample{"square.obj", kObj}, Sample{"square.ply", kAsciiPly},
                          Sample{"square.stl", kAsciiStl}}) {
    SCOPED_TRACE(s.name);
    const struct {
      std::string bytes;
      const char* says;
    } cases[] = {
        {Utf16(s.bytes, true, true), "UTF-16 BE (byte-order mark FE FF)"},
        {Utf16(s.bytes, false, true), "UTF-16 LE (byte-order mark FF FE)"},
        {Utf16(s.bytes, true, false), "UTF-16 BE without a byte-order mark"},
        {Utf16(s.bytes, false, false), "UTF-16 LE without a byte-order mark"},
        {std::string("\xFF\xFE\0\0", 4) + Utf16(Utf16(s.bytes, false, false), false, false),
         "UTF-32 LE"}};
    for (const auto& c : cases) {
      const std::string path = WriteTemp(dir, s.name, c.bytes);
      EXPECT_TRUE(
          Invalid(ReadForeignMesh(path), {path + ": the file is " + c.says, "iconv -f UTF-"}));
    }
    auto bom = ReadForeignMesh(WriteTemp(dir, s.name, "\xEF\xBB\xBF" + s.bytes));
    if (s.name != std::string("square.ply")) {
      EXPECT_TRUE(bom.ok()) << bom.status();
    }
  }
}

}  // namespace
}  // namespace mortar::mesh
