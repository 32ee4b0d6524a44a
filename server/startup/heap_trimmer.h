// Gives the heap's free memory back to the kernel (ReleaseFreedMemory: malloc_trim) when it has
// piled up, so that the RSS of a long-running mortard falls back after a burst of load instead of
// staying at the highest peak it ever served. mortard keeps freed blocks rather than unmapping them
// (M_TRIM_THRESHOLD and M_MMAP_THRESHOLD at 1 GiB, tools/mortard.cc), since refaulting a batch's
// pages on every batch cost a fifth of the serving time. So the trimmer looks every interval
// and trims only when the heap holds more than kTrimSlackBytes of free memory that is resident
// (RSS less the heap in use less what was resident outside the heap at start) and its free
// memory (mallinfo2) exceeds what is in use by as much: a steady load keeps its memory and pays
// no page faults, and after a burst at most one refault of the freed memory
// follows. It logs the figures (info) a minute after start, every 10 minutes after that, and at
// each trim: a heap in use that grows is a leak, free memory that grows is the allocator.
#pragma once

#include <condition_variable>
#include <cstdint>
#include <mutex>
#include <thread>

#include "server/engine/rank_counters.h"
#include "server/engine/ray_budget.h"

namespace mortar::server {

inline constexpr uint64_t kTrimSlackBytes = uint64_t{64} << 20;

// What the trimmer sees at a check.
struct HeapFigures {
  uint64_t free_bytes = 0;      // mallinfo2's fordblks
  uint64_t in_use_bytes = 0;    // uordblks + hblkhd (heap or mmap)
  uint64_t resident_bytes = 0;  // CurrentRssBytes()
  uint64_t base_bytes = 0;      // resident outside the heap (code, stacks, Embree's own maps)
};
// The heap's figures now; base_bytes is the RSS less the heap in use (0 if less).
HeapFigures ReadHeapFigures();
// Whether a trim is worth its page faults (the rule above).
bool WorthTrimming(const HeapFigures& f);

class HeapTrimmer {
 public:
  // Looks every `interval_seconds`; 0 or less: never (no thread). `base_bytes`: what is resident
  // outside the heap, by default ReadHeapFigures().base_bytes now. With `budget` (rank 0's), each
  // memory line also gives the rays in flight now and the most so far, the load the heap serves;
  // with `counters`, every rank's counters follow it, a line each.
  explicit HeapTrimmer(double interval_seconds, uint64_t base_bytes = ReadHeapFigures().base_bytes,
                       const RayBudget* budget = nullptr, const RankCounters* counters = nullptr);
  // Stops the thread.
  ~HeapTrimmer();
  HeapTrimmer(const HeapTrimmer&) = delete;
  HeapTrimmer& operator=(const HeapTrimmer&) = delete;

  // What the trimmer has done so far.
  struct Stats {
    uint64_t checks = 0, trims = 0;
    uint64_t released_bytes = 0;  // RSS before less RSS after each trim, summed
    HeapFigures last;             // the figures of the last check (all 0 before the first)
  };
  Stats stats() const;

 private:
  void Loop(double interval_seconds);
  mutable std::mutex mu_;
  std::condition_variable cv_;
  bool stop_ = false;
  const uint64_t base_;
  const RayBudget* const budget_;
  const RankCounters* const counters_;
  Stats stats_;
  std::thread thread_;
};

}  // namespace mortar::server
