#include "mesh/mesh_format.h"

#include <gtest/gtest.h>

#include <cstring>
#include <filesystem>

#include "mesh/mesh_reader.h"
#include "mesh/mesh_writer.h"
#include "tests/common/test_support.h"

namespace mortar::mesh {
namespace {

TEST(MeshFormat, HeaderRoundTripsAndImpliesFileSize) {
  MeshHeader h{4, 10, 7};
  auto bytes = EncodeMeshHeader(h);
  auto decoded = DecodeMeshHeader(bytes.data(), bytes.size(), 64 + 240 + 84, "x.mesh");
  ASSERT_TRUE(decoded.ok()) << decoded.status();
  EXPECT_EQ(decoded->vertex_count, 10u);
  EXPECT_EQ(decoded->facet_count, 7u);
  EXPECT_EQ(decoded->FacetOffset(1), 64u + 240u + 12u);
}

TEST(MeshFormat, RejectsWrongMagicVersionWidthAndSize) {
  MeshHeader h{4, 1, 0};
  auto bytes = EncodeMeshHeader(h);
  auto bad = bytes;
  bad[0] = 'X';
  EXPECT_NE(DecodeMeshHeader(bad.data(), 64, 88, "m").status().message().find("magic"),
            std::string::npos);
  bad = bytes;
  bad[8] = 3;
  EXPECT_NE(DecodeMeshHeader(bad.data(), 64, 88, "m").status().message().find("version 3"),
            std::string::npos);
  bad = bytes;
  bad[12] = 2;
  EXPECT_NE(DecodeMeshHeader(bad.data(), 64, 88, "m").status().message().find("index_bytes"),
            std::string::npos);
  EXPECT_NE(DecodeMeshHeader(bytes.data(), 64, 87, "m").status().message().find("truncated"),
            std::string::npos);
  EXPECT_NE(DecodeMeshHeader(bytes.data(), 64, 89, "m").status().message().find("padded"),
            std::string::npos);
  EXPECT_FALSE(DecodeMeshHeader(bytes.data(), 10, 10, "m").ok());
}

TEST(MeshFormat, RejectsCountsWhoseProductOverflows) {
  MeshHeader h{8, uint64_t{1} << 62, 5};
  auto bytes = EncodeMeshHeader(h);
  auto st = DecodeMeshHeader(bytes.data(), 64, 1000, "m").status();
  EXPECT_NE(st.message().find("overflow"), std::string::npos) << st;
}

TEST(MeshFormat, MinimalIndexWidth) {
  EXPECT_EQ(MinimalIndexBytes(0), 4u);
  EXPECT_EQ(MinimalIndexBytes((uint64_t{1} << 32) - 1), 4u);
  EXPECT_EQ(MinimalIndexBytes(uint64_t{1} << 32), 8u);
}

TEST(MeshWriterReader, RoundTripsBothIndexWidths) {
  testing::TempDir dir;
  MeshData mesh{{0, 0, 0, 1, 0, 0, 0, 1, 0, 1, 1, 5e6}, {0, 1, 2, 1, 3, 2}};
  for (uint32_t width : {4u, 8u}) {
    std::string path = dir.File("m" + std::to_string(width) + ".mesh");
    ASSERT_TRUE(WriteMesh(path, mesh, false, width).ok());
    auto file = MeshFile::Open(path);
    ASSERT_TRUE(file.ok()) << file.status();
    EXPECT_EQ(file->header().index_bytes, width);
    std::vector<uint64_t> ids(6);
    ASSERT_TRUE(file->ReadFacets(0, 2, ids.data()).ok());
    EXPECT_EQ(ids, mesh.facets);
    std::vector<double> xyz(3);
    ASSERT_TRUE(file->ReadVertices(3, 1, xyz.data()).ok());
    EXPECT_EQ(xyz[2], 5e6);
  }
}

TEST(MeshWriterReader, WriterRefusesBadDataAndLeavesNoFile) {
  testing::TempDir dir;
  MeshData nan_mesh{{0, 0, 0, 1, std::nan(""), 0, 0, 1, 0}, {0, 1, 2}};
  auto st = WriteMesh(dir.File("a.mesh"), nan_mesh, false);
  EXPECT_NE(st.message().find("vertex 1"), std::string::npos) << st;
  MeshData bad_index{{0, 0, 0, 1, 0, 0, 0, 1, 0}, {0, 1, 3}};
  st = WriteMesh(dir.File("b.mesh"), bad_index, false);
  EXPECT_NE(st.message().find("facet 0 uses vertex 3"), std::string::npos) << st;
  EXPECT_TRUE(testing::ListDir(dir.path()).empty());
}

TEST(MeshWriterReader, RefusesToOverwriteWithoutPermission) {
  testing::TempDir dir;
  MeshData mesh{{0, 0, 0, 1, 0, 0, 0, 1, 0}, {0, 1, 2}};
  ASSERT_TRUE(WriteMesh(dir.File("m.mesh"), mesh, false).ok());
  EXPECT_EQ(WriteMesh(dir.File("m.mesh"), mesh, false).code(), absl::StatusCode::kAlreadyExists);
  EXPECT_TRUE(WriteMesh(dir.File("m.mesh"), mesh, true).ok());
}

}  // namespace
}  // namespace mortar::mesh

// --- Version 2: per-facet materials (FORMATS.md §1.1) ---

