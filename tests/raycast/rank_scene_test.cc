// The rank scene (one two-level Embree scene over a rank's resident chunks) and LocalTracer's
// rank scene mode: agreement with the f64 reference and with the per-chunk trace, at any chunk
// distribution over simulated ranks, on seams, degenerate facets and empty or single chunk sets.
#include "raycast/rank_scene.h"

#include <gtest/gtest.h>

#include <cmath>
#include <iostream>
#include <map>
#include <memory>
#include <random>
#include <string>
#include <utility>
#include <vector>

#include "raycast/local_tracer.h"
#include "tests/raycast/chunked_test_util.h"
#include "tests/raycast/raycast_test_util.h"

namespace mortar::raycast {
namespace {

using testing::ChunkedScene;
using testing::Landscape;
using testing::LandscapeCase;
using testing::SameBits;

using testing::Cut;

const ChunkedScene& Chunked(const Cut& cut) { return testing::ChunkedLandscape(cut); }

LocalTracerOptions RankMode() {
  LocalTracerOptions o;
  o.rank_scene = true;
  return o;
}

std::unique_ptr<LocalTracer> RankTracer(const ChunkRouter& router,
                                        std::vector<const ChunkScene*> scenes,
                                        LocalTracerOptions options = RankMode()) {
  auto tracer = LocalTracer::Create(router, std::move(scenes), options, testing::SharedDevice());
  EXPECT_TRUE(tracer.ok()) << tracer.status();
  return tracer.ok() ? *std::move(tracer) : nullptr;
}

// Same hit/miss, and the same facet unless both hits are at the same t (an exact tie).
bool AgreeUpToTies(const Hit& a, const Hit& b) {
  if (a.hit != b.hit) return false;
  return !a.hit || a.facet == b.facet || std::abs(a.t - b.t) <= 1e-9 * std::abs(b.t);
}

size_t Disagreements(const std::vector<Hit>& a, const std::vector<Hit>& b) {
  size_t n = 0;
  for (size_t i = 0; i < a.size(); ++i) n += !AgreeUpToTies(a[i], b[i]);
  return n;
}

class RankSceneLandscape : public ::testing::TestWithParam<Cut> {};

TEST_P(RankSceneLandscape, AgreesWithTheReferenceAndThePerChunkTrace) {
  const LandscapeCase& c = Landscape(GetParam().utm);
  const ChunkedScene& chunked = Chunked(GetParam());
  const auto tracer = RankTracer(*chunked.router, chunked.Resident());
  ASSERT_NE(tracer, nullptr);
  ASSERT_NE(tracer->rank_scene(), nullptr);
  EXPECT_EQ(tracer->rank_scene()->inexact_translations(), 0u);
  std::vector<Hit> hits(c.rays.size());
  uint64_t visits = 0;
  ASSERT_TRUE(tracer->IntersectAll(c.rays, hits, &visits).ok());
  const testing::Agreement ref = testing::Compare(c.rays, hits, c.reference, 1e-3);
  std::cout << chunked.chunks.size()
            << " chunks, rank scene vs reference: " << testing::Describe(ref) << "\n";
  EXPECT_LE(ref.hit_mismatch, c.rays.size() / 10000);  // >= 99.99% hit/miss agreement
  EXPECT_EQ(ref.facet_mismatch_far, 0u);
  EXPECT_LE(ref.p99, 1e-3);
  EXPECT_EQ(visits, c.rays.size());  // one rank visit per ray
  const LocalTracer per_chunk(*chunked.router, chunked.Resident());
  std::vector<Hit> chunk_hits(c.rays.size());
  ASSERT_TRUE(per_chunk.IntersectAll(c.rays, chunk_hits).ok());
  // f32 frames differ, so a facet grazed at its edge may be hit in one and missed in the other.
  const testing::Agreement chunk = testing::Compare(c.rays, hits, chunk_hits, 1e-3);
  EXPECT_LE(chunk.hit_mismatch, c.rays.size() / 10000) << testing::Describe(chunk);
  EXPECT_EQ(chunk.facet_mismatch_far, 0u) << testing::Describe(chunk);
  std::vector<uint8_t> occluded(c.rays.size()), chunk_occluded(c.rays.size());
  ASSERT_TRUE(tracer->OccludedAll(c.rays, occluded).ok());
  ASSERT_TRUE(per_chunk.OccludedAll(c.rays, chunk_occluded).ok());
  size_t occluded_differ = 0;
  for (size_t i = 0; i < c.rays.size(); ++i) occluded_differ += occluded[i] != chunk_occluded[i];
  EXPECT_LE(occluded_differ, c.rays.size() / 10000);
  size_t occluded_mismatch = 0;
  for (size_t i = 0; i < c.rays.size(); ++i) occluded_mismatch += occluded[i] != c.reference[i].hit;
  EXPECT_LE(occluded_mismatch, c.rays.size() / 10000);
}

TEST_P(RankSceneLandscape, SimulatedRanksAgreeWithTheAllResidentTrace) {
  const LandscapeCase& c = Landscape(GetParam().utm);
  const ChunkedScene& chunked = Chunked(GetParam());
  const auto one_rank = RankTracer(*chunked.router, chunked.Resident());
  ASSERT_NE(one_rank, nullptr);
  std::vector<Hit> all(c.rays.size());
  std::vector<uint8_t> all_occluded(c.rays.size());
  ASSERT_TRUE(one_rank->IntersectAll(c.rays, all).ok());
  ASSERT_TRUE(one_rank->OccludedAll(c.rays, all_occluded).ok());
  const size_t n = chunked.chunks.size();
  std::mt19937_64 rng(n + 7);
  for (int ranks = 1; ranks <= 4; ++ranks) {
    for (int assignment = 0; assignment < 3; ++assignment) {
      std::vector<int> owner(n);
      for (size_t k = 0; k < n; ++k) {
        owner[k] = assignment == 0 ? static_cast<int>(k % ranks) : static_cast<int>(rng() % ranks);
      }
      LocalTracerOptions options = RankMode();
      options.block_rays = assignment == 2 ? 17 : 256;
      const testing::RankSimulation sim = testing::SimulateRanks(chunked, owner, ranks, options);
      std::vector<Hit> hits;
      std::vector<uint8_t> occluded;
      uint64_t visits = 0;
      ASSERT_TRUE(sim.Run(c.rays, &hits, nullptr, &visits).ok());
      ASSERT_TRUE(sim.Run(c.rays, nullptr, &occluded, nullptr).ok());
      EXPECT_EQ(Disagreements(hits, all), 0u) << ranks << " ranks, assignment " << assignment;
      EXPECT_EQ(occluded, all_occluded) << ranks << " ranks, assignment " << assignment;
      if (ranks == 1) {
        EXPECT_LE(visits, c.rays.size());
      }
    }
  }
}

INSTANTIATE_TEST_SUITE_P(Cuts, RankSceneLandscape,
                         ::testing::Values(Cut{false, 16}, Cut{true, 37}, Cut{true, 64},
                                           Cut{false, 0}, Cut{true, 1}),
                         [](const ::testing::TestParamInfo<Cut>& param_info) {
                           return std::string(param_info.param.utm ? "Utm" : "Origin") +
                                  (param_info.param.chunks > 0
                                       ? "Morton" + std::to_string(param_info.param.chunks)
                                       : std::string("Grid8x8"));
                         });

TEST(RankScene, OneChunkAgreesWithItsChunkScene) {
  const LandscapeCase& c = Landscape(true);
  const auto whole = testing::Scene(c.chunk);
  ASSERT_NE(whole, nullptr);
  auto rank = RankScene::Create(testing::SharedDevice(), {whole.get()});
  ASSERT_TRUE(rank.ok()) << rank.status();
  EXPECT_EQ((*rank)->instance_count(), 1u);
  EXPECT_EQ((*rank)->origin(), whole->frame_origin());
  std::vector<Hit> hits(c.rays.size());
  ASSERT_TRUE((*rank)->Intersect(c.rays.data(), c.rays.size(), hits.data()).ok());
  const std::vector<Hit> expected = testing::Trace(*whole, c.rays);
  EXPECT_EQ(Disagreements(hits, expected), 0u);
  size_t same_bits = 0;
  for (size_t i = 0; i < hits.size(); ++i) same_bits += SameBits(hits[i], expected[i]);
  EXPECT_GE(same_bits, hits.size() * 999 / 1000);  // the f64 refinement gives the same t
}

TEST(RankScene, EmptyResidentSetMissesEverythingAndTracesNothing) {
  const LandscapeCase& c = Landscape(false);
  auto rank = RankScene::Create(testing::SharedDevice(), {nullptr, nullptr});
  ASSERT_TRUE(rank.ok()) << rank.status();
  std::vector<Hit> hits(c.rays.size());
  std::vector<uint8_t> occluded(c.rays.size(), 1);
  ASSERT_TRUE((*rank)->Intersect(c.rays.data(), 100, hits.data()).ok());
  ASSERT_TRUE((*rank)->Occluded(c.rays.data(), 100, occluded.data()).ok());
  for (size_t i = 0; i < 100; ++i) {
    EXPECT_FALSE(hits[i].hit);
    EXPECT_EQ(occluded[i], 0);
  }
  EXPECT_EQ(RankScene::Create(nullptr, {}).status().code(), absl::StatusCode::kInvalidArgument);
  // A tracer with nothing resident hands every item back untouched.
  const ChunkedScene& chunked = Chunked({false, 16});
  const auto tracer = RankTracer(*chunked.router, chunked.Resident(std::vector<int>(16, 1), 0));
  ASSERT_NE(tracer, nullptr);
  std::vector<TraceItem> items(100);
  std::vector<TraceResult> results(100);
  for (size_t i = 0; i < items.size(); ++i) items[i].ray = c.rays[i];
  ASSERT_TRUE(tracer->Intersect(items, results).ok());
  std::vector<RouteEntry> route;
  for (size_t i = 0; i < items.size(); ++i) {
    chunked.router->Route(items[i].ray, route);
    EXPECT_EQ(results[i].visits, 0u);
    EXPECT_EQ(results[i].cursor, route.empty() ? kRouteDone : 0u);
  }
}

// Facets 0 and 2 degenerate (repeated or collinear vertices), 1 a unit triangle at z = 0, 3 a
// triangle at z = 1 above x in [5, 6], all in one chunk, so that Embree's primitive ids are not
// the local facets; a second chunk holds a square beside it.
TEST(RankScene, DegenerateFacetsAreNeverHitAndPrimitiveIdsMapToFacets) {
  mesh::MeshData mesh;
  mesh.xyz = {0, 0, 0, 1, 0, 0, 0, 1, 0, 5, 0, 1, 6, 0, 1, 5, 1, 1, 3, 0, 0, 3, 1, 0, 3, 2, 0};
  mesh.facets = {0, 0, 1, 0, 1, 2, 6, 7, 8, 3, 4, 5};
  std::vector<std::vector<uint64_t>> runs = {{0, 1, 2, 3}};
  auto chunked = testing::BuildChunked(mesh, runs);
  ASSERT_EQ(chunked->scenes[0]->degenerate_count(), 2u);
  const auto tracer = RankTracer(*chunked->router, chunked->Resident());
  ASSERT_NE(tracer, nullptr);
  const std::vector<Ray> rays = {testing::MakeRay(0.2, 0.2, 2, 0, 0, -1),  // facet 1
                                 testing::MakeRay(5.2, 0.2, 2, 0, 0, -1),  // facet 3
                                 testing::MakeRay(3, 0.5, 2, 0, 0, -1),    // degenerate 2
                                 testing::MakeRay(0, 0, 2, 0, 0, -1)};     // degenerate 0's vertex
  std::vector<Hit> hits(rays.size());
  ASSERT_TRUE(tracer->IntersectAll(rays, hits).ok());
  EXPECT_TRUE(hits[0].hit && hits[0].facet == 1u);
  EXPECT_NEAR(hits[0].t, 2.0, 1e-12);
  EXPECT_TRUE(hits[1].hit && hits[1].facet == 3u);
  EXPECT_NEAR(hits[1].t, 1.0, 1e-12);
  EXPECT_FALSE(hits[2].hit);
  EXPECT_TRUE(!hits[3].hit || hits[3].facet == 1u);  // the corner of facet 1 only
}

// A flat 8 x 8 grid of unit cells cut into 4 x 4 chunks: rays aimed at shared edges and at the
// vertex of four chunks, from either side, with the chunks on one rank or spread over two.
TEST(RankScene, SeamAndSharedVertexRaysAllHit) {
  for (const auto& at : {std::array<double, 3>{0, 0, 0}, testing::kUtm}) {
    const mesh::MeshData mesh = testing::GridMesh(8, 8, 1.0, at, [](int, int) { return 0.0; });
    const auto chunked = testing::BuildChunked(mesh, testing::GridRuns(mesh, 4, 4));
    std::vector<Ray> rays;
    const double seams[4][2] = {{2, 0.5}, {2, 2}, {4, 5}, {6, 6}};
    for (const auto& p : seams) {
      for (float tilt : {0.0f, 1e-3f, -1e-3f, 1e-7f, -1e-7f}) {
        for (int axis = 0; axis < 2; ++axis) {
          const float d[3] = {axis == 0 ? tilt : 0, axis == 1 ? tilt : 0, -1};
          rays.push_back(testing::MakeRay(at[0] + p[0] - 3.0 * d[0], at[1] + p[1] - 3.0 * d[1],
                                          at[2] + 3, d[0], d[1], d[2]));
        }
      }
    }
    const auto tracer = RankTracer(*chunked->router, chunked->Resident());
    ASSERT_NE(tracer, nullptr);
    std::vector<Hit> hits(rays.size());
    ASSERT_TRUE(tracer->IntersectAll(rays, hits).ok());
    std::vector<int> owner(16);
    for (int k = 0; k < 16; ++k) owner[k] = (k + k / 4) % 2;  // a checkerboard of two ranks
    const testing::RankSimulation sim = testing::SimulateRanks(*chunked, owner, 2, RankMode());
    std::vector<Hit> spread;
    ASSERT_TRUE(sim.Run(rays, &spread, nullptr, nullptr).ok());
    for (size_t i = 0; i < rays.size(); ++i) {
      EXPECT_TRUE(hits[i].hit) << "ray " << i << " at " << at[0];
      EXPECT_NEAR(hits[i].t, 3, 1e-9) << "ray " << i;
      EXPECT_TRUE(spread[i].hit) << "ray " << i << " over two ranks at " << at[0];
      EXPECT_NEAR(spread[i].t, 3, 1e-9) << "ray " << i;
    }
  }
}

TEST(RankScene, BadRaysAreRejectedByIndexAndTheConstructorAloneCannotTrace) {
  const ChunkedScene& chunked = Chunked({false, 16});
  const auto tracer = RankTracer(*chunked.router, chunked.Resident());
  ASSERT_NE(tracer, nullptr);
  std::vector<TraceItem> items(3);
  for (TraceItem& item : items) item.ray = testing::MakeRay(0, 0, 10, 0, 0, -1);
  items[2].ray.dir[2] = 0;
  std::vector<TraceResult> results(3);
  const absl::Status st = tracer->Intersect(items, results);
  EXPECT_EQ(st.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(st.message().find("ray 2"), absl::string_view::npos) << st;
  EXPECT_NE(tracer->rank_scene()->OccludedWindows(&items[2].ray, nullptr, 1, nullptr).code(),
            absl::StatusCode::kOk);
  const LocalTracer unbuilt(*chunked.router, chunked.Resident(), RankMode());
  items[2] = items[0];
  EXPECT_EQ(unbuilt.Intersect(items, results).code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_EQ(LocalTracer::Create(*chunked.router, {}, RankMode()).status().code(),
            absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace mortar::raycast
