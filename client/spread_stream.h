// One streaming call (IntersectStream, OccludedStream, IntersectAllStream) spread over several
// gateways: a stream to each, opened when it is first given a message. A helper thread packs the
// messages and gives each to the up gateway with the fewest rays in flight that has room
// (max_in_flight unanswered a stream); the calling thread delivers the answers in message order,
// whichever stream brought them. A stream that ends UNAVAILABLE rests its gateway and puts its
// unanswered messages back at the head of the queue, for the other streams: ray queries are
// pure, so sending a message twice is safe. Any other error ends the call, as with one stream.
//
// With one gateway the client uses StreamCall instead: the same messages in the same order on
// one stream, as before there were several.
#pragma once

#include <grpcpp/client_context.h>
#include <grpcpp/support/client_callback.h>

#include <algorithm>
#include <condition_variable>
#include <deque>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/str_cat.h"
#include "client/gateway_pool.h"
#include "client/grpc_status.h"
#include "client/rpc_messages.h"
#include "common/status_macros.h"

namespace mortar::client {

template <typename Answer>
class SpreadStream {
 public:
  using Reactor = grpc::ClientBidiReactor<v1::RayBatch, Answer>;
  // Opens the call on `reactor` (stub.async()->IntersectStream and the like).
  using Opener =
      std::function<void(GatewayPool::Stub& stub, grpc::ClientContext* context, Reactor* reactor)>;

  // `what` names the RPC in the error when no gateway is left.
  SpreadStream(GatewayPool& pool, std::string what, Opener open, int max_in_flight)
      : pool_(pool),
        what_(std::move(what)),
        open_(std::move(open)),
        max_in_flight_(static_cast<size_t>(max_in_flight)),
        window_(static_cast<size_t>(max_in_flight) * pool.size()),
        legs_(pool.size()),
        failed_(pool.size(), false) {}

  // As StreamCall::Run: sends `first`, `second` and the rest of `source`, calls
  // `deliver(answer, MessageInfo)` for each answer in message order on this thread, and returns
  // the first error (of `deliver`, of the source, of a stream, or UNAVAILABLE naming every
  // gateway when none is left to send to).
  template <typename Deliver>
  absl::Status Run(MessageSource& source, MessageSource::Message first,
                   MessageSource::Message second, Deliver& deliver) {
    deadline_ = pool_.CallDeadline();
    {
      std::lock_guard<std::mutex> lock(mu_);
      AddMessage(std::move(first));
      AddMessage(std::move(second));
    }
    std::thread dispatcher([&] { Dispatch(source); });
    absl::Status local = DeliverAll(deliver);
    {
      std::lock_guard<std::mutex> lock(mu_);
      if (!local.ok()) Fail(local);
      finished_ = true;
      for (auto& leg : legs_) {
        if (leg != nullptr) Close(*leg);
      }
    }
    cv_.notify_all();
    dispatcher.join();
    std::unique_lock<std::mutex> lock(mu_);
    cv_.wait(lock, [&] { return LegsDone(); });
    if (!local.ok()) return local;
    if (!source_status_.ok()) return source_status_;
    return error_;
  }

 private:
  // The stream to one gateway; its reactions go to the call, under the call's mutex.
  class Leg final : public Reactor {
   public:
    Leg(SpreadStream& call, size_t g) : call_(call), gateway(g) {}
    void OnWriteDone(bool ok) override { call_.OnWriteDone(*this, ok); }
    void OnReadDone(bool ok) override { call_.OnReadDone(*this, ok); }
    // Under the lock to the end: Run may destroy the call as soon as it sees `done`.
    void OnDone(const grpc::Status& status) override { call_.OnLegDone(*this, status); }

    SpreadStream& call_;
    const size_t gateway;
    grpc::ClientContext context;
    std::deque<uint64_t> unanswered;  // messages given to this stream, in order, not answered
    std::deque<uint64_t> to_write;    // their tail not yet written (the front may be in write)
    std::shared_ptr<const v1::RayBatch> in_write;  // kept alive until its OnWriteDone
    Answer reading;                                // the read in flight fills it
    bool writing = false, write_failed = false, closing = false, writes_done = false;
    bool held = true;  // the hold that lets the dispatcher write from outside reactions
    bool reads_done = false, done = false;
  };

  // A message until it is delivered: its rays for a resend, where it sits, its answer once read.
  struct Slot {
    std::shared_ptr<const v1::RayBatch> batch;
    uint64_t first_ray = 0, rays = 0;
    Answer answer;
    bool answered = false;
  };

  // --- Under mu_ ------------------------------------------------------------------------------
  Slot& slot(uint64_t index) { return slots_[index - delivered_]; }
  MessageInfo Info(uint64_t index) {
    const Slot& s = slot(index);
    return MessageInfo{index, s.first_ray, s.rays};
  }

  // A new message, last in the queue (its index is past every queued one).
  void AddMessage(MessageSource::Message message) {
    Slot s;
    s.batch = std::make_shared<const v1::RayBatch>(std::move(message.batch));
    s.first_ray = next_ray_;
    s.rays = message.rays;
    next_ray_ += message.rays;
    slots_.push_back(std::move(s));
    queue_.push_back(next_index_++);
  }

