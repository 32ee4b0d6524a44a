// A job's rounds without MPI or a tracer (server/engine/job_rounds.h): the mode MakeJobRounds
// picks, and the routed rounds' layout, merge and forwarding against a sink that records what each
// rank is sent. The scene is a row of unit chunks along x, chunk c owned by rank c % 2.
#include "server/engine/job_rounds.h"

#include <gtest/gtest.h>

#include <memory>
#include <vector>

#include "server/engine/facet_rounds.h"
#include "server/engine/forwarded_rays.h"
#include "server/engine/ray_answers.h"
#include "server/engine/routed_rounds.h"
#include "server/engine/whole_rounds.h"

namespace mortar::server {
namespace {

using raycast::TraceResult;

constexpr uint32_t kChunks = 4;

std::vector<raycast::Box> RowBoxes() {
  std::vector<raycast::Box> boxes;
  for (uint32_t c = 0; c < kChunks; ++c) boxes.push_back({double(c), 0, 0, c + 1.0, 1, 1});
  return boxes;
}

Ray AlongX(double x) {
  Ray r;
  r.origin[0] = x;
  r.origin[1] = r.origin[2] = 0.5;
  r.dir[0] = 1;
  return r;
}

// What a round sent each rank.
struct Sent {
  int rank;
  WorkHeader header;
  RoundWork work;
};

class RecordingSink final : public RoundSink {
 public:
  absl::Status Travel(int rank, const TravelHeader& header, RoundWork work) override {
    travelled.push_back({rank, header, std::move(work)});
    return absl::OkStatus();
  }
  struct Hop {
    int rank;
    TravelHeader header;
    RoundWork work;
  };
  std::vector<Hop> travelled;
  absl::Status TraceItems(int rank, const WorkHeader& header, RoundWork work) override {
    sent.push_back({rank, header, std::move(work)});
    return absl::OkStatus();
  }
  absl::Status TraceFacets(int, uint64_t, uint32_t, const FacetWork&,
                           std::vector<FacetWorkItem>) override {
    return absl::UnimplementedError("no facets here");
  }
  void TraceWhole(uint64_t, uint32_t, TraceKind, std::span<const Ray>, std::span<Hit>,
                  std::span<uint8_t>) override {
    ++whole;
  }
  std::vector<Sent> sent;
  int whole = 0;
};

class JobRoundsTest : public ::testing::Test {
 protected:
  RoundContext Context(int ranks, bool whole_rays) {
    return RoundContext{0, ranks, &router_, &owners_, whole_rays, &sizer_, &shelf_, &same_host_};
  }
  static std::shared_ptr<Job> Rays(TraceKind kind, std::vector<Ray> rays, uint32_t max_hits = 0) {
    return std::make_shared<Job>(7, kind, UnwrittenVector<Ray>(rays.begin(), rays.end()),
                                 JobOptions{max_hits});
  }

