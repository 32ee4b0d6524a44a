// Real files from other tools: every OBJ, PLY and STL model of Debian's assimp-testmodels package
// either converts (to the facet count listed here) or is refused with a message that names the
// file's actual problem. Skips, saying why, when the package is not installed.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdint>
#include <filesystem>
#include <map>
#include <string>

#include "absl/strings/ascii.h"
#include "mesh/convert.h"

namespace mortar::mesh {
namespace {

namespace fs = std::filesystem;

constexpr const char* kModels = "/usr/share/assimp/models";

struct Expected {
  int64_t facets = -1;    // converts to this many facets; -1: refused
  const char* says = "";  // converted: a warning it gives (or ""); refused: the error's words
};

// Package version 5.2.5~ds0-1 (Debian 12). Paths relative to kModels.
const std::map<std::string, Expected>& Table() {
  static const std::map<std::string, Expected> table = {
      {"OBJ/WusonOBJ.obj", {3732}},
      {"OBJ/box.obj", {12}},
      {"OBJ/box_UTF16BE.obj", {-1, "the file is UTF-16 BE (byte-order mark FE FF)"}},
      {"OBJ/box_longline.obj", {944}},
      {"OBJ/box_mat_with_spaces.obj", {12}},
      {"OBJ/box_without_lineending.obj", {12}},
      {"OBJ/concave_polygon.obj", {64}},
      {"OBJ/cube_mtllib_after_g.obj", {12}},
      {"OBJ/cube_usemtl.obj", {12}},
      {"OBJ/cube_with_vertexcolors.obj", {12}},
      {"OBJ/cube_with_vertexcolors_uni.obj", {12}},
      {"OBJ/empty_mat.obj", {256, ":233: usemtl without a name"}},
      {"OBJ/multiple_spaces.obj", {1}},
      // "3.1+e2" is not a number: the file tests a reader's tolerance of it.
      {"OBJ/number_formats.obj", {-1, ":11: malformed number '3.1+e2' in vertex"}},
      {"OBJ/point_cloud.obj", {0}},
      {"OBJ/regr01.obj", {-1, ":4841: material name 'Terraind\\xe6k' is not UTF-8"}},
      {"OBJ/regr_3429812.obj", {4}},
      {"OBJ/space_in_material_name.obj", {64}},
      {"OBJ/spider.obj", {1368}},
      {"OBJ/testline.obj", {0}},
      {"OBJ/testmixed.obj", {12}},
      {"OBJ/testpoints.obj", {0}},
      {"PLY/Wuson.ply", {3732, ":3: skipped unknown PLY header line 'Created by Blender3D 247"}},
      {"PLY/cube.ply", {12}},
      {"PLY/cube_binary.ply", {12}},
      {"PLY/cube_uv.ply", {12}},
      {"PLY/float-color.ply", {1}},
      {"PLY/issue623.ply", {-1, "its vertex_indices list is in element 'vertex'"}},
      {"PLY/points.ply", {-1, "(elements: vertex 4): points without facets"}},
      {"PLY/pond.0.ply", {-1, "(elements: vertex 70051): points without facets"}},
      {"STL/3DSMaxExport.STL", {2000}},
      {"STL/Spider_ascii.stl", {1368}},
      {"STL/Spider_binary.stl", {1368}},
      {"STL/Wuson.stl", {3732}},
      {"STL/sphereWithHole.stl", {285}},
      {"STL/triangle.stl", {1}},
      {"STL/triangle_with_empty_solid.stl", {1}},
      {"STL/triangle_with_two_solids.stl", {2}},
      {"invalid/empty.obj", {0}},
      {"invalid/empty.ply", {-1, "not a PLY file"}},
      {"invalid/malformed.obj", {-1, ":23: face index 12 out of range (8 vertices defined)"}},
      {"invalid/malformed2.obj", {-1, ":23: face has 0 vertices, at least 3 needed"}},
  };
  return table;
}

TEST(AssimpTestModels, EveryFileConvertsOrIsRefusedSayingWhy) {
  std::error_code ec;
  if (!fs::is_directory(kModels, ec)) {
    GTEST_SKIP() << kModels << " is absent: install Debian's assimp-testmodels package "
                 << "(deploy/install-deps.sh --tests does) to run the real files";
  }
  int seen = 0;
  for (const auto& entry : fs::recursive_directory_iterator(kModels)) {
    const std::string ext = absl::AsciiStrToLower(entry.path().extension().string());
    if (!entry.is_regular_file() || (ext != ".obj" && ext != ".ply" && ext != ".stl")) continue;
    const std::string path = entry.path().string();
    const std::string rel = fs::relative(entry.path(), kModels).string();
    SCOPED_TRACE(rel);
    const auto it = Table().find(rel);
    if (it == Table().end()) {
      ADD_FAILURE() << "not in the table (another package version?): " << path;
      continue;
    }
    ++seen;
    const Expected& want = it->second;
    absl::StatusOr<MeshData> mesh = ReadForeignMesh(path);
    if (want.facets < 0) {
      ASSERT_FALSE(mesh.ok()) << "converted to " << mesh->facet_count() << " facets";
      const std::string message(mesh.status().message());
      EXPECT_EQ(message.rfind(path, 0), 0u) << "the error must start with the path: " << message;
      EXPECT_NE(message.find(want.says), std::string::npos) << message;
      continue;
    }
    ASSERT_TRUE(mesh.ok()) << mesh.status();
    EXPECT_EQ(mesh->facet_count(), static_cast<uint64_t>(want.facets));
    const bool warned = std::any_of(
        mesh->warnings.begin(), mesh->warnings.end(),
        [&](const std::string& w) { return *want.says != 0 && w.find(want.says) != w.npos; });
    EXPECT_EQ(warned, *want.says != 0) << (mesh->warnings.empty() ? "" : mesh->warnings[0]);
    if (*want.says == 0) {
      EXPECT_TRUE(mesh->warnings.empty()) << mesh->warnings[0];
    }
  }
  EXPECT_EQ(seen, static_cast<int>(Table().size())) << "files of the table are missing";
}

}  // namespace
}  // namespace mortar::mesh
