// Intersect and Occluded at np > 1: rays that go from owner to owner (ray_relay.h). The gateway
// routes each ray once, only to find its first chunk, and sends it to that chunk's owner; owners
// pass it on among themselves, and the owner that finishes it answers here. So a ray costs the
// gateway one message out and one answer back, however many owners it visits, and no rank is the
// hub of every round (the routed rounds of routed_rounds.h still serve IntersectAll). The answer
// merges by the same rule as the rounds', so the bits are the same; `outstanding` counts the rays
// still out.
#pragma once

#include <cstdint>
#include <memory>
#include <vector>

#include "server/engine/job_rounds.h"

namespace mortar::server {

template <typename Answers>
class ForwardedRays final : public JobRounds {
 public:
  ForwardedRays(std::shared_ptr<Job> job, const RoundContext& context);
  void Prepare() override;
  absl::Status SendRound(RoundSink& sink) override;
  // Unused: answers come as arrivals.
  void Merge(const RoundAnswer&) override {}
  uint64_t rays_going_on() const override { return 0; }

  void Arrive(const Arrival& arrival) override;

 private:
  void ReleaseWork() override;

  const RoundContext context_;
  Answers answers_;
  std::vector<RoundWork> first_hops_;  // per rank
};

}  // namespace mortar::server
