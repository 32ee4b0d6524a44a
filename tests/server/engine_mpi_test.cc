// The serving engine under mpiexec at np 1-3 with a fake tracer, so that its own logic is tested
// apart from Embree: routing on rank 0, rounds and forwarding between the owners of the chunks a
// ray crosses, the merge of the nearest hit, occlusion, an abandoned job, and a rank's error.
//
// The scene is a row of unit chunks along x; chunk c may hold a "wall", the plane x = c + 0.5,
// as facet 100 + c. Rays run along ±x at y = z = 0.5, so the nearest wall is known exactly.
#include <gtest/gtest.h>
#include <mpi.h>
#include <tbb/global_control.h>
#include <tbb/task_arena.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <functional>
#include <memory>
#include <optional>
#include <random>
#include <set>
#include <thread>
#include <vector>

#include "absl/strings/str_cat.h"
#include "common/mpi_util.h"
#include "raycast/chunk_router.h"
#include "raycast/trace_item.h"
#include "server/engine/engine.h"
#include "server/engine/job.h"

namespace mortar::server {
namespace {

using raycast::RouteEntry;
using raycast::RouteHint;
using raycast::TraceItem;
using raycast::TraceResult;

constexpr uint32_t kChunks = 8;
constexpr auto kWait = std::chrono::seconds(60);

std::vector<raycast::Box> RowBoxes() {
  std::vector<raycast::Box> boxes;
  for (uint32_t c = 0; c < kChunks; ++c) boxes.push_back({double(c), 0, 0, c + 1.0, 1, 1});
  return boxes;
}

double WallX(uint32_t chunk) { return chunk + 0.5; }
uint64_t WallFacet(uint32_t chunk) { return 100 + chunk; }

// What LocalTracer does, over walls instead of Embree scenes: the run of this rank's chunks on
// each item's route (its hint, or routed here), the nearest wall by IsNearer, and where the ray
// goes next.
class WallTracer final : public raycast::ItemTracer {
 public:
  WallTracer(const raycast::ChunkRouter& router, std::vector<int> owners, int rank,
             std::set<uint32_t> walls)
      : router_(router), owners_(std::move(owners)), rank_(rank), walls_(std::move(walls)) {}

  std::optional<uint32_t> fail_in_chunk;    // a trace that reaches it fails
  std::chrono::milliseconds delay{0};       // each call sleeps first
  bool answer_for_a_stranger = false;       // results name a ray that was never sent
  mutable std::atomic<int> calls{0};
  mutable std::atomic<int> hinted_calls{0};
  mutable std::atomic<int> tracing{0};       // items of the calls under way now
  mutable std::atomic<int> most_tracing{0};  // and the most at once
  mutable std::atomic<uint64_t> items_traced{0};

  absl::Status Intersect(std::span<const TraceItem> items, std::span<const RouteHint> hints,
                         std::span<const RouteEntry> entries,
                         std::span<TraceResult> results) const override {
    return Trace(items, hints, entries, results, false);
  }
  absl::Status Occluded(std::span<const TraceItem> items, std::span<const RouteHint> hints,
                        std::span<const RouteEntry> entries,
                        std::span<TraceResult> results) const override {
    return Trace(items, hints, entries, results, true);
  }

