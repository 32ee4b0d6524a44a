// FacetQuery at np > 1 (server/engine/facet_work.h, job_rounds.h): round 1 sends each rank the
// facets it owns, which makes their rays and traces them through its own chunks, answering only the
// rays that are occluded or go on into chunks it does not hold. The gateway makes and routes those
// alone, when they first go on, and forwards them as any Occluded ray; every other ray is free.
#pragma once

#include <cstdint>
#include <memory>
#include <utility>
#include <vector>

#include "server/engine/job_rounds.h"
#include "server/engine/next_round.h"

namespace mortar::server {

class OwnerFacetRounds final : public JobRounds {
 public:
  OwnerFacetRounds(std::shared_ptr<Job> job, const RoundContext& context);
  void Prepare() override;
  absl::Status SendRound(RoundSink& sink) override;
  void Merge(const RoundAnswer& answer) override;
  uint64_t rays_going_on() const override { return next_.rays(); }

 private:
  absl::Status SendFacets(RoundSink& sink);
  void ReleaseWork() override;

  const RoundContext context_;
  // The rays routed so far (those the owners passed on): ray i's route is
  // routes_[route_at_[i].first, route_at_[i].second), empty until it is routed.
  std::vector<std::pair<uint32_t, uint32_t>> route_at_;
  std::vector<raycast::RouteEntry> routes_;
  std::vector<raycast::RouteEntry> route_;  // one ray's, as it is routed
  NextRound next_;
};

}  // namespace mortar::server
