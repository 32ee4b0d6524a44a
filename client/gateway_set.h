// The gateways a client may send to, and what it knows of each: rays in flight and whether it
// is resting after UNAVAILABLE. Every gateway gives the same answer to any call, so a client
// sends each call (or streamed message) to the least loaded one that is up. gRPC's own
// round_robin balances calls, not rays, and cannot move a stream's unanswered messages, hence
// this.
#pragma once

#include <atomic>
#include <chrono>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/status.h"

namespace mortar::client {

class GatewaySet {
 public:
  using Clock = std::chrono::steady_clock;
  // How long a gateway rests after UNAVAILABLE: doubling from the first to the last on each
  // failure in a row, back to the first once it answers. The first is no shorter than the
  // channels' longest reconnect backoff (client/connect.cc): a call sent to a channel still in
  // backoff waits for its next connection attempt (a second, measured), one after the rest
  // finds that attempt made.
  static constexpr std::chrono::milliseconds kFirstRest{1000}, kLastRest{8000};

  explicit GatewaySet(std::vector<std::string> targets);

  size_t size() const { return gateways_.size(); }
  const std::string& target(size_t i) const { return gateways_[i].target; }

  // Whether gateway i may take a call or message, `up` saying whether it is out of its rest (a
  // caller may count a gateway up whose stream it has open).
  using Usable = std::function<bool(size_t i, bool up)>;
  // The usable gateway with the fewest rays in flight, ties taken in turn; nullopt when none is.
  std::optional<size_t> Pick(const Usable& usable, Clock::time_point now);
  std::optional<size_t> Pick(const Usable& usable) { return Pick(usable, Clock::now()); }
  // Pick, else the one whose rest ends first among those that would be usable were they up: a
  // call that starts with every gateway resting asks one rather than fail without asking any.
  std::optional<size_t> PickOrProbe(const Usable& usable);

  void AddRays(size_t i, int64_t rays) { gateways_[i].rays_in_flight += rays; }
  int64_t rays_in_flight(size_t i) const { return gateways_[i].rays_in_flight; }

  // `why` (UNAVAILABLE) rests the gateway; an answer ends its rest and resets the doubling.
  void MarkDown(size_t i, const absl::Status& why, Clock::time_point now = Clock::now());
  void MarkUp(size_t i);
  bool IsUp(size_t i, Clock::time_point now = Clock::now()) const;

  // UNAVAILABLE naming every gateway and the last error it gave ("what" names the call).
  absl::Status NoneUp(const std::string& what, Clock::time_point now = Clock::now()) const;

 private:
  std::vector<Clock::time_point> DownUntil() const;

  struct Gateway {
    std::string target;
    std::atomic<int64_t> rays_in_flight{0};
    // Under mu_:
    Clock::time_point down_until{};
    Clock::duration rest{};  // the next rest; zero until the first failure
    std::string last_error;
  };

  mutable std::mutex mu_;
  std::vector<Gateway> gateways_;  // never resized: the atomics stay put
  std::atomic<size_t> turn_{0};    // where the next tie-break starts
};

}  // namespace mortar::client
