// A client given several gateways (ClientOptions::targets) against in-process fakes: the pick
// (fewest rays in flight, ties in turn), the same answers as through one gateway for every call,
// messages spread over the gateways, and failover: a gateway down from the start, a stream that
// ends UNAVAILABLE half way, a camera frame and facet streams cut short, every gateway down.
#include <gtest/gtest.h>

#include <chrono>
#include <cstring>
#include <thread>

#include "client/client.h"
#include "client/gateway_set.h"
#include "gmock/gmock.h"
#include "tests/client/fake_ray_service.h"

namespace mortar::client {
namespace {

using mortar::testing::FakeBehaviour;
using mortar::testing::FakeServer;
using mortar::testing::IndexRay;
using ::testing::AllOf;
using ::testing::HasSubstr;

std::vector<Ray> Rays(uint64_t n) {
  std::vector<Ray> rays;
  for (uint64_t i = 0; i < n; ++i) {
    rays.push_back(IndexRay(i));
    if (i % 5 == 0) rays.back().origin[1] = -1;  // the fake misses these
  }
  return rays;
}

// A port nothing listens on: a fake started and stopped.
std::string DeadTarget() {
  int port;
  {
    FakeServer gone;
    port = gone.port();
  }
  return "127.0.0.1:" + std::to_string(port);
}

std::unique_ptr<Client> ConnectTo(std::vector<std::string> targets, uint64_t per_message = 100,
                                  int in_flight = 4) {
  ClientOptions options;
  if (targets.size() == 1) {
    options.target = targets[0];
  } else {
    options.targets = std::move(targets);
  }
  options.max_rays_per_message = per_message;
  options.deadline_seconds = 30;
  options.max_in_flight = in_flight;
  absl::StatusOr<std::unique_ptr<Client>> client = Client::Connect(options);
  EXPECT_TRUE(client.ok()) << client.status();
  return client.ok() ? std::move(*client) : nullptr;
}

// Bit for bit, as memcmp would say of the fields (Hit has padding).
bool SameHit(const Hit& a, const Hit& b) {
  return std::memcmp(&a.t, &b.t, sizeof a.t) == 0 && a.facet == b.facet &&
         std::memcmp(&a.u, &b.u, sizeof a.u) == 0 && std::memcmp(&a.v, &b.v, sizeof a.v) == 0 &&
         std::memcmp(a.normal, b.normal, sizeof a.normal) == 0 && a.hit == b.hit &&
         a.material == b.material;
}

void ExpectSameHits(const std::vector<Hit>& got, const std::vector<Hit>& want) {
  ASSERT_EQ(got.size(), want.size());
  for (size_t i = 0; i < got.size(); ++i) ASSERT_TRUE(SameHit(got[i], want[i])) << "ray " << i;
}

void ExpectIndexHits(const std::vector<Hit>& hits) {
  for (uint64_t i = 0; i < hits.size(); ++i) {
    ASSERT_EQ(hits[i].hit, i % 5 != 0) << i;
    if (hits[i].hit) {
      ASSERT_EQ(hits[i].t, static_cast<double>(i)) << i;
    }
  }
}

TEST(GatewaySet, PicksTheLeastLoadedUpGatewayAndTakesTiesInTurn) {
  GatewaySet set({"a", "b", "c"});
  auto any = [](size_t, bool up) { return up; };
  std::vector<int> picked(3, 0);
  for (int i = 0; i < 30; ++i) ++picked[*set.Pick(any)];
  EXPECT_EQ(picked, (std::vector<int>{10, 10, 10}));
  set.AddRays(0, 500);
  set.AddRays(1, 100);
  set.AddRays(2, 300);
  for (int i = 0; i < 5; ++i) EXPECT_EQ(set.Pick(any), 1u);
  EXPECT_EQ(set.Pick([](size_t g, bool up) { return up && g != 1; }), 2u);
  set.MarkDown(1, absl::UnavailableError("gone"));
  EXPECT_EQ(set.Pick(any), 2u);                                // resting, however light
  EXPECT_EQ(set.Pick([](size_t, bool) { return true; }), 1u);  // unless counted up anyway
  set.AddRays(1, -100);
  EXPECT_EQ(set.Pick(any), 2u);
  EXPECT_EQ(set.rays_in_flight(1), 0);
}

TEST(GatewaySet, RestDoublesToEightSecondsAndAnAnswerEndsIt) {
  GatewaySet set({"a:1", "b:2"});
  const auto t0 = GatewaySet::Clock::now();
  const std::vector<double> rests = {1, 2, 4, 8, 8};
  auto now = t0;
  for (double rest : rests) {
    set.MarkDown(0, absl::UnavailableError("connection refused"), now);
    const auto back = now + std::chrono::microseconds(static_cast<int64_t>(rest * 1e6));
    EXPECT_FALSE(set.IsUp(0, back - std::chrono::milliseconds(1))) << rest;
    EXPECT_TRUE(set.IsUp(0, back)) << rest;
    now = back;
  }
  set.MarkDown(0, absl::UnavailableError("connection refused"), now);
  auto up = [](size_t, bool is_up) { return is_up; };
  EXPECT_EQ(set.Pick(up, now), 1u);
  set.MarkUp(0);
  EXPECT_TRUE(set.IsUp(0, now));
  set.MarkDown(0, absl::UnavailableError("again"), now);  // the doubling starts over
  EXPECT_TRUE(set.IsUp(0, now + std::chrono::seconds(1)));
  // Every gateway resting: a call may still ask the one whose rest ends first.
  set.MarkDown(1, absl::UnavailableError("reset"), now);
  EXPECT_EQ(set.Pick(up, now), std::nullopt);
  EXPECT_EQ(set.PickOrProbe(up), 0u);
  const absl::Status none = set.NoneUp("Intersect", now);
  EXPECT_EQ(none.code(), absl::StatusCode::kUnavailable);
  EXPECT_THAT(std::string(none.message()),
              AllOf(HasSubstr("Intersect: no gateway of 2 is up"),
                    HasSubstr("a:1 (UNAVAILABLE: again, resting 1.0 s more)"),
                    HasSubstr("b:2 (UNAVAILABLE: reset, resting 1.0 s more)")));
}

TEST(Targets, TargetAndTargetsTogetherOrNeitherOrBadEntriesAreInvalid) {
  ClientOptions options;
  options.target = "127.0.0.1:1";
  options.targets = {"127.0.0.1:2", "127.0.0.1:3"};
  absl::Status s = Client::Connect(options).status();
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(s.message()),
              HasSubstr("both target ('127.0.0.1:1') and targets (2 of them) are set"));
  options.target.clear();
  options.targets.clear();
  s = Client::Connect(options).status();
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(s.message()), HasSubstr("no server target given"));
  options.targets = {"127.0.0.1:2", ""};
  s = Client::Connect(options).status();
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(s.message()), HasSubstr("ClientOptions.targets[1] is empty"));
  options.targets = {"127.0.0.1:2", "127.0.0.1:3", "127.0.0.1:2"};
  s = Client::Connect(options).status();
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(s.message()), HasSubstr("'127.0.0.1:2' is given twice (0 and 2)"));
  options.targets = {"127.0.0.1:2"};  // one entry: as target
  EXPECT_TRUE(Client::Connect(options).ok());
}

