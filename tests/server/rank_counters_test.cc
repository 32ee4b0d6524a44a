// RankCounters: this rank's counts, the off-host split by host name, the heartbeat payload, and
// the report of every rank with the age of the others' figures.
#include "server/engine/rank_counters.h"

#include <gtest/gtest.h>

namespace mortar::server {
namespace {

using Clock = RankCounters::Clock;

TEST(RankCounters, SplitsMessagesToOtherHostsByHostName) {
  const Clock::time_point t0 = Clock::now();
  RankCounters counters(1, {"h1", "h1", "h2"}, t0);
  counters.Sent(0, 100);     // same host
  counters.Sent(2, 1000);    // another host
  counters.Received(2, 10);  // another host
  counters.Received(0, 1);
  counters.Accepted(7);
  counters.Traced(5);
  counters.Forwarded(3);
  counters.Answered(2);
  const RankCounts c = counters.Own();
  EXPECT_EQ(c.messages_sent, 2u);
  EXPECT_EQ(c.bytes_sent, 1100u);
  EXPECT_EQ(c.bytes_sent_off_host, 1000u);
  EXPECT_EQ(c.messages_received, 2u);
  EXPECT_EQ(c.bytes_received, 11u);
  EXPECT_EQ(c.bytes_received_off_host, 10u);
  EXPECT_EQ(c.rays_accepted, 7u);
  EXPECT_EQ(c.rays_traced, 5u);
  EXPECT_EQ(c.rays_forwarded, 3u);
  EXPECT_EQ(c.answers_sent, 2u);
}

TEST(RankCounters, HeartbeatPayloadRoundTripsAndRefusesOtherSizes) {
  RankCounts sent;
  sent.rays_traced = 42;
  sent.bytes_received_off_host = 1u << 30;
  RankCounts got;
  ASSERT_TRUE(UnpackCounts(PackCounts(sent), got));
  EXPECT_EQ(got.rays_traced, 42u);
  EXPECT_EQ(got.bytes_received_off_host, 1u << 30);
  std::vector<char> short_buffer(sizeof(RankCounts) - 1);
  EXPECT_FALSE(UnpackCounts(short_buffer, got));
  EXPECT_FALSE(UnpackCounts({}, got));
}

TEST(RankCounters, ReportsEveryRankWithTheAgeOfItsLastHeartbeat) {
  const Clock::time_point t0 = Clock::now();
  RankCounters counters(0, {"a", "b", "c"}, t0);
  counters.Traced(9);
  RankCounts peer;
  peer.rays_traced = 11;
  counters.Update(2, peer, t0 + std::chrono::seconds(1));
  const std::vector<RankReport> report = counters.Report(t0 + std::chrono::seconds(3));
  ASSERT_EQ(report.size(), 3u);
  EXPECT_EQ(report[0].host, "a");
  EXPECT_EQ(report[0].counts.rays_traced, 9u);
  EXPECT_DOUBLE_EQ(report[0].age_seconds, 0.0);
  EXPECT_EQ(report[1].counts.rays_traced, 0u) << "never heard: zeros since the start";
  EXPECT_DOUBLE_EQ(report[1].age_seconds, 3.0);
  EXPECT_EQ(report[2].counts.rays_traced, 11u);
  EXPECT_DOUBLE_EQ(report[2].age_seconds, 2.0);
  EXPECT_DOUBLE_EQ(counters.SecondsSinceStart(t0 + std::chrono::seconds(3)), 3.0);
  const std::vector<std::string> lines = CounterLines(report);
  ASSERT_EQ(lines.size(), 3u);
  EXPECT_NE(lines[2].find("rank 2 on c (2.0 s old): rays accepted 0, traced 11"), std::string::npos)
      << lines[2];
}

}  // namespace
}  // namespace mortar::server
