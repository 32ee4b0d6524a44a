// The HitBatch fields a caller asks for (RayBatch.hit_fields, FORMATS.md §5.1): a bit per field,
// named as in the proto. The server fills only those; a client that needs t and facet receives
// 16 bytes a ray instead of 40.
#pragma once

#include <cstdint>
#include <span>
#include <string>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"

namespace mortar {

enum HitField : uint32_t {
  kHitT = 1u << 0,
  kHitFacet = 1u << 1,
  kHitU = 1u << 2,
  kHitV = 1u << 3,
  kHitNormals = 1u << 4,
  kHitMaterial = 1u << 5,
};
inline constexpr uint32_t kAllHitFields = (1u << 6) - 1;

// "t", "facet", "u", "v", "normals", "material": the names in bit order.
std::span<const absl::string_view> HitFieldNames();

// The mask of the named fields; no names is every field. An unknown name is INVALID_ARGUMENT
// naming it and the names there are; `what` opens the message ("hit_fields", "--fields").
absl::StatusOr<uint32_t> ParseHitFields(std::span<const std::string> names, absl::string_view what);

// The names of the fields in `mask`, comma-separated in bit order ("t,facet").
std::string HitFieldList(uint32_t mask);

}  // namespace mortar
