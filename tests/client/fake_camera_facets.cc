// The fake's calls of one request and a stream of answers: TraceCamera, FacetQuery, GetFacets.
#include <algorithm>
#include <vector>

#include "tests/client/fake_ray_service.h"

namespace mortar::testing {
namespace {

constexpr uint64_t kFacetsPerBlock = 5;

// The ids a FacetQuery or GetFacets request names, in its order, over the fake's 12 facets when
// it names a range without a count.
template <typename Request>
std::vector<uint64_t> RequestIds(const Request& r) {
  if (r.ids_size() > 0) return {r.ids().begin(), r.ids().end()};
  const uint64_t end = r.count() > 0 ? r.first() + r.count() : std::max<uint64_t>(r.first(), 12);
  std::vector<uint64_t> ids;
  for (uint64_t id = r.first(); id < end; ++id) ids.push_back(id);
  return ids;
}

}  // namespace

void FakeFacetValues(uint64_t id, const mortar::v1::FacetQueryRequest& request,
                     mortar::v1::FacetValues& out) {
  out.add_ids(id);
  if (request.rays_per_facet() > 0) {
    out.add_skyview(static_cast<double>(id % 1000) / 1000.0 + 1e-9 * static_cast<double>(id));
    out.add_skyview_stderr(1.0 / static_cast<double>(id + 7));
    out.add_sky_rays(request.rays_per_facet());
  }
  for (int k = 0; k < request.sun_directions_size(); ++k) {
    out.mutable_lit()->push_back((id + static_cast<uint64_t>(k)) % 2 == 0 ? 1 : 0);
  }
}

void FakeFacetVertices(uint64_t id, mortar::v1::FacetBatch& out) {
  out.add_ids(id);
  for (int k = 0; k < 9; ++k) out.add_vertices(static_cast<double>(id) * 10 + k);
}

grpc::Status FakeRayService::TraceCamera(grpc::ServerContext*,
                                         const mortar::v1::CameraRequest* request,
                                         grpc::ServerWriter<mortar::v1::HitBatch>* writer) {
  counters_.camera_calls++;
  const uint64_t width = request->width(), height = request->height();
  const uint64_t rows = request->rows_per_message() > 0 ? request->rows_per_message() : 1;
  for (uint64_t row = 0; row < height; row += rows) {
    if (grpc::Status s = CountAnswer(); !s.ok()) return s;
    mortar::v1::HitBatch band;
    for (uint64_t i = row * width; i < std::min(row + rows, height) * width; ++i) {
      band.add_t(static_cast<double>(i));
      band.add_facet(i);
      band.add_u(0.25f);
      band.add_v(0.5f);
      for (int c = 0; c < 3; ++c) band.add_normals(c == 2 ? 1.f : 0.f);
    }
    band.mutable_stats()->set_rays(static_cast<uint64_t>(band.t_size()));
    if (!writer->Write(band)) return grpc::Status(grpc::StatusCode::UNAVAILABLE, "write");
  }
  return grpc::Status::OK;
}

grpc::Status FakeRayService::FacetQuery(grpc::ServerContext*,
                                        const mortar::v1::FacetQueryRequest* request,
                                        grpc::ServerWriter<mortar::v1::FacetValues>* writer) {
  counters_.facet_query_calls++;
  const std::vector<uint64_t> ids = RequestIds(*request);
  counters_.last_first_facet = ids.empty() ? 0 : ids.front();
  for (size_t i = 0; i < ids.size(); i += kFacetsPerBlock) {
    if (grpc::Status s = CountAnswer(); !s.ok()) return s;
    mortar::v1::FacetValues block;
    for (size_t k = i; k < std::min(ids.size(), i + kFacetsPerBlock); ++k) {
      FakeFacetValues(ids[k], *request, block);
    }
    block.mutable_stats()->set_rays(static_cast<uint64_t>(block.ids_size()));
    if (!writer->Write(block)) return grpc::Status(grpc::StatusCode::UNAVAILABLE, "write");
  }
  return grpc::Status::OK;
}

grpc::Status FakeRayService::GetFacets(grpc::ServerContext*,
                                       const mortar::v1::FacetRequest* request,
                                       grpc::ServerWriter<mortar::v1::FacetBatch>* writer) {
  counters_.get_facets_calls++;
  const std::vector<uint64_t> ids = RequestIds(*request);
  counters_.last_first_facet = ids.empty() ? 0 : ids.front();
  for (size_t i = 0; i < ids.size(); i += kFacetsPerBlock) {
    if (grpc::Status s = CountAnswer(); !s.ok()) return s;
    mortar::v1::FacetBatch block;
    for (size_t k = i; k < std::min(ids.size(), i + kFacetsPerBlock); ++k) {
      FakeFacetVertices(ids[k], block);
    }
    if (!writer->Write(block)) return grpc::Status(grpc::StatusCode::UNAVAILABLE, "write");
  }
  return grpc::Status::OK;
}

}  // namespace mortar::testing
