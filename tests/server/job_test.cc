#include "server/job.h"

#include <gtest/gtest.h>

#include <chrono>
#include <thread>

namespace mortar::server {
namespace {

using Clock = std::chrono::steady_clock;

TEST(Job, WaitingEndsWhenTheEngineFinishesItFromAnotherThread) {
  Job job(3, TraceKind::kIntersect, UnwrittenVector<Ray>(2));
  EXPECT_EQ(job.id(), 3u);
  EXPECT_EQ(job.rays().size(), 2u);
  EXPECT_FALSE(job.WaitUntil(Clock::now() + std::chrono::milliseconds(10)))
      << "nothing has finished it yet";
  std::thread engine([&] {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
    job.Finish(absl::OkStatus());
  });
  EXPECT_TRUE(job.WaitUntil(Clock::now() + std::chrono::seconds(30)));
  EXPECT_TRUE(job.status().ok());
  engine.join();
}

TEST(Job, TheFirstFinishIsFinal) {
  Job job(1, TraceKind::kOccluded, {});
  job.Finish(absl::CancelledError("abandoned"));
  job.Finish(absl::OkStatus());
  ASSERT_TRUE(job.WaitUntil(Clock::now()));
  EXPECT_EQ(job.status().code(), absl::StatusCode::kCancelled);
}

TEST(Job, AbandonIsSeenByTheEngineSide) {
  Job job(1, TraceKind::kIntersect, {});
  EXPECT_FALSE(job.abandoned());
  job.Abandon();
  EXPECT_TRUE(job.abandoned());
}

}  // namespace
}  // namespace mortar::server
