#include "server/engine/engine.h"

#include <algorithm>
#include <chrono>
#include <optional>
#include <string>

#include "absl/cleanup/cleanup.h"
#include "absl/strings/str_cat.h"
#include "common/mpi_util.h"
#include "common/status_macros.h"
#include "server/engine/facet_work.h"
#include "spdlog/spdlog.h"

namespace mortar::server {
namespace {

using raycast::Crossing;
using raycast::TraceResult;

// The loop polls MPI with sleeps doubling up to these bounds: the latency a message from another
// rank can wait (local events wake it at once). Open MPI's blocking receive would spin a core
// instead. While this rank has work in flight a message is due soon; with none, a longer sleep
// keeps an idle server off the CPU (5000 polls a second cost 5-6 % of a core on these VMs). A
// one-rank job gets no messages at all, so only local events end its sleep.
constexpr auto kMinSleep = std::chrono::microseconds(10);
constexpr auto kMaxBusySleep = std::chrono::microseconds(200);
constexpr auto kMaxIdleSleep = std::chrono::microseconds(2000);
constexpr auto kMaxAloneSleep = std::chrono::microseconds(100000);

std::vector<uint8_t> SameHost(const std::vector<std::string>& hosts, int rank) {
  std::vector<uint8_t> same(hosts.size());
  for (size_t r = 0; r < hosts.size(); ++r) same[r] = hosts[r] == hosts[static_cast<size_t>(rank)];
  return same;
}

}  // namespace

Engine::Engine(MPI_Comm comm, const raycast::ChunkRouter& router, const raycast::ItemTracer& tracer,
               std::vector<int> owners, tbb::task_arena& arena, uint64_t routing_window,
               PeerTimes peers, std::vector<int> gateways)
    : rank_(CommRank(comm)),
      ranks_(CommSize(comm)),
      owners_(std::move(owners)),
      gateways_(std::move(gateways)),
      gateway_(std::binary_search(gateways_.begin(), gateways_.end(), rank_)),
      hosts_(GatherProcessorNames(comm)),
      same_host_(SameHost(hosts_, rank_)),
      context_{rank_,         ranks_,  &router,    &owners_, tracer.TracesWholeRays(),
               &route_sizer_, &shelf_, &same_host_},
      counters_(rank_, hosts_, std::chrono::steady_clock::now()),
      link_(comm, shelf_, counters_),
      peers_(rank_, hosts_, peers, std::chrono::steady_clock::now()),
      tasks_(rank_, tracer, arena, wakeup_),
      relay_(rank_, tracer, router, owners_),
      window_(routing_window) {}

void Engine::Submit(std::shared_ptr<Job> job) {
  counters_.Accepted(job->ray_count());
  std::unique_ptr<JobRounds> rounds = window_.Admit(MakeJobRounds(std::move(job), context_));
  if (rounds != nullptr) {
    tasks_.Prepare(std::move(rounds));
  } else {
    wakeup_.Notify();  // a job began to wait: the engine thread looks at its deadline
  }
}

void Engine::Prepare(std::vector<std::unique_ptr<JobRounds>> admitted) {
  for (std::unique_ptr<JobRounds>& rounds : admitted) tasks_.Prepare(std::move(rounds));
}

absl::Status Engine::StartRound(JobRounds& rounds) {
  // A job that gave up before its first round (while it waited for the arena) is not traced.
  if (rounds.stats().rounds == 0 && rounds.GivenUp()) {
    Complete(rounds);
    return absl::OkStatus();
  }
  ++rounds.stats().rounds;
  MORTAR_RETURN_IF_ERROR(rounds.SendRound(*this));
  if (rounds.outstanding == 0) Complete(rounds);
  return absl::OkStatus();
}

absl::Status Engine::OnAnswer(uint64_t job_id, uint32_t round, const RoundAnswer& answer) {
  auto it = jobs_.find(job_id);
  if (it == jobs_.end()) return Invariant(absl::StrCat("an answer for unknown job ", job_id));
  JobRounds& rounds = *it->second;
  if (round != rounds.stats().rounds) {
    return Invariant(absl::StrCat("an answer for an old round of job ", job_id));
  }
  --rounds.outstanding;
  if (!answer.status.ok()) rounds.Fail(answer.status);
  rounds.stats().chunk_visits += answer.extra_visits;
  if (rounds.failure().ok() && !rounds.job().abandoned()) rounds.Merge(answer);
  if (rounds.outstanding > 0) return absl::OkStatus();
  const uint64_t going_on = rounds.rays_going_on();
  if (going_on == 0 || !rounds.failure().ok() || rounds.job().abandoned()) {
    Complete(rounds);
    return absl::OkStatus();
  }
  // The rays done in this round leave the window: what it bounds is the work in flight.
  Prepare(window_.Leave(rounds, going_on));
  return StartRound(rounds);
}

void Engine::Complete(JobRounds& rounds) {
  const uint64_t id = rounds.job().id();
  absl::Status status = rounds.FinalStatus();
  // The working set goes now, not with the job: the answer is encoded while the job lives on.
  JobResult result = rounds.TakeResult();
  Prepare(window_.Leave(rounds));
  rounds.job().Finish(std::move(status), std::move(result));
  jobs_.erase(id);  // destroys `rounds`
}

absl::Status Engine::TraceItems(int rank, const WorkHeader& header, RoundWork work) {
  if (rank == rank_) {
    TraceHere(rank_, header, std::move(work));
    return absl::OkStatus();
  }
  counters_.Forwarded(header.count);
  std::vector<char> buffer = link_.TakeBuffer(WorkMessageBytes(header.count, header.entries));
  PackWork(header, work.items, work.hints, work.entries, buffer);
  work.GiveBack(shelf_);
  return link_.Send(rank, kTagWork, std::move(buffer));
}

absl::Status Engine::TraceFacets(int rank, uint64_t job, uint32_t round, const FacetWork& work,
                                 std::vector<FacetWorkItem> facets) {
  if (rank != rank_) {
    counters_.Forwarded(facets.size());
    return link_.Send(rank, kTagFacetWork, PackFacetWork(job, round, work, facets));
  }
  UnpackedFacetWork local;
  local.job = job;
  local.round = round;
  local.spec = std::make_shared<FacetQuerySpec>(*work.spec);
  local.offset = work.offset;
  local.facets = std::move(facets);
  tasks_.TraceFacets(rank_, std::move(local), shelf_.TakeRoomiest<TraceResult>());
  return absl::OkStatus();
}

void Engine::TraceWhole(uint64_t job, uint32_t round, TraceKind kind, std::span<const Ray> rays,
                        std::span<Hit> hits, std::span<uint8_t> occluded) {
  tasks_.TraceWhole(job, round, kind, rays, hits, occluded);
}

void Engine::TraceHere(int reply_to, const WorkHeader& header, RoundWork work) {
  const size_t n = work.items.size();
  // Only IntersectAll's results carry crossings.
  tasks_.TraceItems(
      reply_to, header, std::move(work), shelf_.TakeForOverwrite<TraceResult>(n),
      header.kind == TraceKind::kIntersectAll ? shelf_.Take<Crossing>(n) : std::vector<Crossing>());
}

absl::Status Engine::HandleWork(int source, const std::vector<char>& buffer) {
  WorkHeader header;
  RoundWork work;
  if (UnpackHeader(buffer, header) && header.count <= buffer.size() &&
      header.entries <= buffer.size()) {
    // Unpacking resizes and overwrites them.
    work = RoundWork{shelf_.TakeForOverwrite<raycast::TraceItem>(header.count),
                     shelf_.TakeForOverwrite<raycast::RouteHint>(header.count),
                     shelf_.TakeForOverwrite<raycast::RouteEntry>(header.entries)};
  }
  if (!UnpackWork(buffer, header, work.items, work.hints, work.entries)) {
    work.GiveBack(shelf_);
    return Invariant(
        absl::StrCat("a work message of ", buffer.size(), " bytes from rank ", source));
  }
  TraceHere(source, header, std::move(work));
  return absl::OkStatus();
}

absl::Status Engine::HandleFacetWork(int source, const std::vector<char>& buffer) {
  UnpackedFacetWork work;
  if (!UnpackFacetWork(buffer, work)) {
    return Invariant(
        absl::StrCat("a facet work message of ", buffer.size(), " bytes from rank ", source));
  }
  tasks_.TraceFacets(source, std::move(work), shelf_.TakeRoomiest<TraceResult>());
  return absl::OkStatus();
}

absl::Status Engine::HandleResult(const std::vector<char>& buffer) {
  ResultHeader header;
  if (!UnpackHeader(buffer, header)) return Invariant("a short result message");
  if (header.status_code != 0) {
    const std::string text(buffer.begin() + sizeof(ResultHeader), buffer.end());
    return OnAnswer(
        header.job, header.round,
        RoundAnswer{absl::Status(static_cast<absl::StatusCode>(header.status_code), text)});
  }
  // From the shelf and back to it: the merge reads them and keeps none.
  const bool fits = header.count <= buffer.size() && header.crossings <= buffer.size();
  std::vector<TraceResult> results = shelf_.TakeForOverwrite<TraceResult>(fits ? header.count : 0);
  std::vector<Crossing> crossings = shelf_.TakeForOverwrite<Crossing>(fits ? header.crossings : 0);
  absl::Cleanup give_back = [&] {
    shelf_.Give(std::move(results));
    shelf_.Give(std::move(crossings));
  };
  if (!UnpackResults(buffer, header, results, crossings)) {
    return Invariant(absl::StrCat("a result message of ", buffer.size(), " bytes"));
  }
  return OnAnswer(header.job, header.round,
                  RoundAnswer{absl::OkStatus(), results, crossings, header.extra_visits});
}

absl::Status Engine::HandleHeartbeat(int source, const std::vector<char>& buffer) {
  RankCounts counts;
  if (!UnpackCounts(buffer, counts)) {
    return Invariant(absl::StrCat("a heartbeat of ", buffer.size(), " bytes from rank ", source));
  }
  counters_.Update(source, counts, std::chrono::steady_clock::now());
  return absl::OkStatus();
}

absl::Status Engine::HandleMessage(RankLink::Message& message) {
  switch (message.tag) {
    case kTagWork:
      return HandleWork(message.source, message.bytes);
    case kTagResult:
      return HandleResult(message.bytes);
    case kTagFacetWork:
      return HandleFacetWork(message.source, message.bytes);
    case kTagTravel:
      return HandleTravel(message.source, message.bytes);
    case kTagArrival:
      return HandleArrival(message.source, message.bytes);
    case kTagStop:
      stop_received_ = true;
      return absl::OkStatus();
    case kTagHeartbeat:
      return HandleHeartbeat(message.source, message.bytes);
    case kTagStopRequest:
      spdlog::info("rank {} asks to stop", message.source);
      stop_requested_.store(true);
      return absl::OkStatus();
    case kTagDrain:
      Drain();
      return absl::OkStatus();
    case kTagDrained:
      ++gateways_drained_;
      return absl::OkStatus();
    case kTagReload:
      if (on_reload_) on_reload_();
      return absl::OkStatus();
    default:
      return Invariant(absl::StrCat("a message with tag ", message.tag));
  }
}

absl::StatusOr<bool> Engine::DrainMpi() {
  bool progress = false;
  for (;;) {
    MORTAR_ASSIGN_OR_RETURN(std::optional<RankLink::Message> message, link_.Receive());
    if (!message.has_value()) return progress;
    progress = true;
    peers_.Heard(message->source, std::chrono::steady_clock::now());
    const absl::Status handled = HandleMessage(*message);
    link_.Done(*message);
    MORTAR_RETURN_IF_ERROR(handled);
  }
}

absl::Status Engine::Answer(TaskAnswer& done) {
  absl::Cleanup give_back = [&] {
    done.work.GiveBack(shelf_);
    shelf_.Give(std::move(done.results));
    shelf_.Give(std::move(done.crossings));
  };
  counters_.Traced(done.rays);
  if (done.reply_to == rank_) {
    return OnAnswer(done.job, done.round,
                    RoundAnswer{done.status, done.results, done.crossings, done.extra_visits});
  }
  ResultHeader header{done.job,
                      done.round,
                      static_cast<int32_t>(done.status.code()),
                      done.results.size(),
                      done.crossings.size(),
                      done.extra_visits};
  if (!done.status.ok()) {
    header.count = 0;
    header.crossings = 0;
    const std::string text = absl::StrCat("rank ", rank_, ": ", done.status.message());
    return link_.Send(done.reply_to, kTagResult,
                      Pack(header, std::span<const char>(text.data(), text.size())));
  }
  counters_.Answered(done.results.size());
  std::vector<char> buffer =
      link_.TakeBuffer(ResultMessageBytes(done.results.size(), done.crossings.size()));
  PackResults(header, done.results, done.crossings, buffer);
  return link_.Send(done.reply_to, kTagResult, std::move(buffer));
}

absl::StatusOr<bool> Engine::DrainLocal() {
  // Into members, cleared after: a std::deque allocates even empty, and this runs every turn.
  if (!tasks_.TakeDone(prepared_, answers_, relayed_)) return false;
  absl::Cleanup clear = [&] {
    prepared_.clear();
    answers_.clear();
    relayed_.clear();
  };
  for (std::unique_ptr<JobRounds>& prepared : prepared_) {
    JobRounds& rounds = *prepared;
    jobs_.emplace(rounds.job().id(), std::move(prepared));
    MORTAR_RETURN_IF_ERROR(StartRound(rounds));
  }
  for (TaskAnswer& done : answers_) MORTAR_RETURN_IF_ERROR(Answer(done));
  for (RelayWork& work : relayed_) MORTAR_RETURN_IF_ERROR(Relayed(work));
  return true;
}

void Engine::RequestStop() {
  stop_requested_.store(true);
  wakeup_.Notify();
}

void Engine::Finish() {
  finish_.store(true);
  wakeup_.Notify();
}

void Engine::RequestReload() {
  reload_requested_.store(true);
  wakeup_.Notify();
}

absl::Status Engine::HandleStopRequest() {
  if (!stop_requested_.load() || stop_handled_) return absl::OkStatus();
  stop_handled_ = true;
  if (rank_ != 0) return link_.Send(0, kTagStopRequest, {});
  Drain();
  return SendToOtherGateways(kTagDrain);
}

void Engine::Drain() {
  if (drained_ || !gateway_) return;
  drained_ = true;
  if (on_stop_) on_stop_();
}

absl::Status Engine::ReportDrained() {
  if (rank_ == 0 || !gateway_ || drain_reported_ || !finish_.load() || !Idle()) {
    return absl::OkStatus();
  }
  drain_reported_ = true;
  return link_.Send(0, kTagDrained, {});
}

absl::Status Engine::HandleReloadRequest() {
  if (!reload_requested_.exchange(false)) return absl::OkStatus();
  if (gateway_ && on_reload_) on_reload_();
  return SendToOtherGateways(kTagReload);
}

absl::Status Engine::SendToOthers(MessageTag tag, const std::vector<char>& payload) {
  for (int r = 0; r < ranks_; ++r) {
    if (r != rank_) MORTAR_RETURN_IF_ERROR(link_.Send(r, tag, payload));
  }
  return absl::OkStatus();
}

absl::Status Engine::SendToOtherGateways(MessageTag tag) {
  for (int r : gateways_) {
    if (r != rank_) MORTAR_RETURN_IF_ERROR(link_.Send(r, tag, {}));
  }
  return absl::OkStatus();
}

absl::Status Engine::StopAll() {
  MORTAR_RETURN_IF_ERROR(SendToOthers(kTagStop));
  return link_.FlushSends();
}

void Engine::GiveUp(JobRounds& rounds, absl::Status status) {
  rounds.job().Abandon();
  JobResult so_far;
  so_far.stats = rounds.stats();
  rounds.job().Finish(std::move(status), std::move(so_far));
}

std::chrono::steady_clock::time_point Engine::ExpireLateJobs() {
  const auto now = std::chrono::steady_clock::now();
  auto next = window_.ExpireWaiting(now);
  for (auto& [id, rounds] : jobs_) {
    Job& job = rounds->job();
    if (job.abandoned()) continue;
    if (now < job.deadline()) {
      next = std::min(next, job.deadline());
      continue;
    }
    GiveUp(*rounds, absl::DeadlineExceededError(job.deadline_reason()));
  }
  return next;
}

absl::Status Engine::WatchPeers() {
  if (ranks_ == 1 || stop_received_) return absl::OkStatus();
  const auto now = std::chrono::steady_clock::now();
  if (peers_.BeatDue(now)) {
    MORTAR_RETURN_IF_ERROR(SendToOthers(kTagHeartbeat, PackCounts(counters_.Own())));
  }
  absl::Status alive = peers_.Check(now);
  if (!alive.ok()) FailAll(alive);
  return alive;
}

void Engine::FailAll(const absl::Status& status) {
  window_.FailWaiting(status);
  for (auto& [id, rounds] : jobs_) GiveUp(*rounds, status);
}

bool Engine::Idle() const {
  return jobs_.empty() && window_.waiting() == 0 && tasks_.idle() && !link_.sending();
}

bool Engine::Stopped() const {
  if (rank_ != 0) return stop_received_ && Idle();
  return finish_.load() && gateways_drained_ + 1 == gateways_.size() && Idle();
}

absl::Status Engine::Run() {
  auto sleep = kMinSleep;
  for (;;) {
    MORTAR_ASSIGN_OR_RETURN(bool mpi, DrainMpi());
    MORTAR_RETURN_IF_ERROR(WatchPeers());
    MORTAR_ASSIGN_OR_RETURN(bool local, DrainLocal());
    MORTAR_ASSIGN_OR_RETURN(bool sent, link_.TestSends());
    MORTAR_RETURN_IF_ERROR(HandleStopRequest());
    MORTAR_RETURN_IF_ERROR(HandleReloadRequest());
    MORTAR_RETURN_IF_ERROR(ReportDrained());
    if (Stopped()) break;
    const auto next_deadline = ExpireLateJobs();
    if (mpi || local || sent) {
      sleep = kMinSleep;
      continue;
    }
    const auto until_deadline = next_deadline - std::chrono::steady_clock::now();
    if (until_deadline < sleep) {
      sleep = std::max(std::chrono::duration_cast<std::chrono::microseconds>(until_deadline),
                       std::chrono::microseconds(0));
    }
    wakeup_.SleepFor(sleep);
    const auto bound = ranks_ == 1 ? kMaxAloneSleep : Idle() ? kMaxIdleSleep : kMaxBusySleep;
    // From kMinSleep again after a sleep cut short by a deadline, which may have been 0.
    sleep = std::clamp(sleep * 2, kMinSleep,
                       std::chrono::duration_cast<std::chrono::microseconds>(bound));
  }
  return rank_ == 0 ? StopAll() : absl::OkStatus();
}

}  // namespace mortar::server
