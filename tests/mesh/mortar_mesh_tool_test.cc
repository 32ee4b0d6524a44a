// End-to-end tests of the mortar-mesh binary: exit codes, messages and the files it writes.
#include <gtest/gtest.h>

#include <cstring>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "mesh/landscape.h"
#include "mesh/mesh_reader.h"
#include "tests/common/test_support.h"

namespace mortar::mesh {
namespace {

using testing::CommandResult;
using testing::Contains;

// build/bin/mortar-mesh: from MORTAR_BIN_DIR, else beside this test binary (both build into bin/).
std::string ToolPath() {
  std::string path = testing::BinDir() + "/mortar-mesh";
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) {
    path = (std::filesystem::read_symlink("/proc/self/exe", ec).parent_path() / "mortar-mesh")
               .string();
  }
  return path;
}

CommandResult Tool(std::vector<std::string> args) {
  args.insert(args.begin(), ToolPath());
  return testing::RunCommand(args, 120);
}

TEST(MortarMeshTool, GenerateWritesTheCountsItPrints) {
  testing::TempDir dir;
  const std::string out = dir.File("g.mesh");
  CommandResult r = Tool({"generate", "-o", out, "--grid", "16", "--tiles", "2x3", "--vegetation",
                          "0.5", "--seed", "3"});
  ASSERT_EQ(r.exit_code, 0) << r.output;
  LandscapeOptions o;
  o.grid = 16;
  o.tiles_x = 2;
  o.tiles_y = 3;
  o.vegetation = 0.5;
  o.seed = 3;
  const LandscapeCounts c = CountLandscape(o);
  EXPECT_TRUE(Contains(r.output, absl::StrCat(c.vertices, " vertices, ", c.facets, " facets")))
      << r.output;
  EXPECT_TRUE(Contains(r.output, absl::StrCat(c.file_bytes, " bytes"))) << r.output;
  EXPECT_FALSE(Contains(r.output, "\r")) << "progress printed to a pipe";
  // The tool and the library make the same file.
  ASSERT_TRUE(GenerateLandscape(o, dir.File("lib.mesh"), false).ok());
  EXPECT_EQ(testing::ReadFileBytes(out), testing::ReadFileBytes(dir.File("lib.mesh")));
}

TEST(MortarMeshTool, GenerateHonoursOriginCellSizeReliefAndIndexWidth) {
  testing::TempDir dir;
  const std::string out = dir.File("g.mesh");
  CommandResult r = Tool({"generate", "-o", out, "--grid", "8", "--origin", "500000,4500000,10",
                          "--cell-size", "0.25", "--relief", "0", "--index-bytes", "8"});
  ASSERT_EQ(r.exit_code, 0) << r.output;
  auto mesh = MeshFile::Open(out);
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  EXPECT_EQ(mesh->header().index_bytes, 8u);
  std::vector<double> xyz(3 * 81);
  ASSERT_TRUE(mesh->ReadVertices(0, 81, xyz.data()).ok());
  EXPECT_EQ(xyz[3 * 80 + 0], 500002.0);
  EXPECT_EQ(xyz[3 * 80 + 1], 4500002.0);
  for (int v = 0; v < 81; ++v) EXPECT_EQ(xyz[3 * v + 2], 10.0);  // no relief: flat at z = 10
}

TEST(MortarMeshTool, GenerateRefusesToOverwriteWithoutForce) {
  testing::TempDir dir;
  const std::string out = dir.File("g.mesh");
  testing::WriteFileBytes(out, "precious");
  CommandResult r = Tool({"generate", "-o", out, "--grid", "4"});
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_TRUE(Contains(r.output, "--force")) << r.output;
  EXPECT_EQ(testing::ReadFileBytes(out), "precious");
  EXPECT_EQ(testing::ListDir(dir.path()).size(), 1u);
  r = Tool({"generate", "-o", out, "--grid", "4", "--force"});
  EXPECT_EQ(r.exit_code, 0) << r.output;
  EXPECT_TRUE(MeshFile::Open(out).ok());
}

TEST(MortarMeshTool, MalformedOptionsAreUsageErrors) {
  testing::TempDir dir;
  const std::string out = dir.File("g.mesh");
  struct Case {
    std::vector<std::string> args;
    std::string message;
  };
  const std::vector<Case> cases = {
      {{"generate", "-o", out, "--tiles", "0x3"}, "--tiles"},
      {{"generate", "-o", out, "--tiles", "3"}, "--tiles"},
      {{"generate", "-o", out, "--tiles", "2x-1"}, "--tiles"},
      {{"generate", "-o", out, "--origin", "1,2"}, "--origin"},
      {{"generate", "-o", out, "--origin", "1,2,nan"}, "--origin"},
      {{"generate", "-o", out, "--grid", "0"}, "--grid"},
      {{"generate", "-o", out, "--grid", "ten"}, "--grid"},
      {{"generate", "-o", out, "--vegetation", "-1"}, "--vegetation"},
      {{"generate", "-o", out, "--cell-size", "0"}, "--cell-size"},
      {{"generate", "-o", out, "--index-bytes", "5"}, "--index-bytes"},
      {{"generate", "-o", out, "--grid", "65536", "--tiles", "2x1", "--index-bytes", "4"},
       "4-byte"},
      {{"generate", "--grid", "4"}, "--output"},
      {{"validate"}, "mesh"},
      {{"frobnicate"}, "frobnicate"},
      {{}, "subcommand"},
  };
  for (const Case& c : cases) {
    CommandResult r = Tool(c.args);
    EXPECT_EQ(r.exit_code, 2) << absl::StrJoin(c.args, " ") << "\n" << r.output;
    EXPECT_TRUE(Contains(r.output, c.message)) << absl::StrJoin(c.args, " ") << "\n" << r.output;
  }
  EXPECT_TRUE(testing::ListDir(dir.path()).empty());
  EXPECT_EQ(Tool({"--help"}).exit_code, 0);
}

TEST(MortarMeshTool, ValidateSaysOkOrNamesTheDefect) {
  testing::TempDir dir;
  const std::string mesh = dir.File("v.mesh");
  ASSERT_EQ(Tool({"generate", "-o", mesh, "--grid", "4"}).exit_code, 0);
  CommandResult r = Tool({"validate", mesh});
  EXPECT_EQ(r.exit_code, 0) << r.output;
  EXPECT_TRUE(Contains(r.output, "OK " + mesh + ": 25 vertices, 32 facets")) << r.output;

  std::string bytes = testing::ReadFileBytes(mesh);
  const uint32_t bad = 25;
  const uint64_t offset = 64 + 25 * 24 + 12 * 7 + 4;
  std::memcpy(bytes.data() + offset, &bad, 4);
  testing::WriteFileBytes(mesh, bytes);
  r = Tool({"validate", mesh});
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_TRUE(Contains(r.output, absl::StrCat(mesh, ": offset ", offset,
                                              ": facet 7 vertex 1 is 25, but the mesh has 25 "
                                              "vertices")))
      << r.output;

  testing::WriteFileBytes(mesh, bytes.substr(0, 100));
  r = Tool({"validate", mesh});
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_TRUE(Contains(r.output, "truncated")) << r.output;
  r = Tool({"validate", dir.File("absent.mesh")});
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_TRUE(Contains(r.output, "absent.mesh")) << r.output;
}

TEST(MortarMeshTool, InfoPrintsStatisticsAsTextAndJson) {
  testing::TempDir dir;
  const std::string mesh = dir.File("i.mesh");
  ASSERT_EQ(
      Tool({"generate", "-o", mesh, "--grid", "4", "--relief", "0", "--origin", "500000,4500000,7"})
          .exit_code,
      0);
  CommandResult r = Tool({"info", mesh});
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_TRUE(Contains(r.output, "[500000, 4500000, 7] .. [500004, 4500004, 7]")) << r.output;
  EXPECT_TRUE(Contains(r.output, "0 degenerate")) << r.output;

  r = Tool({"info", mesh, "--json"});
  ASSERT_EQ(r.exit_code, 0) << r.output;
  nlohmann::json j = nlohmann::json::parse(r.output);
  EXPECT_EQ(j["vertex_count"], 25);
  EXPECT_EQ(j["facet_count"], 32);
  EXPECT_EQ(j["index_bytes"], 4);
  // Version 2: a u16 material a facet, then "soil\nrock\nbark\nleaf\n"; flat, so all soil.
  constexpr int kBytes = 64 + 25 * 24 + 32 * 12 + 32 * 2 + 20;
  EXPECT_EQ(j["file_bytes"], kBytes);
  ASSERT_EQ(j["materials"].size(), 4u) << r.output;
  EXPECT_EQ(j["materials"][0]["name"], "soil");
  EXPECT_EQ(j["materials"][0]["facets"], 32);
  EXPECT_EQ(j["materials"][3]["name"], "leaf");
  EXPECT_EQ(j["bbox"], nlohmann::json({500000, 4500000, 7, 500004, 4500004, 7}));
  EXPECT_EQ(j["referenced_bbox"], j["bbox"]);
  EXPECT_EQ(j["unreferenced_vertices"], 0);
  EXPECT_EQ(j["degenerate_facets"], 0);
  EXPECT_DOUBLE_EQ(j["bytes_per_facet"].get<double>(), kBytes / 32.0);
}

TEST(MortarMeshTool, ConvertWritesAValidMesh) {
  testing::TempDir dir;
  const std::string obj = dir.File("quad.obj");
  testing::WriteFileBytes(obj, "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3 4\n");
  const std::string out = dir.File("quad.mesh");
  CommandResult r = Tool({"convert", obj, "-o", out});
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_TRUE(Contains(r.output, "4 vertices, 2 facets")) << r.output;
  EXPECT_EQ(Tool({"validate", out}).exit_code, 0);
  r = Tool({"convert", obj, "-o", out});
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_TRUE(Contains(r.output, "--force")) << r.output;
  EXPECT_EQ(Tool({"convert", obj, "-o", out, "--force"}).exit_code, 0);
  r = Tool({"convert", dir.File("missing.obj"), "-o", dir.File("x.mesh")});
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_FALSE(std::filesystem::exists(dir.File("x.mesh")));
}

}  // namespace
}  // namespace mortar::mesh