// Every ray call through three fakes against one: the same answers, bit for bit.
TEST(Targets, AnswersThroughThreeGatewaysAreThoseOfOne) {
  FakeServer a, b, c;
  auto one = ConnectTo({a.target()}, 64);
  auto three = ConnectTo({a.target(), b.target(), c.target()}, 64);
  for (uint64_t n : {uint64_t{10}, uint64_t{64}, uint64_t{5003}}) {
    const std::vector<Ray> rays = Rays(n);
    ExpectSameHits(three->Intersect(rays).value(), one->Intersect(rays).value());
    EXPECT_EQ(three->Occluded(rays).value(), one->Occluded(rays).value()) << n;
    const MultiHits want = one->IntersectAll(rays, 2).value();
    const MultiHits got = three->IntersectAll(rays, 2).value();
    EXPECT_EQ(got.count, want.count);
    EXPECT_EQ(got.more, want.more);
    EXPECT_EQ(got.offset, want.offset);
    ExpectSameHits(got.hits, want.hits);
    EXPECT_EQ(three->last_stats().rays(), n);
  }
  // The Into form writes each answer in place whichever stream brought it.
  const std::vector<Ray> rays = Rays(20000);
  std::vector<Hit> into(rays.size(), Hit{7, 7, 0.5f, 0.5f, {1, 1, 1}, true});
  ASSERT_TRUE(three->IntersectInto(rays, into).ok());
  ExpectSameHits(into, one->Intersect(rays).value());
  ExpectIndexHits(into);
  EXPECT_GT(a.service().counters().stream_calls, 0);
  EXPECT_GT(b.service().counters().stream_calls, 0);
  EXPECT_GT(c.service().counters().stream_calls, 0);
}

