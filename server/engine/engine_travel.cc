// The Engine's part in rays that go from owner to owner (forwarded_rays.h, ray_relay.h): first
// hops out of a gateway, the travel messages an owner traces and passes on, and the answers that
// come back to the gateway.
#include <algorithm>
#include <string>

#include "absl/cleanup/cleanup.h"
#include "absl/strings/str_cat.h"
#include "common/status_macros.h"
#include "server/engine/engine.h"

namespace mortar::server {

using raycast::TraceResult;

absl::Status Engine::Travel(int rank, const TravelHeader& header, RoundWork work) {
  const size_t n = work.items.size();
  TravelHeader first = header;
  first.count = n;
  first.with_states = 0;
  first.with_runs = work.hints.empty() ? 0 : 1;
  first.entries = work.entries.size();
  if (rank == rank_) {
    RelayWork relay;
    relay.header = first;
    relay.items = std::move(work.items);
    relay.states.assign(n, TravelState{});
    relay.hints = std::move(work.hints);
    relay.entries = std::move(work.entries);
    tasks_.Relay(relay_, std::move(relay));
    return absl::OkStatus();
  }
  counters_.Forwarded(n);
  std::vector<char> buffer = link_.TakeBuffer(TravelMessageBytes(first));
  PackTravel(first, work.items, {}, work.hints, work.entries, buffer);
  work.GiveBack(shelf_);
  return link_.Send(rank, kTagTravel, std::move(buffer));
}

absl::Status Engine::HandleTravel(int source, const std::vector<char>& buffer) {
  RelayWork work;
  work.items = shelf_.TakeRoomiest<raycast::TraceItem>();
  work.hints = shelf_.TakeRoomiest<raycast::RouteHint>();
  work.entries = shelf_.TakeRoomiest<raycast::RouteEntry>();
  if (!UnpackTravel(buffer, work.header, work.items, work.states, work.hints, work.entries) ||
      work.header.origin < 0 || work.header.origin >= ranks_) {
    shelf_.Give(std::move(work.items));
    shelf_.Give(std::move(work.hints));
    shelf_.Give(std::move(work.entries));
    return Invariant(
        absl::StrCat("a travel message of ", buffer.size(), " bytes from rank ", source));
  }
  tasks_.Relay(relay_, std::move(work));
  return absl::OkStatus();
}

absl::Status Engine::Relayed(RelayWork& work) {
  const size_t n = work.items.size();
  counters_.Traced(n);
  absl::Cleanup give_back = [&] {
    shelf_.Give(std::move(work.items));
    shelf_.Give(std::move(work.results));
    shelf_.Give(std::move(work.answers));
    shelf_.Give(std::move(work.hints));
    shelf_.Give(std::move(work.entries));
  };
  const TravelHeader& h = work.header;
  if (!work.status.ok()) {
    Arrival failed{
        absl::Status(work.status.code(), absl::StrCat("rank ", rank_, ": ", work.status.message())),
        {},
        n};
    return SendArrival(h.origin, h.job, failed);
  }
  std::vector<std::vector<raycast::TraceItem>> items(static_cast<size_t>(ranks_));
  std::vector<std::vector<TravelState>> states(static_cast<size_t>(ranks_));
  // The finished rays' answers move to the front of work.answers, in order.
  size_t done = 0;
  Arrival arrival;
  for (size_t i = 0; i < n; ++i) {
    const int32_t next = work.next[i];
    if (next == kRelayDone) {
      work.answers[done++] = work.answers[i];
      arrival.max_hops = std::max<uint32_t>(arrival.max_hops, work.states[i].hops);
      arrival.ranks |= work.states[i].ranks;
      continue;
    }
    items[static_cast<size_t>(next)].push_back(work.items[i]);
    states[static_cast<size_t>(next)].push_back(work.states[i]);
  }
  for (int r = 0; r < ranks_; ++r) {
    const auto& go = items[static_cast<size_t>(r)];
    if (go.empty()) continue;
    counters_.Forwarded(go.size());
    TravelHeader on{h.job, h.origin, h.kind, go.size(), 1, 0, 0};
    std::vector<char> buffer = link_.TakeBuffer(TravelMessageBytes(on));
    PackTravel(on, go, states[static_cast<size_t>(r)], {}, {}, buffer);
    MORTAR_RETURN_IF_ERROR(link_.Send(r, kTagTravel, std::move(buffer)));
  }
  arrival.answers = std::span<const TraceResult>(work.answers).first(done);
  arrival.settled = done;
  return done > 0 ? SendArrival(h.origin, h.job, arrival) : absl::OkStatus();
}

absl::Status Engine::SendArrival(int origin, uint64_t job, const Arrival& arrival) {
  if (origin == rank_) return OnArrival(job, arrival);
  ArrivalHeader header{job,
                       static_cast<int32_t>(arrival.status.code()),
                       arrival.max_hops,
                       arrival.answers.size(),
                       arrival.settled,
                       arrival.ranks};
  if (!arrival.status.ok()) {
    return link_.Send(origin, kTagArrival,
                      PackArrivalError(header, std::string(arrival.status.message())));
  }
  counters_.Answered(arrival.answers.size());
  return link_.Send(origin, kTagArrival, PackArrival(header, arrival.answers));
}

absl::Status Engine::HandleArrival(int source, const std::vector<char>& buffer) {
  ArrivalHeader header;
  std::vector<TraceResult> answers = shelf_.TakeRoomiest<TraceResult>();
  absl::Cleanup give_back = [&] { shelf_.Give(std::move(answers)); };
  std::string text;
  if (!UnpackArrival(buffer, header, answers, text)) {
    return Invariant(
        absl::StrCat("an arrival message of ", buffer.size(), " bytes from rank ", source));
  }
  const absl::Status status =
      header.status_code == 0
          ? absl::OkStatus()
          : absl::Status(static_cast<absl::StatusCode>(header.status_code), text);
  return OnArrival(header.job,
                   Arrival{status, answers, header.settled, header.max_hops, header.ranks});
}

absl::Status Engine::OnArrival(uint64_t job_id, const Arrival& arrival) {
  auto it = jobs_.find(job_id);
  if (it == jobs_.end()) return Invariant(absl::StrCat("answers for unknown job ", job_id));
  JobRounds& rounds = *it->second;
  if (arrival.settled > static_cast<uint64_t>(rounds.outstanding)) {
    return Invariant(absl::StrCat("more answers than rays out for job ", job_id));
  }
  rounds.Arrive(arrival);
  if (rounds.outstanding == 0) {
    Complete(rounds);
    return absl::OkStatus();
  }
  Prepare(window_.Leave(rounds, static_cast<uint64_t>(rounds.outstanding)));
  return absl::OkStatus();
}

}  // namespace mortar::server
