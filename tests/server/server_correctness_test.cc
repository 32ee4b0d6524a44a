// mortard's answers, through the client library, against the f64 reference tracer over the whole
// mesh (agreement) and against the server's own chunk files traced in this process (bit for bit,
// at every rank count). A DRIVER test: CTest runs it at MORTAR_TEST_NP = 1, 2, 3.
#include <gtest/gtest.h>

#include <cmath>
#include <memory>
#include <string>
#include <vector>

#include "mesh/mesh_reader.h"
#include "tests/common/chunk_conformance.h"
#include "tests/common/test_support.h"
#include "tests/raycast/raycast_test_util.h"
#include "tests/server/server_process.h"
#include "tests/server/server_test_util.h"

namespace mortar::testing {
namespace {

struct MeshCase {
  const char* name;
  LandscapeSpec spec;
  uint64_t min_facets_per_chunk;
};

// Several thousand facets at the origin, without materials; about 100k at UTM coordinates, with
// the generator's.
const MeshCase kCases[] = {
    {"origin", {40, 1, 1, 2.0, {0, 0, 0}, 5, /*materials=*/false}, 1500},
    {"utm", {80, 2, 2, 1.0, {500000, 4500000, 100}, 9}, 6000},
};

struct Served {
  std::unique_ptr<TempDir> dir;
  std::string mesh, cache;
  std::unique_ptr<ServerProcess> server;
  MeshReference reference;
  std::vector<Ray> rays;
  std::vector<Hit> reference_hits;
};

// One server per mesh for the whole binary: starting mortard is the slow part.
class ServersEnvironment : public ::testing::Environment {
 public:
  static Served& Get(size_t i) { return *served_[i]; }
  static size_t count() { return served_.size(); }

  void SetUp() override {
    for (const MeshCase& c : kCases) {
      auto s = std::make_unique<Served>();
      s->dir = std::make_unique<TempDir>();
      s->mesh = s->dir->File(std::string(c.name) + ".mesh");
      s->cache = s->dir->File("cache");
      std::string error;
      ASSERT_TRUE(WriteLandscape(c.spec, s->mesh, error)) << error;
      ServerConfig config;
      config.np = TestNp();
      config.mesh = s->mesh;
      config.min_facets_per_chunk = c.min_facets_per_chunk;
      config.cache_dir = s->cache;
      s->server = std::make_unique<ServerProcess>(config, s->dir->path());
      ASSERT_TRUE(s->server->StartServing(error)) << error;
      absl::StatusOr<MeshReference> ref = LoadReference(s->mesh);
      ASSERT_TRUE(ref.ok()) << ref.status();
      s->reference = std::move(*ref);
      s->rays = MixedRays(s->reference, 3000, 1234);
      s->reference_hits = raycast::testing::ReferenceHits(*s->reference.tracer, s->rays);
      served_.push_back(std::move(s));
    }
  }

  void TearDown() override {
    for (auto& s : served_) ExpectCleanStop(*s->server);
    served_.clear();
  }

