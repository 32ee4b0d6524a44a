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

absl::StatusOr<uint32_t> DecodeHitFields(const v1::RayBatch& batch) {
  if (!batch.has_hit_fields()) return kAllHitFields;
  const auto& paths = batch.hit_fields().paths();
  return ParseHitFields(std::vector<std::string>(paths.begin(), paths.end()), "hit_fields");
}

namespace {

// The field's array resized to n * per values, or null when the mask leaves it out.
template <typename Field>
auto* Sized(Field* field, bool wanted, int n, int per = 1) {
  if (!wanted) return static_cast<decltype(field->mutable_data())>(nullptr);
  field->Resize(per * n, {});
  return field->mutable_data();
}

}  // namespace

void EncodeHits(const std::vector<Hit>& hits, uint32_t fields, bool materials, v1::HitBatch& out) {
  const int n = static_cast<int>(hits.size());
  double* t = Sized(out.mutable_t(), fields & kHitT, n);
  uint64_t* facet = Sized(out.mutable_facet(), fields & kHitFacet, n);
  float* u = Sized(out.mutable_u(), fields & kHitU, n);
  float* v = Sized(out.mutable_v(), fields & kHitV, n);
  float* normal = Sized(out.mutable_normals(), fields & kHitNormals, n, 3);
  uint32_t* material = Sized(out.mutable_material(), materials && (fields & kHitMaterial), n);
  // One pass over the hits; the branches on the mask go the same way for every ray.
  for (int i = 0; i < n; ++i) {
    const Hit& h = hits[i];
    if (!h.hit) {  // the miss encoding; u, v and the normal stay 0
      if (t) t[i] = kInfinity;
      if (facet) facet[i] = kNoFacet;
      if (material) material[i] = kNoMaterial;
      continue;
    }
    if (t) t[i] = h.t;
    if (facet) facet[i] = h.facet;
    if (u) u[i] = h.u;
    if (v) v[i] = h.v;
    if (normal) std::memcpy(normal + 3 * i, h.normal, sizeof(h.normal));
    if (material) material[i] = h.material;
  }
}

void EncodeOcclusion(const std::vector<uint8_t>& occluded, v1::OcclusionBatch& out) {
  out.set_occluded(std::string(occluded.begin(), occluded.end()));
}

}  // namespace mortar::server
