// The routing window: the most rays rank 0 routes and traces at once. A ray rank 0 routes costs
// about 300 bytes while it is traced (route, work item, messages, merge) besides the ray and its
// hit, so the rays being traced at once are bounded: a job waits, in order of submission and
// holding only its rays, until the jobs admitted before it leave room for it (a job larger than
// the window is admitted alone). A job's rays leave the window round by round, as they are done.
// A waiting job past its deadline finishes DEADLINE_EXCEEDED and one abandoned is dropped, neither
// traced at all. Jobs traced whole (one rank, JobRounds::routed() false) route nothing on rank 0
// and do not wait.
#pragma once

#include <atomic>
#include <chrono>
#include <cstdint>
#include <deque>
#include <memory>
#include <mutex>
#include <vector>

#include "absl/status/status.h"
#include "server/engine/job_rounds.h"

namespace mortar::server {

class RoutingWindow {
 public:
  // `rays`: the window's size; 0: no limit.
  explicit RoutingWindow(uint64_t rays) : size_(rays) {}

  // Any thread: `rounds` back when it may be prepared now (it holds its rays of the window), or
  // null when it waits.
  std::unique_ptr<JobRounds> Admit(std::unique_ptr<JobRounds> rounds);
  // Engine thread: the job's rays but `keep` (those going on to its next round) leave the
  // window. Returns the waiting jobs that now fit, to be prepared; those given up meanwhile are
  // finished.
  std::vector<std::unique_ptr<JobRounds>> Leave(JobRounds& rounds, uint64_t keep = 0);
  // Engine thread: finishes the waiting jobs past their deadline or abandoned; returns the
  // nearest deadline of those still waiting (they are looked at again every few milliseconds
  // for abandoned ones, and at once when a job begins to wait).
  std::chrono::steady_clock::time_point ExpireWaiting(std::chrono::steady_clock::time_point now);
  // Engine thread, when the engine fails: every waiting job finishes with `status`, untraced.
  void FailWaiting(const absl::Status& status);
  // Any thread: the jobs waiting; whether one began to wait since ExpireWaiting last looked.
  size_t waiting() const { return waiting_count_.load(); }
  bool rescan_due() const { return rescan_.load(); }

 private:
  // Under mu_: whether `rays` more fit now.
  bool RoomFor(uint64_t rays) const { return held_ == 0 || held_ + rays <= size_; }

  const uint64_t size_;
  mutable std::mutex mu_;
  uint64_t held_ = 0;  // the rays of the jobs admitted and not yet done
  std::deque<std::unique_ptr<JobRounds>> waiting_;
  std::atomic<size_t> waiting_count_{0};
  std::atomic<bool> rescan_{false};
  // Engine thread: ExpireWaiting's nearest deadline of the waiting jobs, and when to look again.
  std::chrono::steady_clock::time_point waiting_deadline_ =
      std::chrono::steady_clock::time_point::max();
  std::chrono::steady_clock::time_point next_scan_{};
};

}  // namespace mortar::server
