#include "server/engine/peer_watch.h"

#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"

namespace mortar::server {

PeerWatch::PeerWatch(int rank, std::vector<std::string> hosts, PeerTimes times,
                     Clock::time_point now)
    : rank_(rank),
      hosts_(std::move(hosts)),
      times_(times),
      heard_(hosts_.size(), now),
      next_beat_(now) {}

bool PeerWatch::BeatDue(Clock::time_point now) {
  if (now < next_beat_) return false;
  next_beat_ = now + times_.beat;
  return true;
}

absl::Status PeerWatch::Check(Clock::time_point now) const {
  std::string lost;
  for (size_t r = 0; r < heard_.size(); ++r) {
    if (static_cast<int>(r) == rank_ || now - heard_[r] <= times_.timeout) continue;
    const double silent = std::chrono::duration<double>(now - heard_[r]).count();
    absl::StrAppend(&lost, lost.empty() ? "" : "; ",
                    absl::StrFormat("lost host %s (rank %d): nothing heard from it for %.1f s",
                                    hosts_[r], r, silent));
  }
  if (lost.empty()) return absl::OkStatus();
  const double timeout = std::chrono::duration<double>(times_.timeout).count();
  return absl::UnavailableError(absl::StrFormat("%s (--peer-timeout %g s; seen from rank %d on %s)",
                                                lost, timeout, rank_,
                                                hosts_[static_cast<size_t>(rank_)]));
}

}  // namespace mortar::server
