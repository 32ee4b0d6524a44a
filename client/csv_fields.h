// Field splitting and number parsing for the .csv ray and hit files. Numbers are parsed with
// std::from_chars, so "1e-3", "inf" and "infinity" are accepted and trailing junk is not.
#pragma once

#include <cstdint>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/string_view.h"

namespace mortar::client {

// Splits on ',' and trims ASCII whitespace around each field.
std::vector<absl::string_view> SplitCsvFields(absl::string_view line);

// Each parses one whole field; `position` (1-based) and `name` only label the error. NaN is
// always rejected, infinity unless `allow_inf` (and then only +inf).
absl::Status ParseDoubleField(absl::string_view field, int position, const char* name,
                              bool allow_inf, double* out);
absl::Status ParseFloatField(absl::string_view field, int position, const char* name,
                             bool allow_inf, float* out);
// A non-negative integer; "-1" reads as UINT64_MAX (the miss facet).
absl::Status ParseU64Field(absl::string_view field, int position, const char* name, uint64_t* out);

}  // namespace mortar::client
