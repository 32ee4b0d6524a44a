#include "server/engine/routed_rounds.h"

#include <algorithm>

#include "common/check.h"
#include "server/engine/ray_answers.h"
#include "server/engine/route_rays.h"

namespace mortar::server {
namespace {

using raycast::RouteEntry;
using raycast::TraceItem;
using raycast::TraceResult;

WorkHeader RoundHeader(const Job& job, uint32_t round) {
  return WorkHeader{job.id(), round, job.kind(), 0, 0, job.capacity()};
}

constexpr absl::string_view kStranger = "a rank answered for a ray it was not sent";

}  // namespace

template <typename Answers>
OneRankRounds<Answers>::OneRankRounds(std::shared_ptr<Job> job, const RoundContext& context)
    : JobRounds(job, context.ranks), shelf_(*context.shelf), answers_(result_, *job) {}

template <typename Answers>
void OneRankRounds<Answers>::Prepare() {
  // A call that gave up or ran out of time while its job queued for the arena (as the soak's calls
  // with a 2 ms deadline do) is neither made nor traced: the engine completes it.
  if (GivenUp()) return;
  job().MakeRays();
  const std::span<const Ray> rays = job().rays();
  answers_.Start(rays.size());
  work_ = RoundWork::Take(shelf_, rays.size(), 0);
  work_.items.reserve(rays.size());
  for (size_t i = 0; i < rays.size(); ++i)
    work_.items.push_back(raycast::FirstItem(rays[i], static_cast<uint32_t>(i)));
}

template <typename Answers>
absl::Status OneRankRounds<Answers>::SendRound(RoundSink& sink) {
  if (work_.items.empty()) return absl::OkStatus();
  Sent(0);
  WorkHeader header = RoundHeader(job(), stats().rounds);
  header.count = work_.items.size();
  return sink.TraceItems(0, header, std::move(work_));
}

template <typename Answers>
void OneRankRounds<Answers>::Merge(const RoundAnswer& answer) {
  const std::span<const Ray> rays = job().rays();
  const raycast::Crossing* next = answer.crossings.data();
  const raycast::Crossing* const end = next + answer.crossings.size();
  for (const TraceResult& r : answer.results) {
    // The tracer held every chunk: a ray it answers is done.
    if (r.ray_index >= rays.size() || r.cursor != raycast::kRouteDone ||
        !answers_.Fits(r, static_cast<size_t>(end - next))) {
      Fail(Invariant(kStranger));
      return;
    }
    stats().chunk_visits += r.visits;
    answers_.Merge(r.ray_index, r, rays[r.ray_index], next);
  }
}

template <typename Answers>
void OneRankRounds<Answers>::ReleaseWork() {
  work_.GiveBack(shelf_);
}

template <typename Answers>
RoutedRounds<Answers>::RoutedRounds(std::shared_ptr<Job> job, const RoundContext& context)
    : JobRounds(job, context.ranks),
      context_(context),
      answers_(result_, *job),
      next_(context.ranks, *context.owners, *context.shelf) {}

template <typename Answers>
void RoutedRounds<Answers>::Prepare() {
  if (GivenUp()) return;  // as OneRankRounds
  job().MakeRays();
  answers_.Start(job().ray_count());
  Route();
  LayOutFirstRound();
}

template <typename Answers>
void RoutedRounds<Answers>::Route() {
  RayRoutes routed = RouteRays(job().rays(), context_);
  route_begin_ = std::move(routed.begin);
  routes_ = std::move(routed.entries);
  stats().chunk_candidates = routes_.size();
}

template <typename Answers>
void RoutedRounds<Answers>::LayOutFirstRound() {
  const std::span<const Ray> rays = job().rays();
  const size_t n = rays.size();
  const int ranks = context_.ranks;
  // Each owner's first round sized exactly, as Queue will fill it: push_back's growth would hold
  // up to twice the items (and three times while it moves them), and these are the biggest
  // arrays rank 0 holds for a job.
  std::vector<size_t> items(ranks, 0), entries(ranks, 0);
  for (size_t i = 0; i < n; ++i) {
    const uint32_t begin = route_begin_[i], end = route_begin_[i + 1];
    if (begin == end) continue;
    const int owner = next_.OwnerOf(routes_[begin]);
    ++items[owner];
    entries[owner] += next_.OwnerRunEnd(routes_, begin, end, owner) - begin;
  }
  for (int r = 0; r < ranks; ++r) next_.Reserve(r, items[r], entries[r]);
  const std::span<const RouteEntry> routes(routes_);
  for (size_t i = 0; i < n; ++i) {
    const uint32_t begin = route_begin_[i], end = route_begin_[i + 1];
    if (begin != end)
      next_.Queue(raycast::FirstItem(rays[i], static_cast<uint32_t>(i)),
                  routes.subspan(begin, end - begin));
  }
  for (int r = 0; r < ranks; ++r) {
    MORTAR_DCHECK(next_.items(r) == items[r]);
    MORTAR_DCHECK(next_.entries(r) == entries[r]);
  }
}

template <typename Answers>
absl::Status RoutedRounds<Answers>::SendRound(RoundSink& sink) {
  return next_.Send(RoundHeader(job(), stats().rounds), sink, [this](int rank) { Sent(rank); });
}

template <typename Answers>
void RoutedRounds<Answers>::Merge(const RoundAnswer& answer) {
  const std::span<const Ray> rays = job().rays();
  const std::span<const RouteEntry> routes(routes_);
  const raycast::Crossing* next = answer.crossings.data();
  const raycast::Crossing* const end = next + answer.crossings.size();
  for (const TraceResult& r : answer.results) {
    const uint32_t i = r.ray_index;
    const uint32_t begin = i < rays.size() ? route_begin_[i] : 0;
    const uint32_t size = i < rays.size() ? route_begin_[i + 1] - begin : 0;
    if (i >= rays.size() || (r.cursor != raycast::kRouteDone && r.cursor >= size) ||
        !answers_.Fits(r, static_cast<size_t>(end - next))) {
      Fail(Invariant(kStranger));
      return;
    }
    stats().chunk_visits += r.visits;
    const std::optional<BestSoFar> best = answers_.Merge(i, r, rays[i], next);
    if (!best || r.cursor == raycast::kRouteDone) continue;
    if (!raycast::MayHoldNearer(routes[begin + r.cursor], best->t)) continue;
    next_.Queue(TraceItem{rays[i], i, r.cursor, best->t, best->facet},
                routes.subspan(begin + r.cursor, size - r.cursor));
  }
}

template <typename Answers>
void RoutedRounds<Answers>::ReleaseWork() {
  context_.shelf->Give(std::move(route_begin_));
  context_.shelf->Give(std::move(routes_));
  next_.Release();
}

template class OneRankRounds<NearestHits>;
template class OneRankRounds<OcclusionFlags>;
template class OneRankRounds<CrossingLists>;
template class RoutedRounds<CrossingLists>;

}  // namespace mortar::server
