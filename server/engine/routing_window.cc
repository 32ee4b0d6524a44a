#include "server/engine/routing_window.h"

#include <algorithm>

namespace mortar::server {
namespace {

constexpr auto kScanEvery = std::chrono::milliseconds(10);  // for abandoned jobs

void FinishGivenUp(std::vector<std::unique_ptr<JobRounds>>& dropped) {
  for (const std::unique_ptr<JobRounds>& rounds : dropped) {
    rounds->job().Finish(rounds->FinalStatus(), rounds->TakeResult());
  }
}

}  // namespace

std::unique_ptr<JobRounds> RoutingWindow::Admit(std::unique_ptr<JobRounds> rounds) {
  if (size_ == 0 || !rounds->routed()) return rounds;
  const uint64_t n = rounds->job().ray_count();
  std::lock_guard<std::mutex> lock(mu_);
  if (!waiting_.empty() || !RoomFor(n)) {
    waiting_.push_back(std::move(rounds));
    waiting_count_.store(waiting_.size());
    rescan_.store(true);  // the engine thread looks at its deadline
    return nullptr;
  }
  held_ += n;
  rounds->window_rays = n;
  return rounds;
}

std::vector<std::unique_ptr<JobRounds>> RoutingWindow::Leave(JobRounds& rounds, uint64_t keep) {
  std::vector<std::unique_ptr<JobRounds>> admitted, dropped;
  if (rounds.window_rays <= keep) return admitted;
  const auto now = std::chrono::steady_clock::now();
  {
    std::lock_guard<std::mutex> lock(mu_);
    held_ -= rounds.window_rays - keep;
    rounds.window_rays = keep;
    while (!waiting_.empty()) {
      std::unique_ptr<JobRounds>& next = waiting_.front();
      if (next->GivenUp(now)) {
        dropped.push_back(std::move(next));
      } else {
        const uint64_t n = next->job().ray_count();
        if (!RoomFor(n)) break;
        held_ += n;
        next->window_rays = n;
        admitted.push_back(std::move(next));
      }
      waiting_.pop_front();
    }
    waiting_count_.store(waiting_.size());
  }
  FinishGivenUp(dropped);
  return admitted;
}

std::chrono::steady_clock::time_point RoutingWindow::ExpireWaiting(
    std::chrono::steady_clock::time_point now) {
  if (waiting_count_.load() == 0) return std::chrono::steady_clock::time_point::max();
  if (now < next_scan_ && now < waiting_deadline_ && !rescan_.load()) {
    return std::min(waiting_deadline_, next_scan_);
  }
  rescan_.store(false);
  std::vector<std::unique_ptr<JobRounds>> dropped;
  waiting_deadline_ = std::chrono::steady_clock::time_point::max();
  {
    std::lock_guard<std::mutex> lock(mu_);
    std::erase_if(waiting_, [&](std::unique_ptr<JobRounds>& rounds) {
      if (!rounds->GivenUp(now)) {
        waiting_deadline_ = std::min(waiting_deadline_, rounds->job().deadline());
        return false;
      }
      dropped.push_back(std::move(rounds));
      return true;
    });
    waiting_count_.store(waiting_.size());
  }
  FinishGivenUp(dropped);
  next_scan_ = now + kScanEvery;
  return std::min(waiting_deadline_, next_scan_);
}

void RoutingWindow::FailWaiting(const absl::Status& status) {
  std::deque<std::unique_ptr<JobRounds>> failed;
  {
    std::lock_guard<std::mutex> lock(mu_);
    failed.swap(waiting_);
    waiting_count_.store(0);
  }
  for (const std::unique_ptr<JobRounds>& rounds : failed) rounds->job().Finish(status);
}

}  // namespace mortar::server
