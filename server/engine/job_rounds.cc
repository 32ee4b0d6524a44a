#include "server/engine/job_rounds.h"

#include <algorithm>

#include "absl/strings/str_cat.h"
#include "server/engine/facet_rounds.h"
#include "server/engine/forwarded_rays.h"
#include "server/engine/ray_answers.h"
#include "server/engine/routed_rounds.h"
#include "server/engine/whole_rounds.h"

namespace mortar::server {

absl::Status Invariant(absl::string_view what) {
  return absl::InternalError(absl::StrCat("internal error: ", what));
}

RoundWork RoundWork::Take(WorkShelf& shelf, size_t items, size_t entries) {
  return RoundWork{shelf.Take<raycast::TraceItem>(items), shelf.Take<raycast::RouteHint>(items),
                   shelf.Take<raycast::RouteEntry>(entries)};
}

RoundWork RoundWork::TakeRoomiest(WorkShelf& shelf) {
  return RoundWork{shelf.TakeRoomiest<raycast::TraceItem>(),
                   shelf.TakeRoomiest<raycast::RouteHint>(),
                   shelf.TakeRoomiest<raycast::RouteEntry>()};
}

void RoundWork::GiveBack(WorkShelf& shelf) {
  shelf.Give(std::move(items));
  shelf.Give(std::move(hints));
  shelf.Give(std::move(entries));
}

size_t RouteSizer::Reserve(size_t rays) const {
  // The mean so far in 1/16 entries a ray, plus half an entry a ray and a little: enough for
  // most batches, and one doubling for the rest.
  const uint64_t per_ray_16 = entries_per_ray_16_.load(std::memory_order_relaxed);
  return static_cast<size_t>((rays * (per_ray_16 + 8)) / 16 + 64);
}

void RouteSizer::Note(size_t rays, size_t entries) {
  if (rays == 0) return;
  const uint64_t seen = (uint64_t{entries} * 16) / rays;
  const uint64_t old = entries_per_ray_16_.load(std::memory_order_relaxed);
  entries_per_ray_16_.store((7 * old + seen) / 8, std::memory_order_relaxed);
}

JobRounds::JobRounds(std::shared_ptr<Job> job, int ranks)
    : job_(std::move(job)), rank_used_(static_cast<size_t>(ranks), 0) {}

void JobRounds::Sent(int rank) {
  ++outstanding;
  rank_used_[rank] = 1;
}

void JobRounds::TracedOn(uint64_t ranks) {
  for (size_t r = 0; r < rank_used_.size(); ++r) {
    if (ranks & (uint64_t{1} << (r % 64))) rank_used_[r] = 1;
  }
}

void JobRounds::Arrive(const Arrival&) { Fail(Invariant("owners' answers for a job of rounds")); }

JobResult JobRounds::TakeResult() {
  ReleaseWork();
  result_.stats.ranks_used =
      static_cast<uint32_t>(std::count(rank_used_.begin(), rank_used_.end(), uint8_t{1}));
  return std::move(result_);
}

bool JobRounds::GivenUp(std::chrono::steady_clock::time_point now) {
  if (job_->abandoned() || !failure_.ok()) return true;
  if (now < job_->deadline()) return false;
  failure_ = absl::DeadlineExceededError(job_->deadline_reason());
  return true;
}

void JobRounds::Fail(absl::Status status) {
  if (failure_.ok()) failure_ = std::move(status);
}

absl::Status JobRounds::FinalStatus() const {
  if (failure_.ok() && job_->abandoned()) return absl::CancelledError("abandoned");
  return failure_;
}

namespace {

template <template <typename> class Rounds>
std::unique_ptr<JobRounds> ForKind(std::shared_ptr<Job> job, const RoundContext& context) {
  switch (job->kind()) {
    case TraceKind::kIntersect:
      return std::make_unique<Rounds<NearestHits>>(std::move(job), context);
    case TraceKind::kOccluded:
      return std::make_unique<Rounds<OcclusionFlags>>(std::move(job), context);
    case TraceKind::kIntersectAll:
      break;
  }
  return std::make_unique<Rounds<CrossingLists>>(std::move(job), context);
}

}  // namespace

std::unique_ptr<JobRounds> MakeJobRounds(std::shared_ptr<Job> job, const RoundContext& context) {
  if (job->ray_source() == RaySource::kMadeByOwners && context.ranks > 1) {
    return std::make_unique<OwnerFacetRounds>(std::move(job), context);
  }
  if (context.ranks == 1) {
    if (context.tracer_takes_whole_rays && job->kind() != TraceKind::kIntersectAll) {
      return std::make_unique<WholeRays>(std::move(job), context);
    }
    return ForKind<OneRankRounds>(std::move(job), context);
  }
  // Several ranks: rays go from owner to owner; IntersectAll's lists go round by round.
  switch (job->kind()) {
    case TraceKind::kIntersect:
      return std::make_unique<ForwardedRays<NearestHits>>(std::move(job), context);
    case TraceKind::kOccluded:
      return std::make_unique<ForwardedRays<OcclusionFlags>>(std::move(job), context);
    default:
      return std::make_unique<RoutedRounds<CrossingLists>>(std::move(job), context);
  }
}

}  // namespace mortar::server
