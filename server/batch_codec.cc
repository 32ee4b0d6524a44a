#include "server/batch_codec.h"

#include <cstring>

#include "absl/strings/str_cat.h"

namespace mortar::server {

absl::StatusOr<std::vector<Ray>> DecodeRays(const v1::RayBatch& batch, uint64_t max_rays) {
  const uint64_t origins = batch.origins_size(), directions = batch.directions_size();
  if (origins % 3 != 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("origins holds ", origins, " values, not a multiple of 3 (x, y, z per ray)"));
  }
  const uint64_t n = origins / 3;
  if (directions != origins) {
    return absl::InvalidArgumentError(absl::StrCat("origins holds ", n, " rays but directions ",
                                                   directions, " values (expected ", origins, ")"));
  }
  if (batch.tnear_size() != 0 && uint64_t(batch.tnear_size()) != n) {
    return absl::InvalidArgumentError(absl::StrCat(
        "tnear holds ", batch.tnear_size(), " values for ", n, " rays (expected 0 or ", n, ")"));
  }
  if (batch.tfar_size() != 0 && uint64_t(batch.tfar_size()) != n) {
    return absl::InvalidArgumentError(absl::StrCat("tfar holds ", batch.tfar_size(), " values for ",
                                                   n, " rays (expected 0 or ", n, ")"));
  }
  if (n > max_rays) {
    return absl::ResourceExhaustedError(
        absl::StrCat("batch of ", n, " rays is over the server's limit of ", max_rays,
                     " rays per message (--max-batch-rays); split it or use IntersectStream"));
  }
  std::vector<Ray> rays(n);
  const double* o = batch.origins().data();
  const float* d = batch.directions().data();
  for (uint64_t i = 0; i < n; ++i) {
    Ray& r = rays[i];
    std::memcpy(r.origin, o + 3 * i, sizeof(r.origin));
    std::memcpy(r.dir, d + 3 * i, sizeof(r.dir));
    if (batch.tnear_size()) r.tnear = batch.tnear(static_cast<int>(i));
    if (batch.tfar_size()) r.tfar = batch.tfar(static_cast<int>(i));
  }
  absl::Status valid = ValidateRays(rays);
  if (!valid.ok()) return valid;
  return rays;
}

void EncodeHits(const std::vector<Hit>& hits, bool materials, v1::HitBatch& out) {
  const int n = static_cast<int>(hits.size());
  out.mutable_t()->Resize(n, 0);
  out.mutable_facet()->Resize(n, 0);
  out.mutable_u()->Resize(n, 0);
  out.mutable_v()->Resize(n, 0);
  out.mutable_normals()->Resize(3 * n, 0);
  double* t = out.mutable_t()->mutable_data();
  uint64_t* facet = out.mutable_facet()->mutable_data();
  float* u = out.mutable_u()->mutable_data();
  float* v = out.mutable_v()->mutable_data();
  float* normal = out.mutable_normals()->mutable_data();
  for (int i = 0; i < n; ++i) {
    const Hit& h = hits[i];
    if (!h.hit) {
      t[i] = kInfinity;
      facet[i] = kNoFacet;
      continue;  // u, v and the normal stay 0
    }
    t[i] = h.t;
    facet[i] = h.facet;
    u[i] = h.u;
    v[i] = h.v;
    std::memcpy(normal + 3 * i, h.normal, sizeof(h.normal));
  }
  if (materials) {
    out.mutable_material()->Resize(n, 0);
    uint32_t* material = out.mutable_material()->mutable_data();
    for (int i = 0; i < n; ++i) material[i] = hits[i].hit ? hits[i].material : kNoMaterial;
  }
}

void EncodeOcclusion(const std::vector<uint8_t>& occluded, v1::OcclusionBatch& out) {
  out.set_occluded(std::string(occluded.begin(), occluded.end()));
}

}  // namespace mortar::server
