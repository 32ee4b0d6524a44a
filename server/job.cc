#include "server/job.h"

namespace mortar::server {

void Job::Finish(absl::Status status) {
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (finished_) return;
    status_ = std::move(status);
    finished_ = true;
  }
  cv_.notify_all();
}

bool Job::WaitUntil(std::chrono::steady_clock::time_point until) {
  std::unique_lock<std::mutex> lock(mu_);
  return cv_.wait_until(lock, until, [this] { return finished_; });
}

}  // namespace mortar::server
