#include "client/gateway_pool.h"

#include "client/grpc_status.h"

namespace mortar::client {

GatewayPool::GatewayPool(std::vector<std::string> targets,
                         std::vector<std::shared_ptr<grpc::Channel>> channels,
                         double deadline_seconds, std::string token)
    : gateways_(std::move(targets)),
      channels_(std::move(channels)),
      deadline_seconds_(deadline_seconds),
      token_(std::move(token)) {
  for (const std::shared_ptr<grpc::Channel>& c : channels_) {
    stubs_.push_back(v1::RayService::NewStub(c));
  }
}

GatewayPool::Deadline GatewayPool::CallDeadline() const {
  if (deadline_seconds_ <= 0) return Deadline::max();
  return std::chrono::system_clock::now() +
         std::chrono::microseconds(static_cast<int64_t>(deadline_seconds_ * 1e6));
}

void GatewayPool::Prepare(grpc::ClientContext& context, Deadline deadline) const {
  if (deadline != Deadline::max()) context.set_deadline(deadline);
  if (!token_.empty()) context.AddMetadata("authorization", "Bearer " + token_);
}

absl::Status GatewayPool::Unary(const std::string& what, uint64_t rays, const UnaryCall& call) {
  const Deadline deadline = CallDeadline();
  Failover failover(*this, what);
  absl::Status status;
  while (std::optional<size_t> i = failover.Next()) {
    grpc::ClientContext context;
    Prepare(context, deadline);
    gateways_.AddRays(*i, static_cast<int64_t>(rays));
    status = ToAbslStatus(call(*stubs_[*i], context));
    gateways_.AddRays(*i, -static_cast<int64_t>(rays));
    if (!failover.ShouldRetry(*i, status)) return status;
  }
  return failover.Exhausted(status);
}

std::optional<size_t> Failover::Next() {
  auto untried = [&](size_t i, bool up) { return up && !tried_[i]; };
  std::optional<size_t> i =
      first_ ? pool_.gateways().PickOrProbe(untried) : pool_.gateways().Pick(untried);
  first_ = false;
  if (i) tried_[*i] = true;
  return i;
}

bool Failover::ShouldRetry(size_t i, const absl::Status& status) {
  if (status.ok()) pool_.gateways().MarkUp(i);
  if (!absl::IsUnavailable(status)) return false;
  pool_.gateways().MarkDown(i, status);
  return true;
}

absl::Status Failover::Exhausted(const absl::Status& last) const {
  if (pool_.size() == 1) return last;
  return pool_.gateways().NoneUp(what_);
}

}  // namespace mortar::client
