#include "client/rpc_messages.h"

#include <algorithm>
#include <cctype>
#include <charconv>
#include <cstring>
#include <limits>

#include "absl/strings/str_cat.h"
#include "common/status_macros.h"

namespace mortar::client {
namespace {

absl::Status ShapeError(const MessageInfo& m, const char* what, size_t got, uint64_t want) {
  return absl::InternalError(absl::StrCat("message ", m.index, " (rays ", m.first_ray, "..",
                                          m.first_ray + m.rays - 1,
                                          " of the input): the answer has ", got, " ", what,
                                          " values for ", m.rays, " rays (expected ", want, ")"));
}

}  // namespace

absl::StatusOr<uint64_t> MessageSource::Next(v1::RayBatch& batch) {
  batch.Clear();
  if (hit_fields_ != kAllHitFields) {
    for (size_t k = 0; k < HitFieldNames().size(); ++k) {
      if (hit_fields_ & (1u << k)) {
        batch.mutable_hit_fields()->add_paths(std::string(HitFieldNames()[k]));
      }
    }
  }
  // The rays go into the f64 fields first; a message that can go in f32 moves there at the end.
  uint64_t n = 0;
  bool default_windows = true, exact_f32 = true;
  auto* origins = batch.mutable_origins();
  auto* directions = batch.mutable_directions_f64();
  auto* tnear = batch.mutable_tnear_f64();
  auto* tfar = batch.mutable_tfar_f64();
  while (n < max_rays_) {
    if (position_ == block_.size()) {
      if (ended_) break;
      MORTAR_ASSIGN_OR_RETURN(block_, next_());
      position_ = 0;
      if (block_.empty()) {
        ended_ = true;
        break;
      }
    }
    const size_t take =
        static_cast<size_t>(std::min<uint64_t>(max_rays_ - n, block_.size() - position_));
    const int total = static_cast<int>(n + take);
    origins->Reserve(3 * total);
    directions->Reserve(3 * total);
    tnear->Reserve(total);
    tfar->Reserve(total);
    for (const Ray& r : block_.subspan(position_, take)) {
      for (int k = 0; k < 3; ++k) origins->AddAlreadyReserved(r.origin[k]);
      for (int k = 0; k < 3; ++k) directions->AddAlreadyReserved(r.dir[k]);
      tnear->AddAlreadyReserved(r.tnear);
      tfar->AddAlreadyReserved(r.tfar);
      default_windows = default_windows && r.tnear == 0 && r.tfar == kInfinity;
      if (precision_ == RayPrecision::kAuto) exact_f32 = exact_f32 && IsExactF32(r);
    }
    position_ += take;
    n += take;
  }
  if (default_windows) {
    batch.clear_tnear_f64();
    batch.clear_tfar_f64();
  }
  const bool f32 =
      precision_ == RayPrecision::kF32 || (precision_ == RayPrecision::kAuto && exact_f32);
  if (f32) {
    auto to_float = [](const google::protobuf::RepeatedField<double>& from,
                       google::protobuf::RepeatedField<float>* to) {
      to->Resize(from.size(), 0.0f);
      float* out = to->mutable_data();
      for (int i = 0; i < from.size(); ++i) out[i] = static_cast<float>(from[i]);
    };
    to_float(batch.directions_f64(), batch.mutable_directions());
    to_float(batch.tnear_f64(), batch.mutable_tnear());
    to_float(batch.tfar_f64(), batch.mutable_tfar());
    batch.clear_directions_f64();
    batch.clear_tnear_f64();
    batch.clear_tfar_f64();
  } else {
    f64_rays_ += n;
  }
  return n;
}

absl::Status ValidClientHitFields(uint32_t fields) {
  if ((fields & (kHitT | kHitFacet | kHitMaterial | kHitNormals)) == 0) {
    return absl::InvalidArgumentError(absl::StrCat(
        "hit fields '", HitFieldList(fields),
        "' cannot tell a hit from a miss: name t, facet, material or normals as well"));
  }
  if ((fields & ~kAllHitFields) != 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("hit fields mask ", fields, " has unknown bits"));
  }
  return absl::OkStatus();
}

