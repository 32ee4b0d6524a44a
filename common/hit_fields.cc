#include "common/hit_fields.h"

#include <array>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"

namespace mortar {
namespace {

constexpr std::array<absl::string_view, 6> kNames = {"t", "facet", "u", "v", "normals", "material"};

}  // namespace

std::span<const absl::string_view> HitFieldNames() { return kNames; }

absl::StatusOr<uint32_t> ParseHitFields(std::span<const std::string> names,
                                        absl::string_view what) {
  if (names.empty()) return kAllHitFields;
  uint32_t mask = 0;
  for (const std::string& name : names) {
    uint32_t bit = 0;
    for (size_t k = 0; k < kNames.size(); ++k) {
      if (name == kNames[k]) bit = 1u << k;
    }
    if (bit == 0) {
      return absl::InvalidArgumentError(absl::StrCat(
          what, ": '", name, "' is not a HitBatch field (", absl::StrJoin(kNames, ", "), ")"));
    }
    mask |= bit;
  }
  return mask;
}

std::string HitFieldList(uint32_t mask) {
  std::string out;
  for (size_t k = 0; k < kNames.size(); ++k) {
    if (mask & (1u << k)) absl::StrAppend(&out, out.empty() ? "" : ",", kNames[k]);
  }
  return out;
}

}  // namespace mortar
