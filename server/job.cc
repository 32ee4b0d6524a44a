#include "server/job.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>

namespace mortar::server {
namespace {

// Rays one task of MakeRays writes.
constexpr size_t kMakeBlock = 4096;

}  // namespace

void Job::MakeRays() {
  if (!make_) return;
  const size_t n = rays_.size();
  tbb::parallel_for(tbb::blocked_range<size_t>(0, (n + kMakeBlock - 1) / kMakeBlock, 1),
                    [&](const tbb::blocked_range<size_t>& range) {
                      for (size_t b = range.begin(); b != range.end(); ++b) {
                        const size_t first = b * kMakeBlock;
                        make_(first, std::min(kMakeBlock, n - first), rays_.data() + first);
                      }
                    });
  make_ = nullptr;
}

const Ray& Job::MakeRayAt(size_t i) {
  if (make_) make_(i, 1, rays_.data() + i);
  return rays_[i];
}

void Job::ReleaseRouting() {
  route_begin = {};
  routes = {};
  next_round = {};
  next_hints = {};
  next_entries = {};
  route_at = {};
}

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
