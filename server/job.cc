#include "server/job.h"

namespace mortar::server {

void Job::Finish(absl::Status status) {
  std::vector<std::function<void()>> callbacks;
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (finished_) return;
    status_ = std::move(status);
    finished_ = true;
    callbacks.swap(on_finish_);
  }
  cv_.notify_all();
  for (std::function<void()>& callback : callbacks) callback();
}

void Job::OnFinish(std::function<void()> callback) {
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (!finished_) {
      on_finish_.push_back(std::move(callback));
      return;
    }
  }
  callback();
}

bool Job::finished() const {
  std::lock_guard<std::mutex> lock(mu_);
  return finished_;
}

bool Job::WaitUntil(std::chrono::steady_clock::time_point until) {
  std::unique_lock<std::mutex> lock(mu_);
  return cv_.wait_until(lock, until, [this] { return finished_; });
}

}  // namespace mortar::server