 private:
  absl::Status Trace(std::span<const TraceItem> items, std::span<const RouteHint> hints,
                     std::span<const RouteEntry> entries, std::span<TraceResult> results,
                     bool occluded) const {
    ++calls;
    if (!hints.empty()) ++hinted_calls;
    items_traced += items.size();
    const int n = static_cast<int>(items.size());
    const int now = tracing += n;
    for (int most = most_tracing.load();
         now > most && !most_tracing.compare_exchange_weak(most, now);) {
    }
    std::this_thread::sleep_for(delay);
    struct Done {
      std::atomic<int>& tracing;
      int n;
      ~Done() { tracing -= n; }
    } done{tracing, n};
    std::vector<RouteEntry> route;
    for (size_t i = 0; i < items.size(); ++i) {
      const TraceItem& item = items[i];
      std::span<const RouteEntry> path;
      size_t base = 0;
      if (hints.empty()) {
        router_.Route(item.ray, route);
        path = std::span<const RouteEntry>(route).subspan(std::min<size_t>(item.cursor,
                                                                            route.size()));
      } else {
        path = entries.subspan(hints[i].first, hints[i].count);
      }
      base = item.cursor;
      TraceResult& r = results[i];
      r = TraceResult{};
      r.ray_index = answer_for_a_stranger ? 1u << 30 : item.ray_index;
      double t_best = occluded ? double(item.ray.tfar) : item.t_best;
      uint64_t facet_best = occluded ? kNoFacet : item.facet_best;
      for (size_t k = 0; k < path.size(); ++k) {
        const RouteEntry& e = path[k];
        if (!raycast::MayHoldNearer(e, t_best)) break;
        if (owners_[e.chunk] != rank_) {
          r.cursor = static_cast<uint32_t>(base + k);
          break;
        }
        if (fail_in_chunk == e.chunk) {
          return absl::InternalError(absl::StrCat("fake failure in chunk ", e.chunk));
        }
        ++r.visits;
        if (!walls_.count(e.chunk)) continue;
        const double t = (WallX(e.chunk) - item.ray.origin[0]) / item.ray.dir[0];
        if (t < item.ray.tnear || t < e.t_enter || t > e.t_exit || t > t_best) continue;
        if (occluded) {
          r.found = 1;
          break;
        }
        if (!IsNearer(t, WallFacet(e.chunk), t_best, facet_best)) continue;
        r.found = 1;
        r.hit.hit = true;
        r.hit.t = t;
        r.hit.facet = WallFacet(e.chunk);
        t_best = t;
        facet_best = r.hit.facet;
      }
    }
    return absl::OkStatus();
  }