 private:
  static std::vector<std::unique_ptr<Served>> served_;
};
std::vector<std::unique_ptr<Served>> ServersEnvironment::served_;
const ::testing::Environment* const kEnv =
    ::testing::AddGlobalTestEnvironment(new ServersEnvironment);

class ServerCorrectness : public ::testing::TestWithParam<size_t> {
 protected:
  void SetUp() override {
    if (ServersEnvironment::count() <= GetParam()) GTEST_FAIL() << "the server did not start";
  }
  Served& s() { return ServersEnvironment::Get(GetParam()); }
};

TEST_P(ServerCorrectness, IntersectAgreesWithReferenceTracer) {
  absl::StatusOr<std::vector<Hit>> hits = s().server->client().Intersect(
      s().rays);
  ASSERT_TRUE(hits.ok()) << hits.status();
  ASSERT_EQ(hits->size(), s().rays.size());
  const raycast::testing::Agreement a =
      raycast::testing::Compare(s().rays, *hits, s().reference_hits, 1e-3);
  SCOPED_TRACE(raycast::testing::Describe(a));
  EXPECT_GT(a.both_hit, s().rays.size() / 3);  // the rays do reach the landscape
  EXPECT_LE(a.hit_mismatch, s().rays.size() / 1000);
  EXPECT_LE(a.facet_mismatch_far, s().rays.size() / 1000);
  EXPECT_LT(a.p99, 1e-4);
  for (size_t i = 0; i < hits->size(); ++i) {
    const Hit& h = (*hits)[i];
    if (!h.hit) {
      ASSERT_TRUE(std::isinf(h.t) && h.facet == kNoFacet && h.u == 0 && h.v == 0)
          << "ray " << i;
      continue;
    }
    ASSERT_LT(h.facet, s().reference.facet_count) << "ray " << i;
    ASSERT_GE(h.t, s().rays[i].tnear) << "ray " << i;
    ASSERT_LE(h.t, s().rays[i].tfar) << "ray " << i;
    const double n2 = double{h.normal[0]} * h.normal[0] + double{h.normal[1]} * h.normal[1] +
                      double{h.normal[2]} * h.normal[2];
    ASSERT_NEAR(n2, 1.0, 1e-5) << "ray " << i;
  }
}

TEST_P(ServerCorrectness, OccludedAgreesWithReferenceTracer) {
  absl::StatusOr<std::vector<uint8_t>> occluded =
      s().server->client().Occluded(s().rays);
  ASSERT_TRUE(occluded.ok()) << occluded.status();
  ASSERT_EQ(occluded->size(), s().rays.size());
  size_t mismatch = 0, blocked = 0;
  for (size_t i = 0; i < s().rays.size(); ++i) {
    ASSERT_LE((*occluded)[i], 1) << "ray " << i;
    blocked += (*occluded)[i];
    mismatch += ((*occluded)[i] != 0) != s().reference_hits[i].hit;
  }
  EXPECT_GT(blocked, s().rays.size() / 3);
  EXPECT_LE(mismatch, s().rays.size() / 1000);
}

// The chunk files the server wrote, traced by one LocalTracer here, give the same bits whatever
// the number of ranks the server spread them over.
TEST_P(ServerCorrectness, HitsEqualInProcessTracerOverTheServersChunks) {
  absl::StatusOr<std::unique_ptr<CacheTwin>> twin = CacheTwin::Load(s().cache);
  ASSERT_TRUE(twin.ok()) << twin.status();
  EXPECT_GT((*twin)->chunk_count(), 4u);
  std::vector<Hit> expected;
  ASSERT_TRUE((*twin)->Intersect(s().rays, expected).ok());
  absl::StatusOr<std::vector<Hit>> hits =
      s().server->client().Intersect(s().rays);
  ASSERT_TRUE(hits.ok()) << hits.status();
  const int64_t diff = FirstDifference(*hits, expected);
  EXPECT_EQ(diff, -1) << "ray " << diff << ": server " << DescribeHit((*hits)[diff])
                      << ", in process " << DescribeHit(expected[diff]);

  std::vector<uint8_t> expected_occluded;
  ASSERT_TRUE((*twin)->Occluded(s().rays, expected_occluded).ok());
  absl::StatusOr<std::vector<uint8_t>> occluded =
      s().server->client().Occluded(s().rays);
  ASSERT_TRUE(occluded.ok()) << occluded.status();
  EXPECT_EQ(*occluded, expected_occluded);
}

// Each hit names its facet's material as the mesh file gives it (own facets, halo facets at the
// seams, slivers), at every rank count; a mesh without materials sends none.
TEST_P(ServerCorrectness, EveryHitNamesItsFacetsMaterial) {
  absl::StatusOr<mesh::MeshFile> file = mesh::MeshFile::Open(s().mesh);
  ASSERT_TRUE(file.ok()) << file.status();
  std::vector<uint16_t> materials(file->has_materials() ? file->header().facet_count : 0);
  if (!materials.empty()) {
    ASSERT_TRUE(file->ReadMaterials(0, materials.size(), materials.data()).ok());
  }
  absl::StatusOr<v1::SceneInfo> info = s().server->client().GetSceneInfo();
  ASSERT_TRUE(info.ok()) << info.status();
  const std::vector<std::string> names(info->materials().begin(), info->materials().end());
  EXPECT_EQ(names, file->material_names());
  EXPECT_EQ(file->has_materials(), kCases[GetParam()].spec.materials);
  absl::StatusOr<std::vector<Hit>> hits = s().server->client().Intersect(s().rays);
  ASSERT_TRUE(hits.ok()) << hits.status();
  std::vector<uint64_t> per_material(names.size() + 1, 0);
  for (size_t i = 0; i < hits->size(); ++i) {
    const Hit& h = (*hits)[i];
    if (!h.hit) continue;
    const uint16_t expected = materials.empty() ? 0 : materials[h.facet];
    ASSERT_EQ(h.material, expected) << "ray " << i << " hit facet " << h.facet;
    per_material[h.material]++;
  }
  if (!names.empty()) {  // the rays see soil, rock and leaves
    EXPECT_GT(per_material[0], 0u);
    EXPECT_GT(per_material[1], 0u);
    EXPECT_GT(per_material[3], 0u);
  }
}

TEST_P(ServerCorrectness, SceneInfoDescribesTheMeshAndRanks) {
  absl::StatusOr<v1::SceneInfo> info = s().server->client().GetSceneInfo();
  ASSERT_TRUE(info.ok()) << info.status();
  EXPECT_EQ(info->facet_count(), s().reference.facet_count);
  EXPECT_EQ(info->ranks(), static_cast<uint32_t>(TestNp()));
  EXPECT_EQ(info->chunks_size(), static_cast<int>(info->chunk_count()));
  uint64_t facets = 0;
  for (const v1::ChunkSummary& c : info->chunks()) {
    facets += c.facet_count();
    EXPECT_LT(c.rank(), info->ranks());
  }
  EXPECT_EQ(facets, info->facet_count());
  EXPECT_DOUBLE_EQ(info->bbox().min_x(), s().reference.bounds[0]);
  EXPECT_DOUBLE_EQ(info->bbox().max_z(), s().reference.bounds[5]);
  // The default tracing mode is the watertight one, and it says how far secondary rays step off.
  EXPECT_EQ(info->mode().vertex_frame(), "chunk-f32");
  EXPECT_TRUE(info->mode().robust());
  EXPECT_TRUE(info->mode().seam_test());
  EXPECT_FALSE(info->mode().refine_hits());
  EXPECT_GT(info->mode().self_hit_offset(), 0.0);
  EXPECT_LT(info->mode().self_hit_offset(), 1e-2);
}

TEST_P(ServerCorrectness, CacheDirectoryConforms) {
  const absl::StatusOr<ChunkConformance> c = CheckChunkDirectory(s().mesh, s().cache);
  EXPECT_TRUE(c.ok()) << c.status();
}

TEST_P(ServerCorrectness, CacheDirectoryPassesCheckChunks) {
  if (const auto why = IndependentCheckerMissing()) GTEST_SKIP() << *why;
  const CommandResult r = RunIndependentChecker(s().mesh, s().cache);
  EXPECT_EQ(r.exit_code, 0) << r.output;
}

INSTANTIATE_TEST_SUITE_P(Meshes, ServerCorrectness, ::testing::Values(size_t{0}, size_t{1}),
                         [](const ::testing::TestParamInfo<size_t>& p) {
                           return std::string(kCases[p.param].name);
                         });

}  // namespace
}  // namespace mortar::testing