namespace mortar::mesh {
namespace {

MeshData TwoMaterials() {
  MeshData mesh{{0, 0, 0, 1, 0, 0, 0, 1, 0, 1, 1, 0}, {0, 1, 2, 1, 3, 2}};
  mesh.materials = {1, 0};
  mesh.material_names = {"soil", "écorce"};  // UTF-8 beyond ASCII
  return mesh;
}

TEST(MeshVersion2, MaterialsRoundTripAndTheLayoutIsTheFormats) {
  testing::TempDir dir;
  const std::string path = dir.File("m.mesh");
  ASSERT_TRUE(WriteMesh(path, TwoMaterials(), false).ok());
  const std::string b = testing::ReadFileBytes(path);
  uint32_t version, material_bytes;
  uint64_t names_bytes;
  std::memcpy(&version, b.data() + 8, 4);
  std::memcpy(&material_bytes, b.data() + 32, 4);
  std::memcpy(&names_bytes, b.data() + 40, 8);
  EXPECT_EQ(version, 2u);
  EXPECT_EQ(material_bytes, 2u);
  EXPECT_EQ(names_bytes, std::string("soil\nécorce\n").size());
  const uint64_t ids_at = 64 + 4 * 24 + 2 * 12;
  ASSERT_EQ(b.size(), ids_at + 2 * 2 + names_bytes);
  EXPECT_EQ(b.substr(ids_at, 4), std::string("\x01\x00\x00\x00", 4));
  EXPECT_EQ(b.substr(ids_at + 4), "soil\nécorce\n");
  auto file = MeshFile::Open(path);
  ASSERT_TRUE(file.ok()) << file.status();
  EXPECT_TRUE(file->has_materials());
  EXPECT_EQ(file->material_names(), (std::vector<std::string>{"soil", "écorce"}));
  uint16_t ids[2];
  ASSERT_TRUE(file->ReadMaterials(0, 2, ids).ok());
  EXPECT_EQ(ids[0], 1);
  EXPECT_EQ(ids[1], 0);
}

TEST(MeshVersion2, AMeshWithoutMaterialsIsVersionOneByteForByte) {
  testing::TempDir dir;
  MeshData mesh = TwoMaterials();
  mesh.materials.clear();
  mesh.material_names.clear();
  ASSERT_TRUE(WriteMesh(dir.File("v1.mesh"), mesh, false).ok());
  const std::string b = testing::ReadFileBytes(dir.File("v1.mesh"));
  EXPECT_EQ(b[8], 1);
  EXPECT_EQ(b.size(), 64u + 4 * 24 + 2 * 12);
  EXPECT_EQ(b.substr(32, 32), std::string(32, '\0'));
}

class BadVersion2 : public ::testing::Test {
 protected:
  void SetUp() override {
    ASSERT_TRUE(WriteMesh(dir_.File("good.mesh"), TwoMaterials(), false).ok());
    good_ = testing::ReadFileBytes(dir_.File("good.mesh"));
  }
  // The error of opening (and, if that succeeds, of reading the materials of) these bytes.
  std::string Error(const std::string& bytes) {
    const std::string path = dir_.File("bad" + std::to_string(n_++) + ".mesh");
    testing::WriteFileBytes(path, bytes);
    auto file = MeshFile::Open(path);
    if (!file.ok()) return std::string(file.status().message());
    uint16_t ids[2];
    const absl::Status st = file->ReadMaterials(0, 2, ids);
    return std::string(st.message());
  }
  template <typename T>
  std::string With(size_t at, T v) {
    std::string b = good_;
    std::memcpy(b.data() + at, &v, sizeof v);
    return b;
  }
  testing::TempDir dir_;
  std::string good_;
  int n_ = 0;
};

TEST_F(BadVersion2, AnIdWithoutANameIsRefusedNamingTheFacetAndOffset) {
  const uint64_t ids_at = 64 + 4 * 24 + 2 * 12;
  const std::string e = Error(With<uint16_t>(ids_at + 2, 2));
  EXPECT_NE(e.find("offset " + std::to_string(ids_at + 2)), std::string::npos) << e;
  EXPECT_NE(e.find("facet 1 has material id 2 but there are 2 material names"), std::string::npos)
      << e;
}

TEST_F(BadVersion2, NamesThatAreNotUtf8OrNotNewlineTerminatedAreRefused) {
  std::string b = good_;
  b[b.size() - 3] = '\xff';
  std::string e = Error(b);
  EXPECT_NE(e.find("not UTF-8"), std::string::npos) << e;
  b = good_;
  b.back() = 'x';
  e = Error(b);
  EXPECT_NE(e.find("do not end with a newline"), std::string::npos) << e;
}

TEST_F(BadVersion2, HeaderFieldsAndSizesAreChecked) {
  EXPECT_NE(Error(With<uint32_t>(32, 4)).find("offset 32: material_bytes is 4"), std::string::npos);
  EXPECT_NE(Error(With<uint64_t>(40, 0)).find("names_bytes is 0"), std::string::npos);
  EXPECT_NE(Error(With<uint32_t>(36, 1)).find("offset 36: reserved"), std::string::npos);
  EXPECT_NE(Error(good_.substr(0, good_.size() - 1)).find("truncated by 1 bytes"),
            std::string::npos);
  EXPECT_NE(Error(good_ + "x").find("padded by 1 bytes"), std::string::npos);
  // A version 1 header with a non-zero reserved byte.
  std::string v1 = With<uint32_t>(8, 1);
  EXPECT_NE(Error(v1).find("reserved header byte"), std::string::npos);
}

TEST(MeshVersion2, WriterRefusesIdsWithoutNames) {
  testing::TempDir dir;
  MeshData mesh = TwoMaterials();
  mesh.materials[0] = 7;
  const absl::Status st = WriteMesh(dir.File("x.mesh"), mesh, false);
  EXPECT_NE(st.message().find("facet 0 has material id 7"), std::string::npos) << st;
  EXPECT_FALSE(std::filesystem::exists(dir.File("x.mesh")));
}

}  // namespace
}  // namespace mortar::mesh
