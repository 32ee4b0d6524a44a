#include "server/service/ray_service.h"

#include <chrono>
#include <deque>
#include <optional>
#include <thread>

#include "absl/strings/str_cat.h"
#include "common/status_macros.h"
#include "server/engine/facet_work.h"
#include "server/service/batch_codec.h"
#include "server/service/camera_stream.h"
#include "server/service/facet_query.h"
#include "server/service/facet_reader.h"
#include "server/service/grpc_status.h"
#include "server/service/server_stats.h"

namespace mortar::server {
namespace {

using Clock = std::chrono::steady_clock;
// How often a waiting unary handler looks at its call's cancellation flag.
constexpr auto kPollCancel = std::chrono::milliseconds(20);
// FacetQuery blocks handed to the engine ahead of the one being answered.
constexpr size_t kFacetBlocksInFlight = 4;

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

}  // namespace

RayServiceImpl::RayServiceImpl(const ServerOptions& options)
    : options_(options),
      budget_(options.max_inflight_rays),
      posted_thread_([this] { RunPosted(); }) {}

RayServiceImpl::~RayServiceImpl() {
  {
    std::lock_guard<std::mutex> lock(posted_mu_);
    posted_stop_ = true;
  }
  posted_cv_.notify_one();
  posted_thread_.join();
}

void RayServiceImpl::Post(std::function<void()> work) {
  {
    std::lock_guard<std::mutex> lock(posted_mu_);
    posted_.push_back(std::move(work));
  }
  posted_cv_.notify_one();
}

void RayServiceImpl::RunPosted() {
  std::unique_lock<std::mutex> lock(posted_mu_);
  for (;;) {
    posted_cv_.wait(lock, [this] { return !posted_.empty() || posted_stop_; });
    if (posted_.empty()) return;  // stopping, and nothing left to run
    std::function<void()> work = std::move(posted_.front());
    posted_.pop_front();
    lock.unlock();
    work();
    lock.lock();
  }
}

bool RayServiceImpl::WaitIdle(Clock::time_point until) const {
  while (active_calls_.load() > 0) {
    if (Clock::now() >= until) return false;
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  return true;
}

void RayServiceImpl::SetReady(Engine* engine, v1::SceneInfo info, int rank,
                              std::vector<int> gateways) {
  info_ = std::move(info);
  rank_ = rank;
  gateways_ = std::move(gateways);
  engine_.store(engine);
}

absl::Status RayServiceImpl::Admit() const {
  if (stopping_.load()) return absl::UnavailableError("the server is shutting down");
  if (engine_.load() == nullptr) return absl::UnavailableError("the scene is still loading");
  return absl::OkStatus();
}

absl::Status RayServiceImpl::Await(grpc::ServerContext* context, Job& job) const {
  while (!job.WaitUntil(Clock::now() + kPollCancel)) {
    if (context->IsCancelled()) {
      job.Abandon();
      return absl::CancelledError("the call was cancelled");
    }
  }
  return job.status();
}

template <typename AnswerT>
grpc::Status RayServiceImpl::Unary(grpc::ServerContext* context, TraceKind kind,
                                   const v1::RayBatch& batch, AnswerT* answer) {
  ActiveCall active(active_calls_);
  if (absl::Status st = Admit(); !st.ok()) return ToGrpcStatus(st);
  absl::StatusOr<std::shared_ptr<Job>> job = StartWaiting(kind, batch, *context);
  if (!job.ok()) return ToGrpcStatus(job.status());
  if (*job == nullptr) return grpc::Status::OK;  // an empty batch: an empty answer
  if (absl::Status st = Await(context, **job); !st.ok()) return ToGrpcStatus(st);
  EncodeAnswer(**job, *answer);
  return grpc::Status::OK;
}

grpc::Status RayServiceImpl::Intersect(grpc::ServerContext* context, const v1::RayBatch* request,
                                       v1::HitBatch* response) {
  return Unary(context, TraceKind::kIntersect, *request, response);
}

grpc::Status RayServiceImpl::Occluded(grpc::ServerContext* context, const v1::RayBatch* request,
                                      v1::OcclusionBatch* response) {
  return Unary(context, TraceKind::kOccluded, *request, response);
}

grpc::Status RayServiceImpl::IntersectAll(grpc::ServerContext* context, const v1::RayBatch* request,
                                          v1::MultiHitBatch* response) {
  return Unary(context, TraceKind::kIntersectAll, *request, response);
}

grpc::ServerBidiReactor<v1::RayBatch, v1::MultiHitBatch>* RayServiceImpl::IntersectAllStream(
    grpc::CallbackServerContext* context) {
  return new RayStream<v1::MultiHitBatch>(*this, *context, TraceKind::kIntersectAll);
}

grpc::ServerBidiReactor<v1::RayBatch, v1::HitBatch>* RayServiceImpl::IntersectStream(
    grpc::CallbackServerContext* context) {
  return new RayStream<v1::HitBatch>(*this, *context, TraceKind::kIntersect);
}

grpc::ServerBidiReactor<v1::RayBatch, v1::OcclusionBatch>* RayServiceImpl::OccludedStream(
    grpc::CallbackServerContext* context) {
  return new RayStream<v1::OcclusionBatch>(*this, *context, TraceKind::kOccluded);
}

grpc::ServerWriteReactor<v1::HitBatch>* RayServiceImpl::TraceCamera(
    grpc::CallbackServerContext* context, const v1::CameraRequest* request) {
  return new CameraStream(*this, *context, *request);
}

grpc::Status RayServiceImpl::GetSceneInfo(grpc::ServerContext*, const v1::SceneInfoRequest*,
                                          v1::SceneInfo* response) {
  if (engine_.load() == nullptr) {
    return ToGrpcStatus(absl::UnavailableError("the scene is still loading"));
  }
  *response = info_;
  return grpc::Status::OK;
}

grpc::Status RayServiceImpl::GetStats(grpc::ServerContext*, const v1::StatsRequest*,
                                      v1::ServerStats* response) {
  const Engine* engine = engine_.load();
  if (engine == nullptr) return ToGrpcStatus(absl::UnavailableError("the scene is still loading"));
  *response = MakeServerStats(engine->counters(), rank_, gateways_, Clock::now());
  return grpc::Status::OK;
}

// One FacetQuery call: its request and the blocks handed to the engine ahead of the one being
// answered, oldest first, each with the jobs of its current round.
struct RayServiceImpl::FacetCall {
  struct InFlight {
    std::unique_ptr<FacetAnswer> answer;
    std::vector<FacetAnswer::Round> rounds;
    std::vector<std::shared_ptr<Job>> jobs;  // one a round; null: a round without rays
  };
  std::shared_ptr<const FacetQuerySpec> spec;
  double offset = 0;                  // SceneInfo.mode.self_hit_offset
  std::optional<FacetOwners> owners;  // with several ranks: each facet's owner makes its rays
  std::deque<InFlight> flight;
  std::vector<double> xyz;  // the block being read

  void Abandon() {
    for (InFlight& f : flight) {
      for (const std::shared_ptr<Job>& job : f.jobs) {
        if (job) job->Abandon();
      }
    }
  }
};

absl::StatusOr<std::shared_ptr<Job>> RayServiceImpl::StartFacetJob(
    const FacetAnswer::Round& round, const std::vector<double>& xyz,
    const grpc::ServerContext& context, const FacetCall& call) {
  const FacetBlock& block = *round.block;
  if (block.rays() == 0) return nullptr;
  // A block's rays count against --max-inflight-rays as a batch's do, made on rank 0 or not:
  // rank 0 holds their answers, and at np 1 the rays themselves.
  const Clock::time_point client = ClientDeadline(context);
  RayBudget::Outcome lease =
      budget_.AcquireWaiting(block.rays(), CallDeadline(client, Clock::now()).deadline,
                             [&context] { return context.IsCancelled(); });
  if (!lease.ok()) return lease.status();
  Job::RayMaker make = FacetRayMaker(round.block, round.spec, call.offset);
  const uint64_t id = next_job_.fetch_add(1);
  auto job =
      call.owners
          ? std::make_shared<Job>(id, block.rays(), std::move(make),
                                  MakeFacetWork(round.spec, call.offset, block, xyz, *call.owners))
          : std::make_shared<Job>(id, TraceKind::kOccluded, block.rays(), std::move(make));
  job->HoldLease(*std::move(lease));
  Launch(job, client);
  return job;
}

absl::Status RayServiceImpl::StartFacetBlock(FacetReader& reader, uint64_t done,
                                             const grpc::ServerContext& context, FacetCall& call) {
  const FacetQuerySpec& spec = *call.spec;
  const uint64_t m = std::min(spec.facets_per_message, spec.facets() - done);
  std::vector<uint64_t> ids(m);
  if (spec.by_id) {
    std::copy(spec.ids.begin() + done, spec.ids.begin() + done + m, ids.begin());
    MORTAR_RETURN_IF_ERROR(reader.Read(ids, done, call.xyz));
  } else {
    for (uint64_t i = 0; i < m; ++i) ids[i] = spec.first + done + i;
    MORTAR_RETURN_IF_ERROR(reader.ReadRange(spec.first + done, m, call.xyz));
  }
  FacetCall::InFlight f;
  f.answer = std::make_unique<FacetAnswer>(
      call.spec, MakeFacetBlock(spec, std::move(ids), call.xyz), call.xyz);
  f.rounds.push_back(f.answer->First());
  absl::StatusOr<std::shared_ptr<Job>> job = StartFacetJob(f.rounds[0], call.xyz, context, call);
  if (!job.ok()) return job.status();
  f.jobs.push_back(*std::move(job));
  call.flight.push_back(std::move(f));
  return absl::OkStatus();
}

absl::Status RayServiceImpl::AnswerFacetBlock(grpc::ServerContext* context,
                                              grpc::ServerWriter<v1::FacetValues>* writer,
                                              FacetCall& call) {
  FacetCall::InFlight& front = call.flight.front();
  const uint64_t block_rays = FacetBlockRays(options_);
  while (!front.rounds.empty()) {
    for (size_t k = 0; k < front.rounds.size(); ++k) {
      v1::TraceStats stats;
      if (front.jobs[k] != nullptr) {
        MORTAR_RETURN_IF_ERROR(Await(context, *front.jobs[k]));
        FillStats(*front.jobs[k], stats);
        front.answer->Add(front.rounds[k], front.jobs[k]->result().occluded, stats);
      } else {
        front.answer->Add(front.rounds[k], {}, stats);
      }
    }
    front.jobs.clear();
    front.rounds = front.answer->Next(block_rays);
    for (const FacetAnswer::Round& round : front.rounds) {
      absl::StatusOr<std::shared_ptr<Job>> job = StartFacetJob(round, round.xyz, *context, call);
      if (!job.ok()) return job.status();
      front.jobs.push_back(*std::move(job));
    }
  }
  v1::FacetValues values;
  front.answer->Encode(values);
  call.flight.pop_front();
  if (!writer->Write(values)) return absl::CancelledError("the client went away");
  return absl::OkStatus();
}

absl::Status RayServiceImpl::RunFacetQuery(grpc::ServerContext* context, FacetReader& reader,
                                           grpc::ServerWriter<v1::FacetValues>* writer,
                                           FacetCall& call) {
  const uint64_t total = call.spec->facets(), per = call.spec->facets_per_message;
  for (uint64_t done = 0; done < total; done += per) {
    if (context->IsCancelled()) return absl::CancelledError("the call was cancelled");
    MORTAR_RETURN_IF_ERROR(StartFacetBlock(reader, done, *context, call));
    if (call.flight.size() < kFacetBlocksInFlight) continue;
    MORTAR_RETURN_IF_ERROR(AnswerFacetBlock(context, writer, call));
  }
  while (!call.flight.empty()) MORTAR_RETURN_IF_ERROR(AnswerFacetBlock(context, writer, call));
  return absl::OkStatus();
}

grpc::Status RayServiceImpl::FacetQuery(grpc::ServerContext* context,
                                        const v1::FacetQueryRequest* request,
                                        grpc::ServerWriter<v1::FacetValues>* writer) {
  ActiveCall active(active_calls_);
  if (absl::Status s = Admit(); !s.ok()) return ToGrpcStatus(s);
  absl::StatusOr<FacetReader> reader = FacetReader::Open(options_.mesh_path);
  if (!reader.ok()) return ToGrpcStatus(reader.status());
  absl::StatusOr<FacetQuerySpec> decoded =
      DecodeFacetQuery(*request, reader->facet_count(), options_);
  if (!decoded.ok()) return ToGrpcStatus(decoded.status());
  FacetCall call;
  call.spec = std::make_shared<const FacetQuerySpec>(std::move(*decoded));
  call.offset = info_.mode().self_hit_offset();
  if (info_.ranks() > 1) call.owners = FacetOwnersOf(info_);
  const absl::Status status = RunFacetQuery(context, *reader, writer, call);
  if (!status.ok()) call.Abandon();
  return ToGrpcStatus(status);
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
