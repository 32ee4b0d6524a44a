#include "mesh/mesh_format.h"

#include <gtest/gtest.h>

#include <cstring>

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
  bad[8] = 2;
  EXPECT_NE(DecodeMeshHeader(bad.data(), 64, 88, "m").status().message().find("version 2"),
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
