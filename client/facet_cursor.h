// Facets streamed from the server's GetFacets, one FacetBatch block at a time: the geometry that
// facet-based queries (sky view, sun) start their rays from, for clients that do not hold the
// mesh.
#pragma once

#include <grpcpp/grpcpp.h>

#include <chrono>
#include <cstdint>
#include <memory>
#include <vector>

#include "absl/status/statusor.h"
#include "mortar/v1/mortar.grpc.pb.h"

namespace mortar::client {

class GatewayPool;  // client/gateway_pool.h
class Failover;

class FacetCursor {
 public:
  // Starts the call on one of the pool's gateways (Client::OpenFacets), with the pool's deadline
  // and token.
  FacetCursor(GatewayPool& pool, const v1::FacetRequest& request);
  ~FacetCursor();  // cancels a call not read to its end
  FacetCursor(const FacetCursor&) = delete;
  FacetCursor& operator=(const FacetCursor&) = delete;

  // The next block: ids and 9 doubles per facet (v0, v1, v2). False once the stream has ended
  // well; the server's status when it failed. A stream that ends UNAVAILABLE goes on on another
  // gateway after the last facet received.
  absl::StatusOr<bool> Next(std::vector<uint64_t>& ids, std::vector<double>& xyz);

 private:
  bool Open();  // on the next gateway, from `received_` on; false when none is left
  void Cancel();

  GatewayPool& pool_;
  const v1::FacetRequest request_;
  const std::chrono::system_clock::time_point deadline_;
  std::unique_ptr<Failover> failover_;
  size_t gateway_ = 0;
  uint64_t received_ = 0;                         // facets handed out so far
  std::unique_ptr<grpc::ClientContext> context_;  // the reader's: outlives it
  std::unique_ptr<grpc::ClientReader<v1::FacetBatch>> reader_;
  bool finished_ = false;
};

}  // namespace mortar::client
