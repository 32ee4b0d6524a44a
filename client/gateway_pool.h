// The client's channels, one per gateway, with the GatewaySet that picks among them, and the
// failover every call of one request uses: on UNAVAILABLE the gateway rests and the call goes to
// another within its deadline. Other errors are returned as they are: every gateway would give
// the same.
#pragma once

#include <grpcpp/channel.h>
#include <grpcpp/client_context.h>

#include <chrono>
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "client/gateway_set.h"
#include "mortar/v1/mortar.grpc.pb.h"

namespace mortar::client {

class GatewayPool {
 public:
  using Deadline = std::chrono::system_clock::time_point;
  using Stub = v1::RayService::Stub;

  // One stub per channel, in the order of `targets`.
  GatewayPool(std::vector<std::string> targets,
              std::vector<std::shared_ptr<grpc::Channel>> channels, double deadline_seconds,
              std::string token);

  size_t size() const { return channels_.size(); }
  GatewaySet& gateways() { return gateways_; }
  Stub& stub(size_t i) { return *stubs_[i]; }
  const std::shared_ptr<grpc::Channel>& channel(size_t i) const { return channels_[i]; }
  const std::string& token() const { return token_; }

  // When a call started now must end (the options' deadline; the far future without one): every
  // attempt of the call shares it.
  Deadline CallDeadline() const;
  // A context with that deadline and the token.
  void Prepare(grpc::ClientContext& context, Deadline deadline) const;

  // A call of one request and one answer: `call` runs on a picked gateway with a prepared
  // context; `rays` count as in flight there meanwhile. `what` names the call in the error when
  // every gateway is down.
  using UnaryCall = std::function<grpc::Status(Stub& stub, grpc::ClientContext& context)>;
  absl::Status Unary(const std::string& what, uint64_t rays, const UnaryCall& call);

 private:
  GatewaySet gateways_;
  std::vector<std::shared_ptr<grpc::Channel>> channels_;
  std::vector<std::unique_ptr<Stub>> stubs_;
  double deadline_seconds_;
  std::string token_;
};

// The gateways one call tries in turn: its first may be one resting (when all are), the next
// ones only those up and not tried yet by this call.
class Failover {
 public:
  Failover(GatewayPool& pool, std::string what) : pool_(pool), what_(std::move(what)) {
    tried_.assign(pool.size(), false);
  }

  // The gateway for the next attempt; nullopt when there is none left.
  std::optional<size_t> Next();
  // Whether the attempt on `i` that ended with `status` should go to another gateway: only
  // UNAVAILABLE does (the gateway then rests). An OK ends the gateway's rest.
  bool ShouldRetry(size_t i, const absl::Status& status);
  // What the call returns when Next() found none: with one gateway its own error, else
  // UNAVAILABLE naming every gateway and its last error.
  absl::Status Exhausted(const absl::Status& last) const;

 private:
  GatewayPool& pool_;
  std::string what_;
  std::vector<bool> tried_;
  bool first_ = true;
};

}  // namespace mortar::client