  bool Alive(const Leg& leg) const { return !leg.reads_done && !leg.done && !leg.closing; }
  // Whether gateway `g` may take a message now: not failed in this call, and with room on its
  // stream, or (no stream yet) out of its rest. An open stream counts whatever the rest: it is
  // the one a probe opened, or another call's failure that this stream has not seen.
  bool Usable(size_t g, bool up) const {
    if (failed_[g]) return false;
    const Leg* leg = legs_[g].get();
    if (leg == nullptr) return up;
    return Alive(*leg) && leg->unanswered.size() < max_in_flight_;
  }
  // Before any stream opened, every gateway resting: one may be asked anyway (PickOrProbe).
  bool MayProbe() const { return opened_ == 0; }
  bool AnyRoom() const {
    for (size_t g = 0; g < legs_.size(); ++g) {
      if (Usable(g, pool_.gateways().IsUp(g))) return true;
    }
    return MayProbe();
  }
  std::optional<size_t> PickGateway() {
    auto usable = [this](size_t g, bool up) { return Usable(g, up); };
    if (std::optional<size_t> g = pool_.gateways().Pick(usable)) return g;
    if (!MayProbe()) return std::nullopt;
    return pool_.gateways().PickOrProbe(usable);
  }
  bool MayPack() const { return !source_done_ && next_index_ - delivered_ < window_; }
  // Messages some stream still holds unanswered: their answers, or their return to the queue,
  // are still to come.
  bool AnyPending() const {
    for (const auto& leg : legs_) {
      if (leg != nullptr && !leg->done && !leg->unanswered.empty()) return true;
    }
    return false;
  }
  bool LegsDone() const {
    for (const auto& leg : legs_) {
      if (leg != nullptr && !leg->done) return false;
    }
    return true;
  }

  // The helper thread: packs messages (up to the window ahead of delivery) and hands each to a
  // gateway, until the call ends.
  void Dispatch(MessageSource& source) {
    std::unique_lock<std::mutex> lock(mu_);
    for (;;) {
      cv_.wait(lock, [&] {
        return aborted_ || finished_ || (queue_.empty() && MayPack()) ||
               (!queue_.empty() && (AnyRoom() || !AnyPending()));
      });
      if (aborted_ || finished_) return;
      if (queue_.empty()) {
        if (!Pack(source, lock)) return;
        continue;
      }
      if (!AnyRoom()) {  // nothing to wait for: no stream holds a message, none can take one
        Fail(pool_.gateways().NoneUp(what_));
        return;
      }
      if (std::optional<size_t> g = PickGateway()) Send(*g);
    }
  }

  // The source's next message into the queue, packed outside the lock; false on its error.
  bool Pack(MessageSource& source, std::unique_lock<std::mutex>& lock) {
    MessageSource::Message next;
    lock.unlock();
    absl::StatusOr<uint64_t> rays = source.Next(next.batch);
    lock.lock();
    if (!rays.ok()) {
      source_status_ = rays.status();
      Fail(source_status_);
      return false;
    }
    if (*rays == 0) {
      source_done_ = true;
      cv_.notify_all();  // the calling thread may be waiting for the end
      return true;
    }
    next.rays = *rays;
    AddMessage(std::move(next));
    return true;
  }

  // The head of the queue to gateway `g`, opening its stream on first use.
  void Send(size_t g) {
    if (legs_[g] == nullptr) Open(g);
    Leg& leg = *legs_[g];
    const uint64_t index = queue_.front();
    queue_.pop_front();
    leg.unanswered.push_back(index);
    leg.to_write.push_back(index);
    pool_.gateways().AddRays(g, static_cast<int64_t>(slot(index).rays));
    PumpWrites(leg);
  }

  void Open(size_t g) {
    legs_[g] = std::make_unique<Leg>(*this, g);
    Leg& leg = *legs_[g];
    ++opened_;
    pool_.Prepare(leg.context, deadline_);
    open_(pool_.stub(g), &leg.context, &leg);
    // The dispatcher writes from outside any reaction: the hold keeps the stream from ending
    // (OnDone) until no more writes will start.
    leg.AddHold();
    leg.StartRead(&leg.reading);
    leg.StartCall();
  }

  // Starts the stream's next write, or its WritesDone once closing, unless one is in flight.
  void PumpWrites(Leg& leg) {
    if (leg.writing || leg.write_failed || !leg.held) return;
    if (!leg.to_write.empty()) {
      leg.writing = true;
      leg.in_write = slot(leg.to_write.front()).batch;
      leg.to_write.pop_front();
      leg.StartWrite(leg.in_write.get());
      return;
    }
    if (leg.closing && !leg.writes_done) {
      leg.writes_done = true;
      leg.StartWritesDone();
      Release(leg);
    }
  }

  void Release(Leg& leg) {
    if (!leg.held) return;
    leg.held = false;
    leg.RemoveHold();
  }

