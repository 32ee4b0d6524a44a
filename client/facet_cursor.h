// Facets streamed from the server's GetFacets, one FacetBatch block at a time: the geometry that
// facet-based queries (sky view, sun) start their rays from, for clients that do not hold the
// mesh.
#pragma once

#include <grpcpp/grpcpp.h>

#include <cstdint>
#include <functional>
#include <memory>
#include <vector>

#include "absl/status/statusor.h"
#include "mortar/v1/mortar.grpc.pb.h"

namespace mortar::client {

class FacetCursor {
 public:
  // Starts the call; `prepare` sets its deadline and metadata (Client::PrepareContext).
  FacetCursor(v1::RayService::Stub& stub, const v1::FacetRequest& request,
              const std::function<void(grpc::ClientContext&)>& prepare);
  ~FacetCursor();  // cancels a call not read to its end
  FacetCursor(const FacetCursor&) = delete;
  FacetCursor& operator=(const FacetCursor&) = delete;

  // The next block: ids and 9 doubles per facet (v0, v1, v2). False once the stream has ended
  // well; the server's status when it failed.
  absl::StatusOr<bool> Next(std::vector<uint64_t>& ids, std::vector<double>& xyz);

 private:
  grpc::ClientContext context_;
  std::unique_ptr<grpc::ClientReader<v1::FacetBatch>> reader_;
  bool finished_ = false;
};

}  // namespace mortar::client