TEST(Targets, CameraAndFacetAnswersThroughThreeGatewaysAreThoseOfOne) {
  FakeServer a, b, c;
  auto one = ConnectTo({a.target()});
  auto three = ConnectTo({a.target(), b.target(), c.target()});
  CameraSpec camera;
  camera.width = 16;
  camera.height = 9;
  camera.eye = {0, 0, 10};
  camera.look_at = {0, 0, 0};
  camera.up = {0, 1, 0};
  std::vector<Hit> want(16 * 9), got(16 * 9);
  ASSERT_TRUE(one->TraceCamera(camera, want, 2).ok());
  ASSERT_TRUE(three->TraceCamera(camera, got, 2).ok());
  ExpectSameHits(got, want);
  v1::FacetQueryRequest request;
  for (uint64_t id = 0; id < 40; ++id) request.add_ids(3 * id);
  request.set_rays_per_facet(64);
  request.add_sun_directions()->set_z(1);
  auto collect = [&](Client& client) {
    std::string bytes;
    EXPECT_TRUE(client
                    .FacetQuery(request,
                                [&](const v1::FacetValues& v) {
                                  bytes += v.SerializeAsString();
                                  return absl::OkStatus();
                                })
                    .ok());
    return bytes;
  };
  EXPECT_EQ(collect(*three), collect(*one));
}

TEST(Targets, StreamedMessagesAreSpreadOverEveryGateway) {
  FakeServer a, b, c;
  auto client = ConnectTo({a.target(), b.target(), c.target()}, 100, 2);
  std::vector<Hit> hits = client->Intersect(Rays(30000)).value();
  ExpectIndexHits(hits);
  int total = 0;
  for (FakeServer* s : {&a, &b, &c}) {
    EXPECT_GT(s->service().counters().messages, 20) << s->target();
    EXPECT_LE(s->service().counters().max_outstanding, 2) << s->target();
    EXPECT_EQ(s->service().counters().stream_calls, 1) << s->target();
    total += s->service().counters().messages;
  }
  EXPECT_EQ(total, 300);  // each message once: nothing failed
  // Unary calls too, one gateway after another when none is loaded.
  for (int i = 0; i < 6; ++i) ASSERT_TRUE(client->Intersect(Rays(10)).ok());
  for (FakeServer* s : {&a, &b, &c}) EXPECT_EQ(s->service().counters().unary_calls, 2);
}

TEST(Targets, AGatewayDownFromTheStartIsSkipped) {
  FakeServer up;
  auto client = ConnectTo({DeadTarget(), up.target()}, 100);
  ASSERT_TRUE(client->GetSceneInfo().ok());  // the first pick of a client is its first target
  std::vector<Hit> hits = client->Intersect(Rays(10)).value();
  ExpectIndexHits(hits);
  absl::StatusOr<std::vector<Hit>> many = client->Intersect(Rays(5000));
  ASSERT_TRUE(many.ok()) << many.status();
  ExpectIndexHits(*many);
  EXPECT_EQ(up.service().counters().messages, 51);
  // A fresh client whose first stream goes to the dead one moves its messages over.
  auto fresh = ConnectTo({DeadTarget(), up.target()}, 100);
  many = fresh->Intersect(Rays(5000));
  ASSERT_TRUE(many.ok()) << many.status();
  ExpectIndexHits(*many);
}

