// Prepared scenes as files (ChunkScene::Save / Load): a scene read back traces exactly as the one
// prepared from its chunk, in every layout; a file of another key, chunk or shape is refused by
// path and offset, never used.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "raycast/chunk_scene.h"
#include "tests/common/test_support.h"
#include "tests/raycast/chunked_test_util.h"
#include "tests/raycast/raycast_test_util.h"

namespace mortar::raycast {
namespace {

namespace fs = std::filesystem;
using testing::SameBits;

constexpr uint64_t kKey = 0x5eed5eed12345678ull;

constexpr uint32_t kMaterials = 3;

bool Says(const absl::Status& status, const std::string& part) {
  return std::string(status.message()).find(part) != std::string::npos;
}

// The landscape's western half as a chunk, a few facets of the eastern half as its halo, and one
// sliver (a facet a few nanometres thin) so that every array of the file has entries.
struct Case {
  mesh::MeshData mesh;
  partition::SceneChunk chunk;
  std::vector<HaloFacet> halo;
};

const Case& TheCase() {
  static const Case* c = [] {
    auto* out = new Case{testing::Landscape(true).mesh, {}, {}};
    mesh::MeshData& m = out->mesh;
    const uint64_t v = m.vertex_count();
    // A sliver along the first facet's first edge. A copy of the vertices: inserting into xyz
    // may move it (ASan found the old pointer read after the move).
    const std::vector<double> p(m.xyz.begin(), m.xyz.end());
    const uint64_t a = m.facets[0], b = m.facets[1];
    for (uint64_t k : {a, b}) m.xyz.insert(m.xyz.end(), p.begin() + 3 * k, p.begin() + 3 * k + 3);
    m.xyz.insert(m.xyz.end(), {0.5 * (p[3 * a] + p[3 * b]), 0.5 * (p[3 * a + 1] + p[3 * b + 1]),
                               0.5 * (p[3 * a + 2] + p[3 * b + 2]) + 1e-9});
    m.facets.insert(m.facets.end(), {v, v + 1, v + 2});
    // Materials 0-2 in a pattern no slot order keeps by accident.
    m.materials.resize(m.facet_count());
    for (uint64_t f = 0; f < m.facet_count(); ++f) m.materials[f] = (f * 7 + f / 5) % kMaterials;
    m.material_names = {"soil", "rock", "leaf"};
    const std::array<double, 6> box = testing::MeshBounds(m);
    const double mid = 0.5 * (box[0] + box[3]);
    std::vector<uint64_t> west;
    for (uint64_t f = 0; f < m.facet_count(); ++f) {
      const double* v0 = m.xyz.data() + 3 * m.facets[3 * f];
      if (v0[0] < mid) {
        west.push_back(f);
      } else if (out->halo.size() < 40) {
        HaloFacet h{f, {}, m.materials[f]};
        for (int k = 0; k < 3; ++k) {
          std::memcpy(h.xyz + 3 * k, m.xyz.data() + 3 * m.facets[3 * f + k], 3 * sizeof(double));
        }
        out->halo.push_back(h);
      }
    }
    out->chunk = testing::MakeChunk(m, west, 0x2b, 6);
    return out;
  }();
  return *c;
}

// The watertight mode, as mortard runs it.
ChunkSceneOptions Watertight() {
  ChunkSceneOptions o;
  o.robust = true;
  o.seam_test = true;
  return o;
}

std::vector<ChunkSceneOptions> Layouts() {
  std::vector<ChunkSceneOptions> all;
  for (int layout = 0; layout < 3; ++layout) {
    ChunkSceneOptions o = Watertight();
    o.quads = layout != 2;
    o.grids = layout == 0;
    all.push_back(o);
  }
  all.push_back(ChunkSceneOptions());  // no halo, no slivers
  return all;
}

TEST(ChunkSceneFile, ASceneReadBackTracesAsThePreparedOneInEveryLayout) {
  const Case& c = TheCase();
  mortar::testing::TempDir dir;
  const std::vector<Ray> rays = testing::LandscapeRays(testing::MeshBounds(c.mesh), 20000, 3);
  for (const ChunkSceneOptions& o : Layouts()) {
    SCOPED_TRACE(ChunkScene::LayoutKey(o));
    const std::string path = dir.File("s.scene");
    absl::StatusOr<std::unique_ptr<ChunkScene>> prepared =
        ChunkScene::Prepare(testing::SharedDevice(), c.chunk, o, c.halo);
    ASSERT_TRUE(prepared.ok()) << prepared.status();
    ASSERT_TRUE((*prepared)->Save(path, kKey).ok());
    ASSERT_TRUE((*prepared)->Commit().ok());
    absl::StatusOr<std::unique_ptr<ChunkScene>> loaded = ChunkScene::Load(
        testing::SharedDevice(), path, kKey, 0x2b, 6, o, c.mesh.facet_count(), kMaterials);
    ASSERT_TRUE(loaded.ok()) << loaded.status();
    ASSERT_TRUE((*loaded)->Commit().ok());
    const ChunkScene& a = **prepared;
    const ChunkScene& b = **loaded;
    EXPECT_EQ(b.prim_count(), a.prim_count());
    EXPECT_EQ(b.quad_count(), a.quad_count());
    EXPECT_EQ(b.grid_cell_count(), a.grid_cell_count());
    EXPECT_EQ(b.halo_count(), a.halo_count());
    EXPECT_EQ(b.seam_facet_count(), a.seam_facet_count());
    EXPECT_EQ(b.degenerate_count(), a.degenerate_count());
    EXPECT_EQ(b.facet_count(), a.facet_count());
    // Embree's own bytes depend on how many threads its build used; the rest is the file's.
    const ResidentBytes ra = a.resident_bytes(), rb = b.resident_bytes();
    EXPECT_EQ(rb.total() - rb.embree, ra.total() - ra.embree);
    EXPECT_EQ(rb.halo, ra.halo);
    EXPECT_EQ(rb.slivers, ra.slivers);
    EXPECT_EQ(b.bounds(), a.bounds());
    if (o.seam_test) {
      EXPECT_GT(a.halo_count(), 0u);
      EXPECT_GT(a.seam_facet_count(), a.halo_count()) << "no sliver held";
    }
    const std::vector<Hit> ha = testing::Trace(a, rays), hb = testing::Trace(b, rays);
    size_t hits = 0, differ = 0;
    for (size_t i = 0; i < rays.size(); ++i) {
      hits += ha[i].hit;
      differ += !SameBits(ha[i], hb[i]);
      if (!ha[i].hit) continue;
      // Every hit names its facet's material, before and after the file (halo hits:
      // chunk_halo_test).
      ASSERT_EQ(ha[i].material, c.mesh.materials[ha[i].facet]) << "ray " << i;
      ASSERT_EQ(hb[i].material, ha[i].material) << "ray " << i;
    }
    EXPECT_GT(hits, rays.size() / 10);
    EXPECT_EQ(differ, 0u);
    EXPECT_TRUE(a.has_materials() && b.has_materials());
    EXPECT_EQ(ra.materials, 2 * (a.prim_count() - a.halo_count()));
  }
}

class ChunkSceneFileErrors : public ::testing::Test {
 protected:
  void SetUp() override {
    absl::StatusOr<std::unique_ptr<ChunkScene>> s =
        ChunkScene::Prepare(testing::SharedDevice(), TheCase().chunk, Watertight(), TheCase().halo);
    ASSERT_TRUE(s.ok()) << s.status();
    path_ = dir_.File("s.scene");
    ASSERT_TRUE((*s)->Save(path_, kKey).ok());
  }
  absl::Status Load(uint64_t key = kKey, uint64_t header = 0x2b,
                    uint32_t materials = kMaterials) const {
    return ChunkScene::Load(testing::SharedDevice(), path_, key, header, 6, Watertight(),
                            TheCase().mesh.facet_count(), materials)
        .status();
  }
  void Patch(uint64_t offset, const void* bytes, size_t n) const {
    std::fstream f(path_, std::ios::in | std::ios::out | std::ios::binary);
    f.seekp(static_cast<std::streamoff>(offset));
    f.write(static_cast<const char*>(bytes), static_cast<std::streamsize>(n));
  }
  mortar::testing::TempDir dir_;
  std::string path_;
};

TEST_F(ChunkSceneFileErrors, MissingIsNotFoundAndAnotherKeyIsStale) {
  EXPECT_TRUE(absl::IsNotFound(ChunkScene::Load(testing::SharedDevice(), dir_.File("none"), kKey,
                                                0x2b, 6, {}, 10)
                                   .status()));
  const absl::Status st = Load(kKey + 1);
  EXPECT_TRUE(absl::IsFailedPrecondition(st)) << st;
  EXPECT_TRUE(Says(st, path_) && Says(st, "stale")) << st;
  EXPECT_NE(ChunkScene::LayoutKey({}), ChunkScene::LayoutKey([] {
              ChunkSceneOptions o;
              o.grids = true;
              return o;
            }()));
}

TEST_F(ChunkSceneFileErrors, AnotherChunkOrAShortFileIsRefused) {
  absl::Status st = Load(kKey, 0x2c);
  EXPECT_TRUE(absl::IsDataLoss(st)) << st;
  EXPECT_TRUE(Says(st, "offset 16: chunk 43 (6 bits), expected 44")) << st;
  fs::resize_file(path_, fs::file_size(path_) - 9);
  st = Load();
  EXPECT_TRUE(absl::IsDataLoss(st)) << st;
  EXPECT_TRUE(Says(st, "sliver normals in the")) << st;
  fs::resize_file(path_, 100);
  st = Load();
  EXPECT_TRUE(Says(st, "shorter than the 192-byte header")) << st;
}

TEST_F(ChunkSceneFileErrors, MaterialsMustMatchTheMeshsNames) {
  EXPECT_TRUE(Load().ok()) << Load();
  absl::Status st = Load(kKey, 0x2b, 0);  // the mesh has no materials, the file has
  EXPECT_TRUE(absl::IsDataLoss(st)) << st;
  EXPECT_TRUE(Says(st, "materials for") && Says(st, "slots of a mesh without materials")) << st;
  st = Load(kKey, 0x2b, 2);  // ids 0-2 against two names
  EXPECT_TRUE(absl::IsDataLoss(st)) << st;
  EXPECT_TRUE(Says(st, "material 2 is not below the 2 names")) << st;
  // A file of the version before materials is stale, not damaged: prepared again, no warning.
  Patch(7, "1", 1);
  st = Load();
  EXPECT_TRUE(absl::IsFailedPrecondition(st)) << st;
  EXPECT_TRUE(Says(st, "offset 7: scene file version 1, not 2 (stale)")) << st;
}

TEST_F(ChunkSceneFileErrors, DamagedArraysNameTheirOffset) {
  // The vertex array starts at 192 (its count) and 200 (its floats).
  const float nan = std::numeric_limits<float>::quiet_NaN();
  Patch(200 + 4 * 7, &nan, sizeof(nan));
  absl::Status st = Load();
  EXPECT_TRUE(absl::IsDataLoss(st)) << st;
  EXPECT_TRUE(Says(st, "offset 228: vertex 2 is not finite")) << st;

  SetUp();  // a fresh file
  uint64_t floats = 0;
  {
    std::ifstream f(path_, std::ios::binary);
    f.seekg(192);
    f.read(reinterpret_cast<char*>(&floats), sizeof(floats));
  }
  // The grid arrays are empty (no grids by default); the quads' count follows the rotations.
  const uint64_t grids_at = 200 + ((4 * floats + 7) & ~uint64_t{7});
  const uint64_t quads_at = grids_at + 8 + 8 + 8;  // grids, first cells, cell rotations: 0 each
  const uint32_t far = 0x7fffffff;
  Patch(quads_at + 8 + 4 * 5, &far, sizeof(far));
  st = Load();
  EXPECT_TRUE(absl::IsDataLoss(st)) << st;
  EXPECT_TRUE(Says(st, absl::StrCat("offset ", quads_at + 8 + 20, ": quad index 2147483647")))
      << st;
}

}  // namespace
}  // namespace mortar::raycast
