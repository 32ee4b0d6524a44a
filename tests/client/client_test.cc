// mortar::client::Client against an in-process fake RayService: message splitting, unary vs
// streaming, answer order, write-ahead, error mapping with the global ray index, answer shape
// checks, deadlines and health waiting.
#include "client/client.h"

#include <gtest/gtest.h>

#include <thread>

#include "client/rpc_messages.h"
#include "gmock/gmock.h"
#include "tests/client/fake_ray_service.h"

namespace mortar::client {
namespace {

using mortar::testing::FakeBehaviour;
using mortar::testing::FakeServer;
using mortar::testing::IndexRay;
using ::testing::HasSubstr;

std::vector<Ray> Rays(uint64_t n) {
  std::vector<Ray> rays;
  for (uint64_t i = 0; i < n; ++i) {
    rays.push_back(IndexRay(i));
    if (i % 5 == 0) rays.back().origin[1] = -1;  // the fake misses these
  }
  return rays;
}

std::unique_ptr<Client> Connect(const FakeServer& server, uint64_t per_message,
                                double deadline = 30, int in_flight = 4) {
  ClientOptions options;
  options.target = server.target();
  options.max_rays_per_message = per_message;
  options.deadline_seconds = deadline;
  options.max_in_flight = in_flight;
  absl::StatusOr<std::unique_ptr<Client>> client = Client::Connect(options);
  EXPECT_TRUE(client.ok()) << client.status();
  return std::move(*client);
}

void ExpectIndexHits(const std::vector<Hit>& hits, uint64_t n) {
  ASSERT_EQ(hits.size(), n);
  for (uint64_t i = 0; i < n; ++i) {
    if (i % 5 == 0) {
      ASSERT_FALSE(hits[i].hit) << i;
      ASSERT_EQ(hits[i].facet, kNoFacet) << i;
      continue;
    }
    ASSERT_TRUE(hits[i].hit) << i;
    ASSERT_EQ(hits[i].t, static_cast<double>(i));
    ASSERT_EQ(hits[i].facet, i);
    ASSERT_EQ(hits[i].normal[2], 1.0f);
  }
}

TEST(Client, OneMessageUsesTheUnaryCall) {
  FakeServer server;
  auto client = Connect(server, 100);
  absl::StatusOr<std::vector<Hit>> hits = client->Intersect(Rays(10));
  ASSERT_TRUE(hits.ok()) << hits.status();
  ExpectIndexHits(*hits, 10);
  EXPECT_EQ(server.service().counters().unary_calls, 1);
  EXPECT_EQ(server.service().counters().stream_calls, 0);
}

TEST(Client, ManyMessagesStreamAndComeBackInOrder) {
  FakeServer server;
  auto client = Connect(server, 100);
  absl::StatusOr<std::vector<Hit>> hits = client->Intersect(Rays(10007));
  ASSERT_TRUE(hits.ok()) << hits.status();
  ExpectIndexHits(*hits, 10007);
  auto& c = server.service().counters();
  EXPECT_EQ(c.unary_calls, 0);
  EXPECT_EQ(c.stream_calls, 1);
  EXPECT_EQ(c.messages, 101);
  EXPECT_EQ(c.max_message_rays, 100u);
  EXPECT_LE(c.max_outstanding, 4);
  EXPECT_EQ(client->last_stats().rays(), 10007u);
  EXPECT_EQ(client->last_stats().chunk_visits(), 2 * 10007u);
  EXPECT_EQ(client->last_stats().rounds(), 101u);
  EXPECT_EQ(client->last_stats().ranks_used(), 3u);
}

TEST(Client, OccludedStreamsInOrder) {
  FakeServer server;
  auto client = Connect(server, 64);
  absl::StatusOr<std::vector<uint8_t>> occ = client->Occluded(Rays(1000));
  ASSERT_TRUE(occ.ok()) << occ.status();
  ASSERT_EQ(occ->size(), 1000u);
  for (size_t i = 0; i < occ->size(); ++i) ASSERT_EQ((*occ)[i], i % 2) << i;
  EXPECT_EQ(server.service().counters().stream_calls, 1);
  EXPECT_EQ(server.service().counters().messages, 16);
}

TEST(Client, IntoFormsFillTheCallersArraysInPlaceAndCheckTheirSize) {
  FakeServer server;
  auto client = Connect(server, 100);
  // Stale contents, as in a buffer reused frame after frame: every slot is overwritten.
  std::vector<Hit> hits(1003);
  for (Hit& h : hits) h = Hit{7.0, 7, 0.5f, 0.5f, {1, 1, 1}, true};
  ASSERT_TRUE(client->IntersectInto(Rays(1003), hits).ok());
  ExpectIndexHits(hits, 1003);
  for (size_t i = 0; i < hits.size(); i += 5) EXPECT_EQ(hits[i].t, kInfinity) << i;
  std::vector<uint8_t> occluded(1003, 7);
  ASSERT_TRUE(client->OccludedInto(Rays(1003), occluded).ok());
  for (size_t i = 0; i < occluded.size(); ++i) ASSERT_EQ(occluded[i], i % 2) << i;
  // One message goes through the unary call and lands in place too.
  std::vector<Hit> one(10);
  ASSERT_TRUE(client->IntersectInto(Rays(10), one).ok());
  ExpectIndexHits(one, 10);

  const absl::Status short_hits = client->IntersectInto(Rays(10), std::span<Hit>(hits).first(9));
  EXPECT_EQ(short_hits.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(short_hits.message(), HasSubstr("10 rays but 9 hit slots"));
  const absl::Status long_flags = client->OccludedInto(Rays(10), occluded);
  EXPECT_EQ(long_flags.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(long_flags.message(), HasSubstr("10 rays but 1003 flag slots"));
}

TEST(Client, WritesAheadUpToMaxInFlight) {
  // The fake answers nothing until it holds 4 messages: a client that waited for each answer
  // before writing on would hit the deadline.
  FakeBehaviour b;
  b.hold_answers_until = 4;
  FakeServer server(b);
  auto client = Connect(server, 10, 20, 4);
  absl::StatusOr<std::vector<Hit>> hits = client->Intersect(Rays(200));
  ASSERT_TRUE(hits.ok()) << hits.status();
  ExpectIndexHits(*hits, 200);
  EXPECT_EQ(server.service().counters().max_outstanding, 4);
}

TEST(Client, NeverMoreThanMaxInFlightOutstanding) {
  FakeServer server;
  auto client = Connect(server, 10, 20, 2);
  ASSERT_TRUE(client->Intersect(Rays(500)).ok());
  EXPECT_LE(server.service().counters().max_outstanding, 2);
  EXPECT_GE(server.service().counters().max_outstanding, 1);
}

TEST(Client, MessageSizeDerivedFromSceneInfo) {
  FakeBehaviour b;
  b.max_message_bytes = 4096 + 72 * 250 + 71;  // an f64 ray's 72 bytes a ray
  FakeServer server(b);
  auto client = Connect(server, 0);
  EXPECT_EQ(client->RaysPerMessage().value(), 250u);
  ASSERT_TRUE(client->Intersect(Rays(1000)).ok());
  EXPECT_EQ(server.service().counters().messages, 4);
  EXPECT_EQ(server.service().counters().max_message_rays, 250u);

  FakeBehaviour small;
  small.max_batch_rays = 70;
  FakeServer server2(small);
  EXPECT_EQ(Connect(server2, 0)->RaysPerMessage().value(), 70u);
}

TEST(Client, RayWindowsAreSentOnlyWhenNotDefault) {
  FakeServer server;
  auto client = Connect(server, 10);
  std::vector<Ray> rays = Rays(30);
  rays[26].tnear = 0.5f;
  rays[26].tfar = 99.0f;
  absl::StatusOr<std::vector<Hit>> hits = client->Intersect(rays);
  ASSERT_TRUE(hits.ok()) << hits.status();
  EXPECT_EQ(server.service().counters().messages_with_windows, 1);  // only message 2
  EXPECT_EQ((*hits)[26].u, 0.5f);  // the fake echoes tnear and tfar as u and v
  EXPECT_EQ((*hits)[26].v, 99.0f);
  EXPECT_EQ((*hits)[24].v, 1e30f);  // +inf tfar sent for the other rays of that message
}

// FORMATS.md §5.1: kAuto sends a message in f64 only when f32 would round one of its rays;
// kF64 always; kF32 rounds. The fake echoes the direction as the normal, tnear as u.
TEST(Client, RaysGoInF64WhenF32WouldRoundThem) {
  std::vector<Ray> rays = Rays(30);
  rays[13].dir[0] = 0.1;  // not an f32: only message 1 (rays 10..19) needs f64
  rays[14].tnear = 1.0 / 3;
  for (RayPrecision precision : {RayPrecision::kAuto, RayPrecision::kF64, RayPrecision::kF32}) {
    FakeServer server;
    ClientOptions options;
    options.target = server.target();
    options.max_rays_per_message = 10;
    options.ray_precision = precision;
    auto client = Client::Connect(options);
    ASSERT_TRUE(client.ok()) << client.status();
    absl::StatusOr<std::vector<Hit>> hits = (*client)->Intersect(rays);
    ASSERT_TRUE(hits.ok()) << hits.status();
    const int f64_messages = precision == RayPrecision::kAuto  ? 1
                             : precision == RayPrecision::kF64 ? 3
                                                               : 0;
    EXPECT_EQ(server.service().counters().messages_f64, f64_messages);
    EXPECT_EQ((*client)->last_f64_rays(), 10u * f64_messages);
    EXPECT_EQ((*hits)[13].normal[0], 0.1f);  // the fake's echo is f32 either way
    EXPECT_EQ((*hits)[14].u, static_cast<float>(1.0 / 3));
    ExpectIndexHits(*hits, rays.size());
  }
}

TEST(Client, StreamErrorNamesTheRayInTheWholeInput) {
  FakeBehaviour b;
  b.reject_ox = 3017;
  FakeServer server(b);
  auto client = Connect(server, 1000);
  absl::StatusOr<std::vector<Hit>> hits = client->Intersect(Rays(5000));
  ASSERT_FALSE(hits.ok());
  EXPECT_EQ(hits.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(hits.status().message(),
            "ray 17 of message 3 (ray 3017 of the input): rejected by fake");
}

// Streams that end early, many times over: the server's error at the first message while the
// client still has messages to write, the client's own sink refusing the first answer, and a
// deadline too short for the call. Each must come back with its own status, the writer never
// left waiting (a hang here ends the test at its CTest timeout).
TEST(Client, StreamsEndedEarlyAlwaysReturnTheirStatus) {
  FakeBehaviour b;
  b.reject_ox = 5;
  FakeServer server(b);
  auto client = Connect(server, 100, 30, /*in_flight=*/2);
  auto late = Connect(server, 100, /*deadline=*/0.001, /*in_flight=*/2);
  const std::vector<Ray> rays = Rays(4000);
  std::vector<Ray> tail(rays.begin() + 100, rays.end());  // no rejected ray
  for (int i = 0; i < 300; ++i) {
    absl::StatusOr<std::vector<Hit>> hits = client->Intersect(rays);
    ASSERT_EQ(hits.status().code(), absl::StatusCode::kInvalidArgument) << i;
    ASSERT_EQ(hits.status().message(), "ray 5 of message 0 (ray 5 of the input): rejected by fake");
    const absl::Status refused = client->IntersectBlocks(
        [&, given = false]() mutable -> absl::StatusOr<std::span<const Ray>> {
          if (given) return std::span<const Ray>();
          given = true;
          return std::span<const Ray>(tail);
        },
        [](std::span<const Hit>) { return absl::AbortedError("sink full"); });
    ASSERT_EQ(refused, absl::AbortedError("sink full")) << i;
    const absl::Status st = late->Intersect(tail).status();
    ASSERT_TRUE(st.ok() || st.code() == absl::StatusCode::kDeadlineExceeded) << i << ": " << st;
  }
}

TEST(Client, UnaryErrorKeepsTheServerText) {
  FakeBehaviour b;
  b.reject_ox = 5;
  FakeServer server(b);
  auto client = Connect(server, 1000);
  absl::StatusOr<std::vector<uint8_t>> occ = client->Occluded(Rays(10));
  ASSERT_FALSE(occ.ok());
  EXPECT_EQ(occ.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(occ.status().message(), "ray 5: rejected by fake");
}

TEST(Client, WrongAnswerShapeIsInternalAndNamesTheMessage) {
  FakeBehaviour b;
  b.drop_one_t = true;
  FakeServer server(b);
  auto client = Connect(server, 10);
  absl::StatusOr<std::vector<Hit>> one = client->Intersect(Rays(10));
  EXPECT_EQ(one.status().code(), absl::StatusCode::kInternal);
  EXPECT_THAT(std::string(one.status().message()),
              HasSubstr("message 0 (rays 0..9 of the input): the answer has 9 t values for 10"));
  absl::StatusOr<std::vector<uint8_t>> many = client->Occluded(Rays(35));
  EXPECT_EQ(many.status().code(), absl::StatusCode::kInternal);
  EXPECT_THAT(std::string(many.status().message()), HasSubstr("9 occluded values for 10 rays"));
}

// RayBatch.hit_fields: the mask goes into every message, an answer of only those fields decodes
// (the rest at Hit's defaults), a field asked for but missing is INTERNAL, and a mask that cannot
// tell hits from misses is refused at Connect.
TEST(HitFields, AskedInEveryMessageAndOnlyThoseAreRead) {
  const std::vector<Ray> rays = Rays(7);
  const RaySource source = [&, done = false]() mutable -> absl::StatusOr<std::span<const Ray>> {
    if (done) return std::span<const Ray>();
    done = true;
    return std::span<const Ray>(rays);
  };
  MessageSource messages(source, 4, kHitT | kHitFacet);
  v1::RayBatch batch;
  ASSERT_EQ(*messages.Next(batch), 4u);
  EXPECT_EQ(std::vector<std::string>(batch.hit_fields().paths().begin(),
                                     batch.hit_fields().paths().end()),
            (std::vector<std::string>{"t", "facet"}));
  ASSERT_EQ(*messages.Next(batch), 3u);
  EXPECT_EQ(batch.hit_fields().paths_size(), 2);
  MessageSource all(source, 4);
  ASSERT_TRUE(all.Next(batch).ok());
  EXPECT_FALSE(batch.has_hit_fields());  // every field: no mask at all

  v1::HitBatch answer;  // t and facet only, as the server sends them for that mask
  for (uint64_t f : {uint64_t{5}, kNoFacet, uint64_t{9}}) {
    answer.add_facet(f);
    answer.add_t(f == kNoFacet ? kInfinity : 2.0 * static_cast<double>(f));
  }
  std::vector<Hit> hits(3);
  const MessageInfo m{0, 0, 3};
  ASSERT_TRUE(DecodeHitsInto(answer, m, hits, kHitT | kHitFacet).ok());
  EXPECT_TRUE(hits[0].hit && hits[0].facet == 5 && hits[0].t == 10.0 && hits[0].u == 0);
  EXPECT_FALSE(hits[1].hit);
  EXPECT_EQ(hits[2].t, 18.0);
  ASSERT_TRUE(DecodeHitsInto(answer, m, hits, kHitT).ok());  // told apart by t alone
  EXPECT_TRUE(hits[0].hit && !hits[1].hit && hits[0].facet == kNoFacet);
  const absl::Status missing = DecodeHitsInto(answer, m, hits, kAllHitFields);
  EXPECT_EQ(missing.code(), absl::StatusCode::kInternal);
  EXPECT_THAT(std::string(missing.message()), HasSubstr("0 u values for 3 rays (expected 3)"));
  // A hit's material past u16 is refused before any answer is written; a miss's is not read.
  for (uint32_t material : {1u, 70000u, 2u}) answer.add_material(material);
  ASSERT_TRUE(DecodeHitsInto(answer, m, hits, kHitFacet | kHitMaterial).ok());  // ray 1 misses
  EXPECT_FALSE(hits[1].hit);
  EXPECT_EQ(hits[2].material, 2u);
  answer.set_facet(1, 4);
  std::vector<Hit> before(3);
  before[0].facet = 77;
  hits = before;
  const absl::Status wide = DecodeHitsInto(answer, m, hits, kHitFacet | kHitMaterial);
  EXPECT_EQ(wide.code(), absl::StatusCode::kInternal);
  EXPECT_THAT(std::string(wide.message()), HasSubstr("ray 1 hit facet 4 of material 70000"));
  EXPECT_EQ(hits[0].facet, 77u);  // untouched

  FakeServer server;
  ClientOptions options;
  options.target = server.target();
  options.hit_fields = kHitU | kHitV;
  const absl::Status refused = Client::Connect(options).status();
  EXPECT_EQ(refused.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(refused.message()),
              HasSubstr("hit fields 'u,v' cannot tell a hit from a miss"));
  // Against a server that sends every field anyway, the client keeps only those asked for.
  options.hit_fields = kHitFacet;
  options.max_rays_per_message = 4;
  absl::StatusOr<std::unique_ptr<Client>> client = Client::Connect(options);
  ASSERT_TRUE(client.ok()) << client.status();
  absl::StatusOr<std::vector<Hit>> got = (*client)->Intersect(Rays(10));
  ASSERT_TRUE(got.ok()) << got.status();
  EXPECT_EQ((*got)[3].facet, 3u);
  EXPECT_EQ((*got)[3].t, kInfinity);  // not asked for: the default
  EXPECT_FALSE((*got)[5].hit);
}

TEST(Client, DeadlineExceeded) {
  FakeBehaviour b;
  b.delay_ms = 1500;
  FakeServer server(b);
  auto client = Connect(server, 10, 0.2);
  absl::StatusOr<std::vector<Hit>> hits = client->Intersect(Rays(5));
  EXPECT_EQ(hits.status().code(), absl::StatusCode::kDeadlineExceeded) << hits.status();
  hits = client->Intersect(Rays(50));
  EXPECT_EQ(hits.status().code(), absl::StatusCode::kDeadlineExceeded) << hits.status();
}

TEST(Client, WaitForServingFollowsTheHealthService) {
  FakeServer server;
  auto client = Connect(server, 10);
  server.SetServing(false);
  absl::Status s = client->WaitForServing(0.3);
  EXPECT_EQ(s.code(), absl::StatusCode::kDeadlineExceeded);
  EXPECT_THAT(std::string(s.message()), HasSubstr("last seen: health status NOT_SERVING"));
  std::thread later([&] {
    std::this_thread::sleep_for(std::chrono::milliseconds(300));
    server.SetServing(true);
  });
  s = client->WaitForServing(10);
  later.join();
  EXPECT_TRUE(s.ok()) << s;
}

TEST(Client, WaitForServingReportsTheConnectionError) {
  int port;
  {
    FakeServer gone;
    port = gone.port();
  }
  ClientOptions options;
  options.target = "127.0.0.1:" + std::to_string(port);
  auto client = Client::Connect(options).value();
  absl::Status s = client->WaitForServing(0.3);
  EXPECT_EQ(s.code(), absl::StatusCode::kDeadlineExceeded);
  EXPECT_THAT(std::string(s.message()), HasSubstr("last seen: UNAVAILABLE"));
}

TEST(Client, BlocksOfAnySizeStreamThroughAndErrorsPassUnchanged) {
  FakeServer server;
  auto client = Connect(server, 250);
  uint64_t next_index = 0, received = 0;
  std::vector<Ray> block;
  auto source = [&]() -> absl::StatusOr<std::span<const Ray>> {
    block.clear();
    for (int i = 0; i < 333 && next_index < 3000; ++i) block.push_back(IndexRay(next_index++));
    return std::span<const Ray>(block);
  };
  auto sink = [&](std::span<const Hit> hits) {
    for (const Hit& h : hits) {
      if (h.t != static_cast<double>(received++)) return absl::DataLossError("out of order");
    }
    return absl::OkStatus();
  };
  ASSERT_TRUE(client->IntersectBlocks(source, sink, 3000).ok());
  EXPECT_EQ(received, 3000u);
  EXPECT_EQ(server.service().counters().messages, 12);

  int calls = 0;
  auto failing = [&]() -> absl::StatusOr<std::span<const Ray>> {
    if (++calls == 3) return absl::InvalidArgumentError("rays.csv:7: bad");
    block.assign(300, IndexRay(1));
    return std::span<const Ray>(block);
  };
  absl::Status s = client->IntersectBlocks(failing, [](auto) { return absl::OkStatus(); });
  EXPECT_EQ(s, absl::InvalidArgumentError("rays.csv:7: bad"));
  next_index = 0;
  s = client->IntersectBlocks(source, [](auto) { return absl::DataLossError("disk full"); });
  EXPECT_EQ(s, absl::DataLossError("disk full"));
}

TEST(Client, EmptyInputMakesNoCall) {
  FakeServer server;
  auto client = Connect(server, 10);
  absl::StatusOr<std::vector<Hit>> hits = client->Intersect({});
  ASSERT_TRUE(hits.ok());
  EXPECT_TRUE(hits->empty());
  EXPECT_EQ(server.service().counters().messages, 0);
}

TEST(Client, GetSceneInfo) {
  FakeServer server;
  absl::StatusOr<v1::SceneInfo> info = Connect(server, 10)->GetSceneInfo();
  ASSERT_TRUE(info.ok()) << info.status();
  EXPECT_EQ(info->facet_count(), 12u);
  EXPECT_EQ(info->mesh_path(), "fake.mesh");
}

}  // namespace
}  // namespace mortar::client
