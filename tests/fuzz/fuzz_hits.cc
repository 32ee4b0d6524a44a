// Hit files (FORMATS §4): the first byte picks .hits (binary) or .csv, the rest is the file.
#include "client/ray_files.h"
#include "tests/fuzz/fuzz_input.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size == 0) return 0;
  const char* extension = (data[0] & 1) != 0 ? ".hits" : ".csv";
  (void)mortar::client::ReadAllHits(mortar::fuzz::WriteInput(data + 1, size - 1, extension));
  return 0;
}
