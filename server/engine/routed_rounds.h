// Jobs traced as items (job_rounds.h), one class per mode and kind (Answers: ray_answers.h).
#pragma once

#include <cstdint>
#include <memory>
#include <vector>

#include "raycast/chunk_router.h"
#include "server/engine/job_rounds.h"
#include "server/engine/next_round.h"

namespace mortar::server {

// One rank with a tracer that takes items: every ray is one item of the only round, and the
// tracer routes it and follows its route to the end (routing it here too would only repeat that
// work, so chunk_candidates stays 0).
template <typename Answers>
class OneRankRounds final : public JobRounds {
 public:
  OneRankRounds(std::shared_ptr<Job> job, const RoundContext& context);
  void Prepare() override;
  absl::Status SendRound(RoundSink& sink) override;
  void Merge(const RoundAnswer& answer) override;
  uint64_t rays_going_on() const override { return 0; }

 private:
  void ReleaseWork() override;

  WorkShelf& shelf_;
  Answers answers_;
  RoundWork work_;  // the round, until it is sent
};

// Several ranks, IntersectAll: the gateway routes every ray through the chunk boxes (in parallel
// blocks) and sends each ray to the owner of its first chunk with its run of the route; the owners'
// answers merge into the job's, and a ray whose next chunk may still hold a nearer hit goes on to
// its owner in the next round. Rays that cross no chunk are finished misses.
template <typename Answers>
class RoutedRounds final : public JobRounds {
 public:
  RoutedRounds(std::shared_ptr<Job> job, const RoundContext& context);
  void Prepare() override;
  absl::Status SendRound(RoundSink& sink) override;
  void Merge(const RoundAnswer& answer) override;
  uint64_t rays_going_on() const override { return next_.rays(); }

 private:
  void Route();
  void LayOutFirstRound();
  void ReleaseWork() override;

  const RoundContext context_;
  Answers answers_;
  // Every ray's chunks in entry order: ray i's are routes_[route_begin_[i], route_begin_[i + 1]).
  std::vector<uint32_t> route_begin_;
  std::vector<raycast::RouteEntry> routes_;
  NextRound next_;
};

}  // namespace mortar::server
