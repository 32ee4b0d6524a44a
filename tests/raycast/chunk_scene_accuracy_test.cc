// ChunkScene against the f64 reference tracer on generated landscapes with vegetation, at the
// origin and at UTM coordinates: facets, hit points, occlusion, router windows, far origins.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <iostream>
#include <limits>

#include "raycast/chunk_scene.h"
#include "raycast/ray_box.h"
#include "tests/raycast/raycast_test_util.h"

namespace mortar::raycast {
namespace {

using testing::Agreement;
using testing::Compare;
using testing::Describe;
using testing::kUtm;
using testing::Landscape;
using testing::LandscapeCase;
using testing::MakeRay;
using testing::Scene;
using testing::Trace;

Agreement RunLandscape(bool utm, const ChunkSceneOptions& options, double* bound = nullptr) {
  const LandscapeCase& c = Landscape(utm);
  const auto scene = Scene(c.chunk, options);
  if (scene == nullptr) return {};
  if (bound != nullptr) *bound = testing::F32VertexBound(scene->frame_reach());
  return Compare(c.rays, Trace(*scene, c.rays), c.reference, 1e-3);
}

void ExpectAgrees(const Agreement& a, double p99_limit) {
  EXPECT_GT(a.both_hit, a.rays / 2) << Describe(a);
  // Rays that graze a facet edge on a silhouette may go either way in f32.
  EXPECT_LE(a.hit_mismatch, a.rays / 2000) << Describe(a);
  EXPECT_LE(a.facet_mismatch_far, a.rays / 2000) << Describe(a);
  EXPECT_LE(a.p99, p99_limit) << Describe(a);
}

TEST(ChunkScene, LandscapeAtTheOriginMatchesTheReference) {
  double bound = 0;
  const Agreement a = RunLandscape(false, testing::Refined(), &bound);
  ExpectAgrees(a, bound);
  std::cout << "origin, chunk frame, refined: " << Describe(a) << " (bound " << bound << ")\n";
  const Agreement raw = RunLandscape(false, {}, &bound);
  ExpectAgrees(raw, testing::kUnrefinedUlps * bound);
  std::cout << "origin, chunk frame, Embree f32 t: " << Describe(raw) << "\n";
}

TEST(ChunkScene, LandscapeAtUtmMatchesTheReferenceToAMillimetre) {
  ChunkSceneOptions raw;
  raw.refine_hits = false;
  const Agreement unrefined = RunLandscape(true, raw);
  std::cout << "UTM, chunk frame, Embree f32 t: " << Describe(unrefined) << "\n";
  ExpectAgrees(unrefined, 1e-3);
  double bound = 0;
  const Agreement refined = RunLandscape(true, testing::Refined(), &bound);
  std::cout << "UTM, chunk frame, refined in f64: " << Describe(refined) << " (bound " << bound
            << ")\n";
  ExpectAgrees(refined, bound);
  // The f64 refinement on the f32 vertices is what brings the error down to the vertices' own.
  EXPECT_LT(refined.p99, 0.5 * unrefined.p99) << Describe(refined) << " vs " << Describe(unrefined);
}

TEST(ChunkScene, WorldFrameF32IsMeasurablyWorseAtUtm) {
  ChunkSceneOptions chunk_frame, world_frame;
  chunk_frame.refine_hits = world_frame.refine_hits = false;
  world_frame.frame = SceneFrame::kWorld;
  const Agreement rebased = RunLandscape(true, chunk_frame);
  const Agreement world = RunLandscape(true, world_frame);
  std::cout << "UTM, world frame, Embree f32 t: " << Describe(world) << "\n";
  EXPECT_GT(world.p99, 1e-2) << Describe(world);
  EXPECT_GT(world.p99, 30 * rebased.p99) << Describe(world) << " vs " << Describe(rebased);
  EXPECT_GT(world.facet_mismatch_far, rebased.facet_mismatch_far);
  world_frame.refine_hits = true;
  const Agreement world_refined = RunLandscape(true, world_frame);
  std::cout << "UTM, world frame, refined in f64: " << Describe(world_refined) << "\n";
  EXPECT_GT(world_refined.facet_mismatch_far + world_refined.hit_mismatch,
            10 * (rebased.facet_mismatch_far + rebased.hit_mismatch) + 10);
}

TEST(ChunkScene, EveryBuildOptionAgreesWithTheReference) {
  std::vector<std::pair<std::string, ChunkSceneOptions>> variants(6);
  variants[0].first = "robust";
  variants[0].second.robust = true;
  variants[1].first = "compact";
  variants[1].second.compact = true;
  variants[2].first = "low";
  variants[2].second.quality = BuildQuality::kLow;
  variants[3].first = "high";
  variants[3].second.quality = BuildQuality::kHigh;
  variants[4].first = "packet16";
  variants[4].second.mode = TraceMode::kPacket16;
  variants[5].first = "robust compact high packet16 seam-test";
  variants[5].second.quality = BuildQuality::kHigh;
  variants[5].second.robust = true;
  variants[5].second.compact = true;
  variants[5].second.mode = TraceMode::kPacket16;
  variants[5].second.seam_test = true;
  for (const auto& [name, options] : variants) {
    SCOPED_TRACE(name);
    double bound = 0;
    const Agreement a = RunLandscape(true, testing::Refined(options), &bound);
    ExpectAgrees(a, bound);
    const Agreement raw = RunLandscape(true, options, &bound);
    ExpectAgrees(raw, testing::kUnrefinedUlps * bound);
  }
}

TEST(ChunkScene, OccludedAgreesWithIntersect) {
  const LandscapeCase& c = Landscape(true);
  for (TraceMode mode : {TraceMode::kSingle, TraceMode::kPacket16}) {
    ChunkSceneOptions options;
    options.mode = mode;
    const auto scene = Scene(c.chunk, options);
    ASSERT_NE(scene, nullptr);
    std::vector<Ray> rays = c.rays;
    // Shorten half the rays so that some end before their hit.
    for (size_t i = 0; i < rays.size(); i += 2)
      rays[i].tfar = static_cast<float>(c.reference[i].hit ? c.reference[i].t * 0.7 : 5.0);
    const std::vector<Hit> hits = Trace(*scene, rays);
    std::vector<uint8_t> occluded(rays.size());
    scene->Occluded(rays.data(), rays.size(), occluded.data());
    size_t disagree = 0, blocked = 0;
    for (size_t i = 0; i < rays.size(); ++i) {
      disagree += hits[i].hit != (occluded[i] == 1);
      blocked += occluded[i];
    }
    EXPECT_EQ(disagree, 0u);
    EXPECT_GT(blocked, rays.size() / 4);
    EXPECT_LT(blocked, rays.size() * 3 / 4);
  }
}

// The router clips each ray to chunk AABBs and may split it further; windows at the exact box
// entry/exit (where the topmost vertex lies on the box face) and split windows must lose nothing.
TEST(ChunkScene, WindowsFromTheRouterLoseNoHits) {
  const LandscapeCase& c = Landscape(true);
  const auto scene = Scene(c.chunk);
  ASSERT_NE(scene, nullptr);
  const std::vector<Hit> full = Trace(*scene, c.rays);
  std::vector<TWindow> whole(c.rays.size()), first(c.rays.size()), second(c.rays.size());
  for (size_t i = 0; i < c.rays.size(); ++i) {
    const std::optional<TWindow> w = ClipRayToBox(c.rays[i], c.chunk.aabb);
    whole[i] = w.value_or(TWindow{1, 0});  // an empty window when the ray misses the box
    // Split at the reference hit itself when there is one: the worst place for a bound.
    const double mid =
        c.reference[i].hit ? c.reference[i].t : 0.5 * (whole[i].tnear + whole[i].tfar);
    first[i] = {whole[i].tnear, mid};
    second[i] = {mid, whole[i].tfar};
  }
  std::vector<Hit> hits(c.rays.size()), a(c.rays.size()), b(c.rays.size());
  scene->IntersectWindows(c.rays.data(), whole.data(), c.rays.size(), hits.data());
  scene->IntersectWindows(c.rays.data(), first.data(), c.rays.size(), a.data());
  scene->IntersectWindows(c.rays.data(), second.data(), c.rays.size(), b.data());
  for (size_t i = 0; i < c.rays.size(); ++i) {
    EXPECT_EQ(hits[i].hit, full[i].hit) << i;
    EXPECT_EQ(hits[i].facet, full[i].facet) << i;
    const Hit& nearer = a[i].t <= b[i].t ? a[i] : b[i];
    EXPECT_EQ(nearer.hit, full[i].hit) << i;
    EXPECT_EQ(nearer.facet, full[i].facet) << i;
  }
  // A window that ends well before the hit sees nothing; the ray's own tfar stays hard.
  const Ray down =
      MakeRay(c.chunk.aabb[0] + 30, c.chunk.aabb[1] + 30, c.chunk.aabb[5] + 10, 0, 0, -1);
  Hit h;
  scene->Intersect(&down, 1, &h);
  ASSERT_TRUE(h.hit);
  const TWindow early = {0, h.t - 0.5};
  Hit none;
  scene->IntersectWindows(&down, &early, 1, &none);
  EXPECT_FALSE(none.hit);
  Ray capped = down;
  capped.tfar = static_cast<float>(h.t - 1e-3);
  const TWindow wide = {0, h.t + 1};
  scene->IntersectWindows(&capped, &wide, 1, &none);
  EXPECT_FALSE(none.hit);
}

TEST(ChunkScene, PartOfALandscapeReportsItsGlobalIds) {
  const LandscapeCase& c = Landscape(true);
  // Facets whose first vertex lies in the western half: ids scattered over the shuffled file.
  const double mid_x = 0.5 * (c.chunk.aabb[0] + c.chunk.aabb[3]);
  std::vector<uint64_t> west;
  for (uint64_t f = 0; f < c.mesh.facet_count(); ++f) {
    if (c.mesh.xyz[3 * c.mesh.facets[3 * f]] < mid_x) west.push_back(f);
  }
  const partition::SceneChunk part = testing::MakeChunk(c.mesh, west, 3, 2);
  const auto scene = Scene(part, testing::Refined());
  ASSERT_NE(scene, nullptr);
  auto reference = ReferenceTracer::Build(part);
  ASSERT_TRUE(reference.ok());
  const std::vector<Hit> hits = Trace(*scene, c.rays);
  const Agreement a = Compare(c.rays, hits, testing::ReferenceHits(*reference, c.rays), 1e-3);
  EXPECT_GT(a.both_hit, c.rays.size() / 4) << Describe(a);
  EXPECT_LT(a.both_hit, c.rays.size() * 3 / 4) << Describe(a);
  EXPECT_EQ(a.hit_mismatch, 0u) << Describe(a);
  EXPECT_EQ(a.facet_mismatch_far, 0u) << Describe(a);
  EXPECT_LE(a.p99, testing::F32VertexBound(scene->frame_reach())) << Describe(a);
  for (const Hit& h : hits) {
    if (h.hit) {
      EXPECT_TRUE(std::binary_search(west.begin(), west.end(), h.facet)) << h.facet;
    }
  }
}

// An origin a thousand kilometres away: the origin moves to the chunk entry in f64 before it is
// rounded, so accuracy does not depend on how far the ray travelled.
TEST(ChunkScene, DistantOriginsKeepAccuracy) {
  const LandscapeCase& c = Landscape(true);
  std::vector<Ray> rays = c.rays;
  for (Ray& r : rays) {
    for (int a = 0; a < 3; ++a) r.origin[a] -= 1e6 * r.dir[a];
    r.tnear = 0;
    r.tfar = std::numeric_limits<float>::infinity();
  }
  auto reference = ReferenceTracer::Build(c.chunk);
  ASSERT_TRUE(reference.ok());
  ChunkSceneOptions raw;
  raw.refine_hits = false;
  const auto scene = Scene(c.chunk, raw);
  ASSERT_NE(scene, nullptr);
  const Agreement a =
      Compare(rays, Trace(*scene, rays), testing::ReferenceHits(*reference, rays), 1e-3);
  ExpectAgrees(a, 1e-3);
}

}  // namespace
}  // namespace mortar::raycast