  // At the call's end: a clean end for a stream when all went well, else a cancellation.
  void Close(Leg& leg) {
    leg.closing = true;
    if (aborted_) {
      leg.context.TryCancel();
      Release(leg);
      return;
    }
    PumpWrites(leg);
  }

  // The first error ends the call: every stream is cancelled.
  void Fail(const absl::Status& status) {
    if (error_.ok()) error_ = status;
    aborted_ = true;
    for (auto& leg : legs_) {
      if (leg != nullptr && !leg->done) leg->context.TryCancel();
    }
    cv_.notify_all();
  }

  // Messages of a failed stream back into the queue, in index order.
  void Requeue(const std::deque<uint64_t>& indices) {
    queue_.insert(queue_.end(), indices.begin(), indices.end());
    std::sort(queue_.begin(), queue_.end());
  }

  // --- Reactions --------------------------------------------------------------------------------
  void OnWriteDone(Leg& leg, bool ok) {
    std::lock_guard<std::mutex> lock(mu_);
    leg.writing = false;
    leg.in_write.reset();
    if (!ok) {
      leg.write_failed = true;  // the stream is ending; its status comes with OnDone
      return;
    }
    PumpWrites(leg);
  }

  void OnReadDone(Leg& leg, bool ok) {
    std::lock_guard<std::mutex> lock(mu_);
    if (!ok) {
      leg.reads_done = true;
      Release(leg);
      cv_.notify_all();
      return;
    }
    if (leg.unanswered.empty()) {
      Fail(absl::InternalError(absl::StrCat("the server at ", pool_.gateways().target(leg.gateway),
                                            " sent an answer before its message")));
      return;
    }
    const uint64_t index = leg.unanswered.front();
    leg.unanswered.pop_front();
    Slot& s = slot(index);
    s.answer.Swap(&leg.reading);
    s.answered = true;
    pool_.gateways().AddRays(leg.gateway, -static_cast<int64_t>(s.rays));
    pool_.gateways().MarkUp(leg.gateway);
    leg.reading.Clear();
    leg.StartRead(&leg.reading);
    cv_.notify_all();
  }

  void OnLegDone(Leg& leg, const grpc::Status& grpc_status) {
    std::lock_guard<std::mutex> lock(mu_);
    const absl::Status status = ToAbslStatus(grpc_status);
    for (uint64_t index : leg.unanswered) {
      pool_.gateways().AddRays(leg.gateway, -static_cast<int64_t>(slot(index).rays));
    }
    if (absl::IsUnavailable(status)) pool_.gateways().MarkDown(leg.gateway, status);
    if (aborted_) {
      // The call has its error already; this is its cancellation.
    } else if (absl::IsUnavailable(status)) {
      failed_[leg.gateway] = true;
      Requeue(leg.unanswered);
    } else if (!status.ok()) {
      const MessageInfo m = leg.unanswered.empty() ? MessageInfo{} : Info(leg.unanswered.front());
      Fail(AnnotateRayIndex(status, m));
    } else if (!leg.unanswered.empty() || !leg.writes_done) {
      Fail(absl::InternalError(absl::StrCat("the server at ", pool_.gateways().target(leg.gateway),
                                            " ended its stream with ", leg.unanswered.size(),
                                            " messages unanswered")));
    }
    leg.unanswered.clear();
    leg.done = true;
    cv_.notify_all();
  }

  // --- The calling thread -------------------------------------------------------------------
  // Delivers answers in message order until every message is answered or the call fails.
  template <typename Deliver>
  absl::Status DeliverAll(Deliver& deliver) {
    Answer answer;
    for (;;) {
      MessageInfo m;
      {
        std::unique_lock<std::mutex> lock(mu_);
        cv_.wait(lock, [&] {
          return aborted_ || (!slots_.empty() && slots_.front().answered) ||
                 (source_done_ && delivered_ == next_index_);
        });
        if (aborted_ || slots_.empty()) return absl::OkStatus();  // Run returns the error
        m = Info(delivered_);
        answer.Swap(&slots_.front().answer);
        slots_.pop_front();
        ++delivered_;
      }
      cv_.notify_all();  // room in the window
      MORTAR_RETURN_IF_ERROR(deliver(answer, m));
    }
  }

  GatewayPool& pool_;
  const std::string what_;
  const Opener open_;
  const size_t max_in_flight_;
  const size_t window_;  // messages packed but not delivered, at most
  GatewayPool::Deadline deadline_;
  std::mutex mu_;
  std::condition_variable cv_;
  // Under mu_:
  std::vector<std::unique_ptr<Leg>> legs_;  // by gateway; null until its first message
  std::vector<bool> failed_;                // by gateway: its stream ended UNAVAILABLE
  size_t opened_ = 0;
  std::deque<Slot> slots_;      // messages delivered_ .. next_index_ - 1
  std::deque<uint64_t> queue_;  // messages to send, in index order
  uint64_t next_index_ = 0, delivered_ = 0, next_ray_ = 0;
  bool source_done_ = false, finished_ = false, aborted_ = false;
  absl::Status error_;
  absl::Status source_status_;
};

}  // namespace mortar::client