absl::Status DecodeHitsInto(const v1::HitBatch& batch, const MessageInfo& m, std::span<Hit> out,
                            uint32_t fields) {
  const auto n = static_cast<size_t>(m.rays);
  // A field asked for holds a value per ray; one not asked for is empty (or, from a server that
  // sends every field, full: then it is ignored).
  auto check = [&](uint32_t bit, const char* name, size_t got, size_t per) -> absl::Status {
    const bool wanted = (fields & bit) != 0;
    if (got == per * n || (!wanted && got == 0)) return absl::OkStatus();
    return ShapeError(m, name, got, wanted ? per * n : 0);
  };
  MORTAR_RETURN_IF_ERROR(check(kHitT, "t", static_cast<size_t>(batch.t_size()), 1));
  MORTAR_RETURN_IF_ERROR(check(kHitFacet, "facet", static_cast<size_t>(batch.facet_size()), 1));
  MORTAR_RETURN_IF_ERROR(check(kHitU, "u", static_cast<size_t>(batch.u_size()), 1));
  MORTAR_RETURN_IF_ERROR(check(kHitV, "v", static_cast<size_t>(batch.v_size()), 1));
  MORTAR_RETURN_IF_ERROR(
      check(kHitNormals, "normals", static_cast<size_t>(batch.normals_size()), 3));
  // Materials come for every ray or for none (a scene without materials).
  const bool materials = batch.material_size() != 0 && (fields & kHitMaterial);
  if (batch.material_size() != 0 && static_cast<size_t>(batch.material_size()) != n) {
    return ShapeError(m, "material", batch.material_size(), n);
  }
  if (out.size() != n) {
    return absl::InternalError(absl::StrCat("message ", m.index, ": ", n, " answers for ",
                                            out.size(), " output slots"));
  }
  const bool has_t = (fields & kHitT) != 0, has_facet = (fields & kHitFacet) != 0;
  const bool has_u = (fields & kHitU) != 0, has_v = (fields & kHitV) != 0;
  const bool has_normals = (fields & kHitNormals) != 0;
  const double* t = batch.t().data();
  const uint64_t* facet = batch.facet().data();
  const float* u = batch.u().data();
  const float* v = batch.v().data();
  const float* normals = batch.normals().data();
  for (size_t i = 0; i < n; ++i) {
    Hit h;  // a miss unless the facet (or t, material, normal) says otherwise
    if (has_facet) {
      h.hit = facet[i] != kNoFacet;
    } else if (has_t) {
      h.hit = t[i] != kInfinity;
    } else if (materials) {
      h.hit = batch.material(static_cast<int>(i)) != kNoMaterial;
    } else if (has_normals) {
      h.hit = normals[3 * i] != 0 || normals[3 * i + 1] != 0 || normals[3 * i + 2] != 0;
    }
    if (h.hit) {
      if (has_facet) h.facet = facet[i];
      if (has_t) h.t = t[i];
      if (has_u) h.u = u[i];
      if (has_v) h.v = v[i];
      if (has_normals) {
        for (int k = 0; k < 3; ++k) h.normal[k] = normals[3 * i + k];
      }
      if (materials) {
        const uint32_t material = batch.material(static_cast<int>(i));
        if (material > std::numeric_limits<uint16_t>::max()) {
          return absl::InternalError(absl::StrCat("message ", m.index, ": ray ", i, " hit facet ",
                                                  h.facet, " of material ", material,
                                                  ", not a u16 material id"));
        }
        h.material = static_cast<uint16_t>(material);
      }
    }
    out[i] = h;
  }
  return absl::OkStatus();
}

absl::Status DecodeOcclusionInto(const v1::OcclusionBatch& batch, const MessageInfo& m,
                                 std::span<uint8_t> out) {
  const std::string& bytes = batch.occluded();
  if (bytes.size() != m.rays) return ShapeError(m, "occluded", bytes.size(), m.rays);
  if (out.size() != m.rays) {
    return absl::InternalError(absl::StrCat("message ", m.index, ": ", m.rays,
                                            " answers for ", out.size(), " output slots"));
  }
  for (size_t i = 0; i < bytes.size(); ++i) {
    const auto b = static_cast<uint8_t>(bytes[i]);
    if (b > 1) {
      return absl::InternalError(absl::StrCat("message ", m.index, ": occluded byte of ray ", i,
                                              " is ", b, ", expected 0 or 1"));
    }
  }
  std::memcpy(out.data(), bytes.data(), bytes.size());
  return absl::OkStatus();
}

absl::StatusOr<std::vector<Hit>> DecodeHits(const v1::HitBatch& batch, const MessageInfo& m) {
  std::vector<Hit> hits(m.rays);
  MORTAR_RETURN_IF_ERROR(DecodeHitsInto(batch, m, hits));
  return hits;
}

void AddStats(const v1::TraceStats& stats, v1::TraceStats& total) {
  total.set_rays(total.rays() + stats.rays());
  total.set_chunk_candidates(total.chunk_candidates() + stats.chunk_candidates());
  total.set_chunk_visits(total.chunk_visits() + stats.chunk_visits());
  total.set_rounds(total.rounds() + stats.rounds());
  total.set_ranks_used(std::max(total.ranks_used(), stats.ranks_used()));
  total.set_server_seconds(total.server_seconds() + stats.server_seconds());
}

absl::Status AnnotateRayIndex(const absl::Status& status, const MessageInfo& m) {
  const absl::string_view text = status.message();
  for (size_t pos = text.find("ray "); pos != absl::string_view::npos;
       pos = text.find("ray ", pos + 4)) {
    if (pos > 0 &&
        (std::isalnum(static_cast<unsigned char>(text[pos - 1])) || text[pos - 1] == '_')) {
      continue;
    }
    const char* begin = text.data() + pos + 4;
    const char* end = text.data() + text.size();
    uint64_t local = 0;
    auto [digits_end, ec] = std::from_chars(begin, end, local);
    if (ec != std::errc() || local >= m.rays) continue;
    const size_t after = static_cast<size_t>(digits_end - text.data());
    return absl::Status(status.code(),
                        absl::StrCat(text.substr(0, after), " of message ", m.index, " (ray ",
                                     m.first_ray + local, " of the input)", text.substr(after)));
  }
  return status;
}

}  // namespace mortar::client
