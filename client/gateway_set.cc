#include "client/gateway_set.h"

#include <algorithm>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"

namespace mortar::client {

GatewaySet::GatewaySet(std::vector<std::string> targets) : gateways_(targets.size()) {
  for (size_t i = 0; i < targets.size(); ++i) gateways_[i].target = std::move(targets[i]);
}

std::vector<GatewaySet::Clock::time_point> GatewaySet::DownUntil() const {
  std::vector<Clock::time_point> until(gateways_.size());
  std::lock_guard<std::mutex> lock(mu_);
  for (size_t i = 0; i < gateways_.size(); ++i) until[i] = gateways_[i].down_until;
  return until;
}

// `usable` is called outside mu_: it may read the caller's own state under the caller's lock.
std::optional<size_t> GatewaySet::Pick(const Usable& usable, Clock::time_point now) {
  const size_t n = gateways_.size();
  const size_t start = turn_.fetch_add(1) % n;
  const std::vector<Clock::time_point> until = DownUntil();
  std::optional<size_t> best;
  int64_t best_rays = 0;
  for (size_t k = 0; k < n; ++k) {
    const size_t i = (start + k) % n;
    if (!usable(i, until[i] <= now)) continue;
    const int64_t rays = gateways_[i].rays_in_flight;
    if (!best || rays < best_rays) best = i, best_rays = rays;
  }
  return best;
}

std::optional<size_t> GatewaySet::PickOrProbe(const Usable& usable) {
  const Clock::time_point now = Clock::now();
  if (std::optional<size_t> up = Pick(usable, now)) return up;
  const std::vector<Clock::time_point> until = DownUntil();
  std::optional<size_t> soonest;
  for (size_t i = 0; i < until.size(); ++i) {
    if (usable(i, true) && (!soonest || until[i] < until[*soonest])) soonest = i;
  }
  return soonest;
}

void GatewaySet::MarkDown(size_t i, const absl::Status& why, Clock::time_point now) {
  std::lock_guard<std::mutex> lock(mu_);
  Gateway& g = gateways_[i];
  g.rest = g.rest == Clock::duration::zero() ? Clock::duration(kFirstRest)
                                             : std::min<Clock::duration>(2 * g.rest, kLastRest);
  g.down_until = now + g.rest;
  g.last_error = absl::StrCat(absl::StatusCodeToString(why.code()), ": ", why.message());
}

void GatewaySet::MarkUp(size_t i) {
  std::lock_guard<std::mutex> lock(mu_);
  gateways_[i].down_until = {};
  gateways_[i].rest = Clock::duration::zero();
}

bool GatewaySet::IsUp(size_t i, Clock::time_point now) const {
  std::lock_guard<std::mutex> lock(mu_);
  return gateways_[i].down_until <= now;
}

absl::Status GatewaySet::NoneUp(const std::string& what, Clock::time_point now) const {
  std::string list;
  std::lock_guard<std::mutex> lock(mu_);
  for (const Gateway& g : gateways_) {
    absl::StrAppend(&list, list.empty() ? "" : "; ", g.target, " (",
                    g.last_error.empty() ? "no error seen" : g.last_error);
    if (g.down_until > now) {
      absl::StrAppend(&list,
                      absl::StrFormat(", resting %.1f s more",
                                      std::chrono::duration<double>(g.down_until - now).count()));
    }
    absl::StrAppend(&list, ")");
  }
  return absl::UnavailableError(
      absl::StrCat(what, ": no gateway of ", gateways_.size(), " is up: ", list));
}

}  // namespace mortar::client
