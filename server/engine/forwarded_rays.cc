#include "server/engine/forwarded_rays.h"

#include "common/status_macros.h"
#include "server/engine/ray_answers.h"
#include "server/engine/route_rays.h"

namespace mortar::server {
namespace {

using raycast::TraceItem;
using raycast::TraceResult;

constexpr absl::string_view kStranger = "a rank answered for a ray it was not sent";

}  // namespace

template <typename Answers>
ForwardedRays<Answers>::ForwardedRays(std::shared_ptr<Job> job, const RoundContext& context)
    : JobRounds(job, context.ranks), context_(context), answers_(result_, *job) {}

template <typename Answers>
void ForwardedRays<Answers>::Prepare() {
  if (GivenUp()) return;  // as the routed rounds
  job().MakeRays();
  const std::span<const Ray> rays = job().rays();
  answers_.Start(rays.size());
  RayRoutes routes = RouteRays(rays, context_);
  stats().chunk_candidates = routes.entries.size();
  // Each owner's first hop sized exactly: these are the largest arrays the gateway holds.
  const std::vector<int>& owners = *context_.owners;
  const std::vector<uint8_t>& same_host = *context_.same_host;
  const std::span<const raycast::RouteEntry> entries(routes.entries);
  // Ray i's run on its first owner.
  auto run_end = [&](size_t i, int owner) {
    return OwnerRunEnd(entries, routes.begin[i], routes.begin[i + 1], owner, owners);
  };
  std::vector<size_t> counts(static_cast<size_t>(context_.ranks), 0), runs(counts.size(), 0);
  for (size_t i = 0; i < rays.size(); ++i) {
    if (routes.begin[i] == routes.begin[i + 1]) continue;
    const int owner = owners[entries[routes.begin[i]].chunk];
    ++counts[owner];
    if (same_host[owner]) runs[owner] += run_end(i, owner) - routes.begin[i];
  }
  first_hops_.resize(counts.size());
  for (size_t r = 0; r < counts.size(); ++r) {
    first_hops_[r] = RoundWork::Take(*context_.shelf, counts[r], runs[r]);
    first_hops_[r].items.reserve(counts[r]);
    if (same_host[r]) first_hops_[r].hints.reserve(counts[r]);
    first_hops_[r].entries.reserve(runs[r]);
  }
  // Rays that cross no chunk stay the misses Start made them.
  for (size_t i = 0; i < rays.size(); ++i) {
    if (routes.begin[i] == routes.begin[i + 1]) continue;
    const int owner = owners[entries[routes.begin[i]].chunk];
    RoundWork& hop = first_hops_[owner];
    hop.items.push_back(raycast::FirstItem(rays[i], static_cast<uint32_t>(i)));
    if (!same_host[owner]) continue;
    const uint32_t end = run_end(i, owner);
    hop.hints.push_back(
        raycast::RouteHint{static_cast<uint32_t>(hop.entries.size()), end - routes.begin[i]});
    hop.entries.insert(hop.entries.end(), entries.begin() + routes.begin[i], entries.begin() + end);
  }
  context_.shelf->Give(std::move(routes.begin));
  context_.shelf->Give(std::move(routes.entries));
}

template <typename Answers>
absl::Status ForwardedRays<Answers>::SendRound(RoundSink& sink) {
  const TravelHeader header{job().id(), context_.rank, job().kind(), 0, 0, 0};
  for (size_t r = 0; r < first_hops_.size(); ++r) {
    if (first_hops_[r].items.empty()) continue;
    outstanding += static_cast<int>(first_hops_[r].items.size());
    MORTAR_RETURN_IF_ERROR(sink.Travel(static_cast<int>(r), header, std::move(first_hops_[r])));
  }
  return absl::OkStatus();
}

template <typename Answers>
void ForwardedRays<Answers>::Arrive(const Arrival& arrival) {
  outstanding -= static_cast<int>(arrival.settled);
  if (!arrival.status.ok()) Fail(arrival.status);
  TracedOn(arrival.ranks);
  stats().rounds = std::max(stats().rounds, arrival.max_hops);
  if (!failure().ok() || job().abandoned()) return;
  const std::span<const Ray> rays = job().rays();
  const raycast::Crossing* none = nullptr;
  for (const TraceResult& r : arrival.answers) {
    if (r.ray_index >= rays.size() || r.cursor != raycast::kRouteDone) {
      Fail(Invariant(kStranger));
      return;
    }
    stats().chunk_visits += r.visits;
    answers_.Merge(r.ray_index, r, rays[r.ray_index], none);
  }
}

template <typename Answers>
void ForwardedRays<Answers>::ReleaseWork() {
  for (RoundWork& hop : first_hops_) hop.GiveBack(*context_.shelf);
}

template class ForwardedRays<NearestHits>;
template class ForwardedRays<OcclusionFlags>;

}  // namespace mortar::server
