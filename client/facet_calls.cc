// The facet RPCs, Client::FacetQuery and GetFacets (Client::OpenFacets, FacetCursor): one
// request, a stream of facet blocks back, in the request's facet order. A facet's values (and
// geometry) depend on its id and the request alone, so a call that ends UNAVAILABLE goes on on
// another gateway from the first facet not yet received, and the caller sees the blocks one call
// would have given.
#include <grpcpp/client_context.h>

#include <algorithm>

#include "absl/strings/str_cat.h"
#include "client/client.h"
#include "client/gateway_pool.h"
#include "client/grpc_status.h"
#include "client/rpc_messages.h"
#include "common/status_macros.h"

namespace mortar::client {
namespace {

constexpr int kIdsPerCall = 1 << 20;

// `request` less its first `received` facets: the ids after them, or the range from past them.
template <typename Request>
Request Remainder(const Request& request, uint64_t received) {
  Request rest = request;
  if (request.ids_size() > 0) {
    rest.clear_ids();
    rest.mutable_ids()->Add(request.ids().begin() + static_cast<int>(received),
                            request.ids().end());
    return rest;
  }
  rest.set_first(request.first() + received);
  if (request.count() > 0) rest.set_count(request.count() - received);
  return rest;
}

// A FacetValues block checked against the request: ids, skyview values and lit flags per facet,
// no more facets than are left.
absl::Status CheckBlock(const v1::FacetQueryRequest& request, const v1::FacetValues& values,
                        uint64_t block, uint64_t left) {
  const size_t m = static_cast<size_t>(values.ids_size());
  const size_t sky = request.rays_per_facet() > 0 ? m : 0;
  const size_t dirs = static_cast<size_t>(request.sun_directions_size());
  if (m == 0 || m > left || static_cast<size_t>(values.skyview_size()) != sky ||
      values.lit().size() != m * dirs) {
    return absl::InternalError(
        absl::StrCat("FacetQuery block ", block, ": ", m, " ids, ", values.skyview_size(),
                     " skyview values and ", values.lit().size(), " lit flags (expected ", sky,
                     " and ", m * dirs, ", at most ", left, " facets left)"));
  }
  return absl::OkStatus();
}

}  // namespace

absl::Status Client::FacetQuery(const v1::FacetQueryRequest& request, const FacetValuesSink& sink) {
  last_stats_.Clear();
  uint64_t total = request.ids_size();
  if (request.ids_size() == 0) {
    MORTAR_ASSIGN_OR_RETURN(v1::SceneInfo info, GetSceneInfo());
    total = request.count() > 0                    ? request.count()
            : request.first() < info.facet_count() ? info.facet_count() - request.first()
                                                   : 0;
  }
  uint64_t done = 0, block = 0;
  for (int first_id = 0; first_id == 0 || first_id < request.ids_size(); first_id += kIdsPerCall) {
    v1::FacetQueryRequest part = request;
    uint64_t expected = total;
    if (request.ids_size() > 0) {
      const int n = std::min(kIdsPerCall, request.ids_size() - first_id);
      part.clear_ids();
      part.mutable_ids()->Add(request.ids().begin() + first_id,
                              request.ids().begin() + first_id + n);
      expected = static_cast<uint64_t>(n);
    }
    MORTAR_RETURN_IF_ERROR(FacetQueryPart(part, expected, total, sink, done, block));
    if (request.ids_size() == 0) break;
  }
  return absl::OkStatus();
}

absl::Status Client::FacetQueryPart(const v1::FacetQueryRequest& part, uint64_t expected,
                                    uint64_t total, const FacetValuesSink& sink, uint64_t& done,
                                    uint64_t& block) {
  const GatewayPool::Deadline deadline = pool_->CallDeadline();
  Failover failover(*pool_, "FacetQuery");
  uint64_t got = 0;
  absl::Status status;
  while (std::optional<size_t> g = failover.Next()) {
    grpc::ClientContext context;
    pool_->Prepare(context, deadline);
    std::unique_ptr<grpc::ClientReader<v1::FacetValues>> reader =
        pool_->stub(*g).FacetQuery(&context, Remainder(part, got));
    v1::FacetValues values;
    absl::Status local;
    while (local.ok() && reader->Read(&values)) {
      local = CheckBlock(part, values, block, expected - got);
      if (local.ok()) AddStats(values.stats(), last_stats_), local = sink(values);
      if (!local.ok()) break;
      got += static_cast<uint64_t>(values.ids_size());
      done += static_cast<uint64_t>(values.ids_size());
      ++block;
      if (options_.progress) options_.progress(done, total);
    }
    if (!local.ok()) context.TryCancel();
    status = ToAbslStatus(reader->Finish());
    if (!local.ok()) return local;
    if (failover.ShouldRetry(*g, status)) continue;
    MORTAR_RETURN_IF_ERROR(status);
    if (got != expected) {
      return absl::InternalError(
          absl::StrCat("FacetQuery: the server answered ", got, " of ", expected, " facets"));
    }
    return absl::OkStatus();
  }
  return failover.Exhausted(status);
}

std::unique_ptr<FacetCursor> Client::OpenFacets(const v1::FacetRequest& request) {
  return std::make_unique<FacetCursor>(*pool_, request);
}

// --- FacetCursor -------------------------------------------------------------------------------

FacetCursor::FacetCursor(GatewayPool& pool, const v1::FacetRequest& request)
    : pool_(pool),
      request_(request),
      deadline_(pool.CallDeadline()),
      failover_(std::make_unique<Failover>(pool, "GetFacets")) {
  Open();
}

FacetCursor::~FacetCursor() { Cancel(); }

void FacetCursor::Cancel() {
  if (reader_ != nullptr && !finished_) {
    context_->TryCancel();
    (void)reader_->Finish();
  }
  reader_.reset();
}

bool FacetCursor::Open() {
  const std::optional<size_t> g = failover_->Next();
  if (!g) return false;
  gateway_ = *g;
  context_ = std::make_unique<grpc::ClientContext>();
  pool_.Prepare(*context_, deadline_);
  reader_ = pool_.stub(*g).GetFacets(context_.get(), Remainder(request_, received_));
  return true;
}

absl::StatusOr<bool> FacetCursor::Next(std::vector<uint64_t>& ids, std::vector<double>& xyz) {
  if (finished_) return false;
  v1::FacetBatch batch;
  while (!reader_->Read(&batch)) {
    const absl::Status status = ToAbslStatus(reader_->Finish());
    reader_.reset();
    if (!failover_->ShouldRetry(gateway_, status)) {
      finished_ = true;
      if (!status.ok()) return status;
      return false;
    }
    if (!Open()) {
      finished_ = true;
      return failover_->Exhausted(status);
    }
  }
  if (batch.vertices_size() != 9 * batch.ids_size()) {
    return absl::DataLossError(absl::StrCat("GetFacets: a block of ", batch.ids_size(),
                                            " facets carries ", batch.vertices_size(),
                                            " coordinates, not 9 per facet"));
  }
  received_ += static_cast<uint64_t>(batch.ids_size());
  ids.assign(batch.ids().begin(), batch.ids().end());
  xyz.assign(batch.vertices().begin(), batch.vertices().end());
  return true;
}

}  // namespace mortar::client
