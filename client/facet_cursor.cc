#include "client/facet_cursor.h"

#include <chrono>

#include "absl/strings/str_cat.h"
#include "client/grpc_status.h"

namespace mortar::client {

FacetCursor::FacetCursor(v1::RayService::Stub& stub, const v1::FacetRequest& request,
                         const std::function<void(grpc::ClientContext&)>& prepare) {
  prepare(context_);
  reader_ = stub.GetFacets(&context_, request);
}

FacetCursor::~FacetCursor() {
  if (!finished_) {
    context_.TryCancel();
    (void)reader_->Finish();
  }
}

absl::StatusOr<bool> FacetCursor::Next(std::vector<uint64_t>& ids, std::vector<double>& xyz) {
  if (finished_) return false;
  v1::FacetBatch batch;
  if (!reader_->Read(&batch)) {
    finished_ = true;
    const grpc::Status status = reader_->Finish();
    if (!status.ok()) return ToAbslStatus(status);
    return false;
  }
  if (batch.vertices_size() != 9 * batch.ids_size()) {
    return absl::DataLossError(absl::StrCat("GetFacets: a block of ", batch.ids_size(),
                                            " facets carries ", batch.vertices_size(),
                                            " coordinates, not 9 per facet"));
  }
  ids.assign(batch.ids().begin(), batch.ids().end());
  xyz.assign(batch.vertices().begin(), batch.vertices().end());
  return true;
}

}  // namespace mortar::client
