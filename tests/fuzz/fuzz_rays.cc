// Ray files (FORMATS §4): the first byte picks .rays (binary, versions 1 and 2) or .csv, the rest
// is the file; and the whole input as one ray's text (mortar-query --ray).
#include "client/ray_files.h"
#include "tests/fuzz/fuzz_input.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size == 0) return 0;
  const char* extension = (data[0] & 1) != 0 ? ".rays" : ".csv";
  (void)mortar::client::ReadAllRays(mortar::fuzz::WriteInput(data + 1, size - 1, extension));
  (void)mortar::client::ParseRayText(
      absl::string_view(reinterpret_cast<const char*>(data), size));
  return 0;
}
