#include "server/ray_service.h"

#include <chrono>
#include <condition_variable>
#include <deque>
#include <thread>

#include "absl/strings/str_cat.h"
#include "server/batch_codec.h"
#include "server/facet_reader.h"
#include "server/grpc_status.h"

namespace mortar::server {
namespace {

using Clock = std::chrono::steady_clock;
// How often a waiting handler looks at its call's cancellation flag.
constexpr auto kPollCancel = std::chrono::milliseconds(20);
// How long a stream past its client's deadline waits for gRPC to end the call itself.
constexpr auto kDeadlineGrace = std::chrono::seconds(2);
// Batches a stream may have submitted ahead of the answer being written.
constexpr size_t kStreamAhead = 4;

// Counts a handler as in flight for as long as it runs.
class ActiveCall {
 public:
  explicit ActiveCall(std::atomic<int>& count) : count_(count) { count_.fetch_add(1); }
  ~ActiveCall() { count_.fetch_sub(1); }
  ActiveCall(const ActiveCall&) = delete;
  ActiveCall& operator=(const ActiveCall&) = delete;

 private:
  std::atomic<int>& count_;
};

void FillStats(const Job& job, v1::TraceStats& stats) {
  stats.set_rays(job.rays().size());
  stats.set_chunk_candidates(job.stats.chunk_candidates);
  stats.set_chunk_visits(job.stats.chunk_visits);
  stats.set_rounds(job.stats.rounds);
  stats.set_ranks_used(job.stats.ranks_used);
  stats.set_server_seconds(std::chrono::duration<double>(Clock::now() - job.start()).count());
}

void Answer(const Job& job, v1::HitBatch& out) {
  EncodeHits(job.hits, out);
  FillStats(job, *out.mutable_stats());
}

void Answer(const Job& job, v1::OcclusionBatch& out) {
  EncodeOcclusion(job.occluded, out);
  FillStats(job, *out.mutable_stats());
}

}  // namespace

bool RayServiceImpl::WaitIdle(Clock::time_point until) const {
  while (active_calls_.load() > 0) {
    if (Clock::now() >= until) return false;
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  return true;
}

void RayServiceImpl::SetReady(Engine* engine, v1::SceneInfo info) {
  info_ = std::move(info);
  engine_.store(engine);
}

absl::Status RayServiceImpl::Admit() const {
  if (stopping_.load()) return absl::UnavailableError("the server is shutting down");
  if (engine_.load() == nullptr) return absl::UnavailableError("the scene is still loading");
  return absl::OkStatus();
}

absl::StatusOr<std::shared_ptr<Job>> RayServiceImpl::Start(TraceKind kind,
                                                           const v1::RayBatch& batch) {
  absl::StatusOr<std::vector<Ray>> rays = DecodeRays(batch, options_.max_batch_rays);
  if (!rays.ok()) return rays.status();
  if (rays->empty()) return std::shared_ptr<Job>();
  auto job = std::make_shared<Job>(next_job_.fetch_add(1), kind, std::move(*rays));
  engine_.load()->Submit(job);
  return job;
}

absl::Status RayServiceImpl::Await(grpc::ServerContext* context, Job& job) const {
  const auto now_sys = std::chrono::system_clock::now();
  const auto client_left = context->deadline() - now_sys;
  const auto server_limit = std::chrono::duration_cast<Clock::duration>(
      std::chrono::duration<double>(options_.request_timeout_seconds));
  const bool client_sooner = client_left < server_limit;
  const Clock::time_point deadline =
      Clock::now() +
      (client_sooner ? std::chrono::duration_cast<Clock::duration>(client_left) : server_limit);
  for (;;) {
    if (job.WaitUntil(std::min(Clock::now() + kPollCancel, deadline))) return job.status();
    if (Clock::now() >= deadline) {
      job.Abandon();
      return absl::DeadlineExceededError(
          client_sooner ? std::string("the call's deadline passed before the batch was traced")
                        : absl::StrCat("the batch took longer than the server's --request-timeout"
                                       " of ",
                                       options_.request_timeout_seconds, " s"));
    }
    if (context->IsCancelled()) {
      job.Abandon();
      return absl::CancelledError("the call was cancelled");
    }
  }
}

template <typename AnswerT>
grpc::Status RayServiceImpl::Unary(grpc::ServerContext* context, TraceKind kind,
                                   const v1::RayBatch& batch, AnswerT* answer) {
  ActiveCall active(active_calls_);
  if (absl::Status st = Admit(); !st.ok()) return ToGrpcStatus(st);
  absl::StatusOr<std::shared_ptr<Job>> job = Start(kind, batch);
  if (!job.ok()) return ToGrpcStatus(job.status());
  if (*job == nullptr) return grpc::Status::OK;  // an empty batch: an empty answer
  if (absl::Status st = Await(context, **job); !st.ok()) return ToGrpcStatus(st);
  Answer(**job, *answer);
  return grpc::Status::OK;
}

// A reader thread decodes and submits up to kStreamAhead batches ahead, so the ranks trace the
// next batch while this one's answer is written; answers go out in order.
template <typename AnswerT>
grpc::Status RayServiceImpl::Stream(grpc::ServerContext* context, TraceKind kind,
                                    grpc::ServerReaderWriter<AnswerT, v1::RayBatch>* stream) {
  ActiveCall active(active_calls_);
  if (absl::Status st = Admit(); !st.ok()) return ToGrpcStatus(st);
  struct Entry {
    std::shared_ptr<Job> job;  // null: an empty batch, or the end when `last`
    absl::Status error;
    bool last = false;
  };
  std::mutex mu;
  std::condition_variable cv;
  std::deque<Entry> queue;
  bool reader_done = false, stop = false;
  std::thread reader([&] {
    v1::RayBatch batch;
    for (;;) {
      Entry entry;
      if (!stream->Read(&batch)) {
        entry.last = true;
      } else if (absl::StatusOr<std::shared_ptr<Job>> job = Start(kind, batch); !job.ok()) {
        entry.error = job.status();
      } else {
        entry.job = *job;
      }
      const bool end = entry.last || !entry.error.ok();
      std::unique_lock<std::mutex> lock(mu);
      cv.wait(lock, [&] { return queue.size() < kStreamAhead || stop; });
      if (stop) {
        if (entry.job) entry.job->Abandon();
        break;
      }
      queue.push_back(std::move(entry));
      cv.notify_all();
      if (end) break;
    }
    std::lock_guard<std::mutex> lock(mu);
    reader_done = true;
  });

  absl::Status status;
  for (;;) {
    Entry entry;
    {
      std::unique_lock<std::mutex> lock(mu);
      cv.wait(lock, [&] { return !queue.empty(); });
      entry = std::move(queue.front());
      queue.pop_front();
      cv.notify_all();
    }
    if (entry.last) break;
    if (!entry.error.ok()) {
      status = entry.error;
      break;
    }
    AnswerT answer;
    if (entry.job) {
      status = Await(context, *entry.job);
      if (!status.ok()) break;
      Answer(*entry.job, answer);
    }
    if (!stream->Write(answer)) {
      status = absl::CancelledError("the client went away");
      break;
    }
  }
  bool release_reader = false;
  {
    std::lock_guard<std::mutex> lock(mu);
    stop = true;
    for (Entry& e : queue) {
      if (e.job) e.job->Abandon();
    }
    cv.notify_all();
    release_reader = !reader_done && !status.ok();
  }
  if (release_reader) {
    // A reader still blocked in Read() is released only by the call ending, and a cancel from
    // here reaches the client as CANCELLED whatever we return. Past the client's own deadline
    // gRPC ends the call as DEADLINE_EXCEEDED by itself within moments, so let it.
    if (absl::IsDeadlineExceeded(status) &&
        std::chrono::system_clock::now() >= context->deadline() - kPollCancel) {
      const Clock::time_point until = Clock::now() + kDeadlineGrace;
      while (!context->IsCancelled() && Clock::now() < until) {
        std::this_thread::sleep_for(std::chrono::milliseconds(1));
      }
    }
    if (!context->IsCancelled()) context->TryCancel();
  }
  reader.join();
  return ToGrpcStatus(status);
}

grpc::Status RayServiceImpl::Intersect(grpc::ServerContext* context, const v1::RayBatch* request,
                                       v1::HitBatch* response) {
  return Unary(context, TraceKind::kIntersect, *request, response);
}

grpc::Status RayServiceImpl::Occluded(grpc::ServerContext* context, const v1::RayBatch* request,
                                      v1::OcclusionBatch* response) {
  return Unary(context, TraceKind::kOccluded, *request, response);
}

grpc::Status RayServiceImpl::IntersectStream(
    grpc::ServerContext* context, grpc::ServerReaderWriter<v1::HitBatch, v1::RayBatch>* stream) {
  return Stream(context, TraceKind::kIntersect, stream);
}

grpc::Status RayServiceImpl::OccludedStream(
    grpc::ServerContext* context,
    grpc::ServerReaderWriter<v1::OcclusionBatch, v1::RayBatch>* stream) {
  return Stream(context, TraceKind::kOccluded, stream);
}

grpc::Status RayServiceImpl::GetSceneInfo(grpc::ServerContext*, const v1::SceneInfoRequest*,
                                          v1::SceneInfo* response) {
  if (engine_.load() == nullptr) {
    return ToGrpcStatus(absl::UnavailableError("the scene is still loading"));
  }
  *response = info_;
  return grpc::Status::OK;
}

grpc::Status RayServiceImpl::GetFacets(grpc::ServerContext* context,
                                       const v1::FacetRequest* request,
                                       grpc::ServerWriter<v1::FacetBatch>* writer) {
  ActiveCall active(active_calls_);
  if (absl::Status s = Admit(); !s.ok()) return ToGrpcStatus(s);
  absl::StatusOr<FacetReader> reader = FacetReader::Open(options_.mesh_path);
  if (!reader.ok()) return ToGrpcStatus(reader.status());
  const uint64_t n = reader->facet_count();
  const bool by_id = request->ids_size() > 0;
  const uint64_t first = request->first();
  if (!by_id && first > n) {
    return ToGrpcStatus(absl::InvalidArgumentError(
        absl::StrCat("first facet ", first, " is past the facet count ", n)));
  }
  const uint64_t total = by_id                   ? static_cast<uint64_t>(request->ids_size())
                         : request->count() == 0 ? n - first
                                                 : request->count();
  std::vector<double> xyz;
  for (uint64_t done = 0; done < total; done += kFacetsPerBatch) {
    if (context->IsCancelled()) return ToGrpcStatus(absl::CancelledError("the call was cancelled"));
    const uint64_t m = std::min(kFacetsPerBatch, total - done);
    v1::FacetBatch batch;
    if (by_id) {
      const std::span<const uint64_t> ids(request->ids().data() + done, m);
      if (absl::Status s = reader->Read(ids, done, xyz); !s.ok()) return ToGrpcStatus(s);
      batch.mutable_ids()->Add(ids.begin(), ids.end());
    } else {
      if (absl::Status s = reader->ReadRange(first + done, m, xyz); !s.ok()) return ToGrpcStatus(s);
      for (uint64_t i = 0; i < m; ++i) batch.add_ids(first + done + i);
    }
    batch.mutable_vertices()->Add(xyz.begin(), xyz.end());
    if (!writer->Write(batch)) return ToGrpcStatus(absl::CancelledError("the client went away"));
  }
  return grpc::Status::OK;
}

}  // namespace mortar::server