  const raycast::ChunkRouter& router_;
  const std::vector<int> owners_;
  const int rank_;
  const std::set<uint32_t> walls_;
};

Ray AlongX(double x, float dir, float tfar = kInfinityF) {
  Ray r;
  r.origin[0] = x;
  r.origin[1] = r.origin[2] = 0.5;
  r.dir[0] = dir;
  r.tfar = tfar;
  return r;
}

// The nearest wall of `walls` on the ray, or a miss.
Hit Expected(const Ray& ray, const std::set<uint32_t>& walls) {
  Hit best;
  for (uint32_t c : walls) {
    const double t = (WallX(c) - ray.origin[0]) / ray.dir[0];
    if (t < ray.tnear || t > ray.tfar) continue;
    if (!IsNearer(t, WallFacet(c), best.t, best.facet)) continue;
    best.hit = true;
    best.t = t;
    best.facet = WallFacet(c);
  }
  return best;
}

// Chunk c on rank c % ranks: a ray along the row changes owner at every chunk.
std::vector<int> Alternating(int ranks) {
  std::vector<int> owners(kChunks);
  for (uint32_t c = 0; c < kChunks; ++c) owners[c] = static_cast<int>(c % ranks);
  return owners;
}

// Every rank runs an engine over `owners` with a WallTracer; on rank 0, `drive` submits jobs
// from a thread of its own, as the gRPC threads do, and then the engine is finished. `tune`
// adjusts this rank's tracer before, `inspect` looks at it after.
void RunEngine(const std::vector<int>& owners, const std::set<uint32_t>& walls,
               const std::function<void(Engine&)>& drive,
               const std::function<void(WallTracer&, int rank)>& tune = {},
               const std::function<void(const WallTracer&, int rank)>& inspect = {},
               uint64_t routing_window = 0, int arena_workers = 1) {
  MPI_Comm comm = DupWorldReturningErrors();
  const int rank = CommRank(comm);
  const raycast::ChunkRouter router(RowBoxes());
  WallTracer tracer(router, owners, rank, walls);
  if (tune) tune(tracer, rank);
  // The engine thread never joins the arena: its enqueued tasks run on its workers.
  tbb::task_arena arena(arena_workers + 1, 1);
  {
    Engine engine(comm, router, tracer, owners, arena, routing_window);
    std::thread driver;
    if (rank == 0) {
      driver = std::thread([&] {
        drive(engine);
        engine.Finish();
      });
    }
    const absl::Status run = engine.Run();
    EXPECT_TRUE(run.ok()) << run;
    if (driver.joinable()) driver.join();
  }
  if (inspect) inspect(tracer, rank);
  MPI_Comm_free(&comm);
}

std::shared_ptr<Job> Traced(Engine& engine, uint64_t id, TraceKind kind, std::vector<Ray> rays) {
  auto job = std::make_shared<Job>(id, kind, UnwrittenVector<Ray>(rays.begin(), rays.end()));
  engine.Submit(job);
  EXPECT_TRUE(job->WaitUntil(std::chrono::steady_clock::now() + kWait)) << "job " << id;
  return job;
}

int Ranks() {
  int ranks = 1;
  MPI_Comm_size(MPI_COMM_WORLD, &ranks);
  return ranks;
}

TEST(EngineMpi, ARayAlongTheRowVisitsEachOwnerInTurnUntilTheNearestWall) {
  const int ranks = Ranks();
  const std::set<uint32_t> walls = {6, 7};
  RunEngine(Alternating(ranks), walls, [&](Engine& engine) {
    const auto job = Traced(engine, 1, TraceKind::kIntersect, {AlongX(-1, 1)});
    ASSERT_TRUE(job->status().ok()) << job->status();
    const Hit& h = job->result().hits[0];
    EXPECT_TRUE(h.hit);
    EXPECT_EQ(h.t, 7.5);
    EXPECT_EQ(h.facet, WallFacet(6));
    // Chunks 0-6 are traced; chunk 7 starts past the wall. Each owner change is a round.
    EXPECT_EQ(job->result().stats.chunk_visits, 7u);
    EXPECT_EQ(job->result().stats.rounds, ranks == 1 ? 1u : 7u);
    EXPECT_EQ(job->result().stats.ranks_used, static_cast<uint32_t>(ranks));
    // One rank is not routed on rank 0 at all: its tracer follows every route to the end.
    EXPECT_EQ(job->result().stats.chunk_candidates, ranks == 1 ? 0u : kChunks);
  });
}

TEST(EngineMpi, ManyRaysEachGetTheirNearestHitWhateverTheOwnersAndRounds) {
  const int ranks = Ranks();
  const std::set<uint32_t> walls = {1, 2, 5};
  for (const std::vector<int>& owners :
       {Alternating(ranks), std::vector<int>(kChunks, ranks - 1),
        std::vector<int>{0, 0, 0, ranks - 1, ranks - 1, 0, ranks > 2 ? 2 : 0, 0}}) {
    std::mt19937 rng(7);
    std::uniform_real_distribution<double> x(-1, kChunks + 1);
    std::uniform_real_distribution<float> len(0.5f, 12);
    std::vector<Ray> rays;
    for (int i = 0; i < 3000; ++i) {
      rays.push_back(AlongX(x(rng), i % 2 ? 1.0f : -1.0f, i % 3 ? kInfinityF : len(rng)));
    }
    rays.push_back(AlongX(WallX(2), 1));  // starts on a wall: hits it at t = 0
    rays.push_back(AlongX(-5, -1));       // crosses no chunk
    RunEngine(owners, walls, [&](Engine& engine) {
      const auto job = Traced(engine, 2, TraceKind::kIntersect, rays);
      ASSERT_TRUE(job->status().ok()) << job->status();
      ASSERT_EQ(job->result().hits.size(), rays.size());
      for (size_t i = 0; i < rays.size(); ++i) {
        const Hit want = Expected(rays[i], walls);
        EXPECT_EQ(job->result().hits[i].hit, want.hit) << "ray " << i;
        EXPECT_EQ(job->result().hits[i].t, want.t) << "ray " << i;
        EXPECT_EQ(job->result().hits[i].facet, want.facet) << "ray " << i;
      }
      EXPECT_EQ(job->result().hits[rays.size() - 2].t, 0);
      EXPECT_FALSE(job->result().hits.back().hit);
    });
  }
}

TEST(EngineMpi, OccludedIsAnyWallWithinTfar) {
  const int ranks = Ranks();
  const std::set<uint32_t> walls = {3};
  RunEngine(Alternating(ranks), walls, [&](Engine& engine) {
    const std::vector<Ray> rays = {AlongX(-1, 1), AlongX(-1, 1, 4.4f), AlongX(9, -1),
                                   AlongX(4, 1), AlongX(3.4, 1, 0.2f)};
    const auto job = Traced(engine, 3, TraceKind::kOccluded, rays);
    ASSERT_TRUE(job->status().ok()) << job->status();
    EXPECT_EQ(job->result().occluded, (std::vector<uint8_t>{1, 0, 1, 0, 1}));
  });
}

// Rays go from owner to owner: each owner routes a ray it is given once and hands the tracer its
// run of the route (so every trace carries routes: at one rank the tracer routes each ray
// itself), and rank 0 passes the ray on from each of its chunks.
TEST(EngineMpi, WithSeveralRanksRaysGoFromOwnerToOwnerEachRoutingThemOnce) {
  const int ranks = Ranks();
  RunEngine(
      Alternating(ranks), {7},
      [&](Engine& engine) {
        const RankCounts before = engine.counters().Own();
        const auto job = Traced(engine, 4, TraceKind::kIntersect, {AlongX(-1, 1)});
        ASSERT_TRUE(job->status().ok()) << job->status();
        EXPECT_EQ(job->result().hits[0].facet, WallFacet(7));
        EXPECT_EQ(job->result().stats.rounds, ranks == 1 ? 1u : kChunks) << "an owner run a chunk";
        const RankCounts after = engine.counters().Own();
        EXPECT_EQ(after.rays_accepted - before.rays_accepted, 1u);
        // Chunk 0 is rank 0's: the first hop stays here, and rank 0 passes the ray on from each of
        // its chunks before the wall's.
        uint64_t passed_on = 0;
        for (uint32_t c = 0; c < 7 && ranks > 1; ++c) passed_on += c % ranks == 0;
        EXPECT_EQ(after.rays_forwarded - before.rays_forwarded, passed_on);
      },
      {},
      [&](const WallTracer& tracer, int rank) {
        EXPECT_GT(tracer.calls.load(), 0) << "rank " << rank;
        EXPECT_EQ(tracer.hinted_calls.load(), ranks == 1 ? 0 : tracer.calls.load())
            << "rank " << rank;
      });
}

TEST(EngineMpi, AnAbandonedJobFinishesCancelledOnceItsAnswersAreBack) {
  const int ranks = Ranks();
  RunEngine(
      Alternating(ranks), {7},
      [&](Engine& engine) {
        auto job =
            std::make_shared<Job>(5, TraceKind::kIntersect, UnwrittenVector<Ray>{AlongX(-1, 1)});
        engine.Submit(job);
        job->Abandon();
        ASSERT_TRUE(job->WaitUntil(std::chrono::steady_clock::now() + kWait));
        EXPECT_EQ(job->status().code(), absl::StatusCode::kCancelled) << job->status();
        // The engine serves on.
        const auto next = Traced(engine, 6, TraceKind::kIntersect, {AlongX(-1, 1)});
        EXPECT_TRUE(next->status().ok()) << next->status();
        EXPECT_EQ(next->result().hits[0].facet, WallFacet(7));
      },
      [](WallTracer& tracer, int) { tracer.delay = std::chrono::milliseconds(50); });
}

TEST(EngineMpi, ARanksErrorFailsTheJobWithItsMessageAndTheEngineServesOn) {
  const int ranks = Ranks();
  const int failing = static_cast<int>(5 % ranks);
  RunEngine(
      Alternating(ranks), {7},
      [&](Engine& engine) {
        const auto job = Traced(engine, 7, TraceKind::kIntersect, {AlongX(-1, 1)});
        EXPECT_EQ(job->status().code(), absl::StatusCode::kInternal) << job->status();
        EXPECT_NE(job->status().message().find("fake failure in chunk 5"), std::string::npos)
            << job->status();
        if (failing != 0) {
          EXPECT_NE(job->status().message().find(absl::StrCat("rank ", failing, ": ")),
                    std::string::npos)
              << job->status();
        }
        // Rays that never reach chunk 5 are still answered.
        const auto next = Traced(engine, 8, TraceKind::kIntersect, {AlongX(9, -1)});
        EXPECT_TRUE(next->status().ok()) << next->status();
        EXPECT_EQ(next->result().hits[0].facet, WallFacet(7));
      },
      [&](WallTracer& tracer, int rank) {
        if (rank == failing) tracer.fail_in_chunk = 5;
      });
}

TEST(EngineMpi, AnAnswerForARayThatWasNotSentIsAnInternalError) {
  const int ranks = Ranks();
  RunEngine(
      Alternating(ranks), {7},
      [&](Engine& engine) {
        const auto job = Traced(engine, 9, TraceKind::kIntersect, {AlongX(-1, 1)});
        EXPECT_EQ(job->status().code(), absl::StatusCode::kInternal) << job->status();
        EXPECT_NE(job->status().message().find("a rank answered for a ray it was not sent"),
                  std::string::npos)
            << job->status();
      },
      [&](WallTracer& tracer, int rank) { tracer.answer_for_a_stranger = rank == ranks - 1; });
}

// A job whose deadline has passed before the engine routes it (a call with a 2 ms deadline that
// queued behind other work) is answered DEADLINE_EXCEEDED and never routed or traced.
TEST(EngineMpi, AJobPastItsDeadlineBeforeItsFirstRoundIsNeverTraced) {
  RunEngine(
      Alternating(Ranks()), {7},
      [&](Engine& engine) {
        auto late = std::make_shared<Job>(40, TraceKind::kIntersect,
                                          UnwrittenVector<Ray>{AlongX(-1, 1), AlongX(9, -1)});
        late->SetDeadline(std::chrono::steady_clock::now(), "the test's deadline passed");
        engine.Submit(late);
        ASSERT_TRUE(late->WaitUntil(std::chrono::steady_clock::now() + kWait));
        EXPECT_EQ(late->status().code(), absl::StatusCode::kDeadlineExceeded) << late->status();
        EXPECT_EQ(late->status().message(), "the test's deadline passed");
        EXPECT_EQ(late->result().stats.rounds, 0u);
        const auto next = Traced(engine, 41, TraceKind::kOccluded, {AlongX(9, -1)});
        EXPECT_TRUE(next->status().ok()) << next->status();
        EXPECT_EQ(next->result().occluded[0], 1);
      },
      {},
      [](const WallTracer& tracer, int rank) {
        if (rank == 0) {
          EXPECT_EQ(tracer.items_traced.load(), Ranks() == 1 ? 1u : 0u) << "only job 41's ray";
        }
      });
}

// The routing window: rank 0 has at most `window` rays in flight at once, so jobs past it wait
// in order, every one is still answered exactly, and no rank has more than
// `most_items_at_once` rays in its trace calls at once.
void ExpectWindowedJobsAnswered(uint64_t window, const std::vector<int>& sizes,
                                int most_items_at_once) {
  const int ranks = Ranks();
  const std::set<uint32_t> walls = {2, 5};
  std::vector<std::vector<Ray>> batches;
  for (size_t j = 0; j < sizes.size(); ++j) {
    std::vector<Ray> rays;
    for (int i = 0; i < sizes[j]; ++i) {
      rays.push_back(AlongX(-1 + 0.7 * (i + double(j)), j % 2 ? 1.0f : -1.0f));
    }
    batches.push_back(rays);
  }
  // TBB gives the process cores - 1 workers: allow 3 for the arena, as on a bigger machine.
  const tbb::global_control workers(tbb::global_control::max_allowed_parallelism, 4);
  RunEngine(
      Alternating(ranks), walls,
      [&](Engine& engine) {
        std::vector<std::shared_ptr<Job>> jobs;
        for (size_t j = 0; j < batches.size(); ++j) {
          jobs.push_back(
              std::make_shared<Job>(20 + j, TraceKind::kIntersect,
                                    UnwrittenVector<Ray>(batches[j].begin(), batches[j].end())));
          engine.Submit(jobs.back());
        }
        for (size_t j = 0; j < jobs.size(); ++j) {
          ASSERT_TRUE(jobs[j]->WaitUntil(std::chrono::steady_clock::now() + kWait)) << j;
          ASSERT_TRUE(jobs[j]->status().ok()) << j << ": " << jobs[j]->status();
          for (size_t i = 0; i < batches[j].size(); ++i) {
            const Hit want = Expected(batches[j][i], walls);
            EXPECT_EQ(jobs[j]->result().hits[i].hit, want.hit) << "job " << j << " ray " << i;
            EXPECT_EQ(jobs[j]->result().hits[i].t, want.t) << "job " << j << " ray " << i;
            EXPECT_EQ(jobs[j]->result().hits[i].facet, want.facet) << "job " << j << " ray " << i;
          }
        }
      },
      [](WallTracer& tracer, int) { tracer.delay = std::chrono::milliseconds(5); },
      [&](const WallTracer& tracer, int rank) {
        EXPECT_LE(tracer.most_tracing.load(), most_items_at_once) << "rank " << rank;
      },
      window, /*arena_workers=*/3);
}

TEST(EngineMpi, JobsPastTheRoutingWindowWaitTheirTurnAndAreAllAnswered) {
  // A window of 4 rays: without it, a rank's 3 workers trace three jobs, 9 rays, at once.
  ExpectWindowedJobsAnswered(4, std::vector<int>(12, 3), 4);
}

TEST(EngineMpi, AJobLargerThanTheRoutingWindowRunsAlone) {
  ExpectWindowedJobsAnswered(4, {3, 9, 3, 2}, 9);
}

// A job still waiting for the window is not traced at all when its deadline passes (it finishes
// DEADLINE_EXCEEDED with its reason) or when it is abandoned; the engine serves on and stops.
TEST(EngineMpi, AWaitingJobPastItsDeadlineOrAbandonedIsDroppedUntraced) {
  const int ranks = Ranks();
  RunEngine(
      Alternating(ranks), {7},
      [&](Engine& engine) {
        const auto now = std::chrono::steady_clock::now();
        auto first = std::make_shared<Job>(30, TraceKind::kIntersect,
                                           UnwrittenVector<Ray>{AlongX(-1, 1), AlongX(9, -1)});
        auto late =
            std::make_shared<Job>(31, TraceKind::kIntersect, UnwrittenVector<Ray>{AlongX(-1, 1)});
        late->SetDeadline(now + std::chrono::milliseconds(50), "the test's deadline passed");
        auto gone =
            std::make_shared<Job>(32, TraceKind::kOccluded, UnwrittenVector<Ray>{AlongX(-1, 1)});
        engine.Submit(first);
        engine.Submit(late);
        engine.Submit(gone);
        gone->Abandon();
        ASSERT_TRUE(late->WaitUntil(std::chrono::steady_clock::now() + kWait));
        EXPECT_EQ(late->status().code(), absl::StatusCode::kDeadlineExceeded) << late->status();
        EXPECT_EQ(late->status().message(), "the test's deadline passed");
        EXPECT_FALSE(first->finished()) << "the deadline came while the first job was traced";
        ASSERT_TRUE(gone->WaitUntil(std::chrono::steady_clock::now() + kWait));
        EXPECT_EQ(gone->status().code(), absl::StatusCode::kCancelled) << gone->status();
        ASSERT_TRUE(first->WaitUntil(std::chrono::steady_clock::now() + kWait));
        ASSERT_TRUE(first->status().ok()) << first->status();
        EXPECT_EQ(first->result().hits[0].facet, WallFacet(7));
        EXPECT_EQ(late->result().stats.rounds, 0u);
        EXPECT_EQ(gone->result().stats.rounds, 0u);
        const auto next = Traced(engine, 33, TraceKind::kIntersect, {AlongX(9, -1)});
        EXPECT_TRUE(next->status().ok()) << next->status();
      },
      // Each trace call takes 150 ms: the first job (several calls at np > 1) holds the window
      // well past the late job's 50 ms.
      [](WallTracer& tracer, int) { tracer.delay = std::chrono::milliseconds(150); },
      [](const WallTracer& tracer, int rank) {
        // Only the first job's two rays and the last job's one were ever traced.
        if (rank == 0 && Ranks() == 1) {
          EXPECT_EQ(tracer.items_traced.load(), 3u);
        }
      },
      /*routing_window=*/2);
}

// A rank that falls silent (its host's network gone; here, its engine kept from its loop) is lost
// after the peer timeout: the jobs waiting on it finish UNAVAILABLE naming it and its host, and
// every rank's loop ends with that error, for the daemon to end the job.
TEST(EngineMpi, ARankThatFallsSilentIsLostAndItsJobsFailUnavailable) {
  const int ranks = Ranks();
  if (ranks < 2) GTEST_SKIP() << "needs a second rank to fall silent";
  MPI_Comm comm = DupWorldReturningErrors();
  const int rank = CommRank(comm);
  const int silent = ranks - 1;
  const std::vector<int> owners = Alternating(ranks);
  const raycast::ChunkRouter router(RowBoxes());
  WallTracer tracer(router, owners, rank, {static_cast<uint32_t>(RowBoxes().size() - 1)});
  tbb::task_arena arena(2, 1);
  const PeerTimes times{std::chrono::milliseconds(50), std::chrono::milliseconds(600)};
  {
    Engine engine(comm, router, tracer, owners, arena, 0, times);
    std::shared_ptr<Job> job;
    if (rank == 0) {
      job = std::make_shared<Job>(1, TraceKind::kIntersect, UnwrittenVector<Ray>{AlongX(-1, 1)});
      engine.Submit(job);
    }
    if (rank == silent) std::this_thread::sleep_for(std::chrono::milliseconds(1500));
    const auto start = std::chrono::steady_clock::now();
    const absl::Status run = engine.Run();
    const double took =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    EXPECT_EQ(run.code(), absl::StatusCode::kUnavailable) << run;
    const std::string said(run.message());
    EXPECT_NE(said.find("lost host"), std::string::npos) << said;
    if (rank != silent) {
      EXPECT_NE(said.find(absl::StrCat("(rank ", silent, "): nothing heard from it")),
                std::string::npos)
          << said;
      EXPECT_LT(took, 1.4) << "lost after the timeout, not before the rank came back";
    }
    if (rank == 0) {
      ASSERT_TRUE(job->finished());
      EXPECT_EQ(job->status().code(), absl::StatusCode::kUnavailable) << job->status();
      EXPECT_NE(job->status().message().find(absl::StrCat("(rank ", silent, ")")),
                std::string::npos)
          << job->status();
    }
  }
  MPI_Comm_free(&comm);
}

}  // namespace
}  // namespace mortar::server
