#include "server/heap_trimmer.h"

#include <malloc.h>

#include <algorithm>
#include <chrono>

#include "common/process_memory.h"
#include "spdlog/spdlog.h"

namespace mortar::server {

HeapTrimmer::HeapTrimmer(double interval_seconds, uint64_t base_bytes) : base_(base_bytes) {
  if (interval_seconds > 0)
    thread_ = std::thread([this, interval_seconds] { Loop(interval_seconds); });
}

HeapTrimmer::~HeapTrimmer() {
  {
    std::lock_guard<std::mutex> lock(mu_);
    stop_ = true;
  }
  cv_.notify_all();
  if (thread_.joinable()) thread_.join();
}

HeapFigures ReadHeapFigures() {
  const struct mallinfo2 heap = mallinfo2();
  HeapFigures f;
  f.free_bytes = heap.fordblks;
  f.in_use_bytes = heap.uordblks + heap.hblkhd;
  f.resident_bytes = CurrentRssBytes();
  f.base_bytes = f.resident_bytes > f.in_use_bytes ? f.resident_bytes - f.in_use_bytes : 0;
  return f;
}

bool WorthTrimming(const HeapFigures& f) {
  return f.resident_bytes > f.base_bytes + f.in_use_bytes + kTrimSlackBytes &&
         f.free_bytes > f.in_use_bytes + kTrimSlackBytes;
}

uint64_t HeapTrimmer::checks() const {
  std::lock_guard<std::mutex> lock(mu_);
  return checks_;
}

uint64_t HeapTrimmer::trims() const {
  std::lock_guard<std::mutex> lock(mu_);
  return trims_;
}

HeapFigures HeapTrimmer::last() const {
  std::lock_guard<std::mutex> lock(mu_);
  return last_;
}

uint64_t HeapTrimmer::released_bytes() const {
  std::lock_guard<std::mutex> lock(mu_);
  return released_;
}

void HeapTrimmer::Loop(double interval_seconds) {
  const auto interval = std::chrono::duration_cast<std::chrono::steady_clock::duration>(
      std::chrono::duration<double>(interval_seconds));
  constexpr double kMiB = 1048576.0;
  auto next_report = std::chrono::steady_clock::now() + std::chrono::minutes(1);
  std::unique_lock<std::mutex> lock(mu_);
  while (!cv_.wait_for(lock, interval, [this] { return stop_; })) {
    lock.unlock();
    HeapFigures f = ReadHeapFigures();
    f.base_bytes = base_;
    const bool trim = WorthTrimming(f);
    uint64_t after = f.resident_bytes;
    if (trim) {
      ReleaseFreedMemory();
      after = CurrentRssBytes();
    }
    lock.lock();
    checks_ += 1;
    trims_ += trim ? 1 : 0;
    if (f.resident_bytes > after) released_ += f.resident_bytes - after;
    last_ = f;
    const auto now = std::chrono::steady_clock::now();
    if (trim) {
      spdlog::info(
          "memory   gave back {:.1f} MiB: RSS {:.1f} -> {:.1f} MiB; heap {:.1f} MiB in use, "
          "{:.1f} MiB free",
          (f.resident_bytes - std::min(after, f.resident_bytes)) / kMiB, f.resident_bytes / kMiB,
          after / kMiB, f.in_use_bytes / kMiB, f.free_bytes / kMiB);
    } else if (now >= next_report) {
      spdlog::info("memory   RSS {:.1f} MiB; heap {:.1f} MiB in use, {:.1f} MiB free",
                   f.resident_bytes / kMiB, f.in_use_bytes / kMiB, f.free_bytes / kMiB);
    }
    if (trim || now >= next_report) next_report = now + std::chrono::minutes(10);
  }
}

}  // namespace mortar::server
