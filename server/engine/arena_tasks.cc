#include "server/engine/arena_tasks.h"

#include "absl/strings/str_cat.h"

namespace mortar::server {

void Wakeup::Notify() {
  {
    std::lock_guard<std::mutex> lock(mu_);
    pending_ = true;
  }
  cv_.notify_one();
}

void Wakeup::SleepFor(std::chrono::microseconds timeout) {
  std::unique_lock<std::mutex> lock(mu_);
  cv_.wait_for(lock, timeout, [this] { return pending_; });
  pending_ = false;
}

void ArenaTasks::Prepare(std::unique_ptr<JobRounds> rounds) {
  {
    std::lock_guard<std::mutex> lock(mu_);
    ++preparing_;
  }
  // The task owns the rounds until it queues them (a std::function must be copyable).
  arena_.enqueue([this, raw = rounds.release()] {
    std::unique_ptr<JobRounds> prepared(raw);
    prepared->Prepare();
    {
      std::lock_guard<std::mutex> lock(mu_);
      prepared_.push_back(std::move(prepared));
      --preparing_;
    }
    wakeup_.Notify();
  });
}

void ArenaTasks::Push(TaskAnswer answer) {
  {
    std::lock_guard<std::mutex> lock(mu_);
    answers_.push_back(std::move(answer));
    --tracing_;
  }
  wakeup_.Notify();
}

void ArenaTasks::TraceItems(int reply_to, const WorkHeader& header, RoundWork work,
                            std::vector<raycast::TraceResult> results,
                            std::vector<raycast::Crossing> crossings) {
  {
    std::lock_guard<std::mutex> lock(mu_);
    ++tracing_;
  }
  // The task's answer, arrays included, on the heap: TBB keeps a task's functor const.
  auto answer = std::make_unique<TaskAnswer>(TaskAnswer{reply_to, header.job, header.round,
                                                        absl::OkStatus(), std::move(results),
                                                        std::move(crossings), 0, std::move(work)});
  arena_.enqueue([this, header, answer = std::move(answer)] {
    TaskAnswer& a = *answer;
    const RoundWork& w = a.work;
    a.results.resize(w.items.size());
    a.crossings.clear();
    a.rays = w.items.size();
    switch (header.kind) {
      case TraceKind::kIntersect:
        a.status = tracer_.Intersect(w.items, w.hints, w.entries, a.results);
        break;
      case TraceKind::kOccluded:
        a.status = tracer_.Occluded(w.items, w.hints, w.entries, a.results);
        break;
      case TraceKind::kIntersectAll:
        a.status = tracer_.IntersectCrossings(w.items, w.hints, w.entries, header.capacity,
                                              a.results, a.crossings);
        break;
      default:
        a.status =
            Invariant(absl::StrCat("a work message of kind ", static_cast<int>(header.kind)));
    }
    if (!a.status.ok()) {
      a.results.clear();
      a.crossings.clear();
    }
    Push(std::move(a));
  });
}

void ArenaTasks::TraceFacets(int reply_to, UnpackedFacetWork work,
                             std::vector<raycast::TraceResult> results) {
  {
    std::lock_guard<std::mutex> lock(mu_);
    ++tracing_;
  }
  auto answer = std::make_unique<TaskAnswer>(
      TaskAnswer{reply_to, work.job, work.round, absl::OkStatus(), std::move(results)});
  arena_.enqueue([this, work = std::move(work), answer = std::move(answer)] {
    TaskAnswer& a = *answer;
    a.status = EvaluateFacetWork(tracer_, *work.spec, work.offset, work.facets, a.results,
                                 a.extra_visits, a.rays);
    if (!a.status.ok()) a.results.clear();
    Push(std::move(a));
  });
}

void ArenaTasks::TraceWhole(uint64_t job, uint32_t round, TraceKind kind, std::span<const Ray> rays,
                            std::span<Hit> hits, std::span<uint8_t> occluded) {
  {
    std::lock_guard<std::mutex> lock(mu_);
    ++tracing_;
  }
  arena_.enqueue([this, job, round, kind, rays, hits, occluded] {
    TaskAnswer answer{rank_, job, round, absl::OkStatus()};
    answer.rays = rays.size();
    answer.status = kind == TraceKind::kIntersect
                        ? tracer_.IntersectWholeRays(rays, hits, &answer.extra_visits)
                        : tracer_.OccludedWholeRays(rays, occluded, &answer.extra_visits);
    Push(std::move(answer));
  });
}

void ArenaTasks::Relay(const RayRelay& relay, RelayWork work) {
  {
    std::lock_guard<std::mutex> lock(mu_);
    ++tracing_;
  }
  auto owned = std::make_unique<RelayWork>(std::move(work));
  arena_.enqueue([this, &relay, owned = std::move(owned)] {
    relay.Run(*owned);
    {
      std::lock_guard<std::mutex> lock(mu_);
      relayed_.push_back(std::move(*owned));
      --tracing_;
    }
    wakeup_.Notify();
  });
}

bool ArenaTasks::TakeDone(std::deque<std::unique_ptr<JobRounds>>& prepared,
                          std::deque<TaskAnswer>& answers, std::deque<RelayWork>& relayed) {
  std::lock_guard<std::mutex> lock(mu_);
  prepared.swap(prepared_);
  answers.swap(answers_);
  relayed.swap(relayed_);
  return !prepared.empty() || !answers.empty() || !relayed.empty();
}

bool ArenaTasks::idle() const {
  std::lock_guard<std::mutex> lock(mu_);
  return preparing_ == 0 && tracing_ == 0 && prepared_.empty() && answers_.empty() &&
         relayed_.empty();
}

}  // namespace mortar::server
