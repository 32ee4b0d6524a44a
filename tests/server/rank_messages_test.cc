#include "server/engine/rank_messages.h"

#include <gtest/gtest.h>

#include <cstring>
#include <memory>
#include <vector>

#include "server/engine/facet_work.h"
#include "server/engine/travel_messages.h"

namespace mortar::server {
namespace {

using raycast::RouteEntry;
using raycast::RouteHint;
using raycast::TraceItem;
using raycast::TraceResult;

std::vector<TraceItem> Items(size_t n) {
  std::vector<TraceItem> items(n);
  for (size_t i = 0; i < n; ++i) {
    items[i].ray.origin[0] = 5e5 + i;
    items[i].ray.dir[2] = -1;
    items[i].ray_index = static_cast<uint32_t>(7 * i);
    items[i].cursor = static_cast<uint32_t>(i % 3);
    items[i].t_best = 0.5 * i;
    items[i].facet_best = 1000 + i;
  }
  return items;
}

// `n` route entries for the hints to index: entry k enters at k and leaves half a unit later.
std::vector<RouteEntry> Entries(uint32_t n) {
  std::vector<RouteEntry> entries;
  for (uint32_t k = 0; k < n; ++k) entries.push_back({k, 1.0 * k, 1.0 * k + 0.5});
  return entries;
}

TEST(RankMessages, AWorkMessageRoundTripsItsHeaderItemsHintsAndEntries) {
  const std::vector<TraceItem> items = Items(5);
  const std::vector<RouteHint> hints = {{0, 2}, {2, 1}, {3, 1}, {4, 2}, {6, 1}};
  const std::vector<RouteEntry> entries = Entries(7);
  const WorkHeader header{42, 3, TraceKind::kOccluded, items.size(), entries.size()};
  const std::vector<char> buffer = PackWork(header, items, hints, entries);
  EXPECT_EQ(buffer.size(), sizeof(WorkHeader) + 5 * sizeof(TraceItem) + 5 * sizeof(RouteHint) +
                               7 * sizeof(RouteEntry));
  WorkHeader h;
  std::vector<TraceItem> got_items;
  std::vector<RouteHint> got_hints;
  std::vector<RouteEntry> got_entries;
  ASSERT_TRUE(UnpackWork(buffer, h, got_items, got_hints, got_entries));
  EXPECT_EQ(h.job, 42u);
  EXPECT_EQ(h.round, 3u);
  EXPECT_EQ(h.kind, TraceKind::kOccluded);
  ASSERT_EQ(got_items.size(), items.size());
  EXPECT_EQ(std::memcmp(got_items.data(), items.data(), items.size() * sizeof(TraceItem)), 0);
  ASSERT_EQ(got_hints.size(), hints.size());
  for (size_t i = 0; i < hints.size(); ++i) {
    EXPECT_EQ(got_hints[i].first, hints[i].first);
    EXPECT_EQ(got_hints[i].count, hints[i].count);
  }
  ASSERT_EQ(got_entries.size(), entries.size());
  for (size_t k = 0; k < entries.size(); ++k) {
    EXPECT_EQ(got_entries[k].chunk, entries[k].chunk);
    EXPECT_EQ(got_entries[k].t_exit, entries[k].t_exit);
  }
}

// The engine packs into the buffers of sends that completed: a larger or a smaller one must give
// the same bytes as a fresh buffer, and the receiver's reused vectors the same parts.
TEST(RankMessages, PackingIntoAReusedBufferGivesTheSameMessage) {
  const std::vector<TraceItem> items = Items(5);
  const std::vector<RouteHint> hints = {{0, 1}, {1, 1}, {2, 1}, {3, 1}, {4, 1}};
  const WorkHeader header{7, 1, TraceKind::kIntersect, items.size(), 5};
  const std::vector<RouteEntry> entries = Entries(5);
  const std::vector<char> fresh = PackWork(header, items, hints, entries);
  for (size_t old : {size_t{0}, size_t{3}, fresh.size() + 1000}) {
    std::vector<char> reused(old, '\x5a');
    PackWork(header, items, hints, entries, reused);
    EXPECT_EQ(reused, fresh) << old;
  }
  const std::vector<TraceResult> results(3, TraceResult{4, 1, 2, 1, Hit{}});
  const ResultHeader rh{7, 1, 0, results.size(), 0, 0};
  const std::vector<char> fresh_results = PackResults(rh, results, {});
  std::vector<char> reused(fresh.size(), '\x5a');
  PackResults(rh, results, {}, reused);
  EXPECT_EQ(reused, fresh_results);
  std::vector<TraceResult> out(10);  // a receiver's vectors, left larger by an earlier message
  std::vector<raycast::Crossing> crossings(4);
  ResultHeader back;
  ASSERT_TRUE(UnpackResults(reused, back, out, crossings));
  EXPECT_EQ(out.size(), 3u);
  EXPECT_TRUE(crossings.empty());
  EXPECT_EQ(out[2].ray_index, 4u);
}

TEST(RankMessages, AWorkMessageOfTheWrongSizeIsRefused) {
  const std::vector<TraceItem> items = Items(2);
  const std::vector<RouteHint> hints = {{0, 1}, {1, 1}};
  const std::vector<RouteEntry> entries = {{0, 0, 1}, {1, 1, 2}};
  const std::vector<char> good =
      PackWork({1, 1, TraceKind::kIntersect, 2, 2}, items, hints, entries);
  WorkHeader h;
  std::vector<TraceItem> i;
  std::vector<RouteHint> r;
  std::vector<RouteEntry> e;
  std::vector<char> shorter(good.begin(), good.end() - 1), longer = good;
  longer.push_back(0);
  EXPECT_FALSE(UnpackWork(shorter, h, i, r, e));
  EXPECT_FALSE(UnpackWork(longer, h, i, r, e));
  EXPECT_FALSE(UnpackWork(std::vector<char>(sizeof(WorkHeader) - 1), h, i, r, e));
  // Counts too large to be real are refused before anything is allocated for them.
  std::vector<char> huge = good;
  WorkHeader lie{1, 1, TraceKind::kIntersect, uint64_t{1} << 62, 2};
  std::memcpy(huge.data(), &lie, sizeof lie);
  EXPECT_FALSE(UnpackWork(huge, h, i, r, e));
  lie = {1, 1, TraceKind::kIntersect, 2, uint64_t{1} << 62};
  std::memcpy(huge.data(), &lie, sizeof lie);
  EXPECT_FALSE(UnpackWork(huge, h, i, r, e));
}

TEST(RankMessages, AResultMessageRoundTripsAndAShortOneIsRefused) {
  std::vector<TraceResult> results(3);
  for (uint32_t k = 0; k < 3; ++k) {
    results[k].ray_index = 10 + k;
    results[k].cursor = k == 2 ? raycast::kRouteDone : k;
    results[k].visits = k + 1;
    results[k].found = k % 2;
    results[k].hit.t = 1.25 * k;
    results[k].hit.facet = 99 + k;
  }
  const ResultHeader header{5, 2, 0, results.size()};
  const std::vector<char> buffer = Pack(header, std::span<const TraceResult>(results));
  ResultHeader h;
  ASSERT_TRUE(UnpackHeader(buffer, h));
  EXPECT_EQ(h.job, 5u);
  EXPECT_EQ(h.round, 2u);
  EXPECT_EQ(h.count, 3u);
  std::vector<TraceResult> got;
  ASSERT_TRUE(UnpackBody<ResultHeader>(buffer, h.count, got));
  ASSERT_EQ(got.size(), 3u);
  EXPECT_EQ(std::memcmp(got.data(), results.data(), sizeof(TraceResult) * 3), 0);
  EXPECT_FALSE(UnpackBody<ResultHeader>(buffer, h.count + 1, got));
  EXPECT_FALSE(UnpackHeader(std::vector<char>(sizeof(ResultHeader) - 1), h));
}

TEST(RankMessages, ResultsWithCrossingsRoundTripAndAWrongSizeIsRefused) {
  std::vector<TraceResult> results(2);
  results[0].ray_index = 4;
  results[0].found = 2;
  results[1].ray_index = 9;
  results[1].found = 1;
  std::vector<raycast::Crossing> crossings(3);
  for (int k = 0; k < 3; ++k) {
    crossings[k].hit.t = 1.5 + k;
    crossings[k].hit.facet = 70 + k;
    crossings[k].tol = 0.25f;
    crossings[k].edge = k % 2;
  }
  const ResultHeader header{8, 1, 0, results.size(), crossings.size(), 42};
  const std::vector<char> buffer = PackResults(header, results, crossings);
  ResultHeader h;
  std::vector<TraceResult> got;
  std::vector<raycast::Crossing> got_crossings;
  ASSERT_TRUE(UnpackResults(buffer, h, got, got_crossings));
  EXPECT_EQ(h.extra_visits, 42u);
  ASSERT_EQ(got.size(), 2u);
  ASSERT_EQ(got_crossings.size(), 3u);
  EXPECT_EQ(std::memcmp(got_crossings.data(), crossings.data(), sizeof(raycast::Crossing) * 3), 0);
  std::vector<char> shorter(buffer.begin(), buffer.end() - 1);
  EXPECT_FALSE(UnpackResults(shorter, h, got, got_crossings));
}

TEST(RankMessages, FacetWorkRoundTripsItsQueryAndFacets) {
  auto spec = std::make_shared<FacetQuerySpec>();
  spec->rays_per_facet = 32;
  spec->seed = 77;
  spec->sun = {{0.6f, 0.0f, 0.8f}, {0.0f, 0.6f, 0.8f}};
  spec->two_sided = true;
  FacetWork work;
  work.spec = spec;
  work.offset = 1e-4;
  work.facets.resize(3);
  for (int p = 0; p < 3; ++p) {
    work.facets[p].id = 100 + p;
    work.facets[p].first_ray = 34 * p;
    for (int k = 0; k < 9; ++k) work.facets[p].xyz[k] = 5e5 + p + 0.125 * k;
  }
  const std::vector<char> buffer = PackFacetWork(12, 1, work, work.facets);
  UnpackedFacetWork got;
  ASSERT_TRUE(UnpackFacetWork(buffer, got));
  EXPECT_EQ(got.job, 12u);
  EXPECT_EQ(got.round, 1u);
  EXPECT_EQ(got.offset, 1e-4);
  EXPECT_EQ(got.spec->rays_per_facet, 32u);
  EXPECT_EQ(got.spec->seed, 77u);
  EXPECT_TRUE(got.spec->two_sided);
  ASSERT_EQ(got.spec->sun.size(), 2u);
  EXPECT_EQ(got.spec->sun[1][1], 0.6f);
  ASSERT_EQ(got.facets.size(), 3u);
  EXPECT_EQ(std::memcmp(got.facets.data(), work.facets.data(), 3 * sizeof(FacetWorkItem)), 0);
  EXPECT_FALSE(UnpackFacetWork(std::vector<char>(buffer.begin(), buffer.end() - 8), got));
  EXPECT_FALSE(UnpackFacetWork(std::vector<char>(10), got));
}

TEST(TravelMessages, AFirstHopCarriesItemsOnlyAndLaterHopsTheirStates) {
  std::vector<TraceItem> items(3);
  for (uint32_t i = 0; i < 3; ++i) {
    items[i].ray_index = 10 + i;
    items[i].cursor = i;
    items[i].t_best = 1.5 * i;
  }
  std::vector<TravelState> states(3);
  states[2].hops = 4;
  states[2].visits = 9;
  states[2].ranks = 0b101;
  states[2].hit = 1;
  states[2].u = 0.25f;
  TravelHeader header{77, 2, TraceKind::kOccluded, 3, 0, 0, 0};
  std::vector<char> first, later;
  PackTravel(header, items, {}, {}, {}, first);
  EXPECT_EQ(first.size(), sizeof(TravelHeader) + 3 * 72) << "a ray and its index";
  header.with_states = 1;
  PackTravel(header, items, states, {}, {}, later);
  EXPECT_EQ(later.size(), sizeof(TravelHeader) + 3 * (sizeof(TraceItem) + sizeof(TravelState)));

  TravelHeader got;
  std::vector<TraceItem> got_items;
  std::vector<TravelState> got_states;
  std::vector<RouteHint> got_hints;
  std::vector<RouteEntry> got_entries;
  ASSERT_TRUE(UnpackTravel(first, got, got_items, got_states, got_hints, got_entries));
  EXPECT_TRUE(got_hints.empty());
  EXPECT_EQ(got.job, 77u);
  EXPECT_EQ(got.origin, 2);
  EXPECT_EQ(got.kind, TraceKind::kOccluded);
  ASSERT_EQ(got_items.size(), 3u);
  EXPECT_EQ(got_items[2].ray_index, 12u);
  EXPECT_EQ(got_items[2].cursor, 0u) << "a first hop starts at the route's start";
  EXPECT_EQ(got_items[2].t_best, got_items[2].ray.tfar) << "with no hit yet";
  ASSERT_EQ(got_states.size(), 3u);
  EXPECT_EQ(got_states[2].hops, 0) << "a first hop: every state untraced";
  ASSERT_TRUE(UnpackTravel(later, got, got_items, got_states, got_hints, got_entries));
  EXPECT_EQ(std::memcmp(got_items.data(), items.data(), 3 * sizeof(TraceItem)), 0);
  EXPECT_EQ(got_states[2].hops, 4);
  EXPECT_EQ(got_states[2].visits, 9u);
  EXPECT_EQ(got_states[2].ranks, 0b101u);
  EXPECT_EQ(BestHit(got_items[2], got_states[2]).u, 0.25f);
  EXPECT_EQ(BestHit(got_items[2], got_states[2]).t, 3.0);
  later.pop_back();
  EXPECT_FALSE(UnpackTravel(later, got, got_items, got_states, got_hints, got_entries));
  EXPECT_FALSE(
      UnpackTravel(std::vector<char>(5), got, got_items, got_states, got_hints, got_entries));

  // A first hop to a rank on the gateway's host: each ray's run of its route there.
  const std::vector<RouteHint> hints = {{0, 1}, {1, 2}, {3, 1}};
  const std::vector<RouteEntry> entries = {{4, 0, 1}, {5, 0, 1}, {6, 1, 2}, {7, 0, 3}};
  TravelHeader with_runs{77, 2, TraceKind::kIntersect, 3, 0, 1, 4};
  std::vector<char> runs;
  PackTravel(with_runs, items, {}, hints, entries, runs);
  EXPECT_EQ(runs.size(),
            sizeof(TravelHeader) + 3 * (72 + sizeof(RouteHint)) + 4 * sizeof(RouteEntry));
  ASSERT_TRUE(UnpackTravel(runs, got, got_items, got_states, got_hints, got_entries));
  ASSERT_EQ(got_hints.size(), 3u);
  EXPECT_EQ(got_hints[1].count, 2u);
  ASSERT_EQ(got_entries.size(), 4u);
  EXPECT_EQ(got_entries[3].chunk, 7u);
  // A hint past the entries is refused.
  const std::vector<RouteHint> bad = {{0, 1}, {1, 2}, {3, 2}};
  PackTravel(with_runs, items, {}, bad, entries, runs);
  EXPECT_FALSE(UnpackTravel(runs, got, got_items, got_states, got_hints, got_entries));
}

TEST(TravelMessages, AnArrivalCarriesAnswersOrAnOwnersError) {
  std::vector<TraceResult> answers(2);
  answers[1].ray_index = 5;
  answers[1].found = 1;
  answers[1].hit.facet = 123;
  const ArrivalHeader header{9, 0, 3, 2, 2, 0b11};
  ArrivalHeader got;
  std::vector<TraceResult> got_answers;
  std::string text;
  ASSERT_TRUE(UnpackArrival(PackArrival(header, answers), got, got_answers, text));
  EXPECT_EQ(got.max_hops, 3u);
  EXPECT_EQ(got.settled, 2u);
  ASSERT_EQ(got_answers.size(), 2u);
  EXPECT_EQ(got_answers[1].hit.facet, 123u);
  EXPECT_EQ(got_answers[1].found, 1u);
  EXPECT_EQ(got_answers[1].cursor, raycast::kRouteDone);
  EXPECT_EQ(got_answers[0].found, 0u);
  ArrivalHeader failed = header;
  failed.status_code = static_cast<int32_t>(absl::StatusCode::kInternal);
  ASSERT_TRUE(UnpackArrival(PackArrivalError(failed, "rank 1: no"), got, got_answers, text));
  EXPECT_EQ(text, "rank 1: no");
  EXPECT_TRUE(got_answers.empty());
  EXPECT_EQ(got.settled, 2u);
  EXPECT_EQ(PackArrival(header, answers).size(), sizeof(ArrivalHeader) + 2 * 48);
  std::vector<char> short_answer = PackArrival(header, answers);
  short_answer.resize(short_answer.size() - 1);
  EXPECT_FALSE(UnpackArrival(short_answer, got, got_answers, text));
}

}  // namespace
}  // namespace mortar::server
