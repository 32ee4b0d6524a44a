// One call of a streaming RPC (IntersectStream, OccludedStream): a helper thread packs and writes
// messages up to `max_in_flight` ahead of their answers while the calling thread reads the
// answers, so neither direction's flow control can stall the other.
#pragma once

#include <grpcpp/client_context.h>
#include <grpcpp/support/sync_stream.h>

#include <condition_variable>
#include <deque>
#include <memory>
#include <mutex>
#include <thread>

#include "absl/strings/str_cat.h"
#include "client/grpc_status.h"
#include "client/rpc_messages.h"

namespace mortar::client {

template <typename Answer>
class StreamCall {
 public:
  using Stream = grpc::ClientReaderWriter<v1::RayBatch, Answer>;

  // `context` must outlive the call and be the one `stream` was opened with.
  StreamCall(grpc::ClientContext& context, std::unique_ptr<Stream> stream, int max_in_flight)
      : context_(context), stream_(std::move(stream)), max_in_flight_(max_in_flight) {}

  // Sends `first`, `second` and then the rest of `source`; `deliver(answer, MessageInfo)` is
  // called for each answer in order. Errors of the source or of `deliver` are returned as they
  // are; a server error is taken to be about the first unanswered message (answers come in
  // order), and a ray it names is given its index in the whole input.
  template <typename Deliver>
  absl::Status Run(MessageSource& source, MessageSource::Message first,
                   MessageSource::Message second, Deliver& deliver) {
    std::thread writer([&] { WriteAll(source, std::move(first), std::move(second)); });
    absl::Status local;  // an error of ours that ends the call early
    Answer answer;
    MessageInfo m;
    uint64_t answered = 0;
    while (stream_->Read(&answer)) {
      {
        std::lock_guard<std::mutex> lock(mu_);
        if (unanswered_.empty()) {
          local = absl::InternalError(
              absl::StrCat("the server sent answer ", answered, " before its message"));
          break;
        }
        m = MessageInfo{answered, m.first_ray + m.rays, unanswered_.front()};
        unanswered_.pop_front();
      }
      cv_.notify_all();
      local = deliver(answer, m);
      if (!local.ok()) break;
      ++answered;
    }
    {
      std::lock_guard<std::mutex> lock(mu_);
      abort_ = true;
      if (!local.ok()) context_.TryCancel();
    }
    cv_.notify_all();
    writer.join();
    const grpc::Status status = stream_->Finish();
    if (!local.ok()) return local;
    if (!source_status_.ok()) return source_status_;
    if (!status.ok()) {
      std::lock_guard<std::mutex> lock(mu_);
      MessageInfo failed{answered, answered == 0 ? 0 : m.first_ray + m.rays,
                         unanswered_.empty() ? 0 : unanswered_.front()};
      return AnnotateRayIndex(ToAbslStatus(status), failed);
    }
    if (!unanswered_.empty() || !writes_done_) {
      return absl::InternalError(absl::StrCat("the server ended the stream after ", answered,
                                              " answers, with ", unanswered_.size(),
                                              " messages unanswered"));
    }
    return absl::OkStatus();
  }

 private:
  // Writes one message once fewer than max_in_flight are unanswered; false ends the writing.
  bool Write(const MessageSource::Message& message) {
    {
      std::unique_lock<std::mutex> lock(mu_);
      cv_.wait(lock, [&] { return abort_ || unanswered_.size() < size_t(max_in_flight_); });
      if (abort_) return false;
      unanswered_.push_back(message.rays);  // before Write, so its answer finds it
    }
    return stream_->Write(message.batch);
  }

  void WriteAll(MessageSource& source, MessageSource::Message first,
                MessageSource::Message second) {
    if (!Write(first) || !Write(second)) return;
    MessageSource::Message next;
    for (;;) {
      absl::StatusOr<uint64_t> rays = source.Next(next.batch);
      if (!rays.ok()) {
        std::lock_guard<std::mutex> lock(mu_);
        source_status_ = rays.status();
        context_.TryCancel();
        return;
      }
      if (*rays == 0) {
        stream_->WritesDone();
        std::lock_guard<std::mutex> lock(mu_);
        writes_done_ = true;
        return;
      }
      next.rays = *rays;
      if (!Write(next)) return;
    }
  }

  grpc::ClientContext& context_;
  std::unique_ptr<Stream> stream_;
  const int max_in_flight_;
  std::mutex mu_;
  std::condition_variable cv_;
  std::deque<uint64_t> unanswered_;  // ray counts of written, unanswered messages, in order
  bool abort_ = false;
  bool writes_done_ = false;
  absl::Status source_status_;  // written by the writer thread, read after it joined
};

}  // namespace mortar::client
