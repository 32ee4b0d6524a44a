#include "server/engine/peer_watch.h"

#include <gtest/gtest.h>

#include <chrono>
#include <string>

namespace mortar::server {
namespace {

using Clock = std::chrono::steady_clock;
using std::chrono::milliseconds;

const PeerTimes kTimes{milliseconds(100), milliseconds(1000)};

TEST(PeerWatch, EveryRankCountsAsHeardAtTheStart) {
  const Clock::time_point t0 = Clock::now();
  const PeerWatch watch(0, {"a", "b", "c"}, kTimes, t0);
  EXPECT_TRUE(watch.Check(t0 + milliseconds(1000)).ok());
  EXPECT_FALSE(watch.Check(t0 + milliseconds(1001)).ok());
}

TEST(PeerWatch, ARankSilentPastTheTimeoutIsLostByNameAndHost) {
  const Clock::time_point t0 = Clock::now();
  PeerWatch watch(1, {"h1", "h2", "h3"}, kTimes, t0);
  watch.Heard(0, t0 + milliseconds(900));
  const absl::Status st = watch.Check(t0 + milliseconds(1500));
  EXPECT_EQ(st.code(), absl::StatusCode::kUnavailable);
  const std::string said(st.message());
  EXPECT_NE(said.find("lost host h3 (rank 2): nothing heard from it for 1.5 s"), std::string::npos)
      << said;
  EXPECT_EQ(said.find("rank 0)"), std::string::npos) << "rank 0 was heard: " << said;
  EXPECT_EQ(said.find("(rank 1)"), std::string::npos) << "a rank never waits on itself: " << said;
  EXPECT_NE(said.find("seen from rank 1 on h2"), std::string::npos) << said;
  watch.Heard(2, t0 + milliseconds(1500));
  EXPECT_TRUE(watch.Check(t0 + milliseconds(1600)).ok()) << "heard again";
}

TEST(PeerWatch, EveryRankLostIsNamed) {
  const Clock::time_point t0 = Clock::now();
  const PeerWatch watch(2, {"h1", "h2", "h3"}, kTimes, t0);
  const std::string said(watch.Check(t0 + milliseconds(2000)).message());
  EXPECT_NE(said.find("lost host h1 (rank 0)"), std::string::npos) << said;
  EXPECT_NE(said.find("lost host h2 (rank 1)"), std::string::npos) << said;
}

TEST(PeerWatch, BeatsAreDueOnceABeat) {
  const Clock::time_point t0 = Clock::now();
  PeerWatch watch(0, {"a", "b"}, kTimes, t0);
  EXPECT_TRUE(watch.BeatDue(t0)) << "the first at once";
  EXPECT_FALSE(watch.BeatDue(t0 + milliseconds(99)));
  EXPECT_TRUE(watch.BeatDue(t0 + milliseconds(100)));
  EXPECT_FALSE(watch.BeatDue(t0 + milliseconds(150)));
  EXPECT_TRUE(watch.BeatDue(t0 + milliseconds(450))) << "late, then one beat after that";
  EXPECT_FALSE(watch.BeatDue(t0 + milliseconds(549)));
}

}  // namespace
}  // namespace mortar::server