  const raycast::ChunkRouter router_{RowBoxes()};
  const std::vector<int> owners_{0, 1, 0, 1};
  const std::vector<uint8_t> same_host_{1, 0};  // rank 1 on another host
  RouteSizer sizer_;
  WorkShelf shelf_;
};

template <typename T>
bool Is(const std::unique_ptr<JobRounds>& rounds) {
  return dynamic_cast<const T*>(rounds.get()) != nullptr;
}

TEST_F(JobRoundsTest, TheModeFollowsTheRanksTheTracerTheKindAndTheRaySource) {
  const auto intersect = [] { return Rays(TraceKind::kIntersect, {AlongX(-1)}); };
  EXPECT_TRUE(Is<WholeRays>(MakeJobRounds(intersect(), Context(1, true))));
  EXPECT_FALSE(MakeJobRounds(intersect(), Context(1, true))->routed());
  EXPECT_TRUE(Is<OneRankRounds<NearestHits>>(MakeJobRounds(intersect(), Context(1, false))));
  EXPECT_TRUE(Is<ForwardedRays<NearestHits>>(MakeJobRounds(intersect(), Context(2, true))));
  EXPECT_TRUE(Is<RoutedRounds<CrossingLists>>(
      MakeJobRounds(Rays(TraceKind::kIntersectAll, {AlongX(-1)}, 2), Context(2, false))));
  // Every hit is gathered by items, even where the tracer takes whole rays.
  EXPECT_TRUE(Is<OneRankRounds<CrossingLists>>(
      MakeJobRounds(Rays(TraceKind::kIntersectAll, {AlongX(-1)}, 2), Context(1, true))));
  EXPECT_TRUE(Is<ForwardedRays<OcclusionFlags>>(
      MakeJobRounds(Rays(TraceKind::kOccluded, {AlongX(-1)}), Context(2, false))));
  const Job::RayMaker make = [](size_t first, size_t n, Ray* out) {
    for (size_t k = 0; k < n; ++k) out[k] = AlongX(double(first + k));
  };
  const auto facets = [&] {
    return std::make_shared<Job>(8, 2, make, std::make_shared<FacetWork>());
  };
  EXPECT_TRUE(Is<OwnerFacetRounds>(MakeJobRounds(facets(), Context(2, false))));
  // At one rank rank 0 makes the rays itself.
  EXPECT_TRUE(Is<WholeRays>(MakeJobRounds(facets(), Context(1, true))));
}

TEST_F(JobRoundsTest, RoutedRoundsSendEachOwnerItsRunAndForwardWhatMayStillFindANearerHit) {
  // IntersectAll with one hit a ray. Crosses chunks 0-3; a ray that starts past the row crosses
  // none and is a finished miss.
  std::unique_ptr<JobRounds> rounds =
      MakeJobRounds(Rays(TraceKind::kIntersectAll, {AlongX(-1), AlongX(9)}, 1), Context(2, false));
  rounds->Prepare();
  EXPECT_EQ(rounds->stats().chunk_candidates, kChunks);
  EXPECT_EQ(rounds->rays_going_on(), 1u);
  RecordingSink sink;
  ++rounds->stats().rounds;
  ASSERT_TRUE(rounds->SendRound(sink).ok());
  ASSERT_EQ(sink.sent.size(), 1u);
  EXPECT_EQ(sink.sent[0].rank, 0);
  EXPECT_EQ(rounds->outstanding, 1);
  const RoundWork& first = sink.sent[0].work;
  ASSERT_EQ(first.items.size(), 1u);
  ASSERT_EQ(first.hints.size(), 1u);
  // Chunk 0, and chunk 1 where the ray goes next (rank 1's).
  EXPECT_EQ(first.hints[0].count, 2u);
  EXPECT_EQ(first.entries[1].chunk, 1u);

  // Rank 0 found nothing: the ray goes on to chunk 1's owner with its cursor there.
  TraceResult r;
  r.ray_index = 0;
  r.cursor = 1;
  r.visits = 1;
  --rounds->outstanding;
  rounds->Merge(RoundAnswer{absl::OkStatus(), {&r, 1}});
  EXPECT_EQ(rounds->rays_going_on(), 1u);
  ++rounds->stats().rounds;
  ASSERT_TRUE(rounds->SendRound(sink).ok());
  ASSERT_EQ(sink.sent.size(), 2u);
  EXPECT_EQ(sink.sent[1].rank, 1);
  EXPECT_EQ(sink.sent[1].work.items[0].cursor, 1u);
  EXPECT_EQ(sink.sent[1].header.round, 2u);

  // Rank 1 crosses a surface in chunk 1: the ray keeps one, so nothing past it counts.
  r.cursor = raycast::kRouteDone;
  r.found = 1;
  raycast::Crossing crossing;
  crossing.hit.hit = true;
  crossing.hit.t = 1.7;
  crossing.hit.facet = 42;
  --rounds->outstanding;
  rounds->Merge(RoundAnswer{absl::OkStatus(), {&r, 1}, {&crossing, 1}});
  EXPECT_EQ(rounds->rays_going_on(), 0u);
  const JobResult result = rounds->TakeResult();
  ASSERT_EQ(result.crossing_count.size(), 2u);
  EXPECT_EQ(result.crossing_count[0], 1u);
  EXPECT_EQ(result.crossings[0].hit.facet, 42u);
  EXPECT_EQ(result.crossing_count[1], 0u);
  EXPECT_EQ(result.stats.chunk_visits, 2u);
  EXPECT_EQ(result.stats.ranks_used, 2u);
}

TEST_F(JobRoundsTest, ForwardedRaysSendEachRayToItsFirstOwnerAndTakeTheOwnersAnswers) {
  // Ray 0 starts in chunk 0 (rank 0's), ray 1 in chunk 1 (rank 1's); ray 2 crosses no chunk.
  std::unique_ptr<JobRounds> rounds = MakeJobRounds(
      Rays(TraceKind::kIntersect, {AlongX(-1), AlongX(1.5), AlongX(9)}), Context(2, false));
  rounds->Prepare();
  EXPECT_EQ(rounds->stats().chunk_candidates, 4u + 3u);
  RecordingSink sink;
  ++rounds->stats().rounds;
  ASSERT_TRUE(rounds->SendRound(sink).ok());
  ASSERT_EQ(sink.travelled.size(), 2u);
  EXPECT_EQ(sink.travelled[0].rank, 0);
  EXPECT_EQ(sink.travelled[1].rank, 1);
  ASSERT_EQ(sink.travelled[1].work.items.size(), 1u);
  EXPECT_EQ(sink.travelled[1].work.items[0].ray_index, 1u);
  EXPECT_EQ(sink.travelled[1].work.items[0].cursor, 0u);
  EXPECT_TRUE(sink.travelled[1].work.hints.empty()) << "another host's: it routes the rays again";
  // Rank 0's own (this host): ray 0's run, chunk 0 and chunk 1 where it goes next.
  ASSERT_EQ(sink.travelled[0].work.hints.size(), 1u);
  EXPECT_EQ(sink.travelled[0].work.hints[0].count, 2u);
  EXPECT_EQ(sink.travelled[0].work.entries[1].chunk, 1u);
  EXPECT_EQ(sink.travelled[1].header.job, 7u);
  EXPECT_EQ(rounds->outstanding, 2) << "a ray each";
  EXPECT_TRUE(sink.sent.empty());

  // Ray 1's owner answers first; ray 0 went through both ranks, three owner runs.
  TraceResult r;
  r.ray_index = 1;
  r.cursor = raycast::kRouteDone;
  r.visits = 2;
  r.found = 1;
  r.hit.hit = true;
  r.hit.t = 0.5;
  r.hit.facet = 9;
  rounds->Arrive(Arrival{absl::OkStatus(), {&r, 1}, 1, 1, 0b10});
  EXPECT_EQ(rounds->outstanding, 1);
  r.ray_index = 0;
  r.visits = 3;
  r.hit.t = 2.25;
  r.hit.facet = 11;
  rounds->Arrive(Arrival{absl::OkStatus(), {&r, 1}, 1, 3, 0b11});
  EXPECT_EQ(rounds->outstanding, 0);
  const JobResult result = rounds->TakeResult();
  ASSERT_EQ(result.hits.size(), 3u);
  EXPECT_EQ(result.hits[0].facet, 11u);
  EXPECT_EQ(result.hits[0].t, 2.25);
  EXPECT_EQ(result.hits[1].facet, 9u);
  EXPECT_FALSE(result.hits[2].hit);
  EXPECT_EQ(result.stats.chunk_visits, 5u);
  EXPECT_EQ(result.stats.rounds, 3u);
  EXPECT_EQ(result.stats.ranks_used, 2u);
}

TEST_F(JobRoundsTest, AnOwnersErrorOrAnAnswerForARayNotSentFailsAForwardedJob) {
  std::unique_ptr<JobRounds> rounds =
      MakeJobRounds(Rays(TraceKind::kOccluded, {AlongX(-1)}), Context(2, false));
  rounds->Prepare();
  RecordingSink sink;
  ASSERT_TRUE(rounds->SendRound(sink).ok());
  TraceResult r;
  r.ray_index = 5;
  rounds->Arrive(Arrival{absl::OkStatus(), {&r, 1}, 1, 1, 1});
  EXPECT_EQ(rounds->failure().code(), absl::StatusCode::kInternal);
  EXPECT_NE(rounds->failure().message().find("not sent"), std::string::npos);
  std::unique_ptr<JobRounds> other =
      MakeJobRounds(Rays(TraceKind::kOccluded, {AlongX(-1)}), Context(2, false));
  other->Prepare();
  ASSERT_TRUE(other->SendRound(sink).ok());
  other->Arrive(Arrival{absl::InternalError("rank 1: it broke"), {}, 1, 0, 0});
  EXPECT_EQ(other->outstanding, 0);
  EXPECT_EQ(other->failure().message(), "rank 1: it broke");
}

TEST_F(JobRoundsTest, AnAnswerForARayThatWasNotSentFailsTheJob) {
  std::unique_ptr<JobRounds> rounds =
      MakeJobRounds(Rays(TraceKind::kIntersectAll, {AlongX(-1)}, 1), Context(2, false));
  rounds->Prepare();
  TraceResult r;
  r.ray_index = 5;
  rounds->Merge(RoundAnswer{absl::OkStatus(), {&r, 1}});
  EXPECT_EQ(rounds->failure().code(), absl::StatusCode::kInternal);
  EXPECT_NE(rounds->failure().message().find("not sent"), std::string::npos);
  // A cursor past the ray's route is as bad.
  std::unique_ptr<JobRounds> other =
      MakeJobRounds(Rays(TraceKind::kIntersectAll, {AlongX(-1)}, 1), Context(2, false));
  other->Prepare();
  r.ray_index = 0;
  r.cursor = kChunks;
  other->Merge(RoundAnswer{absl::OkStatus(), {&r, 1}});
  EXPECT_EQ(other->failure().code(), absl::StatusCode::kInternal);
}

TEST_F(JobRoundsTest, AJobPastItsDeadlineIsGivenUpAndNeverPrepared) {
  std::shared_ptr<Job> job = Rays(TraceKind::kIntersect, {AlongX(-1)});
  job->SetDeadline(std::chrono::steady_clock::now(), "the test's deadline");
  std::unique_ptr<JobRounds> rounds = MakeJobRounds(job, Context(2, false));
  rounds->Prepare();
  EXPECT_EQ(rounds->rays_going_on(), 0u) << "nothing laid out";
  EXPECT_EQ(rounds->FinalStatus().code(), absl::StatusCode::kDeadlineExceeded);
  EXPECT_EQ(rounds->FinalStatus().message(), "the test's deadline");
}

TEST_F(JobRoundsTest, TheWorkingArraysGoBackToTheShelfWhenTheJobIsDone) {
  std::unique_ptr<JobRounds> rounds =
      MakeJobRounds(Rays(TraceKind::kIntersectAll, {AlongX(-1), AlongX(-2)}, 1), Context(2, false));
  rounds->Prepare();
  EXPECT_EQ(shelf_.kept_bytes(), 0u);
  rounds->TakeResult();
  EXPECT_GT(shelf_.kept_bytes(), 0u) << "routes and the unsent round are kept for the next job";
}

}  // namespace
}  // namespace mortar::server
