#include "server/startup/heap_trimmer.h"

#include <malloc.h>

#include <chrono>

#include "common/process_memory.h"
#include "spdlog/spdlog.h"

namespace mortar::server {

HeapTrimmer::HeapTrimmer(double interval_seconds, uint64_t base_bytes, const RayBudget* budget,
                         const RankCounters* counters)
    : base_(base_bytes), budget_(budget), counters_(counters) {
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

HeapTrimmer::Stats HeapTrimmer::stats() const {
  std::lock_guard<std::mutex> lock(mu_);
  return stats_;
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
    const uint64_t gave_back = f.resident_bytes > after ? f.resident_bytes - after : 0;
    const auto now = std::chrono::steady_clock::now();
    const bool report = trim || now >= next_report;
    // Formed only for a check that logs.
    std::string load;
    if (report && budget_ != nullptr) {
      load = fmt::format("; rays in flight {}, at most {} so far", budget_->in_flight(),
                          budget_->peak());
    }
    if (trim) {
      spdlog::info(
          "memory   gave back {:.1f} MiB: RSS {:.1f} -> {:.1f} MiB; heap {:.1f} MiB in use, "
          "{:.1f} MiB free{}",
          gave_back / kMiB, f.resident_bytes / kMiB, after / kMiB, f.in_use_bytes / kMiB,
          f.free_bytes / kMiB, load);
    } else if (report) {
      spdlog::info("memory   RSS {:.1f} MiB; heap {:.1f} MiB in use, {:.1f} MiB free{}",
                   f.resident_bytes / kMiB, f.in_use_bytes / kMiB, f.free_bytes / kMiB, load);
    }
    if (report && counters_ != nullptr) {
      for (const std::string& line : CounterLines(counters_->Report(now))) {
        spdlog::info("counters {}", line);
      }
    }
    if (report) next_report = now + std::chrono::minutes(10);
    lock.lock();
    stats_.checks += 1;
    stats_.trims += trim ? 1 : 0;
    stats_.released_bytes += gave_back;
    stats_.last = f;
  }
}

}  // namespace mortar::server
