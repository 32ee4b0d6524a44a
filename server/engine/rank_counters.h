// What each rank has done since it started, for operators and benchmarks: the rays it accepted as
// a gateway, traced, sent to other ranks and answered for them, and its MPI traffic, with the part
// that crossed to other hosts. This rank's figures are counted as it goes; the other ranks' come
// with their heartbeats (peer_watch.h), so any rank can report every rank's (GetStats, the
// `memory` and stop log lines) without a collective call.
#pragma once

#include <atomic>
#include <chrono>
#include <cstdint>
#include <mutex>
#include <string>
#include <type_traits>
#include <vector>

namespace mortar::server {

struct RankCounts {
  uint64_t rays_accepted = 0;   // rays of the calls this rank took as a gateway
  uint64_t rays_traced = 0;     // rays traced against this rank's chunks, once a visit
  uint64_t rays_forwarded = 0;  // rays sent to another rank to trace
  uint64_t answers_sent = 0;    // ray answers sent to another rank
  uint64_t messages_sent = 0, bytes_sent = 0;
  uint64_t messages_received = 0, bytes_received = 0;
  uint64_t bytes_sent_off_host = 0, bytes_received_off_host = 0;  // of the bytes above
};
static_assert(std::is_trivially_copyable_v<RankCounts>);

// One rank's figures as reported: its host and how old they are.
struct RankReport {
  int rank = 0;
  std::string host;
  RankCounts counts;
  double age_seconds = 0;
};

class RankCounters {
 public:
  using Clock = std::chrono::steady_clock;

  // `hosts[r]`: rank r's host; messages to and from ranks on other hosts count as off-host.
  RankCounters(int rank, std::vector<std::string> hosts, Clock::time_point now);

  // This rank's. Any thread (relaxed atomics: a figure is a count, never a synchronisation).
  void Accepted(uint64_t rays) { Add(own_.rays_accepted, rays); }
  void Traced(uint64_t rays) { Add(own_.rays_traced, rays); }
  void Forwarded(uint64_t rays) { Add(own_.rays_forwarded, rays); }
  void Answered(uint64_t rays) { Add(own_.answers_sent, rays); }
  void Sent(int dest, size_t bytes);
  void Received(int source, size_t bytes);
  RankCounts Own() const;

  // Another rank's figures, from its heartbeat received at `now`.
  void Update(int rank, const RankCounts& counts, Clock::time_point now);
  // Every rank's, rank order; this rank's are 0 s old, the others' as old as their last word.
  std::vector<RankReport> Report(Clock::time_point now) const;
  double SecondsSinceStart(Clock::time_point now) const;

 private:
  struct Atomics {
    std::atomic<uint64_t> rays_accepted{0}, rays_traced{0}, rays_forwarded{0}, answers_sent{0};
    std::atomic<uint64_t> messages_sent{0}, bytes_sent{0};
    std::atomic<uint64_t> messages_received{0}, bytes_received{0};
    std::atomic<uint64_t> bytes_sent_off_host{0}, bytes_received_off_host{0};
  };
  static void Add(std::atomic<uint64_t>& counter, uint64_t n) {
    counter.fetch_add(n, std::memory_order_relaxed);
  }
  bool OffHost(int rank) const { return hosts_[static_cast<size_t>(rank)] != hosts_[rank_]; }

  const size_t rank_;
  const std::vector<std::string> hosts_;
  const Clock::time_point start_;
  Atomics own_;
  mutable std::mutex mu_;
  std::vector<RankCounts> peers_;         // under mu_
  std::vector<Clock::time_point> heard_;  // under mu_
};

// One line a rank for the log: "rank 1 on mortar-h2: rays accepted 0, traced 52113, ...".
std::vector<std::string> CounterLines(const std::vector<RankReport>& reports);

// A heartbeat's payload: the sender's counts.
std::vector<char> PackCounts(const RankCounts& counts);
// False when the buffer is not one RankCounts.
bool UnpackCounts(const std::vector<char>& buffer, RankCounts& counts);

}  // namespace mortar::server
