// manifest.json of a chunk directory (FORMATS §3): ParseManifest on any text.
#include <string>

#include "partition/manifest.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  (void)mortar::partition::ParseManifest(
      std::string(reinterpret_cast<const char*>(data), size), "fuzz/manifest.json");
  return 0;
}
