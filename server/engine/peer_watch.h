// Whether every other rank is still there. MPI over TCP notices a host that is gone (its link
// down, the machine off) only after minutes of retries, and meanwhile the rays routed to it, and
// every call waiting on them, wait too. So each rank's engine sends every other rank a heartbeat
// every `beat` and counts any message from a rank as word from it; a rank not heard from for
// `timeout` is lost. The engine then fails with UNAVAILABLE naming it and its host, and the
// daemon ends the job, so that its supervisor can start it again on the hosts left
// (docs/operations.md, Faults survived). Engine thread only.
#pragma once

#include <chrono>
#include <string>
#include <vector>

#include "absl/status/status.h"

namespace mortar::server {

struct PeerTimes {
  std::chrono::steady_clock::duration beat = std::chrono::milliseconds(500);
  std::chrono::steady_clock::duration timeout = std::chrono::seconds(5);
};

class PeerWatch {
 public:
  using Clock = std::chrono::steady_clock;

  // `hosts[r]`: rank r's host name (the messages' words); every rank counts as heard at `now`.
  PeerWatch(int rank, std::vector<std::string> hosts, PeerTimes times, Clock::time_point now);

  // Something came from `rank` at `now`.
  void Heard(int rank, Clock::time_point now) { heard_[static_cast<size_t>(rank)] = now; }
  // Whether this rank's heartbeats are due at `now`; the next are due one beat later.
  bool BeatDue(Clock::time_point now);
  // OK while every other rank was heard from within the timeout; else UNAVAILABLE naming the
  // ranks not heard from, their hosts and for how long ("lost host H (rank r): ...").
  absl::Status Check(Clock::time_point now) const;

 private:
  const int rank_;
  const std::vector<std::string> hosts_;
  const PeerTimes times_;
  std::vector<Clock::time_point> heard_;
  Clock::time_point next_beat_;
};

}  // namespace mortar::server
