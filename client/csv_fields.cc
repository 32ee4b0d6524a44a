#include "client/csv_fields.h"

#include <charconv>
#include <cmath>
#include <limits>
#include <system_error>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "absl/strings/strip.h"

namespace mortar::client {
namespace {

absl::Status FieldError(absl::string_view field, int position, const char* name,
                        absl::string_view why) {
  return absl::InvalidArgumentError(
      absl::StrCat("field ", position, " (", name, "): '", field, "' ", why));
}

template <typename T>
absl::Status ParseReal(absl::string_view field, int position, const char* name, bool allow_inf,
                       T* out) {
  absl::string_view text = field;
  if (absl::ConsumePrefix(&text, "+") && (text.empty() || text[0] == '-' || text[0] == '+')) {
    return FieldError(field, position, name, "is not a number");
  }
  T value{};
  const char* end = text.data() + text.size();
  auto [ptr, ec] = std::from_chars(text.data(), end, value);
  if (ec == std::errc::result_out_of_range) {
    return FieldError(field, position, name,
                      sizeof(T) == 4 ? "is out of range for f32" : "is out of range for f64");
  }
  if (ec != std::errc() || ptr != end || text.empty()) {
    return FieldError(field, position, name, "is not a number");
  }
  if (std::isnan(value)) return FieldError(field, position, name, "is NaN");
  if (std::isinf(value) && !(allow_inf && value > 0)) {
    return FieldError(field, position, name,
                      allow_inf ? "must not be -infinity" : "must be finite");
  }
  *out = value;
  return absl::OkStatus();
}

}  // namespace

std::vector<absl::string_view> SplitCsvFields(absl::string_view line) {
  std::vector<absl::string_view> fields = absl::StrSplit(line, ',');
  for (absl::string_view& f : fields) f = absl::StripAsciiWhitespace(f);
  return fields;
}

absl::Status ParseDoubleField(absl::string_view field, int position, const char* name,
                              bool allow_inf, double* out) {
  return ParseReal(field, position, name, allow_inf, out);
}

absl::Status ParseFloatField(absl::string_view field, int position, const char* name,
                             bool allow_inf, float* out) {
  return ParseReal(field, position, name, allow_inf, out);
}

absl::Status ParseU64Field(absl::string_view field, int position, const char* name, uint64_t* out) {
  if (field == "-1") {
    *out = std::numeric_limits<uint64_t>::max();
    return absl::OkStatus();
  }
  const char* end = field.data() + field.size();
  auto [ptr, ec] = std::from_chars(field.data(), end, *out);
  if (ec != std::errc() || ptr != end || field.empty()) {
    return FieldError(field, position, name, "is not a non-negative integer");
  }
  return absl::OkStatus();
}

}  // namespace mortar::client
