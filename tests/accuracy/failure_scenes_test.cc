// The default tracing mode on every scene where methods fail (issue 4), against the f64
// reference: hit/miss agreement, no leaks of aimed rays, sub-millimetre hit points at UTM, no
// self-hits of offset secondary rays, no degenerate facet ever hit. And the checks that show
// these tests can fail: world-f32 at UTM and secondary rays without the offset.
#include <gtest/gtest.h>

#include <cstdio>
#include <map>
#include <memory>
#include <string>

#include "tests/accuracy/accuracy_run.h"
#include "tests/accuracy/accuracy_scenes.h"
#include "tests/common/test_support.h"
#include "tests/raycast/raycast_test_util.h"

namespace mortar::raycast::accuracy {
namespace {

constexpr double kMaxDisagreement = 1e-4;  // hit/miss agreement >= 99.99 %
constexpr double kMaxUtmP99Metres = 1e-3;

// Each scene made and its reference traced once per binary.
const PreparedScene& Scene(const std::string& name) {
  static std::map<std::string, std::pair<std::unique_ptr<AccuracyScene>,
                                         std::unique_ptr<PreparedScene>>> made;
  auto& slot = made[name];
  if (!slot.second) {
    static mortar::testing::TempDir dir;
    slot.first = std::make_unique<AccuracyScene>();
    if (name == "utm_camera") *slot.first = UtmCamera(SceneSize::kTest, dir.path());
    if (name == "shared_edges") *slot.first = SharedEdges(SceneSize::kTest);
    if (name == "grazing") *slot.first = Grazing(SceneSize::kTest);
    if (name == "chunk_faces") *slot.first = ChunkFaces(SceneSize::kTest, dir.path());
    if (name == "secondary") *slot.first = Secondary(SceneSize::kTest, dir.path());
    if (name == "slivers") *slot.first = Slivers(SceneSize::kTest);
    if (name == "dense_vegetation") *slot.first = DenseVegetation(SceneSize::kTest);
    if (name == "clustered") *slot.first = ClusteredVegetation(SceneSize::kTest);
    if (name == "flyover") *slot.first = Flyover(SceneSize::kTest, dir.path());
    auto prepared = Prepare(*slot.first);
    EXPECT_TRUE(prepared.ok()) << prepared.status();
    if (prepared.ok()) slot.second = std::move(*prepared);
  }
  return *slot.second;
}

Figures MeasureMode(const std::string& scene, const TracingMode& mode, bool f32_rays = false) {
  MeasureOptions options;
  options.device = raycast::testing::SharedDevice();
  options.f32_rays = f32_rays;
  auto f = Measure(Scene(scene), mode, options);
  EXPECT_TRUE(f.ok()) << f.status();
  return f.ok() ? *f : Figures{};
}

class FailureScene : public ::testing::TestWithParam<std::string> {};

TEST_P(FailureScene, DefaultModeMeetsTheAccuracyTargets) {
  const PreparedScene& prepared = Scene(GetParam());
  ASSERT_GT(prepared.scene->mesh.facet_count(), 10000u);
  ASSERT_GT(prepared.chunks.size(), 1u) << "every scene must have chunk seams";
  const Figures f = MeasureMode(GetParam(), DefaultMode());
  SCOPED_TRACE(Describe(f));
  ASSERT_GE(f.rays, 20000u);
  EXPECT_GT(f.both_hit, f.rays / 4) << "most rays must hit for the figures to mean anything";
  EXPECT_LE(f.disagreement_rate(), kMaxDisagreement);
  EXPECT_EQ(f.leaks, 0u);
  if (prepared.scene->utm) {
    EXPECT_LE(f.position_error.p99, kMaxUtmP99Metres);
    EXPECT_LE(f.t_error.p99, kMaxUtmP99Metres);
  }
  EXPECT_GT(f.secondary, 0u);
  EXPECT_EQ(f.self_hits_offset, 0u);
  EXPECT_EQ(f.degenerate_hits, 0u);
}

INSTANTIATE_TEST_SUITE_P(Scenes, FailureScene,
                         ::testing::Values("utm_camera", "shared_edges", "grazing", "chunk_faces",
                                           "secondary", "slivers", "dense_vegetation", "clustered",
                                           "flyover"),
                         [](const auto& param_info) { return param_info.param; });

// The memory layouts a user may pick for the watertight mode keep its guarantees: no leaks of
// aimed rays, the same agreement, the same UTM accuracy.
TEST(FailureScenes, EveryWatertightLayoutMeetsTheTargets) {
  for (const char* layout : {"wt-compact", "wt-grids", "wt-triangles"}) {
    for (const char* scene :
         {"shared_edges", "slivers", "utm_camera", "dense_vegetation", "clustered"}) {
      const Figures f = MeasureMode(scene, ModeNamed(layout));
      SCOPED_TRACE(Describe(f));
      EXPECT_EQ(f.leaks, 0u) << layout << " on " << scene;
      EXPECT_LE(f.disagreement_rate(), kMaxDisagreement) << layout << " on " << scene;
      if (Scene(scene).scene->utm) {
        EXPECT_LE(f.position_error.p99, kMaxUtmP99Metres) << layout << " on " << scene;
      }
      EXPECT_EQ(f.self_hits_offset, 0u) << layout << " on " << scene;
    }
  }
}

// FORMATS.md §4 version 2: rays given in f64 from a sensor 10 km out are traced as given (hit
// points within a millimetre, p99, and two at most), and the same rays sent in f32 are measurably
// worse: the rounding of the direction alone moves the hit point by about a millimetre there.
TEST(FailureScenes, FlyoverRaysInF64AreExactAndInF32AreNot) {
  const Figures f64 = MeasureMode("flyover", DefaultMode());
  const Figures f32 = MeasureMode("flyover", DefaultMode(), true);
  SCOPED_TRACE(Describe(f64) + "\n" + Describe(f32));
  std::printf("f64 rays: %s\nf32 rays: %s\n", Describe(f64).c_str(), Describe(f32).c_str());
  ASSERT_GT(f64.both_hit, f64.rays / 2);
  EXPECT_LE(f64.position_error.p99, 1e-3);
  EXPECT_LE(f64.position_error_found.max, 2e-3);
  EXPECT_LE(f64.wrong_facets, f64.both_hit / 10000);
  EXPECT_GT(f32.position_error_found.max, 2e-3);
  EXPECT_GT(f32.position_error.p99, 10 * f64.position_error.p99);
}

// The clustered scene is cut as the partitioner cuts it, with cells of several sizes: the dense
// stands' cells split (FORMATS.md §2.1), so seams run between cells of different sizes.
TEST(FailureScenes, TheClusteredSceneHasSplitCells) {
  const AccuracyScene& s = *Scene("clustered").scene;
  const std::vector<std::vector<uint64_t>> flat = AdaptiveRuns(s.mesh, 1024, 0);
  EXPECT_GT(s.runs.size(), flat.size()) << "no cell split";
  size_t largest = 0, flat_largest = 0;
  for (const auto& r : s.runs) largest = std::max(largest, r.size());
  for (const auto& r : flat) flat_largest = std::max(flat_largest, r.size());
  EXPECT_LE(largest, 4096u);
  EXPECT_GT(flat_largest, 4096u) << "unsplit, a stand's cell holds more than M";
}

TEST(FailureScenes, ScenesWithAimedRaysAndDegenerateFacetsHaveThem) {
  EXPECT_GT(Scene("shared_edges").scene->aimed.size(), 1000u);
  EXPECT_GT(Scene("slivers").scene->aimed.size(), 1000u);
  EXPECT_GT(Scene("slivers").scene->degenerate.size(), 100u);
  // Every aimed ray hits in the reference: the aiming itself is right.
  for (const char* name : {"shared_edges", "slivers", "clustered"}) {
    size_t misses = 0;
    for (const Hit& h : Scene(name).aimed_reference) misses += !h.hit;
    EXPECT_EQ(misses, 0u) << name;
  }
}

// Proof that the UTM test can fail: f32 world coordinates are a quarter metre off at a
// northing of 4.5e6 and the position test sees it.
TEST(FailureScenes, WorldF32IsMeasurablyWorseAtUtm) {
  const Figures chunk = MeasureMode("utm_camera", DefaultMode());
  const Figures world = MeasureMode("utm_camera", ModeNamed("naive"));
  SCOPED_TRACE(Describe(chunk) + "\n" + Describe(world));
  EXPECT_GT(world.position_error.p99, kMaxUtmP99Metres);
  EXPECT_GT(world.position_error.p99, 100 * chunk.position_error.p99);
  const Figures world_refined = MeasureMode("utm_camera", ModeNamed("world-f32"));
  EXPECT_GT(world_refined.disagreements + world_refined.wrong_facets,
            chunk.disagreements + chunk.wrong_facets);
}

// Proof that the leak test can fail: Embree alone, even robust, lets aimed rays through shared
// edges at chunk seams (and through slivers); the f64 seam test closes them.
TEST(FailureScenes, WithoutTheSeamTestAimedRaysLeak) {
  for (const char* scene : {"shared_edges", "slivers"}) {
    const Figures robust = MeasureMode(scene, ModeNamed("robust"));
    const Figures plain = MeasureMode(scene, ModeNamed("chunk-f32"));
    SCOPED_TRACE(Describe(robust) + "\n" + Describe(plain));
    EXPECT_GT(robust.leaks, 0u);
    EXPECT_GT(plain.leaks, robust.leaks);
  }
}

// Proof that the self-hit test can fail: without the offset, secondary rays find their own facet.
TEST(FailureScenes, SecondaryRaysWithoutTheOffsetHitTheirOwnFacet) {
  const Figures f = MeasureMode("secondary", DefaultMode());
  SCOPED_TRACE(Describe(f));
  EXPECT_GT(f.self_hits_raw, f.secondary / 1000);
  EXPECT_EQ(f.self_hits_offset, 0u);
}

}  // namespace
}  // namespace mortar::raycast::accuracy