TEST(Targets, AStreamEndingUnavailableHasItsMessagesResentOnTheOthers) {
  // The message a reads after its 7th answer, and those written behind it, are unanswered when
  // it goes. (Not hold_answers_until: a fake that answers only once it holds N messages can wait
  // for ever on a client that gives it fewer, which a spread client may.)
  FakeBehaviour failing;
  failing.unavailable_after = 7;
  for (int round = 0; round < 20; ++round) {
    FakeServer a(failing), b;
    auto client = ConnectTo({a.target(), b.target()}, 50, 4);
    uint64_t received = 0;
    std::vector<Ray> rays = Rays(20000);
    const absl::Status s = client->IntersectBlocks(
        [&, given = false]() mutable -> absl::StatusOr<std::span<const Ray>> {
          if (given) return std::span<const Ray>();
          given = true;
          return std::span<const Ray>(rays);
        },
        [&](std::span<const Hit> hits) {
          for (const Hit& h : hits) {
            const uint64_t i = received++;
            if (h.hit != (i % 5 != 0) || (h.hit && h.t != static_cast<double>(i))) {
              return absl::DataLossError(absl::StrCat("ray ", i, " out of order"));
            }
          }
          return absl::OkStatus();
        });
    ASSERT_TRUE(s.ok()) << round << ": " << s;
    EXPECT_EQ(received, rays.size());
    EXPECT_EQ(a.service().counters().answers, 7);
    EXPECT_EQ(b.service().counters().answers, 400 - 7) << round;  // the rest, each once
  }
}

TEST(Targets, UnaryUnavailableMovesToAnotherGatewayWhichTheNextCallsKeep) {
  FakeBehaviour gone;
  gone.unavailable_after = 0;
  FakeServer a(gone), b;
  auto client = ConnectTo({a.target(), b.target()}, 100);
  for (int i = 0; i < 10; ++i) {
    absl::StatusOr<std::vector<Hit>> hits = client->Intersect(Rays(10));
    ASSERT_TRUE(hits.ok()) << i << ": " << hits.status();
    ExpectIndexHits(*hits);
  }
  EXPECT_EQ(a.service().counters().unary_calls, 1);  // resting after its UNAVAILABLE
  EXPECT_EQ(b.service().counters().unary_calls, 10);
}

TEST(Targets, OtherErrorsAreReturnedAsTheyAreFromOneGateway) {
  FakeBehaviour rejecting;
  rejecting.reject_ox = 5;
  FakeServer a(rejecting), b(rejecting);
  auto client = ConnectTo({a.target(), b.target()}, 100);
  const absl::Status s = client->Occluded(Rays(10)).status();
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(s.message(), "ray 5: rejected by fake");
  EXPECT_EQ(a.service().counters().unary_calls + b.service().counters().unary_calls, 1);
  const absl::Status streamed = client->Intersect(Rays(5000)).status();
  EXPECT_EQ(streamed.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(streamed.message(), "ray 5 of message 0 (ray 5 of the input): rejected by fake");
}

TEST(Targets, EveryGatewayDownIsUnavailableNamingEach) {
  const std::string x = DeadTarget(), y = DeadTarget();
  auto client = ConnectTo({x, y}, 100);
  for (uint64_t n : {uint64_t{10}, uint64_t{1000}}) {
    const absl::Status s = client->Intersect(Rays(n)).status();
    EXPECT_EQ(s.code(), absl::StatusCode::kUnavailable) << n;
    EXPECT_THAT(std::string(s.message()),
                AllOf(HasSubstr("no gateway of 2 is up"), HasSubstr(x + " (UNAVAILABLE: "),
                      HasSubstr(y + " (UNAVAILABLE: ")))
        << n;
  }
  const absl::Status info = client->GetSceneInfo().status();
  EXPECT_EQ(info.code(), absl::StatusCode::kUnavailable);
  EXPECT_THAT(std::string(info.message()), HasSubstr("GetSceneInfo: no gateway of 2 is up"));
}

// Both gateways resting after a failed call, then back: the next stream asks one of them at once
// rather than fail, or wait out the rests. (The wait lets the channels' reconnect backoff, 100 ms
// after one failure, pass: a call during it fails at once with the last connection error.)
TEST(Targets, AStreamStartingWithEveryGatewayRestingAsksOne) {
  int ports[2];
  for (int& port : ports) {
    FakeServer gone;
    port = gone.port();
  }
  auto client = ConnectTo(
      {"127.0.0.1:" + std::to_string(ports[0]), "127.0.0.1:" + std::to_string(ports[1])}, 100);
  ASSERT_EQ(client->Intersect(Rays(10)).status().code(), absl::StatusCode::kUnavailable);
  const auto failed = std::chrono::steady_clock::now();
  FakeServer a({}, ports[0]), b({}, ports[1]);
  ASSERT_EQ(a.port(), ports[0]);
  ASSERT_EQ(b.port(), ports[1]);
  std::this_thread::sleep_for(std::chrono::milliseconds(400));
  absl::StatusOr<std::vector<Hit>> hits = client->Intersect(Rays(20000));
  ASSERT_LT(std::chrono::steady_clock::now() - failed, std::chrono::milliseconds(950))
      << "too slow to tell: the rests are over";
  ASSERT_TRUE(hits.ok()) << hits.status();
  ExpectIndexHits(*hits);
  EXPECT_EQ(a.service().counters().messages + b.service().counters().messages, 200);
}

TEST(Targets, TraceCameraStartsTheFrameAgainOnAnotherGateway) {
  FakeBehaviour cut;
  cut.unavailable_after = 3;  // three bands, then gone
  FakeServer a(cut), b;
  auto one = ConnectTo({b.target()});
  auto two = ConnectTo({a.target(), b.target()});  // its first call goes to a
  CameraSpec camera;
  camera.width = 8;
  camera.height = 10;
  camera.eye = {0, 0, 10};
  camera.look_at = {0, 0, 0};
  camera.up = {0, 1, 0};
  std::vector<Hit> want(80), got(80, Hit{7, 7, 0.5f, 0.5f, {1, 1, 1}, true});
  ASSERT_TRUE(one->TraceCamera(camera, want).ok());
  const absl::Status s = two->TraceCamera(camera, got);
  ASSERT_TRUE(s.ok()) << s;
  ExpectSameHits(got, want);
  EXPECT_EQ(a.service().counters().camera_calls, 1);
  EXPECT_EQ(b.service().counters().camera_calls, 2);
  EXPECT_EQ(two->last_stats().rays(), 80u);  // the frame that completed, not the cut one
}

// A block's values appended to `all` (MergeFrom would replace the lit bytes).
void Append(const v1::FacetValues& v, v1::FacetValues& all) {
  all.mutable_ids()->Add(v.ids().begin(), v.ids().end());
  all.mutable_skyview()->Add(v.skyview().begin(), v.skyview().end());
  all.mutable_skyview_stderr()->Add(v.skyview_stderr().begin(), v.skyview_stderr().end());
  all.mutable_sky_rays()->Add(v.sky_rays().begin(), v.sky_rays().end());
  *all.mutable_lit() += v.lit();
}

TEST(Targets, FacetQueryGoesOnAfterTheLastFacetReceived) {
  for (bool by_ids : {true, false}) {
    FakeBehaviour cut;
    cut.unavailable_after = 2;  // two blocks of five facets, then gone
    FakeServer gone(cut), good;
    // Picks go in turn among idle gateways: the range form asks GetSceneInfo first (of the first
    // target), so that its FacetQuery goes to the second.
    auto two = by_ids ? ConnectTo({gone.target(), good.target()})
                      : ConnectTo({good.target(), gone.target()});
    v1::FacetQueryRequest request;
    if (by_ids) {
      for (uint64_t id = 0; id < 23; ++id) request.add_ids(100 + 2 * id);
    } else {
      request.set_first(100);
      request.set_count(23);
    }
    request.set_rays_per_facet(32);
    request.add_sun_directions()->set_z(1);
    request.add_sun_directions()->set_x(1);
    v1::FacetValues all, want;
    const absl::Status s = two->FacetQuery(request, [&](const v1::FacetValues& v) {
      Append(v, all);
      return absl::OkStatus();
    });
    ASSERT_TRUE(s.ok()) << s;
    for (uint64_t k = 0; k < 23; ++k) {
      v1::FacetValues one;
      mortar::testing::FakeFacetValues(by_ids ? 100 + 2 * k : 100 + k, request, one);
      Append(one, want);
    }
    EXPECT_EQ(all.SerializeAsString(), want.SerializeAsString()) << by_ids;
    EXPECT_EQ(gone.service().counters().facet_query_calls, 1) << by_ids;
    EXPECT_EQ(good.service().counters().facet_query_calls, 1) << by_ids;
    EXPECT_EQ(good.service().counters().last_first_facet, by_ids ? 100u + 2 * 10 : 100u + 10);
  }
}

TEST(Targets, GetFacetsGoesOnAfterTheLastFacetReceived) {
  FakeBehaviour cut;
  cut.unavailable_after = 1;
  FakeServer a(cut), b;
  auto two = ConnectTo({a.target(), b.target()});
  v1::FacetRequest request;
  request.set_first(3);
  request.set_count(17);
  std::unique_ptr<FacetCursor> cursor = two->OpenFacets(request);
  std::vector<uint64_t> ids, all_ids;
  std::vector<double> xyz, all_xyz;
  for (;;) {
    absl::StatusOr<bool> more = cursor->Next(ids, xyz);
    ASSERT_TRUE(more.ok()) << more.status();
    if (!*more) break;
    all_ids.insert(all_ids.end(), ids.begin(), ids.end());
    all_xyz.insert(all_xyz.end(), xyz.begin(), xyz.end());
  }
  ASSERT_EQ(all_ids.size(), 17u);
  for (uint64_t k = 0; k < 17; ++k) {
    EXPECT_EQ(all_ids[k], 3 + k);
    EXPECT_EQ(all_xyz[9 * k + 4], static_cast<double>(3 + k) * 10 + 4);
  }
  EXPECT_EQ(b.service().counters().last_first_facet, 3u + 5);
}

TEST(Targets, WaitForServingWaitsForEveryGatewayAndNamesThoseThatAreNot) {
  FakeServer a, b;
  auto client = ConnectTo({a.target(), b.target()});
  b.SetServing(false);
  absl::Status s = client->WaitForServing(0.3);
  EXPECT_EQ(s.code(), absl::StatusCode::kDeadlineExceeded);
  EXPECT_THAT(std::string(s.message()),
              AllOf(HasSubstr("server " + b.target() + " not SERVING after 0.3 s"),
                    HasSubstr("last seen: " + b.target() + ": health status NOT_SERVING")));
  EXPECT_THAT(std::string(s.message()), ::testing::Not(HasSubstr(a.target())));
  std::thread later([&] {
    std::this_thread::sleep_for(std::chrono::milliseconds(300));
    b.SetServing(true);
  });
  s = client->WaitForServing(10);
  later.join();
  EXPECT_TRUE(s.ok()) << s;
}

TEST(Targets, GetStatsComesFromAGatewayThatIsUp) {
  FakeBehaviour gone, second;
  gone.unavailable_after = 0;
  second.rank = 1;
  FakeServer a(gone), b(second);
  auto client = ConnectTo({a.target(), b.target()});
  ASSERT_TRUE(client->Intersect(Rays(250)).ok());
  absl::StatusOr<v1::ServerStats> stats = client->GetStats();
  ASSERT_TRUE(stats.ok()) << stats.status();
  EXPECT_EQ(stats->answered_by(), 1u);
  ASSERT_EQ(stats->ranks_size(), 1);
  EXPECT_EQ(stats->ranks(0).rays_accepted(), 250u);
}

}  // namespace
}  // namespace mortar::client
